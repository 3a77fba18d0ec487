"""Precision grasps of a sphere, searched in the hand's own frame.

A sphere looks the same from every direction, so the wrist's orientation is free: in the
hand frame H the object's only unknown is its centre c (3 numbers). The search minimises,
over c and every joint DOF but the DIPs (DIP = dip_per_pip x PIP by construction), a
penalty that is zero exactly where the planner's own validation (`planner._evaluate`,
SPEC section 3) passes, with `slack` to spare:

- each contact segment's gap within GAP_TOL - slack of zero;
- no segment deeper than PENETRATION_TOL - slack (the palm is the finger metacarpals);
- no two digits' skins overlapping by more than OVERLAP_TOL - slack;
- each contact on the pad side: within PAD_CONE - angle_slack of the pad normal;
- thumb against the virtual finger: both opposition angles within OPPOSITION_TOL - angle_slack;
- the MCP inequalities, angle_slack inside; the joint limits are the box bounds.

Every term is a squared hinge on a dead zone, measured with the planner's own functions
(`segment_gaps`, `_contact_frames`, `_opposition`, `_OVERLAP_PAIRS`), so a zero penalty is a
pose the validator accepts with the slack to spare; only the approach path is left to
`evaluate` (a yes/no test; the chord from the thumb to the fingers always crosses a ball).
Digits outside the grasp are left out (the planner poses them).

This is the difference from `polish.GraspPenalty`, which aims every gap at zero and every
angle 5 degrees inside its tolerance: five fingertip pads around a 2 cm sphere fit only
within about 0.1 mm of the 1 mm tolerances and 0.5 degrees of the 70-degree pad cone and the
20-degree opposition, and a penalty aimed at the middle of the tolerances settles on a
compromise just outside them (tests/solver/test_sphere_search.py shows it walking away from
a valid pose).

`search` finds grasps from random starts (fingers first, then the thumb, then the dead zones
narrowed to the tolerances); `from_seed` carries a known hand-frame grasp (`SEEDS`, found by
`search`) to another sphere radius or hand length in a fraction of a second to a few seconds,
which is what the planner can use; `margins` reports how close a grasp is to each tolerance;
`smallest_diameter` follows a seed down to the smallest ball it still holds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import planner
from .geometry_ops import normalize, segment_distance
from .kinematics import SEGMENTS, capsules, forward_kinematics
from .model import DOF_INDEX, DOF_NAMES, HandModel
from .surface import Sphere

FREE_DOFS = [i for i, name in enumerate(DOF_NAMES) if not name.endswith("_dip")]
CENTRE_UNIT = 0.1   # the centre in decimetres, so a step in it weighs about as much as a radian
FD_STEP = 1e-6
SLACK = 0.1e-3
ANGLE_SLACK = math.radians(0.5)

# Hand-frame grasps found by `search` (scripts/sphere_five_finger_evidence.py), for a hand of
# any length: the centre and the radius are fractions of the hand length, angles in degrees.
# "nest": the fingers curl around the ball, index and little from its sides (both fully
# abducted outward and flexed 90 degrees at the MCP), middle and ring from beyond it, the
# thumb (fully rolled, TR 100) from the wrist side. Valid for 2.0-3.0 cm balls at HL 0.19 m.
SEEDS = {
    ("FIVE_FINGER", "nest"): {
        "radius": 0.01 / 0.19,
        "centre": (0.054851 / 0.19, 0.067007 / 0.19, -0.007021 / 0.19),
        "angles": {"index_abd": -20.0, "index_mcp": 90.0, "index_pip": 37.22,
                   "middle_abd": 5.91, "middle_mcp": 66.01, "middle_pip": 58.61,
                   "ring_abd": 18.6, "ring_mcp": 60.92, "ring_pip": 57.41,
                   "little_abd": 40.0, "little_mcp": 90.0, "little_pip": 28.7,
                   "thumb_tr": 100.0, "thumb_tm": -10.0, "thumb_mcp": 33.24, "thumb_tw": 15.0, "thumb_ip": 3.87},
    },
    # The same grasp without the thumb's twist, as the planner's analytic thumb IK poses it
    # (thumb_tw = 0); a little less margin (0.09 mm against 0.12 mm).
    ("FIVE_FINGER", "nest_tw0"): {
        "radius": 0.01 / 0.19,
        "centre": (0.055433 / 0.19, 0.067105 / 0.19, -0.006854 / 0.19),
        "angles": {"index_abd": -20.0, "index_mcp": 89.33, "index_pip": 37.61,
                   "middle_abd": 5.7, "middle_mcp": 64.83, "middle_pip": 60.51,
                   "ring_abd": 19.16, "ring_mcp": 58.68, "ring_pip": 59.82,
                   "little_abd": 40.0, "little_mcp": 90.0, "little_pip": 28.44,
                   "thumb_tr": 100.0, "thumb_tm": -9.99, "thumb_mcp": 31.9, "thumb_tw": 0.0, "thumb_ip": 3.87},
    },
}


@dataclass
class SphereGrasp:
    angles: np.ndarray   # (n_dof,) radians
    centre: np.ndarray   # (3,) sphere centre in H, metres
    penalty: float


class SpherePenalty:
    """The validator's constraints for a sphere of `radius` as one dead-zone penalty over (joint DOFs, c)."""

    def __init__(self, model: HandModel, radius: float, grasp="FIVE_FINGER", digits=None, slack=SLACK,
                 angle_slack=ANGLE_SLACK, opposition=True):
        self.model, self.radius, self.grasp = model, float(radius), grasp
        self.digits = tuple(digits) if digits is not None else planner.GRASPS[grasp]
        self.slack, self.angle_slack = slack, angle_slack
        self.opposition = opposition and self.digits[0] == "thumb" and len(self.digits) > 1
        self.sphere = Sphere(np.zeros(3), self.radius)
        self.contact_idx = [SEGMENTS.index(planner.contact_segment(grasp, d)) for d in self.digits]
        # Segments that count: the digits searched for and the palm (digits left out of a
        # partial search are ignored, not posed).
        owner = [s.split("_")[0] for s in SEGMENTS]
        used = np.array([o in self.digits or (s.endswith("metacarpal") and o != "thumb")
                         for o, s in zip(owner, SEGMENTS)])
        self.used = used
        pairs = planner._OVERLAP_PAIRS
        self.pairs = pairs[used[pairs[:, 0]] & used[pairs[:, 1]]]
        self.bounds = ([tuple(model.limits[i]) for i in FREE_DOFS]
                       + [(lo / CENTRE_UNIT, hi / CENTRE_UNIT) for lo, hi in self.centre_box()])
        self.lower, self.upper = np.array(self.bounds).T

    def centre_box(self):
        """Where the centre may be: within the digits' reach of the wrist (generous)."""
        hl = self.model.hand_length
        return [(-0.2 * hl, 1.2 * hl), (-0.3 * hl, 0.9 * hl), (-0.6 * hl, 0.6 * hl)]

    def encode(self, angles, centre):
        return np.clip(np.concatenate([np.asarray(angles)[FREE_DOFS], np.asarray(centre) / CENTRE_UNIT]),
                       self.lower, self.upper)

    def decode(self, x):
        x = np.atleast_2d(x)
        q = np.zeros((len(x), len(DOF_NAMES)))
        q[:, FREE_DOFS] = x[:, :len(FREE_DOFS)]
        return self.model.couple_dip(q), x[:, len(FREE_DOFS):] * CENTRE_UNIT

    def penalty(self, x):
        """Penalties (B,) of variables x (B, n_free + 3); zero: every constraint met with the slack."""
        model, digits = self.model, self.digits
        q, c = self.decode(x)
        heads, tails, radii = capsules(model, q)
        heads, tails = heads - c[:, None], tails - c[:, None]      # the sphere at the origin
        gaps, nearest = planner.segment_gaps(self.sphere, heads, tails, radii)
        gaps = np.where(self.used, gaps, np.inf)
        slack, ang = self.slack, self.angle_slack
        mm, deg = planner.GAP_TOL, max(ang, math.radians(0.5))   # units of the squared hinges

        def hinge(value, limit, unit):
            return (np.maximum(value - limit, 0.0) / unit) ** 2

        total = hinge(np.abs(gaps[:, self.contact_idx]), planner.GAP_TOL - slack, mm).sum(axis=1)
        depth = -np.where(np.isfinite(gaps), gaps, 0.0)
        total += hinge(depth, planner.PENETRATION_TOL - slack, mm).sum(axis=1)
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        overlap = radii[a] + radii[b] - segment_distance(heads[:, a], tails[:, a], heads[:, b], tails[:, b])
        total += hinge(overlap, planner.OVERLAP_TOL - slack, mm).sum(axis=1)
        pose = forward_kinematics(model, q)
        near = nearest[:, self.contact_idx]
        points, normals = self.sphere.closest(near)
        pad_out = np.stack([planner._contact_frames(model, self.grasp, pose, d, 0.5)[1] for d in digits], axis=1)
        toward = normalize(points - near)
        pad_angle = np.arccos(np.clip(np.einsum("ndi,ndi->nd", toward, pad_out), -1, 1))
        total += hinge(pad_angle, planner.PAD_CONE - ang, deg).sum(axis=1)
        if self.opposition:
            opp = planner._opposition(self.sphere, points, normals, np.broadcast_to(np.eye(4), (len(q), 4, 4)))
            for angle in (opp["thumb_angle"], opp["finger_angle"]):
                total += hinge(angle, planner.OPPOSITION_TOL - ang, deg)
        for first, second, lo, hi in model.mcp_difference:
            if first in digits or second in digits:
                d = q[:, DOF_INDEX[f"{first}_mcp"]] - q[:, DOF_INDEX[f"{second}_mcp"]]
                total += hinge(lo + ang - d, 0.0, deg) + hinge(d - (hi - ang), 0.0, deg)
        return total

    def value_and_gradient(self, x):
        step = np.where(x + FD_STEP <= self.upper, FD_STEP, -FD_STEP)
        f = self.penalty(np.vstack([x, x + np.diag(step)]))
        return f[0], (f[1:] - f[0]) / step

    def minimise(self, x0, maxiter=600):
        from scipy.optimize import minimize
        result = minimize(self.value_and_gradient, np.clip(x0, self.lower, self.upper), jac=True,
                          method="L-BFGS-B", bounds=self.bounds, options={"maxiter": maxiter})
        return result.x, float(result.fun)

    def random_start(self, rng):
        x = rng.uniform(self.lower, self.upper)
        hl = self.model.hand_length
        # The centre in front of the palm, between the wrist and the fingertips.
        x[-3:] = np.array([rng.uniform(0.25, 0.85), rng.uniform(0.0, 0.35), rng.uniform(-0.25, 0.15)]) * hl / CENTRE_UNIT
        return x


def wrist_for(centre_hand, sphere_centre, rotation=None):
    """The wrist (world from H, turned by `rotation`, any: a sphere has no orientation) that puts
    the hand-frame centre `centre_hand` on the world `sphere_centre`."""
    rotation = np.eye(3) if rotation is None else np.asarray(rotation, float)
    wrist = np.eye(4)
    wrist[:3, :3] = rotation
    wrist[:3, 3] = np.asarray(sphere_centre, float) - rotation @ np.asarray(centre_hand, float)
    return wrist


def evaluate(model, radius, grasp, angles, centre_hand, mu=0.5, sphere_centre=(0.3, 0.05, 0.0)):
    """The planner's own validation of hand-frame grasps (angles (K, n_dof), centres (K, 3))."""
    angles, centre_hand = np.atleast_2d(angles), np.atleast_2d(centre_hand)
    sphere = Sphere(np.asarray(sphere_centre, float), radius)
    wrist = np.stack([wrist_for(c, sphere_centre) for c in centre_hand])
    return planner._evaluate(model, sphere, grasp, angles, wrist, mu)


def seed_pose(model, name=("FIVE_FINGER", "nest")):
    """(angles (n_dof,) radians, centre (3,) m, radius m) of a seed, scaled to the model's hand length."""
    seed = SEEDS[name]
    q = np.zeros(len(DOF_NAMES))
    for dof, degrees in seed["angles"].items():
        q[DOF_INDEX[dof]] = math.radians(degrees)
    centre = np.array(seed["centre"]) * model.hand_length
    if model.side == "LEFT":
        centre[2] = -centre[2]
    return model.couple_dip(q), centre, seed["radius"] * model.hand_length


def from_seed(model, radius, grasp="FIVE_FINGER", name="nest", slack=SLACK, step=2.5e-3, maxiter=600):
    """A seed grasp (`SEEDS`) carried to a sphere of `radius`: minimisations at radii from the
    seed's to `radius` in steps of at most `step`, each from the last (a fraction of a second
    each). The result's penalty is zero where every constraint holds with the slack."""
    q, centre, seed_radius = seed_pose(model, (grasp, name))
    count = max(1, math.ceil(abs(radius - seed_radius) / step))
    problem = None
    x = None
    for r in np.linspace(seed_radius, radius, count + 1)[1:]:
        problem = SpherePenalty(model, r, grasp, slack=slack)
        x, f = problem.minimise(problem.encode(q, centre) if x is None else x, maxiter)
    q, c = problem.decode(x)
    return SphereGrasp(q[0], c[0], f)


def search(model, radius, grasp="FIVE_FINGER", rng=None, finger_starts=40, keep=2, thumb_starts=15,
           slack=SLACK, maxiter=500, progress=None):
    """Grasps of a sphere of `radius` from random starts, best first.

    1. The fingers of the grasp alone (with the palm): random joint angles and centres.
    2. The `keep` best, each with `thumb_starts` random thumb poses, all digits and the opposition.
    3. Each of those minimised again with the dead zones of `slack`.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    digits = planner.GRASPS[grasp]
    # Stages 1 and 2 aim at the middle of the tolerances (every gap at zero, angles 3 degrees
    # inside): a smoother landscape, and room for the digits still to come.
    rough_slack, rough_angle = planner.GAP_TOL, math.radians(3.0)
    fingers = SpherePenalty(model, radius, grasp, digits=digits[1:], slack=rough_slack, angle_slack=rough_angle,
                            opposition=False)
    found = []
    for i in range(finger_starts):
        found.append(fingers.minimise(fingers.random_start(rng), maxiter))
        if progress:
            progress(f"fingers {i + 1}/{finger_starts}: {found[-1][1]:.3f}")
    found.sort(key=lambda r: r[1])
    whole = SpherePenalty(model, radius, grasp, slack=rough_slack, angle_slack=rough_angle)
    thumb = [k for k, i in enumerate(FREE_DOFS) if DOF_NAMES[i].startswith("thumb")]
    rough = []
    for x, _ in found[:keep]:
        for _ in range(thumb_starts):
            x0 = x.copy()
            x0[thumb] = rng.uniform(whole.lower[thumb], whole.upper[thumb])
            rough.append(whole.minimise(x0, maxiter))
    rough.sort(key=lambda r: r[1])
    final = SpherePenalty(model, radius, grasp, slack=slack)
    out = []
    for x, _ in rough[:max(keep, 4)]:
        xf, f = final.minimise(x, 2000)
        q, c = final.decode(xf)
        out.append(SphereGrasp(q[0], c[0], f))
        if progress:
            progress(f"refined: {f:.4f}")
    return sorted(out, key=lambda g: g.penalty)


def margins(model, radius, grasp, angles, centre):
    """How far inside each SPEC 3 tolerance a hand-frame grasp is (positive: inside), for reports.

    Distances in metres, angles in degrees: per-digit contact gap and pad angle, the deepest
    segment, the worst skin overlap, both opposition angles, the MCP inequalities, and the
    DOFs at a joint limit.
    """
    q = np.asarray(angles, float)[None]
    c = np.asarray(centre, float)
    digits = planner.GRASPS[grasp]
    sphere = Sphere(np.zeros(3), radius)
    heads, tails, radii = capsules(model, q)
    heads, tails = heads - c, tails - c
    gaps, nearest = planner.segment_gaps(sphere, heads, tails, radii)
    idx = [SEGMENTS.index(planner.contact_segment(grasp, d)) for d in digits]
    points, normals = sphere.closest(nearest[:, idx])
    pose = forward_kinematics(model, q)
    pad_out = np.stack([planner._contact_frames(model, grasp, pose, d, 0.5)[1] for d in digits], axis=1)
    toward = normalize(points - nearest[:, idx])
    pad = np.degrees(np.arccos(np.clip(np.einsum("ndi,ndi->nd", toward, pad_out), -1, 1)))[0]
    a, b = planner._OVERLAP_PAIRS[:, 0], planner._OVERLAP_PAIRS[:, 1]
    overlap = radii[a] + radii[b] - segment_distance(heads[0, a], tails[0, a], heads[0, b], tails[0, b])
    worst_pair = int(np.argmax(overlap))
    deepest = int(np.argmin(gaps[0]))
    opp = planner._opposition(sphere, points, normals, np.eye(4)[None])
    mcp = {}
    for first, second, lo, hi in model.mcp_difference:
        d = q[0, DOF_INDEX[f"{first}_mcp"]] - q[0, DOF_INDEX[f"{second}_mcp"]]
        mcp[f"{first}-{second}"] = (math.degrees(d), math.degrees(min(d - lo, hi - d)))
    at_limit = [n for n, v, (lo, hi) in zip(DOF_NAMES, q[0], model.limits) if min(v - lo, hi - v) < math.radians(0.05)]
    return {
        "contact_gap": {d: float(gaps[0, i]) for d, i in zip(digits, idx)},
        "contact_margin": float(planner.GAP_TOL - np.abs(gaps[0, idx]).max()),
        "pad_angle_deg": {d: float(p) for d, p in zip(digits, pad)},
        "pad_margin_deg": float(math.degrees(planner.PAD_CONE) - pad.max()),
        "deepest": (SEGMENTS[deepest], float(-gaps[0, deepest])),
        "penetration_margin": float(planner.PENETRATION_TOL + gaps[0].min()),
        "worst_overlap": (SEGMENTS[a[worst_pair]], SEGMENTS[b[worst_pair]], float(overlap[worst_pair])),
        "overlap_margin": float(planner.OVERLAP_TOL - overlap.max()),
        "opposition_deg": (float(np.degrees(opp["thumb_angle"][0])), float(np.degrees(opp["finger_angle"][0]))),
        "opposition_margin_deg": float(math.degrees(planner.OPPOSITION_TOL)
                                       - np.degrees(max(opp["thumb_angle"][0], opp["finger_angle"][0]))),
        "mcp_deg": mcp,
        "at_limit": at_limit,
    }


def smallest_diameter(model, grasp="FIVE_FINGER", name="nest", step=0.1e-3, maxiter=2000):
    """The smallest sphere diameter (m) at which the seed's family still gives a valid grasp.

    From the seed's diameter down in steps of `step`: at each, a minimisation with the usual
    slack from the last one keeps the pose centred in its tolerances, a second one without
    slack (0.05 degrees for angles) decides, and `evaluate` confirms. Stops at the first
    diameter without one. An upper bound on the smallest diameter a grasp of this type
    reaches (a local search), not a proof that none is smaller. Returns (diameter, SphereGrasp).
    """
    q, centre, radius = seed_pose(model, (grasp, name))
    x = SpherePenalty(model, radius, grasp).encode(q, centre)
    best = None
    diameter = 2 * radius
    while diameter > step:
        centred = SpherePenalty(model, diameter / 2, grasp)
        x, _ = centred.minimise(x, maxiter)
        exact = SpherePenalty(model, diameter / 2, grasp, slack=0.0, angle_slack=math.radians(0.05))
        xe, f = exact.minimise(x, maxiter)
        qe, ce = exact.decode(xe)
        if not (f < 1e-9 and evaluate(model, diameter / 2, grasp, qe, ce)[0].valid):
            break
        best = (diameter, SphereGrasp(qe[0], ce[0], f))
        diameter -= step
    return best
