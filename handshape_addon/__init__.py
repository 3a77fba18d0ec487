"""Handshape: an anatomical hand rig for Blender that poses itself to grasp objects.

The Blender modules load at register(), so `handshape_addon.solver` imports without bpy.
"""


def _modules():
    from . import operators, properties, ui
    return (properties, operators, ui)


def register():
    for module in _modules():
        module.register()


def unregister():
    for module in reversed(_modules()):
        module.unregister()
