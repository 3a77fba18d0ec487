"""Hand operators: a few lines each, reading their options and calling `api`."""
import bpy
from bpy.props import EnumProperty, FloatVectorProperty, StringProperty

from .. import api
from ..properties import SIDE_ITEMS, hand_length_property


def _object_mode_poll(cls, context):
    if context.scene is None:
        cls.poll_message_set("Needs a scene")
        return False
    if context.mode != "OBJECT":
        cls.poll_message_set(api.object_mode_message(context.mode, cls.bl_label))
        return False
    return True


def _hand_poll(cls, context):
    if not _object_mode_poll(cls, context):
        return False
    if context.scene.handshape.hand is None:
        cls.poll_message_set("No hand: click Add Hand first")
        return False
    return True


class HANDSHAPE_OT_add_hand(bpy.types.Operator):
    """Add an anatomical hand rig (thesis hand model) with skin capsules"""

    bl_idname = "handshape.add_hand"
    bl_label = "Add Hand"
    bl_options = {"REGISTER", "UNDO"}

    hand_length: hand_length_property()
    side: EnumProperty(name="Side", items=SIDE_ITEMS, default="RIGHT")
    location: FloatVectorProperty(name="Location", subtype="TRANSLATION", size=3, default=(0.0, 0.0, 0.0))
    rig_file: StringProperty(name="Hand Model", subtype="FILE_PATH", default="",
                             description="A rigs/*.toml hand model; empty for the bundled human hand")

    @classmethod
    def poll(cls, context):
        return _object_mode_poll(cls, context)

    def execute(self, context):
        try:
            hand = api.add_hand(context, self.hand_length, self.side, tuple(self.location), self.rig_file)
        except api.HandshapeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        n = len(hand.data.bones)
        self.report({"INFO"}, f"Added {self.side.lower()} hand '{hand.name}': hand length "
                              f"{self.hand_length * 100:.1f} cm, {n} bones")
        return {"FINISHED"}


class HANDSHAPE_OT_reset_pose(bpy.types.Operator):
    """Set every joint of the scene's hand to zero and the wrist to its rest pose"""

    bl_idname = "handshape.reset_pose"
    bl_label = "Reset Pose"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _hand_poll(cls, context)

    def execute(self, context):
        hand = context.scene.handshape.hand
        try:
            api.reset_pose(hand)
        except api.HandshapeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Reset the pose of '{hand.name}'")
        return {"FINISHED"}


classes = (HANDSHAPE_OT_add_hand, HANDSHAPE_OT_reset_pose)
register, unregister = bpy.utils.register_classes_factory(classes)
