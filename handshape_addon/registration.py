"""The add-on's Blender classes and handlers, registered in dependency order."""
import bpy

from . import operators, preferences, properties, ui

MODULES = (properties, preferences, operators, ui)


def registered():
    return hasattr(bpy.types.Scene, "handshape")


def register():
    for module in MODULES:
        module.register()


def unregister():
    for module in reversed(MODULES):
        module.unregister()
