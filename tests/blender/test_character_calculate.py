"""Calculate with the wrist kept on a character's own hand (SPEC 12, wrist KEEP) on a Rigify
generated rig: the best pinch or tripod reachable from where the animator put the hand,
keyed on the FK finger controls only, the hand itself not moved.

As in test_character_wrap.py each check measures the character: the DEF bones' posed heads
and tails (what its mesh follows) against the solver's capsules and against the cylinder.
"""
import json
import math

import bpy
import numpy as np
import pytest

from blender_helpers import full_state, state_diff
from handshape_addon import api, characters, cli
from handshape_addon.blender.keys import action_fcurves
from handshape_addon.errors import HandshapeError
from handshape_addon.solver.geometry_ops import normalize
from handshape_addon.solver.kinematics import SEGMENTS, forward_kinematics
from handshape_addon.solver.precision_keep import preshape_angles
from handshape_addon.solver.wrap import placed_capsules
from mathutils import Matrix

import test_character_wrap
from test_character_wrap import (HEIGHT, RADIUS, cylinder_gap, def_capsules, keyed, pose_channels,
                                 turned_handshape_hand)

rig = test_character_wrap.rig  # the fixture: a Rigify generated rig, as the wrap's tests use

FK = ("thumb.01", "thumb.02", "thumb.03", "f_index.01", "f_index.02", "f_index.03", "f_middle.01", "f_middle.02",
      "f_middle.03", "f_ring.01", "f_ring.02", "f_ring.03", "f_pinky.01", "f_pinky.02", "f_pinky.03")


def cylinder_between_thumb_and_index(rig, side, away=0.0, radius=RADIUS):
    """A cylinder centred between the thumb and index tips of the relaxed preshape from where the
    hand is, its axis square to the line between them and to the palm normal; `away` moves it
    that far along the palm normal, out of reach."""
    return object_between_thumb_and_index(rig, side, away, "CYLINDER", (2 * radius, 2 * radius, HEIGHT))


def object_between_thumb_and_index(rig, side, away, shape, dimensions):
    """(character rig, object, its centre, its z axis) of an Add Object primitive placed as
    cylinder_between_thumb_and_index places its cylinder."""
    api.use_character(rig.name, side)
    crig = characters.character_rig(rig)
    wrist = crig.wrist(rig)
    pose = forward_kinematics(crig.model, preshape_angles(crig.model))
    thumb, index = (wrist[:3, :3] @ pose.fingertip(d) + wrist[:3, 3] for d in ("thumb", "index"))
    line = normalize(index - thumb)
    axis = normalize(np.cross(line, wrist[:3, 1]))
    centre = (thumb + index) / 2 + away * wrist[:3, 1]
    turn = Matrix(np.column_stack([line, np.cross(axis, line), axis]).tolist()).to_euler()
    target = api.add_object(shape=shape, dimensions=dimensions, location=tuple(centre), rotation=tuple(turn),
                            name=f"{shape.title()} {side}")
    return crig, target, centre, axis


def rotations(rig, bones):
    return rotations_of(pose_channels(rig), bones)


def rotations_of(channels, bones):
    return [v for b in sorted(bones) for v in channels[b][1]]


def hand_matrix(rig, side):
    return np.array(rig.matrix_world) @ np.array(rig.pose.bones[f"DEF-hand.{side[0]}"].matrix)


def assert_on_the_cylinder(rig, crig, cand, centre, axis, radius=RADIUS):
    """The DEF bones where the solver's capsules are, the contact bones' skins within 1 mm of the
    cylinder, and none of them in it."""
    heads, tails, radii = placed_capsules(crig.model, np.array(cand.angles), crig.wrist(rig))
    bones = def_capsules(rig, crig)
    for i, segment in enumerate(SEGMENTS):
        head, tail = bones[segment]
        assert np.linalg.norm(head - heads[i]) < 1e-3 and np.linalg.norm(tail - tails[i]) < 1e-3, segment
    names = {b: s for s, b in crig.found.measured.items()}
    assert cand.contacts
    for contact in cand.contacts:
        segment = names[contact.segment]  # stored by the character's bone name (DEF-...)
        i = SEGMENTS.index(segment)
        head, tail = bones[segment]
        assert abs(cylinder_gap(head, tail, radii[i], centre, axis, cylinder_radius=radius)) <= 1e-3, \
            (segment, contact.gap)
        # The stored point is on the cylinder's side, in world space.
        p = np.array(contact.point) - centre
        assert np.linalg.norm(p - (p @ axis) * axis) == pytest.approx(radius, abs=2e-4)


@pytest.mark.parametrize("grasp, side", [("PINCH", "RIGHT"), ("TRIPOD", "RIGHT"), ("PINCH", "LEFT")])
def test_rigify_calculate_keeps_the_wrist_and_keys_the_fk_controls(rig, grasp, side):
    rig.pose.bones["f_index.01.R"].keyframe_insert("rotation_quaternion", frame=100)  # the animator's own key
    crig, target, centre, axis = cylinder_between_thumb_and_index(rig, side)
    s = side[0]
    controls = {f"{b}.{s}" for b in FK}
    assert {c for c in crig.found.controls.values() if c} == controls
    before_hand, poses, keys_before = hand_matrix(rig, side), pose_channels(rig), keyed(rig)
    bpy.context.scene.frame_set(7)
    result = api.calculate(rig, target, grasp=grasp)
    assert result.valid, result.reason
    # Wrist KEEP: every candidate has the hand frame where it was; the hand bone has not moved.
    for cand in result.candidates:
        np.testing.assert_allclose(cand.wrist, crig.wrist(rig), atol=1e-9)
    np.testing.assert_allclose(hand_matrix(rig, side), before_hand, atol=2e-5)
    hs = rig.handshape
    assert len(hs.candidates) == len(result.candidates) and hs.active_candidate == 0
    assert hs.result_target == target.name and hs.candidates[0].valid
    assert_on_the_cylinder(rig, crig, hs.candidates[0], centre, axis)

    # Only the FK controls' rotations changed, keyed at the current frame; the animator's key stays.
    after = pose_channels(rig)
    changed = {name for name in after if after[name] != poses[name]}
    assert changed and changed <= controls, changed - controls
    now = keyed(rig)
    new = {path for path, points in now.items() if points != keys_before.get(path)}
    bones = {path.split('"')[1] for path, _ in new}
    assert bones <= controls and not any(b.startswith(("DEF-", "ORG-", "MCH-")) for b in bones)
    assert all(path.endswith(".rotation_quaternion") for path, _ in new)
    for path in new:  # a key at the current frame, and the animator's own key elsewhere only
        frames = [frame for frame, _ in now[path]]
        assert 7.0 in frames and set(frames) - {7.0} <= {frame for frame, _ in keys_before.get(path, [])}, path
    assert (100.0, 1.0) in now[('pose.bones["f_index.01.R"].rotation_quaternion', 0)]

    # Show Candidate steps through the stored candidates: another pose, on the cylinder too.
    assert len(hs.candidates) > 1
    first = pose_channels(rig)
    assert bpy.ops.handshape.show_candidate(index=1) == {"FINISHED"}
    assert hs.active_candidate == 1 and rotations(rig, controls) != pytest.approx(rotations_of(first, controls),
                                                                                   abs=1e-3)
    if hs.candidates[1].valid:
        assert_on_the_cylinder(rig, crig, hs.candidates[1], centre, axis)
    np.testing.assert_allclose(hand_matrix(rig, side), before_hand, atol=2e-5)
    assert bpy.ops.handshape.show_candidate(index=0) == {"FINISHED"}
    assert rotations(rig, controls) == pytest.approx(rotations_of(first, controls), abs=1e-5)
    bpy.context.scene.frame_set(1)  # the key holds the pose before it (the animator's at 100 after it)
    assert_on_the_cylinder(rig, crig, hs.candidates[0], centre, axis)


def test_rigify_calculate_out_of_reach_changes_nothing_and_says_how_far(rig, tmp_path):
    crig, target, centre, axis = cylinder_between_thumb_and_index(rig, "RIGHT", away=0.12)
    before = full_state()
    result = api.calculate(rig, target, grasp="PINCH")
    assert not result.valid
    assert "no digit reaches the object from where the hand is: it is" in result.reason, result.reason
    assert "cm from the nearest fingertip" in result.reason
    assert not state_diff(before, full_state())
    # The Calculate button says so, and leaves everything as it was too.
    assert bpy.ops.handshape.calculate(grasp="PINCH") == {"CANCELLED"}
    assert not state_diff(before, full_state())
    with pytest.raises(HandshapeError, match="Unknown approach 'SIDEWAYS': use PALM_NORMAL, CUSTOM or HOLD"):
        api.wrap(rig, target, wrist="MOVE", approach="SIDEWAYS")
    with pytest.raises(HandshapeError, match="Unknown wrist 'SIDEWAYS': use MOVE or KEEP"):
        api.calculate(rig, target, wrist="SIDEWAYS")
    with pytest.raises(HandshapeError, match="has no grasp to animate: click Calculate first"):
        api.animate(rig)  # nothing stored: the refused plan kept nothing
    assert not state_diff(before, full_state())
    # Moved back into reach, the operator with the Wrist option KEEP poses the character.
    target.location = tuple(centre - 0.12 * crig.wrist(rig)[:3, 1])
    bpy.context.view_layer.update()
    source = tmp_path / "character.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(source), copy=True)
    assert bpy.ops.handshape.calculate(grasp="PINCH", wrist="KEEP") == {"FINISHED"}
    assert rig.handshape.candidates[0].valid
    assert_on_the_cylinder(rig, crig, rig.handshape.candidates[0], centre - 0.12 * crig.wrist(rig)[:3, 1], axis)
    # The command line plans for the scene's character hand too, its record in the object's frame,
    # animates the closing onto the grasp and simulates it.
    assert cli.command(["grasp", "--input", str(source), "--type", "PINCH", "--physics", "--json",
                        str(tmp_path / "out.json"), "--output", str(tmp_path / "out.blend")]) == 0
    record = json.loads((tmp_path / "out.json").read_text())
    assert record["valid"], record
    assert {c["digit"] for c in record["contacts"]} == {"thumb", "index"}
    for contact in record["contacts"]:  # on the cylinder's side, in its own frame (axis along z)
        assert math.hypot(*contact["point"][:2]) == pytest.approx(RADIUS, abs=2e-4)
    assert len(record["hold_directions"]) == 6 and record["hold_pads"] >= 2
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "out.blend"))
    fcurves = action_fcurves(bpy.data.objects["rig"])
    assert {fc.data_path.split('"')[1] for fc in fcurves} == {f"{b}.R" for b in FK}
    assert {k.co.x for fc in fcurves for k in fc.keyframe_points} == {1.0, 27.0, 40.0}


def test_wrist_keep_on_a_handshape_hand_plans_the_digits_where_the_hand_is():
    hand, model, wrist = turned_handshape_hand()
    pose = forward_kinematics(model, preshape_angles(model))
    thumb, index = (wrist[:3, :3] @ pose.fingertip(d) + wrist[:3, 3] for d in ("thumb", "index"))
    line = normalize(index - thumb)
    axis = normalize(np.cross(line, wrist[:3, 1]))
    turn = Matrix(np.column_stack([line, np.cross(axis, line), axis]).tolist()).to_euler()
    target = api.add_object(shape="CYLINDER", dimensions=(2 * RADIUS, 2 * RADIUS, HEIGHT),
                            location=tuple((thumb + index) / 2), rotation=tuple(turn))
    before = api.get_wrist(hand)
    result = api.calculate(hand, target, grasp="PINCH", wrist="KEEP")
    assert result.valid, result.reason
    np.testing.assert_allclose(api.get_wrist(hand), before, atol=1e-6)
    for cand in result.candidates:
        np.testing.assert_array_equal(cand.wrist, np.array(before))  # armature space, as it was
    assert hand.handshape.candidates[0].valid


def test_a_characters_preview_frames_its_hand_not_its_body(rig, tmp_path):
    crig, target, _, _ = cylinder_between_thumb_and_index(rig, "RIGHT")
    # A mesh the armature deforms at the other hand, 1.3 m away, where a body's mesh would reach.
    left = rig.matrix_world @ rig.pose.bones["DEF-hand.L"].head
    bpy.ops.mesh.primitive_cube_add(size=0.1, location=left)
    bpy.context.object.modifiers.new("Armature", "ARMATURE").object = rig
    path = api.render_preview(rig, target, str(tmp_path / "preview.png"), views=("FRONT",))
    image = bpy.data.images.load(path)
    pixels = np.array(image.pixels[:]).reshape(image.size[1], image.size[0], 4)[..., :3]
    drawn = np.abs(pixels - pixels[0, 0]).max(axis=-1) > 0.02
    # Framed on the right hand and the cylinder (about 25 cm): the cylinder's side fills a good
    # part of the view; framed on both hands (1.5 m) it would be a few pixels.
    assert drawn.mean() > 0.03, drawn.mean()
