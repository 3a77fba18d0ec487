"""Startup script for ../shared/tools/real-blender.sh shot: Calculate and Wrap as a user clicks
them, in the real Blender GUI. Used by tests/packaging/gui_progress.sh (CI) and for
docs/progress.png:

    ../shared/tools/real-blender.sh shot scripts/gui_progress_shot.py docs/progress.png 26

1. Calculate on a million-triangle target, Esc pressed (xdotool) while it runs: it must stop
   and leave the hand as it was.
2. Calculate on a cylinder, left to finish: the grasp is applied and kept.
3. Wrap on the large target, still running when the screenshot is taken (the status bar shows
   its progress).
Each phase prints one "HANDSHAPE GUI ..." line that the shell test checks.
"""
import subprocess
import sys

sys.path.insert(0, "/project")
sys.path.insert(0, "/project/benchmarks")
import bpy  # noqa: E402

import handshape_addon  # noqa: E402

handshape_addon.register()
from handshape_addon import api  # noqa: E402
from large import make_target  # noqa: E402

state = {}


def log(msg):
    print(f"HANDSHAPE GUI {msg}", flush=True)


def view3d():
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return window, area, region


def invoke(op, **options):
    window, area, region = view3d()
    with bpy.context.temp_override(window=window, area=area, region=region):
        return op("INVOKE_DEFAULT", **options)


def snapshot(hand):
    return api.get_joint_angles(hand), api.get_wrist(hand), len(hand.handshape.candidates)


def setup():
    for o in list(bpy.data.objects):
        if o.name == "Cube":
            bpy.data.objects.remove(o)
    hand = api.add_hand()
    large = make_target(1_000_000)
    s = bpy.context.scene.handshape
    s.hand, s.target = hand, large
    window, area, _ = view3d()
    space = area.spaces.active
    space.shading.type = "SOLID"
    with bpy.context.temp_override(window=window, area=area):
        space.region_3d.view_location = (0.3, 0.05, 0.0)
        space.region_3d.view_distance = 0.45
    state.update(hand=hand, large=large)
    log(f"READY target of {len(large.data.polygons)} triangles")
    bpy.app.timers.register(start_and_escape, first_interval=7.0)  # after the splash is closed


def start_and_escape():
    state["before"] = snapshot(state["hand"])
    log(f"CALCULATE INVOKED {invoke(bpy.ops.handshape.calculate, grasp='TRIPOD')}")
    # Esc from outside, as a user would press it, while the solve runs.
    subprocess.Popen(["bash", "-c", "sleep 1.5; xdotool mousemove 800 450 key Escape"])
    bpy.app.timers.register(check_cancelled, first_interval=4.0)


def check_cancelled():
    unchanged = snapshot(state["hand"]) == state["before"]
    log(f"CANCEL CHECK unchanged={unchanged} candidates={len(state['hand'].handshape.candidates)}")
    cylinder = api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.10), location=(0.3, 0.05, 0.0))
    state["large"].hide_set(True)
    bpy.context.scene.handshape.target = cylinder
    log(f"CALCULATE INVOKED {invoke(bpy.ops.handshape.calculate, grasp='TRIPOD')}")
    state["waited"] = 0
    bpy.app.timers.register(check_finished, first_interval=1.0)


def check_finished():
    hand = state["hand"]
    state["waited"] += 1
    if not len(hand.handshape.candidates) and state["waited"] < 40:
        return 0.5  # still planning: look again
    valid = len(hand.handshape.candidates) > 0 and hand.handshape.candidates[0].valid
    log(f"FINISH CHECK valid={valid} candidates={len(hand.handshape.candidates)}")
    for o in list(bpy.data.objects):
        if o.name.startswith("Cylinder"):
            bpy.data.objects.remove(o)
    state["large"].hide_set(False)
    bpy.context.scene.handshape.target = state["large"]
    log(f"WRAP INVOKED {invoke(bpy.ops.handshape.wrap)}")


bpy.app.timers.register(setup, first_interval=3.0)
