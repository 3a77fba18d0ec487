"""Startup script for ../shared/tools/real-blender.sh shot: the sidebar's Results box after Test
Grip (the Handshape tab clicked, then the sidebar scrolled down to Results with the mouse wheel,
as a user would). Used for docs/test_grip.png:

    ../shared/tools/real-blender.sh shot scripts/test_grip_shot.py docs/test_grip.png 44
"""
import subprocess
import sys

sys.path.insert(0, "/project/scripts")
import bpy  # noqa: E402
import sidebar_shot  # noqa: E402  (registers the add-on, sets the scene up and clicks the tab)


def scroll_to_results():
    # Over the sidebar: wheel down until the Results box is in view.
    subprocess.call(["xdotool", "mousemove", "1150", "500", "sleep", "0.5"] + ["click", "5", "sleep", "0.1"] * 30)
    print("HANDSHAPE SIDEBAR SCROLLED", flush=True)
    return None


bpy.app.timers.register(scroll_to_results, first_interval=24.0)
