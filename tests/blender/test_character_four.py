"""A four-digit character hand (SPEC 12: thumb and three fingers, a Mixamo-named armature as an
FBX import leaves it, with no little finger): recognised, then Calculate and the Wrap grasp with
the digits it has, keyed on its own bones, and what needs the missing finger is refused with
nothing changed. Checks measure the posed bones themselves against the object."""
import bpy
import numpy as np
import pytest

from blender_helpers import full_state, state_diff
from handshape_addon import api
from handshape_addon.errors import HandshapeError
from handshape_addon.solver.tolerances import GAP_TOL, PENETRATION_TOL, WRAP_PENETRATION_TOL

from test_character import mixamo_armature
from test_character_calculate import object_between_thumb_and_index
from test_character_wrap import cylinder_in_palm, keyed, pose_channels

FOUR = ("thumb", "index", "middle", "ring")


def bone_gaps(rig, crig, target, radius, segments):
    """{segment: skin gap} of posed bones to an Add Object cylinder of `radius` (along its z),
    from the bones' own heads and tails: the distance of the bone axis to the cylinder's axis
    (they are not parallel: sampled along the bone) less both radii."""
    bpy.context.view_layer.update()
    to_local = np.array(target.matrix_world.inverted())
    gaps = {}
    for s in segments:
        pb = rig.pose.bones[crig.found.measured[s]]
        head, tail = (np.array(rig.matrix_world @ p) for p in (pb.head, pb.tail))
        along = np.linspace(0.0, 1.0, 201)[:, None]
        points = (head + along * (tail - head)) @ to_local[:3, :3].T + to_local[:3, 3]
        gaps[s] = float((np.linalg.norm(points[:, :2], axis=1) - radius).min() - crig.radii[s])
    return gaps


def test_a_four_finger_character_pinches_and_wraps_with_the_digits_it_has():
    rig = mixamo_armature(digits=FOUR)
    found = api.use_character(rig.name, "RIGHT")
    assert found.report == ("Mixamo rig, right hand: 4 digits (no little finger), 12 phalanges, no metacarpals, "
                            "posed through its own bones")
    radius = 0.02
    crig, target, _, _ = object_between_thumb_and_index(rig, "RIGHT", 0.0, "CYLINDER", (2 * radius, 2 * radius, 0.1))
    assert crig.model.absent == {"little"}
    bones_before = pose_channels(rig)
    result = api.calculate(rig, target, grasp="TRIPOD")
    assert result.valid, result.reason
    contacts = [s for s, b in crig.found.measured.items() for c in rig.handshape.candidates[0].contacts
                if c.segment == b]
    assert sorted(contacts) == ["index_distal", "middle_distal", "thumb_distal"]
    for segment, gap in bone_gaps(rig, crig, target, radius, contacts).items():
        assert -PENETRATION_TOL <= gap <= GAP_TOL, (segment, gap)
    for segment in crig.found.measured:  # no bone of the hand inside the cylinder
        assert bone_gaps(rig, crig, target, radius, [segment])[segment] >= -PENETRATION_TOL, segment
    # Keys on the hand's own bones only: its digits' rotations, nothing for a finger it lacks.
    changed = {name for name, channels in pose_channels(rig).items() if channels != bones_before[name]}
    assert changed and changed <= set(crig.found.controls.values())
    assert not any("Pinky" in path for path, _ in keyed(rig))
    # Show Candidate, Animate and Test Grip take it as they take a five-digit hand.
    assert bpy.ops.handshape.show_candidate(index=1) == {"FINISHED"}
    assert bpy.ops.handshape.show_candidate(index=0) == {"FINISHED"}
    assert api.animate(rig, 1, 30) <= 2e-3
    grip = api.test_grip(rig, target)
    assert len(grip.directions) == 6
    assert not any("Pinky" in path for path, _ in keyed(rig))

    # A five-finger grasp needs the little finger: refused, the scene as it was.
    before = full_state()
    with pytest.raises(HandshapeError, match="a five-finger grasp needs the little finger: this hand has none"):
        api.calculate(rig, target, grasp="FIVE_FINGER")
    assert not state_diff(before, full_state())
    with pytest.raises(RuntimeError, match="needs the little finger"):  # the operator reports it
        bpy.ops.handshape.calculate(grasp="FIVE_FINGER")
    assert not state_diff(before, full_state())


def test_a_four_finger_character_wraps_a_cylinder_in_its_palm():
    rig = mixamo_armature(digits=FOUR)
    crig, target, _, _ = cylinder_in_palm(rig, "RIGHT")
    result = api.wrap(rig, target)
    assert result.max_penetration <= WRAP_PENETRATION_TOL
    for digit in FOUR:
        assert f"{digit}_distal" in result.contacts, digit
    assert not [s for s in result.contacts if s.startswith("little")]
    radius = target.handshape.primitive_size[0] / 2
    for segment, gap in bone_gaps(rig, crig, target, radius, [f"{d}_distal" for d in FOUR]).items():
        assert -WRAP_PENETRATION_TOL <= gap <= 1e-3, (segment, gap)
    assert not any("Pinky" in path for path, _ in keyed(rig))
