"""The sidebar tab "Handshape" in the 3D Viewport."""
import bpy

from . import rig


class HandshapePanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Handshape"


class HANDSHAPE_PT_hand(HandshapePanel, bpy.types.Panel):
    bl_label = "Hand"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.handshape
        col = layout.column()
        col.prop(settings, "hand_length")
        col.row().prop(settings, "side", expand=True)
        op = layout.operator("handshape.add_hand", icon="VIEW_PAN")
        op.hand_length = settings.hand_length
        op.side = settings.side
        op.location = context.scene.cursor.location
        layout.prop(settings, "hand")
        hand = settings.hand
        if hand is not None and rig.DIP_PROPERTY in hand:
            layout.prop(hand, f'["{rig.DIP_PROPERTY}"]', text="DIP Coupling")
            layout.operator("handshape.reset_pose", icon="LOOP_BACK")


classes = (HANDSHAPE_PT_hand,)
register, unregister = bpy.utils.register_classes_factory(classes)
