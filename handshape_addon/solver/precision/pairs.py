"""Stage 1: opposition pairs on the object, the two virtual fingers of Iberall (thesis 4.3).

A pair is two points of the grasped surface whose joining line lies inside both friction cones
(Nguyen 1988): squeezed together they hold by friction, whatever the line crosses in between
(a hollow shell's cavity, the hole of a ring). Each sample is a thumb contact with its best
partner, the other sample whose line is closest to both inward normals.
"""
from __future__ import annotations

import math

import numpy as np

PAIRS = 24             # pairs handed to the screen
PAIR_SAMPLES = 384     # surface samples the pairs are made of (area-weighted)
PAIR_SPACING = 0.15    # chosen pairs' thumb contacts lie this many torque scales apart
WIDTH_SLACK = 1e-3     # templates only start the search: a millimetre either side of their widths
_ROWS = 192            # thumb samples measured against all others at a time


def _best_partners(points, normals, w_min, w_max, cos_cone, preferred_min):
    """Per sample: the partner whose line makes the smallest worse angle with both inward
    normals, inside the cones and the widths (-1: none); one at least `preferred_min` apart
    where there is one.

    With u = (p_n - p_r) / w the unit chord from a thumb sample r to a sample n, both cosines
    and the width come from dot products of the (centred) points and normals: matrix products,
    not (R, N, 3) differences."""
    n = len(points)
    partner = np.full(n, -1)
    points = points - points.mean(axis=0)
    squared = np.einsum("ij,ij->i", points, points)
    own = np.einsum("ij,ij->i", points, normals)                                  # p_n . n_n
    for start in range(0, n, _ROWS):
        rows = slice(start, start + _ROWS)
        width = np.sqrt(np.maximum(squared[rows, None] + squared[None] - 2.0 * (points[rows] @ points.T), 0.0))
        inverse = 1.0 / np.maximum(width, 1e-12)
        at_thumb = (own[rows, None] - normals[rows] @ points.T) * inverse           # u along -n_thumb
        at_other = (own[None] - points[rows] @ normals.T) * inverse                 # -u along -n_other
        worse = np.minimum(at_thumb, at_other)
        ok = (worse >= cos_cone) & (width >= w_min - WIDTH_SLACK) & (width <= w_max + WIDTH_SLACK)
        if preferred_min > w_min:
            # A cosine is at most 1: the bonus puts every preferred partner first.
            worse = worse + 2.0 * (width >= preferred_min - WIDTH_SLACK)
        worse = np.where(ok, worse, -np.inf)
        best = np.argmax(worse, axis=1)
        partner[rows] = np.where(np.isfinite(worse[np.arange(len(best)), best]), best, -1)
    return partner


def _squared_thin(surface, thumb, thumb_normal, other, other_normal, width, preferred_min, cos_cone):
    """Thin pairs' partners moved to where the chord bisects the two inward normals (straight
    across a plate). Between two sampled points of a 3 mm plate a sample spacing of 0.7 mm
    tilts the chord 12 degrees off the faces' normal, and the wrist is aligned to the chord:
    the key pinch's index then meets the plate tilted, with the end of its middle phalanx,
    and the thumb, aimed across from that end, leaves the friction cone."""
    thin = np.flatnonzero(width < preferred_min - WIDTH_SLACK)
    if not len(thin):
        return other, other_normal, width
    across = surface.exit_point(thumb[thin], other_normal[thin] - thumb_normal[thin])
    found = np.isfinite(across).all(axis=1)
    rows, across = thin[found], across[found]
    normal = surface.closest(across)[1]
    w = np.linalg.norm(across - thumb[rows], axis=1)
    u = (across - thumb[rows]) / np.maximum(w, 1e-12)[:, None]
    # Only where the new chord is still an opposition pair of the cones and the widths.
    good = (np.minimum(-np.einsum("ij,ij->i", u, thumb_normal[rows]), np.einsum("ij,ij->i", u, normal)) >= cos_cone)
    good &= w > 0
    other, other_normal, width = other.copy(), other_normal.copy(), width.copy()
    other[rows[good]], other_normal[rows[good]], width[rows[good]] = across[good], normal[good], w[good]
    return other, other_normal, width


def opposition_pairs(surface, rng, w_min, w_max, cone_half_angle, preferred_min=0.0):
    """Up to PAIRS opposition pairs spread over the surface, central ones first; None if none.
    A sample pairs with a partner under `preferred_min` apart only when it has no other, and
    such thin pairs come last (the key pinch takes thin objects obliquely, but squarely what
    it can)."""
    points, normals = surface.sample(PAIR_SAMPLES, rng)
    partner = _best_partners(points, normals, w_min, w_max, math.cos(cone_half_angle), preferred_min)
    ok = partner >= 0
    if not ok.any():
        return None
    thumb, thumb_normal = points[ok], normals[ok]
    other, other_normal = points[partner[ok]], normals[partner[ok]]
    width = np.linalg.norm(other - thumb, axis=1)
    if preferred_min > w_min:
        other, other_normal, width = _squared_thin(surface, thumb, thumb_normal, other, other_normal, width,
                                                   preferred_min, math.cos(cone_half_angle))
    # Pairs whose chord passes near the centre of mass give small u: try them first, but
    # keep them apart so the candidates differ.
    score = np.linalg.norm((thumb + other) / 2 - surface.centre_of_mass, axis=1)
    chosen = []
    # Half the pairs by centrality, half in sampling order (spread over the surface), so
    # grasps near edges and ends are tried when central chords are blocked.
    apart = (np.linalg.norm(thumb[:, None] - thumb[None], axis=-1) > PAIR_SPACING * surface.torque_scale).tolist()
    orders = (np.argsort(score), np.arange(len(score)))
    if preferred_min > w_min:
        # Thin pairs only after every preferred one, in both orders: they fill the list, never
        # take a place (or the spacing) from a pair the thumb can face squarely.
        thin = width < preferred_min - WIDTH_SLACK
        orders = tuple(o[np.argsort(thin[o], kind="stable")] for o in orders)
    for order, quota in zip(orders, (PAIRS // 2, PAIRS)):
        for i in order.tolist():
            if len(chosen) >= quota:
                break
            if all(apart[i][j] for j in chosen):
                chosen.append(i)
    c = np.array(chosen)
    # The object's long axis (principal direction of its surface samples).
    centred = points - points.mean(axis=0)
    long_axis = np.linalg.eigh(centred.T @ centred)[1][:, -1]
    return {"thumb": thumb[c], "thumb_normal": thumb_normal[c], "other": other[c], "other_normal": other_normal[c],
            "width": width[c], "long_axis": long_axis}
