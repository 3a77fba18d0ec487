"""What the startup scripts of ../shared/tools/real-blender.sh shot share: the 3D view set up for
a screenshot, and the sidebar's Handshape tab clicked as a user would."""
import subprocess

import bpy


def show_sidebar(location, distance):
    """Every 3D view with its sidebar open, solid shading by material, looking at `location`."""
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                space = area.spaces.active
                space.show_region_ui = True
                space.shading.type = "SOLID"
                space.shading.color_type = "MATERIAL"
                with bpy.context.temp_override(window=window, area=area):
                    space.region_3d.view_location = location
                    space.region_3d.view_distance = distance


def click_handshape_tab():
    # The sidebar's tabs have no API: click the "Handshape" tab like a user would.
    subprocess.call(["xdotool", "mousemove", "1307", "262", "sleep", "0.5", "mousedown", "1", "sleep", "0.2",
                     "mouseup", "1"])
