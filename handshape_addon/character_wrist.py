"""A character's wrist moved where a grasp puts it (SPEC 12, wrist MOVE): through the rig's IK
hand control (Rigify `hand_ik.R`, Auto-Rig Pro `c_hand_ik.r`), its FK arm left as it is.

The control is moved rigidly by the turn that takes the hand frame from where it is to the
grasp's wrist, as the hand follows its IK control rigidly; then the hand is read back, so an
arm in FK (the control moves but the hand does not) or a control that cannot take the pose is
refused, not keyed. How much the arm stretches to reach (Rigify's IK Stretch) is reported.
"""
from __future__ import annotations

import math

import numpy as np
from mathutils import Matrix

from .blender import keys
from .blender.transaction import POSE_CHANNELS
from .blender.character import posed_world, rotation_channel
from .errors import HandshapeError

REACH_TOL = 1e-4            # metres: the hand frame on the grasp's wrist (float32 poses of a rig metres away)
TURN_TOL = math.radians(0.05)
PLACING_PASSES = 3          # a control under a constraint may need the leftover turn again
STRETCH_NOTED = 0.01        # an arm longer than its rest by more than this is said to stretch
ARM_LEVELS = 5              # the hand bone's parents looked at for stretching: a whole arm's deforming bones


def check_movable(hand, found, what):
    """Refuse wrist MOVE on a character without an IK hand control."""
    if found.ik_control is None:
        raise HandshapeError(f"'{hand.name}' ({found.label}) has no IK hand control to move its wrist with: its "
                             f"{what} keeps the wrist where the animator put it (wrist KEEP)")


def frame_offset(reached, wrist):
    """(metres, radians) between two hand frames."""
    turn = reached[:3, :3].T @ wrist[:3, :3]
    return float(np.linalg.norm(reached[:3, 3] - wrist[:3, 3])), \
        float(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1.0, 1.0)))


def follow_wrist(hand, rig, wrist, context):
    """Move the character's hand to `wrist` (4x4 world) when it is elsewhere and the rig has an IK
    hand control (place_wrist); a rig without one keeps its hand. Returns the arm's stretch."""
    off, turn = frame_offset(rig.wrist(hand), np.asarray(wrist, float))
    if (off <= REACH_TOL and turn <= TURN_TOL) or rig.found.ik_control is None:
        return 0.0
    return place_wrist(hand, rig, wrist, context)


def place_wrist(hand, rig, wrist, context):
    """Move the IK hand control of the character `hand` (its CharacterRig `rig`) so the hand frame
    lands on `wrist` (4x4 world), keyed at the current frame; returns the arm's stretch beyond its
    rest length (a fraction). Raises HandshapeError when the hand does not follow."""
    stretch = _moved_control(hand, rig, wrist, context)
    control = hand.pose.bones[rig.found.ik_control]
    frame = context.scene.frame_current
    keys.insert(hand, control, "location", frame)
    keys.insert(hand, control, rotation_channel(control)[0], frame)
    return stretch


def key_wrist_path(hand, rig, schedule, frame_start, frame_end, context):
    """Key the IK hand control along a schedule's wrists (animation.Key, world) through place_wrist:
    at its first key, where the wrist changes and at its last, linear in between (the straight
    approach the wrap checked); the control's own keys in the frame range are replaced, so none
    of them carries the hand off during the closing. Returns the arm's largest stretch."""
    control = hand.pose.bones[rig.found.ik_control]
    channels = [(f'pose.bones["{control.name}"].{prop}', i)
                for prop, n in (("location", 3), rotation_channel(control)) for i in range(n)]
    keys.clear_range(hand, channels, frame_start, frame_end)
    stretch = 0.0
    for k, key in enumerate(schedule):
        changes = k == 0 or not np.allclose(key.wrist, schedule[k - 1].wrist, atol=REACH_TOL)
        if changes or k == len(schedule) - 1:
            context.scene.frame_set(key.frame)  # the control's keys so far evaluated there, then moved
            stretch = max(stretch, place_wrist(hand, rig, key.wrist, context))
    keys.set_interpolation(hand, channels, frame_start, frame_end, "LINEAR")
    return stretch


def reach_order(hand, rig, candidates, context):
    """The candidates in the order the arm takes them: valid ones the hand reaches without
    stretching the arm first, then the others by how much the arm stretches, then those the hand
    cannot reach; the planner's order within each. Each is tried on the rig's own IK; the
    control is put back as it was."""
    control = hand.pose.bones[rig.found.ik_control]
    saved = [(name, tuple(getattr(control, name))) for name in POSE_CHANNELS]
    costs = []
    for c in candidates:
        try:
            stretch = _moved_control(hand, rig, c.wrist, context) if c.valid else math.inf
            costs.append(0.0 if stretch <= STRETCH_NOTED else stretch)
        except HandshapeError:
            costs.append(math.inf)
    for name, value in saved:
        setattr(control, name, value)
    context.view_layer.update()
    return [candidates[k] for k in sorted(range(len(candidates)), key=lambda k: (not candidates[k].valid, costs[k]))]


def _moved_control(hand, rig, wrist, context):
    """place_wrist without the keys."""
    name = rig.found.ik_control
    control = hand.pose.bones[name]
    wrist = np.asarray(wrist, float)
    to_armature = np.linalg.inv(np.array(hand.matrix_world))
    context.view_layer.update()
    for _ in range(PLACING_PASSES):
        reached = rig.wrist(hand)
        off, turn = frame_offset(reached, wrist)
        if off <= REACH_TOL and turn <= TURN_TOL:
            break
        move = wrist @ np.linalg.inv(reached)
        control.matrix = Matrix((to_armature @ move @ posed_world(hand, name)).tolist())
        context.view_layer.update()
    off, turn = frame_offset(rig.wrist(hand), wrist)
    if off > REACH_TOL or turn > TURN_TOL:
        raise HandshapeError(f"'{hand.name}': the hand does not follow its IK hand control '{name}' (it stays "
                             f"{off * 100:.1f} cm and {math.degrees(turn):.0f} degrees from the grasp's wrist): switch "
                             "the arm to IK (Rigify: IK-FK at 0 in the sidebar's Item tab) or keep the wrist")
    return _stretch(hand, rig.found.hand)


def _stretch(hand, bone_name):
    """How much longer than at rest the hand bone's parents (the arm) are posed, the most of them."""
    bone, worst = hand.pose.bones[bone_name].parent, 0.0
    for _ in range(ARM_LEVELS):
        if bone is None:
            break
        if bone.bone.length > 0:
            worst = max(worst, (bone.tail - bone.head).length / bone.bone.length - 1.0)
        bone = bone.parent
    return worst


def stretch_note(stretch):
    """What the user should know of a stretched arm, or None."""
    if stretch <= STRETCH_NOTED:
        return None
    return f"the arm stretches {stretch * 100:.0f}% beyond its length to reach (the rig's IK stretch)"
