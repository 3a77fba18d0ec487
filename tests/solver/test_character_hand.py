"""The solver's hand model on a character's joints and the retargeting back onto its bones
(character_hand), and the wrap with the wrist kept (wrap_keep), on the human-proportioned
armatures of character_armatures.py (not built from Handshape's tables)."""
from dataclasses import replace

import numpy as np
import pytest

import character_armatures as ca
from handshape_addon.solver import precision
from handshape_addon.solver.character import CharacterError, recognise
from handshape_addon.solver.character_hand import bone_rotations, character_model, current_angles, posed_wrist
from handshape_addon.solver.character_model import measure
from handshape_addon.solver.character_skin import scaled_radii
from handshape_addon.solver.errors import PlanningError, WrapError
from handshape_addon.solver.kinematics import SEGMENTS, capsules, segment_length, segment_radius
from handshape_addon.solver.model import DOF_NAMES, FINGERS
from handshape_addon.solver.surface import Cylinder
from handshape_addon.solver.wrap_keep import wrap_kept

SIDES = ("RIGHT", "LEFT")
MOVING = [s for s in SEGMENTS if not (s.endswith("metacarpal") and not s.startswith("thumb"))]


def character(table=ca.RIGIFY_METARIG, side="RIGHT", **kw):
    found = recognise(ca.armature(table, side, **kw), side)
    measurement = measure(found)
    return found, measurement, character_model(measurement, scaled_radii(measurement))


def world_capsules(model, measurement, q, wrist=None):
    heads, tails, radii = capsules(model, q)
    wrist = measurement.wrist if wrist is None else wrist
    return heads @ wrist[:3, :3].T + wrist[:3, 3], tails @ wrist[:3, :3].T + wrist[:3, 3], radii


@pytest.mark.parametrize("side", SIDES)
@pytest.mark.parametrize("table", [ca.RIGIFY_METARIG, ca.MIXAMO], ids=["rigify", "mixamo"])
def test_the_model_sits_on_the_characters_joints(side, table):
    found, measurement, model = character(table, side)
    heads, tails, radii = world_capsules(model, measurement, np.zeros(len(DOF_NAMES)))
    joints = measurement.joints
    for i, segment in enumerate(SEGMENTS):
        if segment == "thumb_metacarpal" or segment in [f"{f}_proximal" for f in FINGERS]:
            np.testing.assert_allclose(heads[i], joints[segment].head, atol=1e-12)  # the MCP and CMC joints
        if segment in joints:
            assert segment_length(model, segment) == pytest.approx(joints[segment].length, abs=1e-12)
            assert segment_radius(model, segment) == pytest.approx(scaled_radii(measurement)[segment])
    assert model.hand_length == measurement.hand_length and model.side == side
    if table is ca.RIGIFY_METARIG:  # the palm's capsules run from the metacarpal bones' heads
        for f in FINGERS:
            np.testing.assert_allclose(heads[SEGMENTS.index(f"{f}_metacarpal")], joints[f"{f}_metacarpal"].head,
                                       atol=1e-12)


def turn(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


@pytest.mark.parametrize("side", SIDES)
def test_retargeted_bones_put_every_joint_where_the_solver_does(side):
    """Rolled bones (30 to 70 degrees off the flexion axis) and a moved hand: each bone, turned
    by its rotation from rest and hung from its parent's tail, lies on the solver's capsule,
    and flexes about the axis the measurement found in it."""
    found, measurement, model = character(side=side, rolls={"index": 30.0, "thumb": -50.0, "little": 70.0})
    moved = np.eye(4)
    moved[:3, :3], moved[:3, 3] = turn((0.3, -1.0, 0.4), 1.1), (0.2, -0.1, 0.5)
    hand_rest = np.eye(4)
    hand_rest[:3, :3], hand_rest[:3, 3] = found.rest[found.hand].matrix, found.rest[found.hand].head
    wrist = posed_wrist(measurement, hand_rest, moved @ hand_rest)
    np.testing.assert_allclose(wrist, moved @ measurement.wrist, atol=1e-12)
    rng = np.random.default_rng(5)
    for q in rng.uniform(model.limits[:, 0], model.limits[:, 1], size=(5, len(DOF_NAMES))):
        rest = {s: found.rest[found.measured[s]].matrix for s in MOVING}
        turns = bone_rotations(model, measurement, q, wrist, rest)
        heads, tails, _ = world_capsules(model, measurement, q, wrist)
        for digit in ("thumb",) + FINGERS:
            chain = [s for s in MOVING if s.startswith(digit)]
            head = moved[:3, :3] @ measurement.joints[chain[0]].head + moved[:3, 3]
            for segment in chain:
                joint, i = measurement.joints[segment], SEGMENTS.index(segment)
                np.testing.assert_allclose(head, heads[i], atol=1e-9)
                relative = turns[segment] @ rest[segment].T
                np.testing.assert_allclose(relative @ relative.T, np.eye(3), atol=1e-12)
                head = head + relative @ (joint.length * joint.direction)
                np.testing.assert_allclose(head, tails[i], atol=1e-9)
                # The bone's own flexion axis, carried by its turn, is the solver joint's z.
                flexion = turns[segment] @ joint.flexion_local
                z = (tails[i] - heads[i]) / np.linalg.norm(tails[i] - heads[i])
                assert abs(flexion @ z) < 1e-9


def palm_cylinder(model, wrist, offset, radius=0.02):
    """A cylinder across the palm (along H's z), `offset` off the palm's skin."""
    centre = wrist[:3, :3] @ np.array([0.45 * model.hand_length, model.palm_half_thickness + radius + offset, 0.0])
    axis = wrist[:3, 2]
    x = np.cross(axis, wrist[:3, 0])
    rotation = np.column_stack([x / np.linalg.norm(x), np.cross(axis, x / np.linalg.norm(x)), axis])
    return Cylinder(centre + wrist[:3, 3], rotation, radius, 0.16)


@pytest.mark.parametrize("side", SIDES)
def test_wrap_with_the_wrist_kept_closes_every_digit_onto_the_object(side):
    _, measurement, model = character(side=side)
    wrist = measurement.wrist
    result = wrap_kept(model, palm_cylinder(model, wrist, 0.004), wrist=wrist)
    np.testing.assert_array_equal(result.wrist, wrist)
    np.testing.assert_array_equal(result.start_wrist, wrist)
    for digit in ("thumb",) + FINGERS:
        assert f"{digit}_distal" in result.contacts, digit
    assert result.max_penetration <= 0.5e-3
    assert model.within_limits(result.angles)


def test_wrap_with_the_wrist_kept_says_how_far_the_object_is():
    _, measurement, model = character()
    wrist = measurement.wrist
    with pytest.raises(WrapError, match=r"no digit reaches the object from where the hand is: it is (\d+\.\d) cm "
                                        r"from the nearest fingertip; move the hand closer") as caught:
        wrap_kept(model, palm_cylinder(model, wrist, 0.30), wrist=wrist)
    # The open fingertips lie about in the palm's plane: the skin gap is near the offset.
    assert 20.0 < float(caught.value.args[0].split("it is ")[1].split(" cm")[0]) < 31.0
    with pytest.raises(WrapError, match=r"the open hand is already \d+\.\d mm inside the object"):
        wrap_kept(model, palm_cylinder(model, wrist, -0.01), wrist=wrist)


FOUR = ("thumb", "index", "middle", "ring")


@pytest.mark.parametrize("table", [ca.RIGIFY_METARIG, ca.MIXAMO], ids=["rigify", "mixamo"])
def test_a_four_finger_hand_folds_its_absent_finger_into_its_palm(table):
    found, measurement, model = character(table, digits=FOUR)
    assert model.absent == {"little"}
    assert not any("little" in c[:2] for c in model.mcp_difference)
    five = character(table)[2]
    heads, tails, radii = capsules(model, np.zeros(len(DOF_NAMES)))
    for segment in ("little_proximal", "little_middle", "little_distal"):
        k = SEGMENTS.index(segment)
        # A point inside the ring finger's palm skin, whatever the joints do.
        ring_base, ring_mcp = model.fingers["ring"].metacarpal_base, model.fingers["ring"].mcp
        assert np.linalg.norm(heads[k] - (ring_base + ring_mcp) / 2) < 1e-4 and radii[k] < 1e-4
    # The digits it has are the five-digit hand's.
    for finger in FOUR[1:]:
        np.testing.assert_allclose(model.fingers[finger].mcp, five.fingers[finger].mcp)


def test_a_hand_without_a_thumb_is_refused_for_grasps():
    found = recognise(ca.armature(ca.RIGIFY_METARIG, "RIGHT", digits=FOUR), "RIGHT")
    measurement = measure(found)
    joints = {s: j for s, j in measurement.joints.items() if not s.startswith("thumb")}
    with pytest.raises(CharacterError, match="the hand has no thumb: every grasp needs a thumb and a finger"):
        character_model(replace(measurement, joints=joints), scaled_radii(measurement))


@pytest.mark.parametrize("side", SIDES)
def test_a_four_finger_hand_wraps_with_every_digit_it_has(side):
    _, measurement, model = character(side=side, digits=FOUR)
    wrist = measurement.wrist
    result = wrap_kept(model, palm_cylinder(model, wrist, 0.004), wrist=wrist)
    for digit in FOUR:
        assert f"{digit}_distal" in result.contacts, digit
    assert not [s for s in result.contacts if s.startswith("little")]
    assert result.max_penetration <= 0.5e-3
    touching = sum(s in result.contacts for s in MOVING if not s.startswith(("little", "thumb_metacarpal")))
    assert result.contact_ratio == pytest.approx(touching / 11)  # its 11 phalanges, not 14


@pytest.mark.parametrize("grasp", ["PINCH", "TRIPOD"])
def test_a_four_finger_hand_takes_precision_grasps_of_its_digits(grasp):
    _, measurement, model = character(digits=FOUR)
    wrist = measurement.wrist
    centre = wrist[:3, :3] @ np.array([0.9 * model.hand_length, 0.06, 0.0]) + wrist[:3, 3]
    result = precision.plan(model, Cylinder(centre, wrist[:3, :3], 0.02, 0.1), grasp)
    assert result.valid, result.reason
    digits = {c.digit for c in result.best.contacts}
    assert "little" not in digits and digits == set(precision.GRASPS[grasp])
    with pytest.raises(PlanningError, match="a five-finger grasp needs the little finger: this hand has none"):
        precision.plan(model, Cylinder(centre, wrist[:3, :3], 0.02, 0.1), "FIVE_FINGER")


@pytest.mark.parametrize("side", SIDES)
def test_current_angles_read_back_a_pose_the_retargeting_wrote(side):
    found, measurement, model = character(side=side, rolls={"index": 30.0, "thumb": -50.0})
    rest = {s: found.rest[found.measured[s]].matrix for s in MOVING}
    rng = np.random.default_rng(11)
    for q in rng.uniform(model.limits[:, 0], model.limits[:, 1], size=(3, len(DOF_NAMES))):
        posed = bone_rotations(model, measurement, q, measurement.wrist, rest)
        read = current_angles(model, measurement, measurement.wrist, rest, posed)
        assert model.within_limits(read)
        np.testing.assert_allclose(world_capsules(model, measurement, read)[1],
                                   world_capsules(model, measurement, q)[1], atol=1e-6)  # every joint back in place


def test_wrap_kept_closes_from_the_current_pose_and_opens_a_digit_inside():
    _, measurement, model = character()
    wrist = measurement.wrist
    cylinder = palm_cylinder(model, wrist, 0.004)
    current = np.zeros(len(DOF_NAMES))
    current[DOF_NAMES.index("middle_mcp")] = np.radians(20.0)   # clear of the cylinder: it closes on from there
    current[DOF_NAMES.index("index_mcp")] = np.radians(85.0)    # through it: the index starts open
    current[DOF_NAMES.index("index_pip")] = np.radians(90.0)
    result = wrap_kept(model, cylinder, wrist=wrist, current=current)
    start = result.start_angles
    assert start[DOF_NAMES.index("middle_mcp")] == pytest.approx(np.radians(20.0))
    assert start[DOF_NAMES.index("index_mcp")] == 0.0 and start[DOF_NAMES.index("index_pip")] == 0.0
    for digit in ("thumb",) + FINGERS:
        assert f"{digit}_distal" in result.contacts, digit
    assert result.max_penetration <= 0.5e-3
