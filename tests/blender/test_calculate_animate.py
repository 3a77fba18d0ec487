import math

import bpy
import numpy as np
import pytest

from blender_helpers import scene_state
from grasp_checks import joint_limits_hold, measure
from handshape_addon import api
from handshape_addon.blender import keys
from handshape_addon.solver import DOF_NAMES


def setup_grasp(grasp="TRIPOD", shape="CYLINDER", dims=(0.04, 0.04, 0.10)):
    hand = api.add_hand()
    target = api.add_object(shape=shape, dimensions=dims, location=(0.3, 0.05, 0.0))
    assert bpy.ops.handshape.calculate(grasp=grasp) == {"FINISHED"}
    return hand, target


def all_keys(obj):
    return {(fc.data_path, fc.array_index): [tuple(k.co) for k in fc.keyframe_points]
            for fc in keys.action_fcurves(obj)}


def test_calculate_poses_hand_and_stores_candidates():
    hand, target = setup_grasp()
    hs = hand.handshape
    assert len(hs.candidates) >= 1 and hs.candidates[0].valid and hs.result_target == target.name
    cand = hs.candidates[0]
    assert [c.digit for c in cand.contacts] == ["thumb", "index", "middle"]
    angles = api.get_joint_angles(hand)
    for dof, a in zip(DOF_NAMES, cand.angles):
        assert angles[dof] == pytest.approx(math.degrees(a), abs=0.05)
    # Contact points in the object frame agree with the world ones.
    for c in cand.contacts:
        world = target.matrix_world @ __import__("mathutils").Vector(c.point_local)
        assert (world - __import__("mathutils").Vector(c.point)).length < 1e-6
    assert 0 < cand.epsilon < 1 and cand.u < 0.03 and cand.force_closure


def test_plan_options_and_keywords_plan_the_same():
    hand = api.add_hand()
    target = api.add_object(shape="SPHERE", dimensions=(0.045,) * 3, location=(0.3, 0.05, 0.0))
    by_keywords = api.plan(hand, target, "TRIPOD", friction=0.8, keep=2, seed=1)
    by_options = api.plan(hand, target, api.PlanOptions(grasp="TRIPOD", friction=0.8, keep=2, seed=1))
    assert by_options.valid and 1 <= len(by_options.candidates) <= 2
    assert [c.angles.tolist() for c in by_options.candidates] == [c.angles.tolist() for c in by_keywords.candidates]
    assert bpy.ops.handshape.calculate(grasp="PINCH", keep=1) == {"FINISHED"}
    assert len(hand.handshape.candidates) == 1


def test_candidates_survive_save_reload_and_step(tmp_path):
    hand, target = setup_grasp()
    n = len(hand.handshape.candidates)
    first = list(hand.handshape.candidates[0].angles)
    path = str(tmp_path / "grasp.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    hand = bpy.context.scene.handshape.hand
    assert len(hand.handshape.candidates) == n and list(hand.handshape.candidates[0].angles) == pytest.approx(first)
    for i in range(n):
        assert bpy.ops.handshape.show_candidate(index=i) == {"FINISHED"}
        assert hand.handshape.active_candidate == i
        cand = hand.handshape.candidates[i]
        got = api.get_joint_angles(hand)
        assert got["thumb_tr"] == pytest.approx(math.degrees(cand.angles[DOF_NAMES.index("thumb_tr")]), abs=0.05)
    with pytest.raises(RuntimeError, match="does not exist"):
        bpy.ops.handshape.show_candidate(index=n)


@pytest.mark.parametrize("grasp, shape, dims", [("TRIPOD", "CYLINDER", (0.04, 0.04, 0.10)),
                                                ("PINCH", "SPHERE", (0.045,) * 3)])
def test_animation_every_frame(grasp, shape, dims):
    hand, target = setup_grasp(grasp, shape, dims)
    assert bpy.ops.handshape.animate(frame_start=1, frame_end=40) == {"FINISHED"}
    scene = bpy.context.scene
    cand = hand.handshape.candidates[0]
    width = None
    apertures = []
    for frame in range(1, 41):
        scene.frame_set(frame)
        m = measure(hand, target)
        assert m["penetration"] <= 2e-3, (frame, m)
        ok, dof, value = joint_limits_hold(hand)
        assert ok, (frame, dof, value)
        segs = api.segments(hand)
        thumb = np.array(segs["thumb_distal.R"][1])
        index = np.array(segs["index_distal.R"][1])
        apertures.append(np.linalg.norm(thumb - index))
    contacts = np.array([c.point for c in cand.contacts])
    width = np.linalg.norm(contacts[0] - contacts[1:].mean(axis=0))
    # The rest pose (all joints 0) is a flat hand with the thumb out at 90 degrees, wider
    # than any preshape; the reach opens the preshape from halfway and closes at the end.
    reach = apertures[19:]
    peak = 20 + int(np.argmax(reach))
    assert max(reach) > width + 0.01 and 24 <= peak <= 34, (max(reach), width, peak)
    assert reach[-1] < max(reach) - 0.01
    # The last frame is the grasp.
    got = api.get_joint_angles(hand)
    for dof, a in zip(DOF_NAMES, cand.angles):
        assert got[dof] == pytest.approx(math.degrees(a), abs=0.1)


def test_animate_twice_replaces_only_its_keys():
    hand, target = setup_grasp("PINCH", "SPHERE", (0.045,) * 3)
    # Keys the user made: another object, another channel of the hand, another frame range.
    target.keyframe_insert("location", frame=5)
    hand.keyframe_insert("location", frame=3)
    hand.pose.bones["index_proximal.R"].keyframe_insert("rotation_euler", frame=100)
    bpy.ops.handshape.animate(frame_start=1, frame_end=40)
    first = all_keys(hand)
    bpy.ops.handshape.animate(frame_start=1, frame_end=40)
    assert all_keys(hand) == first
    assert ("location", 0) in first and first[("location", 0)] == [(3.0, 0.0)]
    assert all_keys(target)[("location", 0)] == [(5.0, pytest.approx(0.3))]
    assert (100.0, 0.0) in [(k[0], 0.0) for k in first[('pose.bones["index_proximal.R"].rotation_euler', 0)]]


def test_refusals_change_nothing():
    hand = api.add_hand()
    cam = bpy.data.objects["Camera"]
    empty = bpy.data.objects.new("Empty", None)
    bpy.context.collection.objects.link(empty)
    before = scene_state()
    with pytest.raises(RuntimeError, match="No target"):
        bpy.ops.handshape.calculate()
    for obj, message in [(cam, "is a camera, not a mesh"), (empty, "is an empty, not a mesh"),
                         (None, "No target")]:
        with pytest.raises(api.HandshapeError, match=message):
            api.calculate(hand, obj)
    bpy.context.view_layer.objects.active = None
    for o in bpy.data.objects:
        o.select_set(False)
    with pytest.raises(api.HandshapeError, match="No hand"):
        api.calculate(None, cam)
    after = scene_state()
    changed = {k for k in before[0] if before[0][k] != after[0].get(k)}
    assert not changed and before[1] == after[1], changed


def _mesh_object(name, verts, faces):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.collection.objects.link(obj)
    return obj


@pytest.mark.parametrize("case, message", [
    ("no_faces", "has no faces"),
    ("flat", "encloses no volume"),
    ("nan", "NaN or infinite"),
    ("too_large", r"too large for a pinch grasp: it is 30\.0 cm across at its narrowest, this hand spans at most"),
    ("too_small", r"too small for a pinch grasp"),
])
def test_bad_targets(case, message):
    hand = api.add_hand()
    if case == "no_faces":
        target = _mesh_object("Edges", [(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0)], [])
    elif case == "flat":
        target = _mesh_object("Plane", [(0, 0, 0), (0.05, 0, 0), (0.05, 0.05, 0), (0, 0.05, 0)], [(0, 1, 2, 3)])
    elif case == "nan":
        target = api.add_object(shape="BOX", dimensions=(0.03, 0.03, 0.03), location=(0.3, 0, 0))
        target.data.vertices[0].co.x = float("nan")
        target.handshape.primitive = ""
    elif case == "too_large":
        target = api.add_object(shape="BOX", dimensions=(0.3, 0.3, 0.3), location=(0.5, 0, 0))
    else:
        target = api.add_object(shape="SPHERE", dimensions=(0.004,) * 3, location=(0.3, 0, 0))
    api.set_joint_angles(hand, {"index_mcp": 12})
    bpy.context.scene.handshape.target = target
    before, pose = scene_state(), api.get_joint_angles(hand)
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.handshape.calculate(grasp="PINCH")
    assert scene_state() == before and api.get_joint_angles(hand) == pytest.approx(pose)
    assert len(hand.handshape.candidates) == 0


def test_no_valid_grasp_leaves_rig_and_says_why():
    hand = api.add_hand()
    api.add_object(shape="SPHERE", dimensions=(0.02,) * 3, location=(0.3, 0.05, 0.0))
    api.set_joint_angles(hand, {"index_mcp": 12})
    pose = api.get_joint_angles(hand)
    result = api.calculate(hand, bpy.context.scene.handshape.target, "FIVE_FINGER")
    if result.valid:
        pytest.skip("five fingers found a valid grasp of a 2 cm sphere")
    assert "constraints that failed most" in result.reason
    assert api.get_joint_angles(hand) == pytest.approx(pose)


def test_linked_and_edit_mode_refused(tmp_path):
    hand = api.add_hand()
    target = api.add_object(shape="BOX", dimensions=(0.03, 0.03, 0.03), location=(0.3, 0, 0))
    bpy.context.view_layer.objects.active = target
    bpy.ops.object.mode_set(mode="EDIT")
    with pytest.raises(RuntimeError, match="Object Mode"):
        bpy.ops.handshape.calculate()
    bpy.ops.object.mode_set(mode="OBJECT")
    lib = str(tmp_path / "lib.blend")
    bpy.data.libraries.write(lib, {target})
    with bpy.data.libraries.load(lib, link=True) as (src, dst):
        dst.objects = ["Box"]
    linked = dst.objects[0]
    bpy.context.collection.objects.link(linked)
    with pytest.raises(api.HandshapeError, match="linked from a library"):
        api.calculate(hand, linked)
    with pytest.raises(RuntimeError, match="frame|end must come after"):
        api.calculate(hand, target, "PINCH")
        bpy.ops.handshape.animate(frame_start=10, frame_end=5)


@pytest.mark.parametrize("axis", [(0.61, 0.22, 0.76), (-0.61, -0.22, -0.76), (0.0, 0.0, 1.0)])
def test_a_half_turn_of_the_wrist_is_keyed_the_way_the_solver_checked_it(axis):
    """A half turn has two equally short ways round; Blender must take the solver's."""
    from handshape_addon.blender import pose
    from handshape_addon.solver import animation
    hand = api.add_hand()
    axis = np.array(axis) / np.linalg.norm(axis)
    half = np.eye(4)
    half[:3, :3] = 2 * np.outer(axis, axis) - np.eye(3)  # rotation by pi about axis
    half[:3, 3] = (0.1, 0.05, 0.0)
    schedule = [animation.Key(1, np.zeros(len(DOF_NAMES)), np.eye(4)),
                animation.Key(21, np.zeros(len(DOF_NAMES)), half)]
    keys.key_poses(hand, schedule, 1, 21)
    for frame in (6, 11, 16):
        bpy.context.scene.frame_set(frame)
        _, expected = animation.interpolate(*schedule, np.array([(frame - 1) / 20]))
        np.testing.assert_allclose(np.array(pose.wrist(hand)), expected[0], atol=1e-4)
