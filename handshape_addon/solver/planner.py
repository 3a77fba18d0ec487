"""Precision grasp planner (thesis ch. 4 and 5.1): pinch, tripod, five-finger and lateral.

The search runs from the object to the hand:
1. opposition pairs on the object: a thumb contact and the point where the inward normal
   leaves the object again, with nearly opposite normals (the two virtual fingers of
   Iberall, thesis 4.3);
2. hand templates at each pair's width: finger flexions from a small grid, and the thumb
   solved analytically so that its pad opposes the virtual finger at that width;
3. wrist poses aligning a template's thumb and virtual-finger contacts to the pair, at
   several rolls about the opposition axis; a cheap penetration screen keeps the best;
4. every kept candidate's digits re-solved by analytic IK onto the surface, their skins
   brought to contact with a signed-distance correction;
5. exact validation on the skin capsules (SPEC section 3) and ranking by the quality
   measures.
Everything is vectorised over candidates; the surface is any `surface.Surface`.
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from . import quality
from .geometry_ops import axis_angle, normalize, rotation_between, segment_distance, transform_points
from .ik import finger_ik, thumb_ik
from .kinematics import (SEGMENTS, HandPose, capsules, digit_frames, forward_kinematics, pose_capsules,
                         segment_length, segment_radius)
from .errors import PlanningError
from .model import DOF_INDEX, DOF_NAMES, FINGERS, HandModel
from .progress import run, scaled
from .surface import proxy_for

GRASPS = {
    "PINCH": ("thumb", "index"),
    "TRIPOD": ("thumb", "index", "middle"),
    "FIVE_FINGER": ("thumb", "index", "middle", "ring", "little"),
    "LATERAL": ("thumb", "index"),
}
GAP_TOL = 1e-3            # SPEC 3: a contacting segment is within 1 mm of the surface
PENETRATION_TOL = 1e-3    # SPEC 3: no segment or the palm deeper than 1 mm
OVERLAP_TOL = 1e-3        # SPEC 3: skins of two digits overlap by at most 1 mm
OPPOSITION_TOL = math.radians(20.0)  # SPEC 3, after Iberall (thesis 4.3)
PAD_CONE = math.radians(70.0)        # the object lies on the pad side, not the nail or the tip
PAIR_NORMAL_TOL = math.radians(20.0)

PAD_S = (0.3, 0.45, 0.6, 0.75, 0.9)           # contact along the distal phalanx (fraction of its length)
LATERAL_S = (0.35, 0.5, 0.65)        # along the index middle phalanx for the key pinch
THUMB_TILTS = np.radians([0.0, -10.0, 10.0, -20.0, 20.0])
ROLLS = 10
PAIRS = 24
REFINE = 32
REFINE_BATCH = 12
POLISHED = 3
RANDOM_STARTS = 4
SAMPLES_PER_SEGMENT = 9
LINE_CONTACT = 0.3e-3

# Per grasp, abductions (degrees) of the grasping fingers in the opposition library: spread
# for large objects, converging for small ones. Five fingers also fan out as far as they go
# (index, ring and little at their limits, the middle straight) to curl around a small ball
# from all sides, the circular precision grasp: how five pads fit around one of 2 cm. A
# variant's "widest" (fraction of the hand length) is the widest opposition it is tried at:
# beyond it the fanned templates would only crowd out the spread ones.
TEMPLATE_ABDUCTION = {
    "PINCH": ({"index": 0.0}, {"index": 6.0}),
    "TRIPOD": ({"index": -3.0, "middle": 0.0}, {"index": 5.0, "middle": -3.0}),
    "FIVE_FINGER": ({"index": -8.0, "middle": 0.0, "ring": 6.0, "little": 14.0},
                    {"index": 4.0, "middle": 1.0, "ring": -2.0, "little": -4.0},
                    {"index": -20.0, "middle": 0.0, "ring": 20.0, "little": 40.0, "widest": 0.3}),
    "LATERAL": ({"index": 0.0},),
}
_MIRROR = np.array([1.0, 1.0, -1.0])
_SEG_INDEX = {s: i for i, s in enumerate(SEGMENTS)}
_SEG_DIGIT = np.array([s.split("_")[0] for s in SEGMENTS])
_AXIS_T = np.linspace(0, 1, SAMPLES_PER_SEGMENT)


@dataclass
class Contact:
    digit: str
    segment: str
    point: np.ndarray      # world, on the object surface
    normal: np.ndarray     # world, outward surface normal at the point
    gap: float             # skin to surface, metres (negative: penetration)


@dataclass
class GraspCandidate:
    angles: np.ndarray          # (n_dof,) radians, final pose
    wrist: np.ndarray           # (4, 4) world from hand frame H
    open_angles: np.ndarray     # (n_dof,) the preshape at peak aperture
    approach: np.ndarray        # (3,) world direction the wrist travels into the grasp
    standoff: float             # metres travelled along `approach` at the end of the reach
    contacts: list
    metrics: dict
    valid: bool
    failures: list = field(default_factory=list)

    def angles_degrees(self):
        return {d: math.degrees(a) for d, a in zip(DOF_NAMES, self.angles)}


@dataclass
class PlanResult:
    grasp: str
    candidates: list            # ranked, best first
    reason: str | None          # why nothing is valid, or None
    seconds: float
    evaluated: int = 0

    @property
    def best(self):
        return self.candidates[0] if self.candidates else None

    @property
    def valid(self):
        return bool(self.candidates) and self.candidates[0].valid


def aperture_limits(model: HandModel, grasp: str):
    """(smallest, largest) object width in metres between the thumb and the virtual finger."""
    lib = opposition_library(model, grasp)
    return float(lib["width"].min()), float(lib["width"].max())


_LIBRARY_CACHE: dict = {}


def plan(model: HandModel, surface, grasp="PINCH", mu=0.5, ranking="EPSILON", candidates=5, seed=0) -> PlanResult:
    """Plan a precision grasp of `surface` by the hand `model`; world = wrist @ H."""
    return run(plan_steps(model, surface, grasp, mu, ranking, candidates, seed))


def check_size(model: HandModel, grasp, extents):
    """Refuse an object too large or too small for the grasp type (its principal `extents`,
    largest first); returns the hand's (smallest, largest) opposition widths."""
    if grasp not in GRASPS:
        raise PlanningError(f"unknown grasp type {grasp!r}: use {', '.join(GRASPS)}")
    w_min, w_max = aperture_limits(model, grasp)
    narrowest, widest = float(extents[-1]), float(extents[0])
    # Templates only start the search: a millimetre either side of their widths is fair.
    if narrowest > w_max + 1e-3:
        raise PlanningError(f"object too large for a {grasp.lower().replace('_', '-')} grasp: it is "
                            f"{narrowest * 100:.1f} cm across at its narrowest, this hand spans at most "
                            f"{w_max * 100:.1f} cm: use a smaller object or a larger hand")
    if widest < w_min - 1e-3:
        raise PlanningError(f"object too small for a {grasp.lower().replace('_', '-')} grasp: it is at most "
                            f"{widest * 100:.1f} cm across, this grasp needs at least {w_min * 100:.1f} cm: use a "
                            "larger object or a smaller hand")
    return w_min, w_max


def plan_steps(model: HandModel, surface, grasp="PINCH", mu=0.5, ranking="EPSILON", candidates=5, seed=0):
    """`plan` as a solve that yields (fraction, stage) between its pieces (solver/progress.py)."""
    t0 = time.perf_counter()
    if ranking not in ("EPSILON", "CENTROID"):
        raise PlanningError(f"unknown ranking {ranking!r}: use EPSILON or CENTROID")
    if not (0.0 <= mu <= 5.0):
        raise PlanningError(f"friction {mu} is outside 0-5")
    w_min, w_max = check_size(model, grasp, surface.extents)
    rng = np.random.default_rng(seed)
    yield 0.0, "reading the surface"
    exact, surface = surface, proxy_for(surface)
    yield 0.05, "finding opposing points"
    pairs = _opposition_pairs(surface, rng, w_min, w_max)
    if pairs is None:
        return PlanResult(grasp, [], f"no opposing surface points {w_min * 100:.1f}-{w_max * 100:.1f} cm apart "
                                     "(normals within 20 degrees of opposite)", time.perf_counter() - t0)
    yield 0.1, "placing the wrist"
    cands = _screen(model, surface, grasp, pairs)
    if cands is None:
        return PlanResult(grasp, [], "no wrist pose keeps the palm and the other digits out of the object",
                          time.perf_counter() - t0)
    # Anytime: candidates are refined in batches, best screened first, until enough are valid.
    evaluated = []
    total = len(cands["q"])
    for start in range(0, total, REFINE_BATCH):
        yield 0.2 + 0.5 * start / total, "fitting the fingers"
        part = {k: v[start:start + REFINE_BATCH] for k, v in cands.items()}
        q = _refine(model, surface, grasp, part, exact)
        evaluated += _evaluate(model, exact, grasp, q, part["wrist"], mu, search_surface=surface,
                               scored=candidates)
        if sum(c.valid for c in evaluated) >= candidates:
            break
    if not any(c.valid for c in evaluated):
        # The structured search found nothing valid: polish its least bad candidates with a
        # generic local optimisation of the whole pose (solver/polish.py), then validate.
        from .polish import polish_steps  # polish builds on this module
        least_bad = sorted(evaluated, key=lambda c: (len(c.failures), c.metrics["u"]))[:POLISHED]
        q, wrist = yield from scaled(polish_steps(model, surface, grasp, least_bad), 0.7, 0.8)
        polished = _evaluate(model, exact, grasp, q, wrist, mu, search_surface=surface, scored=candidates)
        evaluated += polished
        if not any(c.valid for c in polished):
            # The polish aims at the middle of every tolerance and so stops short of tight fits
            # (five pads around a small ball): finish its poses with the dead-zone penalty,
            # zero anywhere inside the tolerances.
            q, wrist = yield from scaled(polish_steps(model, surface, grasp, polished, dead_zone=True), 0.8, 0.85)
            evaluated += _evaluate(model, exact, grasp, q, wrist, mu, search_surface=surface, scored=candidates)
    if not any(c.valid for c in evaluated):
        # Last resort, as a generic optimiser would: whole-pose minimisations from a few
        # seeded random starts around a relaxed preshape.
        from .polish import random_start_steps
        q, wrist = yield from scaled(random_start_steps(model, surface, grasp, rng, RANDOM_STARTS), 0.85, 0.98)
        evaluated += _evaluate(model, exact, grasp, q, wrist, mu, search_surface=surface, scored=candidates)
    yield 0.98, "ranking"
    _score(evaluated, exact, mu, candidates)
    ranked = _rank(evaluated, ranking, candidates)
    reason = None
    if not ranked or not ranked[0].valid:
        counts = Counter(f.split(":")[0] for c in evaluated for f in c.failures)
        top = ", ".join(f"{k} ({v} of {len(evaluated)})" for k, v in counts.most_common(3))
        reason = f"no valid grasp; the constraints that failed most: {top}"
    return PlanResult(grasp, ranked, reason, time.perf_counter() - t0, len(evaluated))


# -- 1. opposition pairs -------------------------------------------------------------------

def _opposition_pairs(surface, rng, w_min, w_max, samples=96):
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


# -- 2. templates ---------------------------------------------------------------------------

def _contact_frames(model, grasp, pose, digit, s):
    """(axis point, outward pad direction) of a digit's contact segment, in H."""
    if grasp == "LATERAL" and digit == "index":
        f = pose.frames["index_middle"]
        radial = model.mirror * f[..., :3, 2]
        return f[..., :3, 3] + s * segment_length(model, "index_middle") * f[..., :3, 0], radial
    f = pose.frames[f"{digit}_distal"]
    return f[..., :3, 3] + s * segment_length(model, f"{digit}_distal") * f[..., :3, 0], f[..., :3, 1]


def contact_segment(grasp, digit):
    return "index_middle" if (grasp == "LATERAL" and digit == "index") else f"{digit}_distal"


def _radius(model, segment):
    return segment_radius(model, segment)


FINGER_GRID = {"mcp": np.linspace(-10, 90, 11), "pip": np.linspace(0, 110, 12)}
LIBRARY_WIDTHS = np.arange(0.004, 0.16, 0.002)
LIBRARY_OPPOSITION = math.radians(12.0)
CONE_ANGLES = np.radians([0.0, 6.0, 12.0])
CONE_AZIMUTHS = np.radians(np.arange(0, 360, 45))
# Fingers beyond the index flex a little more than it, as they do in a natural reach
# (the MCP inequalities of thesis 3.2 allow it).
SYNERGY_MCP = {"index": 0.0, "middle": 4.0, "ring": 8.0, "little": 12.0}


def _cone(axis):
    """Unit directions (K, D, 3): each axis (K, 3) and directions tilted from it by CONE_ANGLES."""
    helper = np.where(np.abs(axis[:, :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    e1 = normalize(np.cross(axis, helper))
    e2 = np.cross(axis, e1)
    dirs = [axis]
    for a in CONE_ANGLES[1:]:
        for b in CONE_AZIMUTHS:
            dirs.append(math.cos(a) * axis + math.sin(a) * (math.cos(b) * e1 + math.sin(b) * e2))
    return np.stack(dirs, axis=1)


def opposition_library(model: HandModel, grasp: str):
    """Hand poses whose thumb pad opposes the virtual finger (thesis 4.3), over a range of widths.

    Exact opposition is a thin set in joint space (four angular conditions on six
    flexions), so it is constructed, not sampled: for every finger pose of a grid (MCP and
    PIP shared by the grasping fingers) and every width, the thumb contact is placed at
    that width along directions close to the virtual finger's pad normal, and the thumb's
    analytic IK decides which direction it can face exactly. Cached per model and grasp.
    """
    key = (model.source, model.hand_length, model.side, grasp)
    if key in _LIBRARY_CACHE:
        return _LIBRARY_CACHE[key]
    fingers = GRASPS[grasp][1:]
    mcp, pip = np.meshgrid(np.radians(FINGER_GRID["mcp"]), np.radians(FINGER_GRID["pip"]), indexing="ij")
    blocks = []
    for abduction in TEMPLATE_ABDUCTION[grasp]:
        block = np.zeros((mcp.size, len(DOF_NAMES)))
        for f in FINGERS:
            # Idle fingers follow the MCP so that the coupling inequalities hold; the
            # planner poses them later.
            block[:, DOF_INDEX[f"{f}_mcp"]] = mcp.ravel() + math.radians(SYNERGY_MCP[f])
        for f in fingers:
            block[:, DOF_INDEX[f"{f}_abd"]] = math.radians(abduction[f])
            block[:, DOF_INDEX[f"{f}_pip"]] = pip.ravel()
        blocks.append(block)
    variant = np.repeat(np.arange(len(blocks)), mcp.size)
    finger_q = model.couple_dip(model.clamp(np.concatenate(blocks)))
    coupled = model.mcp_inequalities_hold(finger_q)
    finger_q, variant = finger_q[coupled], variant[coupled]
    pose = forward_kinematics(model, finger_q)
    s_mid = LATERAL_S[1] if grasp == "LATERAL" else PAD_S[1]
    pads, outs = [], []
    for f in fingers:
        axis, out = _contact_frames(model, grasp, pose, f, s_mid)
        pads.append(axis + _radius(model, contact_segment(grasp, f)) * out)
        outs.append(out)
    vf = np.mean(pads, axis=0)                                          # (F, 3)
    vf_out = normalize(np.mean(outs, axis=0))
    dirs = _cone(vf_out)                                                # (F, D, 3)
    tilt = np.arccos(np.clip(np.einsum("fdi,fi->fd", dirs, vf_out), -1, 1))
    widths = LIBRARY_WIDTHS
    contact = vf[:, None, None] + widths[None, :, None, None] * dirs[:, None]   # (F, W, D, 3)
    r_t = _radius(model, "thumb_distal")
    target = _to_right(model, contact + r_t * dirs[:, None])
    desired = _to_right(model, np.broadcast_to(-dirs[:, None], target.shape))
    best_err = np.full(target.shape[:-1], np.inf)
    best_angles = np.zeros(target.shape[:-1] + (5,))
    for s in PAD_S:
        angles, reach, within, err = thumb_ik(model, target, desired, s)
        err = np.where(reach & within, np.maximum(err, tilt[:, None]), np.inf)
        better = err < best_err
        best_err = np.where(better, err, best_err)
        best_angles = np.where(better[..., None], angles, best_angles)
    d_best = np.argmin(best_err, axis=2)                                # (F, W)
    take = lambda a: np.take_along_axis(a, d_best[..., None, None] if a.ndim == 4 else d_best[..., None], 2)[:, :, 0]  # noqa: E731
    err = take(best_err)
    fi, wi = np.nonzero(err <= LIBRARY_OPPOSITION)
    if not len(fi):
        raise PlanningError(f"the hand model {model.source} has no pose where the thumb opposes the "
                            f"{'index side' if grasp == 'LATERAL' else 'finger pads'}")
    angles = take(best_angles)[fi, wi]
    q = finger_q[fi].copy()
    q[:, [DOF_INDEX[f"thumb_{d}"] for d in ("tr", "tm", "mcp", "tw", "ip")]] = angles
    direction = take(dirs[:, None].repeat(len(widths), 1))[fi, wi]
    lib = {"q": q, "thumb_contact": take(contact)[fi, wi], "vf": vf[fi], "axis": -direction,
           "width": widths[wi], "error": err[fi, wi], "variant": variant[fi],
           "widest": model.hand_length * np.array([a.get("widest", np.inf) for a in TEMPLATE_ABDUCTION[grasp]])}
    _LIBRARY_CACHE[key] = lib
    return lib


def _templates(model, grasp, widths, per_variant=5):
    """Library poses for each width (M): the best-opposed ones within a few millimetres of it."""
    lib = opposition_library(model, grasp)
    widths = np.asarray(widths, float)
    close = np.abs(lib["width"][None] - widths[:, None]) <= 0.1 * widths[:, None] + 3e-3
    variants = np.unique(lib["variant"])
    share = per_variant
    picks, oks = [], []
    # Every abduction variant gets its share (up to its widest), so spread fingers (large
    # objects), converging and fanned ones (small objects) are all tried.
    for v in variants:
        usable = close & (lib["variant"] == v)[None] & (widths <= lib["widest"][v])[:, None]
        score = np.where(usable, lib["error"][None], np.inf)
        pick = np.argsort(score, axis=1)[:, :share]
        picks.append(pick)
        oks.append(np.isfinite(np.take_along_axis(score, pick, axis=1)))
    pick, ok = np.concatenate(picks, axis=1), np.concatenate(oks, axis=1)
    return {"q": lib["q"][pick], "ok": ok, "thumb_contact": lib["thumb_contact"][pick], "vf": lib["vf"][pick],
            "axis": lib["axis"][pick]}


def _to_right(model, v):
    return v * _MIRROR if model.side == "LEFT" else v


def _best_thumb(model, target_h, desired_h):
    """Thumb IK over contact positions and tilts: the in-limit solution with the smallest pad error.

    Returns (angles, found, error): `found` is False where no option is within limits.
    """
    target_r, desired_r = _to_right(model, target_h), _to_right(model, desired_h)
    best_angles = np.zeros(target_h.shape[:-1] + (5,))
    best_err = np.full(target_h.shape[:-1], np.inf)
    for s in PAD_S:
        for tilt in THUMB_TILTS:
            angles, reach, within, err = thumb_ik(model, target_r, desired_r, s, tilt)
            err = np.where(reach & within, err, np.inf)
            better = err < best_err
            best_err = np.where(better, err, best_err)
            best_angles = np.where(better[..., None], angles, best_angles)
    return best_angles, np.isfinite(best_err), best_err


# -- 3. wrist poses and screening -------------------------------------------------------------

def _screen(model, surface, grasp, pairs):
    tpl = _templates(model, grasp, pairs["width"])
    m_idx, k_idx = np.nonzero(tpl["ok"])
    if len(m_idx) == 0:
        return None
    a_obj = normalize(pairs["other"] - pairs["thumb"])[m_idx]                # (N, 3)
    a_hand = tpl["axis"][m_idx, k_idx]
    r0 = rotation_between(a_hand, a_obj)                                      # (N, 3, 3)
    # Sampled rolls about the opposition axis, and the two that lay the fingers' spread
    # (the hand's z) along the object's long axis, the way fingers line up on a rod.
    spread = np.einsum("nij,j->ni", r0, [0.0, 0.0, 1.0])
    long_axis = pairs["long_axis"]
    spread_p = normalize(spread - np.einsum("ni,ni->n", spread, a_obj)[:, None] * a_obj)
    long_p = normalize(long_axis - (a_obj @ long_axis)[:, None] * a_obj)
    aligned = np.arctan2(np.einsum("ni,ni->n", np.cross(spread_p, long_p), a_obj), np.einsum("ni,ni->n", spread_p, long_p))
    rolls = np.concatenate([np.broadcast_to(np.linspace(0, 2 * np.pi, ROLLS, endpoint=False), (len(a_obj), ROLLS)),
                            aligned[:, None], aligned[:, None] + np.pi], axis=1)   # (N, R)
    rot = axis_angle(a_obj[:, None], rolls) @ r0[:, None]                    # (N, R, 3, 3)
    p_t = tpl["thumb_contact"][m_idx, k_idx]
    trans = pairs["thumb"][m_idx][:, None] - np.einsum("nrij,nj->nri", rot, p_t)
    wrist = np.zeros(rot.shape[:2] + (4, 4))
    wrist[..., :3, :3], wrist[..., :3, 3], wrist[..., 3, 3] = rot, trans, 1.0

    q = tpl["q"][m_idx, k_idx]
    wrist_out = surface.sdf(trans) > 0                                        # (N, R)
    # Only the segments the screen looks at, and only for wrists outside the object.
    looked = ~_screen_mask(grasp)
    t = np.array([0.0, 0.5, 1.0])
    # Best pairs first (they were sorted by u), then the most clearance; a few rolls per pair.
    # The pairs are measured a few at a time, in that order, until enough poses are chosen.
    chosen_n, chosen_r, per_pair = [], [], Counter()
    pair_ids = np.unique(m_idx)
    step = -(-REFINE // 4)
    for start in range(0, len(pair_ids), step):
        rows = np.flatnonzero(np.isin(m_idx, pair_ids[start:start + step]))
        heads, tails, radii = capsules(model, q[rows])                        # (M, S, 3)
        pts = heads[:, looked, None] + (tails - heads)[:, looked, None] * t[:, None]   # (M, S', 3, 3)
        pts = pts.reshape(len(rows), -1, 3)
        local, r_c = np.nonzero(wrist_out[rows])
        n_c = rows[local]
        # einsum, not a batched matrix product: the same rounding whatever the batch; one
        # output coordinate at a time (the same sums, in a faster loop).
        r_sel, p_sel = rot[n_c, r_c], pts[local]
        world = np.stack([np.einsum("cj,ckj->ck", r_sel[:, i], p_sel) for i in range(3)], -1)
        world += trans[n_c, r_c][:, None]                                      # (C, S' * 3, 3)
        gap = surface.sdf(world).reshape(len(n_c), -1, len(t)).min(axis=-1) - radii[looked]
        clearance = gap.min(axis=-1)
        keep = clearance > -1.5e-3
        n_k, r_k, c_k = n_c[keep], r_c[keep], clearance[keep]
        for o in np.lexsort((-c_k, m_idx[n_k])):
            pair = m_idx[n_k[o]]
            if per_pair[pair] < 4:
                chosen_n.append(n_k[o])
                chosen_r.append(r_k[o])
                per_pair[pair] += 1
            if len(chosen_n) == REFINE:
                break
        if len(chosen_n) == REFINE:
            break
    if not chosen_n:
        return None
    n_sel, r_sel = np.array(chosen_n), np.array(chosen_r)
    pair_sel = m_idx[n_sel]
    return {"q": q[n_sel].copy(), "wrist": wrist[n_sel, r_sel], "thumb": pairs["thumb"][pair_sel],
            "thumb_normal": pairs["thumb_normal"][pair_sel], "other": pairs["other"][pair_sel],
            "other_normal": pairs["other_normal"][pair_sel], "width": pairs["width"][pair_sel]}


def _screen_mask(grasp):
    """Segments the screen ignores: the contact segments and the fingers not in the grasp."""
    digits = GRASPS[grasp]
    skip = np.zeros(len(SEGMENTS), bool)
    for i, s in enumerate(SEGMENTS):
        d = _SEG_DIGIT[i]
        if d != "thumb" and d not in digits and not s.endswith("metacarpal"):
            skip[i] = True
        if any(s == contact_segment(grasp, g) for g in digits):
            skip[i] = True
    return skip


# -- 4. refinement ----------------------------------------------------------------------------

def _inverse(wrist):
    inv = np.zeros_like(wrist)
    rt = np.swapaxes(wrist[..., :3, :3], -1, -2)
    inv[..., :3, :3] = rt
    inv[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, wrist[..., :3, 3])
    inv[..., 3, 3] = 1.0
    return inv


def _finger_cols(finger):
    return [DOF_INDEX[f"{finger}_{d}"] for d in ("abd", "mcp", "pip", "dip")]


THUMB_COLS = [DOF_INDEX[f"thumb_{d}"] for d in ("tr", "tm", "mcp", "tw", "ip")]


CLEARANCE = 0.5e-3  # extra room for the other phalanges: their gaps are sampled, not exact


def _digit_clearance(model, surface, digit, q, wrist, skip_segment):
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


def _solve_finger(model, grasp, finger, q, inv, axis_world, out_world, s_values=None, surface=None,
                  wrist=None):
    """Finger IK for axis targets (world), the pad facing -out_world.

    With `s_values` (N,) each candidate's target is that fraction along the segment;
    without, the fraction among the contact options whose pad faces the surface best.
    Candidates without an in-limit solution keep their pose. Returns the fractions used.
    """
    target = _to_right(model, transform_points(inv, axis_world))
    desired = _to_right(model, np.einsum("nij,nj->ni", inv[:, :3, :3], -out_world))
    segment = "middle" if (grasp == "LATERAL" and finger == "index") else "distal"
    n = len(q)
    if s_values is None:
        options = np.asarray(LATERAL_S if segment == "middle" else PAD_S, float)
        groups = [np.arange(n)] * len(options)
    else:
        # Each candidate is solved at its own fraction only.
        options = np.unique(s_values)
        groups = [np.flatnonzero(np.isclose(s_values, s)) for s in options]
    cols = _finger_cols(finger)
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
    err = np.arccos(np.clip(np.einsum("ni,ni->n", _to_right(model, out), desired[rows]), -1, 1))
    if surface is not None and usable.any():
        # A pad pressed flat would push the thicker phalanges behind it into the surface.
        check = np.flatnonzero(usable)
        usable[check] = _digit_clearance(model, surface, finger, trial[check], wrist[rows[check]],
                                         contact_segment(grasp, finger)) > CLEARANCE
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


def _solve_thumb(model, q, inv, axis_world, out_world, s_values=None, surface=None, wrist=None):
    """Thumb IK for axis targets (world), the pad facing -out_world, over contact positions
    and tilts: the in-limit option with the smallest pad error (that keeps the thumb's other
    phalanges out of the surface, given one). Candidates with no option keep their pose."""
    target = _to_right(model, transform_points(inv, axis_world))
    desired = _to_right(model, np.einsum("nij,nj->ni", inv[:, :3, :3], -out_world))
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
            trial[:, THUMB_COLS] = angles[o_i, n_i]
            clear = _digit_clearance(model, surface, "thumb", trial, wrist[n_i], "thumb_distal")
            blocked = ~(clear > CLEARANCE)
            errors[o_i[blocked], n_i[blocked]] = np.inf
    best = np.argmin(errors, axis=0)
    found = np.isfinite(errors[best, np.arange(len(q))])
    q[np.ix_(found, THUMB_COLS)] = angles[best, np.arange(len(q))][found]


def _nearest_on_contact_segment(model, grasp, q, wrist, surface, digit):
    """Per candidate: the contact segment's axis fraction nearest the surface, and its radius."""
    pts, r = _contact_axis_points(model, grasp, q, wrist, digit)
    d = surface.sdf(pts)
    k = np.argmin(d, axis=1)
    return pts[np.arange(len(q)), k], k / (SAMPLES_PER_SEGMENT - 1), r


def _contact_axis_points(model, grasp, q, wrist, digit):
    """World points of the contact segment's axis (N, SAMPLES, 3) and the segment's radius."""
    seg = contact_segment(grasp, digit)
    # The digit's own kinematics only: the other digits do not move this segment.
    f = digit_frames(model, seg.split("_")[0], q)[seg]
    head = f[:, :3, 3]
    tail = head + segment_length(model, seg) * f[:, :3, 0]
    pts = head[:, None] + (tail - head)[:, None] * _AXIS_T[:, None]
    return transform_points(wrist[:, None], pts), segment_radius(model, seg)


def _refine(model, surface, grasp, c, exact):
    q = c["q"].copy()
    wrist = c["wrist"]
    inv = _inverse(wrist)
    digits = GRASPS[grasp]
    r_t = _radius(model, "thumb_distal")
    _solve_thumb(model, q, inv, c["thumb"] + r_t * c["thumb_normal"], c["thumb_normal"], surface=surface,
                 wrist=wrist)
    if len(digits) == 2:
        # One finger opposes the thumb: it goes to the far end of the opposition chord.
        r = _radius(model, contact_segment(grasp, "index"))
        _solve_finger(model, grasp, "index", q, inv, c["other"] + r * c["other_normal"], c["other_normal"],
                      surface=surface, wrist=wrist)
    else:
        # Several fingers share the far side (their mean sits on the chord): each closes
        # onto the surface where it meets it.
        for previous, f in zip((None,) + digits[1:-1], digits[1:]):
            _close_finger(model, surface, q, wrist, f, previous)
    # Bring every contact skin onto the surface: the axis point nearest the surface is put
    # exactly one radius above its closest surface point, at the same fraction along the
    # segment; repeated, this converges on curved surfaces too.
    for step in range(3):
        # The last pass measures on the exact surface, so contacts are exact, not proxied.
        measure = exact if step == 2 else surface
        measured = {}  # the finger's contact, measured for the thumb and unchanged by it
        for digit in digits:
            if digit != "thumb" and len(digits) > 2:
                # Several fingers share the far side: each settles by its own flexion, from
                # where it is (no contact target to measure).
                _settle_finger(model, surface, q, wrist, digit, exact=exact if step == 2 else None)
                continue
            if digit in measured:
                nearest, s, r, contact, normal = measured.pop(digit)
            else:
                nearest, s, r = _nearest_on_contact_segment(model, grasp, q, wrist, measure, digit)
                contact, normal = measure.closest(nearest)
            if digit == "thumb" and len(digits) == 2:
                # Oppose the finger where it actually touches: the thumb goes to where the
                # finger contact's inward normal leaves the object.
                f_near, f_s, f_r = _nearest_on_contact_segment(model, grasp, q, wrist, measure, digits[1])
                f_contact, f_normal = measure.closest(f_near)
                measured[digits[1]] = (f_near, f_s, f_r, f_contact, f_normal)
                across = measure.exit_point(f_contact, -f_normal)
                ok = np.isfinite(across).all(axis=1)
                contact = np.where(ok[:, None], across, contact)
                normal = np.where(ok[:, None], measure.closest(np.where(ok[:, None], across, contact))[1], normal)
            target = contact + r * normal
            if digit == "thumb":
                _solve_thumb(model, q, inv, target, normal, s, surface=measure, wrist=wrist)
            else:
                _solve_finger(model, grasp, digit, q, inv, target, normal, s, surface=measure, wrist=wrist)
    _place_idle_fingers(model, surface, grasp, q, wrist)
    return q


CLOSE_COARSE = (np.radians(np.linspace(-10, 90, 11)), np.radians(np.linspace(0, 110, 12)))
CLOSE_FINE = np.radians(np.linspace(-5, 5, 5))


def _close_finger(model, surface, q, wrist, finger, previous=None):
    """Flex a finger (its abduction kept) until its pad rests on the surface.

    Over a grid of MCP and PIP flexion, then a finer one around the best, the pose whose
    distal skin is nearest to touching, with the pad facing the surface and no phalanx
    inside the object, is kept; the contact refinement then makes the touch exact.
    """
    mcp, pip = (g.ravel() for g in np.meshgrid(*CLOSE_COARSE, indexing="ij"))
    grid = np.broadcast_to(np.stack([mcp, pip], -1), (len(q), len(mcp), 2))
    best, cost = _closing_cost(model, surface, q, wrist, finger, grid, previous)
    dm, dp = (g.ravel() for g in np.meshgrid(CLOSE_FINE * 2, CLOSE_FINE * 2.2, indexing="ij"))
    fine = best[:, None] + np.stack([dm, dp], -1)[None]
    best2, cost2 = _closing_cost(model, surface, q, wrist, finger, fine, previous)
    best = np.where((cost2 < cost)[:, None], best2, best)
    found = np.isfinite(np.minimum(cost, cost2))
    cols = _finger_cols(finger)
    q[found, cols[1]] = best[found, 0]
    q[found, cols[2]] = best[found, 1]
    q[found, cols[3]] = model.dip_per_pip * best[found, 1]


def _settle_finger(model, surface, q, wrist, finger, span=math.radians(8), steps=10, exact=None):
    """Bisect a finger's MCP flexion (its abduction and PIP kept) until the distal skin touches.

    Keeping the abduction keeps the clearance to the neighbours that the closing found.
    Candidates whose gap does not change sign within +-span keep their pose.
    """
    col = DOF_INDEX[f"{finger}_mcp"]
    lo_lim, hi_lim = model.limits[col]
    seg = f"{finger}_distal"
    length, radius = segment_length(model, seg), segment_radius(model, seg)

    def gap(mcp, measure):
        """Distal skin gaps (N, P) at MCP flexions mcp (N, P), all in one query."""
        trial = np.repeat(q[:, None], mcp.shape[1], axis=1)
        trial[..., col] = mcp
        w = wrist[:, None] @ digit_frames(model, finger, trial)[seg]
        heads = w[..., :3, 3]
        tails = heads + length * w[..., :3, 0]
        pts = heads[..., None, :] + (tails - heads)[..., None, :] * _AXIS_T[:, None]
        return measure.sdf(pts).min(axis=-1) - radius

    def bisect(measure, lo, hi, steps):
        # The midpoints that the next few bisection steps can visit (a binary tree of
        # brackets, computed as the steps would) are measured together, then the steps are
        # replayed on them: a few queries instead of one per step. An exact mesh answers
        # per point, so it is bisected one step at a time.
        per_query = 1 if getattr(measure, "kind", None) == "MESH" else 5
        rows = np.arange(len(q))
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
                g = gap(np.column_stack([lo, hi, mids]), measure)
                bracketed = (g[:, 0] >= 0) & (g[:, 1] <= 0)
                g = g[:, 2:]
            else:
                g = gap(mids, measure)
            node = np.zeros(len(q), int)
            for _ in range(k):
                up = g[rows, node] >= 0
                lo = np.where(up, mids[rows, node], lo)
                hi = np.where(up, hi, mids[rows, node])
                node = 2 * node + np.where(up, 2, 1)
            steps -= k
        q[bracketed, col] = ((lo + hi) / 2)[bracketed]

    bisect(surface, np.clip(q[:, col] - span, lo_lim, hi_lim), np.clip(q[:, col] + span, lo_lim, hi_lim), steps)
    if exact is not None:
        # The search surface is close, not exact: finish on the exact one in a narrow bracket.
        fine = math.radians(2.5)
        bisect(exact, np.clip(q[:, col] - fine, lo_lim, hi_lim), np.clip(q[:, col] + fine, lo_lim, hi_lim), 7)


def _finger_world_segments(model, finger, q, wrist):
    """(heads, tails) (N, 3 phalanges, 3) of one finger in world space."""
    frames = digit_frames(model, finger, q)
    heads, tails = [], []
    for p in ("proximal", "middle", "distal"):
        w = wrist @ frames[f"{finger}_{p}"]
        heads.append(w[..., :3, 3])
        tails.append(w[..., :3, 3] + segment_length(model, f"{finger}_{p}") * w[..., :3, 0])
    return np.stack(heads, -2), np.stack(tails, -2)


def _closing_cost(model, surface, q, wrist, finger, flexions, previous=None):
    """Best (MCP, PIP) per candidate among `flexions` (N, G, 2), and its |distal gap| (inf: none).

    With `previous` (the neighbour closed before), poses that break the MCP inequality with
    it or overlap its skin by more than the tolerance are not taken.
    """
    cols = _finger_cols(finger)
    lim = model.limits[cols]
    flexions = np.stack([np.clip(flexions[..., 0], *lim[1]), np.clip(flexions[..., 1], *lim[2])], -1)
    n, g = flexions.shape[:2]
    trial = np.repeat(q[:, None], g, axis=1)
    trial[..., cols[1]] = flexions[..., 0]
    trial[..., cols[2]] = flexions[..., 1]
    trial[..., cols[3]] = model.dip_per_pip * flexions[..., 1]
    frames = digit_frames(model, finger, trial)
    parts = ("proximal", "middle", "distal")
    radii = np.array([segment_radius(model, f"{finger}_{p}") for p in parts])
    lengths = np.array([segment_length(model, f"{finger}_{p}") for p in parts])
    t = np.linspace(0, 1, 4)

    def phalanx(i, r=None, k=None):
        """World frames (..., 4, 4) and axis points (..., 4, 3) of phalanx i: for every pose,
        or for the poses k (R, K) of candidates r (R,)."""
        f = frames[f"{finger}_{parts[i]}"]
        w = wrist[:, None] @ f if r is None else wrist[r][:, None] @ f[r[:, None], k]
        return w, w[..., None, :3, 3] + (lengths[i] * t)[:, None] * w[..., None, :3, 0]

    # The cost needs the distal phalanx alone; the others are tested on the cheapest poses.
    distal, distal_pts = phalanx(2)                                                 # (N, G, 4, 4), (N, G, 4, 3)
    d = surface.sdf(distal_pts)
    clear = np.ones((n, g), bool)
    if previous is not None:
        for first, second, lo, hi in model.mcp_difference:
            if (first, second) == (previous, finger):
                diff = q[:, None, DOF_INDEX[f"{previous}_mcp"]] - flexions[..., 0]
                clear &= (diff > lo) & (diff < hi)
        ph, pt = _finger_world_segments(model, previous, q, wrist)                  # (N, 3, 3)
        r_prev = np.array([segment_radius(model, f"{previous}_{p}") for p in parts])
    cost = np.where(clear, np.abs(d.min(axis=-1) - radii[2]), np.inf)

    def acceptable(r, i):
        """The costlier tests for the poses i (R, K) of candidates r (R,)."""
        rr = r[:, None]
        world = [phalanx(j, r, i) for j in (0, 1)]
        ok = np.ones(i.shape, bool)
        for j, (_, p_pts) in enumerate(world):
            ok &= surface.sdf(p_pts).min(axis=-1) - radii[j] > CLEARANCE
        world = [w for w, _ in world] + [distal[rr, i]]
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


def _place_idle_fingers(model, surface, grasp, q, wrist):
    """Fingers outside the grasp, from the grasp outward: parallel to their neighbour (its
    abduction), in the first posture that keeps out of the object, off the neighbour's skin
    and inside the MCP inequalities: the neighbour's own flexion first, then a straight,
    a relaxed and a curled finger."""
    idle = [f for f in FINGERS if f not in GRASPS[grasp]]
    for finger in idle:
        neighbour = FINGERS[FINGERS.index(finger) - 1]
        cols, ncols = _finger_cols(finger), _finger_cols(neighbour)
        postures = [q[:, ncols[1:3]]] + [np.radians(np.broadcast_to(p, (len(q), 2))) for p in IDLE_POSTURES]
        nh, nt = _finger_world_segments(model, neighbour, q, wrist)
        n_r = np.array([segment_radius(model, f"{neighbour}_{p}") for p in ("proximal", "middle", "distal")])
        radii = np.array([segment_radius(model, f"{finger}_{p}") for p in ("proximal", "middle", "distal")])
        window = [(lo, hi) for a, b, lo, hi in model.mcp_difference if (a, b) == (neighbour, finger)][0]
        # Every posture (P) of every candidate at once; each candidate takes its first clear one.
        trial = np.repeat(q[None], len(postures), axis=0)                         # (P, N, n_dof)
        trial[..., cols[0]] = q[:, ncols[0]]
        posture = np.stack(postures)
        trial[..., cols[1]], trial[..., cols[2]] = posture[..., 0], posture[..., 1]
        trial = model.couple_dip(model.clamp(trial))
        heads, tails = _finger_world_segments(model, finger, trial, wrist)          # (P, N, 3, 3)
        s = np.linspace(0, 1, 7)
        pts = heads[..., None, :] + (tails - heads)[..., None, :] * s[:, None]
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
    _satisfy_mcp_coupling(model, grasp, q)


def _satisfy_mcp_coupling(model, grasp, q):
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


# -- 5. validation and ranking ----------------------------------------------------------------

def _overlap_pairs():
    pairs = []
    for i, a in enumerate(SEGMENTS):
        for j, b in enumerate(SEGMENTS):
            if j <= i or _SEG_DIGIT[i] == _SEG_DIGIT[j]:
                continue
            meta_a, meta_b = a.endswith("metacarpal"), b.endswith("metacarpal")
            if meta_a and meta_b:
                continue  # the palm is one piece of skin
            finger_a, finger_b = _SEG_DIGIT[i] != "thumb", _SEG_DIGIT[j] != "thumb"
            if finger_a and finger_b and (meta_a or meta_b):
                continue  # fingers rise out of the palm
            pairs.append((i, j))
    return np.array(pairs)


_OVERLAP_PAIRS = _overlap_pairs()


def segment_gaps(surface, heads, tails, radii, samples=SAMPLES_PER_SEGMENT):
    """Skin-to-surface gap per capsule (..., S) and the axis point where it is smallest.

    Sampled along the axis, then refined by a parabola through the best sample and its
    neighbours (sdf is smooth there except at object edges, where the samples bound it).
    """
    t = np.linspace(0, 1, samples)
    pts = heads[..., None, :] + (tails - heads)[..., None, :] * t[:, None]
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
    tk = np.where(line.sum(axis=-1) > 2, t_line, tk)
    best_pt = heads + (tails - heads) * tk[..., None]
    best = np.minimum(surface.sdf(best_pt), d.min(axis=-1))
    return best - radii, best_pt


def _validation_gaps(surface, heads, tails, radii, contact_idx):
    """segment_gaps for validation, (N, S) and (N, S, 3). On a closed mesh (each query a tree
    search), a segment that stays farther than its radius from the mesh's bounding box is
    outside the mesh: it gets a lower bound of its gap (> 0) instead of queries, and its
    nearest point is not used. Validation only asks whether a segment penetrates (and by how
    much, the least gap), so the result is the same. Contact segments are always measured."""
    if getattr(surface, "kind", None) != "MESH" or not getattr(surface, "closed", False):
        return segment_gaps(surface, heads, tails, radii)
    t = np.linspace(0, 1, SAMPLES_PER_SEGMENT)
    pts = heads[..., None, :] + (tails - heads)[..., None, :] * t[:, None]         # (N, S, T, 3)
    lo, hi = (np.asarray(b, float) for b in surface.bounds)
    to_box = np.linalg.norm(np.maximum(np.maximum(lo - pts, pts - hi), 0.0), axis=-1).min(axis=-1)
    # Every axis point is within half a sample step of a sample, and the distance is 1-Lipschitz.
    bound = to_box - 0.5 * np.linalg.norm(tails - heads, axis=-1) * (t[1] - t[0]) - radii
    measure = bound <= 0.0
    measure[:, contact_idx] = True
    gaps = bound.copy()
    nearest = (heads + tails) / 2
    k, s_i = np.nonzero(measure)
    gaps[k, s_i], nearest[k, s_i] = segment_gaps(surface, heads[k, s_i], tails[k, s_i], radii[s_i])
    return gaps, nearest


def _evaluate(model, surface, grasp, q, wrist, mu, scored=5, search_surface=None):
    """Check every candidate against SPEC section 3 on the exact surface. The approach path is
    checked on the search surface (many poses), best u first, until `scored` are clear."""
    digits = GRASPS[grasp]
    n = len(q)
    pose = forward_kinematics(model, q)
    heads, tails, radii = pose_capsules(pose)
    heads_w, tails_w = transform_points(wrist[:, None], heads), transform_points(wrist[:, None], tails)
    contact_idx = [_SEG_INDEX[contact_segment(grasp, d)] for d in digits]
    gaps, nearest = _validation_gaps(surface, heads_w, tails_w, radii, contact_idx)
    points, normals = surface.closest(nearest[:, contact_idx])                  # (N, D, 3)
    contact_gap = gaps[:, contact_idx]
    pad_out = np.stack([_contact_frames(model, grasp, pose, d, 0.5)[1] for d in digits], axis=1)
    pad_out = np.einsum("nij,ndj->ndi", wrist[:, :3, :3], pad_out)
    toward = normalize(points - nearest[:, contact_idx])
    pad_ok = np.einsum("ndi,ndi->nd", toward, pad_out) >= math.cos(PAD_CONE)
    d1 = segment_distance(heads_w[:, _OVERLAP_PAIRS[:, 0]], tails_w[:, _OVERLAP_PAIRS[:, 0]],
                          heads_w[:, _OVERLAP_PAIRS[:, 1]], tails_w[:, _OVERLAP_PAIRS[:, 1]])
    overlap = (radii[_OVERLAP_PAIRS[:, 0]] + radii[_OVERLAP_PAIRS[:, 1]] - d1).max(axis=-1)
    within = model.within_limits(q)
    coupled = np.all(np.abs(model.couple_dip(q) - q) < 1e-9, axis=-1)
    mcp_ok = model.mcp_inequalities_hold(q)
    opp = _opposition(surface, points, normals, wrist)
    u = np.linalg.norm(points.mean(axis=1) - surface.centre_of_mass, axis=1)

    results = []
    for k in range(n):
        failures = [f"contact gap: {d} {contact_gap[k, j] * 1000:.1f} mm" for j, d in enumerate(digits)
                    if abs(contact_gap[k, j]) > GAP_TOL]
        failures += [f"pad side: {d}" for j, d in enumerate(digits) if not pad_ok[k, j]]
        worst = int(np.argmin(gaps[k]))
        if gaps[k, worst] < -PENETRATION_TOL:
            failures.append(f"penetration: {SEGMENTS[worst]} {-gaps[k, worst] * 1000:.1f} mm")
        if overlap[k] > OVERLAP_TOL:
            failures.append(f"digits overlap: {overlap[k] * 1000:.1f} mm")
        if not (within[k] and coupled[k]):
            failures.append("joint limits")
        if not mcp_ok[k]:
            failures.append("MCP coupling")
        worst_opp = max(opp["thumb_angle"][k], opp["finger_angle"][k])
        if not opp["crosses"][k] or worst_opp > OPPOSITION_TOL:
            failures.append(f"opposition: {math.degrees(worst_opp):.0f} deg")
        contacts = [Contact(d, SEGMENTS[i], points[k, j], normals[k, j], float(contact_gap[k, j]))
                    for j, (d, i) in enumerate(zip(digits, contact_idx))]
        metrics = {
            "u": float(u[k]), "epsilon": float("nan"), "force_closure": False, "antipodal": None,
            "antipodal_margin_deg": None,
            "max_gap": float(np.abs(contact_gap[k]).max()),
            "max_penetration": float(max(0.0, -gaps[k].min())),
            "digit_overlap": float(max(0.0, overlap[k])),
            "thumb_opposition_deg": math.degrees(opp["thumb_angle"][k]),
            "finger_opposition_deg": math.degrees(opp["finger_angle"][k]),
            "thesis_opposition_error_mm": float(opp["thesis_error"][k] * 1000),
        }
        results.append(GraspCandidate(q[k].copy(), wrist[k].copy(), q[k].copy(), np.zeros(3), 0.0,
                                      contacts, metrics, not failures, failures))
    # The approach sweeps the open hand along several directions, many poses per candidate:
    # only for candidates that pass everything else, best u first, until enough are clear.
    order = sorted((k for k, c in enumerate(results) if c.valid), key=lambda k: results[k].metrics["u"])
    clear = []
    for start in range(0, len(order), scored):
        batch = np.array(order[start:start + scored])
        q_open, approach, standoff, ok = _approach(model, search_surface or surface, grasp, q[batch], wrist[batch],
                                                   {s: f[batch] for s, f in pose.frames.items()})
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
            # Never checked: not proven approachable, so not offered as valid.
            results[k].valid = False
            results[k].failures.append("approach: not checked (enough approachable candidates)")
    return results


def _score(results, surface, mu, scored):
    """Grasp quality (a convex hull per candidate) for the best valid candidates by u, or
    for the least bad invalid one when none is valid (for the report)."""
    valid = sorted((c for c in results if c.valid), key=lambda c: c.metrics["u"])[:scored]
    invalid = [] if valid else sorted((c for c in results if not c.valid),
                                      key=lambda c: (len(c.failures), c.metrics["u"]))[:1]
    for c in valid + invalid:
        pts = np.array([x.point for x in c.contacts])
        inward = -np.array([x.normal for x in c.contacts])
        c.metrics.update(quality.grasp_metrics(pts, inward, surface.centre_of_mass, surface.torque_scale, mu))


def _opposition(surface, points, normals, wrist):
    """Thumb against the virtual finger (SPEC 3, after Iberall): angles, crossing, thesis error."""
    thumb, thumb_n = points[:, 0], normals[:, 0]
    vf = points[:, 1:].mean(axis=1)
    direction = normalize(vf - thumb)
    thumb_angle = np.arccos(np.clip(np.einsum("ni,ni->n", direction, -thumb_n), -1, 1))
    mean_normal = normalize(normals[:, 1:].mean(axis=1))
    finger_angle = np.arccos(np.clip(np.einsum("ni,ni->n", direction, mean_normal), -1, 1))
    inner = thumb[:, None] + (vf - thumb)[:, None] * np.linspace(0.1, 0.9, 9)[:, None]
    crosses = (surface.sdf(inner) < 0).any(axis=1)
    # The thesis condition (4.3) in the hand frame: equal x and z of thumb and combined fingers.
    local = np.einsum("nji,nj->ni", wrist[:, :3, :3], vf - thumb)
    return {"thumb_angle": thumb_angle, "finger_angle": finger_angle, "crosses": crosses,
            "thesis_error": np.hypot(local[:, 0], local[:, 2])}


OPEN_FRACTIONS = (0.35, 0.6, 1.0)


def open_pose(model, grasp, q, fraction):
    """The grasp pose with its grasping digits opened by `fraction` toward an open hand."""
    target = q.copy()
    for f in GRASPS[grasp][1:]:
        for d in ("mcp", "pip", "dip"):
            target[..., DOF_INDEX[f"{f}_{d}"]] = 0.0
        target[..., DOF_INDEX[f"{f}_mcp"]] = math.radians(-10.0)
    for d, v in (("tm", -10.0), ("mcp", 0.0), ("ip", 0.0)):
        target[..., DOF_INDEX[f"thumb_{d}"]] = math.radians(v)
    out = q + fraction * (target - q)
    return model.couple_dip(model.clamp(out))


def _approach(model, surface, grasp, q, wrist, closed_frames=None):
    """Peak-aperture preshape and a straight final approach that keeps the open hand out of the object.

    `closed_frames`: the frames of forward_kinematics(model, q), when the caller has them.
    Returns (open angles (N, n_dof), approach directions (N, 3), stand-off distance, ok (N,)).
    """
    n = len(q)
    standoff = 0.6 * surface.torque_scale + 0.03
    digits = GRASPS[grasp]
    opened = np.stack([open_pose(model, grasp, q, f) for f in OPEN_FRACTIONS], axis=1)   # (N, F, n_dof)
    pose = forward_kinematics(model, opened)
    heads, tails, radii = pose_capsules(pose)
    # Aperture: thumb pad to the virtual finger, compared with the pair width along the axis.
    thumb_axis, _ = _contact_frames(model, grasp, pose, "thumb", 0.65)
    vf_axis = np.mean([_contact_frames(model, grasp, pose, f, 0.65)[0] for f in digits[1:]], axis=0)
    aperture = np.linalg.norm(thumb_axis - vf_axis, axis=-1)
    closed_pose = forward_kinematics(model, q) if closed_frames is None else HandPose(model, closed_frames)
    closed = np.linalg.norm(_contact_frames(model, grasp, closed_pose, "thumb", 0.65)[0]
                            - np.mean([_contact_frames(model, grasp, closed_pose, f, 0.65)[0] for f in digits[1:]],
                                      axis=0), axis=-1)
    wide = aperture >= np.maximum(closed[:, None] + 0.02, 1.3 * closed[:, None])

    directions_h = normalize(np.array([[0.0, 1.0, 0.0], [0.7, 1.0, 0.0], [1.0, 0.4, 0.0], [1.0, 0.0, 0.0]]))
    steps = np.linspace(0.0, 1.0, 6)
    t = np.linspace(0, 1, 4)
    axis_pts = heads[..., None, :] + (tails - heads)[..., None, :] * t[:, None]          # (N, F, S, 4, 3)
    local = transform_points(wrist[:, None, None, None], axis_pts)
    ok = np.zeros(n, bool)
    best_dir = np.zeros((n, 3))
    best_open = q.copy()
    for dh in directions_h:
        # Only the candidates still without a path, and with an opening wide enough.
        todo = np.flatnonzero(~ok & wide.any(axis=1))
        if not len(todo):
            break
        dw = np.einsum("nij,j->ni", wrist[:, :3, :3], dh)[todo]                           # (M, 3)
        offsets = -dw[:, None, :] * (steps * standoff)[None, :, None]                     # (M, T, 3)
        pts = local[todo][:, :, None] + offsets[:, None, :, None, None, :]                # (M, F, T, S, 4, 3)
        clear = (surface.sdf(pts).min(axis=-1) - radii[None, None, None]).min(axis=(-1, -2)) > -PENETRATION_TOL
        good = clear & wide[todo]                                                         # (M, F)
        for fi in range(len(OPEN_FRACTIONS)):
            take = good[:, fi] & ~ok[todo]
            rows = todo[take]
            best_dir[rows] = dw[take]
            best_open[rows] = opened[rows, fi]
            ok[rows] = True
    return best_open, best_dir, standoff, ok


def _rank(cands, ranking, keep):
    def key(c):
        m = c.metrics
        eps = m["epsilon"] if np.isfinite(m["epsilon"]) else -np.inf
        margin = m.get("antipodal_margin_deg") or 0.0
        if ranking == "EPSILON":
            return (not c.valid, -eps, -margin, m["u"])
        return (not c.valid, m["u"], -eps)
    ordered = sorted(cands, key=key)
    out = []
    for c in ordered:
        pts = np.array([x.point for x in c.contacts])
        if any(np.abs(pts - np.array([x.point for x in o.contacts])).max() < 3e-3 for o in out):
            continue
        out.append(c)
        if len(out) == keep:
            break
    return out
