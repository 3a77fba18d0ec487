"""Hand operators: a few lines each, reading their options and calling `api`."""
import bpy
from bpy.props import EnumProperty, FloatVectorProperty, StringProperty

from .. import api
from ..properties import SIDE_ITEMS, hand_length_property
from .base import ApiOperator, hand_poll, object_mode_poll


class HANDSHAPE_OT_add_hand(ApiOperator, bpy.types.Operator):
    """Add an anatomical hand rig (thesis hand model) with skin capsules"""

    bl_idname = "handshape.add_hand"
    bl_label = "Add Hand"
    bl_options = {"REGISTER", "UNDO"}

    hand_length: hand_length_property()
    side: EnumProperty(name="Side", items=SIDE_ITEMS, default="RIGHT")
    location: FloatVectorProperty(name="Location", subtype="TRANSLATION", size=3, default=(0.0, 0.0, 0.0))
    rig_file: StringProperty(name="Hand Model", subtype="FILE_PATH", default="",
                             description="A rigs/*.toml hand model; empty for the bundled human hand")

    poll = classmethod(object_mode_poll)

    def act(self, context):
        hand = api.add_hand(context, self.hand_length, self.side, tuple(self.location), self.rig_file)
        return (f"Added {self.side.lower()} hand '{hand.name}': hand length {self.hand_length * 100:.1f} cm, "
                f"{len(hand.data.bones)} bones")


class HANDSHAPE_OT_reset_pose(ApiOperator, bpy.types.Operator):
    """Set every joint of the scene's hand to zero and the wrist to its rest pose"""

    bl_idname = "handshape.reset_pose"
    bl_label = "Reset Pose"
    bl_options = {"REGISTER", "UNDO"}

    poll = classmethod(hand_poll)

    def act(self, context):
        hand = context.scene.handshape.hand
        api.reset_pose(hand)
        return f"Reset the pose of '{hand.name}'"


class HANDSHAPE_OT_use_character(ApiOperator, bpy.types.Operator):
    """Make a character's armature the hand, its bones found by the names of a known rig"""

    bl_idname = "handshape.use_character"
    bl_label = "Use Character Hand"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature", default="",
                             description="The character's armature object; empty: the active object")
    side: EnumProperty(name="Side", items=SIDE_ITEMS, default="RIGHT")

    poll = classmethod(object_mode_poll)

    def act(self, context):
        found = api.use_character(self.armature, self.side, context)
        return f"Using '{context.scene.handshape.hand.name}': {found.report}"


classes = (HANDSHAPE_OT_add_hand, HANDSHAPE_OT_reset_pose, HANDSHAPE_OT_use_character)
