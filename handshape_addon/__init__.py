"""Handshape: an anatomical hand rig for Blender that poses itself to grasp objects.

The Blender modules load at register(), so `handshape_addon.solver` imports without bpy.
"""


def _modules():
    from . import operators, preferences, properties, ui
    return (properties, preferences, operators, ui)


_cli_handle = None


def register():
    global _cli_handle
    import bpy

    from . import cli
    for module in _modules():
        module.register()
    if hasattr(bpy.utils, "register_cli_command"):  # `blender --command handshape ...`, 4.2+
        _cli_handle = bpy.utils.register_cli_command("handshape", cli.command)


def unregister():
    global _cli_handle
    import bpy
    if _cli_handle is not None:
        bpy.utils.unregister_cli_command(_cli_handle)
        _cli_handle = None
    for module in reversed(_modules()):
        module.unregister()
