"""The character grasp matrix of SPEC 12 on a Rigify generated rig: both hands, a cylinder, a box
and a sphere, PINCH, TRIPOD and WRAP, with the wrist kept and moved.

Each grasp is measured on the character and the object, not through the solver: the posed DEF
bones (what the character's mesh follows) as capsules of the hand model's radii, against a BVH
tree of the object's evaluated mesh in world space; and the keys on the rig's own controls.
"""
import bpy
import numpy as np
import pytest
from mathutils.bvhtree import BVHTree

from handshape_addon import api
from handshape_addon.solver.kinematics import segment_radius

import test_character_wrap
from test_character_calculate import FK, object_between_thumb_and_index
from test_character_move import bend_arm
from test_character_wrap import def_capsules, keyed, pose_channels

rig = test_character_wrap.rig  # the fixture: a Rigify generated rig

# The Rigify hand's opposition library takes a pinch from 3.6 cm, a tripod from 4.0 cm (its
# thumb turned in its flexion plane below 5.2 cm: templates.TILTED_THIN): objects every grasp
# type can take with the wrist moved too.
SHAPES = {"CYLINDER": (0.04, 0.04, 0.16), "BOX": (0.045, 0.045, 0.08), "SPHERE": (0.06, 0.06, 0.06)}
GRASPS = ("PINCH", "TRIPOD", "WRAP")
AWAY = {"KEEP": 0.0, "MOVE": 0.12}  # the object at the relaxed hand's pinch, or 12 cm beyond the digits' reach
SAMPLES = 200
# The solver grasps the primitives' ideal shapes; their meshes' facets lie up to 0.04 mm inside them.
TESSELLATION = 1e-4


def world_mesh(target):
    """The object's evaluated mesh in world space: a BVH tree of it, and its triangles' planes
    (a point and the outward normal of each)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = target.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    mesh.calc_loop_triangles()
    mw = np.array(target.matrix_world)
    vertices = np.array([v.co for v in mesh.vertices]) @ mw[:3, :3].T + mw[:3, 3]
    triangles = np.array([t.vertices[:] for t in mesh.loop_triangles])
    evaluated.to_mesh_clear()
    corners = vertices[triangles]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    keep = np.linalg.norm(normals, axis=1) > 1e-12
    return (BVHTree.FromPolygons(vertices.tolist(), triangles.tolist(), all_triangles=True),
            corners[keep, 0], normals[keep])


def skin_gaps(mesh, head, tail, radius):
    """Signed skin gaps of a capsule to a closed convex mesh along its axis (negative: in it):
    the distance to the nearest face, inside where a point is behind every face's plane."""
    tree, on_plane, normals = mesh
    points = head + np.linspace(0, 1, SAMPLES)[:, None] * (tail - head)
    distance = np.array([tree.find_nearest(p)[3] for p in points.tolist()])
    inside = (np.einsum("pfi,fi->pf", points[:, None] - on_plane[None], normals) <= 0).all(axis=1)
    return np.where(inside, -distance, distance) - radius


def measured(rig, crig, mesh):
    """{segment: least skin gap} of every posed DEF bone of the hand."""
    bones = def_capsules(rig, crig)
    return {s: float(skin_gaps(mesh, *bones[s], segment_radius(crig.model, s)).min()) for s in bones}


def rest(rig, channels):
    """The rig's pose as `channels` had it, without the keys of the last grasp."""
    if rig.animation_data:
        rig.animation_data.action = None
    for pb in rig.pose.bones:
        pb.location, pb.rotation_quaternion, pb.rotation_euler, pb.scale = channels[pb.name]
    bpy.context.view_layer.update()


@pytest.mark.parametrize("side", ("RIGHT", "LEFT"))
@pytest.mark.parametrize("wrist", ("KEEP", "MOVE"))
def test_rigify_both_hands_grasp_a_cylinder_a_box_and_a_sphere(rig, side, wrist):
    s = side[0]
    if wrist == "MOVE":
        bend_arm(rig, side)  # out of the generated rig's straight T-pose arm: no stretch to reach
    start = pose_channels(rig)
    allowed = {f"{b}.{s}" for b in FK} | ({f"hand_ik.{s}"} if wrist == "MOVE" else set())
    failures = []
    for shape, dimensions in SHAPES.items():
        for grasp in GRASPS:
            bpy.context.scene.frame_set(1)
            rest(rig, start)
            crig, target, _, _ = object_between_thumb_and_index(rig, side, AWAY[wrist], shape, dimensions)
            case = (side, wrist, shape, grasp)
            if grasp == "WRAP":
                result = api.wrap(rig, target, wrist=wrist, frame_start=1, frame_end=60)
                bpy.context.scene.frame_set(60)  # the closed hand: the keys run from its start
                touching, limit = list(result.contacts), 0.5e-3
                assert result.max_penetration <= limit, case
            else:
                result = api.calculate(rig, target, grasp=grasp, wrist=wrist)
                if not result.valid:
                    failures.append((case, result.reason))
                    bpy.data.objects.remove(target)
                    continue
                touching, limit = [c.segment for c in result.best.contacts], 1e-3
            gaps = measured(rig, crig, world_mesh(target))
            assert touching, case
            for segment in touching:  # its skin on the object's surface
                assert abs(gaps[segment]) <= 1e-3 + TESSELLATION, (case, segment, gaps[segment])
            for segment, gap in gaps.items():  # no bone of the hand inside the object
                assert gap >= -limit - TESSELLATION, (case, segment, gap)
            changed = {path.split('"')[1] for path, _ in keyed(rig)}
            assert changed and changed <= allowed, (case, changed - allowed)
            bpy.data.objects.remove(target)
    assert not failures, failures
