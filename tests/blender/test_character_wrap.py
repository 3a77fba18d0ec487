"""Wrap with a character's own hand (SPEC 12, wrist KEEP) on a Rigify generated rig: both hands
placed at a cylinder, the digits closed onto it, the keys on the FK finger controls only.

Each check measures the character, not the solver: the DEF bones' posed heads and tails
(what the character's mesh follows) against the solver's capsules and against the cylinder.
"""
import json
import math

import addon_utils
import bpy
import numpy as np
import pytest
from mathutils import Vector

from blender_helpers import full_state, state_diff
from handshape_addon import api, characters, cli
from handshape_addon.blender.keys import action_fcurves
from handshape_addon.errors import HandshapeError
from handshape_addon.solver.kinematics import SEGMENTS
from handshape_addon.solver.wrap import placed_capsules

SIDES = ("RIGHT", "LEFT")
RADIUS, HEIGHT = 0.02, 0.16


@pytest.fixture
def rig():
    addon_utils.enable("rigify", default_set=True)
    bpy.ops.object.armature_human_metarig_add()
    meta = bpy.context.object
    meta.location, meta.rotation_euler = (1.0, -2.0, 0.3), (0.0, 0.0, math.radians(70))
    bpy.context.view_layer.update()
    bpy.ops.pose.rigify_generate()
    yield bpy.data.objects["rig"]
    addon_utils.disable("rigify", default_set=True)


def cylinder_in_palm(rig, side, clearance=0.004):
    """A cylinder across the palm (its axis along the hand frame's z), `clearance` off the palm's skin."""
    api.use_character(rig.name, side)
    crig = characters.character_rig(rig)
    wrist = crig.wrist(rig)
    local = np.array([0.45 * crig.model.hand_length, crig.model.palm_half_thickness + RADIUS + clearance, 0.0])
    centre = wrist[:3, :3] @ local + wrist[:3, 3]
    turn = Vector((0.0, 0.0, 1.0)).rotation_difference(Vector(wrist[:3, 2])).to_euler()
    target = api.add_object(shape="CYLINDER", dimensions=(2 * RADIUS, 2 * RADIUS, HEIGHT), location=tuple(centre),
                            rotation=tuple(turn), name=f"Cylinder {side}")
    return crig, target, centre, wrist[:3, 2]


def cylinder_gap(head, tail, radius, centre, axis, samples=400, cylinder_radius=RADIUS):
    """The skin gap of a capsule to the side of a cylinder (its axis through `centre`)."""
    points = head + np.linspace(0, 1, samples)[:, None] * (tail - head)
    along = (points - centre) @ axis
    radial = np.linalg.norm(points - centre - np.outer(along, axis), axis=1)
    inside_length = np.abs(along) <= HEIGHT / 2
    assert inside_length.all()  # every bone wraps the side, not an end
    return float((radial - cylinder_radius).min() - radius)


def def_capsules(rig, crig):
    """{segment: (head, tail)} of the posed DEF bones, world."""
    bpy.context.view_layer.update()
    mw = rig.matrix_world
    return {s: (np.array(mw @ rig.pose.bones[b].head), np.array(mw @ rig.pose.bones[b].tail))
            for s, b in crig.found.measured.items()}


def _fcurves(rig):
    return action_fcurves(rig)


def keyed(rig):
    return {(fc.data_path, fc.array_index): [tuple(k.co) for k in fc.keyframe_points] for fc in _fcurves(rig)}


def pose_channels(rig):
    return {pb.name: (tuple(pb.location), tuple(pb.rotation_quaternion), tuple(pb.rotation_euler), tuple(pb.scale))
            for pb in rig.pose.bones}


def test_rigify_wrap_both_hands_keeps_the_wrist_and_keys_the_fk_controls(rig):
    # The animator's own keys: the IK hand, the torso, and a finger control outside the wrap's frames.
    rig.pose.bones["torso"].location = (0.0, 0.01, 0.0)
    rig.pose.bones["torso"].keyframe_insert("location", frame=1)
    rig.pose.bones["f_index.01.R"].keyframe_insert("rotation_quaternion", frame=100)
    theirs = keyed(rig)
    hand_before = {side: None for side in SIDES}
    for side in SIDES:
        s = "R" if side == "RIGHT" else "L"
        crig, target, centre, axis = cylinder_in_palm(rig, side)
        hand_before[side] = np.array(rig.matrix_world) @ np.array(rig.pose.bones[f"DEF-hand.{s}"].matrix)
        poses, keys_before = pose_channels(rig), keyed(rig)
        tips_before = {seg: tail for seg, (_, tail) in def_capsules(rig, crig).items() if seg.endswith("distal")}
        result = api.wrap(rig, target, frame_start=1, frame_end=60)
        controls = {c for c in crig.found.controls.values() if c}
        assert len(controls) == 15 and all(rig.pose.bones[c].rotation_mode == "QUATERNION" for c in controls)

        # Wrist KEEP: the hand has not moved, and every digit closed onto the cylinder.
        np.testing.assert_allclose(np.array(rig.matrix_world) @ np.array(rig.pose.bones[f"DEF-hand.{s}"].matrix),
                                   hand_before[side], atol=2e-5)  # float32 noise of a rig 2 m from the origin
        for digit in ("thumb", "index", "middle", "ring", "little"):
            assert any(d.startswith(digit) and why == "object" for d, _, why in result.stops), (side, digit)
            assert f"{digit}_distal" in result.contacts, (side, digit)

        # The character's DEF bones are where the solver's capsules are, and touch the cylinder.
        heads, tails, radii = placed_capsules(crig.model, result.angles, result.wrist)
        bones = def_capsules(rig, crig)
        for i, segment in enumerate(SEGMENTS):
            head, tail = bones[segment]
            assert np.linalg.norm(head - heads[i]) < 1e-3 and np.linalg.norm(tail - tails[i]) < 1e-3, segment
            gap = cylinder_gap(head, tail, radii[i], centre, axis)
            assert gap >= -0.5e-3, (segment, gap)
            if segment in result.contacts and not segment.endswith("metacarpal"):
                assert gap <= 1e-3, (segment, gap)
        assert result.max_penetration <= 0.5e-3

        # Only the FK controls' rotations changed and got keys; the animator's keys are kept.
        after = pose_channels(rig)
        changed = {name for name in after if after[name] != poses[name]}
        assert changed <= controls and len(changed) >= 10, changed - controls
        now = keyed(rig)
        new = {path for path, points in now.items() if points != keys_before.get(path)}
        assert {path.split('"')[1] for path, _ in new} == controls
        assert all(path.endswith(".rotation_quaternion") for path, _ in new)
        for path, points in keys_before.items():
            if path[0].split('"')[1] in controls:  # the wrap's own channels: their keys elsewhere stay
                assert all(p in now[path] for p in points if not 1 <= p[0] <= 60), path
            else:
                assert now[path] == points, path
        assert rig.handshape.wrap_target == target.name and f"DEF-f_index.03.{s}" in rig.handshape.wrap_contacts
        # The closing starts from the fingers' pose before the wrap, as near as the solver's joints
        # take it (they flex in planes square to the palm, Rigify's rolled fingers curl a little
        # out of them: 4 to 12 mm at the tips); the thumb's base rolls out of the palm's way.
        bpy.context.scene.frame_set(1)
        start = def_capsules(rig, crig)
        tips = {seg: tail for seg, (_, tail) in start.items() if seg.endswith("distal")}
        moved = {seg: float(np.linalg.norm(tips[seg] - tips_before[seg])) for seg in tips}
        assert all(moved[f"{f}_distal"] < 0.013 for f in ("index", "middle", "ring", "little")), moved
        # The first key is the closing's start, even on a control the animator keyed elsewhere
        # (f_index.01.R at frame 100: its F-curve, once edited, must not put its old value back).
        heads, tails, _ = placed_capsules(crig.model, result.start_angles, result.wrist)
        for i, segment in enumerate(SEGMENTS):
            assert np.linalg.norm(start[segment][1] - tails[i]) < 1e-3, (side, segment)
        bpy.context.scene.frame_set(60)
    assert keyed(rig)[('pose.bones["torso"].location', 1)] == theirs[('pose.bones["torso"].location', 1)]
    assert (100.0, 1.0) in keyed(rig)[('pose.bones["f_index.01.R"].rotation_quaternion', 0)]


def test_rigify_wrap_refuses_an_object_out_of_reach_and_the_operator_and_cli_wrap(rig, tmp_path):
    crig, target, centre, _ = cylinder_in_palm(rig, "RIGHT", clearance=0.25)
    before = full_state()
    with pytest.raises(HandshapeError, match=r"no digit reaches the object from where the hand is: it is "
                                             r"\d+\.\d cm from the nearest fingertip"):
        api.wrap(rig, target)
    assert not state_diff(before, full_state())
    with pytest.raises(HandshapeError, match="The custom approach direction is zero: give a direction"):
        api.wrap(rig, target, wrist="MOVE", approach="CUSTOM", direction=(0.0, 0.0, 0.0))
    # Best Hold chooses where the palm comes from: a character's wrist is kept by default, and
    # moved it is still refused (its wrap comes along the palm normal or a custom direction).
    with pytest.raises(HandshapeError, match="The Best Hold approach chooses where the palm comes from"):
        api.wrap(rig, target, approach="HOLD")
    with pytest.raises(HandshapeError, match="The Best Hold approach is for a Handshape hand"):
        api.wrap(rig, target, approach="HOLD", wrist="MOVE")
    assert not state_diff(before, full_state())
    # Back into the palm: the Wrap button (the operator) poses the character.
    wrist = crig.wrist(rig)
    target.location = tuple(centre - wrist[:3, 1] * (0.25 - 0.004))
    bpy.context.view_layer.update()
    assert bpy.context.scene.handshape.hand == rig and bpy.context.scene.handshape.target == target
    source = tmp_path / "character.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(source), copy=True)
    assert bpy.ops.handshape.wrap(frame_start=1, frame_end=60) == {"FINISHED"}
    assert "DEF-f_middle.03.R" in rig.handshape.wrap_contacts
    # The command line wraps the scene's character hand too, its record in the object's frame.
    assert cli.command(["grasp", "--input", str(source), "--type", "WRAP", "--json", str(tmp_path / "out.json"),
                        "--preview", str(tmp_path / "out.png")]) == 0
    record = json.loads((tmp_path / "out.json").read_text())
    assert record["valid"] and record["penetration"] <= 0.5e-3 and record["contact_ratio"] > 0.9
    touching = {c["segment"] for c in record["contacts"]}
    assert {f"{d}_distal" for d in ("thumb", "index", "middle", "ring", "little")} <= touching
    for contact in record["contacts"]:  # on the cylinder's side, in its own frame (axis along z)
        assert math.hypot(*contact["point"][:2]) == pytest.approx(RADIUS, abs=1e-4)
    assert (tmp_path / "out.png").stat().st_size > 10000


def turned_handshape_hand():
    """(hand, its model, its wrist in world space) of a Handshape hand moved and turned off the origin."""
    hand = api.add_hand(location=(0.1, -0.2, 0.3))
    hand.rotation_euler = (0.3, -0.2, 0.9)
    bpy.context.view_layer.update()
    return hand, api.model_for(hand), np.array(hand.matrix_world) @ np.array(api.get_wrist(hand))


def test_wrist_keep_on_a_handshape_hand_closes_the_digits_where_the_hand_is():
    hand, model, wrist = turned_handshape_hand()
    local = np.array([0.45 * model.hand_length, model.palm_half_thickness + RADIUS + 0.004, 0.0])
    turn = Vector((0.0, 0.0, 1.0)).rotation_difference(Vector(wrist[:3, 2])).to_euler()
    target = api.add_object(shape="CYLINDER", dimensions=(2 * RADIUS, 2 * RADIUS, HEIGHT),
                            location=tuple(wrist[:3, :3] @ local + wrist[:3, 3]), rotation=tuple(turn))
    before = api.get_wrist(hand)
    result = api.wrap(hand, target, wrist="KEEP")
    np.testing.assert_allclose(api.get_wrist(hand), before, atol=1e-6)  # keyed where it was, at every key
    np.testing.assert_allclose(result.wrist, np.array(before), atol=1e-6)
    for digit in ("index", "middle", "ring", "little"):
        assert f"{digit}_distal" in result.contacts, digit
    assert {"thumb_proximal", "thumb_distal"} & set(result.contacts)  # its pad or the phalanx below it
    assert result.max_penetration <= 0.5e-3
    target.location = tuple(np.array(target.location) + 0.3 * wrist[:3, 1])
    with pytest.raises(HandshapeError, match=r"Cannot wrap 'Cylinder': no digit reaches the object from where the "
                                             r"hand is: it is \d+\.\d cm from the nearest fingertip"):
        api.wrap(hand, target, wrist="KEEP")
    with pytest.raises(HandshapeError, match="Unknown wrist 'SIDEWAYS': use MOVE or KEEP"):
        api.wrap(hand, target, wrist="SIDEWAYS")


def test_mixamo_wrap_scaled_fbx_armature_in_its_own_rotation_modes():
    """An FBX-imported Mixamo armature (scaled 0.01, turned 90 degrees, no metacarpals): its own
    finger bones are keyed, the index and thumb in Euler modes, and land on the capsules."""
    from test_character import mixamo_armature

    rig = mixamo_armature()
    for name in ("mixamorig:RightHandIndex1", "mixamorig:RightHandIndex2", "mixamorig:RightHandThumb1"):
        rig.pose.bones[name].rotation_mode = "YZX"
    crig, target, centre, axis = cylinder_in_palm(rig, "RIGHT")
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="POSE")
    before = full_state()
    with pytest.raises(HandshapeError, match="Wrap"):
        api.wrap(rig, target)
    assert not state_diff(before, full_state())
    bpy.ops.object.mode_set(mode="OBJECT")
    poses = pose_channels(rig)
    result = api.wrap(rig, target)
    heads, tails, radii = placed_capsules(crig.model, result.angles, result.wrist)
    bones = def_capsules(rig, crig)
    for i, segment in enumerate(SEGMENTS):
        if segment in bones:
            head, tail = bones[segment]
            assert np.linalg.norm(head - heads[i]) < 1e-3 and np.linalg.norm(tail - tails[i]) < 1e-3, segment
            assert cylinder_gap(head, tail, radii[i], centre, axis) >= -0.5e-3, segment
    for digit in ("index", "middle", "ring", "little"):
        assert f"{digit}_distal" in result.contacts, digit
    controls = set(crig.found.controls.values())
    after = pose_channels(rig)
    assert {name for name in after if after[name] != poses[name]} <= controls
    paths = {path for path, _ in keyed(rig)}
    assert 'pose.bones["mixamorig:RightHandIndex1"].rotation_euler' in paths
    assert 'pose.bones["mixamorig:RightHandMiddle1"].rotation_quaternion' in paths
    assert {path.split('"')[1] for path in paths} == controls
