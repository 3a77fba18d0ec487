"""The planner's shared vocabulary: which digits each grasp uses, where on a digit it touches,
and the hand-frame helpers every stage needs.
"""
from __future__ import annotations

import numpy as np

from ..kinematics import SEGMENTS, segment_length
from ..model import DOF_INDEX

GRASPS = {
    "PINCH": ("thumb", "index"),
    "TRIPOD": ("thumb", "index", "middle"),
    "FIVE_FINGER": ("thumb", "index", "middle", "ring", "little"),
    "LATERAL": ("thumb", "index"),
}
PAD_S = (0.3, 0.45, 0.6, 0.75, 0.9)           # contact along the distal phalanx (fraction of its length)
# Along the index middle phalanx for the key pinch: its distal part, where a pitched phalanx
# meets a face (templates.LATERAL_KINDS: the 2-degree kind opposes the thumb at the middle one).
LATERAL_S = (0.6, 0.75, 0.9)
THUMB_TILTS = np.radians([0.0, -10.0, 10.0, -20.0, 20.0])
SAMPLES_PER_SEGMENT = 9
MIRROR = np.array([1.0, 1.0, -1.0])
SEGMENT_INDEX = {s: i for i, s in enumerate(SEGMENTS)}
SEGMENT_DIGIT = np.array([s.split("_")[0] for s in SEGMENTS])
AXIS_T = np.linspace(0, 1, SAMPLES_PER_SEGMENT)
CLEARANCE = 0.5e-3  # extra room for the other phalanges: their gaps are sampled, not exact
# In a key pinch the object lies along the side of the whole index: its proximal and distal
# phalanges may touch the face the middle one presses on (LATERAL_PITCH keeps them within a
# millimetre of it), only not sink into it by more than half the penetration tolerance.
LATERAL_CLEARANCE = -0.5e-3


def finger_columns(finger):
    return [DOF_INDEX[f"{finger}_{d}"] for d in ("abd", "mcp", "pip", "dip")]


THUMB_COLUMNS = [DOF_INDEX[f"thumb_{d}"] for d in ("tr", "tm", "mcp", "tw", "ip")]


def contact_segment(grasp, digit):
    return "index_middle" if (grasp == "LATERAL" and digit == "index") else f"{digit}_distal"


def contact_frames(model, grasp, pose, digit, s):
    """(axis point, outward pad direction) of a digit's contact segment, in H."""
    if grasp == "LATERAL" and digit == "index":
        f = pose.frames["index_middle"]
        radial = model.mirror * f[..., :3, 2]
        return f[..., :3, 3] + s * segment_length(model, "index_middle") * f[..., :3, 0], radial
    f = pose.frames[f"{digit}_distal"]
    return f[..., :3, 3] + s * segment_length(model, f"{digit}_distal") * f[..., :3, 0], f[..., :3, 1]


def to_right(model, v):
    return v * MIRROR if model.side == "LEFT" else v


def rigid_inverse(wrist):
    inv = np.zeros_like(wrist)
    rt = np.swapaxes(wrist[..., :3, :3], -1, -2)
    inv[..., :3, :3] = rt
    inv[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, wrist[..., :3, 3])
    inv[..., 3, 3] = 1.0
    return inv
