"""Measure a posed hand against its target in Blender, independently of the solver.

Penetration is taken both ways on the evaluated meshes: skin vertices inside the target
(ray-parity inside test against a BVH of the evaluated target) and target surface points
(vertices and points along every edge, so box edges count) inside a skin capsule (the
bone's head-tail segment and `radius`). Gaps are BVH distances from a contact segment's
skin to the target surface. The capsule meshes are inscribed in their capsules, so each
number may be off by the tessellation, under 0.2 mm.
"""
import math

import bpy
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree

from handshape_addon import api
from handshape_addon.blender import rig

TESSELLATION = 0.25e-3


def target_geometry(target):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = target.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    mw = target.matrix_world
    verts = [mw @ v.co for v in mesh.vertices]
    polys = [tuple(p.vertices) for p in mesh.polygons]
    edges = [tuple(e.vertices) for e in mesh.edges]
    ev.to_mesh_clear()
    points = [np.array(v) for v in verts]
    for a, b in edges:
        pa, pb = np.array(verts[a]), np.array(verts[b])
        n = max(1, int(np.linalg.norm(pb - pa) / 1e-3))
        points.extend(pa + (pb - pa) * t for t in np.linspace(0, 1, n + 1)[1:-1])
    return BVHTree.FromPolygons(verts, polys), np.array(points)


RAYS = [Vector(d).normalized() for d in ((0.3141, 0.5926, 0.7416), (-0.7071, 0.1234, 0.5678), (0.2, -0.9, -0.3))]


def inside(bvh, point):
    """Ray parity, by a vote of three rays: odd crossings mean inside a closed mesh.

    Each ray restarts 10 um past a hit: BVH trees are single precision, and a smaller step
    can land on the same face again.
    """
    votes = 0
    for direction in RAYS:
        hits, origin = 0, Vector(point)
        for _ in range(64):
            loc, _, _, dist = bvh.ray_cast(origin, direction)
            if loc is None:
                break
            hits += 1
            origin = loc + direction * 1e-5
        votes += hits % 2
    return votes >= 2


def skin_vertices(hand):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    out = {}
    for bone, skin in rig.skins(hand).items():
        ev = skin.evaluated_get(depsgraph)
        mw = ev.matrix_world
        out[bone] = np.array([mw @ v.co for v in ev.data.vertices])
    return out


def measure(hand, target, contact_bones=()):
    """{'penetration': m, 'gaps': {bone: m}} of the evaluated pose."""
    bpy.context.view_layer.update()
    bvh, target_points = target_geometry(target)
    segments = api.segments(hand)
    skins = skin_vertices(hand)
    worst = 0.0
    for bone, verts in skins.items():
        for v in verts:
            loc, _, _, dist = bvh.find_nearest(Vector(v))
            if dist is not None and dist > 0 and inside(bvh, v):
                worst = max(worst, dist)
    for bone, (head, tail, radius) in segments.items():
        h, t = np.array(head), np.array(tail)
        d = t - h
        s = np.clip((target_points - h) @ d / (d @ d), 0, 1)
        dist = np.linalg.norm(target_points - (h + s[:, None] * d), axis=1)
        worst = max(worst, float((radius - dist).max()))
    gaps = {}
    for bone in contact_bones:
        best = math.inf
        for v in skins[bone]:
            loc, _, _, dist = bvh.find_nearest(Vector(v))
            best = min(best, -dist if inside(bvh, v) else dist)
        h, t, radius = (np.array(x) if i < 2 else x for i, x in enumerate(segments[bone]))
        d = t - h
        s = np.clip((target_points - h) @ d / (d @ d), 0, 1)
        best = min(best, float(np.linalg.norm(target_points - (h + s[:, None] * d), axis=1).min() - radius))
        gaps[bone] = best
    return {"penetration": max(0.0, worst), "gaps": gaps}


def joint_limits_hold(hand, tol_deg=0.05):
    model = api.model_for(hand)
    angles = api.get_joint_angles(hand)
    from handshape_addon.solver import DOF_INDEX
    for dof, value in angles.items():
        lo, hi = np.degrees(model.limits[DOF_INDEX[dof]])
        if not (lo - tol_deg <= value <= hi + tol_deg):
            return False, dof, value
    return True, None, None
