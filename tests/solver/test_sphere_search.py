"""A five-finger grasp of a 2 cm sphere exists (the issue's thin sphere): sphere_search finds and keeps it."""
import numpy as np
import pytest

from handshape_addon.solver import capsules, load_model, planner
from handshape_addon.solver import sphere_search as ss
from handshape_addon.solver.polish import GraspPenalty
from handshape_addon.solver.surface import Sphere


def random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def independent_checks(model, sphere, angles, wrist):
    """SPEC 3 from scratch on dense samples (not the planner's), as tests/solver/test_planner.py does."""
    heads, tails, radii = capsules(model, angles)
    heads, tails = heads @ wrist[:3, :3].T + wrist[:3, 3], tails @ wrist[:3, :3].T + wrist[:3, 3]
    t = np.linspace(0, 1, 401)
    gaps = sphere.sdf(heads[:, None] + (tails - heads)[:, None] * t[:, None]).min(axis=1) - radii
    assert gaps.min() >= -planner.PENETRATION_TOL
    pads = [planner._SEG_INDEX[f"{d}_distal"] for d in planner.GRASPS["FIVE_FINGER"]]
    assert np.abs(gaps[pads]).max() <= planner.GAP_TOL
    assert model.within_limits(angles) and model.mcp_inequalities_hold(angles)
    np.testing.assert_allclose(model.couple_dip(angles), angles, atol=1e-12)


@pytest.mark.parametrize("name", ["nest", "nest_tw0"])
@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_the_seed_is_a_valid_five_finger_grasp_of_a_2_cm_sphere(side, name):
    model = load_model(side=side)
    q, centre, radius = ss.seed_pose(model, ("FIVE_FINGER", name))
    assert radius == pytest.approx(0.01)
    rng = np.random.default_rng(1)
    for _ in range(3):  # anywhere, any wrist orientation: a sphere has none
        where = rng.uniform(-0.5, 0.5, 3)
        rotation = random_rotation(rng)
        sphere = Sphere(where, radius)
        wrist = ss.wrist_for(centre, where, rotation)
        cand = planner._evaluate(model, sphere, "FIVE_FINGER", q[None], wrist[None], 0.5)[0]
        assert cand.valid, cand.failures
        assert [c.digit for c in cand.contacts] == ["thumb", "index", "middle", "ring", "little"]
        independent_checks(model, sphere, q, wrist)


def test_the_planners_polish_penalty_walks_away_from_it():
    # Why the planner's fallbacks miss it: polish.GraspPenalty aims every gap at zero and every
    # angle 5 degrees inside its tolerance, and here no pose does both.
    model = load_model()
    q, centre, radius = ss.seed_pose(model)
    sphere = Sphere(np.zeros(3), radius)
    problem = GraspPenalty(model, sphere, "FIVE_FINGER")
    assert problem.penalty(problem.encode(q, ss.wrist_for(centre, np.zeros(3)))[None])[0] > 1.0
    assert ss.SpherePenalty(model, radius).penalty(ss.SpherePenalty(model, radius).encode(q, centre)[None])[0] < 1e-2


@pytest.mark.parametrize("diameter", [0.02, 0.045])
def test_from_seed_carries_the_grasp_to_other_spheres(diameter):
    model = load_model()
    grasp = ss.from_seed(model, diameter / 2)
    cand = ss.evaluate(model, diameter / 2, "FIVE_FINGER", grasp.angles, grasp.centre)[0]
    assert cand.valid, cand.failures
    assert cand.metrics["max_gap"] <= planner.GAP_TOL and cand.metrics["max_penetration"] <= planner.PENETRATION_TOL


def test_from_seed_scales_with_the_hand():
    model = load_model(hand_length=0.17, side="LEFT")
    grasp = ss.from_seed(model, 0.01 * 0.17 / 0.19)
    assert ss.evaluate(model, 0.01 * 0.17 / 0.19, "FIVE_FINGER", grasp.angles, grasp.centre)[0].valid


def test_a_zero_penalty_is_a_valid_pose():
    model = load_model()
    problem = ss.SpherePenalty(model, 0.0125)
    grasp = ss.from_seed(model, 0.0125)
    assert grasp.penalty == 0.0
    cand = ss.evaluate(model, 0.0125, "FIVE_FINGER", grasp.angles, grasp.centre)[0]
    assert cand.valid, cand.failures
    assert max(cand.metrics["thumb_opposition_deg"], cand.metrics["finger_opposition_deg"]) <= 20.0
    assert problem.penalty(problem.encode(grasp.angles, grasp.centre)[None])[0] == 0.0
