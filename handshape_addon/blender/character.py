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
