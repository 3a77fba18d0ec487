"""Object, grasp and animation operators: read options, call `api`, report.

Calculate and Wrap are stepped solves (operators/base.py): progress and Esc in the GUI."""
import bpy
from bpy.props import EnumProperty, FloatProperty, FloatVectorProperty, IntProperty

from .. import api, characters
from ..errors import kind_phrase, linked_message
from ..properties import (APPROACH_ITEMS, GRASP_ITEMS, RANKING_ITEMS, SHAPE_ITEMS, WRIST_ITEMS, friction_property,
                          keep_property)
from .base import ApiOperator, SteppedOperator, object_mode_poll, stored_grasp_poll, target_poll


class HANDSHAPE_OT_add_object(ApiOperator, bpy.types.Operator):
    """Add a box, cylinder or sphere to grasp and make it the target"""

    bl_idname = "handshape.add_object"
    bl_label = "Add Object"
    bl_options = {"REGISTER", "UNDO"}

    shape: EnumProperty(name="Shape", items=SHAPE_ITEMS, default="CYLINDER")
    dimensions: FloatVectorProperty(name="Dimensions", size=3, subtype="XYZ_LENGTH", unit="LENGTH",
                                    default=(0.04, 0.04, 0.10))
    location: FloatVectorProperty(name="Location", size=3, subtype="TRANSLATION", unit="LENGTH")
    rotation: FloatVectorProperty(name="Rotation", size=3, subtype="EULER", unit="ROTATION")

    poll = classmethod(object_mode_poll)

    def act(self, context):
        obj = api.add_object(context, self.shape, tuple(self.dimensions), tuple(self.location), tuple(self.rotation))
        d = obj.handshape.primitive_size
        return (f"Added {self.shape.lower()} '{obj.name}' "
                f"({d[0] * 100:.1f} x {d[1] * 100:.1f} x {d[2] * 100:.1f} cm) as the target")


class HANDSHAPE_OT_use_selected(bpy.types.Operator):
    """Make the active mesh object the target"""

    bl_idname = "handshape.use_selected"
    bl_label = "Use Selected"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not object_mode_poll(cls, context):
            return False
        obj = context.active_object
        if obj is None:
            cls.poll_message_set("Nothing is active: click a mesh object first")
            return False
        if obj.type != "MESH":
            cls.poll_message_set(f"'{obj.name}' is {kind_phrase(obj.type)}, not a mesh: click a mesh object first")
            return False
        if obj.handshape.skin_of or obj.handshape.skin_mesh:
            cls.poll_message_set(f"'{obj.name}' is the skin of a hand: click the mesh to grasp first")
            return False
        if obj.library is not None or obj.data.library is not None:
            cls.poll_message_set(linked_message(f"'{obj.name}'"))
            return False
        return True

    def execute(self, context):
        context.scene.handshape.target = context.active_object
        self.report({"INFO"}, f"Target: '{context.active_object.name}'")
        return {"FINISHED"}


class HANDSHAPE_OT_clear(ApiOperator, bpy.types.Operator):
    """Remove the target added by Add Object (a mesh of your own is only untargeted)"""

    bl_idname = "handshape.clear"
    bl_label = "Clear"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not object_mode_poll(cls, context):
            return False
        if context.scene.handshape.target is None:
            cls.poll_message_set("No target to clear")
            return False
        return True

    def act(self, context):
        return api.clear_target(context)


class HANDSHAPE_OT_calculate(SteppedOperator, bpy.types.Operator):
    """Plan a precision grasp of the target, pose the hand as the best and keep the ranked candidates"""

    bl_idname = "handshape.calculate"
    bl_label = "Calculate"
    bl_options = {"REGISTER", "UNDO"}

    grasp: EnumProperty(name="Grasp", items=GRASP_ITEMS, default="PINCH")
    friction: friction_property()
    ranking: EnumProperty(name="Ranking", items=RANKING_ITEMS, default="EPSILON")
    keep: keep_property()
    wrist: EnumProperty(name="Wrist", items=WRIST_ITEMS, default="DEFAULT")

    poll = classmethod(target_poll)

    def steps(self, context):
        s = context.scene.handshape
        options = api.PlanOptions(grasp=self.grasp, friction=self.friction, ranking=self.ranking, keep=self.keep)
        return api.calculate_steps(s.hand, s.target, options, wrist=None if self.wrist == "DEFAULT" else self.wrist)

    def finish(self, context, result):
        s = context.scene.handshape
        name = self.grasp.lower().replace("_", "-")
        if not result.valid:
            self.report({"WARNING"}, f"No valid {name} grasp of '{s.target.name}': {result.reason}. The hand "
                                     "and its stored grasp were left as they were: try another grasp type, a "
                                     "higher friction or another placement of the object")
            return {"CANCELLED"}
        m = result.best.metrics
        # A character's digits are keyed where its animator keys them (characters.py).
        keyed = f", keyed at frame {context.scene.frame_current}" if characters.is_character(s.hand) else ""
        return super().finish(context, f"{name.capitalize()} grasp of '{s.target.name}' in "
                                       f"{result.seconds * 1000:.0f} ms: epsilon {m['epsilon']:.3f}, "
                                       f"u {m['u'] * 1000:.1f} mm, {sum(c.valid for c in result.candidates)} valid "
                                       f"of {len(result.candidates)} kept{keyed}"
                                       + "".join(f"; {note}" for note in result.notes))


class HANDSHAPE_OT_show_candidate(ApiOperator, bpy.types.Operator):
    """Pose the hand as one of the stored grasp candidates"""

    bl_idname = "handshape.show_candidate"
    bl_label = "Show Candidate"
    bl_options = {"REGISTER", "UNDO"}

    index: IntProperty(name="Index", default=0, min=0, description="0 is the best-ranked candidate")

    @classmethod
    def poll(cls, context):
        return stored_grasp_poll(cls, context, "No stored grasp: click Calculate first")

    def act(self, context):
        hand = context.scene.handshape.hand
        cand = api.apply_candidate(hand, self.index)
        state = "valid" if cand.valid else f"not valid ({cand.failures})"
        return (f"Candidate {self.index + 1} of {len(hand.handshape.candidates)}: {state}, "
                f"epsilon {cand.epsilon:.3f}, u {cand.u * 1000:.1f} mm")


class HANDSHAPE_OT_animate(ApiOperator, bpy.types.Operator):
    """Key the reach and the closing onto the active grasp candidate (a character's digits closing alone, its hand
    where the animator put it)"""

    bl_idname = "handshape.animate"
    bl_label = "Animate"
    bl_options = {"REGISTER", "UNDO"}

    frame_start: IntProperty(name="Start", default=1)
    frame_end: IntProperty(name="End", default=40)

    @classmethod
    def poll(cls, context):
        return stored_grasp_poll(cls, context, "No grasp to animate: click Calculate first")

    def act(self, context):
        hand = context.scene.handshape.hand
        worst = api.animate(hand, self.frame_start, self.frame_end, context)
        motion = "the closing of the digits" if characters.is_character(hand) else "the reach"
        return (f"Keyed {motion} of '{hand.name}' on frames {self.frame_start}-{self.frame_end} "
                f"(deepest skin penetration along the way {worst * 1000:.1f} mm)")


class HANDSHAPE_OT_wrap(SteppedOperator, bpy.types.Operator):
    """Power grasp: approach until the palm touches, then close the bones one after another and key it"""

    bl_idname = "handshape.wrap"
    bl_label = "Wrap"
    bl_options = {"REGISTER", "UNDO"}

    approach: EnumProperty(name="Approach", items=APPROACH_ITEMS, default="PALM_NORMAL")
    direction: FloatVectorProperty(name="Direction", size=3, subtype="DIRECTION", default=(0.0, 0.0, -1.0))
    wrist: EnumProperty(name="Wrist", items=WRIST_ITEMS, default="DEFAULT")
    step_degrees: FloatProperty(name="Step", default=2.0, min=0.1, max=20.0,
                                description="Closing step before each bisection (degrees)")
    frame_start: IntProperty(name="Start", default=1)
    frame_end: IntProperty(name="End", default=60)

    poll = classmethod(target_poll)

    def steps(self, context):
        s = context.scene.handshape
        return api.wrap_steps(s.hand, s.target, self.approach, tuple(self.direction), self.step_degrees,
                              self.frame_start, self.frame_end, context,
                              None if self.wrist == "DEFAULT" else self.wrist)

    def finish(self, context, result):
        s = context.scene.handshape
        warn = f"; {'; '.join(result.warnings)}" if result.warnings else ""
        self.report({"WARNING" if result.warnings else "INFO"},
                    f"Wrapped '{s.target.name}': {len(result.contacts)} bones in contact, contact ratio "
                    f"{result.contact_ratio:.2f}, largest penetration {result.max_penetration * 1000:.2f} mm, "
                    f"keyed on frames {self.frame_start}-{self.frame_end}{warn}"
                    + "".join(f"; {note}" for note in result.notes))
        return {"FINISHED"}


classes = (HANDSHAPE_OT_add_object, HANDSHAPE_OT_use_selected, HANDSHAPE_OT_clear, HANDSHAPE_OT_calculate,
           HANDSHAPE_OT_show_candidate, HANDSHAPE_OT_animate, HANDSHAPE_OT_wrap)
