"""The wrap's solver on analytic surfaces and meshes: the approach stops at the first touch,
however thin the object is along the way, and the closing keeps every bone out of it, on
edges and teeth too."""
import math

import numpy as np
import pytest

from handshape_addon.solver import DOF_INDEX, load_model
from handshape_addon.solver.mesh_surface import MeshSurface
from handshape_addon.solver.progress import run
from handshape_addon.solver.surface import Box, Cylinder, Sphere
from handshape_addon.solver.tolerances import WRAP_CONTACT_TOL as CONTACT_TOL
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


@pytest.mark.parametrize("way", [1.0, -1.0])
def test_the_hand_faces_the_object_with_its_fingers_the_way_asked(way):
    """Of the two hands whose palm faces a rod the same way, `fingers` picks the one pointing its way."""
    model = load_model()
    surface = Cylinder([0.3, 0.05, 0.0], np.eye(3), 0.02, 0.12)
    free = wrap(model, surface)
    fingers = way * free.wrist[:3, 0] + 0.3 * free.wrist[:3, 1]  # roughly: only its side of the palm counts
    result = wrap(model, surface, fingers=fingers)
    np.testing.assert_allclose(result.wrist[:3, 0], way * free.wrist[:3, 0], atol=1e-9)
    np.testing.assert_allclose(result.wrist[:3, 1], free.wrist[:3, 1], atol=1e-9)  # the same palm normal
    heads, tails, radii = placed_capsules(model, result.angles, result.wrist)
    assert sampled_gap(surface, heads, tails, radii) >= -PENETRATION_TOL and result.contact_ratio >= 0.5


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


def test_the_skin_gap_at_an_edge_between_two_samples_is_the_exact_one():
    """A bone across a box's edge, nearest to it between two of its axis samples: the samples
    alone read the gap up to half their spacing too far (the bone would sink that deep)."""
    box = Box([0.0, 0.0, 0.0], np.eye(3), [0.04, 0.04, 0.04])
    edge = np.array([0.02, 0.02, 0.0])
    across = np.array([1.0, -1.0, 0.0]) / math.sqrt(2)    # along the edge's bisector plane...
    up = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)         # ...at 9 mm above the edge
    centre = edge + 0.009 * up
    length, radius = 0.045, 0.008
    t_nearest = 0.5 + 1 / 12                               # halfway between two of 7 samples
    heads = (centre - t_nearest * length * across)[None]
    tails = heads + length * across
    gap = SurfaceQuery(box).gaps(heads, tails, np.array([radius]))[0]
    assert gap == pytest.approx(0.009 - radius, abs=1e-6)


def gear_mesh(teeth, root, tip, height, centre):
    """A spur gear: its outline steps between root and tip radius half a pitch each, extruded
    along z; triangles wound outward, the caps fanned from the axis."""
    n = teeth * 8
    angle = np.linspace(0, 2 * math.pi, n, endpoint=False)
    phase = np.arange(n) % 8 / 8
    r = np.where((phase >= 0.25) & (phase < 0.75), tip, root)
    ring = np.column_stack([r * np.cos(angle), r * np.sin(angle)])
    vertices = np.vstack([np.column_stack([ring, np.full(n, z)]) for z in (-height / 2, height / 2)]
                         + [[0, 0, -height / 2], [0, 0, height / 2]]) + centre
    k, nxt = np.arange(n), (np.arange(n) + 1) % n
    sides = np.vstack([np.column_stack([k, nxt, nxt + n]), np.column_stack([k, nxt + n, k + n])])
    caps = np.vstack([np.column_stack([np.full(n, 2 * n), nxt, k]), np.column_stack([np.full(n, 2 * n + 1), k + n, nxt + n])])
    return vertices, np.vstack([sides, caps])


@pytest.mark.parametrize("teeth, size", [(12, 0.06), (20, 0.09), (8, 0.05)])
def test_the_fingers_close_onto_a_gear_and_none_sinks_into_its_teeth(teeth, size):
    """The fingers over the gear land on the teeth's corners: each stops touching them, none
    inside them."""
    model = load_model()
    gear = MeshSurface(*gear_mesh(teeth, 0.42 * size, 0.5 * size, 0.18 * size, [0.3, 0.05, 0.0]))
    result = wrap(model, gear)
    heads, tails, radii = placed_capsules(model, result.angles, result.wrist)
    assert sampled_gap(gear, heads, tails, radii) >= -PENETRATION_TOL
    for finger in ("index", "middle", "ring"):
        assert any(c.startswith(finger) and not c.endswith("metacarpal") for c in result.contacts), \
            (finger, result.stops)


class StricterOverlap(SurfaceQuery):
    """A query whose own overlap test (the add-on's is Blender's BVH on meshed capsules) sees
    an overlap while the skin is still `margin` away: the stops must back off to it."""

    def __init__(self, surface, margin):
        super().__init__(surface)
        self.margin = margin

    def overlapping(self, heads, tails, radii):
        return bool((self.gaps(heads, tails, radii) < self.margin).any())


def test_a_stop_the_overlap_test_rejects_backs_off_only_as_far_as_it_must():
    """However far the overlap test disagrees with the distance, the joint backs off to where
    it agrees and no farther: not back to where the joint started."""
    model = load_model()
    cylinder = Cylinder([0.3, 0.05, 0.0], np.eye(3), 0.02, 0.12)
    margin = 3e-3
    query = StricterOverlap(cylinder, margin)
    result = wrap(model, cylinder, query)
    heads, tails, radii = placed_capsules(model, result.angles, result.wrist)
    gaps = query.gaps(heads, tails, radii)
    for dof, angle, why in result.stops:
        if why == "object":
            sweep = JointSweep(model, query, result.wrist, result.angles, dof)
            assert angle > preshape(model)[DOF_INDEX[dof]]
            assert not query.overlapping(*sweep.capsules_at(angle)), dof
            assert query.overlapping(*sweep.capsules_at(angle + math.radians(0.1))), dof
    assert (gaps >= -PENETRATION_TOL).all() and np.sort(gaps)[0] <= margin + CONTACT_TOL


def test_a_bone_that_passes_the_object_within_the_contact_tolerance_stops_there():
    """A ball beside the little finger's middle bone, 0.5 mm off its skin where the PIP is at
    40 degrees: the closing meets nothing on the way to the limit, but it touched the ball in
    passing, so it stops where it came nearest instead of sweeping away again."""
    model = load_model()
    q, wrist = preshape(model), np.eye(4)
    nowhere = JointSweep(model, SurfaceQuery(Sphere([5.0, 5.0, 5.0], 0.01)), wrist, q, "little_pip")
    (h40, _), (t40, _), radii = nowhere.capsules_at(math.radians(40.0))
    (h50, _), (t50, _), _ = nowhere.capsules_at(math.radians(50.0))
    axis = np.cross(t40 - h40, t50 - h50)  # the PIP's: the bone turns about it
    radius = 0.01
    ball = Sphere((h40 + t40) / 2 + axis / np.linalg.norm(axis) * (radii[0] + radius + 0.5e-3), radius)
    sweep = JointSweep(model, SurfaceQuery(ball), wrist, q, "little_pip")
    angle, why = close_joint(sweep, math.radians(2.0))
    assert why == "object" and math.degrees(angle) == pytest.approx(40.0, abs=0.5)
    assert 0.0 <= SurfaceQuery(ball).gaps(*sweep.capsules_at(angle)).min() <= CONTACT_TOL
