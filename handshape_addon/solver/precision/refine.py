"""Stage 4: every kept candidate's digits re-solved by analytic IK onto the surface, their
skins brought to contact.
"""
from __future__ import annotations


import numpy as np

from ..geometry_ops import axis_points, transform_points
from ..ik import finger_ik, thumb_ik
from ..kinematics import digit_frames, segment_length, segment_radius
from .closing import close_finger, place_idle_fingers
from .contacts import (AXIS_T, CLEARANCE, GRASPS, LATERAL_CLEARANCE, LATERAL_S, PAD_S, SAMPLES_PER_SEGMENT,
                       THUMB_COLUMNS, THUMB_TILTS, contact_segment, finger_columns, rigid_inverse, to_right)
from .settle import settle_fingers
from .validate import segment_gaps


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
    """Every candidate's digits fitted on the search surface, then finished on the exact one."""
    q = fit_on_search(model, surface, grasp, c)
    return finish_on_exact(model, surface, grasp, q, c["wrist"], exact)


def fit_on_search(model, surface, grasp, c):
    """The digits solved onto the candidates' contacts and brought onto the search surface
    (two passes of `settle_contacts`): the poses the exact pass only finishes."""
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
    for _ in range(2):
        settle_contacts(model, surface, grasp, q, wrist, surface)
    return q


def finish_on_exact(model, surface, grasp, q, wrist, exact):
    """The last contact pass measured on the exact surface, so contacts are exact, not
    proxied; then the fingers outside the grasp placed. Each candidate (row) on its own."""
    q = q.copy()
    if len(q):
        settle_contacts(model, surface, grasp, q, wrist, exact, final=True)
        place_idle_fingers(model, surface, grasp, q, wrist)
    return q


def settle_contacts(model, surface, grasp, q, wrist, measure, final=False):
    """Bring every contact skin onto the surface `measure`: the axis point nearest the surface
    is put exactly one radius above its closest surface point, at the same fraction along the
    segment; repeated, this converges on curved surfaces too. The `final` pass (on the exact
    surface) also finishes the fingers' settling there."""
    inv = rigid_inverse(wrist)
    digits = GRASPS[grasp]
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
        settle_fingers(model, surface, q, wrist, digits[1:], exact=measure if final else None)
