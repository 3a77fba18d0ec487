"""Forward kinematics of the hand model (thesis section 3.3), vectorised over poses.

Every segment has a frame in H (see `model`): its origin at the joint where the segment
starts (the bone head), x along the segment toward the next joint, z the flexion axis
(pointing toward the thumb side on the right hand), y the palmar side. The segment's tail
is the frame origin plus its length along x. The left hand is the mirror image in z:
its frames are M F M with M = diag(1, 1, -1), which keeps them right-handed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import DOF_INDEX, FINGERS, HandModel

FINGER_SEGMENTS = ("metacarpal", "proximal", "middle", "distal")
THUMB_SEGMENTS = ("metacarpal", "proximal", "distal")
SEGMENTS = tuple(f"thumb_{s}" for s in THUMB_SEGMENTS) + tuple(
    f"{f}_{s}" for f in FINGERS for s in FINGER_SEGMENTS
)

# Thesis D^0_TR and D^TR_TM at zero angle: the changes of axes in front of their z rotations.
THESIS_TR_AXES = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
THESIS_TM_AXES = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
_MIRROR = np.diag([1.0, 1.0, -1.0, 1.0])
# M F M for the diagonal M above is F with the signs of its z row and z column flipped: an
# elementwise product, exact, instead of two stacked 4x4 products per frame.
_MIRROR_SIGNS = np.outer(np.diag(_MIRROR), np.diag(_MIRROR))


def _rot(angle, axis):
    """Homogeneous rotations (..., 4, 4) about a coordinate axis by `angle` (...)."""
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros(angle.shape + (4, 4))
    m[..., 3, 3] = 1.0
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    k = 3 - i - j
    m[..., k, k] = 1.0
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    return m


def _fixed(rotation=None, translation=None):
    m = np.eye(4)
    if rotation is not None:
        m[:3, :3] = rotation
    if translation is not None:
        m[:3, 3] = translation
    return m


def _along_x(length):
    return _fixed(translation=(length, 0.0, 0.0))


def metacarpal_frame(base, head):
    """Fixed frame of a finger metacarpal: x from its base to the MCP, z as close to H's z."""
    x = (head - base) / np.linalg.norm(head - base)
    z = np.array([0.0, 0.0, 1.0]) - x[2] * x
    z /= np.linalg.norm(z)
    return _fixed(np.column_stack([x, np.cross(z, x), z]), base)


_METACARPAL_CACHE: dict = {}


def _metacarpal_frame_cached(base, head):
    """metacarpal_frame of constant model points, computed once per pair (read-only)."""
    key = (np.asarray(base, float).tobytes(), np.asarray(head, float).tobytes())
    frame = _METACARPAL_CACHE.get(key)
    if frame is None:
        frame = metacarpal_frame(np.asarray(base, float), np.asarray(head, float))
        frame.setflags(write=False)
        _METACARPAL_CACHE[key] = frame
    return frame


@dataclass
class HandPose:
    """Frames of every segment for a batch of poses, in H of the model's side."""

    model: HandModel
    frames: dict  # segment name -> (..., 4, 4)

    def head(self, segment):
        return self.frames[segment][..., :3, 3]

    def tail(self, segment):
        f = self.frames[segment]
        return f[..., :3, 3] + segment_length(self.model, segment) * f[..., :3, 0]

    def fingertip(self, digit):
        return self.tail(f"{digit}_distal")


def segment_length(model: HandModel, segment: str) -> float:
    digit, part = segment.split("_", 1)
    if digit == "thumb":
        return model.thumb.lengths[THUMB_SEGMENTS.index(part)]
    f = model.fingers[digit]
    if part == "metacarpal":
        return float(np.linalg.norm(f.mcp - f.metacarpal_base))
    return f.lengths[FINGER_SEGMENTS.index(part) - 1]


def segment_radius(model: HandModel, segment: str) -> float:
    digit, part = segment.split("_", 1)
    if digit == "thumb":
        return model.thumb.radii[THUMB_SEGMENTS.index(part)]
    return model.fingers[digit].radii[FINGER_SEGMENTS.index(part)]


def finger_frames(model: HandModel, finger: str, q, with_metacarpal=True):
    """Right-hand frames of one finger (thesis 3.3.2, fingers offset along z)."""
    f = model.fingers[finger]
    abd, mcp, pip, dip = (q[..., DOF_INDEX[f"{finger}_{d}"]] for d in ("abd", "mcp", "pip", "dip"))
    proximal = _fixed(translation=f.mcp) @ _rot(abd, "y") @ _rot(mcp, "z")
    middle = proximal @ _along_x(f.lengths[0]) @ _rot(pip, "z")
    distal = middle @ _along_x(f.lengths[1]) @ _rot(dip, "z")
    frames = {f"{finger}_proximal": proximal, f"{finger}_middle": middle, f"{finger}_distal": distal}
    if with_metacarpal:
        frames[f"{finger}_metacarpal"] = np.broadcast_to(_metacarpal_frame_cached(f.metacarpal_base, f.mcp),
                                                         q.shape[:-1] + (4, 4))
    return frames


def finger_distal_axis(model: HandModel, finger: str, abd, mcp, pip, dip, t):
    """Points (..., T, 3) in H at fractions `t` (T,) along a finger's distal axis, for its joint
    angles (...): `finger_frames`' chain in closed form. A finger flexes in one plane turned by
    its abduction, so three sums of angles replace six 4x4 products per pose, which on the
    closing's grids of thousands of poses cost more than everything else a pose needs."""
    f = model.fingers[finger]
    first, second = mcp + pip, mcp + pip + dip
    along_t = f.lengths[2] * np.asarray(t, float)
    # In the flexion plane: x along the finger at zero flexion, y palmar.
    x = (f.lengths[0] * np.cos(mcp) + f.lengths[1] * np.cos(first))[..., None] + np.cos(second)[..., None] * along_t
    y = (f.lengths[0] * np.sin(mcp) + f.lengths[1] * np.sin(first))[..., None] + np.sin(second)[..., None] * along_t
    ca, sa = np.cos(abd)[..., None], np.sin(abd)[..., None]
    z = -sa * x
    if model.side == "LEFT":
        return np.stack([ca * x + f.mcp[0], y + f.mcp[1], -(z + f.mcp[2])], -1)
    return np.stack([ca * x + f.mcp[0], y + f.mcp[1], z + f.mcp[2]], -1)


def thumb_frames(model: HandModel, q, tr_offset=None):
    """Right-hand frames of the thumb (thesis 3.3.1, D_MCP^TM as a proper rotation)."""
    t = model.thumb
    tr, tm, mcp, tw, ip = (q[..., DOF_INDEX[f"thumb_{d}"]] for d in ("tr", "tm", "mcp", "tw", "ip"))
    offset = t.tr_offset if tr_offset is None else tr_offset
    base = _fixed(t.base_rotation, t.cmc)
    roll = base @ _fixed(THESIS_TR_AXES) @ _rot(tr, "z")
    metacarpal = roll @ _along_x(offset) @ _fixed(THESIS_TM_AXES) @ _rot(tm, "z")
    proximal = metacarpal @ _along_x(t.lengths[0]) @ _rot(tw, "x") @ _rot(mcp, "z")
    distal = proximal @ _along_x(t.lengths[1]) @ _rot(ip, "z")
    return {"thumb_metacarpal": metacarpal, "thumb_proximal": proximal, "thumb_distal": distal}


def digit_frames(model: HandModel, digit: str, angles):
    """Frames of one digit's moving segments (its kinematics only), in H of the model's side."""
    q = np.asarray(angles, dtype=float)
    frames = thumb_frames(model, q) if digit == "thumb" else finger_frames(model, digit, q, with_metacarpal=False)
    if model.side == "LEFT":
        frames = {k: v * _MIRROR_SIGNS for k, v in frames.items()}
    return frames


def forward_kinematics(model: HandModel, angles) -> HandPose:
    """Frames of all segments for joint angles (..., n_dof) in radians, order DOF_NAMES."""
    q = np.asarray(angles, dtype=float)
    frames = thumb_frames(model, q)
    for finger in FINGERS:
        frames.update(finger_frames(model, finger, q))
    if model.side == "LEFT":
        frames = {k: v * _MIRROR_SIGNS for k, v in frames.items()}
    return HandPose(model, {s: frames[s] for s in SEGMENTS})


def capsules(model: HandModel, angles):
    """Skin capsules (heads (..., S, 3), tails (..., S, 3), radii (S,)) in SEGMENTS order."""
    return pose_capsules(forward_kinematics(model, angles))


def pose_capsules(pose: HandPose):
    """`capsules` of a pose already computed: (heads, tails, radii) in SEGMENTS order."""
    model = pose.model
    heads = np.stack([pose.head(s) for s in SEGMENTS], axis=-2)
    tails = np.stack([pose.tail(s) for s in SEGMENTS], axis=-2)
    radii = np.array([segment_radius(model, s) for s in SEGMENTS])
    return heads, tails, radii


def digit_world_segments(model: HandModel, digit: str, angles, wrist, segments=None):
    """(heads, tails) (..., K, 3) of one digit's segments (its moving ones by default) placed
    by `wrist` (world from H): the digit's own kinematics only, not the whole hand's."""
    frames = digit_frames(model, digit, angles)
    segments = list(frames) if segments is None else segments
    heads, tails = [], []
    for seg in segments:
        w = wrist @ frames[seg]
        heads.append(w[..., :3, 3])
        tails.append(w[..., :3, 3] + segment_length(model, seg) * w[..., :3, 0])
    return np.stack(heads, -2), np.stack(tails, -2)
