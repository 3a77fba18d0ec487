"""Five fingertip pads around a 2 cm ball (the thesis matrix's thin sphere): a tight fit the planner finds.

The fit is only valid within a fraction of a millimetre of the 1 mm tolerances and a fraction
of a degree of the pad cone: the fanned five-finger templates start it and the dead-zone polish
(polish.DeadZonePenalty) finishes it where the centred one (polish.GraspPenalty) stops short.
The friction here makes the cone 20 degrees, as tight as the fit is meant to be.
"""
import math

import numpy as np
import pytest

from handshape_addon.solver import SEGMENTS, capsules, load_model, precision
from handshape_addon.solver.precision import PlanOptions
from handshape_addon.solver.precision.polish import DeadZonePenalty, GraspPenalty
from handshape_addon.solver.precision.validate import evaluate
from handshape_addon.solver.tolerances import GAP_TOL, PENETRATION_TOL, opposition_limit
from handshape_addon.solver.surface import Sphere

BALL = Sphere([0.3, 0.05, 0.0], 0.01)
# Friction whose cone (20 degrees) makes the fit tight: at the default 0.5 (26.6 degrees) the
# opposition has room to spare, and the tight regime is what the dead zone is for.
TIGHT = math.tan(math.radians(20.0))


@pytest.fixture(scope="module")
def right_grasp():
    return precision.plan(load_model(), BALL, PlanOptions("FIVE_FINGER", friction=TIGHT))


def independent_checks(model, sphere, cand):
    """SPEC 3 from scratch on dense samples (not the planner's), as tests/solver/test_planner.py does."""
    heads, tails, radii = capsules(model, cand.angles)
    w = cand.wrist
    heads, tails = heads @ w[:3, :3].T + w[:3, 3], tails @ w[:3, :3].T + w[:3, 3]
    t = np.linspace(0, 1, 401)
    gaps = sphere.sdf(heads[:, None] + (tails - heads)[:, None] * t[:, None]).min(axis=1) - radii
    assert gaps.min() >= -PENETRATION_TOL - 1e-5
    pads = [SEGMENTS.index(f"{d}_distal") for d in precision.GRASPS["FIVE_FINGER"]]
    assert np.abs(gaps[pads]).max() <= GAP_TOL + 1e-5
    assert model.within_limits(cand.angles) and model.mcp_inequalities_hold(cand.angles)
    np.testing.assert_allclose(model.couple_dip(cand.angles), cand.angles, atol=1e-12)
    # Opposition from the contacts: the thumb's inward normal against the line to the others' centroid.
    pts = np.array([c.point for c in cand.contacts])
    line = pts[1:].mean(axis=0) - pts[0]
    inward = (sphere.centre - pts[0]) / np.linalg.norm(sphere.centre - pts[0])
    assert math.degrees(math.acos(np.clip(line @ inward / np.linalg.norm(line), -1, 1))) <= math.degrees(opposition_limit(TIGHT)) + 1e-6


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_the_planner_finds_a_five_finger_grasp_of_a_2_cm_sphere(side, right_grasp):
    model = load_model(side=side)
    result = right_grasp if side == "RIGHT" else precision.plan(model, BALL, PlanOptions("FIVE_FINGER", friction=TIGHT))
    assert result.valid, result.reason
    assert [c.digit for c in result.best.contacts] == ["thumb", "index", "middle", "ring", "little"]
    assert result.best.metrics["force_closure"]
    independent_checks(model, BALL, result.best)
    if side == "RIGHT":  # deterministic through the fallbacks too
        again = precision.plan(model, BALL, PlanOptions("FIVE_FINGER", friction=TIGHT))
        np.testing.assert_array_equal(again.best.angles, result.best.angles)
        np.testing.assert_array_equal(again.best.wrist, result.best.wrist)


def test_the_dead_zone_is_zero_inside_the_tolerances_and_brings_a_displaced_fit_back(right_grasp):
    model = load_model()
    cand = right_grasp.best
    centred, dead_zone = GraspPenalty(model, BALL, "FIVE_FINGER", TIGHT), DeadZonePenalty(model, BALL, "FIVE_FINGER", TIGHT)
    x = centred.encode(cand.angles, cand.wrist)
    # Zero anywhere inside the tolerances less a small slack (this fit lies at their edges);
    # the centred penalty aims at their middle, so it is never below the dead zone's.
    assert dead_zone.penalty(x[None])[0] < 0.05
    assert centred.penalty(x[None])[0] >= dead_zone.penalty(x[None])[0]
    away = x.copy()
    away[-6] += 0.002 / 0.1  # the wrist 2 mm off (its translation is in decimetres)
    assert not evaluate(model, BALL, "FIVE_FINGER", *dead_zone.decode(away[None]), TIGHT)[0].valid
    assert dead_zone.penalty(away[None])[0] > 1.0
    back, f, _ = dead_zone.minimise(away)
    cand = evaluate(model, BALL, "FIVE_FINGER", *dead_zone.decode(back[None]), TIGHT)[0]
    assert f < 0.05 and cand.valid, cand.failures
