"""The add-on's Blender classes and handlers, registered in dependency order."""
import bpy
from bpy.app.handlers import persistent

from . import operators, preferences, properties, ui
from .blender.target import forget_surfaces

MODULES = (properties, preferences, operators, ui)


@persistent
def _forget_surfaces_on_load(_dummy):
    # A loaded file's targets are other data: the cached surface only holds memory.
    forget_surfaces()


def registered():
    return hasattr(bpy.types.Scene, "handshape")


def register():
    for module in MODULES:
        module.register()
    bpy.app.handlers.load_post.append(_forget_surfaces_on_load)


def unregister():
    if _forget_surfaces_on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_forget_surfaces_on_load)
    forget_surfaces()
    for module in reversed(MODULES):
        module.unregister()
