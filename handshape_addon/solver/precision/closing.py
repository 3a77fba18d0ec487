"""Stage 4, the fingers that share the far side: closing each onto the surface over a grid of
flexions, and placing the fingers outside the grasp.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry_ops import axis_points, normalize, segment_distance, transform_groups
from ..kinematics import digit_frames, digit_world_segments, finger_distal_axis, segment_length, segment_radius
from ..model import DOF_INDEX, FINGERS
from ..tolerances import OVERLAP_TOL, PAD_CONE
from .contacts import CLEARANCE, GRASPS, finger_columns

CLOSE_COARSE = (np.radians(np.linspace(-10, 90, 11)), np.radians(np.linspace(0, 110, 12)))
CLOSE_FINE = np.radians(np.linspace(-5, 5, 5))
# Abductions (degrees from the template's) the closing also tries: a finger whose plane
# misses a small or irregular object turns toward it, as a finger does when it closes.
CLOSE_ABDUCTION = np.radians([0.0, -8.0, 8.0])


def close_finger(model, surface, q, wrist, finger, previous=None):
    """Flex a finger until its pad rests on the surface, turning it a little where its plane
    misses the object.

    Over a grid of abduction, MCP and PIP flexion, then a finer one around the best, the pose
    whose distal skin is nearest to touching, with the pad facing the surface and no phalanx
    inside the object, is kept; the contact refinement then makes the touch exact.
    """
    abd = q[:, finger_columns(finger)[0]]
    turn, mcp, pip = (g.ravel() for g in np.meshgrid(CLOSE_ABDUCTION, *CLOSE_COARSE, indexing="ij"))
    grid = np.stack([abd[:, None] + turn, np.broadcast_to(mcp, (len(q), len(mcp))),
                     np.broadcast_to(pip, (len(q), len(pip)))], -1)
    best, cost = closing_cost(model, surface, q, wrist, finger, grid, previous)
    dm, dp = (g.ravel() for g in np.meshgrid(CLOSE_FINE * 2, CLOSE_FINE * 2.2, indexing="ij"))
    fine = best[:, None] + np.stack([np.zeros_like(dm), dm, dp], -1)[None]
    best2, cost2 = closing_cost(model, surface, q, wrist, finger, fine, previous)
    best = np.where((cost2 < cost)[:, None], best2, best)
    found = np.isfinite(np.minimum(cost, cost2))
    cols = finger_columns(finger)
    q[found, cols[0]] = best[found, 0]
    q[found, cols[1]] = best[found, 1]
    q[found, cols[2]] = best[found, 2]
    q[found, cols[3]] = model.dip_per_pip * best[found, 2]


def closing_cost(model, surface, q, wrist, finger, flexions, previous=None):
    """Best (abduction, MCP, PIP) per candidate among `flexions` (N, G, 3), and its |distal
    gap| (inf: none).

    With `previous` (the neighbour closed before), poses that break the MCP inequality with
    it or overlap its skin by more than the tolerance are not taken.
    """
    cols = finger_columns(finger)
    lim = model.limits[cols]
    flexions = np.stack([np.clip(flexions[..., i], *lim[i]) for i in range(3)], -1)
    n, g = flexions.shape[:2]
    trial = np.repeat(q[:, None], g, axis=1)
    trial[..., cols[:3]] = flexions
    trial[..., cols[3]] = model.dip_per_pip * flexions[..., 2]
    parts = ("proximal", "middle", "distal")
    radii = np.array([segment_radius(model, f"{finger}_{p}") for p in parts])
    lengths = np.array([segment_length(model, f"{finger}_{p}") for p in parts])
    t = np.linspace(0, 1, 4)

    def phalanges(r, k):
        """Per phalanx: world frames (R, K, 4, 4), axis points (R, K, 4, 3) of poses k of candidates r."""
        frames = digit_frames(model, finger, trial[r[:, None], k])
        placed = []
        for i, part in enumerate(parts):
            w = wrist[r][:, None] @ frames[f"{finger}_{part}"]
            placed.append((w, w[..., None, :3, 3] + (lengths[i] * t)[:, None] * w[..., None, :3, 0]))
        return placed

    # The cost needs the distal phalanx alone, on every pose; the others, and the frames, are
    # tested on the cheapest poses.
    distal_pts = transform_groups(wrist, finger_distal_axis(model, finger, *(trial[..., c] for c in cols), t))
    d = surface.sdf(distal_pts)
    clear = np.ones((n, g), bool)
    if previous is not None:
        for first, second, lo, hi in model.mcp_difference:
            if (first, second) == (previous, finger):
                diff = q[:, None, DOF_INDEX[f"{previous}_mcp"]] - flexions[..., 1]
                clear &= (diff > lo) & (diff < hi)
        ph, pt = digit_world_segments(model, previous, q, wrist)                  # (N, 3, 3)
        r_prev = np.array([segment_radius(model, f"{previous}_{p}") for p in parts])
    cost = np.where(clear, np.abs(d.min(axis=-1) - radii[2]), np.inf)

    def acceptable(r, i):
        """The costlier tests for the poses i (R, K) of candidates r (R,)."""
        rr = r[:, None]
        placed = phalanges(r, i)
        ok = np.ones(i.shape, bool)
        for j, (_, p_pts) in enumerate(placed[:2]):
            ok &= surface.sdf(p_pts).min(axis=-1) - radii[j] > CLEARANCE
        world = [w for w, _ in placed]
        # The validator's pad test: the surface lies within PAD_CONE of the palmar
        # direction, seen from the distal axis point nearest to it.
        k = np.argmin(d[rr, i], axis=-1)
        nearest = np.take_along_axis(distal_pts[rr, i], k[..., None, None], axis=2)[:, :, 0]
        toward = normalize(surface.closest(nearest)[0] - nearest)
        ok &= np.einsum("ngi,ngi->ng", toward, world[2][..., :3, 1]) >= math.cos(PAD_CONE)
        if previous is not None:
            mine_h = np.stack([w[..., :3, 3] for w in world], -2)                  # (R, K, 3, 3)
            mine_t = mine_h + lengths[:, None] * np.stack([w[..., :3, 0] for w in world], -2)
            dist = segment_distance(mine_h[:, :, :, None], mine_t[:, :, :, None], ph[r][:, None, None],
                                    pt[r][:, None, None])
            ok &= (radii[:, None] + r_prev[None] - dist).max(axis=(-1, -2)) <= OVERLAP_TOL
        return ok

    # The best pose is the first acceptable one in order of cost (ties by index, as argmin):
    # the costlier tests run on the cheapest poses first, widening only where none passes.
    order = np.argsort(cost, axis=1, kind="stable")
    best, found = np.zeros(n, int), np.zeros(n, bool)
    start, chunk = 0, 8
    while start < g:
        rows = np.flatnonzero(~found & np.isfinite(cost[np.arange(n), order[:, start]]))
        if not len(rows):
            break
        idx = order[rows, start:start + chunk]
        ok = np.isfinite(cost[rows[:, None], idx]) & acceptable(rows, idx)
        hit = ok.any(axis=1)
        best[rows[hit]] = idx[hit, np.argmax(ok[hit], axis=1)]
        found[rows[hit]] = True
        start, chunk = start + chunk, 4 * chunk
    return flexions[np.arange(n), best], np.where(found, cost[np.arange(n), best], np.inf)


IDLE_POSTURES = ((0.0, 0.0), (20.0, 25.0), (45.0, 60.0), (75.0, 95.0))


def place_idle_fingers(model, surface, grasp, q, wrist):
    """Fingers outside the grasp, from the grasp outward: parallel to their neighbour (its
    abduction), in the first posture that keeps out of the object, off the neighbour's skin
    and inside the MCP inequalities: the neighbour's own flexion first, then a straight,
    a relaxed and a curled finger."""
    present = [f for f in FINGERS if f not in model.absent]
    idle = [f for f in present if f not in GRASPS[grasp]]
    for finger in idle:
        neighbour = present[present.index(finger) - 1]
        cols, ncols = finger_columns(finger), finger_columns(neighbour)
        postures = [q[:, ncols[1:3]]] + [np.radians(np.broadcast_to(p, (len(q), 2))) for p in IDLE_POSTURES]
        nh, nt = digit_world_segments(model, neighbour, q, wrist)
        n_r = np.array([segment_radius(model, f"{neighbour}_{p}") for p in ("proximal", "middle", "distal")])
        radii = np.array([segment_radius(model, f"{finger}_{p}") for p in ("proximal", "middle", "distal")])
        window = next(((lo, hi) for a, b, lo, hi in model.mcp_difference if (a, b) == (neighbour, finger)),
                      (-np.inf, np.inf))
        # Every posture (P) of every candidate at once; each candidate takes its first clear one.
        trial = np.repeat(q[None], len(postures), axis=0)                         # (P, N, n_dof)
        trial[..., cols[0]] = q[:, ncols[0]]
        posture = np.stack(postures)
        trial[..., cols[1]], trial[..., cols[2]] = posture[..., 0], posture[..., 1]
        trial = model.couple_dip(model.clamp(trial))
        heads, tails = digit_world_segments(model, finger, trial, wrist)          # (P, N, 3, 3)
        s = np.linspace(0, 1, 7)
        pts = axis_points(heads, tails, s)
        clear = (surface.sdf(pts).min(axis=-1) - radii).min(axis=-1) > CLEARANCE     # (P, N)
        dist = segment_distance(heads[..., :, None, :], tails[..., :, None, :], nh[:, None], nt[:, None])
        clear &= (radii[:, None] + n_r[None] - dist).max(axis=(-1, -2)) <= OVERLAP_TOL
        diff = q[:, ncols[1]] - trial[..., cols[1]]
        clear &= (diff > window[0]) & (diff < window[1])
        first = np.argmax(clear, axis=0)
        placed = clear.any(axis=0)
        q[placed] = trial[first[placed], np.flatnonzero(placed)]
        # Where nothing fits, the finger follows its neighbour and validation says why.
        rest = ~placed
        trial = q.copy()
        trial[:, cols[0]] = q[:, ncols[0]]
        trial[:, cols[1]], trial[:, cols[2]] = postures[0][:, 0], postures[0][:, 1]
        q[rest] = model.couple_dip(model.clamp(trial))[rest]
    satisfy_mcp_coupling(model, grasp, q)


def satisfy_mcp_coupling(model, grasp, q):
    """Move idle fingers' MCPs (never the grasping ones) into the thesis inequalities."""
    for _ in range(3):
        for first, second, lo, hi in model.mcp_difference:
            a, b = DOF_INDEX[f"{first}_mcp"], DOF_INDEX[f"{second}_mcp"]
            margin = math.radians(1.0)
            if second not in GRASPS[grasp]:
                q[:, b] = np.clip(q[:, b], q[:, a] - hi + margin, q[:, a] - lo - margin)
            elif first not in GRASPS[grasp]:
                q[:, a] = np.clip(q[:, a], q[:, b] + lo + margin, q[:, b] + hi - margin)
    q[:] = model.clamp(q)
