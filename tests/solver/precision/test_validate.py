"""Stage 5: validation names every broken constraint of SPEC 3."""
import numpy as np
import pytest

from handshape_addon.solver import SEGMENTS, load_model, precision
from handshape_addon.solver.precision.validate import OVERLAP_PAIRS, evaluate, measure
from handshape_addon.solver.surface import Cylinder

CYLINDER = Cylinder([0.3, 0.05, 0.0], np.eye(3), 0.02, 0.10)


@pytest.fixture(scope="module")
def grasp():
    return precision.plan(load_model(), CYLINDER, "PINCH").best


def test_a_valid_grasp_validates_again(grasp):
    again = evaluate(load_model(), CYLINDER, "PINCH", grasp.angles[None], grasp.wrist[None], 0.5)[0]
    assert again.valid, again.failures
    assert again.metrics["max_gap"] == pytest.approx(grasp.metrics["max_gap"])


def test_pushed_into_the_object_it_fails_with_the_depth(grasp):
    wrist = grasp.wrist.copy()
    wrist[:3, 3] += 0.004 * (CYLINDER.centre - wrist[:3, 3]) / np.linalg.norm(CYLINDER.centre - wrist[:3, 3])
    cand = evaluate(load_model(), CYLINDER, "PINCH", grasp.angles[None], wrist[None], 0.5)[0]
    assert not cand.valid
    assert any(f.startswith("penetration:") or f.startswith("contact gap:") for f in cand.failures)


def test_joint_limits_are_named(grasp):
    model = load_model()
    q = grasp.angles.copy()
    q[0] = model.limits[0, 1] + 0.2
    m = measure(model, CYLINDER, "PINCH", q[None], grasp.wrist[None])
    assert not m["within"][0]
    assert "joint limits" in evaluate(model, CYLINDER, "PINCH", q[None], grasp.wrist[None], 0.5)[0].failures


def test_overlap_pairs_are_across_digits_and_never_palm_to_palm():
    digit = np.array([s.split("_")[0] for s in SEGMENTS])
    assert (digit[OVERLAP_PAIRS[:, 0]] != digit[OVERLAP_PAIRS[:, 1]]).all()
    metacarpal = np.array([s.endswith("metacarpal") for s in SEGMENTS])
    assert not (metacarpal[OVERLAP_PAIRS[:, 0]] & metacarpal[OVERLAP_PAIRS[:, 1]]).any()
