"""Calculate and the Wrap with the wrist MOVE on a character's own hand (SPEC 12): the planner
places the hand (the wrap's palm approaches the object), the rig's IK hand control takes it there
(Rigify hand_ik), keyed with the FK finger controls; the FK arm is left as it is. Checked on the
character: its DEF bones against the solver's capsules and the cylinder.
"""
import json
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from blender_helpers import full_state, state_diff
from handshape_addon import api, characters, cli
from handshape_addon.errors import HandshapeError
from handshape_addon.solver.kinematics import SEGMENTS
from handshape_addon.solver.wrap import placed_capsules

import test_character_wrap
from test_character_calculate import FK, assert_on_the_cylinder, cylinder_between_thumb_and_index, hand_matrix
from test_character_wrap import cylinder_gap, cylinder_in_palm, def_capsules, keyed, pose_channels

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
from character_sheet import bend_arm  # noqa: E402  (the contact sheet bends the arm as these tests do)

rig = test_character_wrap.rig  # the fixture: a Rigify generated rig

ARM_FK = ("upper_arm_fk", "forearm_fk", "hand_fk")
# The radius of a cylinder the Rigify hand takes with a moved wrist, 7 cm across: its pinch
# library squarely faces widths from 5.2 cm (test_character_matrix takes thinner ones).
WIDE = 0.035


def arm_stretch(rig, side):
    """How much longer than at rest the arm's deforming bones are, the most of them."""
    bones = [rig.pose.bones[f"DEF-{b}.{side[0]}"] for b in ("upper_arm", "forearm")]
    return max((b.tail - b.head).length / b.bone.length for b in bones) - 1


@pytest.mark.parametrize("grasp, side", [("PINCH", "RIGHT"), ("TRIPOD", "LEFT")])
def test_rigify_calculate_moves_the_hand_by_its_ik_control(rig, grasp, side):
    bend_arm(rig, side)
    # Out of reach of the digits from where the hand is: only a moved wrist grasps it.
    crig, target, centre, axis = cylinder_between_thumb_and_index(rig, side, away=0.12, radius=WIDE)
    s = side[0]
    control = f"hand_ik.{s}"
    assert crig.found.ik_control == control
    assert not api.calculate(rig, target, grasp=grasp).valid  # wrist KEEP, the default
    poses, keys_before = pose_channels(rig), keyed(rig)
    bpy.context.scene.frame_set(4)
    result = api.calculate(rig, target, grasp=grasp, wrist="MOVE")
    assert result.valid, result.reason
    # The hand frame is the best candidate's wrist, and the character's bones grasp the cylinder.
    np.testing.assert_allclose(crig.wrist(rig), result.best.wrist, atol=1e-4)
    assert_on_the_cylinder(rig, crig, rig.handshape.candidates[0], centre, axis, WIDE)
    # A bent arm reaches it without stretching (nor is said to).
    assert result.notes == [] and arm_stretch(rig, side) <= 0.01

    # What changed: the IK hand control (placed) and the FK finger controls (turned), keyed at
    # the current frame; the FK arm and every other bone are as they were.
    after = pose_channels(rig)
    changed = {name for name in after if after[name] != poses[name]}
    fingers = {f"{b}.{s}" for b in FK}
    assert control in changed and changed <= fingers | {control}, changed - fingers - {control}
    assert not {f"{b}.{s}" for b in ARM_FK} & changed
    new = {path for path, points in keyed(rig).items() if points != keys_before.get(path)}
    assert {path.split('"')[1] for path, _ in new} <= fingers | {control}
    assert (f'pose.bones["{control}"].location', 0) in new
    assert all(4.0 in [f for f, _ in keyed(rig)[path]] for path in new)

    # Show Candidate puts the hand at another candidate's wrist, and back.
    assert bpy.ops.handshape.show_candidate(index=1) == {"FINISHED"}
    np.testing.assert_allclose(crig.wrist(rig), np.array(rig.handshape.candidates[1].wrist).reshape(4, 4), atol=1e-4)
    assert bpy.ops.handshape.show_candidate(index=0) == {"FINISHED"}
    np.testing.assert_allclose(crig.wrist(rig), result.best.wrist, atol=1e-4)
    bpy.context.scene.frame_set(1)
    bpy.context.scene.frame_set(4)  # the keys hold the grasp at its frame
    assert_on_the_cylinder(rig, crig, rig.handshape.candidates[0], centre, axis, WIDE)


def test_the_command_line_keeps_a_characters_wrist_unless_told_to_move_it(rig, tmp_path):
    bend_arm(rig, "RIGHT")
    crig, target, _, _ = cylinder_between_thumb_and_index(rig, "RIGHT", away=0.12, radius=WIDE)
    kept = crig.wrist(rig)
    source = tmp_path / "character.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(source), copy=True)

    def batch(*wrist):
        out = tmp_path / f"out{'_'.join(wrist)}.json"
        cli.command(["grasp", "--input", str(source), "--type", "PINCH,WRAP", "--json", str(out), *wrist])
        return {line["grasp"]: line for line in map(json.loads, out.read_text().splitlines())}

    # Out of the digits' reach from where the hand is: the default (KEEP) says so.
    lines = batch()
    assert {line["wrist_mode"] for line in lines.values()} == {"KEEP"}, lines
    assert not lines["PINCH"]["valid"] and not lines["WRAP"]["valid"]
    assert "from the nearest fingertip" in lines["WRAP"]["reason"], lines["WRAP"]
    # --wrist MOVE places the hand through hand_ik.R: both grasp it, the bent arm unstretched.
    lines = batch("--wrist", "MOVE")
    for grasp, line in lines.items():
        assert line["valid"] and line["wrist_mode"] == "MOVE" and line["notes"] == [], (grasp, line)
        to_object = np.linalg.inv(np.array(target.matrix_world))
        moved = np.linalg.norm(np.array(line["wrist"])[:3, 3] - (to_object @ kept)[:3, 3])
        assert moved > 0.05, (grasp, moved)  # the hand went to the object: it was 12 cm out of reach


def test_a_wrist_beyond_the_arm_says_the_arm_stretches(rig):
    # The generated rig's arm is straight: a cylinder past the fingertips along it takes a longer arm.
    api.use_character(rig.name, "RIGHT")
    crig = characters.character_rig(rig)
    shoulder, hand = (np.array(rig.matrix_world @ rig.pose.bones[b].head) for b in ("DEF-upper_arm.R", "DEF-hand.R"))
    out = (hand - shoulder) / np.linalg.norm(hand - shoulder)
    target = api.add_object(shape="CYLINDER", dimensions=(0.06, 0.06, 0.16),
                            location=tuple(hand + (crig.model.hand_length + 0.1) * out))
    result = api.calculate(rig, target, grasp="PINCH", wrist="MOVE")
    assert result.valid, result.reason
    assert len(result.notes) == 1 and "the arm stretches" in result.notes[0], result.notes
    stretch = float(result.notes[0].split("stretches ")[1].split("%")[0]) / 100
    assert arm_stretch(rig, "RIGHT") == pytest.approx(stretch, abs=0.01)
    assert bpy.ops.handshape.calculate(grasp="PINCH", wrist="MOVE") == {"FINISHED"}


def test_an_arm_in_fk_refuses_the_move_and_changes_nothing(rig):
    crig, target, _, _ = cylinder_between_thumb_and_index(rig, "RIGHT", away=0.12, radius=WIDE)
    rig.pose.bones["upper_arm_parent.R"]["IK_FK"] = 1.0  # the arm follows its FK chain, not hand_ik
    rig.update_tag()  # an ID property set from Python tags nothing: its drivers would wait for the next change
    bpy.context.view_layer.update()
    before_hand, before = hand_matrix(rig, "RIGHT"), full_state()
    with pytest.raises(HandshapeError, match="the hand does not follow its IK hand control 'hand_ik.R'"):
        api.calculate(rig, target, grasp="PINCH", wrist="MOVE")
    assert not state_diff(before, full_state())
    np.testing.assert_allclose(hand_matrix(rig, "RIGHT"), before_hand, atol=1e-6)


def test_a_rig_without_an_ik_hand_control_keeps_its_wrist(rig):
    # The metarig has no IK controls: MOVE is refused with what it can do instead.
    meta = bpy.data.objects["metarig"]
    bpy.context.view_layer.objects.active = meta
    api.use_character(meta.name, "RIGHT")
    target = api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.16), location=(0.0, 0.0, 3.0))
    before = full_state()
    with pytest.raises(HandshapeError, match="has no IK hand control to move its wrist with"):
        api.calculate(meta, target, grasp="PINCH", wrist="MOVE")
    assert not state_diff(before, full_state())
    assert characters.is_character(meta)


def test_rigify_wrap_moves_the_hand_to_the_object_by_its_ik_control(rig):
    bend_arm(rig, "RIGHT")
    # 12 cm beyond the palm: out of the digits' reach from where the hand is.
    crig, target, centre, axis = cylinder_in_palm(rig, "RIGHT", clearance=0.12)
    control = "hand_ik.R"
    before = full_state()
    with pytest.raises(HandshapeError, match="no digit reaches the object from where the hand is"):
        api.wrap(rig, target)  # wrist KEEP, the default
    assert not state_diff(before, full_state())
    poses, keys_before, placed = pose_channels(rig), keyed(rig), crig.wrist(rig)
    arm_before = {b: poses[f"{b}.R"] for b in ARM_FK}
    result = api.wrap(rig, target, wrist="MOVE", frame_start=1, frame_end=60)
    # The palm faces the cylinder from the side the hand was on, the fingers pointing as they did.
    assert result.wrist[:3, 0] @ placed[:3, 0] > 0.9 and result.wrist[:3, 1] @ placed[:3, 1] > 0.9

    # The palm came to the cylinder and every digit closed onto it.
    for digit in ("index", "middle", "ring", "little"):
        assert f"{digit}_distal" in result.contacts, digit
    assert {"thumb_proximal", "thumb_distal"} & set(result.contacts)
    assert result.max_penetration <= 0.5e-3
    # The hand frame is the wrap's wrist, and the character's DEF bones are the solver's capsules.
    assert bpy.context.scene.frame_current == 60
    np.testing.assert_allclose(crig.wrist(rig), result.wrist, atol=1e-4)
    heads, tails, radii = placed_capsules(crig.model, result.angles, result.wrist)
    bones = def_capsules(rig, crig)
    for i, segment in enumerate(SEGMENTS):
        head, tail = bones[segment]
        assert np.linalg.norm(head - heads[i]) < 1e-3 and np.linalg.norm(tail - tails[i]) < 1e-3, segment
        assert cylinder_gap(head, tail, radii[i], centre, axis) >= -0.5e-3, segment
    assert result.notes == [] and arm_stretch(rig, "RIGHT") <= 0.01  # a bent arm reaches it as it is

    # Keys only on the IK hand control and the FK finger controls; the FK arm is as it was.
    after = pose_channels(rig)
    changed = {name for name in after if after[name] != poses[name]}
    fingers = {f"{b}.R" for b in FK}
    assert control in changed and changed <= fingers | {control}, changed - fingers - {control}
    assert {b: after[f"{b}.R"] for b in ARM_FK} == arm_before
    new = {path for path, points in keyed(rig).items() if points != keys_before.get(path)}
    assert {path.split('"')[1] for path, _ in new} == fingers | {control}
    # The approach is keyed: the hand starts back from the cylinder, palm first along its normal.
    bpy.context.scene.frame_set(1)
    np.testing.assert_allclose(crig.wrist(rig), result.start_wrist, atol=1e-4)
    travel = result.wrist[:3, 3] - result.start_wrist[:3, 3]
    assert np.linalg.norm(np.cross(travel, result.wrist[:3, 1])) < 1e-6 and travel @ result.wrist[:3, 1] > 0.05
    # The Wrap button does it too, along a custom direction (world): the palm comes that way.
    bpy.context.scene.frame_set(60)
    tilt = np.radians(20)
    way = np.cos(tilt) * placed[:3, 1] + np.sin(tilt) * np.cross(axis, placed[:3, 1])
    assert bpy.ops.handshape.wrap(wrist="MOVE", approach="CUSTOM", direction=tuple(way), frame_start=1,
                                  frame_end=60) == {"FINISHED"}
    np.testing.assert_allclose(crig.wrist(rig)[:3, 1], way / np.linalg.norm(way), atol=1e-4)
    assert "DEF-f_index.03.R" in rig.handshape.wrap_contacts


def test_a_rig_without_an_ik_hand_control_refuses_the_wrap_moving_its_wrist(rig):
    meta = bpy.data.objects["metarig"]
    bpy.context.view_layer.objects.active = meta
    _, target, _, _ = cylinder_in_palm(meta, "RIGHT", clearance=0.12)
    before = full_state()
    with pytest.raises(HandshapeError, match="has no IK hand control to move its wrist with: its Wrap keeps"):
        api.wrap(meta, target, wrist="MOVE")
    assert not state_diff(before, full_state())
