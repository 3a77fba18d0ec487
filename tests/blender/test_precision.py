"""The thesis experiment matrix (Table 6-1) and more, checked on the posed rig in Blender."""
import math

import bpy
import numpy as np
import pytest

from grasp_checks import TESSELLATION, joint_limits_hold, measure
from handshape_addon import api
from handshape_addon.solver.tolerances import GAP_TOL, PENETRATION_TOL, opposition_limit

# Grasped dimension per size (thesis 6.1 and the issue): box and cylinder, sphere.
SIZES = {"thin": (0.015, 0.02), "medium": (0.04, 0.045), "thick": (0.07, 0.07)}
SHAPES = ("BOX", "CYLINDER", "SPHERE")
# Cases where the planner finds no valid grasp: it must refuse, name the constraints that
# failed most and leave the rig as it was. None left: the last, five fingertip pads around a
# 2 cm ball, is a tight fit that the fanned five-finger templates and the dead-zone polish
# find (tests/solver/test_tight_fit.py). A case listed here that the planner solves fails.
UNSOLVED = set()


def make(shape, size, location=(0.3, 0.05, 0.0), rotation=(0.0, 0.0, 0.0)):
    box_or_cyl, sphere = SIZES[size]
    dims = {"BOX": (box_or_cyl, 0.06, 0.08), "CYLINDER": (box_or_cyl, box_or_cyl, 0.10),
            "SPHERE": (sphere,) * 3}[shape]
    return api.add_object(shape=shape, dimensions=dims, location=location, rotation=rotation)


def check_grasp(hand, target, grasp):
    result = api.calculate(hand, target, grasp)
    assert result.valid, result.reason
    best = hand.handshape.candidates[0]
    bones = [c.segment for c in best.contacts]
    m = measure(hand, target, bones)
    assert m["penetration"] <= PENETRATION_TOL + TESSELLATION, m
    for bone, gap in m["gaps"].items():
        assert abs(gap) <= GAP_TOL + TESSELLATION, (bone, gap)
    ok, dof, value = joint_limits_hold(hand)
    assert ok, (dof, value)
    # Opposition, from the contacts measured here: thumb to the other contacts' centroid, within
    # the friction cone at the default friction (SPEC 3), half a degree for the float32 contacts.
    pts = np.array([c.point for c in best.contacts])
    normals = np.array([c.normal for c in best.contacts])
    line = pts[1:].mean(axis=0) - pts[0]
    line /= np.linalg.norm(line)
    assert math.degrees(math.acos(np.clip(line @ -normals[0], -1, 1))) <= math.degrees(opposition_limit(0.5)) + 0.5
    return result


@pytest.mark.parametrize("grasp", ["PINCH", "TRIPOD", "FIVE_FINGER"])
@pytest.mark.parametrize("size", list(SIZES))
@pytest.mark.parametrize("shape", SHAPES)
def test_thesis_matrix(shape, size, grasp):
    hand = api.add_hand()
    target = make(shape, size)
    if (shape, size, grasp) in UNSOLVED:
        pose = api.get_joint_angles(hand)
        result = api.calculate(hand, target, grasp)
        assert not result.valid and "constraints that failed most" in result.reason
        assert api.get_joint_angles(hand) == pytest.approx(pose)
        return
    check_grasp(hand, target, grasp)


@pytest.mark.parametrize("size", ["thin", "medium"])
@pytest.mark.parametrize("shape", ["BOX", "CYLINDER"])
def test_lateral(shape, size):
    hand = api.add_hand()
    check_grasp(hand, make(shape, size), "LATERAL")


@pytest.mark.parametrize("shape, size, grasp", [("CYLINDER", "medium", "TRIPOD"), ("BOX", "thin", "PINCH"),
                                                ("SPHERE", "thick", "TRIPOD")])
def test_rotated_scaled_and_parented(shape, size, grasp):
    hand = api.add_hand()
    hand.location = (0.05, -0.1, 0.02)
    hand.rotation_euler = (0.2, -0.4, 0.9)
    target = make(shape, size, location=(0.0, 0.0, 0.0), rotation=(0.4, -0.3, 0.7))
    parent = bpy.data.objects.new("Parent", None)
    bpy.context.collection.objects.link(parent)
    parent.location = (0.32, -0.02, 0.1)
    parent.rotation_euler = (0.0, 0.3, -0.2)
    target.parent = parent
    target.scale = (1.1, 1.1, 1.1) if shape == "SPHERE" else (1.0, 1.25, 0.9)
    bpy.context.view_layer.update()
    check_grasp(hand, target, grasp)


def test_torus_and_subdivided_mesh():
    hand = api.add_hand()
    bpy.ops.mesh.primitive_torus_add(major_radius=0.035, minor_radius=0.012, location=(0.3, 0.05, 0.0))
    torus = bpy.context.active_object
    check_grasp(hand, torus, "PINCH")
    bpy.ops.mesh.primitive_cube_add(size=0.045, location=(0.3, 0.05, 0.2))
    cube = bpy.context.active_object
    cube.modifiers.new("Subdivision", "SUBSURF").levels = 2
    check_grasp(hand, cube, "TRIPOD")


def test_a_changed_mesh_is_measured_anew_an_unchanged_one_reused():
    """The target's surface is cached by its triangles' digest: a plan after an edit, a
    modifier or a move must see the new geometry; one on the same mesh reuses the old."""
    from handshape_addon.blender import target as targets
    hand = api.add_hand()
    bpy.ops.mesh.primitive_cube_add(size=0.045, location=(0.3, 0.05, 0.0))
    cube = bpy.context.active_object
    first = targets.surface_for(hand, cube)
    assert targets.surface_for(hand, cube) is first
    check_grasp(hand, cube, "PINCH")
    for v in cube.data.vertices:
        v.co.x *= 1.4  # wider along x: a grasp planned on the old box would float off it
    cube.data.update()
    widened = targets.surface_for(hand, cube)
    assert widened is not first
    assert widened.extents[0] > first.extents[0] * 1.3
    check_grasp(hand, cube, "PINCH")
    cube.modifiers.new("Subdivision", "SUBSURF").levels = 1
    assert targets.surface_for(hand, cube) is not widened
    check_grasp(hand, cube, "TRIPOD")
    cube.location.x += 0.01
    bpy.context.view_layer.update()
    check_grasp(hand, cube, "PINCH")
