"""Keyframes on the hand's own channels, for Blender 4.2 actions and 4.4+/5.x slotted actions.

Keys are written with `keyframe_insert` (every version routes it to the right action slot)
after the existing keys of exactly those channels inside the frame range are removed, so
a second run replaces its own keys and nothing else: other channels, other frames and
other objects keep theirs.
"""
from __future__ import annotations

import numpy as np
from bpy_extras import anim_utils
from mathutils import Matrix

from ..solver.animation import interpolate
from . import pose


def action_fcurves(obj):
    """The F-curves animating `obj` (its action's slot in 4.4+, the action itself before)."""
    ad = obj.animation_data
    if ad is None or ad.action is None:
        return []
    action = ad.action
    slot = getattr(ad, "action_slot", None)
    if slot is not None:
        channelbag = anim_utils.action_get_channelbag_for_slot(action, slot)
        return list(channelbag.fcurves) if channelbag is not None else []
    return list(action.fcurves)


def remove_fcurve(obj, fcurve):
    ad = obj.animation_data
    slot = getattr(ad, "action_slot", None)
    if slot is not None:
        anim_utils.action_get_channelbag_for_slot(ad.action, slot).fcurves.remove(fcurve)
    else:
        ad.action.fcurves.remove(fcurve)


def clear_range(obj, data_paths, frame_start, frame_end):
    """Delete keys of the given (data_path, index) channels within [frame_start, frame_end]."""
    wanted = set(data_paths)
    for fc in action_fcurves(obj):
        if (fc.data_path, fc.array_index) not in wanted:
            continue
        doomed = [k for k in fc.keyframe_points if frame_start - 1e-6 <= k.co.x <= frame_end + 1e-6]
        for k in reversed(doomed):
            fc.keyframe_points.remove(k, fast=True)
        fc.update()
        if len(fc.keyframe_points) == 0:
            remove_fcurve(obj, fc)


def insert(obj, pose_bone, prop, frame):
    pose_bone.keyframe_insert(prop, frame=frame, group=pose_bone.name)


def channels_of(hand, bone_names):
    """The (data_path, index) channels a grasp keys: Euler rotations and the root's location/rotation."""
    out = []
    for name in bone_names:
        pb = hand.pose.bones[name]
        base = f'pose.bones["{name}"]'
        if pb.rotation_mode == "QUATERNION":
            out += [(f"{base}.rotation_quaternion", i) for i in range(4)]
            out += [(f"{base}.location", i) for i in range(3)]
        else:
            out += [(f"{base}.rotation_euler", i) for i in range(3)]
    return out


def set_interpolation(obj, data_paths, frame_start, frame_end, interpolation):
    """Set the interpolation of the given channels' keys within the frame range."""
    wanted = set(data_paths)
    for fc in action_fcurves(obj):
        if (fc.data_path, fc.array_index) in wanted:
            for k in fc.keyframe_points:
                if frame_start - 1e-6 <= k.co.x <= frame_end + 1e-6:
                    k.interpolation = interpolation


def _same_way_round(root, previous, key):
    """The sign of the root's quaternion for `key` that turns the wrist from the previous key
    the way the solver checked (solver.animation.interpolate): usually the shorter way round;
    for a half turn both ways are as short, and only the solver's choice is safe."""
    previous_key, previous_quat = previous
    rest = root.bone.matrix_local.to_3x3()
    _, expected = interpolate(previous_key, key, np.array([0.5]))
    expected = Matrix(expected[0][:3, :3].tolist())

    def miss(quat):
        halfway = (previous_quat + quat).normalized()
        turned = rest @ halfway.to_matrix() @ rest.inverted()
        return sum(abs(a - b) for row_a, row_b in zip(turned, expected) for a, b in zip(row_a, row_b))

    quat = root.rotation_quaternion.copy()
    return quat if miss(quat) <= miss(-quat) else -quat


def key_poses(hand, schedule, frame_start, frame_end):
    """Replace the hand's joint and root keys in the frame range by `schedule` (solver.animation.Key:
    frame, joint angles in radians, wrist 4x4 in armature space), interpolated linearly.

    Every channel interpolates linearly between its keys: that is the motion the path was
    checked on (Bezier easing would move the fingers differently between keys and could
    bring them into the object). Animators can ease it in the Graph Editor.
    """
    channels = channels_of(hand, [pb.name for pb in hand.pose.bones])
    clear_range(hand, channels, frame_start, frame_end)
    root = pose.root(hand)
    previous = None
    for key in schedule:
        pose.set_radians(hand, key.angles)
        pose.set_wrist(hand, [list(r) for r in key.wrist])
        if previous is not None:
            root.rotation_quaternion = _same_way_round(root, previous, key)
        previous = (key, root.rotation_quaternion.copy())
        for pb in hand.pose.bones:
            if pb == root:
                insert(hand, pb, "location", key.frame)
                insert(hand, pb, "rotation_quaternion", key.frame)
            else:
                insert(hand, pb, "rotation_euler", key.frame)
    set_interpolation(hand, channels, frame_start, frame_end, "LINEAR")
