"""No user data is lost (SPEC 9): animation the user made on the hand (other channels, other
frames) and on other objects survives every operator; running an operator twice gives the
same file; saving and reloading keeps results and keys; and a write that fails half-way
leaves nothing half-written."""
import bpy
import pytest

from blender_helpers import deep_file_state, state_diff
from handshape_addon import api
from handshape_addon.blender import keys, pose, results, rig

REAL_BLENDER = "site-packages" not in bpy.__file__
BONE = 'pose.bones["index_proximal.R"]'
ROOT = 'pose.bones["hand.R"]'


def user_scene():
    """A hand and a target, and animation of the user's own on both and on a bystander."""
    hand = api.add_hand()
    target = api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.10), location=(0.3, 0.05, 0.0))
    cube = bpy.data.objects["Cube"]
    cube.location = (1.0, 1.0, 0.5)
    cube.keyframe_insert("location", frame=2)
    cube.location = (1.0, 2.0, 0.5)
    cube.keyframe_insert("location", frame=50)
    target.keyframe_insert("rotation_euler", frame=5)
    hand["user_weight"] = 0.25  # a custom property of the armature object
    hand.keyframe_insert('["user_weight"]', frame=1)
    hand["user_weight"] = 0.75
    hand.keyframe_insert('["user_weight"]', frame=30)
    hand.keyframe_insert("location", frame=3)  # the armature object's own transform
    pb = hand.pose.bones["index_proximal.R"]
    pb.rotation_euler = (0.3, 0.0, 0.0)
    pb.keyframe_insert("rotation_euler", frame=100)  # a grasp channel, outside the grasp's frames
    pb.rotation_euler = (0.6, 0.0, 0.0)
    pb.keyframe_insert("rotation_euler", frame=120)
    pb.rotation_euler = (0.0, 0.0, 0.0)
    hand.pose.bones["hand.R"].keyframe_insert("scale", frame=10)  # a channel no grasp keys
    bpy.context.scene.frame_set(1)
    bpy.context.scene.handshape.hand, bpy.context.scene.handshape.target = hand, target
    return hand, target, cube


def fcurve_keys(obj, full=True):
    """{(data path, index): keys} of an object; `full` adds handles and interpolation."""
    out = {}
    for fc in keys.action_fcurves(obj):
        out[(fc.data_path, fc.array_index)] = [
            (tuple(k.co), tuple(k.handle_left), tuple(k.handle_right), k.interpolation) if full else tuple(k.co)
            for k in fc.keyframe_points]
    return out


class UserKeys:
    """The user's keys, to check after each operator: every key of the bystander and the target
    and of the hand's channels no grasp keys, exactly; the hand's grasp channels outside the
    grasp's frames by frame and value (their handles follow their new neighbours)."""

    def __init__(self, hand, target, cube):
        self.objects = (hand, target, cube)
        self.exact = {o.name: self._exact(o) for o in self.objects}
        self.outside = {k: [c for c in v if c[0] > 60] for k, v in fcurve_keys(hand, full=False).items()
                        if k[0] == BONE + ".rotation_euler"}

    @staticmethod
    def _exact(obj):
        return {k: v for k, v in fcurve_keys(obj).items() if not k[0].startswith("pose.bones") or
                k[0] == ROOT + ".scale"}

    def check(self, after):
        hand = self.objects[0]
        for obj in self.objects:
            assert self._exact(obj) == self.exact[obj.name], (after, obj.name)
        got = fcurve_keys(hand, full=False)
        for channel, kept in self.outside.items():
            assert [c for c in got[channel] if c[0] > 60] == kept, (after, channel)


def untimed_state():
    """deep_file_state without the plan's run time, the one thing a second run may change."""
    state = deep_file_state()
    for obj in state["objects"].values():
        if obj["handshape"]:
            obj["handshape"]["result_seconds"] = None
    return state


def twice(name, **kw):
    """Run an operator twice: it must finish both times and the second run must change nothing."""
    op = getattr(bpy.ops.handshape, name)
    assert op(**kw) == {"FINISHED"}, name
    first = untimed_state()
    assert op(**kw) == {"FINISHED"}, name
    second = untimed_state()
    assert second == first, (name, state_diff(first, second)[:10])
    return second


def test_every_operator_keeps_the_users_animation_and_a_second_run_changes_nothing(tmp_path):
    hand, target, cube = user_scene()
    user = UserKeys(hand, target, cube)
    steps = [("use_selected", {}), ("calculate", {"grasp": "TRIPOD"}), ("show_candidate", {"index": 1}),
             ("show_candidate", {"index": 0}), ("animate", {"frame_start": 1, "frame_end": 40}),
             ("wrap", {"frame_start": 1, "frame_end": 60}), ("reset_pose", {}),
             ("calculate", {"grasp": "PINCH"}), ("animate", {"frame_start": 1, "frame_end": 40})]
    if not REAL_BLENDER:  # a real Blender renders only with a display
        steps.append(("render_preview", {"filepath": str(tmp_path / "preview.png")}))
    bpy.context.view_layer.objects.active = target
    for name, kw in steps:
        twice(name, **kw)
        user.check(name)
    assert hand.handshape.wrap_target == target.name and hand.handshape.candidates[0].grasp == "PINCH"
    # Keys of the user's on the grasp channels outside the grasp's frames still play.
    scene = bpy.context.scene
    scene.frame_set(120)
    assert hand.pose.bones["index_proximal.R"].rotation_euler[0] == pytest.approx(0.6)
    scene.frame_set(30)
    assert hand["user_weight"] == pytest.approx(0.75)
    # Clear removes the target it made and nothing else; a second Clear is refused.
    before = deep_file_state()
    assert bpy.ops.handshape.clear() == {"FINISHED"}
    after = deep_file_state()
    gone = {k for k in before["objects"] if k not in after["objects"]}
    assert gone == {"Cylinder"}
    for name in after["objects"]:
        assert after["objects"][name] == before["objects"][name], name
    assert after["actions"].keys() == before["actions"].keys()
    with pytest.raises(RuntimeError, match="No target"):
        bpy.ops.handshape.clear()
    assert deep_file_state() == after


def test_adding_hands_and_objects_changes_nothing_else():
    hand, target, cube = user_scene()
    user = UserKeys(hand, target, cube)
    api.calculate(hand, target, "PINCH")
    api.animate(hand, 1, 40)
    for name, kw, made in [("add_hand", {"location": (0.0, 0.5, 0.0)}, "armatures"),
                           ("add_object", {"shape": "BOX", "location": (0.3, 0.6, 0.0)}, "meshes")]:
        for run in range(2):
            before = deep_file_state()
            assert getattr(bpy.ops.handshape, name)(**kw) == {"FINISHED"}
            after = deep_file_state()
            new = set(after["objects"]) - set(before["objects"])
            assert new and not set(before["objects"]) - set(after["objects"]), (name, new)
            assert len(after["blocks"][made]) == len(before["blocks"][made]) + 1
            for obj in before["objects"]:
                a, b = dict(after["objects"][obj]), dict(before["objects"][obj])
                a["flags"] = b["flags"] = None  # the new object is selected, the others not
                assert a == b, (name, run, obj, state_diff(b, a)[:5])
            assert after["actions"] == before["actions"], name
            user.check(name)


def test_save_and_reload_keep_results_and_keys(tmp_path):
    hand, target, _ = user_scene()
    api.calculate(hand, target, "TRIPOD")
    api.apply_candidate(hand, 1)
    api.animate(hand, 1, 40)
    hand2 = api.add_hand(location=(0.0, 0.6, 0.0))
    box = api.add_object(shape="BOX", dimensions=(0.04, 0.04, 0.12), location=(0.3, 0.65, 0.0))
    api.wrap(hand2, box, frame_start=1, frame_end=60)
    bpy.context.scene.frame_set(25)
    names = hand.name, hand2.name, box.name
    before = deep_file_state(orphans=False)
    path = str(tmp_path / "grasps.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    after = deep_file_state(orphans=False)
    assert after == before, state_diff(before, after)[:10]
    hand, hand2 = bpy.data.objects[names[0]], bpy.data.objects[names[1]]
    assert hand.handshape.active_candidate == 1 and hand.handshape.candidates[0].valid
    assert hand2.handshape.wrap_target == names[2] and hand2.handshape.wrap_ratio > 0
    # What was saved still works: step through the candidates, animate again, same keys.
    keyed = fcurve_keys(hand)
    assert bpy.context.scene.handshape.hand == hand2  # the last one added
    bpy.context.scene.handshape.hand = hand
    assert bpy.ops.handshape.show_candidate(index=1) == {"FINISHED"}
    api.animate(hand, 1, 40)
    assert fcurve_keys(hand) == keyed


def _fail_after(monkeypatch, module, name, calls):
    """Make module.name raise on its `calls`-th call (after the earlier ones did their work)."""
    real = getattr(module, name)
    count = {"n": 0}

    def flaky(*args, **kw):
        count["n"] += 1
        if count["n"] >= calls:
            raise RuntimeError(f"simulated failure in {name}")
        return real(*args, **kw)

    monkeypatch.setattr(module, name, flaky)
    return count


@pytest.mark.parametrize("job, module, name, calls", [
    ("animate", keys, "insert", 60), ("animate", keys, "set_interpolation", 1),
    ("wrap", keys, "insert", 300), ("wrap", pose, "set_wrist", 5),
    ("calculate", pose, "set_wrist", 1), ("calculate", results, "Vector", 7),
])
def test_a_write_failing_half_way_changes_nothing(monkeypatch, job, module, name, calls):
    hand, target, _ = user_scene()
    api.calculate(hand, target, "PINCH")  # results and keys of an earlier grasp, to keep
    api.animate(hand, 1, 40)
    api.wrap(hand, target, frame_start=50, frame_end=80)
    api.set_joint_angles(hand, {"index_mcp": 25.0})
    before = deep_file_state()
    count = _fail_after(monkeypatch, module, name, calls)
    with pytest.raises(api.HandshapeError, match=f"{job.capitalize()} failed half-way: nothing was changed "
                                                 f".*simulated failure in {name}"):
        if job == "animate":
            api.animate(hand, 1, 40)
        elif job == "wrap":
            api.wrap(hand, target, frame_start=1, frame_end=60)
        else:
            api.calculate(hand, target, "TRIPOD")
    assert count["n"] == calls  # it did fail half-way
    after = deep_file_state()
    assert after == before, state_diff(before, after)[:10]
    monkeypatch.undo()
    # And the same job then runs as if nothing had happened.
    assert getattr(bpy.ops.handshape, job)() == {"FINISHED"}


def test_a_first_animation_failing_half_way_leaves_no_action(monkeypatch):
    hand = api.add_hand()
    target = api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.10), location=(0.3, 0.05, 0.0))
    api.calculate(hand, target, "PINCH")
    assert hand.animation_data.action is None  # only the DIP drivers
    before = deep_file_state()
    _fail_after(monkeypatch, keys, "insert", 50)
    bpy.context.scene.handshape.hand = hand
    with pytest.raises(RuntimeError, match="Animate failed half-way: nothing was changed"):
        bpy.ops.handshape.animate()
    assert deep_file_state() == before and not bpy.data.actions
    assert hand.animation_data.drivers  # the DIP coupling still works
    api.set_joint_angles(hand, {"index_pip": 90.0})
    assert api.get_joint_angles(hand)["index_dip"] == pytest.approx(60.0, abs=0.5)


def test_a_shared_action_comes_back_for_every_user(monkeypatch):
    hand, target, cube = user_scene()
    api.calculate(hand, target, "PINCH")
    twin = bpy.data.objects.new("Twin", hand.data)  # another armature playing the same action
    bpy.context.collection.objects.link(twin)
    twin.animation_data_create()
    twin.animation_data.action = hand.animation_data.action
    if hasattr(twin.animation_data, "action_slot"):
        twin.animation_data.action_slot = hand.animation_data.action_slot
    before = deep_file_state()
    _fail_after(monkeypatch, keys, "insert", 60)  # in the third of at least four poses of every reach
    with pytest.raises(api.HandshapeError, match="failed half-way"):
        api.animate(hand, 1, 40)
    after = deep_file_state()
    assert after == before, state_diff(before, after)[:10]
    assert twin.animation_data.action == hand.animation_data.action


def test_adding_a_hand_or_object_failing_half_way_leaves_nothing(monkeypatch, tmp_path):
    api.add_hand()
    before = deep_file_state()
    _fail_after(monkeypatch, rig, "_add_skin", 7)
    with pytest.raises(RuntimeError, match="Add Hand failed half-way: nothing was changed"):
        bpy.ops.handshape.add_hand(location=(0.0, 0.5, 0.0))
    after = deep_file_state()
    assert after == before, state_diff(before, after)[:10]
    monkeypatch.undo()
    # Nothing can be added to a collection linked from a library: refused before anything is made.
    lib = str(tmp_path / "lib.blend")
    bpy.data.libraries.write(lib, {bpy.data.collections.new("Shelf")})
    with bpy.data.libraries.load(lib, link=True) as (_, dst):
        dst.collections = ["Shelf"]
    bpy.context.scene.collection.children.link(dst.collections[0])
    layer = bpy.context.view_layer
    layer.active_layer_collection = layer.layer_collection.children["Shelf"]
    before = deep_file_state()
    for name in ("add_hand", "add_object"):
        with pytest.raises(RuntimeError, match="active collection 'Shelf' is linked from a library"):
            getattr(bpy.ops.handshape, name)()
        assert deep_file_state() == before, name
