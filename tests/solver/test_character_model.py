"""A character hand's measurements from its rest pose (character_model), on the human-proportioned
armatures of character_armatures.py, whose joint axes are known by construction."""
import numpy as np
import pytest

import character_armatures as ca
from handshape_addon.solver.character import CharacterError, recognise
from handshape_addon.solver.character_model import measure

SIDES = ("RIGHT", "LEFT")
MIRROR = np.diag([-1.0, 1.0, 1.0])


def turn(v, axis, angle):
    """v turned about a unit axis by angle (radians), right-hand rule."""
    return v * np.cos(angle) + np.cross(axis, v) * np.sin(angle) + axis * (axis @ v) * (1 - np.cos(angle))


def world_axes(side):
    return ca.RIGHT_AXES if side == "RIGHT" else MIRROR @ ca.RIGHT_AXES


def true_flexion(side, digit, i):
    """The construction's flexion axis of bone i of a digit, in world space. A rotation axis
    is a pseudo-vector: the mirror image of the right hand's turns the other way round it."""
    axis = ca.hand_geometry()[digit][i][2]
    return ca.RIGHT_AXES @ axis if side == "RIGHT" else -(MIRROR @ ca.RIGHT_AXES @ axis)


def measured(table=ca.RIGIFY_METARIG, side="RIGHT", **kw):
    return measure(recognise(ca.armature(table, side, **kw), side))


@pytest.mark.parametrize("side", SIDES)
def test_wrist_frame_is_the_hand_frame(side):
    hand = measured(side=side)
    axes = world_axes(side)
    x, y = axes[:, 0], axes[:, 1]
    np.testing.assert_allclose(hand.wrist[:3, 0], x, atol=1e-9)
    np.testing.assert_allclose(hand.wrist[:3, 1], y, atol=1e-9)  # palm down, as built
    np.testing.assert_allclose(hand.wrist[:3, 2], np.cross(x, y), atol=1e-9)
    np.testing.assert_allclose(hand.wrist[:3, 3], ca.to_world(side, np.zeros(3)), atol=1e-12)
    assert np.isclose(np.linalg.det(hand.wrist[:3, :3]), 1.0)
    # The thumb is on +z of a right hand's frame and on -z of a left one's (SPEC 1).
    thumb = hand.to_hand(hand.joints["thumb_distal"].head)
    assert thumb[2] * (1 if side == "RIGHT" else -1) > 0.02


def test_segment_lengths_and_hand_length():
    hand = measured(ca.MAKEHUMAN)
    for digit, (_, _, lengths, _) in ca.FINGERS.items():
        for segment, mm in zip(("metacarpal", "proximal", "middle", "distal"), lengths):
            assert hand.joints[f"{digit}_{segment}"].length == pytest.approx(mm / 1000, abs=1e-9)
    for segment, mm in zip(("metacarpal", "proximal", "distal"), ca.THUMB_LENGTHS):
        assert hand.joints[f"thumb_{segment}"].length == pytest.approx(mm / 1000, abs=1e-9)
    middle = np.array(ca.FINGERS["middle"][0]) / 1000 + np.array([ca.FINGERS["middle"][2][0] / 1000, 0, 0])
    assert hand.hand_length == pytest.approx(np.linalg.norm(middle) + sum(ca.FINGERS["middle"][2][1:]) / 1000)


def test_lengths_run_from_joint_to_joint_whatever_the_bones_tails():
    bones = ca.armature(ca.MIXAMO, "RIGHT")
    # An FBX import without automatic bone orientation: tails anywhere, heads on the joints.
    bones = [type(b)(b.name, b.parent, b.head, b.head + 0.3 * (b.tail - b.head), b.matrix) for b in bones]
    hand = measure(recognise(bones, "RIGHT"))
    assert hand.joints["index_proximal"].length == pytest.approx(0.0398, abs=1e-9)


@pytest.mark.parametrize("side", SIDES)
def test_bones_rolled_as_rigify_rolls_them_flex_about_their_x_axis(side):
    """Rigify rolls each finger bone's X onto its curl's axis (both hands: Blender's mirror)."""
    hand = measured(side=side)
    for digit in ("thumb", "index", "little"):
        for i, segment in enumerate([s for s in hand.joints if s.startswith(digit)]):
            joint = hand.joints[segment]
            np.testing.assert_allclose(joint.flexion, true_flexion(side, digit, i), atol=1e-9)
            np.testing.assert_allclose(joint.flexion_local, (1, 0, 0), atol=1e-9)
            assert joint.flexion_from == "curl"


@pytest.mark.parametrize("side", SIDES)
def test_the_curl_gives_the_axis_whatever_the_rolls(side):
    rolls = {"index": 60.0, "ring": -35.0, "middle": 0.0}
    hand = measured(ca.UNREAL, side, rolls=rolls)
    for digit, roll in rolls.items():
        for i, segment in enumerate(("proximal", "middle", "distal"), 1):
            joint = hand.joints[f"{digit}_{segment}"]
            assert joint.flexion_from == "curl"
            np.testing.assert_allclose(joint.flexion, true_flexion(side, digit, i), atol=1e-9)
            # in the rolled bone's axes: X turned by the roll about Y
            assert abs(joint.flexion_local[1]) < 1e-9
            assert joint.flexion_local[0] == pytest.approx(np.cos(np.radians(roll)))


def angle(a, b):
    return np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0)))


def test_a_straight_finger_takes_its_roll_or_the_palm():
    hand = measured(ca.VRM1, "RIGHT", straight=True, rolls={"middle": 90.0, "ring": 30.0, "little": 15.0})
    joints = hand.joints
    assert joints["index_middle"].flexion_from == "roll"
    np.testing.assert_allclose(joints["index_middle"].flexion_local, (1, 0, 0), atol=1e-9)
    assert joints["middle_middle"].flexion_from == "roll"
    np.testing.assert_allclose(joints["middle_middle"].flexion_local, (0, 0, 1), atol=1e-9)  # Z, by the roll
    assert joints["ring_distal"].flexion_from == "palm"  # X 30 degrees off, Z 60: the roll says nothing
    for segment in ("index_middle", "middle_middle", "ring_distal"):
        np.testing.assert_allclose(joints[segment].flexion, true_flexion("RIGHT", segment.split("_")[0], 2),
                                   atol=1e-9)
    # 15 degrees off: still the rig's own axis, the one its animators turn
    assert joints["little_distal"].flexion_from == "roll"
    assert angle(joints["little_distal"].flexion, true_flexion("RIGHT", "little", 3)) == pytest.approx(15.0)
    assert joints["thumb_proximal"].flexion_from == "roll"


@pytest.mark.parametrize("table, side", [(ca.RIGIFY_METARIG, "RIGHT"), (ca.VROID, "LEFT"), (ca.UNITY, "RIGHT"),
                                         (ca.MIXAMO, "LEFT")])
def test_flexion_bends_toward_the_palm_and_abduction_toward_the_little_finger(table, side):
    hand = measured(table, side, rolls={"middle": 70.0})
    palmar = hand.wrist[:3, 1]
    ulnar = -hand.wrist[:3, 2] * (1 if side == "RIGHT" else -1)
    for segment, joint in hand.joints.items():
        bent = turn(joint.direction, joint.flexion, 0.2)
        toward = palmar + ulnar if segment.startswith("thumb") else palmar  # the thumb's pad across the palm
        assert (bent - joint.direction) @ toward > 0.01, segment
        if segment.endswith("_proximal") and not segment.startswith("thumb"):
            spread = turn(joint.direction, joint.abduction, 0.2)
            assert (spread - joint.direction) @ ulnar > 0.01, segment
            assert abs(joint.abduction @ joint.flexion) < 1e-9 and abs(joint.abduction @ joint.direction) < 0.2
        else:
            assert joint.abduction is None


def test_generated_rig_measures_def_bones_and_names_the_controls():
    hand = measure(recognise(ca.rigify_generated("RIGHT"), "RIGHT"))
    joint = hand.joints["ring_middle"]
    assert (joint.bone, joint.control) == ("DEF-f_ring.02.R", "f_ring.02.R")
    assert hand.joints["ring_metacarpal"].control is None


def test_four_fingers_and_thumb_with_index_only():
    four = measured(ca.MIXAMO, digits=("thumb", "index", "middle", "ring"))
    np.testing.assert_allclose(four.wrist[:3, :3], ca.RIGHT_AXES, atol=1e-9)
    assert not any(s.startswith("little") for s in four.joints)
    two = measured(ca.MIXAMO, digits=("thumb", "index"))
    # With one knuckle the thumb's base gives the thumb side; it sits palmar of the knuckles,
    # so that palm leans toward the thumb, here by 30 degrees.
    assert angle(two.wrist[:3, 1], ca.RIGHT_AXES[:, 1]) < 35
    assert two.hand_length == pytest.approx(
        np.linalg.norm(two.to_hand(two.joints["index_proximal"].head)) + (39.8 + 22.4 + 15.8) / 1000)


def test_knuckles_on_the_wrist_are_refused():
    bones = ca.armature(ca.MIXAMO, "RIGHT")
    knuckle = next(b for b in bones if b.name.endswith("RightHandMiddle1")).head
    bones = [type(b)(b.name, b.parent, knuckle, knuckle + b.tail - b.head, b.matrix) if b.name.endswith("RightHand")
             else b for b in bones]
    with pytest.raises(CharacterError, match="the palm has no shape to measure"):
        measure(recognise(bones, "RIGHT"))
