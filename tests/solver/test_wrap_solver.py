"""The wrap's solver on analytic surfaces: the approach stops at the first touch, however thin
the object is along the way, and the closing keeps every bone out of it."""
import numpy as np
import pytest

from handshape_addon.solver import load_model
from handshape_addon.solver.progress import run
from handshape_addon.solver.surface import Box, Cylinder, Sphere
from handshape_addon.solver.tolerances import WRAP_PENETRATION_TOL as PENETRATION_TOL
from handshape_addon.solver.wrap import SurfaceQuery, advance_until_contact, placed_capsules, wrap, wrap_steps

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
