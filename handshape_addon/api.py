"""The bpy-facing API: what the operators, the command line and scripts call.

    import handshape_addon.api as hs          # or bl_ext.<repo>.handshape.handshape_addon.api
    hand = hs.add_hand(hand_length=0.19, side="RIGHT")
    hs.set_joint_angles(hand, {"index_mcp": 40, "index_pip": 60, "thumb_tr": 45})
    hs.get_joint_angles(hand)["index_dip"]  # 40.0: DIP follows 2/3 PIP while coupled
    hs.segments(hand)["index_distal.R"]     # (head, tail, radius) in world space

Angles are degrees here, as in the UI; DOF names are those of `solver.DOF_NAMES`.
"""
from __future__ import annotations

import math

import bpy

from . import rig
from .solver import DOF_NAMES, SIDES, ModelError, load_model, rig_layout
from .solver.model import HandModel


class HandshapeError(Exception):
    """A refusal with a message for the user: what is wrong and how to fix it."""


def _context(context):
    return context if context is not None else bpy.context


def add_hand(context=None, hand_length=0.19, side="RIGHT", location=(0.0, 0.0, 0.0), rig_file="",
             name=None) -> bpy.types.Object:
    """Build a hand armature with skins in the active collection and make it the scene's hand."""
    context = _context(context)
    if context.scene is None or context.view_layer is None:
        raise HandshapeError("Add Hand needs a scene: open or create one first")
    if context.mode != "OBJECT":
        raise HandshapeError(f"Add Hand works in Object Mode, not {context.mode.replace('_', ' ').title()}: "
                             "press Tab to leave it first")
    if side not in SIDES:
        raise HandshapeError(f"Unknown side {side!r}: use RIGHT or LEFT")
    if len(location) != 3 or not all(math.isfinite(v) for v in location):
        raise HandshapeError(f"Location {tuple(location)} must be three finite numbers")
    try:
        model = load_model(rig_file or None, hand_length=hand_length, side=side)
    except ModelError as exc:
        raise HandshapeError(f"Hand model file is unusable: {exc}") from None
    except ValueError as exc:
        raise HandshapeError(f"Cannot add a hand: {exc}") from None
    name = name or ("Hand" + rig_layout.suffix(side))
    hand = rig.build_hand(context, model, name, tuple(location))
    context.scene.handshape.hand = hand
    return hand


def check_hand(hand) -> None:
    """Raise HandshapeError unless `hand` is a complete Handshape armature."""
    if hand is None:
        raise HandshapeError("No hand: add one with Add Hand or set Scene > Handshape > Hand")
    if hand.type != "ARMATURE" or not hand.handshape.is_hand:
        raise HandshapeError(f"'{hand.name}' is not a Handshape hand: add one with Add Hand")
    side = hand.handshape.side
    wanted = [rig_layout.bone_name(s, side) for s in (rig_layout.ROOT,) + rig_layout.SEGMENTS]
    missing = [b for b in wanted if b not in hand.pose.bones]
    if missing:
        raise HandshapeError(f"Hand '{hand.name}' is missing bones {', '.join(missing[:4])}"
                             f"{' ...' if len(missing) > 4 else ''}: add a new hand")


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
    check_hand(hand)
    unknown = sorted(set(angles) - set(DOF_NAMES))
    if unknown:
        raise HandshapeError(f"Unknown DOF {', '.join(unknown)}: use {', '.join(DOF_NAMES)}")
    bad = {k: v for k, v in angles.items() if not math.isfinite(float(v))}
    if bad:
        raise HandshapeError(f"Joint angles must be finite numbers, got {bad}")
    side = hand.handshape.side
    for dof, value in angles.items():
        bone, channel, sign = rig_layout.dof_channel(dof, side)
        hand.pose.bones[bone].rotation_euler[channel] = sign * math.radians(float(value))
    if update:
        bpy.context.view_layer.update()


def _local_matrices(hand):
    return {pb.name: hand.convert_space(pose_bone=pb, matrix=pb.matrix, from_space="POSE", to_space="LOCAL")
            for pb in hand.pose.bones}


def get_joint_angles(hand) -> dict:
    """Joint angles (degrees) of the evaluated pose: after limits and the DIP coupling."""
    check_hand(hand)
    bpy.context.view_layer.update()
    local = _local_matrices(hand)
    side = hand.handshape.side
    out = {}
    for dof in DOF_NAMES:
        bone, channel, sign = rig_layout.dof_channel(dof, side)
        euler = local[bone].to_euler(hand.pose.bones[bone].rotation_mode)
        out[dof] = math.degrees(sign * euler[channel])
    return out


def reset_pose(hand) -> None:
    """All joints to zero and the wrist to the rest pose."""
    check_hand(hand)
    for pb in hand.pose.bones:
        pb.rotation_euler = (0.0, 0.0, 0.0)
        pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
        pb.location = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()


def set_dip_coupling(hand, enabled: bool) -> None:
    check_hand(hand)
    hand[rig.DIP_PROPERTY] = bool(enabled)
    # Writing an ID property from Python does not tag the drivers that read it.
    hand.update_tag()
    bpy.context.view_layer.update()


def segments(hand) -> dict:
    """{bone name: (head, tail, radius)} of every skin segment, world space, evaluated pose."""
    check_hand(hand)
    bpy.context.view_layer.update()
    mw = hand.matrix_world
    out = {}
    for pb in hand.pose.bones:
        radius = pb.bone.get("radius")
        if radius is not None:
            out[pb.name] = (mw @ pb.head, mw @ pb.tail, float(radius))
    return out
