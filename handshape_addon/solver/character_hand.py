"""A character's hand as the solver's HandModel, and a solver pose as the character's bone
rotations (SPEC 12). bpy-free.

    model = character_model(measurement, radii)      # the solver's kinematics on the character's joints
    turns = bone_rotations(model, measurement, q, wrist, bones)   # {segment: 3x3 world}

The plan uses the solver's own kinematic structure and limits (rigs/human_hand.toml): the
fingers' MCP joints, the thumb's CMC, every segment's length and skin radius come from the
character, so the capsules sit on its bones. Retargeting is by direction: a segment's frame
is (x along it, y = z cross x toward the palm, z its flexion axis), posed by the solver and
at rest measured on the character; its bone turns by the same rotation,

    R_bone_posed = R_segment_posed @ R_segment_rest^T @ R_bone_rest

so its direction is the solver segment's and its flexion axis the solver joint's, whatever
roll and rest curl the rig's author gave it; each joint then lands where the solver put it.
"""
from __future__ import annotations

import numpy as np

from .character import CharacterError
from .character_model import CharacterMeasurement
from .kinematics import SEGMENTS, forward_kinematics
from .model import DIGIT_WORDS, FINGERS, FingerModel, HandModel, ThumbModel, load_model

_MIRROR = np.diag([1.0, 1.0, -1.0])


def _in_model(measurement: CharacterMeasurement, point):
    """A world point in the solver's H coordinates: the right hand's, a left hand mirrored in z
    (the solver stores the right hand and mirrors its frames for the left)."""
    h = measurement.to_hand(point)
    return _MIRROR @ h if measurement.side == "LEFT" else h


def _finger(measurement, reference: FingerModel, radii, scale):
    j = measurement.joints
    name = reference.name
    mcp = _in_model(measurement, j[f"{name}_proximal"].head)
    metacarpal = j.get(f"{name}_metacarpal")
    # Without a metacarpal bone (Mixamo, the humanoid rigs) the palm's capsule runs from where
    # the model has the carpometacarpal joint, scaled to the character's hand.
    base = _in_model(measurement, metacarpal.head) if metacarpal is not None else reference.metacarpal_base * scale
    palm = radii.get(f"{name}_metacarpal", reference.radii[0] * scale)
    return FingerModel(name, base, mcp, tuple(j[f"{name}_{s}"].length for s in ("proximal", "middle", "distal")),
                       (palm,) + tuple(radii[f"{name}_{s}"] for s in ("proximal", "middle", "distal")))


# An absent finger's segments and skin radii (metres): a point, as good as not there.
FOLDED = 1e-5


def _folded(name, inside):
    """An absent finger folded to a point inside the palm: at the middle of the nearest present
    finger's metacarpal, inside that finger's skin, so that it touches neither the object (the
    palm would first) nor another digit (the overlap test leaves fingers' palm skin out)."""
    middle = (inside.metacarpal_base + inside.mcp) / 2
    return FingerModel(name, middle - (FOLDED, 0.0, 0.0), middle, (FOLDED,) * 3, (FOLDED,) * 4)


def character_model(measurement: CharacterMeasurement, radii: dict, rig_file=None) -> HandModel:
    """The solver's HandModel on a measured character hand: joints, lengths and `radii`
    ({segment: metres}) from the character, limits, couplings and the thumb's base axes from
    the hand model file, which is read at the character's hand length. Fingers the hand does
    not have are `absent`, folded into the palm (`_folded`): a four-finger hand grasps with
    its thumb and three fingers."""
    present = [f for f in FINGERS if f"{f}_distal" in measurement.joints]
    if "thumb_distal" not in measurement.joints or not present:
        missing = [DIGIT_WORDS[d] for d in ("thumb", "index") if f"{d}_distal" not in measurement.joints]
        raise CharacterError(f"the hand has no {' and no '.join(missing)}: every grasp needs a thumb and a finger")
    reference = load_model(rig_file, side=measurement.side)
    scale = measurement.hand_length / reference.hand_length
    fingers = {f: _finger(measurement, reference.fingers[f], radii, scale) for f in present}
    absent = frozenset(FINGERS) - set(present)
    for f in sorted(absent, key=FINGERS.index):
        nearest = min(present, key=lambda p: abs(FINGERS.index(p) - FINGERS.index(f)))
        fingers[f] = _folded(f, fingers[nearest])
    j = measurement.joints
    t = reference.thumb
    thumb = ThumbModel(_in_model(measurement, j["thumb_metacarpal"].head), t.base_rotation, 0.0,
                       tuple(j[f"thumb_{s}"].length for s in ("metacarpal", "proximal", "distal")),
                       tuple(radii[f"thumb_{s}"] for s in ("metacarpal", "proximal", "distal")))
    return HandModel(source=f"character:{reference.source}", hand_length=measurement.hand_length,
                     side=measurement.side, fingers=fingers, thumb=thumb,
                     palm_half_thickness=reference.palm_half_thickness * scale, limits=reference.limits,
                     dip_per_pip=reference.dip_per_pip, absent=absent,
                     mcp_difference=tuple(c for c in reference.mcp_difference if not absent & set(c[:2])))


def _frame(direction, flexion):
    """(x, y, z) columns: x along the segment, z its flexion axis made square to it."""
    x = direction / np.linalg.norm(direction)
    z = flexion - x * (flexion @ x)
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def rest_frames(measurement: CharacterMeasurement) -> dict:
    """{segment: 3x3 world} segment frames of the character's rest pose."""
    return {s: _frame(j.direction, j.flexion) for s, j in measurement.joints.items()}


def posed_wrist(measurement: CharacterMeasurement, bone_rest, bone_posed):
    """The hand frame H (4x4 world) once the hand bone moved from `bone_rest` to `bone_posed`
    (its 4x4 world matrices); the frame rides on the bone rigidly."""
    moved = np.asarray(bone_posed, float) @ np.linalg.inv(np.asarray(bone_rest, float))
    u, _, vt = np.linalg.svd(moved[:3, :3])  # an armature's scale is not the hand's turn
    rigid = np.eye(4)
    rigid[:3, :3] = u @ vt
    rigid[:3, 3] = moved[:3, 3] + (moved[:3, :3] - rigid[:3, :3]) @ measurement.wrist[:3, 3]
    return rigid @ measurement.wrist


def posed_frames(model: HandModel, q, wrist) -> dict:
    """{segment: 4x4 world} of the solver's segment frames at angles `q`, the hand at `wrist`."""
    pose = forward_kinematics(model, np.asarray(q, float))
    return {s: np.asarray(wrist) @ pose.frames[s] for s in SEGMENTS}


def bone_rotations(model: HandModel, measurement: CharacterMeasurement, q, wrist, bones: dict) -> dict:
    """{segment: 3x3 world rotation} of the bones that pose the character at solver angles `q`
    with the hand frame at `wrist` (world): `bones` maps a segment to its bone's rest axes
    (3x3 world, orthonormal columns)."""
    frames = posed_frames(model, q, wrist)
    rest = rest_frames(measurement)
    return {s: frames[s][:3, :3] @ rest[s].T @ np.asarray(r, float) for s, r in bones.items()}


def _rotation(matrix):
    """The rotation nearest a 3x3 (an armature's scale taken out)."""
    u, _, vt = np.linalg.svd(np.asarray(matrix, float)[:3, :3])
    return u @ vt


def current_angles(model: HandModel, measurement: CharacterMeasurement, wrist, rest: dict, posed: dict):
    """The solver angles (within the limits) whose segment frames come nearest the character's
    current pose, the inverse of `bone_rotations`: `rest` and `posed` map a segment to its
    bone's rest and current world matrices (3x3 or 4x4), `wrist` is the hand frame now. A pose
    the solver's joints cannot take (a twisted finger) comes back as the nearest one they can."""
    from scipy.optimize import least_squares

    to_hand = np.asarray(wrist, float)[:3, :3].T
    frames = rest_frames(measurement)
    wanted = {s: to_hand @ _rotation(posed[s]) @ _rotation(rest[s]).T @ frames[s] for s in posed}

    def residual(q):
        pose = forward_kinematics(model, q)
        return np.concatenate([(pose.frames[s][:3, :3] - w).ravel() for s, w in wanted.items()])

    lo, hi = model.limits[:, 0], model.limits[:, 1]
    start = np.clip(np.zeros(len(lo)), lo + 1e-3, hi - 1e-3)  # inside: a start on a bound can stall there
    return least_squares(residual, start, bounds=(lo, hi), xtol=1e-12, ftol=1e-12, gtol=1e-12).x
