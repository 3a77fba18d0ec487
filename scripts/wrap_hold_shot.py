"""Startup script for ../shared/tools/real-blender.sh shot: the sidebar's Wrap Results after a Wrap
with the Best Hold approach, of a spur gear (the corpus's gear/spur-20-0) that the palm normal's
wrap drops. Used for docs/wrap_best_hold.png:

    ../shared/tools/real-blender.sh shot scripts/wrap_hold_shot.py docs/wrap_best_hold.png 50
"""
import os
import subprocess
import sys

sys.path.insert(0, "/project")
sys.path.insert(0, "/project/benchmarks")
sys.path.insert(0, "/project/scripts")
_packages = f"/project/.tools/python{sys.version_info.major}.{sys.version_info.minor}"
if os.path.isdir(_packages):
    sys.path.append(_packages)  # MuJoCo for Debian's Blender, which run.py installs into the checkout
import bpy  # noqa: E402
import handshape_addon  # noqa: E402
import shot_view  # noqa: E402

handshape_addon.register()
from handshape_addon import api  # noqa: E402


def setup():
    import corpus_meshes
    for o in list(bpy.data.objects):
        if o.name == "Cube":
            bpy.data.objects.remove(o)
    hand = api.add_hand()
    gear = next(c for c in corpus_meshes.cases() if c.name == "gear/spur-20-0").build()
    settings = bpy.context.scene.handshape
    settings.target, settings.approach = gear, "HOLD"
    result = bpy.ops.handshape.wrap(approach="HOLD")
    print("HANDSHAPE WRAP", result, hand.handshape.wrap_hold.holds, flush=True)
    shot_view.show_sidebar(tuple(gear.location), 0.45)
    bpy.app.timers.register(click_tab, first_interval=9.0)
    return None


def click_tab():
    # Then wheel down over the sidebar to the Wrap Results box.
    shot_view.click_handshape_tab()
    bpy.app.timers.register(scroll, first_interval=4.0)
    return None


def scroll():
    subprocess.call(["xdotool", "mousemove", "1150", "500", "sleep", "0.5"] + ["click", "5", "sleep", "0.1"] * 30)
    print("HANDSHAPE SIDEBAR SCROLLED", flush=True)
    return None


bpy.app.timers.register(setup, first_interval=3.0)
