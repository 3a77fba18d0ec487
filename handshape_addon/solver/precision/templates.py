"""Stage 2: hand templates. An opposition library of hand poses whose thumb pad opposes the
virtual finger (thesis 4.3) at every width, and the templates picked from it for a pair.
"""
from __future__ import annotations

import math

import numpy as np

from .. import disk_cache
from ..errors import PlanningError
from ..geometry_ops import normalize
from ..ik import thumb_ik
from ..kinematics import forward_kinematics, segment_radius
from ..model import DOF_INDEX, DOF_NAMES, FINGERS, HandModel
from ..tolerances import OPPOSITION_CAP
from .contacts import GRASPS, LATERAL_S, PAD_S, THUMB_TILTS, contact_frames, contact_segment, to_right

FINGER_GRID = {"mcp": np.linspace(-10, 90, 11), "pip": np.linspace(0, 110, 12)}
LIBRARY_WIDTHS = np.arange(0.004, 0.16, 0.002)
LIBRARY_OPPOSITION = math.radians(12.0)
# The key pinch presses the thumb pad obliquely onto the side of the index: on an object
# thinner than its squarely opposed widths (a key, a card, a coin) the thumb reaches the
# index's side only tilted (30 degrees at 3 mm apart, 36 touching), and what holds is the
# contacts' own opposition and the pad cone, which validation checks. Below those widths its
# library takes poses up to the opposition cap; the pads' grasps keep the strict limit.
THIN_OPPOSITION = {"LATERAL": OPPOSITION_CAP}
# The key pinch's templates: (pitch of the index onto the face, contact fraction along its
# middle phalanx). Square on a face, as the thumb faces the index's side, at its middle (edges,
# curved faces); pitched 2 degrees onto its distal part, the proximal and distal phalanges
# within a millimetre of a broad flat face; and pitched 5 degrees onto its distal end, the
# proximal clear by a millimetre more (a thin plate's or a gear's face, faceted hulls).
LATERAL_PITCH = math.radians(2.0)
LATERAL_KINDS = ((0.0, 0.5), (LATERAL_PITCH, LATERAL_S[1]), (math.radians(5.0), 1.0))
# The grasps whose library takes the thumb turned in its flexion plane below the widths its pad
# faces squarely (_library): pens and pencils across for ours (from 0.6 cm), what is under
# 5.2 cm for Rigify's. Not five fingers: their four pads crowd around what is thinner
# (five-finger grasps of 0.6-1.4 cm balls from such poses all failed validation).
TILTED_THIN = ("PINCH", "TRIPOD")
CONE_ANGLES = np.radians([0.0, 6.0, 12.0])
CONE_AZIMUTHS = np.radians(np.arange(0, 360, 45))
# Fingers beyond the index flex a little more than it, as they do in a natural reach
# (the MCP inequalities of thesis 3.2 allow it).
SYNERGY_MCP = {"index": 0.0, "middle": 4.0, "ring": 8.0, "little": 12.0}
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
_LIBRARY_CACHE: dict = {}


def square_width(model: HandModel, grasp: str):
    """The smallest width (metres) at which the library's thumb faces the virtual finger
    squarely (within LIBRARY_OPPOSITION) and untilted; thinner ones are taken with the thumb
    turned in its plane (TILTED_THIN) or obliquely (THIN_OPPOSITION), and their opposition
    pairs come after the others (pairs.opposition_pairs)."""
    return float(opposition_library(model, grasp)["square_min"])


def aperture_limits(model: HandModel, grasp: str):
    """(smallest, largest) object width in metres between the thumb and the virtual finger."""
    lib = opposition_library(model, grasp)
    return float(lib["width"].min()), float(lib["width"].max())


def cone(axis):
    """Unit directions (K, D, 3): each axis (K, 3) and directions tilted from it by CONE_ANGLES."""
    helper = np.where(np.abs(axis[:, :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    e1 = normalize(np.cross(axis, helper))
    e2 = np.cross(axis, e1)
    dirs = [axis]
    for a in CONE_ANGLES[1:]:
        for b in CONE_AZIMUTHS:
            dirs.append(math.cos(a) * axis + math.sin(a) * (math.cos(b) * e1 + math.sin(b) * e2))
    return np.stack(dirs, axis=1)


def forget_libraries():
    """Drop the libraries this process holds (the disk's stay): the next plan reads or builds them."""
    _LIBRARY_CACHE.clear()


def opposition_library(model: HandModel, grasp: str):
    """Hand poses whose thumb pad opposes the virtual finger (thesis 4.3), over a range of widths.

    Exact opposition is a thin set in joint space (four angular conditions on six
    flexions), so it is constructed, not sampled: for every finger pose of a grid (MCP and
    PIP shared by the grasping fingers) and every width, the thumb contact is placed at
    that width along directions close to the virtual finger's pad normal, and the thumb's
    analytic IK decides which direction it can face exactly. Cached per model and grasp, in
    memory and on disk (solver/disk_cache.py).
    """
    key = (model.source, model.hand_length, model.side, grasp)
    if key in _LIBRARY_CACHE:
        return _LIBRARY_CACHE[key]
    lib = disk_cache.load(model, grasp)
    if lib is not None:
        lib["square"] = int(lib["square"])
    else:
        kinds = LATERAL_KINDS if grasp == "LATERAL" else ((0.0, PAD_S[1]),)
        lib = _merged([_library(model, grasp, s_mid, pitch) for pitch, s_mid in kinds])
        disk_cache.save(model, grasp, lib)
    _LIBRARY_CACHE[key] = lib
    return lib


def _merged(libs):
    """One library of several (each's abduction variants numbered on): every square pose
    first, then every oblique thin one, as `templates` expects."""
    if len(libs) == 1:
        return libs[0]
    offsets = np.cumsum([0] + [len(lib["widest"]) for lib in libs[:-1]])
    # Oblique poses only below every kind's square ones: where one kind faces a width
    # squarely, another's oblique pose at it is not needed.
    square_min = min(lib["width"][:lib["square"]].min() for lib in libs)
    rows = [np.arange(lib["square"]) for lib in libs]
    rows += [lib["square"] + np.flatnonzero(lib["width"][lib["square"]:] < square_min) for lib in libs]
    parts = libs + libs
    out = {k: np.concatenate([part[k][r] + (o if k == "variant" else 0) for part, r, o in
                              zip(parts, rows, np.concatenate([offsets, offsets]))])
           for k in ("q", "thumb_contact", "vf", "axis", "align", "width", "error", "variant", "lead")}
    out["square"] = sum(lib["square"] for lib in libs)
    out["square_min"] = min(lib["square_min"] for lib in libs)
    out["widest"] = np.concatenate([lib["widest"] for lib in libs])
    return out


def _library(model, grasp, s_mid, pitch):
    """The library of one contact fraction `s_mid` along the virtual finger's segment and one
    pitch of the key pinch's index onto the face (LATERAL_KINDS)."""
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
    pads, outs = [], []
    for f in fingers:
        axis, out = contact_frames(model, grasp, pose, f, s_mid)
        pads.append(axis + segment_radius(model, contact_segment(grasp, f)) * out)
        outs.append(out)
    vf = np.mean(pads, axis=0)                                          # (F, 3)
    vf_out = normalize(np.mean(outs, axis=0))
    dirs = cone(vf_out)                                                # (F, D, 3)
    tilt = np.arccos(np.clip(np.einsum("fdi,fi->fd", dirs, vf_out), -1, 1))
    widths = LIBRARY_WIDTHS
    contact = vf[:, None, None] + widths[None, :, None, None] * dirs[:, None]   # (F, W, D, 3)
    r_t = segment_radius(model, "thumb_distal")
    target = to_right(model, contact + r_t * dirs[:, None])
    desired = to_right(model, np.broadcast_to(-dirs[:, None], target.shape))
    best_err = np.full(target.shape[:-1], np.inf)
    best_angles = np.zeros(target.shape[:-1] + (5,))
    _fit_thumb(model, target, desired, tilt, best_err, best_angles, (0.0,))
    squarely = (best_err <= LIBRARY_OPPOSITION).any(axis=(0, 2))
    if not squarely.any():
        raise PlanningError(f"the hand model {model.source} has no pose where the thumb opposes the "
                            f"{'index side' if grasp == 'LATERAL' else 'finger pads'}")
    first_square = int(np.argmax(squarely))
    square_min = widths[first_square]
    if grasp in TILTED_THIN:
        # Below the widths its pad faces squarely, the thumb would need its IP joint to
        # hyperextend (on Rigify's hand, whose thumb turns about its metacarpal's head nearer
        # the wrist and more palmar than ours, below 5.2 cm): it faces them turned in its
        # flexion plane, as the refine's thumb IK turns it. Only there, so the square widths
        # keep their poses; and their pairs and templates come after the square ones.
        turned = THUMB_TILTS[(THUMB_TILTS != 0.0) & (np.abs(THUMB_TILTS) <= LIBRARY_OPPOSITION)]
        thin = slice(first_square)  # the widths ascend: views, updated in place
        _fit_thumb(model, target[:, thin], desired[:, thin], tilt, best_err[:, thin], best_angles[:, thin], turned)
    d_best = np.argmin(best_err, axis=2)                                # (F, W)
    take = lambda a: np.take_along_axis(a, d_best[..., None, None] if a.ndim == 4 else d_best[..., None], 2)[:, :, 0]  # noqa: E731
    err = take(best_err)
    # The thumb turned below its square widths is taken as the oblique thin poses are: after the
    # square ones, where none of those is near (templates).
    square = (err <= LIBRARY_OPPOSITION) & (widths >= square_min)
    thinner = widths < square_min
    # The square poses first, the oblique thin ones after them (templates picks among each apart).
    fi, wi = (np.concatenate(a) for a in zip(np.nonzero(square), np.nonzero(
        thinner & (err <= THIN_OPPOSITION.get(grasp, LIBRARY_OPPOSITION)))))
    angles = take(best_angles)[fi, wi]
    q = finger_q[fi].copy()
    q[:, [DOF_INDEX[f"thumb_{d}"] for d in ("tr", "tm", "mcp", "tw", "ip")]] = angles
    direction = take(dirs[:, None].repeat(len(widths), 1))[fi, wi]
    align = _alignment(pose, fi, direction, vf_out, int(square.sum()), pitch)
    return {"q": q, "thumb_contact": take(contact)[fi, wi], "vf": vf[fi], "axis": -direction, "align": align,
            "width": widths[wi], "error": err[fi, wi], "variant": variant[fi], "square": int(square.sum()),
            "lead": np.full(len(fi), s_mid), "square_min": square_min,
            "widest": model.hand_length * np.array([a.get("widest", np.inf) for a in TEMPLATE_ABDUCTION[grasp]])}


def _fit_thumb(model, target, desired, tilt, best_err, best_angles, thumb_tilts):
    """Keep in `best_err` and `best_angles` (updated in place) the thumb IK solution of least
    pad error over the pad fractions and `thumb_tilts`, each no better than its direction's
    `tilt` off the virtual finger's normal."""
    for s in PAD_S:
        for thumb_tilt in thumb_tilts:
            angles, reach, within, err = thumb_ik(model, target, desired, s, thumb_tilt)
            err = np.where(reach & within, np.maximum(err, tilt[:, None]), np.inf)
            better = err < best_err
            best_err[better] = err[better]
            best_angles[better] = angles[better]


def _alignment(pose, fi, direction, vf_out, n_square, pitch):
    """The direction (K, 3) the screen aligns with the pair's chord, per library pose (finger
    pose fi, the thumb's direction; the n_square square poses first): the thumb's own, or
    with a `pitch` (a key pinch's, LATERAL_KINDS) the index side's normal turned by it.

    The index's proximal phalanx is thicker than its middle one: laid flat on a face, the
    middle phalanx would push the proximal's end a millimetre into it; pitched, its distal
    end leads and the proximal stays clear. For an oblique thin pose the side's normal, not
    the thumb's direction (up to 12 degrees off it, which at 3 mm moves the thumb's contact
    under a millimetre but would tilt the index onto its end)."""
    if pitch == 0.0:
        return -direction
    align = -direction.copy()
    align[n_square:] = -vf_out[fi[n_square:]]
    along = pose.frames["index_middle"][fi, :3, 0]
    return normalize(math.cos(pitch) * align - math.sin(pitch) * along)


def templates(model, grasp, widths, per_variant=5):
    """Library poses for each width (M): the best-opposed ones within a few millimetres of it;
    oblique thin ones only where too few square ones are near it."""
    lib = opposition_library(model, grasp)
    widths = np.asarray(widths, float)
    close = np.abs(lib["width"][None] - widths[:, None]) <= 0.1 * widths[:, None] + 3e-3
    variants = np.unique(lib["variant"])
    share, square = per_variant, lib["square"]
    picks, oks = [], []
    # Every abduction variant gets its share (up to its widest), so spread fingers (large
    # objects), converging and fanned ones (small objects) are all tried.
    for v in variants:
        usable = close & (lib["variant"] == v)[None] & (widths <= lib["widest"][v])[:, None]
        score = np.where(usable, lib["error"][None], np.inf)
        pick = np.argsort(score[:, :square], axis=1)[:, :share]
        ok = np.isfinite(np.take_along_axis(score, pick, axis=1))
        if square < len(lib["q"]):
            # Fewer thin poses than picks (a hand of other proportions): past the thin ones the
            # square pick stays, not ok.
            thin = pick.copy()
            order = square + np.argsort(score[:, square:], axis=1)[:, :pick.shape[1]]
            thin[:, :order.shape[1]] = order
            pick = np.where(ok, pick, thin)
            ok = np.isfinite(np.take_along_axis(score, pick, axis=1))
        picks.append(pick)
        oks.append(ok)
    pick, ok = np.concatenate(picks, axis=1), np.concatenate(oks, axis=1)
    return {"q": lib["q"][pick], "ok": ok, "thumb_contact": lib["thumb_contact"][pick], "vf": lib["vf"][pick],
            "axis": lib["axis"][pick], "align": lib["align"][pick], "lead": lib["lead"][pick]}
