"""A Handshape hand checked, and posed by joint angles: the part of the facade (`api`
exports every name here) that reads and sets the hand's own pose.

    hs.set_joint_angles(hand, {"index_mcp": 40, "index_pip": 60})
    hs.get_joint_angles(hand)["index_dip"]  # 40.0: DIP follows 2/3 PIP while coupled

A character's hand (Use Character Hand) is refused here with what does work on it.
"""
from __future__ import annotations

import math

import bpy

from .blender import pose, rig
from .characters import character_message
from .errors import HandshapeError, linked_message
from .solver import DOF_NAMES, load_model, rig_layout
from .solver.errors import ModelError
from .solver.model import HandModel


def check_hand(hand) -> None:
    """Raise HandshapeError unless `hand` is a complete Handshape armature."""
    if hand is None:
        raise HandshapeError("No hand: add one with Add Hand or set Scene > Handshape > Hand")
    if hand.type == "ARMATURE" and hand.handshape.character:
        raise HandshapeError(character_message(hand))
    if hand.type != "ARMATURE" or not hand.handshape.is_hand:
        raise HandshapeError(f"'{hand.name}' is not a Handshape hand: add one with Add Hand")
    side = hand.handshape.side
    wanted = [rig_layout.bone_name(s, side) for s in (rig_layout.ROOT,) + rig_layout.SEGMENTS]
    missing = [b for b in wanted if b not in hand.pose.bones]
    if missing:
        raise HandshapeError(f"Hand '{hand.name}' is missing bones {', '.join(missing[:4])}"
                             f"{' ...' if len(missing) > 4 else ''} (renamed or deleted): rename them back or "
                             "undo the edit, or add a new hand")


def check_local_hand(hand) -> None:
    """`check_hand`, and the hand must be local: its pose and results are written."""
    check_hand(hand)
    if hand.library is not None or hand.data.library is not None:
        raise HandshapeError(linked_message(f"Hand '{hand.name}'"))


def model_for(hand) -> HandModel:
    """The hand model a hand was built from, at its hand length and side."""
    check_hand(hand)
    hs = hand.handshape
    try:
        return load_model(hs.rig_file or None, hand_length=hs.hand_length, side=hs.side)
    except (ModelError, ValueError) as exc:
        raise HandshapeError(f"Hand '{hand.name}': {exc}") from None


def set_joint_angles(hand, angles: dict, update=True) -> None:
    """Set joint rotations (degrees) by DOF name; limits and couplings act in the evaluated pose."""
    check_local_hand(hand)
    unknown = sorted(set(angles) - set(DOF_NAMES))
    if unknown:
        raise HandshapeError(f"Unknown DOF {', '.join(unknown)}: use {', '.join(DOF_NAMES)}")
    bad = {k: v for k, v in angles.items() if not math.isfinite(float(v))}
    if bad:
        raise HandshapeError(f"Joint angles must be finite numbers, got {bad}")
    pose.set_angles(hand, angles)
    if update:
        bpy.context.view_layer.update()


def get_joint_angles(hand) -> dict:
    """Joint angles (degrees) of the evaluated pose: after limits and the DIP coupling."""
    check_hand(hand)
    return pose.angles(hand)


def reset_pose(hand) -> None:
    """All joints to zero and the wrist to the rest pose."""
    check_local_hand(hand)
    pose.reset(hand)
    bpy.context.view_layer.update()


def set_dip_coupling(hand, enabled: bool) -> None:
    check_local_hand(hand)
    hand[rig.DIP_PROPERTY] = bool(enabled)
    # Writing an ID property from Python does not tag the drivers that read it.
    hand.update_tag()
    bpy.context.view_layer.update()


def segments(hand) -> dict:
    """{bone name: (head, tail, radius)} of every skin segment, world space, evaluated pose."""
    check_hand(hand)
    return pose.segments(hand)


def set_wrist(hand, wrist, update=True):
    """Pose the root bone so that the hand frame sits at `wrist` (4x4, armature space)."""
    pose.set_wrist(hand, wrist)
    if update:
        bpy.context.view_layer.update()


def get_wrist(hand):
    """The hand frame's pose in armature space (4x4 nested lists) from the root bone."""
    return pose.wrist(hand)

