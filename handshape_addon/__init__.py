"""Handshape: an anatomical hand rig for Blender that poses itself to grasp objects.

The Blender modules load at register(), so `handshape_addon.solver` imports without bpy.
"""

cli_handle = None  # the `blender --command handshape` registration while the add-on is on (4.2+)


def register():
    global cli_handle
    # bpy-only modules: importing the package (and its solver) must not need bpy.
    import bpy

    from . import cli, registration
    registration.register()
    if hasattr(bpy.utils, "register_cli_command"):
        cli_handle = bpy.utils.register_cli_command("handshape", cli.command)


def unregister():
    global cli_handle
    import bpy  # bpy-only, as in register()

    from . import registration
    if cli_handle is not None:
        bpy.utils.unregister_cli_command(cli_handle)
        cli_handle = None
    registration.unregister()
