"""The hand's display skin: one smooth closed mesh over the capsules, with bone weights.

The surface is the zero level of a smooth union of the model's capsules: each digit's phalanges
joined by a small fillet (the joints); the fingers' metacarpals joined by a large one (the palm,
its hypothenar side the little finger's metacarpal); the thumb's metacarpal (the thenar
eminence) and a slab across the first web space, from it to the index knuckle, joined to the
palm by a smaller one; and the digits joined to the palm by a web-sized fillet (the webs between
the fingers). A smooth minimum only grows the union, and only where two parts come within the
fillet size of each other, so over each phalanx's pad the skin is the capsule itself: what the
planner measures is what is rendered.

It is built with the fingers spread (in the rest pose the middle, ring and little capsules
touch, and one surface over them would web them to their tips), weighted there, and carried
back to the rest pose by undoing the dual-quaternion skinning Blender's Preserve Volume applies.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from . import disk_cache, implicit
from .kinematics import SEGMENTS, forward_kinematics, segment_radius
from .model import DOF_INDEX, FINGERS, HandModel

# Degrees: enough spread for a gap of a few cells between neighbouring fingers' capsules.
SPREAD_POSE = {"index_abd": -10.0, "ring_abd": 8.0, "little_abd": 18.0}
PALM_SEGMENTS = tuple(f"{f}_metacarpal" for f in FINGERS)
# Sizes as fractions of the middle finger's proximal radius, so a hand of any size looks the same.
CELL, JOINT_FILLET, PALM_FILLET, THENAR_FILLET, WEB_FILLET = 0.22, 0.3, 1.0, 0.5, 0.7
THUMB_WEB_RADIUS = 0.5  # half the thickness of the web between the thumb and the index
WEIGHT_BAND, OVERHANG = 0.5, 1.0  # weights fade over this band; a bone reaches past its ends this much less
# The thumb's base turns the web by up to a right angle: between the thumb's metacarpal and the
# palm's, weights fade over a wider band.
THUMB_BASE_BAND = 1.5
MAX_INFLUENCES = 4


@dataclass(frozen=True)
class HandMesh:
    verts: np.ndarray     # (n, 3) in H of the model's side, rest pose
    faces: np.ndarray     # (m, 4) quads, outward facing
    weights: np.ndarray   # (n, len(SEGMENTS)) each row sums to 1, at most MAX_INFLUENCES nonzero
    nail: np.ndarray      # (m,) True for the faces of the nails


def spread_angles(model: HandModel):
    q = model.zero_pose()
    for dof, degrees in SPREAD_POSE.items():
        q[DOF_INDEX[dof]] = np.radians(degrees)
    return q


def _parts(model, q):
    """(head, tail, radius) by segment at joint angles q, plus the thumb web: a slab on the triangle
    of the thumb's carpometacarpal and metacarpophalangeal joints and the index knuckle."""
    pose = forward_kinematics(model, q)
    parts = {s: (pose.head(s), pose.tail(s), segment_radius(model, s)) for s in SEGMENTS}
    head, tail, _ = parts["thumb_metacarpal"]
    unit = segment_radius(model, "middle_proximal")
    web = (head, tail, pose.head("index_proximal"), THUMB_WEB_RADIUS * unit)
    return parts, web, unit


def hand_field(model: HandModel, q, grid):
    """The skin's signed distance (negative inside) on the points of `grid` (an implicit.Grid),
    in H at joint angles q; where the grid leaves a shape out, it is far."""
    parts, web, unit = _parts(model, q)
    # A capsule is left out where it is further than this from every point that could blend with it.
    palm_reach, digit_reach = 1.25 * PALM_FILLET * unit, 1.25 * WEB_FILLET * unit
    far = 10.0 * palm_reach
    palm = np.full(grid.shape, far)
    for s in PALM_SEGMENTS:
        index, d = grid.capsule(*parts[s], palm_reach)
        palm[index] = implicit.smooth_min(palm[index], d, PALM_FILLET * unit)
    # The thenar side joins the palm with a smaller fillet: the index metacarpal's pad is near.
    for index, d in (grid.capsule(*parts["thumb_metacarpal"], palm_reach), grid.triangle(*web, palm_reach)):
        palm[index] = implicit.smooth_min(palm[index], d, THENAR_FILLET * unit)
    fingers = np.full(grid.shape, far)
    for digit in ("thumb",) + FINGERS:
        chain = np.full(grid.shape, far)
        for s in SEGMENTS:
            if s.startswith(digit + "_") and not s.endswith("_metacarpal"):
                index, d = grid.capsule(*parts[s], digit_reach)
                chain[index] = implicit.smooth_min(chain[index], d, JOINT_FILLET * unit)
        fingers = np.minimum(fingers, chain)
    return implicit.smooth_min(palm, fingers, WEB_FILLET * unit)


def _mesh(model, q):
    """Surface-nets quads of the skin at joint angles q, on a grid around its capsules."""
    parts, _, unit = _parts(model, q)
    ends = np.array([p[i] for p in parts.values() for i in (0, 1)])
    margin = max(p[2] for p in parts.values()) + (0.25 * PALM_FILLET + 3 * CELL) * unit
    grid = implicit.Grid(ends.min(axis=0) - margin, ends.max(axis=0) + margin, CELL * unit)
    values = hand_field(model, q, grid)
    verts, quads = implicit.surface_nets(values, grid.origin, grid.cell)
    return implicit.project(verts, values, grid.origin, grid.cell), quads, parts, unit


def _segment_gaps(points, parts):
    """(n, S) each point's distance outside each capsule, plus how far it lies past the segment's ends."""
    out = np.empty((len(points), len(SEGMENTS)))
    for i, s in enumerate(SEGMENTS):
        head, tail, radius = parts[s]
        axis = tail - head
        length = np.linalg.norm(axis)
        t = (points - head) @ axis / (length * length)
        overhang = np.maximum(np.maximum(-t, t - 1.0), 0.0) * length
        out[:, i] = implicit.capsule_distance(points, head, tail, radius) + OVERHANG * overhang
    return out


def bone_weights(points, parts, unit):
    """(n, S) weights of points by their distance to each bone's capsule, fading over WEIGHT_BAND:
    a point well inside one bone's reach is that bone's alone, so mid-segment the skin is rigid."""
    gaps = _segment_gaps(points, parts)
    nearest = gaps.argmin(axis=1)
    thumb, palm = SEGMENTS.index("thumb_metacarpal"), [SEGMENTS.index(s) for s in PALM_SEGMENTS]
    band = np.full(gaps.shape, WEIGHT_BAND)
    band[np.isin(nearest, palm), thumb] = THUMB_BASE_BAND
    band[np.ix_(nearest == thumb, palm)] = THUMB_BASE_BAND
    w = np.clip(1.0 - (gaps - gaps.min(axis=1, keepdims=True)) / (band * unit), 0.0, None) ** 2
    if w.shape[1] > MAX_INFLUENCES:
        weakest = np.argsort(w, axis=1)[:, :-MAX_INFLUENCES]
        np.put_along_axis(w, weakest, 0.0, axis=1)
    return w / w.sum(axis=1, keepdims=True)


def _quaternion(m):
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (3, 3)."""
    w = np.sqrt(max(0.0, 1.0 + np.trace(m))) / 2
    x = np.copysign(np.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return np.array([w, x, y, z])


def _qmul(a, b):
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def _rotation(q):
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def dual_quaternion_unskin(points, weights, transforms):
    """The rest positions that dual-quaternion skinning with `weights` and bone `transforms`
    (S, 4, 4), rigid, moves to `points`: each point's blended transform is rigid, so it inverts."""
    real = np.array([_quaternion(t[:3, :3]) for t in transforms])
    dual = 0.5 * _qmul(np.column_stack([np.zeros(len(transforms)), transforms[:, :3, 3]]), real)
    r, d = weights @ real, weights @ dual
    norm = np.linalg.norm(r, axis=1, keepdims=True)
    r, d = r / norm, d / norm
    conj = r * np.array([1.0, -1.0, -1.0, -1.0])
    t = 2.0 * _qmul(d, conj)[:, 1:]
    return np.einsum("nji,nj->ni", _rotation(r), points - t)


def _nails(verts, faces, model, rest):
    """Faces on the back of each distal phalanx, from a third of its length to past its tip."""
    centre = verts[faces].mean(axis=1)
    nail = np.zeros(len(faces), dtype=bool)
    for digit in ("thumb",) + FINGERS:
        s = f"{digit}_distal"
        frame = rest.frames[s]
        local = (centre - frame[:3, 3]) @ frame[:3, :3]
        length, radius = np.linalg.norm(rest.tail(s) - rest.head(s)), segment_radius(model, s)
        nail |= ((local[:, 0] > length / 3) & (local[:, 0] < length + 0.5 * radius)
                 & (local[:, 1] < -0.35 * radius) & (np.abs(local[:, 2]) < 0.7 * radius))
    return nail


def _build(model):
    spread = spread_angles(model)
    verts, faces, parts, unit = _mesh(model, spread)
    weights = bone_weights(verts, parts, unit)
    rest, posed = forward_kinematics(model, model.zero_pose()), forward_kinematics(model, spread)
    transforms = np.array([posed.frames[s] @ np.linalg.inv(rest.frames[s]) for s in SEGMENTS])
    verts = dual_quaternion_unskin(verts, weights, transforms)
    return HandMesh(verts, faces, weights, _nails(verts, faces, model, rest))


def _stored_or_built(model):
    """The mesh from the solver's disk cache, or built (0.15 s, each Blender session's and batch
    worker's first hand) and stored."""
    fields = [f.name for f in dataclasses.fields(HandMesh)]
    stored = disk_cache.load(model, "SKIN")
    if stored is not None and set(stored) == set(fields):
        return HandMesh(**stored)
    mesh = _build(model)
    disk_cache.save(model, "SKIN", {name: getattr(mesh, name) for name in fields})
    return mesh


def _geometry_key(model):
    """Every number of the model the mesh depends on (not its limits or couplings)."""
    numbers = [model.hand_length, model.palm_half_thickness, model.thumb.tr_offset, *model.thumb.lengths,
               *model.thumb.radii, *model.thumb.cmc, *model.thumb.base_rotation.ravel()]
    for f in FINGERS:
        finger = model.fingers[f]
        numbers += [*finger.metacarpal_base, *finger.mcp, *finger.lengths, *finger.radii]
    return np.array(numbers, dtype=float).tobytes()


_MESHES: dict = {}
_MAX_CACHED = 8


def hand_mesh(model: HandModel) -> HandMesh:
    """The skin mesh of `model` in its rest pose, with its bone weights (SEGMENTS order). The
    left hand's is the right hand's mirror image, as its rig is; each shape is built once."""
    key = _geometry_key(model)
    if key not in _MESHES:
        if len(_MESHES) >= _MAX_CACHED:
            del _MESHES[next(iter(_MESHES))]
        right = _stored_or_built(dataclasses.replace(model, side="RIGHT"))
        for array in (right.verts, right.faces, right.weights, right.nail):
            array.setflags(write=False)
        _MESHES[key] = right
    right = _MESHES[key]
    if model.side == "RIGHT":
        return right
    # Mirroring turns the faces inside out: reverse their winding.
    return HandMesh(right.verts * np.array([1.0, 1.0, -1.0]), right.faces[:, ::-1], right.weights, right.nail)
