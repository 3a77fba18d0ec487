"""Blender objects -> solver surfaces, in the hand's armature space.

Planning happens in the armature's own space, so the hand can stand anywhere, rotated or
uniformly scaled: the target is brought into that space (its modifiers evaluated, its
parents and transforms applied), and the wrist pose comes back as a pose of the root bone.
A primitive from Add Object whose mesh and transform still describe it exactly becomes an
analytic surface; anything else is a triangle mesh.
"""
from __future__ import annotations

import bpy
import numpy as np

from .solver.mesh_surface import MeshSurface
from .solver.surface import Box, Cylinder, Sphere


class TargetError(ValueError):
    """A target the planner cannot use, with the message for the user."""


def _matrix(m):
    return np.array([[m[r][c] for c in range(4)] for r in range(4)])


def hand_space(hand, obj):
    """4x4 from the object's local space to the hand's armature space (similarity expected)."""
    return np.linalg.inv(_matrix(hand.matrix_world)) @ _matrix(obj.matrix_world)


def check_target(target):
    if target is None:
        raise TargetError("No target: add one with Add Object or pick a mesh and click Use Selected")
    if target.type != "MESH":
        kind = target.type.lower()
        raise TargetError(f"Target '{target.name}' is {'an' if kind[0] in 'aeiou' else 'a'} {kind}, not a mesh: "
                          "pick a mesh object")
    if target.library is not None or (target.data is not None and target.data.library is not None):
        raise TargetError(f"Target '{target.name}' is linked from a library: make it local first "
                          "(Object > Relations > Make Local)")
    if target.handshape.skin_of:
        raise TargetError(f"'{target.name}' is the skin of a hand, not a target")


def _analytic(obj, m):
    """The analytic primitive for an Add Object primitive whose geometry is untouched, or None."""
    hs = obj.handshape
    if not hs.primitive or len(obj.modifiers) or obj.data.shape_keys is not None:
        return None
    dims = np.array(hs.primitive_size)
    corners = np.array([v[:] for v in obj.bound_box])
    # The tessellation lies within 0.2 % of the ideal shape; anything further off was
    # edited in Edit Mode, and then the mesh is the truth.
    if not np.allclose(corners.max(axis=0) - corners.min(axis=0), dims, rtol=2e-3, atol=1e-7) or \
            not np.allclose(corners.mean(axis=0), 0.0, atol=2e-3 * dims.max()):
        return None
    linear = m[:3, :3]
    scale = np.linalg.norm(linear, axis=0)
    rotation = linear / scale
    if abs(np.linalg.det(rotation) - 1) > 1e-6 or not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6):
        return None  # sheared or mirrored: only the mesh describes it
    size = dims * scale
    centre = m[:3, 3]
    if hs.primitive == "BOX":
        return Box(centre, rotation, size)
    if hs.primitive == "CYLINDER" and abs(size[0] - size[1]) < 1e-9 * max(size[0], 1e-9):
        return Cylinder(centre, rotation, size[0] / 2, size[2])
    if hs.primitive == "SPHERE" and np.ptp(size) < 1e-9 * max(size[0], 1e-9):
        return Sphere(centre, size[0] / 2, rotation)
    return None


def evaluated_triangles(obj, depsgraph, matrix):
    """(vertices (V, 3) in the space of `matrix`, triangles (F, 3)) of the evaluated mesh."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mesh.calc_loop_triangles()
        verts = np.empty(len(mesh.vertices) * 3)
        mesh.vertices.foreach_get("co", verts)
        tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
    finally:
        evaluated.to_mesh_clear()
    verts = verts.reshape(-1, 3)
    verts = verts @ matrix[:3, :3].T + matrix[:3, 3]
    return verts, tris.reshape(-1, 3)


def surface_for(hand, target, depsgraph=None):
    """The target as a solver surface in the hand's armature space; raises TargetError."""
    check_target(target)
    m = hand_space(hand, target)
    analytic = _analytic(target, m)
    if analytic is not None:
        return analytic
    depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
    verts, tris = evaluated_triangles(target, depsgraph, m)
    if len(tris) == 0:
        raise TargetError(f"Target '{target.name}' has no faces: Calculate needs a closed surface")
    if not np.isfinite(verts).all():
        raise TargetError(f"Target '{target.name}' has vertices with NaN or infinite coordinates: fix the mesh")
    try:
        surface = MeshSurface(verts, tris)
    except ValueError as exc:
        raise TargetError(f"Target '{target.name}': {exc}") from None
    if abs(surface.volume) < 1e-6 * surface.torque_scale ** 3 or surface.extents[-1] < 1e-5:
        raise TargetError(f"Target '{target.name}' encloses no volume (flat or open): it needs a closed solid")
    return surface


def hand_scale_ok(hand):
    """(uniform, scale): the armature's world scale must be uniform for the skin to stay capsules."""
    s = np.linalg.norm(_matrix(hand.matrix_world)[:3, :3], axis=0)
    return bool(np.ptp(s) <= 1e-4 * s.max()), float(s.mean())


