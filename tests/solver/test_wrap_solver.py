"""The wrap's solver on analytic surfaces: the approach stops at the first touch, however thin
the object is along the way, and the closing keeps every bone out of it."""
import numpy as np
import pytest

from handshape_addon.solver import DOF_INDEX, load_model
from handshape_addon.solver.progress import run
from handshape_addon.solver.surface import Box, Cylinder, Sphere
from handshape_addon.solver.tolerances import WRAP_PENETRATION_TOL as PENETRATION_TOL
from handshape_addon.solver.wrap import (THUMB_JOINTS, JointSweep, SurfaceQuery, advance_until_contact, close_joint,
                                         placed_capsules, preshape, wrap, wrap_steps)

ROTATED = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def sampled_gap(surface, heads, tails, radii, n=201):
    t = np.linspace(0, 1, n)
    pts = heads[:, None] + (tails - heads)[:, None] * t[:, None]
    return (surface.sdf(pts).min(axis=1) - radii).min()


@pytest.mark.parametrize("surface", [
    Cylinder([0.3, 0.05, 0.0], np.eye(3), 0.02, length) for length in (0.08, 0.10, 0.12, 0.15)
] + [Box([0.3, 0.05, 0.0], ROTATED, [0.04, 0.04, 0.12]), Sphere([0.3, 0.05, 0.0], 0.025)])
def test_wrap_touches_without_entering(surface):
    model = load_model()
    result = wrap(model, surface)
    heads, tails, radii = placed_capsules(model, result.angles, result.wrist)
    assert sampled_gap(surface, heads, tails, radii) >= -PENETRATION_TOL
    assert result.contact_ratio >= 0.5


def test_the_approach_does_not_jump_over_a_thin_plate():
    """A 2 mm plate across the way: the palm must stop on it, not behind it."""
    model = load_model()
    plate = Box([0.3, 0.05, 0.0], np.eye(3), [0.10, 0.002, 0.10])
    q = np.zeros(len(model.limits))
    start = np.eye(4)
    start[:3, 3] = [0.3 - 0.45 * model.hand_length, -0.25, 0.0]
    wrist = advance_until_contact(model, SurfaceQuery(plate), q, start, np.array([0.0, 1.0, 0.0]))
    heads, tails, radii = placed_capsules(model, q, wrist)
    gap = sampled_gap(plate, heads, tails, radii)
    assert -PENETRATION_TOL <= gap <= 1e-3
    assert wrist[1, 3] < 0.05  # still on the near side


def test_wrap_steps_report_rising_progress_and_give_the_same_result():
    model = load_model()
    surface = Cylinder([0.3, 0.05, 0.0], np.eye(3), 0.02, 0.12)
    seen = []
    stepped = run(wrap_steps(model, surface), lambda f, stage: seen.append(f))
    assert seen == sorted(seen) and len(seen) >= 15
    np.testing.assert_allclose(stepped.angles, wrap(model, surface).angles)


@pytest.mark.parametrize("surface", [Cylinder([0.3, 0.05, 0.0], np.eye(3), d / 2, 0.15) for d in (0.03, 0.04, 0.06)]
                         + [Sphere([0.3, 0.05, 0.0], 0.03)])
def test_the_thumb_closes_onto_the_object(surface):
    """Its base joint starts against the palm's own skin, which must not stop it: the thumb's
    metacarpal and the fingers' are one piece of palm."""
    model = load_model()
    result = wrap(model, surface)
    tm = next(reason for dof, _, reason in result.stops if dof == "thumb_tm")
    assert tm != "touching at the start"
    assert any(s.startswith("thumb") for s in result.contacts), result.stops[-3:]
    heads, tails, radii = placed_capsules(model, result.angles, result.wrist)
    assert sampled_gap(surface, heads, tails, radii) >= -PENETRATION_TOL


def test_a_thumb_whose_closing_misses_rolls_its_base_to_meet_the_object():
    """A thin rod: closed at the preshape's roll the thumb passes it by; rolled, it meets it."""
    model = load_model()
    rod = Cylinder([0.3, 0.05, 0.0], np.eye(3), 0.008, 0.15)
    result = wrap(model, rod)
    rolls = [(angle, why) for dof, angle, why in result.stops if dof == "thumb_tr"]
    assert len(rolls) == 1 and rolls[0][1] == "turned to meet the object"
    assert any(c.startswith("thumb") for c in result.contacts)
    heads, tails, radii = placed_capsules(model, result.angles, result.wrist)
    assert sampled_gap(rod, heads, tails, radii) >= -PENETRATION_TOL
    unrolled = result.angles.copy()
    for dof in ("thumb_tr",) + tuple(THUMB_JOINTS):
        unrolled[DOF_INDEX[dof]] = preshape(model)[DOF_INDEX[dof]]
    reasons = []
    for dof in THUMB_JOINTS:
        angle, why = close_joint(JointSweep(model, SurfaceQuery(rod), result.wrist, unrolled, dof), np.radians(2.0))
        unrolled[DOF_INDEX[dof]] = angle
        reasons.append(why)
    assert "object" not in reasons
