"""Settings: `Scene.handshape` for the session, `Object.handshape` for what belongs to a hand."""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, PointerProperty, StringProperty

from .solver.model import HAND_LENGTH_RANGE

SIDE_ITEMS = (("RIGHT", "Right", "A right hand (bone suffix .R)"),
              ("LEFT", "Left", "A left hand, the mirror image of the right (bone suffix .L)"))


def _is_hand(_self, obj):
    return obj.type == "ARMATURE" and obj.handshape.is_hand


def _is_mesh(_self, obj):
    return obj.type == "MESH" and not obj.handshape.skin_of


def hand_length_property(**kw):
    lo, hi = HAND_LENGTH_RANGE
    # Soft limits only: a script's out-of-range value must reach the operator to be refused
    # with a report, not be clamped silently by RNA.
    return FloatProperty(name="Hand Length", description=f"Wrist to middle fingertip ({lo}-{hi} m)",
                         default=0.19, soft_min=lo, soft_max=hi, step=1, precision=3, unit="LENGTH", **kw)


class HandshapeSceneSettings(bpy.types.PropertyGroup):
    hand: PointerProperty(type=bpy.types.Object, name="Hand", poll=_is_hand,
                          description="The Handshape hand the grasp operators pose")
    target: PointerProperty(type=bpy.types.Object, name="Target", poll=_is_mesh,
                            description="The mesh object to grasp")
    hand_length: hand_length_property()
    side: EnumProperty(name="Side", items=SIDE_ITEMS, default="RIGHT")


class HandshapeObjectSettings(bpy.types.PropertyGroup):
    is_hand: BoolProperty(name="Handshape Hand", default=False, options={"HIDDEN"})
    hand_length: FloatProperty(name="Hand Length", unit="LENGTH", options={"HIDDEN"})
    side: EnumProperty(name="Side", items=SIDE_ITEMS, options={"HIDDEN"})
    rig_file: StringProperty(name="Hand Model", subtype="FILE_PATH", options={"HIDDEN"},
                             description="The rigs/*.toml file this hand was built from")
    skin_of: StringProperty(name="Skin Of", options={"HIDDEN"},
                            description="For a skin capsule: the bone it covers")


classes = (HandshapeSceneSettings, HandshapeObjectSettings)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Scene.handshape = PointerProperty(type=HandshapeSceneSettings)
    bpy.types.Object.handshape = PointerProperty(type=HandshapeObjectSettings)


def unregister():
    del bpy.types.Object.handshape
    del bpy.types.Scene.handshape
    _unregister_classes()
