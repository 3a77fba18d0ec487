"""Run in a fresh bpy process: install the built zip like a user would, then use it.

Prints one line per check; exits non-zero on the first failure.
"""
import importlib
import importlib.util
import sys

zip_path = sys.argv[1]
import bpy  # noqa: E402

for bundled in ("scipy", "mujoco"):
    assert importlib.util.find_spec(bundled) is None, f"this Python has {bundled}: the check would prove nothing"
result = bpy.ops.extensions.package_install_files(repo="user_default", filepath=zip_path, enable_on_install=True)
print("install:", result)
assert result == {"FINISHED"}, result
import addon_utils  # noqa: E402

enabled = [m for m in bpy.context.preferences.addons.keys() if m.endswith(".handshape")]
print("enabled:", enabled)
assert enabled == ["bl_ext.user_default.handshape"], enabled
import scipy  # noqa: E402
import scipy.spatial  # noqa: E402

print("scipy:", scipy.__version__, scipy.__file__)
assert "extensions" in scipy.__file__, scipy.__file__
hull = scipy.spatial.ConvexHull([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
assert abs(hull.volume - 1 / 6) < 1e-12
assert bpy.ops.handshape.add_hand(hand_length=0.2, side="LEFT") == {"FINISHED"}
hand = bpy.context.scene.handshape.hand
print("hand:", hand.name, len(hand.data.bones), "bones")
assert hand.name == "Hand.L" and len(hand.data.bones) == 20
api = importlib.import_module("bl_ext.user_default.handshape.handshape_addon.api")
api.set_joint_angles(hand, {"index_pip": 90})
assert abs(api.get_joint_angles(hand)["index_dip"] - 60) < 0.5
import mujoco  # noqa: E402

print("mujoco:", mujoco.__version__, mujoco.__file__)
assert "extensions" in mujoco.__file__, mujoco.__file__
api.reset_pose(hand)
box = api.add_object(shape="BOX", dimensions=(0.04, 0.06, 0.08), location=(0.3, 0.05, 0.0))
assert api.calculate(hand, box, "PINCH").valid
held = api.test_grip(hand, box)
print("test grip:", held.held_count, "of 6 directions held")
assert held.holds, held.directions
prefs = bpy.context.preferences.addons["bl_ext.user_default.handshape"].preferences
prefs.hand_length, prefs.side, prefs.frame_end = 0.17, "LEFT", 55
bpy.ops.wm.read_homefile(use_factory_startup=False)
settings = bpy.context.scene.handshape
print("preferences applied:", settings.hand_length, settings.side, settings.frame_end)
assert abs(settings.hand_length - 0.17) < 1e-6 and settings.side == "LEFT" and settings.frame_end == 55
addon_utils.disable("bl_ext.user_default.handshape")
assert not hasattr(bpy.types.Scene, "handshape")
print("OK")
