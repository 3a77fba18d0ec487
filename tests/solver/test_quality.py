import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from handshape_addon.solver.quality import (PAD_PATCH_RADIUS, antipodal, centroid_quality, epsilon, force_closure,
                                            friction_cone_edges, grasp_metrics, hard_and_soft_epsilon,
                                            primitive_wrenches, torsional_coefficient)

REPO = Path(__file__).resolve().parents[2]


def equator_grasp(radius=0.03, centre=(0.1, -0.2, 0.3), count=3):
    centre = np.asarray(centre, float)
    angles = 2 * np.pi * np.arange(count) / count
    outward = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(count)])
    return centre + radius * outward, -outward, centre, radius


def random_sphere_grasp(rng, count, max_tilt_deg=40.0):
    """Contacts on a sphere with inward normals tilted at random, as a hand would get them."""
    radius = rng.uniform(0.02, 0.08)
    centre = rng.uniform(-0.3, 0.3, 3)
    outward = rng.normal(size=(count, 3))
    outward /= np.linalg.norm(outward, axis=1, keepdims=True)
    tilt = np.radians(rng.uniform(0, max_tilt_deg, count))
    side = np.cross(outward, rng.normal(size=(count, 3)))
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    normals = -(np.cos(tilt)[:, None] * outward + np.sin(tilt)[:, None] * side)
    return centre + radius * outward, normals, centre, radius


def origin_strictly_inside(wrenches):
    """Independent of qhull: is 0 a convex combination of the wrenches with all weights > 0?

    For a full-rank set that is exactly interior membership. Maximises the smallest weight;
    the program is infeasible when 0 is not in the hull at all.
    """
    count = len(wrenches)
    cost = np.zeros(count + 1)
    cost[-1] = -1.0
    equalities = np.zeros((7, count + 1))
    equalities[:6, :count] = wrenches.T
    equalities[6, :count] = 1.0
    rhs = np.zeros(7)
    rhs[6] = 1.0
    smallest_weight = np.hstack([-np.eye(count), np.ones((count, 1))])
    result = linprog(cost, A_ub=smallest_weight, b_ub=np.zeros(count), A_eq=equalities, b_eq=rhs,
                     bounds=[(0, None)] * count + [(None, 1)], method="highs")
    infeasible = 2
    assert result.status in (0, infeasible)
    return result.status == 0 and -result.fun > 1e-9


def test_centroid_quality_is_distance_to_contact_mean():
    points = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.1, 0.3, 0.0]])
    assert centroid_quality([0.1, 0.1, 0.4], points) == pytest.approx(0.4)


def test_cone_edges_have_unit_normal_part_and_tangent_radius_mu():
    normals = np.vstack([np.eye(3), -np.eye(3), [[1.0, 1.0, 1.0]] / np.sqrt(3), [[0.0, 1e-12, -1.0]]])
    edges = friction_cone_edges(normals, 0.4, edges=8)
    assert edges.shape == (len(normals), 8, 3)
    along = np.einsum("nej,nj->ne", edges, normals)
    tangential = edges - along[..., None] * normals[:, None, :]
    np.testing.assert_allclose(along, 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(tangential, axis=-1), 0.4, atol=1e-12)
    # The edges close up around the normal: opposite edges cancel in the tangent plane.
    np.testing.assert_allclose(tangential.sum(axis=1), 0.0, atol=1e-12)


def test_primitive_wrench_torque_is_lever_cross_force_over_scale():
    points, normals, centre, radius = equator_grasp()
    wrenches = primitive_wrenches(points, normals, centre, radius, 0.5)
    assert wrenches.shape == (24, 6)
    forces = wrenches[:, :3]
    levers = np.repeat(points - centre, 8, axis=0)
    np.testing.assert_allclose(wrenches[:, 3:], np.cross(levers, forces) / radius, atol=1e-12)


@pytest.mark.parametrize("mu, expected", [(0.5, 0.276), (0.3, 0.162)])
@pytest.mark.parametrize("radius", [0.03, 0.5])
def test_reference_values_three_equator_contacts(mu, expected, radius):
    assert epsilon(*equator_grasp(radius=radius), mu=mu) == pytest.approx(expected, abs=1e-3)


def test_reference_value_survives_rotation_of_the_grasp():
    points, normals, centre, radius = equator_grasp()
    turn = Rotation.from_euler("xyz", [0.7, -1.1, 2.3]).as_matrix()
    value = epsilon((points - centre) @ turn.T + centre, normals @ turn.T, centre, radius, mu=0.5)
    assert value == pytest.approx(0.276, abs=1e-3)


def test_epsilon_unchanged_by_translation():
    rng = np.random.default_rng(11)
    for _ in range(10):
        points, normals, centre, radius = random_sphere_grasp(rng, rng.integers(3, 6))
        shift = rng.uniform(-2.0, 2.0, 3)
        before = epsilon(points, normals, centre, radius)
        after = epsilon(points + shift, normals, centre + shift, radius)
        assert after == pytest.approx(before, abs=1e-9)


def test_epsilon_unchanged_by_rotation():
    rng = np.random.default_rng(12)
    for seed in range(10):
        points, normals, centre, radius = random_sphere_grasp(rng, rng.integers(3, 6))
        turn = Rotation.random(random_state=seed).as_matrix()
        pivot = rng.uniform(-1.0, 1.0, 3)
        before = epsilon(points, normals, centre, radius)
        after = epsilon((points - pivot) @ turn.T + pivot, normals @ turn.T,
                        (centre - pivot) @ turn.T + pivot, radius)
        assert after == pytest.approx(before, abs=1e-9)


def frictionless_cube_pairs(half_size, offset):
    """Twelve frictionless contacts on a cube, two per face.

    On the faces normal to axis k the contacts sit at +-offset along axis k+1 (cyclic), so
    a contact at s*h*e_k + t*d*e_(k+1) pushing along -s*e_k has torque
    (s h e_k + t d e_(k+1)) x (-s e_k) = t d e_(k+2), i.e. scaled wrench -s e_fk + t c e_t(k+2)
    with c = d / h. The four contacts of a face pair give the rectangle [-1, 1] x [-c, c] in
    the (f_k, tau_(k+2)) plane, and the three planes are mutually orthogonal.
    """
    points, normals = [], []
    for k in range(3):
        axis, along = np.eye(3)[k], np.eye(3)[(k + 1) % 3]
        for s in (1.0, -1.0):
            for t in (1.0, -1.0):
                points.append(s * half_size * axis + t * offset * along)
                normals.append(-s * axis)
    return np.array(points), np.array(normals)


@pytest.mark.parametrize("offset_fraction", [0.3, 0.5, 0.8])
def test_hand_computed_frictionless_cube(offset_fraction):
    # The hull of three rectangles in orthogonal planes is their free sum, whose polar is
    # the product of the rectangles' polars. A facet picks one facet a_i . x = 1 of each
    # rectangle (a_i = (+-1, 0) or (0, +-1/c)) and lies at distance 1/|(a_1, a_2, a_3)|;
    # with c < 1 the nearest takes 1/c from all three: epsilon = c / sqrt(3).
    half_size = 0.05
    points, normals = frictionless_cube_pairs(half_size, offset_fraction * half_size)
    value = epsilon(points, normals, np.zeros(3), half_size, mu=0.0)
    assert value == pytest.approx(offset_fraction / np.sqrt(3), abs=1e-9)


def test_frictionless_equator_contacts_have_no_interior():
    # With mu = 0 the three forces are the normals, in the equator plane and through the
    # centre: no out-of-plane force and no torque, a wrench set of rank 2.
    assert epsilon(*equator_grasp(), mu=0.0) == 0.0
    assert not force_closure(*equator_grasp(), mu=0.0)


def test_two_contacts_are_degenerate_but_can_be_antipodal():
    centre, radius = np.array([0.0, 0.1, 0.0]), 0.04
    outward = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    points, normals = centre + radius * outward, -outward
    assert epsilon(points, normals, centre, radius) == 0.0
    ok, margin = antipodal(points[0], normals[0], points[1], normals[1], mu=0.5)
    assert ok and margin == pytest.approx(np.arctan(0.5))
    metrics = grasp_metrics(points, normals, centre, radius, mu=0.5, contact="HARD")
    assert metrics == pytest.approx({"u": 0.0, "epsilon": 0.0, "epsilon_hard": 0.0, "force_closure": False,
                                     "antipodal": True, "antipodal_margin_deg": np.degrees(np.arctan(0.5))})


@pytest.mark.parametrize("tilt_deg, expected", [(26.0, True), (27.0, False)])
def test_antipodal_fails_once_a_normal_tilts_past_the_cone(tilt_deg, expected):
    # atan(0.5) = 26.57 degrees.
    tilt = np.radians(tilt_deg)
    p1, p2 = np.array([0.0, 0.0, 0.03]), np.array([0.0, 0.0, -0.03])
    n1 = np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
    ok, margin = antipodal(p1, n1, p2, np.array([0.0, 0.0, 1.0]), mu=0.5)
    assert ok is expected
    assert margin == pytest.approx(np.arctan(0.5) - tilt)


def test_grasp_metrics_leaves_antipodal_to_pairs():
    metrics = grasp_metrics(*equator_grasp(), mu=0.5, contact="HARD")
    assert metrics["u"] == pytest.approx(0.0, abs=1e-12)
    assert metrics["epsilon"] == pytest.approx(0.276, abs=1e-3)
    assert metrics["force_closure"] is True
    assert metrics["antipodal"] is None and metrics["antipodal_margin_deg"] is None


def test_contacts_on_one_side_give_negative_epsilon():
    # Four contacts on the northern cap all push down: nothing pushes the object up.
    centre, radius = np.zeros(3), 0.05
    polar, azimuths = np.radians(30.0), np.radians([0.0, 90.0, 180.0, 270.0])
    outward = np.column_stack([np.sin(polar) * np.cos(azimuths), np.sin(polar) * np.sin(azimuths),
                               np.full(4, np.cos(polar))])
    points, normals = centre + radius * outward, -outward
    assert epsilon(points, normals, centre, radius, mu=0.5) < 0.0
    assert not force_closure(points, normals, centre, radius, mu=0.5)


def test_sign_of_epsilon_matches_independent_hull_membership():
    rng = np.random.default_rng(5)
    seen = {True: 0, False: 0}
    for _ in range(24):
        points, normals, centre, radius = random_sphere_grasp(rng, rng.integers(3, 7))
        mu = rng.uniform(0.2, 1.0)
        value = epsilon(points, normals, centre, radius, mu=mu)
        if abs(value) < 1e-6:
            continue  # on the boundary within rounding: either answer is right
        inside = origin_strictly_inside(primitive_wrenches(points, normals, centre, radius, mu))
        assert (value > 0.0) == inside
        assert force_closure(points, normals, centre, radius, mu=mu) == inside
        seen[inside] += 1
    assert seen[True] >= 5 and seen[False] >= 5


def test_importing_quality_does_not_load_scipy():
    code = "import sys, handshape_addon.solver.quality; assert 'scipy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True)


def pinch(radius=0.03, centre=(0.1, -0.2, 0.3)):
    centre = np.asarray(centre, float)
    outward = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    return centre + radius * outward, -outward, centre, radius


def test_torsional_coefficient_is_that_of_a_hertzian_pad_patch():
    # A pad of skin radius 8 mm pressed 1 mm: patch radius sqrt(2 R d) = 4 mm; 3 pi / 16 mu a.
    assert PAD_PATCH_RADIUS == pytest.approx(0.004)
    assert torsional_coefficient(0.5) == pytest.approx(3 * np.pi / 16 * 0.5 * 0.004)


def test_soft_pinch_has_positive_epsilon_bounded_by_its_torsion():
    points, normals, centre, radius = pinch()
    assert epsilon(points, normals, centre, radius, contact="HARD") == 0.0
    soft = epsilon(points, normals, centre, radius, contact="SOFT")
    # The weakest wrench is the twist about the line between the pads: the hull reaches
    # 2 gamma / radius along it (two pads), and the L1 ball cannot reach further.
    assert 0.0 < soft <= 2 * torsional_coefficient(0.5) / radius + 1e-12
    assert force_closure(points, normals, centre, radius, contact="SOFT")
    metrics = grasp_metrics(points, normals, centre, radius)
    assert metrics["epsilon"] == pytest.approx(soft) and metrics["epsilon_hard"] == 0.0
    assert metrics["force_closure"] is True and metrics["antipodal"] is True


def test_soft_pinch_is_zero_without_friction_and_grows_with_it():
    points, normals, centre, radius = pinch()
    values = [epsilon(points, normals, centre, radius, mu=mu, contact="SOFT") for mu in (0.0, 0.2, 0.5, 1.0)]
    assert values[0] <= 1e-12 and values[1] < values[2] < values[3]


def test_soft_epsilon_is_at_least_the_hard_one_and_keeps_its_invariances():
    rng = np.random.default_rng(21)
    for seed in range(12):
        points, normals, centre, radius = random_sphere_grasp(rng, rng.integers(2, 6))
        hard = epsilon(points, normals, centre, radius)
        soft = epsilon(points, normals, centre, radius, contact="SOFT")
        if hard >= 0.0:  # inside, epsilon is a distance, and torsion only adds wrenches to the hull
            assert soft >= hard - 1e-12
        turn = Rotation.random(random_state=seed).as_matrix()
        moved = epsilon(points @ turn.T + 1.0, normals @ turn.T, centre @ turn.T + 1.0, radius, contact="SOFT")
        assert moved == pytest.approx(soft, abs=1e-9)


def test_sign_of_soft_epsilon_matches_independent_hull_membership():
    rng = np.random.default_rng(6)
    seen = {True: 0, False: 0}
    for _ in range(24):
        points, normals, centre, radius = random_sphere_grasp(rng, rng.integers(2, 5))
        mu = rng.uniform(0.2, 1.0)
        value = epsilon(points, normals, centre, radius, mu=mu, contact="SOFT")
        if abs(value) < 1e-6:
            continue
        wrenches = primitive_wrenches(points, normals, centre, radius, mu, torsion=torsional_coefficient(mu))
        assert len(wrenches) == len(points) * 10
        assert (value > 0.0) == origin_strictly_inside(wrenches)
        seen[value > 0.0] += 1
    assert seen[True] >= 3 and seen[False] >= 3


def test_unknown_contact_model_is_refused():
    with pytest.raises(ValueError, match="SOFT or HARD"):
        epsilon(*equator_grasp(), contact="ROLLING")


@pytest.mark.parametrize("contact", ["HARD", "SOFT"])
@pytest.mark.parametrize("count", [3, 4, 5])
def test_epsilon_is_the_merged_hulls_on_random_grasps(count, contact):
    """The fast unmerged hull is taken only when it is the hull: epsilon equals the depth
    qhull's default (merged) hull of the same wrenches gives, on grasps in and out of closure."""
    rng = np.random.default_rng(count)
    torsion = 0.0 if contact == "HARD" else torsional_coefficient(0.5)
    checked = 0
    for _ in range(12):
        points, normals, centre, radius = random_sphere_grasp(rng, count)
        wrenches = primitive_wrenches(points, normals, centre, radius, 0.5, 8, torsion)
        if np.linalg.matrix_rank(wrenches - wrenches.mean(axis=0)) < 6:
            continue
        merged = float(-ConvexHull(wrenches).equations[:, -1].max())
        assert epsilon(points, normals, centre, radius, 0.5, contact=contact) == pytest.approx(merged, abs=1e-12)
        checked += 1
    assert checked >= 6


@pytest.mark.parametrize("count", [2, 3, 4, 5])
def test_the_shared_hull_gives_both_models_as_their_own_hulls(count):
    """The soft hull grown from the hard one: both epsilons as qhull's default (merged) hull of
    each set gives them, in closure and out of it, and through grasp_metrics; flat sets (two
    contacts, frictionless) take each model's own path."""
    rng = np.random.default_rng(10 + count)
    for trial in range(12):
        points, normals, centre, radius = random_sphere_grasp(rng, count, max_tilt_deg=60.0)
        mu = 0.0 if trial == 0 else 0.5
        hard, soft = hard_and_soft_epsilon(points, normals, centre, radius, mu)
        assert hard == pytest.approx(epsilon(points, normals, centre, radius, mu), abs=1e-12)
        assert soft == pytest.approx(epsilon(points, normals, centre, radius, mu, contact="SOFT"), abs=1e-12)
        for wrenches, value in ((primitive_wrenches(points, normals, centre, radius, mu, 8), hard),
                                (primitive_wrenches(points, normals, centre, radius, mu, 8,
                                                    torsional_coefficient(mu)), soft)):
            if count > 2 and mu > 0 and np.linalg.matrix_rank(wrenches - wrenches.mean(axis=0)) == 6:
                assert value == pytest.approx(float(-ConvexHull(wrenches).equations[:, -1].max()), abs=1e-12)
        metrics = grasp_metrics(points, normals, centre, radius, mu)
        assert (metrics["epsilon_hard"], metrics["epsilon"]) == pytest.approx((hard, soft), abs=1e-12)
