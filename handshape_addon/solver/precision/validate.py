"""Stage 5: exact validation of candidates on the skin capsules against SPEC section 3.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry_ops import axis_points, distance_to_box, normalize, segment_distance, transform_points
from ..kinematics import SEGMENTS, forward_kinematics, pose_capsules
from ..tolerances import GAP_TOL, OVERLAP_TOL, PAD_CONE, PENETRATION_TOL, opposition_limit
from .approach import approach_paths
from .contacts import GRASPS, SAMPLES_PER_SEGMENT, SEGMENT_DIGIT, SEGMENT_INDEX, contact_frames, contact_segment
from .results import Contact, GraspCandidate

LINE_CONTACT = 0.3e-3
WALL_PROBES = (0.4e-3, 1e-3, 2e-3)  # metres past the thumb contact the crossing test also looks


def overlap_pairs():
    """Segment pairs (i, j) of two digits whose skins must not overlap (SPEC 3)."""
    pairs = []
    for i, a in enumerate(SEGMENTS):
        for j, b in enumerate(SEGMENTS):
            if j <= i or SEGMENT_DIGIT[i] == SEGMENT_DIGIT[j]:
                continue
            meta_a, meta_b = a.endswith("metacarpal"), b.endswith("metacarpal")
            if meta_a and meta_b:
                continue  # the palm is one piece of skin
            finger_a, finger_b = SEGMENT_DIGIT[i] != "thumb", SEGMENT_DIGIT[j] != "thumb"
            if finger_a and finger_b and (meta_a or meta_b):
                continue  # fingers rise out of the palm
            pairs.append((i, j))
    return np.array(pairs)


OVERLAP_PAIRS = overlap_pairs()


def segment_gaps(surface, heads, tails, radii, samples=SAMPLES_PER_SEGMENT):
    """Skin-to-surface gap per capsule (..., S) and the axis point where it is smallest.

    Sampled along the axis, then refined by a parabola through the best sample and its
    neighbours (sdf is smooth there except at object edges, where the samples bound it).
    """
    t = np.linspace(0, 1, samples)
    pts = axis_points(heads, tails, t)
    d = surface.sdf(pts)
    k = np.clip(np.argmin(d, axis=-1), 1, samples - 2)
    take = lambda a, i: np.take_along_axis(a, i[..., None], -1)[..., 0]  # noqa: E731
    d0, d1, d2 = take(d, k - 1), take(d, k), take(d, k + 1)
    denom = d0 - 2 * d1 + d2
    shift = np.where(denom > 1e-12, 0.5 * (d0 - d2) / np.where(denom > 1e-12, denom, 1.0), 0.0)
    tk = (t[k] + np.clip(shift, -1, 1) * (t[1] - t[0]))
    # A segment lying along a flat face touches along a line: its contact is the middle of
    # the samples within LINE_CONTACT of the closest one, not whichever came first.
    line = d <= d.min(axis=-1, keepdims=True) + LINE_CONTACT
    t_line = (line * t).sum(axis=-1) / line.sum(axis=-1)
    along_line = line.sum(axis=-1) > 2
    tk = np.where(along_line, t_line, tk)
    best_pt = heads + (tails - heads) * tk[..., None]
    at_best = surface.sdf(best_pt)
    # Nearest at an end sample (a tilted thumb touching with its tip), the parabola through the
    # last three samples of a straight flank has no vertex and would leave the contact one
    # sample (3 mm) short of the end: then the nearest sample is the contact.
    sampled = ~along_line & (at_best > d.min(axis=-1))
    if sampled.any():
        nearest = heads + (tails - heads) * t[np.argmin(d, axis=-1)][..., None]
        best_pt = np.where(sampled[..., None], nearest, best_pt)
    return np.minimum(at_best, d.min(axis=-1)) - radii, best_pt


def validation_gaps(surface, heads, tails, radii, contact_idx):
    """segment_gaps for validation, (N, S) and (N, S, 3). On a closed mesh (each query a tree
    search), a segment that stays farther than its radius from the mesh's bounding box is
    outside the mesh: it gets a lower bound of its gap (> 0) instead of queries, and its
    nearest point is not used. Validation only asks whether a segment penetrates (and by how
    much, the least gap), so the result is the same. Contact segments are always measured."""
    if getattr(surface, "kind", None) != "MESH" or not getattr(surface, "closed", False):
        return segment_gaps(surface, heads, tails, radii)
    t = np.linspace(0, 1, SAMPLES_PER_SEGMENT)
    pts = axis_points(heads, tails, t)         # (N, S, T, 3)
    to_box = distance_to_box(pts, surface.bounds).min(axis=-1)
    # Every axis point is within half a sample step of a sample, and the distance is 1-Lipschitz.
    bound = to_box - 0.5 * np.linalg.norm(tails - heads, axis=-1) * (t[1] - t[0]) - radii
    measure = bound <= 0.0
    measure[:, contact_idx] = True
    gaps = bound.copy()
    nearest = (heads + tails) / 2
    k, s_i = np.nonzero(measure)
    gaps[k, s_i], nearest[k, s_i] = segment_gaps(surface, heads[k, s_i], tails[k, s_i], radii[s_i])
    return gaps, nearest


def measure(model, surface, grasp, q, wrist):
    """Every quantity SPEC section 3 bounds, for candidates (N,): arrays, and the pose frames."""
    digits = GRASPS[grasp]
    pose = forward_kinematics(model, q)
    heads, tails, radii = pose_capsules(pose)
    heads_w, tails_w = transform_points(wrist[:, None], heads), transform_points(wrist[:, None], tails)
    contact_idx = [SEGMENT_INDEX[contact_segment(grasp, d)] for d in digits]
    gaps, nearest = validation_gaps(surface, heads_w, tails_w, radii, contact_idx)
    points, normals = surface.closest(nearest[:, contact_idx])                  # (N, D, 3)
    pad_out = np.stack([contact_frames(model, grasp, pose, d, 0.5)[1] for d in digits], axis=1)
    pad_out = np.einsum("nij,ndj->ndi", wrist[:, :3, :3], pad_out)
    toward = normalize(points - nearest[:, contact_idx])
    a, b = OVERLAP_PAIRS[:, 0], OVERLAP_PAIRS[:, 1]
    distance = segment_distance(heads_w[:, a], tails_w[:, a], heads_w[:, b], tails_w[:, b])
    return {
        "frames": pose.frames, "contact_idx": contact_idx, "gaps": gaps, "points": points, "normals": normals,
        "contact_gap": gaps[:, contact_idx],
        "pad_ok": np.einsum("ndi,ndi->nd", toward, pad_out) >= math.cos(PAD_CONE),
        "overlap": (radii[a] + radii[b] - distance).max(axis=-1),
        "within": model.within_limits(q) & np.all(np.abs(model.couple_dip(q) - q) < 1e-9, axis=-1),
        "mcp_ok": model.mcp_inequalities_hold(q),
        "opposition": opposition(surface, points, normals, wrist),
        "u": np.linalg.norm(points.mean(axis=1) - surface.centre_of_mass, axis=1),
    }


def failures_of(grasp, m, k, friction):
    """The SPEC 3 constraints candidate k breaks, each with its measure, for the report."""
    digits = GRASPS[grasp]
    gap, opp = m["contact_gap"][k], m["opposition"]
    failures = [f"contact gap: {d} {gap[j] * 1000:.1f} mm" for j, d in enumerate(digits) if abs(gap[j]) > GAP_TOL]
    failures += [f"pad side: {d}" for j, d in enumerate(digits) if not m["pad_ok"][k, j]]
    worst = int(np.argmin(m["gaps"][k]))
    if m["gaps"][k, worst] < -PENETRATION_TOL:
        failures.append(f"penetration: {SEGMENTS[worst]} {-m['gaps'][k, worst] * 1000:.1f} mm")
    if m["overlap"][k] > OVERLAP_TOL:
        failures.append(f"digits overlap: {m['overlap'][k] * 1000:.1f} mm")
    if not m["within"][k]:
        failures.append("joint limits")
    if not m["mcp_ok"][k]:
        failures.append("MCP coupling")
    worst_opp = max(opp["thumb_angle"][k], opp["finger_angle"][k])
    if not opp["crosses"][k] or worst_opp > opposition_limit(friction):
        failures.append(f"opposition: {math.degrees(worst_opp):.0f} deg")
    return failures


def candidates_of(grasp, q, wrist, m, friction):
    """A GraspCandidate per measured pose, valid where it breaks nothing (its approach unchecked)."""
    digits = GRASPS[grasp]
    opp = m["opposition"]
    results = []
    for k in range(len(q)):
        failures = failures_of(grasp, m, k, friction)
        contacts = [Contact(d, SEGMENTS[i], m["points"][k, j], m["normals"][k, j], float(m["contact_gap"][k, j]))
                    for j, (d, i) in enumerate(zip(digits, m["contact_idx"]))]
        metrics = {
            "u": float(m["u"][k]), "epsilon": float("nan"), "force_closure": False, "antipodal": None,
            "antipodal_margin_deg": None,
            "max_gap": float(np.abs(m["contact_gap"][k]).max()),
            "max_penetration": float(max(0.0, -m["gaps"][k].min())),
            "digit_overlap": float(max(0.0, m["overlap"][k])),
            "thumb_opposition_deg": math.degrees(opp["thumb_angle"][k]),
            "finger_opposition_deg": math.degrees(opp["finger_angle"][k]),
            "thesis_opposition_error_mm": float(opp["thesis_error"][k] * 1000),
        }
        results.append(GraspCandidate(q[k].copy(), wrist[k].copy(), q[k].copy(), np.zeros(3), 0.0,
                                      contacts, metrics, not failures, failures))
    return results


def check_approaches(model, surface, grasp, q, wrist, frames, results, scored):
    """The approach sweeps the open hand along several directions, many poses per candidate:
    only for candidates that pass everything else, best u first, until `scored` are clear.
    The others stay unproven, so they are not offered as valid."""
    order = sorted((k for k, c in enumerate(results) if c.valid), key=lambda k: results[k].metrics["u"])
    clear = []
    for start in range(0, len(order), scored):
        batch = np.array(order[start:start + scored])
        q_open, approach, standoff, ok = approach_paths(model, surface, grasp, q[batch], wrist[batch],
                                                        {s: f[batch] for s, f in frames.items()})
        for j, k in enumerate(batch):
            c = results[k]
            c.open_angles, c.approach, c.standoff = q_open[j], approach[j], float(standoff)
            if ok[j]:
                clear.append(c)
            else:
                c.valid = False
                c.failures.append("approach: no clear path for the open hand")
        if len(clear) >= scored:
            break
    cleared = {id(c) for c in clear}
    for k in order:
        if results[k].valid and id(results[k]) not in cleared:
            results[k].valid = False
            results[k].failures.append("approach: not checked (enough approachable candidates)")


def evaluate(model, surface, grasp, q, wrist, friction, scored=5, search_surface=None):
    """Check every candidate against SPEC section 3 on the exact surface. The approach path is
    checked on the search surface (many poses), best u first, until `scored` are clear."""
    m = measure(model, surface, grasp, q, wrist)
    results = candidates_of(grasp, q, wrist, m, friction)
    check_approaches(model, search_surface or surface, grasp, q, wrist, m["frames"], results, scored)
    return results


def opposition(surface, points, normals, wrist):
    """Thumb against the virtual finger (SPEC 3, after Iberall): angles, crossing, thesis error."""
    thumb, thumb_n = points[:, 0], normals[:, 0]
    vf = points[:, 1:].mean(axis=1)
    direction = normalize(vf - thumb)
    thumb_angle = np.arccos(np.clip(np.einsum("ni,ni->n", direction, -thumb_n), -1, 1))
    mean_normal = normalize(normals[:, 1:].mean(axis=1))
    finger_angle = np.arccos(np.clip(np.einsum("ni,ni->n", direction, mean_normal), -1, 1))
    # Along the line, and just past the thumb's contact into a thin wall (a shell, a ring's
    # tube), which the line may cross there only.
    width = np.linalg.norm(vf - thumb, axis=1, keepdims=True)
    t = np.concatenate([np.linspace(0.1, 0.9, 9)[None].repeat(len(thumb), 0),
                        np.clip(np.array(WALL_PROBES)[None] / np.maximum(width, 1e-9), 0, 1)], axis=1)
    inner = thumb[:, None] + (vf - thumb)[:, None] * t[..., None]
    crosses = (surface.sdf(inner) < 0).any(axis=1)
    # The thesis condition (4.3) in the hand frame: equal x and z of thumb and combined fingers.
    local = np.einsum("nji,nj->ni", wrist[:, :3, :3], vf - thumb)
    return {"thumb_angle": thumb_angle, "finger_angle": finger_angle, "crosses": crosses,
            "thesis_error": np.hypot(local[:, 0], local[:, 2])}
