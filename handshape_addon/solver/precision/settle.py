"""Stage 4, the fingers that share the far side: each settled onto the surface by its own MCP
flexion, on the search surface by bisection, then finished on the exact one.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry_ops import transform_groups
from ..kinematics import finger_distal_axis, segment_radius
from ..model import DOF_INDEX
from .contacts import AXIS_T

PROXY_STEPS_PER_QUERY = 5  # bisection steps of a cheap surface measured in one query
EXACT_STEPS_PER_QUERY = 2  # and of an exact mesh, whose queries cost per call and per point
# The exact finish starts from the search surface's touch, which is close: secant steps from
# there land within a twentieth of the 1 mm contact tolerance in a flexion or two a finger,
# where a bisection of the narrow bracket measures fourteen.
SETTLE_TOL = 5e-5
SECANT_PROBE = math.radians(0.25)
SECANT_STEPS = 2
NARROW = math.radians(2.5)  # the bracket around the search surface's touch


def settle_finger(model, surface, q, wrist, finger, span=math.radians(8), steps=10, exact=None):
    """settle_fingers of one finger."""
    settle_fingers(model, surface, q, wrist, (finger,), span, steps, exact)


def settle_fingers(model, surface, q, wrist, fingers, span=math.radians(8), steps=10, exact=None):
    """Bisect each finger's MCP flexion (its abduction and PIP kept) until its distal skin touches.

    Keeping the abduction keeps the clearance to the neighbours that the closing found.
    Candidates whose gap does not change sign within +-span keep their pose. Rows are
    (finger, candidate) pairs, finger-major; each is settled on its own.
    """
    settling = _Settling(model, q, wrist, fingers)
    every = np.arange(len(settling.col))
    settling.bisect(surface, *settling.around(span), steps, every)
    if exact is None:
        return
    # The search surface is close, not exact: finish on the exact one by secant steps from its
    # touch, and where they do not land, by bisection in a narrow bracket.
    near = settling.secant(exact, every)
    if not near.all():
        near |= settling.bisect(exact, *settling.around(NARROW), 7, np.flatnonzero(~near))
    # Beyond a convex edge (a gear's teeth, the ridges of a soup of hulls) the search surface
    # lies up to a few millimetres inside the exact one, so the exact touch may be outside that
    # bracket: those fingers are bisected on the exact surface over the span (unless it is the
    # search surface itself, which the first bisection already covered). Only those: the others
    # are settled (an exact query costs per point).
    if exact is not surface and not near.all():
        settling.bisect(exact, *settling.around(span), steps, np.flatnonzero(~near))


class _Settling:
    """The (finger, candidate) rows of settle_fingers; writes the settled flexions into `q`."""

    def __init__(self, model, q, wrist, fingers):
        self.model, self.q, self.wrist, self.fingers = model, q, wrist, fingers
        n = len(q)
        self.cols = np.array([DOF_INDEX[f"{f}_mcp"] for f in fingers])
        self.finger_of, self.cand = np.repeat(np.arange(len(fingers)), n), np.tile(np.arange(n), len(fingers))
        self.col = self.cols[self.finger_of]
        self.lo_lim, self.hi_lim = model.limits[self.col].T
        self.radius = np.array([segment_radius(model, f"{f}_distal") for f in fingers])[self.finger_of]

    def gap(self, mcp, measure, rows):
        """Distal skin gaps (R, P) of `rows` at MCP flexions mcp (R, P), in one query."""
        pts = np.empty(mcp.shape + (len(AXIS_T), 3))
        for i, f in enumerate(self.fingers):
            part = np.flatnonzero(self.finger_of[rows] == i)
            if len(part):
                kept = self.q[self.cand[rows[part]], None]
                abd, pip, dip = (kept[..., DOF_INDEX[f"{f}_{d}"]] for d in ("abd", "pip", "dip"))
                axis = finger_distal_axis(self.model, f, abd, mcp[part], pip, dip, AXIS_T)
                pts[part] = transform_groups(self.wrist[self.cand[rows[part]]], axis)
        # The sign of the gap steers the bisection, its value near zero the secant: the least
        # sdf need be exact only at or above the radius.
        floor = self.radius[rows, None]
        return measure.least_sdf(pts, floor) - floor

    def now(self, rows):
        return self.q[self.cand[rows], self.col[rows]]

    def around(self, half_width):
        now = self.q[self.cand, self.col]
        return np.clip(now - half_width, self.lo_lim, self.hi_lim), np.clip(now + half_width, self.lo_lim, self.hi_lim)

    def bisect(self, measure, lo, hi, steps, rows):
        """Bisect `rows` in [lo, hi] (full length); the rows bracketed, as a full-length mask."""
        done, value = _bisect(self.gap, measure, lo[rows], hi[rows], steps, rows)
        self.q[self.cand[done], self.col[done]] = value
        near = np.zeros(len(self.col), bool)
        near[done] = True
        return near

    def secant(self, measure, rows):
        """Secant steps on `measure` from the current flexions: the rows (a full-length mask)
        that land within SETTLE_TOL of touching, set there."""
        start = self.now(rows)
        lo, hi = self.lo_lim[rows], self.hi_lim[rows]
        m0, m1 = start.copy(), np.clip(start + SECANT_PROBE, lo, hi)
        g0, g1 = self.gap(np.column_stack([m0, m1]), measure, rows).T.copy()
        landed = np.where(np.abs(g0) <= SETTLE_TOL, m0, np.nan)
        trying = np.flatnonzero(np.isnan(landed))
        for _ in range(SECANT_STEPS):
            with np.errstate(divide="ignore", invalid="ignore"):
                m = m1[trying] - g1[trying] * (m1[trying] - m0[trying]) / (g1[trying] - g0[trying])
            # Only where the narrow bisection would look too: near the search surface's touch.
            sane = np.isfinite(m) & (np.abs(m - start[trying]) <= NARROW)
            trying = trying[sane]
            if not len(trying):
                break
            m = np.clip(m[sane], lo[trying], hi[trying])
            g = self.gap(m[:, None], measure, rows[trying])[:, 0]
            m0[trying], g0[trying], m1[trying], g1[trying] = m1[trying], g1[trying], m, g
            hit = np.abs(g) <= SETTLE_TOL
            landed[trying[hit]] = m[hit]
            trying = trying[~hit]
        done = rows[np.isfinite(landed)]
        self.q[self.cand[done], self.col[done]] = landed[np.isfinite(landed)]
        near = np.zeros(len(self.col), bool)
        near[done] = True
        return near


def _bisect(gap, measure, lo, hi, steps, rows):
    """Bisect gap(mcp, measure, rows) (R, P) to its sign change in [lo, hi] (R,): the rows
    bracketed (gap >= 0 at lo, <= 0 at hi) and their final midpoints.

    The midpoints that the next few bisection steps can visit (a binary tree of brackets,
    computed as the steps would) are measured together, then the steps are replayed on them:
    a few queries instead of one per step, as many as the surface's per-query cost favours.
    """
    per_query = EXACT_STEPS_PER_QUERY if getattr(measure, "kind", None) == "MESH" else PROXY_STEPS_PER_QUERY
    at = np.arange(len(rows))
    bracketed = None
    while steps > 0:
        k = min(per_query, steps)
        node_lo, node_hi = [lo], [hi]
        for i in range(2 ** k - 1):
            mid = (node_lo[i] + node_hi[i]) / 2
            node_lo += [node_lo[i], mid]
            node_hi += [mid, node_hi[i]]
        mids = np.stack([(a + b) / 2 for a, b in zip(node_lo[:2 ** k - 1], node_hi[:2 ** k - 1])], axis=1)
        if bracketed is None:
            g = gap(np.column_stack([lo, hi, mids]), measure, rows)
            bracketed = (g[:, 0] >= 0) & (g[:, 1] <= 0)
            g = g[:, 2:]
        else:
            g = gap(mids, measure, rows)
        node = np.zeros(len(rows), int)
        for _ in range(k):
            up = g[at, node] >= 0
            lo = np.where(up, mids[at, node], lo)
            hi = np.where(up, hi, mids[at, node])
            node = 2 * node + np.where(up, 2, 1)
        steps -= k
    return rows[bracketed], ((lo + hi) / 2)[bracketed]
