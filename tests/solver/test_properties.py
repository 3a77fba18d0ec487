"""Property-based tests (hypothesis) of the solver: IK against FK, IK limits, epsilon, the precision.

Every test is derandomised (the same examples on every run, so CI is deterministic) and has
no deadline (the machine is shared; timings are noisy).
"""
import functools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from handshape_addon.solver import (DOF_INDEX, DOF_NAMES, FINGERS, HAND_LENGTH_RANGE, forward_kinematics, load_model,
                                    precision)
from handshape_addon.solver.ik import finger_ik, thumb_ik
from handshape_addon.solver.precision import PlanOptions
from handshape_addon.solver.precision.contacts import LATERAL_S, PAD_S, THUMB_TILTS
from handshape_addon.solver.quality import epsilon, primitive_wrenches
from handshape_addon.solver.surface import Box, Cylinder, Sphere
from handshape_addon.solver.tolerances import GAP_TOL

PROPERTY = settings(derandomize=True, deadline=None, max_examples=300, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
HULLS = settings(PROPERTY, max_examples=200)  # a convex hull and a linear programme each
MIRROR = np.array([1.0, 1.0, -1.0])
TOL = 1e-9  # radians: every angle the IK returns lies inside its limits (it clips them)
FINGER_PARTS = ("abd", "mcp", "pip", "dip")
THUMB_PARTS = ("tr", "tm", "mcp", "tw", "ip")
THUMB_COLS = [DOF_INDEX[f"thumb_{d}"] for d in THUMB_PARTS]


@functools.cache
def model_for(hand_length, side):
    return load_model(hand_length=hand_length, side=side)


hand_lengths = st.sampled_from([HAND_LENGTH_RANGE[0], 0.15, 0.19, 0.23, HAND_LENGTH_RANGE[1]])
sides = st.sampled_from(["RIGHT", "LEFT"])
fractions = st.floats(0.0, 1.0)


def fraction_of(lo, hi, t):
    return lo + t * (hi - lo)


def to_right(model, v):
    """H of the model's side to H of the right hand, as the planner hands targets to the IK."""
    return np.asarray(v) * MIRROR if model.side == "LEFT" else np.asarray(v)


def pose_from(model, digit_angles):
    """A full pose (n_dof,) from {dof: fraction of its range}; DIP = 2/3 PIP."""
    q = np.zeros(len(DOF_NAMES))
    for dof, t in digit_angles.items():
        lo, hi = model.limits[DOF_INDEX[dof]]
        q[DOF_INDEX[dof]] = fraction_of(lo, hi, t)
    return model.couple_dip(q)


def assert_inside_limits(model, cols, angles):
    lim = model.limits[cols]
    assert np.all(angles >= lim[:, 0] - TOL) and np.all(angles <= lim[:, 1] + TOL), (
        f"IK returned {np.degrees(angles)} deg outside {np.degrees(lim).tolist()}")


def finger_point(model, finger, q, segment, s):
    f = forward_kinematics(model, q).frames[f"{finger}_{segment}"]
    length = model.fingers[finger].lengths[1 if segment == "middle" else 2]
    return f[..., :3, 3] + s * length * f[..., :3, 0]


def thumb_point(model, q, s):
    f = forward_kinematics(model, q).frames["thumb_distal"]
    return f[..., :3, 3] + s * model.thumb.lengths[2] * f[..., :3, 0], f[..., :3, 1]


# -- IK of FK ---------------------------------------------------------------------------------

# The finger IK assumes DIP = 2/3 PIP (it solves a one-parameter chain). The MCP
# inequalities couple neighbouring fingers and do not enter one finger's IK: the other
# fingers share its MCP flexion (a difference of 0 satisfies them) so the pose is one the
# planner may write.
@PROPERTY
@given(hand_length=hand_lengths, side=sides, finger=st.sampled_from(FINGERS),
       abd=fractions, mcp=fractions, pip=fractions,
       contact=st.one_of(st.tuples(st.just("distal"), st.one_of(st.sampled_from(PAD_S), fractions)),
                         st.tuples(st.just("middle"), st.one_of(st.sampled_from(LATERAL_S), fractions))))
def test_finger_ik_of_fk_gives_back_the_target(hand_length, side, finger, abd, mcp, pip, contact):
    model = model_for(hand_length, side)
    segment, s = contact
    q = pose_from(model, {f"{finger}_abd": abd, f"{finger}_pip": pip} | {f"{f}_mcp": mcp for f in FINGERS})
    assert model.mcp_inequalities_hold(q)
    target = finger_point(model, finger, q, segment, s)
    angles, reachable, within = finger_ik(model, finger, to_right(model, target), s, segment)
    assert reachable and within
    cols = [DOF_INDEX[f"{finger}_{d}"] for d in FINGER_PARTS]
    assert_inside_limits(model, cols, angles)
    assert angles[3] == pytest.approx(model.dip_per_pip * angles[2], abs=1e-12)
    q2 = q.copy()
    q2[cols] = angles
    assert np.abs(finger_point(model, finger, q2, segment, s) - target).max() <= 1e-6


# The thumb IK assumes thumb_tw = 0 (the planar thumb the planner poses).
@PROPERTY
@given(hand_length=hand_lengths, side=sides, tr=fractions, tm=fractions, mcp=fractions, ip=fractions,
       s=st.one_of(st.sampled_from(PAD_S), fractions), tilt=st.sampled_from(THUMB_TILTS))
def test_thumb_ik_of_fk_gives_back_the_target(hand_length, side, tr, tm, mcp, ip, s, tilt):
    model = model_for(hand_length, side)
    q = pose_from(model, {"thumb_tr": tr, "thumb_tm": tm, "thumb_mcp": mcp, "thumb_ip": ip})
    q[DOF_INDEX["thumb_tw"]] = 0.0
    target, pad_normal = thumb_point(model, q, s)
    # With the pad normal the pose has, the exact pose is a solution; with a tilt (the
    # planner's search), any in-limit solution must still put the pad point on the target.
    angles, reachable, within, error = thumb_ik(model, to_right(model, target), to_right(model, pad_normal), s,
                                                tilt)
    if tilt == 0.0:
        assert reachable and within and error <= 1e-6
    assert_inside_limits(model, THUMB_COLS, angles)
    if reachable and within:
        q2 = q.copy()
        q2[THUMB_COLS] = angles
        assert np.abs(thumb_point(model, q2, s)[0] - target).max() <= 1e-6


# -- IK limits on any target ------------------------------------------------------------------

vectors = st.tuples(*[st.floats(-1.0, 1.0)] * 3)


@PROPERTY
@given(hand_length=hand_lengths, finger=st.sampled_from(FINGERS), offset=vectors, scale=st.floats(0.0, 2.0),
       contact=st.tuples(st.sampled_from(["distal", "middle"]), fractions))
def test_finger_ik_never_returns_an_angle_outside_its_limits(hand_length, finger, offset, scale, contact):
    # Targets anywhere within two hand lengths of the MCP: reachable or not. The answer is
    # either a solution (reachable and within the limits) that puts the point on the
    # target, or a clear 'no solution' (a False flag); its angles are never out of limits.
    model = model_for(hand_length, "RIGHT")
    segment, s = contact
    f = model.fingers[finger]
    target = f.mcp + scale * hand_length * np.asarray(offset)
    angles, reachable, within = finger_ik(model, finger, target, s, segment)
    cols = [DOF_INDEX[f"{finger}_{d}"] for d in FINGER_PARTS]
    assert_inside_limits(model, cols, angles)
    assert angles[3] == pytest.approx(model.dip_per_pip * angles[2], abs=1e-12)
    # Independently: nothing beyond the straight finger's reach is reachable.
    straight = f.lengths[0] + (s * f.lengths[1] if segment == "middle" else f.lengths[1] + s * f.lengths[2])
    if np.linalg.norm(target - f.mcp) > straight + 1e-6:
        assert not reachable
    if reachable and within:
        q = model.zero_pose()
        q[cols] = angles
        assert np.abs(finger_point(model, finger, q, segment, s) - target).max() <= 1e-6


@PROPERTY
@given(hand_length=hand_lengths, offset=vectors, scale=st.floats(0.0, 2.0), normal=vectors, s=fractions,
       tilt=st.sampled_from(THUMB_TILTS))
def test_thumb_ik_never_returns_an_angle_outside_its_limits(hand_length, offset, scale, normal, s, tilt):
    assume(np.linalg.norm(normal) > 1e-3)
    model = model_for(hand_length, "RIGHT")
    t = model.thumb
    target = t.cmc + scale * hand_length * np.asarray(offset)
    angles, reachable, within, error = thumb_ik(model, target, np.asarray(normal), s, tilt)
    assert_inside_limits(model, THUMB_COLS, angles)
    assert 0.0 <= error <= math.pi + 1e-12
    if np.linalg.norm(target - t.cmc) > sum(t.lengths[:2]) + s * t.lengths[2] + 1e-6:
        assert not reachable
    if reachable and within:
        q = model.zero_pose()
        q[THUMB_COLS] = angles
        assert np.abs(thumb_point(model, q, s)[0] - target).max() <= 1e-6


# -- Ferrari-Canny epsilon ------------------------------------------------------------------------

def hull_distance(wrenches):
    """Independent of qhull: the L-infinity distance from the origin to the wrenches' convex hull.

    A linear programme over convex weights lam >= 0, sum lam = 1: minimise d subject to
    -d <= (W^T lam)_i <= d. Zero exactly when the origin is in the (closed) hull.
    """
    n = len(wrenches)
    cost = np.zeros(n + 1)
    cost[-1] = 1.0
    upper = np.hstack([wrenches.T, -np.ones((6, 1))])
    lower = np.hstack([-wrenches.T, -np.ones((6, 1))])
    a_eq = np.hstack([np.ones((1, n)), np.zeros((1, 1))])
    result = linprog(cost, A_ub=np.vstack([upper, lower]), b_ub=np.zeros(12), A_eq=a_eq, b_eq=[1.0],
                     bounds=[(0, None)] * (n + 1), method="highs")
    assert result.status == 0, result.message
    return result.fun


def unit_vectors(count):
    """`count` unit vectors: spread at random (from a seed), or hypothesis's own choices
    (which favour coincident and axis-aligned ones)."""
    spread = st.integers(0, 2 ** 32 - 1).map(lambda seed: np.random.default_rng(seed).normal(size=(count, 3)))
    chosen = st.lists(st.tuples(*[st.floats(-1.0, 1.0)] * 3), min_size=count, max_size=count).map(np.array)

    def unit(v):
        v = v + [0.0, 0.0, 1e-3] * (np.linalg.norm(v, axis=1) < 1e-3)[:, None]  # no zero vectors
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    return st.one_of(spread, chosen).map(unit)


@st.composite
def contact_sets(draw):
    """Contacts, inward normals, centre of mass, torque scale and friction, in three kinds:
    2-6 contacts on a sphere with inward normals tilted up to 40 degrees (a hand's contacts);
    2-6 contacts anywhere inside a ball with any normals; a pinch: two diametrically
    opposite contacts whose normals tilt up to 1.5 times the friction angle. Friction 0
    (frictionless: rank-deficient wrench sets) or 0.1-1."""
    kind = draw(st.sampled_from(["sphere", "anywhere", "pinch"]))
    count = 2 if kind == "pinch" else draw(st.integers(2, 6))
    radius = draw(st.floats(0.005, 0.2))
    centre = np.array(draw(st.tuples(*[st.floats(-0.5, 0.5)] * 3)))
    mu = draw(st.floats(0.1, 1.0)) if kind == "pinch" else draw(st.one_of(st.just(0.0), st.floats(0.1, 1.0)))
    outward = draw(unit_vectors(count))
    if kind == "anywhere":
        normals = -draw(unit_vectors(count))
        depth = np.array(draw(st.lists(st.floats(0.2, 1.0), min_size=count, max_size=count)))
        return centre + radius * outward * depth[:, None], normals, centre, radius, mu
    if kind == "pinch":
        outward[1] = -outward[0]
        tilt = np.array(draw(st.lists(st.floats(0.0, 1.5), min_size=2, max_size=2))) * math.atan(mu)
    else:
        tilt = np.radians(np.array(draw(st.lists(st.floats(0.0, 40.0), min_size=count, max_size=count))))
    # Each normal tilts toward a direction `turn` radians round the contact's tangent plane.
    helper = np.eye(3)[np.argmin(np.abs(outward), axis=1)]
    e1 = np.cross(outward, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(outward, e1)
    turn = np.array(draw(st.lists(st.floats(0.0, 2 * math.pi), min_size=count, max_size=count)))
    side = np.cos(turn)[:, None] * e1 + np.sin(turn)[:, None] * e2
    normals = -(np.cos(tilt)[:, None] * outward + np.sin(tilt)[:, None] * side)
    return centre + radius * outward, normals, centre, radius, mu


@HULLS
@given(grasp=contact_sets(), shift=st.tuples(*[st.floats(-3.0, 3.0)] * 3))
def test_epsilon_is_invariant_to_translating_object_and_contacts(grasp, shift):
    points, normals, centre, radius, mu = grasp
    shift = np.asarray(shift)
    before = epsilon(points, normals, centre, radius, mu)
    after = epsilon(points + shift, normals, centre + shift, radius, mu)
    # Epsilon is of order 0.01-0.3; near-singular sets (contacts a few mm apart, a wrench
    # set on the edge of losing rank) move by rounding of order 1e-9.
    assert after == pytest.approx(before, abs=1e-7)


@HULLS
@given(grasp=contact_sets())
def test_epsilon_is_non_negative_exactly_when_the_origin_is_in_the_wrench_hull(grasp):
    points, normals, centre, radius, mu = grasp
    value = epsilon(points, normals, centre, radius, mu)
    distance = hull_distance(primitive_wrenches(points, normals, centre, radius, mu))
    inside, outside = distance <= 1e-12, distance >= 1e-7
    assume(inside or outside)  # within rounding of the hull's boundary either answer is right
    event(f"{len(points)} contacts, origin {'inside' if inside else 'outside'}")
    if inside:
        assert value >= -1e-9, f"origin in the hull, epsilon {value}"
    else:
        assert value < 0.0, f"origin {distance:.3g} outside the hull, epsilon {value}"


# -- the planner ----------------------------------------------------------------------------------

sizes = st.floats(0.005, 0.15)  # metres: 0.5 to 15 cm
rotations = st.one_of(st.just(np.eye(3)),
                      st.integers(0, 2 ** 32 - 1).map(lambda seed: Rotation.random(random_state=seed).as_matrix()))
centres = st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
surfaces = st.one_of(
    st.builds(lambda c, r, a, b, d: Box(c, r, [a, b, d]), centres, rotations, sizes, sizes, sizes),
    st.builds(lambda c, r, d, h: Cylinder(c, r, d / 2, h), centres, rotations, sizes, sizes),
    st.builds(lambda c, r, d: Sphere(c, d / 2, r), centres, rotations, sizes))
PLANS = settings(PROPERTY, max_examples=24)  # a plan takes 0.05-4 s


@PLANS
@given(surface=surfaces, grasp=st.sampled_from(sorted(precision.GRASPS)), side=sides,
       mu=st.sampled_from([0.0, 0.3, 0.5, 1.0]), ranking=st.sampled_from(["EPSILON", "CENTROID"]))
def test_planner_returns_a_result_or_refuses_with_a_reason(surface, grasp, side, mu, ranking):
    model = model_for(0.19, side)
    try:
        result = precision.plan(model, surface, PlanOptions(grasp, friction=mu, ranking=ranking))
    except precision.PlanningError as refusal:
        event("refused")
        assert str(refusal).strip()
        return
    assert isinstance(result, precision.PlanResult)
    if not result.valid:
        event("no valid grasp")
        assert isinstance(result.reason, str) and result.reason.strip()
        return
    event("valid")
    best = result.best
    assert best.valid and not best.failures and result.reason is None
    assert np.isfinite(best.angles).all() and np.isfinite(best.wrist).all()
    assert model.within_limits(best.angles) and model.mcp_inequalities_hold(best.angles)
    np.testing.assert_allclose(model.couple_dip(best.angles), best.angles, atol=1e-12)
    assert len(best.contacts) == len(precision.GRASPS[grasp])
    assert max(abs(c.gap) for c in best.contacts) <= GAP_TOL
