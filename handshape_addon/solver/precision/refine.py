"""Stage 4: every kept candidate's digits re-solved by analytic IK onto the surface, their
skins brought to contact.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry_ops import axis_points, transform_points
from ..ik import finger_ik, thumb_ik
from ..kinematics import digit_frames, segment_length, segment_radius
from ..model import DOF_INDEX
from .closing import close_finger, place_idle_fingers
from .contacts import (AXIS_T, CLEARANCE, GRASPS, LATERAL_CLEARANCE, LATERAL_S, PAD_S, SAMPLES_PER_SEGMENT,
                       THUMB_COLUMNS, THUMB_TILTS, contact_segment, finger_columns, rigid_inverse, to_right)
from .validate import segment_gaps

PROXY_STEPS_PER_QUERY = 5  # bisection steps of a cheap surface measured in one query
EXACT_STEPS_PER_QUERY = 2  # and of an exact mesh, whose queries cost per call and per point


def digit_clearance(model, surface, digit, q, wrist, skip_segment):
    """Smallest skin gap (N,) of a digit's segments other than its contact segment."""
    frames = digit_frames(model, digit, q)
    parts = ("metacarpal", "proximal", "distal") if digit == "thumb" else ("proximal", "middle", "distal")
    t = np.linspace(0, 1, 7)
    worst = np.full(len(q), np.inf)
    for p in parts:
        seg = f"{digit}_{p}"
        if seg == skip_segment:
            continue
        w = wrist @ frames[seg]
        pts = w[:, None, :3, 3] + (segment_length(model, seg) * t)[:, None] * w[:, None, :3, 0]
        worst = np.minimum(worst, surface.sdf(pts).min(axis=-1) - segment_radius(model, seg))
    return worst


def solve_finger(model, grasp, finger, q, inv, axis_world, out_world, s_values=None, surface=None,
                  wrist=None):
    """Finger IK for axis targets (world), the pad facing -out_world.

    With `s_values` (N,) each candidate's target is that fraction along the segment;
    without, the fraction among the contact options whose pad faces the surface best.
    Candidates without an in-limit solution keep their pose. Returns the fractions used.
    """
    target = to_right(model, transform_points(inv, axis_world))
    desired = to_right(model, np.einsum("nij,nj->ni", inv[:, :3, :3], -out_world))
    segment = "middle" if (grasp == "LATERAL" and finger == "index") else "distal"
    n = len(q)
    if s_values is None:
        options = np.asarray(LATERAL_S if segment == "middle" else PAD_S, float)
        groups = [np.arange(n)] * len(options)
    else:
        # Each candidate is solved at its own fraction only.
        options = np.unique(s_values)
        groups = [np.flatnonzero(np.isclose(s_values, s)) for s in options]
    cols = finger_columns(finger)
    # IK per option (its reach table), then one kinematics and one distance query for all.
    rows, opt, solved, usable = [], [], [], []
    for o, (s, idx) in enumerate(zip(options, groups)):
        angles, reach, within = finger_ik(model, finger, target[idx], s, segment)
        rows.append(idx)
        opt.append(np.full(len(idx), o))
        solved.append(angles)
        usable.append(reach & within)
    rows, opt, solved, usable = (np.concatenate(a) for a in (rows, opt, solved, usable))
    trial = q[rows].copy()
    trial[:, cols] = solved
    f = digit_frames(model, finger, trial)[contact_segment(grasp, finger)]
    out = model.mirror * f[:, :3, 2] if segment == "middle" else f[:, :3, 1]
    err = np.arccos(np.clip(np.einsum("ni,ni->n", to_right(model, out), desired[rows]), -1, 1))
    if surface is not None and usable.any():
        # A pad pressed flat would push the thicker phalanges behind it into the surface.
        check = np.flatnonzero(usable)
        room = LATERAL_CLEARANCE if segment == "middle" else CLEARANCE
        usable[check] = digit_clearance(model, surface, finger, trial[check], wrist[rows[check]],
                                         contact_segment(grasp, finger)) > room
    errors = np.full((len(options), n), np.inf)
    errors[opt, rows] = np.where(usable, err, np.inf)
    solutions = np.zeros((len(options), n, 4))
    solutions[opt, rows] = solved
    best = np.argmin(errors, axis=0)                 # the first of equal errors, in option order
    found = np.isfinite(errors[best, np.arange(n)])
    q[np.ix_(found, cols)] = solutions[best, np.arange(n)][found]
    if s_values is not None:
        return s_values.copy()
    return np.where(found, options[best], np.nan)


def solve_thumb(model, q, inv, axis_world, out_world, s_values=None, surface=None, wrist=None):
    """Thumb IK for axis targets (world), the pad facing -out_world, over contact positions
    and tilts: the in-limit option with the smallest pad error (that keeps the thumb's other
    phalanges out of the surface, given one). Candidates with no option keep their pose."""
    target = to_right(model, transform_points(inv, axis_world))
    desired = to_right(model, np.einsum("nij,nj->ni", inv[:, :3, :3], -out_world))
    n = len(q)
    # Options fraction-major; with `s_values` each candidate at its own fraction, so that
    # its options are the tilts alone. All options in one IK call on (O * N, 3) rows.
    if s_values is None:
        s_opt = np.repeat(np.asarray(PAD_S, float), len(THUMB_TILTS) * n)
    else:
        s_opt = np.tile(np.asarray(s_values, float), len(THUMB_TILTS))
    n_opt = len(s_opt) // n
    tilt_opt = np.tile(np.repeat(THUMB_TILTS, n), n_opt // len(THUMB_TILTS))
    angles, reach, within, err = thumb_ik(model, np.tile(target, (n_opt, 1)), np.tile(desired, (n_opt, 1)),
                                          s_opt[:, None], tilt_opt)
    angles = angles.reshape(n_opt, n, 5)                                       # (O, N, 5)
    errors = np.where(reach & within, err, np.inf).reshape(n_opt, n)          # (O, N)
    if surface is not None:
        # One kinematics and one distance query for every usable option of every candidate.
        o_i, n_i = np.nonzero(np.isfinite(errors))
        if len(o_i):
            trial = q[n_i].copy()
            trial[:, THUMB_COLUMNS] = angles[o_i, n_i]
            clear = digit_clearance(model, surface, "thumb", trial, wrist[n_i], "thumb_distal")
            blocked = ~(clear > CLEARANCE)
            errors[o_i[blocked], n_i[blocked]] = np.inf
    best = np.argmin(errors, axis=0)
    found = np.isfinite(errors[best, np.arange(len(q))])
    q[np.ix_(found, THUMB_COLUMNS)] = angles[best, np.arange(len(q))][found]


def nearest_on_contact_segment(model, grasp, q, wrist, surface, digit):
    """Per candidate: the contact segment's axis fraction nearest the surface, and its radius."""
    pts, r = contact_axis_points(model, grasp, q, wrist, digit)
    d = surface.sdf(pts)
    k = np.argmin(d, axis=1)
    return pts[np.arange(len(q)), k], k / (SAMPLES_PER_SEGMENT - 1), r


def measured_contact(model, grasp, q, wrist, surface, digit):
    """Per candidate: the contact segment's axis point where validation measures its contact:
    on a segment lying along a face (a line contact) the line's middle, which may be a
    centimetre from its nearest sample."""
    pts, r = contact_axis_points(model, grasp, q, wrist, digit)
    return segment_gaps(surface, pts[:, 0], pts[:, -1], r)[1]


def contact_axis_points(model, grasp, q, wrist, digit):
    """World points of the contact segment's axis (N, SAMPLES, 3) and the segment's radius."""
    seg = contact_segment(grasp, digit)
    # The digit's own kinematics only: the other digits do not move this segment.
    f = digit_frames(model, seg.split("_")[0], q)[seg]
    head = f[:, :3, 3]
    tail = head + segment_length(model, seg) * f[:, :3, 0]
    pts = axis_points(head, tail, AXIS_T)
    return transform_points(wrist[:, None], pts), segment_radius(model, seg)


def refine(model, surface, grasp, c, exact):
    q = c["q"].copy()
    wrist = c["wrist"]
    inv = rigid_inverse(wrist)
    digits = GRASPS[grasp]
    r_t = segment_radius(model, "thumb_distal")
    solve_thumb(model, q, inv, c["thumb"] + r_t * c["thumb_normal"], c["thumb_normal"], surface=surface,
                 wrist=wrist)
    if len(digits) == 2:
        # One finger opposes the thumb: it goes to the far end of the opposition chord.
        r = segment_radius(model, contact_segment(grasp, "index"))
        # The key pinch's index at the fraction its template opposes: its pitch onto the face
        # (templates.LATERAL_KINDS) is the wrist's, and reaching another fraction would change it.
        at = c["lead"] if grasp == "LATERAL" else None
        solve_finger(model, grasp, "index", q, inv, c["other"] + r * c["other_normal"], c["other_normal"], at,
                      surface=surface, wrist=wrist)
    else:
        # Several fingers share the far side (their mean sits on the chord): each closes
        # onto the surface where it meets it.
        for previous, f in zip((None,) + digits[1:-1], digits[1:]):
            close_finger(model, surface, q, wrist, f, previous)
    # Bring every contact skin onto the surface: the axis point nearest the surface is put
    # exactly one radius above its closest surface point, at the same fraction along the
    # segment; repeated, this converges on curved surfaces too.
    for step in range(3):
        # The last pass measures on the exact surface, so contacts are exact, not proxied.
        measure = exact if step == 2 else surface
        measured = {}  # the finger's contact, measured for the thumb and unchanged by it
        for digit in digits:
            if digit != "thumb" and len(digits) > 2:
                continue  # settled together below
            if digit in measured:
                nearest, s, r, contact, normal = measured.pop(digit)
            else:
                nearest, s, r = nearest_on_contact_segment(model, grasp, q, wrist, measure, digit)
                contact, normal = measure.closest(nearest)
            if digit == "thumb" and len(digits) == 2:
                # Oppose the finger where it actually touches: the thumb goes to where the
                # finger contact's inward normal leaves the object.
                f_near, f_s, f_r = nearest_on_contact_segment(model, grasp, q, wrist, measure, digits[1])
                measured[digits[1]] = (f_near, f_s, f_r) + measure.closest(f_near)
                # Across from where validation will measure the finger's contact (the middle
                # of a line contact), each digit settling by its nearest point (no deeper one).
                f_contact, f_normal = measure.closest(measured_contact(model, grasp, q, wrist, measure, digits[1]))
                across = measure.exit_point(f_contact, -f_normal)
                ok = np.isfinite(across).all(axis=1)
                contact = np.where(ok[:, None], across, contact)
                normal = np.where(ok[:, None], measure.closest(np.where(ok[:, None], across, contact))[1], normal)
            target = contact + r * normal
            if digit == "thumb":
                solve_thumb(model, q, inv, target, normal, s, surface=measure, wrist=wrist)
            else:
                solve_finger(model, grasp, digit, q, inv, target, normal, s, surface=measure, wrist=wrist)
        if len(digits) > 2:
            # Several fingers share the far side: each settles by its own flexion, from where it
            # is (no contact target to measure). A finger's settling moves only its own MCP and
            # reads only its own segments, so they settle together, in shared queries.
            settle_fingers(model, surface, q, wrist, digits[1:], exact=exact if step == 2 else None)
    place_idle_fingers(model, surface, grasp, q, wrist)
    return q


def settle_finger(model, surface, q, wrist, finger, span=math.radians(8), steps=10, exact=None):
    """settle_fingers of one finger."""
    settle_fingers(model, surface, q, wrist, (finger,), span, steps, exact)


def settle_fingers(model, surface, q, wrist, fingers, span=math.radians(8), steps=10, exact=None):
    """Bisect each finger's MCP flexion (its abduction and PIP kept) until its distal skin touches.

    Keeping the abduction keeps the clearance to the neighbours that the closing found.
    Candidates whose gap does not change sign within +-span keep their pose. Rows are
    (finger, candidate) pairs, finger-major; each is bisected on its own.
    """
    n = len(q)
    cols = np.array([DOF_INDEX[f"{f}_mcp"] for f in fingers])
    finger_of, cand = np.repeat(np.arange(len(fingers)), n), np.tile(np.arange(n), len(fingers))
    col = cols[finger_of]
    lo_lim, hi_lim = model.limits[col].T
    lengths = [segment_length(model, f"{f}_distal") for f in fingers]
    radius = np.array([segment_radius(model, f"{f}_distal") for f in fingers])[finger_of]

    def gap(mcp, measure, rows):
        """Distal skin gaps (R, P) of `rows` at MCP flexions mcp (R, P), in one query."""
        pts = np.empty(mcp.shape + (len(AXIS_T), 3))
        for i, f in enumerate(fingers):
            part = np.flatnonzero(finger_of[rows] == i)
            if len(part):
                trial = np.repeat(q[cand[rows[part]], None], mcp.shape[1], axis=1)
                trial[..., cols[i]] = mcp[part]
                w = wrist[cand[rows[part]], None] @ digit_frames(model, f, trial)[f"{f}_distal"]
                heads = w[..., :3, 3]
                pts[part] = axis_points(heads, heads + lengths[i] * w[..., :3, 0], AXIS_T)
        # Only the sign of the gap steers the bisection: the least sdf need be exact only at
        # or above the radius.
        floor = radius[rows, None]
        return measure.least_sdf(pts, floor) - floor

    def bisect(measure, lo, hi, steps, rows):
        done, value = _bisect(gap, measure, lo[rows], hi[rows], steps, rows)
        q[cand[done], col[done]] = value
        near = np.zeros(len(col), bool)
        near[done] = True
        return near

    def around(half_width):
        now = q[cand, col]
        return np.clip(now - half_width, lo_lim, hi_lim), np.clip(now + half_width, lo_lim, hi_lim)

    every = np.arange(len(col))
    bisect(surface, *around(span), steps, every)
    if exact is not None:
        # The search surface is close, not exact: finish on the exact one in a narrow bracket.
        near = bisect(exact, *around(math.radians(2.5)), 7, every)
        # Beyond a convex edge (a gear's teeth, the ridges of a soup of hulls) the search
        # surface lies up to a few millimetres inside the exact one, so the exact touch may be
        # outside that bracket: those fingers are bisected on the exact surface over the span
        # (unless it is the search surface itself, which the first bisection already covered).
        # Only those: the others are settled (an exact query costs per point).
        if exact is not surface and not near.all():
            bisect(exact, *around(span), steps, np.flatnonzero(~near))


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
