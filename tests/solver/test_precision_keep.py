"""The precision planner with the wrist kept (SPEC 12, wrist KEEP): only the digits move, the
candidates are validated and ranked as the planner's, and a hand out of reach is told how far."""
import re

import numpy as np
import pytest

from handshape_addon.solver import load_model
from handshape_addon.solver.model import DOF_NAMES
from handshape_addon.solver.geometry_ops import axis_angle, normalize
from handshape_addon.solver.kinematics import SEGMENTS, forward_kinematics
from handshape_addon.solver.precision.contacts import contact_segment
from handshape_addon.solver.precision_keep import plan_kept, preshape_angles
from handshape_addon.solver.surface import Box, Cylinder, Sphere
from handshape_addon.solver.wrap import placed_capsules


def placed_wrist():
    """A hand frame turned and moved away from the origin (an arbitrary placement)."""
    wrist = np.eye(4)
    wrist[:3, :3] = axis_angle(normalize(np.array([0.3, -1.0, 0.5])), 1.1)
    wrist[:3, 3] = (0.4, -0.2, 1.1)
    return wrist


def between_thumb_and_index(model, wrist):
    """World centre of the thumb and index tips in the relaxed preshape, and the object's axes
    (its z square to the line between them and to the palm normal)."""
    pose = forward_kinematics(model, preshape_angles(model))
    thumb, index = (wrist[:3, :3] @ pose.fingertip(d) + wrist[:3, 3] for d in ("thumb", "index"))
    line = normalize(index - thumb)
    z = normalize(np.cross(line, wrist[:3, 1]))
    return (thumb + index) / 2, np.column_stack([line, np.cross(z, line), z])


def skin_gap(surface, head, tail, radius, n=401):
    """The capsule's skin to the surface, sampled finely along its axis (not the planner's measure)."""
    points = head + np.linspace(0, 1, n)[:, None] * (tail - head)
    return float(surface.sdf(points).min() - radius)


@pytest.mark.parametrize("shape", ["BOX", "CYLINDER"])
def test_kept_wrist_pinch_is_valid_at_exactly_the_given_wrist(shape):
    model = load_model()
    wrist = placed_wrist()
    centre, axes = between_thumb_and_index(model, wrist)
    surface = Box(centre, axes, [0.03, 0.03, 0.03]) if shape == "BOX" else Cylinder(centre, axes, 0.015, 0.08)
    result = plan_kept(model, surface, "PINCH", wrist)
    assert result.valid, result.reason
    assert result.reason is None
    for cand in result.candidates:
        assert np.array_equal(cand.wrist, wrist)  # not moved by a rounding either
    best = result.best
    heads, tails, radii = placed_capsules(model, best.angles, wrist)
    for contact in best.contacts:
        i = SEGMENTS.index(contact_segment("PINCH", contact.digit))
        assert abs(skin_gap(surface, heads[i], tails[i], radii[i])) <= 1e-3, contact.digit
    # Nothing else of the hand sinks into the object.
    assert min(skin_gap(surface, h, t, r) for h, t, r in zip(heads, tails, radii)) >= -1e-3
    assert np.isfinite(best.metrics["epsilon"]) and best.metrics["force_closure"]


@pytest.mark.parametrize("offset, early", [(0.06, False), (0.5, True)])
def test_an_object_out_of_reach_gives_no_valid_grasp_and_the_distance(offset, early):
    model = load_model()
    wrist = placed_wrist()
    centre, axes = between_thumb_and_index(model, wrist)
    # Moved out along the palm normal (H's y): in front of the open fingers, beyond them.
    surface = Box(centre + offset * wrist[:3, 1] + 0.1 * wrist[:3, 0], axes, [0.03, 0.03, 0.03])
    result = plan_kept(model, surface, "PINCH", wrist)
    assert not result.valid
    assert not any(c.valid for c in result.candidates)
    found = re.search(r"no digit reaches the object from where the hand is: it is (\d+\.\d) cm from the nearest "
                      r"fingertip", result.reason)
    assert found, result.reason
    assert float(found.group(1)) > 1.0
    assert (result.evaluated == 0) == early  # far beyond the hand nothing is even tried


def test_a_digit_that_cannot_reach_from_the_kept_wrist_is_named_with_how_near_it_comes():
    """A 2.4 cm ball between the thumb and index tips: the middle finger, beside the index, cannot
    touch it from this wrist in any pose its joints take (a grid over them, measured here)."""
    model = load_model()
    wrist = placed_wrist()
    centre, rotation = between_thumb_and_index(model, wrist)
    radius = 0.012
    result = plan_kept(model, Sphere(centre, radius, rotation), "TRIPOD", wrist)
    assert not result.valid
    found = re.fullmatch(r"no valid grasp from where the hand is: the middle finger comes no nearer than "
                         r"(\d+\.\d) mm; move the hand so that it reaches the object", result.reason)
    assert found, result.reason
    # Every pose of the middle finger (abduction, MCP, PIP; the DIP coupled), the rest as planned.
    names = ("middle_abd", "middle_mcp", "middle_pip")
    grids = np.meshgrid(*(np.linspace(*model.limits[DOF_NAMES.index(n)], 21) for n in names), indexing="ij")
    q = np.repeat(result.candidates[0].angles[None], grids[0].size, axis=0)
    for name, grid in zip(names, grids):
        q[:, DOF_NAMES.index(name)] = grid.ravel()
    heads, tails, radii = placed_capsules(model, model.couple_dip(q), wrist)
    k = SEGMENTS.index(contact_segment("TRIPOD", "middle"))
    along = np.linspace(0.0, 1.0, 41)[None, :, None]
    points = heads[:, k, None] + along * (tails[:, k, None] - heads[:, k, None])
    nearest = float((np.linalg.norm(points - centre, axis=2).min(axis=1) - radius - radii[k]).min())
    assert nearest > 1e-3  # it truly cannot touch
    assert float(found.group(1)) * 1e-3 >= nearest - 1e-4  # and it came as near as the grid says at best
