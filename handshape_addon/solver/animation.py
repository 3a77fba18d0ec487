"""The reach-to-grasp as keyframes (SPEC section 5), planned and checked bpy-free.

From the initial pose (joints at 0, the wrist where it stands) the wrist travels to a
stand-off behind the grasp while the digits take the grasp's shape; they open to a peak
aperture wider than the object about two thirds of the way; the wrist then moves straight along the approach
direction into place and the digits close onto their contacts. When the straight transport
would cut through the object, a via pose takes the hand around it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry_ops import axis_points, distance_to_box, transform_points
from .kinematics import capsules
from .model import DOF_INDEX
from .tolerances import PATH_CLEARANCE
from .wrap import preshape

SAMPLES_PER_SEGMENT = 12


@dataclass
class Key:
    frame: int
    angles: np.ndarray   # (n_dof,) radians
    wrist: np.ndarray    # (4, 4) armature space


def _translated(wrist, offset):
    w = wrist.copy()
    w[:3, 3] += offset
    return w


def quaternion_of(m):
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix: from its largest component
    (Shepperd), so a half turn, whose matrix is symmetric, keeps its axis."""
    r = m[:3, :3]
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    k = int(np.argmax([trace, r[0, 0], r[1, 1], r[2, 2]]))
    if k == 0:
        q = np.array([1 + trace, r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    elif k == 1:
        q = np.array([r[2, 1] - r[1, 2], 1 + r[0, 0] - r[1, 1] - r[2, 2], r[0, 1] + r[1, 0], r[0, 2] + r[2, 0]])
    elif k == 2:
        q = np.array([r[0, 2] - r[2, 0], r[0, 1] + r[1, 0], 1 + r[1, 1] - r[0, 0] - r[2, 2], r[1, 2] + r[2, 1]])
    else:
        q = np.array([r[1, 0] - r[0, 1], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], 1 + r[2, 2] - r[0, 0] - r[1, 1]])
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def _matrix(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def interpolate(a: Key, b: Key, t):
    """Poses between two keys (linear angles and position, normalised quaternion blend)."""
    t = np.asarray(t, float)
    angles = a.angles + t[:, None] * (b.angles - a.angles)
    qa, qb = quaternion_of(a.wrist), quaternion_of(b.wrist)
    if np.dot(qa, qb) < 0:
        qb = -qb
    wrists = np.zeros((len(t), 4, 4))
    for i, ti in enumerate(t):
        wrists[i, :3, :3] = _matrix((1 - ti) * qa + ti * qb)
    wrists[:, :3, 3] = a.wrist[:3, 3] + t[:, None] * (b.wrist[:3, 3] - a.wrist[:3, 3])
    wrists[:, 3, 3] = 1.0
    return angles, wrists


def penetration(model, surface, angles, wrists, samples=5):
    """Deepest skin penetration (metres, >= 0) of each pose (N,).

    Only axis points within their skin radius of the object's bounding box are looked up: the
    object's solid lies inside its box (outside a mesh's convex hull the winding number is
    below one half), so a point farther out cannot take its skin into it, and each query of a
    mesh is a tree search (the reach's poses are mostly far from the object)."""
    heads, tails, radii = capsules(model, angles)
    t = np.linspace(0, 1, samples)
    pts = axis_points(heads, tails, t)
    world = transform_points(wrists[:, None, None], pts)                 # (N, S, T, 3)
    reach = np.broadcast_to(radii[:, None], world.shape[:-1])
    bounds = getattr(surface, "bounds", None)
    if bounds is None:
        near = np.ones(world.shape[:-1], bool)
    else:
        near = distance_to_box(world, bounds) <= reach
    depth = np.zeros(world.shape[:-1])
    if near.any():
        depth[near] = np.maximum(0.0, reach[near] - surface.sdf(world[near]))
    return depth.max(axis=(1, 2))


def segment_clear(model, surface, a: Key, b: Key, margin=0.0):
    angles, wrists = interpolate(a, b, np.linspace(0, 1, SAMPLES_PER_SEGMENT))
    return penetration(model, surface, angles, wrists).max() <= max(0.0, PATH_CLEARANCE - margin) + 1e-12


PEAK = 2 / 3   # the digits are widest open this far through a reach or a closing (Jeannerod)


def _at(frame_start, frame_end):
    """The frame a fraction of the way through the range."""
    return lambda fraction: frame_start + int(round(fraction * (frame_end - frame_start)))


def _deepest(model, surface, keys, frame_start, frame_end, what):
    """The deepest penetration (metres) at every frame between the keys, which must fall on
    distinct frames in order for the keys to mean anything."""
    frames = [k.frame for k in keys]
    if len(set(frames)) != len(frames):
        raise ValueError(f"frame range {frame_start}-{frame_end} is too short for the {len(keys)} keys of {what}")
    worst = 0.0
    for a, b in zip(keys, keys[1:]):
        ang, wr = interpolate(a, b, np.linspace(0, 1, max(2, b.frame - a.frame + 1)))
        worst = max(worst, float(penetration(model, surface, ang, wr).max()))
    return worst


def reach_keys(model, surface, angles, open_angles, wrist, approach, standoff, frame_start, frame_end,
               start_wrist=None):
    """Keys of the reach and the closing, and the deepest penetration along them (metres)."""
    start_wrist = np.eye(4) if start_wrist is None else start_wrist
    frame = _at(frame_start, frame_end)
    back = -np.asarray(approach, float) * standoff
    rest = Key(frame_start, np.zeros(len(angles)), start_wrist)
    keys_tail = [
        # At the stand-off the hand already has the grasp's shape; it then opens to the
        # peak aperture and closes again onto the object (reach-to-grasp, Jeannerod).
        Key(frame(0.5), angles, _translated(wrist, back)),
        Key(frame(PEAK), open_angles, _translated(wrist, 0.5 * back)),
        Key(frame(0.85), open_angles, wrist),
        Key(frame_end, angles, wrist),
    ]
    keys = [rest] + keys_tail
    if not segment_clear(model, surface, rest, keys_tail[0], margin=1e-3):
        via = _via(model, surface, rest, keys_tail[0], frame(0.25))
        if via is not None:
            keys = [rest, via] + keys_tail
    return keys, _deepest(model, surface, keys, frame_start, frame_end, "a reach")


def closing_keys(model, surface, start_angles, angles, open_angles, wrist, frame_start, frame_end):
    """Keys of the digits alone closing onto a grasp with the hand frame kept at `wrist` (a
    character's Animate, wrist KEEP: the hand's travel is the animator's), and the deepest
    penetration along them (metres): from `start_angles` the digits open to the grasp's peak
    aperture two thirds of the way, as in the reach, then close onto the contacts."""
    frame = _at(frame_start, frame_end)
    keys = [Key(frame_start, np.asarray(start_angles, float), wrist), Key(frame(PEAK), open_angles, wrist),
            Key(frame_end, angles, wrist)]
    return keys, _deepest(model, surface, keys, frame_start, frame_end, "a closing")


def _via(model, surface, rest, standoff_key, frame):
    """A pose beside the object that both halves of the transport can reach without touching it."""
    com, size = surface.centre_of_mass, surface.torque_scale
    start, end = rest.wrist[:3, 3], standoff_key.wrist[:3, 3]
    reach = max(np.linalg.norm(start - com), np.linalg.norm(end - com), size + 0.12)
    mid = 0.5 * (rest.angles + standoff_key.angles)
    directions = [start + end - 2 * com] + [s * e for e in np.eye(3) for s in (1, -1)]
    for d in directions:
        norm = np.linalg.norm(d)
        if norm < 1e-9:
            continue
        w = standoff_key.wrist.copy()
        w[:3, 3] = com + d / norm * reach
        via = Key(frame, mid, w)
        if segment_clear(model, surface, rest, via, 1e-3) and segment_clear(model, surface, via, standoff_key, 1e-3):
            return via
    return None


WRAP_ARRIVAL = 0.3   # the wrap's approach takes this fraction of the frame range, the closing the rest


def wrap_keys(model, result, frame_start, frame_end):
    """The wrap as keys (SPEC 4 and 5): the approach with the thumb preshaped, then one key
    per closing stop, each joint closing after the one before, as the wrap found them."""
    q = preshape(model) if result.start_angles is None else np.array(result.start_angles, dtype=float)
    span = frame_end - frame_start
    arrive = frame_start + int(round(WRAP_ARRIVAL * span))
    keys = [Key(frame_start, q.copy(), result.start_wrist), Key(arrive, q.copy(), result.wrist)]
    closing = span - (arrive - frame_start)
    for k, (dof, angle, _) in enumerate(result.stops):
        q[DOF_INDEX[dof]] = angle
        keys.append(Key(arrive + int(round((k + 1) * closing / len(result.stops))), q.copy(), result.wrist))
    return keys
