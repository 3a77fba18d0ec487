"""How the hand model becomes Blender bones: names, rest matrices and the DOF map.

bpy-free so it can be tested alone; `rig.py` turns these specs into an armature.

Blender's bone axes are the solver frame's axes permuted: bone Y (head to tail) is the
segment's x, bone X is the flexion axis z, bone Z the palmar axis y, so a bone's rest
matrix in armature space is `frame @ BONE_AXES`. The left hand's frames are mirrored as
M F M (see `kinematics`), which makes its local rotations those of the right hand with Y
and Z negated: exactly Blender's X-mirror convention, so Paste Pose Flipped works.

DOF_CHANNELS is the one map from a DOF to (segment, Euler channel, sign kind):
    f_abd      -> {f}_proximal   Z  (+ on the right hand, - on the left)
    f_mcp      -> {f}_proximal   X  (+)
    f_pip      -> {f}_middle     X  (+)
    f_dip      -> {f}_distal     X  (+)
    thumb_tr   -> thumb_metacarpal Z (- on the right hand, + on the left)
    thumb_tm   -> thumb_metacarpal X (+)
    thumb_mcp  -> thumb_proximal X  (+)
    thumb_tw   -> thumb_proximal Y  (+ on the right hand, - on the left)
    thumb_ip   -> thumb_distal   X  (+)
The rotation modes make each bone's Euler order the chain's order of rotations:
XYZ means Z(abd) @ X(mcp) for a finger MCP and Z(-tr) @ X(tm) for the thumb CMC;
XZY means Y(tw) @ X(mcp) for the thumb MCP.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import FINGER_SEGMENTS, SEGMENTS, THUMB_SEGMENTS, forward_kinematics, segment_length, segment_radius
from .model import DIGITS, DOF_INDEX, DOF_NAMES, FINGERS, HandModel

BONE_AXES = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
ROOT = "hand"

DOF_CHANNELS = {}
for _f in FINGERS:
    DOF_CHANNELS[f"{_f}_abd"] = (f"{_f}_proximal", 2, "mirror")
    DOF_CHANNELS[f"{_f}_mcp"] = (f"{_f}_proximal", 0, "flex")
    DOF_CHANNELS[f"{_f}_pip"] = (f"{_f}_middle", 0, "flex")
    DOF_CHANNELS[f"{_f}_dip"] = (f"{_f}_distal", 0, "flex")
DOF_CHANNELS.update({
    "thumb_tr": ("thumb_metacarpal", 2, "antimirror"),
    "thumb_tm": ("thumb_metacarpal", 0, "flex"),
    "thumb_mcp": ("thumb_proximal", 0, "flex"),
    "thumb_tw": ("thumb_proximal", 1, "mirror"),
    "thumb_ip": ("thumb_distal", 0, "flex"),
})
ROTATION_MODES = {"thumb_proximal": "XZY"}  # every other bone: XYZ


def suffix(side):
    return ".R" if side == "RIGHT" else ".L"


def bone_name(segment, side):
    return segment + suffix(side)


def dof_channel(dof, side):
    """(bone name, Euler channel 0/1/2, sign) that carries `dof` on a hand of `side`."""
    segment, channel, kind = DOF_CHANNELS[dof]
    mirror = 1.0 if side == "RIGHT" else -1.0
    sign = {"flex": 1.0, "mirror": mirror, "antimirror": -mirror}[kind]
    return bone_name(segment, side), channel, sign


def digit_of(segment):
    return segment.split("_", 1)[0]


@dataclass(frozen=True)
class BoneSpec:
    name: str
    segment: str              # solver segment name, or ROOT
    parent: str | None        # bone name
    connected: bool
    head: np.ndarray          # (3,) armature space = H
    matrix: np.ndarray        # (3, 3) rest axes (columns X, Y, Z) in armature space
    length: float
    radius: float | None      # skin radius for deforming bones
    digit: str | None
    rotation_mode: str
    locked: tuple             # Euler channels that never move
    limits: dict              # channel -> (lo, hi) radians, in channel units (signs applied)

    @property
    def tail(self):
        return self.head + self.length * self.matrix[:, 1]


def bone_specs(model: HandModel):
    """Bone specs for the whole hand, parents before children."""
    side = model.side
    pose = forward_kinematics(model, model.zero_pose())
    channels = {}  # segment -> {channel: (lo, hi)}
    for dof in DOF_NAMES:
        segment, channel, _ = DOF_CHANNELS[dof]
        _, _, sign = dof_channel(dof, side)
        lo, hi = model.limits[DOF_INDEX[dof]] * sign
        channels.setdefault(segment, {})[channel] = (min(lo, hi), max(lo, hi))

    palm_length = float(model.fingers["middle"].mcp[0])
    specs = [BoneSpec(bone_name(ROOT, side), ROOT, None, False, np.zeros(3), BONE_AXES.copy(), palm_length,
                      None, None, "QUATERNION", (), {})]
    for segment in SEGMENTS:
        digit = digit_of(segment)
        part = segment.split("_", 1)[1]
        order = THUMB_SEGMENTS if digit == "thumb" else FINGER_SEGMENTS
        i = order.index(part)
        parent = bone_name(ROOT if i == 0 else f"{digit}_{order[i - 1]}", side)
        limits = {c: channels.get(segment, {}).get(c, (0.0, 0.0)) for c in range(3)}
        locked = tuple(c for c in range(3) if c not in channels.get(segment, {}))
        frame = pose.frames[segment]
        specs.append(BoneSpec(
            name=bone_name(segment, side), segment=segment, parent=parent, connected=i > 0,
            head=frame[:3, 3].copy(), matrix=frame[:3, :3] @ BONE_AXES, length=segment_length(model, segment),
            radius=segment_radius(model, segment), digit=digit,
            rotation_mode=ROTATION_MODES.get(segment, "XYZ"), locked=locked, limits=limits))
    return specs


DIGIT_LABELS = {d: d.capitalize() for d in DIGITS}
