"""Blender objects -> solver surfaces, in the hand's armature space.

Planning happens in the armature's own space, so the hand can stand anywhere, rotated or
uniformly scaled: the target is brought into that space (its modifiers evaluated, its
parents and transforms applied), and the wrist pose comes back as a pose of the root bone.
A primitive from Add Object whose mesh and transform still describe it exactly becomes an
analytic surface; anything else is a triangle mesh.
"""
from __future__ import annotations

import hashlib

import bpy
import numpy as np
from mathutils import Vector

from ..errors import HandshapeError, kind_phrase, linked_message
from ..solver import progress
from ..solver.mesh_topology import principal_extents, used_vertices
from ..solver.surface import Box, Cylinder, Sphere
from .bvh import BVHSurface


# The last mesh surface built, by the digest of its triangles in the hand's space: a second
# Calculate, another grasp type or the Wrap on the same unchanged target reuses its search
# tree and solid instead of rebuilding them. One entry, so a big mesh is not held twice.
_LAST_SURFACE: dict = {}


def _mesh_digest(verts, tris):
    digest = hashlib.blake2b(digest_size=16)
    digest.update(np.ascontiguousarray(verts).tobytes())
    digest.update(np.ascontiguousarray(tris).tobytes())
    return digest.digest()


def forget_surfaces():
    """Drop the cached surface (a new file is loaded, the add-on unregisters)."""
    _LAST_SURFACE.clear()


def _matrix(m):
    return np.array([[m[r][c] for c in range(4)] for r in range(4)])


def hand_space(hand, obj):
    """4x4 from the object's local space to the hand's armature space (similarity expected)."""
    return np.linalg.inv(_matrix(hand.matrix_world)) @ _matrix(obj.matrix_world)


def hand_direction(hand, direction):
    """A world direction in the hand's armature space (a mathutils Vector, not normalised)."""
    return hand.matrix_world.inverted().to_3x3() @ Vector([float(x) for x in direction])


def check_target(target):
    """Raise HandshapeError unless `target` is a local mesh that is not a hand's skin."""
    if target is None:
        raise HandshapeError("No target: add one with Add Object or pick a mesh and click Use Selected")
    if target.type != "MESH":
        raise HandshapeError(f"Target '{target.name}' is {kind_phrase(target.type)}, not a mesh: pick a mesh object")
    if target.library is not None or (target.data is not None and target.data.library is not None):
        raise HandshapeError(linked_message(f"Target '{target.name}'"))
    if target.handshape.skin_of or target.handshape.skin_mesh:
        raise HandshapeError(f"'{target.name}' is the skin of a hand, not a target: pick the mesh to grasp")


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
    # World matrices are single precision: scales agree to about 1e-7 when they are equal.
    if hs.primitive == "CYLINDER" and abs(size[0] - size[1]) < 1e-5 * size[0]:
        return Cylinder(centre, rotation, size[0] / 2, size[2])
    if hs.primitive == "SPHERE" and np.ptp(size) < 1e-5 * size[0]:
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


def surface_for(hand, target, depsgraph=None, with_mesh=False, check_size=None, space=None):
    """The target as a solver surface in the hand's armature space (or `space`, see
    surface_steps); raises HandshapeError.

    With `with_mesh`, also the evaluated triangles (vertices, triangles) in that space.
    """
    return progress.run(surface_steps(hand, target, depsgraph, with_mesh, check_size, space))


def surface_steps(hand, target, depsgraph=None, with_mesh=False, check_size=None, space=None):
    """`surface_for` as a solve (solver/progress.py): a mesh's search structures are built a
    piece at a time, so Esc can stop even a huge one.

    `check_size(extents)`, given a mesh's principal extents (largest first) before those
    structures are built, can refuse a size the grasp cannot take at once, even on a
    million triangles. `space` (4x4 from world), if given, replaces the hand's armature space:
    a character's hand plans in world space, where its measurements are metres."""
    check_target(target)
    m = hand_space(hand, target) if space is None else np.asarray(space, float) @ _matrix(target.matrix_world)
    depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
    verts, tris = evaluated_triangles(target, depsgraph, m)
    yield 0.1, "reading the mesh"
    if len(tris) == 0:
        raise HandshapeError(f"Target '{target.name}' has no faces: a grasp needs a closed surface, so fill it "
                             "(Edit Mode > Face > Fill) or pick another mesh")
    # Even an Add Object primitive: its bounding box can hide a vertex moved to NaN.
    bad = int((~(np.abs(verts) < 1e30).all(axis=1)).sum())  # NaN, inf, or FLT_MAX (how RNA stores inf)
    if bad:
        raise HandshapeError(f"Target '{target.name}' has {bad} {'vertex' if bad == 1 else 'vertices'} with NaN or "
                             "infinite coordinates: fix or delete them in Edit Mode")
    analytic = _analytic(target, m)
    if analytic is not None:
        return (analytic, (verts, tris)) if with_mesh else analytic
    if check_size is not None:
        check_size(principal_extents(verts[used_vertices(tris, len(verts))]))
        yield 0.2, "measuring the mesh"
    digest = _mesh_digest(verts, tris)
    surface = _LAST_SURFACE.get(digest)
    if surface is None:
        _LAST_SURFACE.clear()
        surface = yield from progress.scaled(BVHSurface.steps(verts, tris), 0.2, 1.0)
        _LAST_SURFACE[digest] = surface
    if surface.area <= 0:
        raise HandshapeError(f"Target '{target.name}' has only faces of zero area: pick another mesh")
    if abs(surface.volume) < 1e-6 * surface.torque_scale ** 3 or surface.extents[-1] < 1e-5:
        raise HandshapeError(f"Target '{target.name}' encloses no volume (flat or open): a grasp needs a closed "
                             "solid, so give it thickness (Solidify modifier) or pick another mesh")
    return (surface, (verts, tris)) if with_mesh else surface


def hand_scale_ok(hand):
    """(uniform, scale): the armature's world scale must be uniform for the skin to stay capsules."""
    s = np.linalg.norm(_matrix(hand.matrix_world)[:3, :3], axis=0)
    return bool(np.ptp(s) <= 1e-4 * s.max()), float(s.mean())
