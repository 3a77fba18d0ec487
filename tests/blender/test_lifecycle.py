"""The add-on's life cycle: enabled and disabled twenty times, from the checkout and as an
extension (through addon_utils and the Preferences operators), it leaves nothing behind
(classes, properties, handlers, timers, command-line commands); and a file saved with hands
in it opens without errors while the add-on is disabled and has all its hand data (stored
candidates, wrap results and keys) back once it is enabled again."""
import contextlib
import inspect
import sys
import tempfile
from pathlib import Path

import addon_utils
import bpy
import pytest

import handshape_addon
from blender_helpers import deep_file_state, rna_state, state_diff
from handshape_addon import api

ROOT = Path(__file__).resolve().parents[2]
REPO = "handshape_lifecycle"  # a local extension repository made for these tests
EXTENSION = f"bl_ext.{REPO}.handshape"
CYCLES = 20


def registered():
    return hasattr(bpy.types.Scene, "handshape") or hasattr(bpy.types.Object, "handshape")


def leftovers(package):
    """Everything of `package` (a module name prefix) still hooked into Blender."""
    mine = lambda obj: getattr(obj, "__module__", "").startswith(package)  # noqa: E731
    found = [f"bpy.types.{n}" for n in dir(bpy.types) if n.startswith("HANDSHAPE")]
    for base in (bpy.types.PropertyGroup, bpy.types.AddonPreferences, bpy.types.Operator, bpy.types.Panel):
        found += [f"class {c.__name__}" for c in base.__subclasses__() if mine(c) and c.is_registered]
    found += [f"{t.__name__}.handshape" for t in (bpy.types.Scene, bpy.types.Object) if hasattr(t, "handshape")]
    for name in dir(bpy.app.handlers):
        handlers = getattr(bpy.app.handlers, name)
        if isinstance(handlers, list):
            found += [f"handler {name}: {f.__name__}" for f in handlers if mine(f)]
    for module_name, module in list(sys.modules.items()):
        if module_name.startswith(package) and module is not None:
            for _, func in inspect.getmembers(module, inspect.isfunction):
                if mine(func) and bpy.app.timers.is_registered(func):
                    found.append(f"timer {module_name}.{func.__name__}")
    return found


def cli_handle(package):
    return getattr(sys.modules[package + ".handshape_addon" if package.startswith("bl_ext") else package],
                   "cli_handle", None)


def check_removed(handle):
    """A command-line command of an earlier cycle is gone: Blender refuses to remove it again."""
    if hasattr(bpy.utils, "unregister_cli_command"):
        assert handle is not None
        with pytest.raises(ValueError):
            bpy.utils.unregister_cli_command(handle)


def check_working():
    assert hasattr(bpy.types.Scene, "handshape") and hasattr(bpy.types.Object, "handshape")
    assert {"hand", "target", "friction"} <= set(bpy.context.scene.handshape.bl_rna.properties.keys())
    assert bpy.ops.handshape.add_hand.poll()


def test_register_unregister_twenty_times_leaves_nothing_behind():
    assert registered()
    for _ in range(CYCLES):
        handle = cli_handle("handshape_addon")
        handshape_addon.unregister()
        assert leftovers("handshape_addon") == []
        assert handshape_addon.cli_handle is None
        check_removed(handle)
        handshape_addon.register()
        check_working()
    assert bpy.ops.handshape.add_hand() == {"FINISHED"}
    assert len(bpy.context.scene.handshape.hand.data.bones) == 20


@contextlib.contextmanager
def extension_repo():
    """The checkout as an extension in a local repository (as an installed one loads), with
    the checkout's own registration out of the way while it is used."""
    handshape_addon.unregister()
    directory = Path(tempfile.mkdtemp(prefix="handshape-repo-"))
    (directory / "handshape").symlink_to(ROOT, target_is_directory=True)
    repos = bpy.context.preferences.extensions.repos
    repo = repos.new(name="Handshape tests", module=REPO, custom_directory=str(directory), source="USER")
    try:
        yield EXTENSION
    finally:
        if EXTENSION in bpy.context.preferences.addons:
            addon_utils.disable(EXTENSION, default_set=True)
        repos.remove(repo)
        if not registered():
            handshape_addon.register()


def test_enable_disable_as_an_extension_twenty_times():
    with extension_repo() as module:
        assert leftovers("handshape_addon") == [] and not registered()
        for cycle in range(CYCLES):
            # Half the cycles as the Preferences' checkbox does it, half as scripts do.
            if cycle % 2:
                assert bpy.ops.preferences.addon_enable(module=module) == {"FINISHED"}
            else:
                assert addon_utils.enable(module, default_set=True, handle_error=None) is not None
            assert module in bpy.context.preferences.addons
            check_working()
            prefs = bpy.context.preferences.addons[module].preferences
            assert prefs is not None and prefs.hand_length == pytest.approx(0.19)
            assert any(f.__module__.startswith(module) for f in bpy.app.handlers.load_post)
            handle = cli_handle(module)
            if cycle % 2:
                assert bpy.ops.preferences.addon_disable(module=module) == {"FINISHED"}
            else:
                addon_utils.disable(module, default_set=True, handle_error=None)
            assert module not in bpy.context.preferences.addons
            assert leftovers(module) == [], cycle
            check_removed(handle)
        addon_utils.enable(module, default_set=True, handle_error=None)
        extension_api = sys.modules[module + ".handshape_addon.api"]
        hand = extension_api.add_hand()
        assert hand.handshape.is_hand and len(hand.data.bones) == 20


def grasp_file(path):
    """Save a file with a pinch (candidates, keys) and a wrap (results, keys); return its state."""
    hand = api.add_hand()
    target = api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.10), location=(0.3, 0.05, 0.0))
    api.calculate(hand, target, "PINCH")
    api.apply_candidate(hand, 1)
    api.animate(hand, 1, 40)
    hand2 = api.add_hand(location=(0.0, 0.6, 0.0))
    box = api.add_object(shape="BOX", dimensions=(0.04, 0.04, 0.12), location=(0.3, 0.65, 0.0))
    api.wrap(hand2, box, frame_start=1, frame_end=60)
    bpy.context.scene.frame_set(20)
    settings = bpy.context.scene.handshape
    settings.friction, settings.frame_end, settings.grasp = 0.8, 70, "TRIPOD"  # the user's own settings
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return file_state()


def file_state():
    """deep_file_state of what a file keeps, without whether the preferences were copied yet."""
    state = deep_file_state(orphans=False)
    state["scene"]["handshape"].pop("defaults_applied", None)
    return state


def without_addon_data(state):
    """What a file shows with the add-on disabled: the same, minus the add-on's properties."""
    state = {k: dict(v) if isinstance(v, dict) else v for k, v in state.items()}
    state["objects"] = {name: {k: v for k, v in obj.items() if k != "handshape"}
                        for name, obj in state["objects"].items()}
    state["scene"] = {k: v for k, v in state["scene"].items() if k != "handshape"}
    return state


@pytest.mark.parametrize("how", ["checkout", "extension"])
def test_a_file_opened_while_disabled_keeps_its_hand_data(tmp_path, how):
    saved = grasp_file(tmp_path / "grasps.blend")
    hand_names = [n for n, o in saved["objects"].items() if o["handshape"] and o["handshape"]["is_hand"]]
    assert len(hand_names) == 2
    with extension_repo() if how == "extension" else contextlib.nullcontext("handshape_addon") as module:
        if how == "checkout":
            handshape_addon.unregister()
        assert not registered()
        # Opened while disabled: no error, the keys play, the add-on's data waits in the file.
        bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "grasps.blend"))
        disabled = file_state()
        assert without_addon_data(disabled) == without_addon_data(saved), \
            state_diff(without_addon_data(saved), without_addon_data(disabled))[:10]
        # Saved again while disabled, and reopened: still there.
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "resaved.blend"))
        bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "resaved.blend"))
        # Enabled again: the open file's hand data is the add-on's again, exactly as it was saved.
        if how == "checkout":
            handshape_addon.register()
        else:
            assert bpy.ops.preferences.addon_enable(module=module) == {"FINISHED"}
        for path in (None, "grasps.blend", "resaved.blend"):
            if path:
                bpy.ops.wm.open_mainfile(filepath=str(tmp_path / path))
            state = file_state()
            assert state == saved, (path, state_diff(saved, state)[:10])
        hand = bpy.data.objects[hand_names[0]]
        assert hand.handshape.candidates[1].valid and hand.handshape.active_candidate == 1
        assert bpy.context.scene.handshape.hand.name == hand_names[1]
        assert rna_state(bpy.data.objects[hand_names[1]].handshape)["wrap_ratio"] > 0
        # ... and usable: step to another candidate and key it.
        bpy.context.scene.handshape.hand = hand
        assert bpy.ops.handshape.show_candidate(index=0) == {"FINISHED"}
        assert bpy.ops.handshape.animate(frame_start=1, frame_end=40) == {"FINISHED"}


def test_preferences_fill_in_only_the_settings_a_scene_has_not_set():
    with extension_repo() as module:
        assert bpy.ops.preferences.addon_enable(module=module) == {"FINISHED"}
        prefs = bpy.context.preferences.addons[module].preferences
        prefs.hand_length, prefs.friction, prefs.frame_end = 0.17, 0.9, 55
        bpy.ops.wm.read_homefile(use_factory_startup=True)
        first = bpy.context.scene.handshape
        assert (first.hand_length, first.friction, first.frame_end) == pytest.approx((0.17, 0.9, 55))
        first.friction = 0.6  # the user's choice, after the defaults: kept
        second = bpy.data.scenes.new("Second").handshape  # made in the session: no defaults yet
        second.friction = 0.3
        bpy.data.scenes.new("Third")
        path = str(Path(tempfile.mkdtemp(prefix="handshape-prefs-")) / "scenes.blend")
        bpy.ops.wm.save_as_mainfile(filepath=path)
        bpy.ops.wm.open_mainfile(filepath=path)
        got = {s.name: (s.handshape.hand_length, s.handshape.friction, s.handshape.frame_end)
               for s in bpy.data.scenes}
        assert got == {"Scene": pytest.approx((0.17, 0.6, 55)), "Second": pytest.approx((0.17, 0.3, 55)),
                       "Third": pytest.approx((0.17, 0.9, 55))}
