"""The hand's pose: joint angles by DOF name, the wrist as the root bone, the skin segments.

Degrees in and out, as in the UI and the API; `solver.rig_layout` maps each DOF to its bone
channel. Nothing here checks its input: `api` does, once, before it writes.
"""
from __future__ import annotations

import math

import bpy
from mathutils import Matrix

from ..solver import DOF_NAMES, rig_layout


def root(hand):
    """The root bone's pose bone: the hand frame."""
    return hand.pose.bones[rig_layout.bone_name(rig_layout.ROOT, hand.handshape.side)]


def set_angles(hand, degrees: dict):
    """Write joint rotations (degrees by DOF name) into the bone channels."""
    side = hand.handshape.side
    for dof, value in degrees.items():
        bone, channel, sign = rig_layout.dof_channel(dof, side)
        hand.pose.bones[bone].rotation_euler[channel] = sign * math.radians(float(value))


def set_radians(hand, angles):
    """`set_angles` from a solver's angle vector (radians, in DOF_NAMES order)."""
    set_angles(hand, {d: math.degrees(a) for d, a in zip(DOF_NAMES, angles)})


def angles(hand) -> dict:
    """Joint angles (degrees) of the evaluated pose: after limits and the DIP coupling."""
    bpy.context.view_layer.update()
    local = {pb.name: hand.convert_space(pose_bone=pb, matrix=pb.matrix, from_space="POSE", to_space="LOCAL")
             for pb in hand.pose.bones}
    side = hand.handshape.side
    out = {}
    for dof in DOF_NAMES:
        bone, channel, sign = rig_layout.dof_channel(dof, side)
        euler = local[bone].to_euler(hand.pose.bones[bone].rotation_mode)
        out[dof] = math.degrees(sign * euler[channel])
    return out


def set_wrist(hand, wrist):
    """Pose the root bone so that the hand frame sits at `wrist` (4x4, armature space)."""
    pb = root(hand)
    rest = pb.bone.matrix_local
    pb.matrix_basis = rest.inverted() @ Matrix([list(r) for r in wrist]) @ rest


def wrist(hand):
    """The hand frame's pose in armature space (4x4 nested lists) from the root bone."""
    pb = root(hand)
    rest = pb.bone.matrix_local
    m = rest @ pb.matrix_basis @ rest.inverted()
    return [list(r) for r in m]


def reset(hand):
    """All joints to zero and the wrist to the rest pose."""
    for pb in hand.pose.bones:
        pb.rotation_euler = (0.0, 0.0, 0.0)
        pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
        pb.location = (0.0, 0.0, 0.0)


def segments(hand) -> dict:
    """{bone name: (head, tail, radius)} of every skin segment, world space, evaluated pose."""
    bpy.context.view_layer.update()
    mw = hand.matrix_world
    out = {}
    for pb in hand.pose.bones:
        radius = pb.bone.get("radius")
        if radius is not None:
            out[pb.name] = (mw @ pb.head, mw @ pb.tail, float(radius))
    return out
