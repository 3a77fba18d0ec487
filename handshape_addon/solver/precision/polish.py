"""A local, generic polish of a whole grasp pose: the planner's constraints as one penalty.

The planner's search is structured (opposition library, analytic IK, closing); when none of
its candidates is valid, the best of them are polished by minimising this penalty over all
joint DOFs and the wrist pose at once (L-BFGS-B). The same penalty, from random starts, is
the generic-optimiser baseline of benchmarks/precision.py.

Variables: every joint DOF but the DIPs (set to dip_per_pip x PIP, so the coupling holds by
construction), the wrist translation in decimetres (so a step in it weighs about as much as
a radian of an angle: L-BFGS is sensitive to scaling) and the wrist rotation vector. One
penalty term per planner constraint, each a squared violation in units of its tolerance and
aimed a little inside it, so a total below 1 means every one is met. Tight fits (five pads
around a 2 cm ball) are valid only at the edges of the tolerances, where this centred
penalty is not small: when its polish finds nothing valid, the planner finishes the polished
poses with DeadZonePenalty, the same terms as hinges only outside the tolerances. Not in
either penalty: the approach path and the opposition chord crossing the object (yes/no tests
without a gradient); validation checks both. L-BFGS-B because with the constraints in the
penalty only box bounds (the joint limits) remain; the gradient is by forward differences,
all perturbed poses in one vectorised call.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry_ops import axis_angle, normalize, segment_distance, transform_points
from ..kinematics import SEGMENTS, forward_kinematics, segment_radius
from ..model import DOF_INDEX, DOF_NAMES
from ..tolerances import GAP_TOL, OVERLAP_TOL, PAD_CONE, PENETRATION_TOL, opposition_limit
from .contacts import GRASPS, contact_frames, contact_segment
from .validate import OVERLAP_PAIRS, opposition, segment_gaps

FREE_DOFS = [i for i, name in enumerate(DOF_NAMES) if not name.endswith("_dip")]
# A relaxed, half-open precision preshape (degrees), the centre of the random starts.
PRESHAPE = {"index_mcp": 30, "index_pip": 35, "middle_mcp": 35, "middle_pip": 40, "ring_mcp": 40, "ring_pip": 45,
            "little_mcp": 45, "little_pip": 50, "little_abd": 8,
            "thumb_tr": 60, "thumb_tm": 15, "thumb_mcp": 20, "thumb_ip": 25}
START_NOISE = math.radians(12.0)
TRANSLATION_UNIT = 0.1
FD_STEP = 1e-6
MARGIN = math.radians(5.0)
# The dead zone's room to spare inside the tolerances (the validator measures on the exact
# surface, the polish on the search surface).
SLACK = 0.1e-3
ANGLE_SLACK = math.radians(0.5)


class SmoothClosest:
    """A mesh's search proxy as the polish sees it: its closest points from the gradient of its
    distance field, not from the nearest of its surface samples.

    The proxy's own `closest` (the nearest sample's normal and tangent plane) jumps wherever
    the nearest sample changes face, across an edge or along a curve; the pad-side and
    opposition terms follow the jump, a forward difference across one reads as a gradient of
    1e8-1e10, and L-BFGS-B stops on a failed line search within a few iterations (measured on
    the corpus's 4 cm boxes, soups and gears: 0-16 iterations, penalties 1-40). The gradient
    (central differences half a voxel wide) of the continuous trilinear field moves
    continuously, and for an exact distance field it points from the closest point itself."""

    def __init__(self, proxy):
        self.proxy = proxy
        self.step = 0.5 * proxy.voxel
        self.centre_of_mass, self.torque_scale, self.extents = proxy.centre_of_mass, proxy.torque_scale, proxy.extents
        self.kind = proxy.kind

    def sdf(self, points):
        return self.proxy.sdf(points)

    def closest(self, points):
        p = np.asarray(points, float)
        grad = np.stack([self.proxy.sdf(p + self.step * e) - self.proxy.sdf(p - self.step * e) for e in np.eye(3)], -1)
        n = grad / np.maximum(np.linalg.norm(grad, axis=-1, keepdims=True), 1e-12)
        return p - self.proxy.sdf(p)[..., None] * n, n


class GraspPenalty:
    """Aimed at the middle of the tolerances: every contact gap, depth and overlap at zero,
    every angle MARGIN inside its tolerance (MARGIN is also the angles' unit)."""

    distance_limits = (0.0, 0.0, 0.0)   # |contact gap|, depth, skin overlap (m): where their hinges start
    angle_margin = MARGIN

    def __init__(self, model, surface, grasp, friction=0.5):
        # A mesh's proxy through SmoothClosest, so that the penalty is continuous.
        self.model, self.grasp = model, grasp
        self.surface = SmoothClosest(surface) if getattr(surface, "kind", None) == "PROXY" else surface
        self.opposition_limit = opposition_limit(friction)
        self.digits = GRASPS[grasp]
        self.contact_idx = [SEGMENTS.index(contact_segment(grasp, d)) for d in self.digits]
        self.radii = np.array([segment_radius(model, s) for s in SEGMENTS])
        centre = np.asarray(surface.centre_of_mass)
        reach = 0.3 / TRANSLATION_UNIT
        self.bounds = ([tuple(model.limits[i]) for i in FREE_DOFS]
                       + [(c / TRANSLATION_UNIT - reach, c / TRANSLATION_UNIT + reach) for c in centre]
                       # A little beyond pi so the rotation vector never sticks at a bound.
                       + [(-4.0, 4.0)] * 3)
        self.lower, self.upper = np.array(self.bounds).T

    def encode(self, q, wrist):
        from scipy.spatial.transform import Rotation
        x = np.concatenate([q[FREE_DOFS], wrist[:3, 3] / TRANSLATION_UNIT, Rotation.from_matrix(wrist[:3, :3]).as_rotvec()])
        return np.clip(x, self.lower, self.upper)

    def random_start(self, rng):
        """The preshape with noise, any orientation, the object between thumb and index."""
        from scipy.spatial.transform import Rotation
        q = np.zeros(len(DOF_NAMES))
        for name, degrees in PRESHAPE.items():
            q[DOF_INDEX[name]] = math.radians(degrees)
        q = self.model.couple_dip(self.model.clamp(q + rng.uniform(-START_NOISE, START_NOISE, q.shape)))
        pose = forward_kinematics(self.model, q)
        aperture = (pose.fingertip("thumb") + pose.fingertip("index")) / 2
        rotation = Rotation.random(random_state=rng)
        translation = np.asarray(self.surface.centre_of_mass) - rotation.apply(aperture) + rng.normal(0, 0.005, 3)
        x = np.concatenate([q[FREE_DOFS], translation / TRANSLATION_UNIT, rotation.as_rotvec()])
        return np.clip(x, self.lower, self.upper)

    def decode(self, x):
        q = np.zeros((len(x), len(DOF_NAMES)))
        q[:, FREE_DOFS] = x[:, :len(FREE_DOFS)]
        q = self.model.couple_dip(q)
        rotvec = x[:, -3:]
        wrist = np.zeros((len(x), 4, 4))
        wrist[:, :3, :3] = axis_angle(rotvec, np.linalg.norm(rotvec, axis=1))
        wrist[:, :3, 3] = x[:, -6:-3] * TRANSLATION_UNIT
        wrist[:, 3, 3] = 1.0
        return q, wrist

    def penalty(self, x):
        """Penalties (B,) of poses x (B, n_free + 6)."""
        model, surface = self.model, self.surface
        gap_limit, depth_limit, overlap_limit = self.distance_limits
        margin = self.angle_margin
        q, wrist = self.decode(x)
        pose = forward_kinematics(model, q)
        heads = transform_points(wrist[:, None], np.stack([pose.head(s) for s in SEGMENTS], -2))
        tails = transform_points(wrist[:, None], np.stack([pose.tail(s) for s in SEGMENTS], -2))
        gaps, nearest = segment_gaps(surface, heads, tails, self.radii)
        contact_near = nearest[:, self.contact_idx]
        points, normals = surface.closest(contact_near)
        total = ((np.maximum(np.abs(gaps[:, self.contact_idx]) - gap_limit, 0.0) / GAP_TOL) ** 2).sum(axis=1)
        total += ((np.maximum(-gaps - depth_limit, 0.0) / PENETRATION_TOL) ** 2).sum(axis=1)
        a, b = OVERLAP_PAIRS[:, 0], OVERLAP_PAIRS[:, 1]
        overlap = self.radii[a] + self.radii[b] - segment_distance(heads[:, a], tails[:, a], heads[:, b], tails[:, b])
        total += ((np.maximum(overlap - overlap_limit, 0.0) / OVERLAP_TOL) ** 2).sum(axis=1)
        opp = opposition(surface, points, normals, wrist)
        for angle in (opp["thumb_angle"], opp["finger_angle"]):
            total += (np.maximum(angle - (self.opposition_limit - margin), 0.0) / margin) ** 2
        # The validator's pad-side test: the surface seen from the contact axis lies on the pad side.
        pad_out = np.stack([contact_frames(model, self.grasp, pose, d, 0.5)[1] for d in self.digits], 1)
        pad_out = np.einsum("nij,ndj->ndi", wrist[:, :3, :3], pad_out)
        toward = normalize(points - contact_near)
        pad_angle = np.arccos(np.clip(np.einsum("ndi,ndi->nd", toward, pad_out), -1, 1))
        total += ((np.maximum(pad_angle - (PAD_CONE - margin), 0.0) / margin) ** 2).sum(axis=1)
        for first, second, lo, hi in model.mcp_difference:
            d = q[:, DOF_INDEX[f"{first}_mcp"]] - q[:, DOF_INDEX[f"{second}_mcp"]]
            total += (np.maximum(lo + margin - d, 0.0) / margin) ** 2 + (np.maximum(d - hi + margin, 0.0) / margin) ** 2
        return total

    def value_and_gradient(self, x):
        step = np.where(x + FD_STEP <= self.upper, FD_STEP, -FD_STEP)
        batch = np.vstack([x, x + np.diag(step)])
        f = self.penalty(batch)
        return f[0], (f[1:] - f[0]) / step

    def minimise(self, x0, maxiter=150):
        from scipy.optimize import minimize
        result = minimize(self.value_and_gradient, x0, jac=True, method="L-BFGS-B", bounds=self.bounds,
                          options={"maxiter": maxiter})
        return result.x, float(result.fun), int(result.nit)


class DeadZonePenalty(GraspPenalty):
    """Zero anywhere inside every tolerance (SLACK, ANGLE_SLACK to spare): each term a squared
    hinge only outside it. Aimed at the middle, GraspPenalty walks away from tight fits, where
    no pose is both in contact and well inside the angles (five pads around a 2 cm ball meet
    the 70-degree pad cone and the 1 mm overlap within a fraction of a degree and of a
    millimetre); from its result this penalty settles on the nearest pose that is valid."""

    distance_limits = (GAP_TOL - SLACK, PENETRATION_TOL - SLACK, OVERLAP_TOL - SLACK)
    angle_margin = ANGLE_SLACK


def polish_steps(model, surface, grasp, friction, candidates, maxiter=150, dead_zone=False):
    """Polish the given planner candidates (anything with .angles and .wrist), one per step
    (solver/progress.py), with GraspPenalty or, `dead_zone`, DeadZonePenalty; returns
    (q (K, n_dof), wrist (K, 4, 4))."""
    problem = (DeadZonePenalty if dead_zone else GraspPenalty)(model, surface, grasp, friction)
    xs = []
    for c in candidates:
        xs.append(problem.minimise(problem.encode(c.angles, c.wrist), maxiter)[0])
        yield len(xs) / len(candidates), "polishing the best tries"
    return problem.decode(np.array(xs))


def random_start_steps(model, surface, grasp, friction, rng, starts, maxiter=150):
    """Whole-pose minimisations from `starts` random starts, one per step; returns (q, wrist) as polish_steps."""
    problem = GraspPenalty(model, surface, grasp, friction)
    xs = []
    for _ in range(starts):
        xs.append(problem.minimise(problem.random_start(rng), maxiter)[0])
        yield len(xs) / starts, "trying random starts"
    return problem.decode(np.array(xs))
