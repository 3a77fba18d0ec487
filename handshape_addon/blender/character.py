"""A character's armature as the recogniser reads it: every bone's rest pose in world space.

The rest pose comes from the armature data (`Bone.matrix_local`, which holds the roll), not
from the pose, so a posed or animated character is read the same; nothing is written.
"""
from __future__ import annotations

import numpy as np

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


def _vertex_weights(obj, bones):
    """{bone: (n,) weights} of an object's vertex groups named as `bones`."""
    groups = {g.index: g.name for g in obj.vertex_groups if g.name in bones}
    weights = {name: np.zeros(len(obj.data.vertices)) for name in groups.values()}
    if groups:
        for vertex in obj.data.vertices:
            for g in vertex.groups:
                if g.group in groups:
                    weights[groups[g.group]][vertex.index] = g.weight
    return weights


def skin_samples(armature, bones, scene):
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
