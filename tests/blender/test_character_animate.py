"""Animate and Test Grip on a character's own hand (SPEC 5, 11 and 12, wrist KEEP) on a Rigify
generated rig, after a Calculate: the digits' closing keyed on the FK finger controls only, the
hand and arm the animator's; the grasp simulated on the capsules of the character's hand, and
the Hold ranking that simulates its candidates.

As in test_character_wrap.py each check measures the character: the DEF bones' posed heads and
tails (what its mesh follows) against the solver's capsules.
"""
import re

import bpy
import numpy as np
import pytest

from blender_helpers import full_state, state_diff
from handshape_addon import api, characters, grip
from handshape_addon.errors import HandshapeError
from handshape_addon.solver.kinematics import SEGMENTS
from handshape_addon.solver.wrap import placed_capsules

import test_character_wrap
from test_character_calculate import FK, cylinder_between_thumb_and_index, hand_matrix
from test_character_wrap import def_capsules, keyed
from test_physics import add_users_rigid_body_world, rigid_body_state

rig = test_character_wrap.rig  # the fixture: a Rigify generated rig, as the wrap's tests use
CONTROLS = {f"{b}.R" for b in FK}


def assert_posed_as(rig, crig, angles, wrist, what):
    """The DEF bones within 0.1 mm of the solver's capsules at `angles` (the hand frame `wrist`)."""
    heads, tails, _ = placed_capsules(crig.model, np.asarray(angles), np.asarray(wrist).reshape(4, 4))
    bones = def_capsules(rig, crig)
    for i, segment in enumerate(SEGMENTS):
        head, tail = bones[segment]
        assert np.linalg.norm(head - heads[i]) < 1e-4 and np.linalg.norm(tail - tails[i]) < 1e-4, (what, segment)


def test_rigify_animate_closes_the_digits_onto_the_grasp_on_the_fk_controls(rig, capfd):
    # The animator's own keys: the torso, and a finger control after the range.
    rig.pose.bones["torso"].location = (0.0, 0.01, 0.0)
    rig.pose.bones["torso"].keyframe_insert("location", frame=5)
    rig.pose.bones["f_index.01.R"].keyframe_insert("rotation_quaternion", frame=100)
    crig, target, _, _ = cylinder_between_thumb_and_index(rig, "RIGHT")
    scene = bpy.context.scene
    scene.frame_set(7)
    assert api.calculate(rig, target, grasp="PINCH").valid
    hs = rig.handshape
    grasp, other = hs.candidates[0], hs.candidates[1]
    wrist = np.array(grasp.wrist).reshape(4, 4)
    # The animator's start: the digits posed at frame 1 as another candidate (a pose the
    # solver's joints take exactly), the grasp still the first.
    scene.frame_set(1)
    api.apply_candidate(rig, 1)
    hs.active_candidate = 0
    hands = {f: None for f in (1, 27, 40)}
    for frame in hands:
        scene.frame_set(frame)
        hands[frame] = hand_matrix(rig, "RIGHT")
    theirs = keyed(rig)

    worst = api.animate(rig, 1, 40)
    assert 0.0 <= worst <= 2e-3 and scene.frame_current == 40
    # The keys: the FK controls' rotations on the closing's three frames (Calculate's key at 7
    # and the start's at 1 replaced), the animator's keys elsewhere, and on other bones, kept.
    now = keyed(rig)
    new = {path for path, points in now.items() if points != theirs.get(path)}
    bones = {path.split('"')[1] for path, _ in new}
    assert bones == CONTROLS and not any(b.startswith(("DEF-", "ORG-", "MCH-")) for b in bones)
    assert all(path.endswith(".rotation_quaternion") for path, _ in new)
    for path in new:
        assert {f for f, _ in now[path] if 1 <= f <= 40} == {1.0, 27.0, 40.0}, path
    for path, points in theirs.items():
        if path[0].split('"')[1] not in CONTROLS:
            assert now[path] == points, path
    assert (100.0, 1.0) in now[('pose.bones["f_index.01.R"].rotation_quaternion', 0)]
    assert now[('pose.bones["torso"].location', 1)] == theirs[('pose.bones["torso"].location', 1)]

    # The pose: the animator's at the start, the peak aperture at two thirds, the grasp at the
    # end; the hand itself where the animator put it at every frame.
    for frame, angles, what in ((1, other.angles, "start"), (27, grasp.open_angles, "open"),
                                (40, grasp.angles, "grasp")):
        scene.frame_set(frame)
        assert_posed_as(rig, crig, angles, wrist, what)
        np.testing.assert_allclose(hand_matrix(rig, "RIGHT"), hands[frame], atol=2e-5)

    # Digits already posed as the grasp at the start (Show Candidate keyed it there): the
    # closing starts from the grasp's open preshape; the button replaces only its own keys.
    scene.frame_set(1)
    assert bpy.ops.handshape.show_candidate(index=0) == {"FINISHED"}
    capfd.readouterr()
    assert bpy.ops.handshape.animate(frame_start=1, frame_end=40) == {"FINISHED"}
    assert "Info: Keyed the closing of the digits of 'rig' on frames 1-40 (deepest skin penetration along the way " \
        in capfd.readouterr().out
    assert keyed(rig).keys() == now.keys()
    for path in new:
        assert {f for f, _ in keyed(rig)[path] if 1 <= f <= 40} == {1.0, 27.0, 40.0}, path
    scene.frame_set(1)
    assert_posed_as(rig, crig, grasp.open_angles, wrist, "open start")
    scene.frame_set(40)
    assert_posed_as(rig, crig, grasp.angles, wrist, "grasp again")

    # Refusals change nothing: a range too short for the closing, a hand carried away from
    # where the grasp was calculated.
    before = full_state()
    with pytest.raises(HandshapeError, match="frame range 1-2 is too short for the 3 keys of a closing"):
        api.animate(rig, 1, 2)
    assert not state_diff(before, full_state())
    rig.location.x += 0.02
    before = full_state()
    with pytest.raises(HandshapeError, match=r"At frame 40 the hand of 'rig' is 2\.0 cm and 0 degrees from where "
                                             r"its grasp was calculated: end the range at the frame you calculated "
                                             r"at, or Calculate again at frame 40"):
        api.animate(rig, 1, 40)
    assert not state_diff(before, full_state())


def test_rigify_test_grip_simulates_the_characters_capsules_and_leaves_the_scene_as_it_was(rig, capfd):
    crig, target, _, _ = cylinder_between_thumb_and_index(rig, "RIGHT")
    assert api.calculate(rig, target, grasp="TRIPOD").valid
    # The skin proxies are the capsules of the character's hand model on its DEF bones, with
    # its skin radii (from the segment lengths here: the generated rig deforms no mesh).
    posed = characters.grip_pose(rig, target, bpy.context)
    bones = def_capsules(rig, crig)
    for (head, tail, radius), segment in zip(posed.segments, SEGMENTS):
        if segment in bones:
            np.testing.assert_allclose(head, bones[segment][0], atol=1e-4)
            np.testing.assert_allclose(tail, bones[segment][1], atol=1e-4)
        if segment in crig.radii:
            assert radius == pytest.approx(crig.radii[segment]), segment
    add_users_rigid_body_world()
    before, bodies = full_state(), rigid_body_state()
    result = api.test_grip(rig, target, friction=0.5)
    assert len(result.directions) == 6 and result.pads >= 3
    stored = rig.handshape.candidates[0].hold  # posed as the candidate: kept with it
    assert stored.tested and stored.held == result.held_count
    assert list(stored.shift) == pytest.approx([d[0] for d in result.directions], abs=1e-6)
    assert rigid_body_state() == bodies
    after = full_state()
    holds = [[c.pop("hold") for c in state["objects"][rig.name]["handshape"]["candidates"]]
             for state in (before, after)]
    assert not state_diff(before, after)  # all else as it was, the user's rigid body world too
    assert not holds[0][0]["tested"] and holds[1][0]["tested"] and holds[1][1:] == holds[0][1:]
    capfd.readouterr()
    assert bpy.ops.handshape.test_grip() == {"FINISHED"}
    assert re.search(r"'Cylinder RIGHT' (holds in all six|slips in \d of six) directions at friction 0\.5",
                     capfd.readouterr().out)
    # The Hold ranking simulates the character's best candidates the same way.
    assert api.calculate(rig, target, grasp="TRIPOD", ranking="HOLD").valid
    tested = [c for c in rig.handshape.candidates if c.hold.tested]
    assert 1 <= len(tested) <= grip.HOLD_SIMULATED and rig.handshape.candidates[0].hold.tested
    assert [c.hold.held for c in tested] == sorted((c.hold.held for c in tested), reverse=True)
