"""The sidebar tab "Handshape" in the 3D Viewport."""
import math

import bpy

from . import characters
from .api import WRAP_MIN_FRAMES
from .blender import rig
from .operators.physics import direction_figures
from .solver import DOF_NAMES


def _grip_box(layout, settings, stored):
    """The Test Grip button and, once it has run, its figures per direction."""
    box = layout.box()
    row = box.row(align=True)
    op = row.operator("handshape.test_grip", icon="PHYSICS")
    op.friction = settings.friction
    if not stored.tested:
        return
    col = box.column(align=True)
    # "Slips: 2 of 6" read as two slips: say what held.
    col.label(text=f"{'Holds' if stored.holds else 'Slips'}: held {stored.held} of 6 directions",
              icon="CHECKMARK" if stored.holds else "ERROR")
    col.label(text=f"friction {stored.friction:g}, gravity for 1 s each")
    figures = direction_figures(stored.shift, stored.turn)
    for chunk in range(0, 6, 2):
        col.label(text="   ".join(figures[chunk:chunk + 2]))


class HandshapePanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Handshape"


def _split(layout):
    layout.use_property_split = True
    layout.use_property_decorate = False
    return layout


class HANDSHAPE_PT_hand(HandshapePanel, bpy.types.Panel):
    bl_label = "Hand"

    def draw(self, context):
        layout = _split(self.layout)
        settings = context.scene.handshape
        col = layout.column()
        col.prop(settings, "hand_length")
        col.row().prop(settings, "side", expand=True)
        op = layout.operator("handshape.add_hand", icon="VIEW_PAN")
        op.hand_length = settings.hand_length
        op.side = settings.side
        op.location = context.scene.cursor.location
        box = layout.box()
        box.prop(settings, "character", text="Armature")
        op = box.operator("handshape.use_character", icon="ARMATURE_DATA")
        op.armature = settings.character.name if settings.character else ""
        op.side = settings.side
        layout.prop(settings, "hand")
        hand = settings.hand
        if hand is not None and hand.handshape.character:
            layout.label(text=f"{characters.LABELS.get(hand.handshape.character, '')}, "
                              f"{hand.handshape.side.lower()} hand", icon="ARMATURE_DATA")
        if hand is not None and rig.DIP_PROPERTY in hand:
            layout.prop(hand, f'["{rig.DIP_PROPERTY}"]', text="DIP Coupling")
            layout.operator("handshape.reset_pose", icon="LOOP_BACK")


class HANDSHAPE_PT_object(HandshapePanel, bpy.types.Panel):
    bl_label = "Object"

    def draw(self, context):
        layout = _split(self.layout)
        s = context.scene.handshape
        layout.prop(s, "shape")
        layout.prop(s, "dimensions")
        layout.prop(s, "object_location")
        op = layout.operator("handshape.add_object", icon="MESH_CYLINDER")
        op.shape, op.dimensions, op.location = s.shape, s.dimensions, s.object_location
        layout.prop(s, "target")
        row = layout.row(align=True)
        row.operator("handshape.use_selected", icon="RESTRICT_SELECT_OFF")
        row.operator("handshape.clear", icon="X")


class HANDSHAPE_PT_grasp(HandshapePanel, bpy.types.Panel):
    bl_label = "Grasp"

    def draw(self, context):
        layout = _split(self.layout)
        s = context.scene.handshape
        layout.prop(s, "grasp")
        layout.prop(s, "friction")
        layout.prop(s, "ranking")
        layout.prop(s, "keep")
        layout.prop(s, "wrist")  # Calculate's and the Wrap's
        op = layout.operator("handshape.calculate", icon="PLAY")
        op.grasp, op.friction, op.ranking, op.keep, op.wrist = s.grasp, s.friction, s.ranking, s.keep, s.wrist
        col = layout.column(align=True)
        col.prop(s, "frame_start")
        col.prop(s, "frame_end")
        op = layout.operator("handshape.animate", icon="ANIM")
        op.frame_start, op.frame_end = s.frame_start, s.frame_end
        box = layout.box()
        box.label(text="Power Grasp")
        box.prop(s, "approach")
        if s.approach == "CUSTOM":
            box.prop(s, "direction")
        box.prop(s, "step_degrees")
        op = box.operator("handshape.wrap", icon="HAND")
        op.approach, op.direction, op.step_degrees, op.wrist = s.approach, s.direction, s.step_degrees, s.wrist
        op.frame_start, op.frame_end = s.frame_start, max(s.frame_end, s.frame_start + WRAP_MIN_FRAMES)


class HANDSHAPE_PT_wrap_results(HandshapePanel, bpy.types.Panel):
    bl_label = "Wrap Results"

    @classmethod
    def poll(cls, context):
        hand = context.scene.handshape.hand
        return hand is not None and bool(hand.handshape.wrap_target)

    def draw(self, context):
        hs = context.scene.handshape.hand.handshape
        col = self.layout.column(align=True)
        col.label(text=f"'{hs.wrap_target}': contact ratio {hs.wrap_ratio:.2f}, "
                       f"penetration {hs.wrap_penetration * 1000:.2f} mm")
        for chunk in range(0, len(hs.wrap_contacts.split(", ")), 3):
            col.label(text=", ".join(hs.wrap_contacts.split(", ")[chunk:chunk + 3]))
        if hs.wrap_message:
            col.label(text=hs.wrap_message, icon="ERROR")
        _grip_box(self.layout, context.scene.handshape, hs.wrap_hold)


class HANDSHAPE_PT_results(HandshapePanel, bpy.types.Panel):
    bl_label = "Results"

    @classmethod
    def poll(cls, context):
        hand = context.scene.handshape.hand
        return hand is not None and len(hand.handshape.candidates) > 0

    def draw(self, context):
        layout = self.layout
        hs = context.scene.handshape.hand.handshape
        i = min(hs.active_candidate, len(hs.candidates) - 1)
        cand = hs.candidates[i]
        row = layout.row(align=True)
        prev = row.operator("handshape.show_candidate", text="", icon="TRIA_LEFT")
        prev.index = max(0, i - 1)
        row.label(text=f"{cand.grasp.replace('_', ' ').title()} {i + 1} / {len(hs.candidates)}"
                       f"{'' if cand.valid else '  (not valid)'}")
        nxt = row.operator("handshape.show_candidate", text="", icon="TRIA_RIGHT")
        nxt.index = min(len(hs.candidates) - 1, i + 1)
        if hs.result_message:
            layout.label(text=hs.result_message, icon="ERROR")
        box = layout.box()
        col = box.column(align=True)
        # One or two quantities a row: the default sidebar is about 35 characters wide.
        col.label(text=f"u {cand.u * 1000:.1f} mm   epsilon {cand.epsilon:.3f}")
        col.label(text=f"epsilon, hard contacts {cand.epsilon_hard:.3f}")
        col.label(text=f"force closure {'yes' if cand.force_closure else 'no'}   antipodal {cand.antipodal}")
        col.label(text=f"gap {cand.max_gap * 1000:.2f} mm   penetration {cand.max_penetration * 1000:.2f} mm")
        if not math.isnan(cand.skin_gap):
            col.label(text=f"skin: gap {cand.skin_gap * 1000:.2f} mm   in {cand.skin_penetration * 1000:.2f} mm")
        col.label(text=f"opposition {max(cand.thumb_opposition, cand.finger_opposition):.1f} deg")
        col.label(text=f"thesis error {cand.thesis_error:.1f} mm")
        wrist = cand.wrist
        col.label(text=f"wrist ({wrist[3] * 1000:.0f}, {wrist[7] * 1000:.0f}, {wrist[11] * 1000:.0f}) mm")
        _grip_box(layout, context.scene.handshape, cand.hold)
        angles = dict(zip(DOF_NAMES, cand.angles))
        for c in cand.contacts:
            box = layout.box()
            col = box.column(align=True)
            p = c.point_local
            col.label(text=f"{c.digit.title()}: ({p[0] * 1000:.1f}, {p[1] * 1000:.1f}, {p[2] * 1000:.1f}) mm")
            dofs = [d for d in DOF_NAMES if d.startswith(c.digit + "_")]
            col.label(text="  ".join(f"{d.split('_', 1)[1]} {math.degrees(angles[d]):.0f}" for d in dofs))


classes = (HANDSHAPE_PT_hand, HANDSHAPE_PT_object, HANDSHAPE_PT_grasp, HANDSHAPE_PT_results, HANDSHAPE_PT_wrap_results)
register, unregister = bpy.utils.register_classes_factory(classes)
