import math

import numpy as np
import pytest

from handshape_addon.solver import SEGMENTS, capsules, load_model, precision
from handshape_addon.solver.animation import penetration, reach_keys
from handshape_addon.solver.precision import PlanOptions
from handshape_addon.solver.surface import Box, Cylinder, Sphere
from handshape_addon.solver.tolerances import GAP_TOL, PENETRATION_TOL, opposition_limit

CASES = [("PINCH", Cylinder([0.3, 0.05, 0.0], np.eye(3), 0.02, 0.10)),
         ("TRIPOD", Sphere([0.3, 0.05, 0.0], 0.0225)),
         ("LATERAL", Box([0.3, 0.05, 0.0], np.eye(3), [0.015, 0.06, 0.08]))]


def world_capsules(model, cand):
    heads, tails, radii = capsules(model, cand.angles)
    w = cand.wrist
    return heads @ w[:3, :3].T + w[:3, 3], tails @ w[:3, :3].T + w[:3, 3], radii


def sampled_gaps(surface, heads, tails, radii, n=201):
    t = np.linspace(0, 1, n)
    pts = heads[:, None] + (tails - heads)[:, None] * t[:, None]
    return surface.sdf(pts).min(axis=1) - radii


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
@pytest.mark.parametrize("grasp, surface", CASES)
def test_best_grasp_satisfies_the_constraints_independently(side, grasp, surface):
    model = load_model(side=side)
    result = precision.plan(model, surface, grasp)
    assert result.valid, result.reason
    cand = result.best
    heads, tails, radii = world_capsules(model, cand)
    gaps = sampled_gaps(surface, heads, tails, radii)  # dense sampling, not the planner's own
    assert gaps.min() >= -PENETRATION_TOL - 1e-4
    for c in cand.contacts:
        i = SEGMENTS.index(c.segment)
        assert abs(gaps[i]) <= GAP_TOL + 1e-4
    assert model.within_limits(cand.angles) and model.mcp_inequalities_hold(cand.angles)
    np.testing.assert_allclose(model.couple_dip(cand.angles), cand.angles, atol=1e-12)
    pts = np.array([c.point for c in cand.contacts])
    n = np.array([c.normal for c in cand.contacts])
    line = pts[1:].mean(axis=0) - pts[0]
    line /= np.linalg.norm(line)
    assert math.degrees(math.acos(np.clip(line @ -n[0], -1, 1))) <= math.degrees(opposition_limit(0.5)) + 1e-6
    # Ranked: valid first, then epsilon (pinch and lateral: two contacts, epsilon 0).
    eps = [c.metrics["epsilon"] for c in result.candidates if c.valid and np.isfinite(c.metrics["epsilon"])]
    assert eps == sorted(eps, reverse=True)


def test_deterministic_for_a_seed():
    model = load_model()
    grasp, surface = CASES[1]
    a, b = precision.plan(model, surface, PlanOptions(grasp, seed=3)), precision.plan(model, surface, PlanOptions(grasp, seed=3))
    np.testing.assert_array_equal(a.best.angles, b.best.angles)
    np.testing.assert_array_equal(a.best.wrist, b.best.wrist)


def test_size_limits_are_reported_in_cm():
    model = load_model()
    lo, hi = precision.aperture_limits(model, "PINCH")
    with pytest.raises(precision.PlanningError, match=rf"too large for a pinch grasp: it is 30\.0 cm .* at most {hi * 100:.1f} cm"):
        precision.plan(model, Box([0.5, 0, 0], np.eye(3), [0.3, 0.3, 0.3]), "PINCH")
    with pytest.raises(precision.PlanningError, match="too small for a lateral grasp"):
        precision.plan(model, Sphere([0.3, 0, 0], 0.001), "LATERAL")
    with pytest.raises(precision.PlanningError, match="unknown grasp type 'WRAPX'"):
        precision.plan(model, CASES[0][1], "WRAPX")


def test_centroid_ranking_orders_by_u():
    model = load_model()
    result = precision.plan(model, CASES[1][1], PlanOptions("TRIPOD", ranking="CENTROID", keep=6))
    u = [c.metrics["u"] for c in result.candidates if c.valid]
    assert u == sorted(u)


def test_reach_keys_stay_out_of_the_object():
    model = load_model()
    grasp, surface = CASES[0]
    cand = precision.plan(model, surface, grasp).best
    keys, worst = reach_keys(model, surface, cand.angles, cand.open_angles, cand.wrist, cand.approach,
                             cand.standoff, 1, 40)
    assert worst <= 2e-3 and [k.frame for k in keys] == sorted({k.frame for k in keys})
    assert penetration(model, surface, cand.angles[None], cand.wrist[None])[0] <= PENETRATION_TOL + 1e-4


def test_five_fingertips_around_a_small_ball():
    # Five fingertips around a 4.5 cm ball: once only the whole-pose polish found it; the
    # fanned templates now do (the polish itself: test_polish.py).
    model = load_model()
    surface = Sphere([0.3, 0.05, 0.0], 0.0225)
    result = precision.plan(model, surface, "FIVE_FINGER")
    assert result.valid, result.reason
    heads, tails, radii = world_capsules(model, result.best)
    assert sampled_gaps(surface, heads, tails, radii).min() >= -PENETRATION_TOL - 1e-4


@pytest.mark.parametrize("grasp", ["PINCH", "TRIPOD"])
def test_a_pencil_is_pinched_across(grasp):
    # 7 mm across, thinner than the widths the thumb faces squarely: its pad turned in its plane.
    radius, length = 0.0035, 0.15
    result = precision.plan(load_model(), Cylinder([0.3, 0.05, 0.0], np.eye(3), radius, length),
                            precision.PlanOptions(grasp, seed=0))
    assert result.valid, result.reason
    points = np.array([c.point for c in result.best.contacts])
    np.testing.assert_allclose(np.hypot(points[:, 0] - 0.3, points[:, 1] - 0.05), radius, atol=1e-6)  # on its side
    chord = points[0] - points[1:].mean(axis=0)
    assert np.linalg.norm(chord[:2]) > 1.8 * radius and abs(chord[2]) < 0.005  # across it, not along
