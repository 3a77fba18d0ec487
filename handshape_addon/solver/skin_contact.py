"""A grasp measured on a character's own skin (SPEC 12): the deformed mesh the user sees, not
the capsules the planner solves with.

    samples = skin_samples(vertices, triangles, weights, near=box)   # the posed skin, 1 mm apart
    found = measure_skin(samples, bones, contact_segments, object_surface.sdf)
    found.gaps["index_distal"]   # metres from that phalanx's skin to the object (< 0: inside)
    found.deepest                # how far the hand's skin sinks into the object (>= 0)
    found.failures()             # what breaks SPEC 3's limits, in words
    radii = recalibrated_radii(radii, found, capsule_gaps)   # capsules that sit where this skin sits

The capsules' radii are fitted to the skin along the middle of each segment (character_skin),
but a real finger is not a tube: its pad bulges, its tip tapers, its section is an ellipse.
So where a contact lands the skin can stand off the object or sink into it though the capsule
touches. Vertices alone would miss a face's middle on a coarse mesh, so every triangle is
sampled no sparser than SAMPLE_SPACING, with its corners' weights interpolated.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tolerances import GAP_TOL, PENETRATION_TOL, WRAP_CONTACT_TOL, WRAP_PENETRATION_TOL

SAMPLE_SPACING = 1e-3   # metres between skin samples: a millimetre, the contact tolerance
MIN_WEIGHT = 0.5        # a skin sample belongs to the bone that moves it at least this much
NEAR = 0.01             # only skin within this of the object's bounds can touch it
# A recalibrated radius stays within this factor of the fitted one: a skin measured far off
# the capsule says the grasp missed, not that the finger is that much thinner or thicker.
RECALIBRATION_LIMIT = 0.5


@dataclass(frozen=True)
class SkinSamples:
    points: np.ndarray      # (m, 3) world
    weights: dict           # bone -> (m,) interpolated vertex-group weight


def _lattice(k):
    """Barycentric coordinates (n, 3) of the points i/k, j/k of a triangle split k times a side."""
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    i, j = i[keep], j[keep]
    return np.column_stack([k - i - j, i, j]) / k


def skin_samples(vertices, triangles, weights, spacing=SAMPLE_SPACING, near=None) -> SkinSamples:
    """Points covering every triangle of a mesh no further apart than `spacing` (its corners
    included), each with the weights ({bone: (n,) per vertex}) its corners interpolate to. With
    `near` (a (2, 3) box), only the triangles that a bone of `weights` moves and that come
    within NEAR of the box: a body's mesh is mostly far from the hand and the object."""
    v = np.asarray(vertices, float).reshape(-1, 3)
    t = np.asarray(triangles, np.intp).reshape(-1, 3)
    if near is not None and len(t):
        moved = np.any([np.asarray(w) > 0.0 for w in weights.values()], axis=0) if weights else np.zeros(len(v), bool)
        lo, hi = np.asarray(near, float)
        corners = v[t]
        t = t[moved[t].any(axis=1) & np.all((corners.min(axis=1) <= hi + NEAR) & (corners.max(axis=1) >= lo - NEAR),
                                            axis=1)]
    if not len(t):
        return SkinSamples(np.zeros((0, 3)), {b: np.zeros(0) for b in weights})
    corners = v[t]
    longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
    splits = np.maximum(1, np.ceil(longest / spacing)).astype(int)
    points, which, bary = [], [], []
    for k in np.unique(splits):
        rows = np.flatnonzero(splits == k)
        b = _lattice(int(k))
        points.append(np.einsum("nc,tcd->tnd", b, corners[rows]).reshape(-1, 3))
        which.append(np.repeat(rows, len(b)))
        bary.append(np.tile(b, (len(rows), 1)))
    which, bary = np.concatenate(which), np.concatenate(bary)
    return SkinSamples(np.concatenate(points), {
        bone: np.einsum("nc,nc->n", np.asarray(w, float)[t[which]], bary) for bone, w in weights.items()})


@dataclass(frozen=True)
class SkinMeasure:
    nearest: dict        # segment -> signed distance (m) of its skin's sample nearest the object
    contacts: tuple      # the grasp's contact segments
    deepest: float       # how far the hand's skin sinks into the object (m, >= 0)
    deepest_segment: str | None
    meshes: tuple = ()   # the names of the meshes measured, for messages

    @property
    def gaps(self):
        """{contact segment: signed distance of its skin to the object} (inf: none of it is near)."""
        return {s: self.nearest.get(s, np.inf) for s in self.contacts}

    def failures(self, gap_tol=GAP_TOL, penetration_tol=PENETRATION_TOL):
        """What breaks the contact and penetration limits on the skin, in words."""
        out = [f"{s.replace('_', ' ')}'s skin is {g * 1000:.1f} mm off the object" if np.isfinite(g) else
               f"{s.replace('_', ' ')}'s skin is nowhere near the object"
               for s, g in self.gaps.items() if g > gap_tol]
        if self.deepest > penetration_tol:
            out.append(f"{self.deepest_segment.replace('_', ' ')}'s skin sinks {self.deepest * 1000:.1f} mm into it")
        return out

    def wrap_failures(self):
        """`failures` by SPEC 4's limits (a wrap's touching phalanges, its shallower penetration)."""
        return self.failures(WRAP_CONTACT_TOL, WRAP_PENETRATION_TOL)

    @property
    def ok(self):
        return not self.failures()

    @property
    def worst_gap(self):
        """The largest contact's distance off the object (m; nan without contacts)."""
        return max(self.gaps.values(), default=float("nan"))

    @property
    def miss(self):
        """The worst distance (m) by which the skin misses touching without sinking in."""
        return max([self.deepest] + [max(g, 0.0) for g in self.gaps.values()])


def measure_skin(samples: SkinSamples, bones: dict, contacts, signed_distance, bounds) -> SkinMeasure:
    """The posed skin against the object: `bones` maps each hand segment to the bone whose vertex
    group moves its skin, `contacts` are the grasp's contact segments, `signed_distance` the
    object's (negative inside), `bounds` its (2, 3) world box."""
    lo, hi = np.asarray(bounds, float)
    outside = np.maximum(np.maximum(lo - samples.points, samples.points - hi), 0.0)
    near = np.linalg.norm(outside, axis=1) <= NEAR
    owned = {s: samples.weights[b] >= MIN_WEIGHT for s, b in bones.items() if b in samples.weights}
    hand = near & np.any([w for w in owned.values()], axis=0) if owned else np.zeros(len(near), bool)
    distance = np.full(len(near), np.inf)
    if hand.any():
        distance[hand] = signed_distance(samples.points[hand])
    nearest = {s: float(distance[w].min()) for s, w in owned.items() if (w & hand).any()}
    k = int(np.argmin(distance)) if hand.any() else None
    deepest = max(0.0, -float(distance[k])) if k is not None else 0.0
    deepest_segment = None
    if deepest > 0.0:
        deepest_segment = max(owned, key=lambda s: samples.weights[bones[s]][k])
    return SkinMeasure(nearest, tuple(contacts), deepest, deepest_segment)


def recalibrated_radii(radii: dict, found: SkinMeasure, capsule_gaps: dict) -> dict:
    """Capsule radii that sit where the measured skin sits. A contact segment's radius grows or
    shrinks by what its skin's distance to the object differs from its capsule's
    (`capsule_gaps`, as the planner measured them); any other segment whose skin sank into the
    object grows by that depth (its capsule was outside). Each stays within
    RECALIBRATION_LIMIT of its own."""
    out = dict(radii)
    for s, d in found.nearest.items():
        if s not in out or (s not in found.contacts and d >= 0.0):
            continue
        r = radii[s]
        change = capsule_gaps.get(s, 0.0) - d
        out[s] = float(np.clip(r + change, r * (1 - RECALIBRATION_LIMIT), r * (1 + RECALIBRATION_LIMIT)))
    return out
