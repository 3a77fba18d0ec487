"""Settings: `Scene.handshape` for the session, `Object.handshape` for what belongs to a hand."""
import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, FloatVectorProperty,
                       IntProperty, PointerProperty, StringProperty)

from .solver.model import DOF_NAMES, HAND_LENGTH_RANGE

SIDE_ITEMS = (("RIGHT", "Right", "A right hand (bone suffix .R)"),
              ("LEFT", "Left", "A left hand, the mirror image of the right (bone suffix .L)"))


def _is_hand(_self, obj):
    return obj.type == "ARMATURE" and (obj.handshape.is_hand or bool(obj.handshape.character))


def _is_character(_self, obj):
    return obj.type == "ARMATURE" and not obj.handshape.is_hand


def _is_mesh(_self, obj):
    return obj.type == "MESH" and not obj.handshape.skin_of and not obj.handshape.skin_mesh


GRASP_ITEMS = (
    ("PINCH", "Pinch", "Thumb and index fingertip pads"),
    ("TRIPOD", "Tripod", "Thumb, index and middle fingertip pads"),
    ("FIVE_FINGER", "Five Finger", "The thumb against all four fingertip pads"),
    ("LATERAL", "Lateral", "Key pinch: the thumb pad against the side of the index middle phalanx"),
)
RANKING_ITEMS = (
    ("EPSILON", "Epsilon", "Valid grasps first, then the Ferrari-Canny epsilon, then u"),
    ("HOLD", "Hold", "Valid grasps first, then those that hold in the most directions in the physics check (the "
                     "best three by epsilon are simulated), then epsilon, then u"),
    ("CENTROID", "Centroid", "The thesis ranking: valid first, then u (contact centroid to centre of mass)"),
)
APPROACH_ITEMS = (
    ("PALM_NORMAL", "Palm Normal", "Palm toward the object, fingers across its long axis"),
    ("CUSTOM", "Custom", "The palm travels along Direction"),
    ("HOLD", "Best Hold", "Palm Normal first; while Test Grip's physics check drops the object, the palm comes from "
                          "the other ways of its principal axes, and the wrap that holds in the most directions is kept"),
)
WRIST_ITEMS = (
    ("DEFAULT", "Default", "Move a Handshape hand's wrist; keep a character's where the animator put it"),
    ("MOVE", "Move", "Place the hand (a character's through its IK hand control): Calculate chooses the wrist, "
                     "the Wrap's palm approaches until it touches"),
    ("KEEP", "Keep", "Keep the hand where it is: only the digits move onto the object"),
)
SHAPE_ITEMS = (("BOX", "Box", "A box"), ("CYLINDER", "Cylinder", "A cylinder along its local Z"),
               ("SPHERE", "Sphere", "A sphere (uses the X dimension as diameter)"))


def friction_property():
    return FloatProperty(name="Friction", description="Coulomb friction coefficient of the contacts", default=0.5,
                         min=0.0, max=5.0, soft_max=1.5)


def keep_property():
    return IntProperty(name="Candidates", description="How many ranked grasp candidates to keep", default=5,
                       min=1, max=20)


def hand_length_property(**kw):
    lo, hi = HAND_LENGTH_RANGE
    # Soft limits only: a script's out-of-range value must reach the operator to be refused
    # with a report, not be clamped silently by RNA.
    return FloatProperty(name="Hand Length", description=f"Wrist to middle fingertip ({lo}-{hi} m)",
                         default=0.19, soft_min=lo, soft_max=hi, step=1, precision=3, unit="LENGTH", **kw)


class HandshapeSceneSettings(bpy.types.PropertyGroup):
    hand: PointerProperty(type=bpy.types.Object, name="Hand", poll=_is_hand,
                          description="The hand the grasp operators pose: a Handshape hand, or a character's "
                                      "armature after Use Character Hand")
    character: PointerProperty(type=bpy.types.Object, name="Character", poll=_is_character,
                               description="The character armature Use Character Hand reads; empty: the active "
                                           "object")
    target: PointerProperty(type=bpy.types.Object, name="Target", poll=_is_mesh,
                            description="The mesh object to grasp")
    hand_length: hand_length_property()
    side: EnumProperty(name="Side", items=SIDE_ITEMS, default="RIGHT")
    shape: EnumProperty(name="Shape", items=SHAPE_ITEMS, default="CYLINDER")
    dimensions: FloatVectorProperty(name="Dimensions", size=3, subtype="XYZ_LENGTH", unit="LENGTH",
                                    default=(0.04, 0.04, 0.10), min=0.001, soft_max=0.5)
    object_location: FloatVectorProperty(name="Location", size=3, subtype="TRANSLATION", unit="LENGTH",
                                         default=(0.0, 0.0, 0.0))
    grasp: EnumProperty(name="Grasp", items=GRASP_ITEMS, default="PINCH")
    friction: friction_property()
    ranking: EnumProperty(name="Ranking", items=RANKING_ITEMS, default="EPSILON")
    keep: keep_property()
    frame_start: IntProperty(name="Start", default=1, min=0)
    frame_end: IntProperty(name="End", default=40, min=1)
    defaults_applied: BoolProperty(name="Defaults Applied", default=False, options={"HIDDEN"},
                                   description="The add-on preferences were copied into this scene")
    approach: EnumProperty(name="Approach", items=APPROACH_ITEMS, default="PALM_NORMAL")
    wrist: EnumProperty(name="Wrist", items=WRIST_ITEMS, default="DEFAULT")
    direction: FloatVectorProperty(name="Direction", size=3, subtype="DIRECTION", default=(0.0, 0.0, -1.0))
    step_degrees: FloatProperty(name="Step", description="Closing step before each bisection (degrees)",
                                default=2.0, min=0.1, max=20.0)


class HandshapeContact(bpy.types.PropertyGroup):
    digit: StringProperty(name="Digit")
    segment: StringProperty(name="Segment")
    point: FloatVectorProperty(name="Point", size=3, subtype="TRANSLATION", unit="LENGTH",
                               description="Contact point on the object, world space")
    normal: FloatVectorProperty(name="Normal", size=3, subtype="DIRECTION",
                                description="Outward surface normal, world space")
    point_local: FloatVectorProperty(name="Point (Object)", size=3, subtype="TRANSLATION", unit="LENGTH",
                                     description="Contact point in the object's local frame")
    normal_local: FloatVectorProperty(name="Normal (Object)", size=3, subtype="DIRECTION")
    gap: FloatProperty(name="Gap", unit="LENGTH", description="Skin to surface; negative is penetration")


class HandshapeHold(bpy.types.PropertyGroup):
    """A Test Grip result (SPEC 11), per gravity direction +x, -x, +y, -y, +z, -z."""
    tested: BoolProperty(name="Tested", description="The physics check has run on this grasp")
    holds: BoolProperty(name="Holds", description="The object stayed in all six directions")
    held: IntProperty(name="Directions Held", min=0, max=6)
    friction: FloatProperty(name="Friction", description="The friction it was simulated with")
    shift: FloatVectorProperty(name="Displacement", size=6, unit="LENGTH",
                               description="How far the object's centre of mass moved, per direction")
    turn: FloatVectorProperty(name="Rotation", size=6, description="How far the object turned, degrees, per direction")


class HandshapeCandidate(bpy.types.PropertyGroup):
    grasp: StringProperty(name="Grasp")
    valid: BoolProperty(name="Valid")
    failures: StringProperty(name="Failures", description="The constraints this candidate breaks")
    angles: FloatVectorProperty(name="Joint Angles", size=len(DOF_NAMES), subtype="NONE",
                                description="Radians, in the order of handshape_addon.solver.DOF_NAMES")
    open_angles: FloatVectorProperty(name="Open Angles", size=len(DOF_NAMES))
    wrist: FloatVectorProperty(name="Wrist", size=16, description="Wrist pose in armature space, row-major 4x4")
    approach: FloatVectorProperty(name="Approach", size=3, subtype="DIRECTION")
    standoff: FloatProperty(name="Stand-off", unit="LENGTH")
    u: FloatProperty(name="u", unit="LENGTH", description="Object centre of mass to contact centroid (thesis 4.2)")
    epsilon: FloatProperty(name="Epsilon", description="Ferrari-Canny L1 grasp quality with soft-finger pad contacts; "
                                                       "nan when not computed")
    epsilon_hard: FloatProperty(name="Epsilon (Hard Contacts)",
                                description="The same with hard point contacts, the reference (0 for every pinch); nan "
                                            "when not computed")
    force_closure: BoolProperty(name="Force Closure")
    antipodal: StringProperty(name="Antipodal", description="Nguyen's two-contact test (yes, no, or n/a)")
    max_gap: FloatProperty(name="Largest Gap", unit="LENGTH")
    max_penetration: FloatProperty(name="Largest Penetration", unit="LENGTH")
    digit_overlap: FloatProperty(name="Digit Overlap", unit="LENGTH")
    thumb_opposition: FloatProperty(name="Thumb Opposition", description="Degrees")
    finger_opposition: FloatProperty(name="Finger Opposition", description="Degrees")
    thesis_error: FloatProperty(name="Thesis Opposition Error", description="Millimetres (thesis 4.3)")
    skin_gap: FloatProperty(name="Skin Gap", unit="LENGTH", default=float("nan"),
                            description="A character's hand: how far the skin of its mesh is from the object at the "
                                        "contact furthest off (negative: in it); nan when not measured")
    skin_penetration: FloatProperty(name="Skin Penetration", unit="LENGTH", default=float("nan"),
                                    description="A character's hand: how far the skin of its mesh sinks into the "
                                                "object; nan when not measured")
    contacts: CollectionProperty(type=HandshapeContact)
    hold: PointerProperty(type=HandshapeHold)


class HandshapeObjectSettings(bpy.types.PropertyGroup):
    is_hand: BoolProperty(name="Handshape Hand", default=False, options={"HIDDEN"})
    hand_length: FloatProperty(name="Hand Length", unit="LENGTH", options={"HIDDEN"})
    side: EnumProperty(name="Side", items=SIDE_ITEMS, options={"HIDDEN"})
    character: StringProperty(name="Character Rig", options={"HIDDEN"},
                              description="For a character's armature made the hand by Use Character Hand: the "
                                          "naming convention its hand was recognised by")
    rig_file: StringProperty(name="Hand Model", subtype="FILE_PATH", options={"HIDDEN"},
                             description="The rigs/*.toml file this hand was built from")
    skin_of: StringProperty(name="Skin Of", options={"HIDDEN"},
                            description="For a skin capsule: the bone it covers")
    skin_mesh: BoolProperty(name="Skin Mesh", default=False, options={"HIDDEN"},
                            description="The smooth skin a hand renders with (its capsules are what is measured)")
    primitive: StringProperty(name="Primitive", options={"HIDDEN"},
                              description="BOX, CYLINDER or SPHERE for an object from Add Object")
    primitive_size: FloatVectorProperty(name="Primitive Size", size=3, options={"HIDDEN"})
    candidates: CollectionProperty(type=HandshapeCandidate)
    active_candidate: IntProperty(name="Candidate", default=0, min=0)
    result_target: StringProperty(name="Planned For", description="The target the stored candidates grasp")
    result_message: StringProperty(name="Result")
    result_seconds: FloatProperty(name="Plan Time")
    wrap_target: StringProperty(name="Wrapped", description="The target of the last wrap")
    wrap_contacts: StringProperty(name="Bones in Contact")
    wrap_ratio: FloatProperty(name="Contact Ratio", description="Touching phalanges of the hand's (14 with five digits)", subtype="FACTOR")
    wrap_penetration: FloatProperty(name="Largest Penetration", unit="LENGTH")
    wrap_message: StringProperty(name="Wrap Warnings")
    wrap_hold: PointerProperty(type=HandshapeHold)


classes = (HandshapeContact, HandshapeHold, HandshapeCandidate, HandshapeSceneSettings, HandshapeObjectSettings)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Scene.handshape = PointerProperty(type=HandshapeSceneSettings)
    bpy.types.Object.handshape = PointerProperty(type=HandshapeObjectSettings)


def unregister():
    del bpy.types.Object.handshape
    del bpy.types.Scene.handshape
    _unregister_classes()
