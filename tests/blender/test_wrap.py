"""Wrap grasps, measured in Blender on the posed skin against the evaluated target."""
import bpy
import pytest

from blender_helpers import scene_state
from grasp_checks import TESSELLATION, joint_limits_hold, measure
from handshape_addon import api
from handshape_addon.blender import keys
from handshape_addon.solver import FINGERS
from handshape_addon.solver.tolerances import WRAP_PENETRATION_TOL as PENETRATION_TOL

PHALANGES = {f: [f"{f}_{p}.R" for p in ("proximal", "middle", "distal")] for f in FINGERS}


def make(case):
    loc = (0.3, 0.05, 0.0)
    if case.startswith("cylinder"):
        d = {"cylinder 3": 0.03, "cylinder 4": 0.04, "cylinder 6": 0.06}[case]
        return api.add_object(shape="CYLINDER", dimensions=(d, d, 0.15), location=loc)
    if case == "box":
        return api.add_object(shape="BOX", dimensions=(0.04, 0.04, 0.12), location=loc)
    if case.startswith("sphere"):
        d = {"sphere 5": 0.05, "sphere 8": 0.08}[case]
        return api.add_object(shape="SPHERE", dimensions=(d,) * 3, location=loc)
    bpy.ops.mesh.primitive_torus_add(major_radius=0.04, minor_radius=0.012, location=loc)
    return bpy.context.active_object


def keyed_frames(hand):
    return sorted({int(k.co.x) for fc in keys.action_fcurves(hand) for k in fc.keyframe_points})


def check_wrap(hand, target, min_ratio=0.0):
    result = api.wrap(hand, target, frame_start=1, frame_end=60)
    scene = bpy.context.scene
    for frame in keyed_frames(hand):
        scene.frame_set(frame)
        m = measure(hand, target)
        assert m["penetration"] <= PENETRATION_TOL + TESSELLATION, (frame, m)
        ok, dof, value = joint_limits_hold(hand)
        assert ok, (frame, dof, value)
    scene.frame_set(60)
    gaps = measure(hand, target, [b for f in FINGERS for b in PHALANGES[f]])["gaps"]
    for dof, _, reason in result.stops:
        finger = dof.split("_")[0]
        if reason == "object" and finger in PHALANGES:
            assert min(gaps[b] for b in PHALANGES[finger]) <= 1e-3 + TESSELLATION, (finger, gaps)
    assert result.contact_ratio >= min_ratio
    assert hand.handshape.wrap_ratio == pytest.approx(result.contact_ratio)
    return result


@pytest.mark.parametrize("case", ["cylinder 3", "cylinder 4", "cylinder 6", "box", "sphere 5", "sphere 8", "torus"])
def test_wrap_shapes(case):
    hand = api.add_hand()
    check_wrap(hand, make(case), 0.7 if case == "cylinder 4" else 0.0)


def test_wrap_transformed_targets():
    hand = api.add_hand()
    hand.location, hand.rotation_euler = (0.02, -0.05, 0.01), (0.3, -0.2, 0.5)
    target = make("cylinder 4")
    target.rotation_euler = (0.5, 0.2, -0.4)
    target.scale = (1.1, 0.9, 1.2)
    parent = bpy.data.objects.new("Parent", None)
    bpy.context.collection.objects.link(parent)
    parent.location = (0.01, 0.02, -0.03)
    target.parent = parent
    bpy.context.view_layer.update()
    check_wrap(hand, target)
    hand2 = api.add_hand(location=(0.0, 0.6, 0.0))
    cube = make("box")
    cube.location = (0.3, 0.65, 0.0)
    cube.modifiers.new("Bevel", "BEVEL").width = 0.004
    bpy.context.view_layer.update()
    check_wrap(hand2, cube)


def test_second_wrap_replaces_only_its_keys():
    hand = api.add_hand()
    target = make("cylinder 4")
    target.keyframe_insert("location", frame=7)
    hand.keyframe_insert("location", frame=3)
    api.wrap(hand, target)
    first = {(fc.data_path, fc.array_index): [tuple(k.co) for k in fc.keyframe_points]
             for fc in keys.action_fcurves(hand)}
    api.wrap(hand, target)
    second = {(fc.data_path, fc.array_index): [tuple(k.co) for k in fc.keyframe_points]
              for fc in keys.action_fcurves(hand)}
    assert second == first and first[("location", 0)] == [(3.0, 0.0)]
    assert [tuple(k.co)[0] for fc in keys.action_fcurves(target) for k in fc.keyframe_points][:1] == [7.0]


@pytest.mark.parametrize("case, message", [
    ("camera", "is a camera, not a mesh"),
    ("too_large", r"too large to wrap: it is 30\.0 cm across at its narrowest, this hand reaches around at most"),
    ("frames", "at least 22 frames"),
    ("step", "outside 0.1-20"),
])
def test_wrap_refusals(case, message):
    hand = api.add_hand()
    if case == "camera":
        target = bpy.data.objects["Camera"]
    elif case == "too_large":
        target = api.add_object(shape="BOX", dimensions=(0.3, 0.3, 0.3), location=(0.5, 0, 0))
    else:
        target = make("cylinder 4")
    before = scene_state()
    with pytest.raises(api.HandshapeError, match=message):
        if case == "frames":
            api.wrap(hand, target, frame_start=10, frame_end=20)
        elif case == "step":
            api.wrap(hand, target, step_degrees=45.0)
        else:
            api.wrap(hand, target)
    assert scene_state() == before


def test_mesh_with_holes_wraps_and_warns():
    hand = api.add_hand()
    target = make("cylinder 4")
    target.handshape.primitive = ""  # the mesh, not the analytic cylinder
    mesh = target.data
    import bmesh
    bm = bmesh.new()
    bm.from_mesh(mesh)
    top = max(bm.faces, key=lambda f: f.calc_center_median().z)
    bmesh.ops.delete(bm, geom=[top], context="FACES_ONLY")
    bm.to_mesh(mesh)
    bm.free()
    result = api.wrap(hand, target)
    assert result.warnings and "boundary edges" in result.warnings[0]
    assert bpy.ops.handshape.wrap() == {"FINISHED"}


def test_wrap_needs_hand_and_target_and_object_mode():
    with pytest.raises(RuntimeError, match="No hand"):
        bpy.ops.handshape.wrap()
    hand = api.add_hand()
    with pytest.raises(RuntimeError, match="No target"):
        bpy.ops.handshape.wrap()
    with pytest.raises(api.HandshapeError, match="No hand"):
        api.wrap(None, make("cylinder 4"))
    before = scene_state()
    bpy.context.view_layer.objects.active = hand
    bpy.ops.object.mode_set(mode="POSE")
    with pytest.raises(RuntimeError, match="Object Mode"):
        bpy.ops.handshape.wrap()
    bpy.ops.object.mode_set(mode="OBJECT")
    assert scene_state() == before
