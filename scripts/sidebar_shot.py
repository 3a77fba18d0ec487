"""Startup script for ../shared/tools/real-blender.sh shot: a hand grasping a cylinder, the sidebar
on the Handshape tab (clicked with xdotool: tabs have no API). Used for docs/sidebar.png:

    ../shared/tools/real-blender.sh shot scripts/sidebar_shot.py docs/sidebar.png 28
"""
import os
import sys
sys.path.insert(0, "/project")
# MuJoCo for Debian's Blender, which run.py installs into the checkout (Test Grip runs in it).
_packages = f"/project/.tools/python{sys.version_info.major}.{sys.version_info.minor}"
if os.path.isdir(_packages):
    sys.path.append(_packages)
sys.path.insert(0, "/project/scripts")
import bpy
import handshape_addon
import shot_view
handshape_addon.register()
from handshape_addon import api, ui

# Proof for the screenshot test: one log line the first time each panel really draws.
for _panel in ui.classes:
    def _logged(draw, name=_panel.__name__):
        def wrapper(self, context):
            if name not in _drawn:
                _drawn.add(name)
                print(f"HANDSHAPE PANEL DRAWN {name}", flush=True)
            return draw(self, context)
        return wrapper
    _panel.draw = _logged(_panel.draw)
_drawn = set()


def setup():
    for o in list(bpy.data.objects):
        if o.name == "Cube":
            bpy.data.objects.remove(o)
    hand = api.add_hand()
    api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.10), location=(0.3, 0.05, 0.0))
    api.calculate(hand, bpy.context.scene.handshape.target, "TRIPOD")
    # The Results box then shows Test Grip's figures per gravity direction too.
    api.test_grip(hand, bpy.context.scene.handshape.target)
    shot_view.show_sidebar((0.3, 0.05, 0.0), 0.45)
    print("HANDSHAPE SHOT READY", flush=True)
    bpy.app.timers.register(click_tab, first_interval=9.0)
    return None


def click_tab():
    shot_view.click_handshape_tab()
    print("HANDSHAPE TAB CLICKED", flush=True)
    return None


bpy.app.timers.register(setup, first_interval=3.0)
