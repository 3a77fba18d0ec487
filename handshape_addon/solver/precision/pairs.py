"""Stage 1: opposition pairs on the object, the two virtual fingers of Iberall (thesis 4.3).
"""
from __future__ import annotations

import math

import numpy as np

from ..tolerances import PAIR_NORMAL_TOL

PAIRS = 24


def opposition_pairs(surface, rng, w_min, w_max, samples=96):
    points, normals = surface.sample(samples, rng)
    exits = surface.exit_point(points, -normals)
    ok = np.isfinite(exits).all(axis=1)
    if not ok.any():
        return None
    points, normals, exits = points[ok], normals[ok], exits[ok]
    _, exit_normals = surface.closest(exits)
    width = np.linalg.norm(exits - points, axis=1)
    opposed = np.einsum("ij,ij->i", exit_normals, -normals) >= math.cos(PAIR_NORMAL_TOL)
    ok = opposed & (width >= w_min - 1e-3) & (width <= w_max + 1e-3)
    if not ok.any():
        return None
    points, normals, exits, exit_normals, width = points[ok], normals[ok], exits[ok], exit_normals[ok], width[ok]
    # Pairs whose chord passes near the centre of mass give small u: try them first, but
    # keep them apart so the candidates differ.
    mid = (points + exits) / 2
    score = np.linalg.norm(mid - surface.centre_of_mass, axis=1)
    chosen = []
    # Half the pairs by centrality, half in sampling order (spread over the surface), so
    # grasps near edges and ends are tried when central chords are blocked.
    apart = (np.linalg.norm(points[:, None] - points[None], axis=-1) > 0.15 * surface.torque_scale).tolist()
    for order, quota in ((np.argsort(score), PAIRS // 2), (np.arange(len(score)), PAIRS)):
        for i in order.tolist():
            if len(chosen) >= quota:
                break
            if all(apart[i][j] for j in chosen):
                chosen.append(i)
    c = np.array(chosen)
    # The object's long axis (principal direction of its surface samples).
    centred = points - points.mean(axis=0)
    long_axis = np.linalg.eigh(centred.T @ centred)[1][:, -1]
    return {"thumb": points[c], "thumb_normal": normals[c], "other": exits[c], "other_normal": exit_normals[c],
            "width": width[c], "long_axis": long_axis}
