"""A character's armature as the recogniser reads it (every bone's rest pose in world space),
and its controls turned to a pose the solver found.

The rest pose comes from the armature data (`Bone.matrix_local`, which holds the roll), not
from the pose, so a posed or animated character is read the same. Posing writes only the
rotation channels of the bones it is given (`turn_bones`).
"""
from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix

from ..solver.character import RestBone


def _array(matrix):
    return np.array([[matrix[r][c] for c in range(len(matrix[0]))] for r in range(len(matrix))])


def _axes(world_axes, head, tail):
    """Orthonormal bone axes from the world-space columns of a possibly scaled matrix: Y along
    the bone, X as close to the bone's X as square to Y allows."""
    y = (tail - head) / np.linalg.norm(tail - head)
    x = world_axes[:, 0] - y * (world_axes[:, 0] @ y)
    x /= np.linalg.norm(x)
    return np.column_stack([x, y, np.cross(x, y)])


def rest_bones(armature) -> list:
    """RestBones (world space) of every bone of an armature object."""
    world = _array(armature.matrix_world)
    bones = []
    for bone in armature.data.bones:
        local = world @ _array(bone.matrix_local)
        head = (world @ np.append(np.array(bone.head_local), 1.0))[:3]
        tail = (world @ np.append(np.array(bone.tail_local), 1.0))[:3]
        bones.append(RestBone(bone.name, bone.parent.name if bone.parent else None, head, tail,
                              _axes(local[:3, :3], head, tail)))
    return bones


def deformed_meshes(armature, scene):
    """The scene's mesh objects that `armature` deforms through an Armature modifier."""
    return [o for o in scene.objects if o.type == "MESH" and any(
        m.type == "ARMATURE" and m.object == armature and m.show_viewport for m in o.modifiers)]


def _vertex_weights(obj, bones, mesh=None, only=None):
    """{bone: (n,) weights} of an object's vertex groups named as `bones`, on its own mesh or
    on `mesh` (its evaluated mesh: modifiers carry the groups through); with `only` (vertex
    indices), those vertices' alone, the others' 0 (a body's mesh has tens of thousands)."""
    mesh = obj.data if mesh is None else mesh
    groups = {g.index: g.name for g in obj.vertex_groups if g.name in bones}
    weights = {name: np.zeros(len(mesh.vertices)) for name in groups.values()}
    if groups:
        vertices = mesh.vertices if only is None else (mesh.vertices[int(i)] for i in only)
        for vertex in vertices:
            for g in vertex.groups:
                if g.group in groups:
                    weights[groups[g.group]][vertex.index] = g.weight
    return weights


def rest_skin(armature, bones, scene):
    """(points (n, 3), {bone: weights (n,)}) of the vertices of the meshes `armature` deforms,
    for the vertex groups of `bones`, in world space as bound (the meshes' own vertices, before
    their modifiers: the skin in the armature's rest pose). (None, {}) when it deforms none."""
    parts = []
    for obj in deformed_meshes(armature, scene):
        n = len(obj.data.vertices)
        co = np.empty(3 * n)
        obj.data.vertices.foreach_get("co", co)
        world = _array(obj.matrix_world)
        parts.append((co.reshape(n, 3) @ world[:3, :3].T + world[:3, 3], _vertex_weights(obj, bones)))
    if not parts:
        return None, {}
    names = set().union(*(weights for _, weights in parts))
    return np.vstack([p for p, _ in parts]), {
        b: np.concatenate([weights.get(b, np.zeros(len(p))) for p, weights in parts]) for b in names}


def posed_skin(armature, bones, context, near=None, margin=0.0):
    """[(name, vertices (n, 3) world, triangles (m, 3), {bone: (n,) weights})] of the meshes
    `armature` deforms as they are evaluated now (posed, every modifier applied), for the vertex
    groups of `bones`; the meshes with none of those groups are left out. With `near` (a (2, 3)
    world box), only the weights of the corners of triangles within `margin` of it are read
    (the others' are 0): reading a vertex's groups is Python's work, a body has many."""
    depsgraph = context.evaluated_depsgraph_get()
    out = []
    for obj in deformed_meshes(armature, context.scene):
        if not any(g.name in bones for g in obj.vertex_groups):
            continue
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        try:
            n = len(mesh.vertices)
            co = np.empty(3 * n)
            mesh.vertices.foreach_get("co", co)
            mesh.calc_loop_triangles()
            tris = np.empty(3 * len(mesh.loop_triangles), dtype=np.int32)
            mesh.loop_triangles.foreach_get("vertices", tris)
            world = _array(evaluated.matrix_world)
            points = co.reshape(n, 3) @ world[:3, :3].T + world[:3, 3]
            tris = tris.reshape(-1, 3)
            only = None
            if near is not None:
                lo, hi = np.asarray(near, float)
                corners = points[tris]
                reach = np.all((corners.min(axis=1) <= hi + margin) & (corners.max(axis=1) >= lo - margin), axis=1)
                only = np.unique(tris[reach])
            out.append((obj.name, points, tris, _vertex_weights(obj, bones, mesh, only)))
        finally:
            evaluated.to_mesh_clear()
    return out


# -- posing a character's own controls ---------------------------------------------------------

ROTATION_CHANNELS = {"QUATERNION": ("rotation_quaternion", 4), "AXIS_ANGLE": ("rotation_axis_angle", 4)}


def rotation_channel(pose_bone):
    """(data path property, number of channels) a pose bone's rotation mode keys."""
    return ROTATION_CHANNELS.get(pose_bone.rotation_mode, ("rotation_euler", 3))


def posed_world(armature, name):
    """The evaluated pose of a bone, 4x4 world (the depsgraph must be up to date)."""
    return _array(armature.matrix_world) @ _array(armature.pose.bones[name].matrix)


def rest_world(armature, name):
    return _array(armature.matrix_world) @ _array(armature.data.bones[name].matrix_local)


def _continuous(pose_bone, previous):
    """Keep a bone's rotation channels continuous with its previous key: the quaternion on the
    same side as the last (q and -q are one turn, but keys between them would spin the bone)."""
    if previous is None:
        return
    if pose_bone.rotation_mode == "QUATERNION":
        if pose_bone.rotation_quaternion.dot(previous) < 0:
            pose_bone.rotation_quaternion = -pose_bone.rotation_quaternion
    elif pose_bone.rotation_mode != "AXIS_ANGLE":
        euler = pose_bone.rotation_euler.copy()
        euler.make_compatible(previous)
        pose_bone.rotation_euler = euler


def turn_bones(armature, levels, previous=None):
    """Turn bones to world rotations, parents first: `levels` is a list of {bone: 3x3 world}, each
    level's bones children of the one before (the depsgraph is updated between levels, so a
    child's turn is set against its parent's new pose). Only the rotation channels change: the
    location and scale channels are put back as they were. `previous` ({bone: channel value})
    keeps the channels continuous with the last key; returns the channels' new values."""
    from_world = Matrix(_array(armature.matrix_world.to_3x3().normalized()).T.tolist())
    out = {}
    for level in levels:
        for name, rotation in level.items():
            pb = armature.pose.bones[name]
            location, scale = pb.location.copy(), pb.scale.copy()
            current = pb.matrix
            turn = from_world @ Matrix(np.asarray(rotation, float).tolist())
            pb.matrix = Matrix.LocRotScale(current.translation, turn, current.to_scale())
            pb.location, pb.scale = location, scale
            _continuous(pb, (previous or {}).get(name))
            prop, _ = rotation_channel(pb)
            out[name] = getattr(pb, prop).copy()
        bpy.context.view_layer.update()
    return out
