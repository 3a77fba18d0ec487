"""Keyframes on the hand's own channels, for Blender 4.2 actions and 4.4+/5.x slotted actions.

Keys are written with `keyframe_insert` (every version routes it to the right action slot)
after the existing keys of exactly those channels inside the frame range are removed, so
a second run replaces its own keys and nothing else: other channels, other frames and
other objects keep theirs.
"""
from __future__ import annotations

from bpy_extras import anim_utils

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
    quat_prev = None
    for key in schedule:
        pose.set_radians(hand, key.angles)
        pose.set_wrist(hand, [list(r) for r in key.wrist])
        if quat_prev is not None and quat_prev.dot(root.rotation_quaternion) < 0:
            root.rotation_quaternion = -root.rotation_quaternion  # keep the shorter way round
        quat_prev = root.rotation_quaternion.copy()
        for pb in hand.pose.bones:
            if pb == root:
                insert(hand, pb, "location", key.frame)
                insert(hand, pb, "rotation_quaternion", key.frame)
            else:
                insert(hand, pb, "rotation_euler", key.frame)
    set_interpolation(hand, channels, frame_start, frame_end, "LINEAR")
