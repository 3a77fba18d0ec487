"""The add-on's Blender classes and handlers, registered in dependency order."""
import bpy
from bpy.app.handlers import persistent

from . import operators, preferences, properties, ui
from .blender.target import forget_surfaces
from .solver import disk_cache

MODULES = (properties, preferences, operators, ui)


@persistent
def _forget_surfaces_on_load(_dummy):
    # A loaded file's targets are other data: the cached surface only holds memory.
    forget_surfaces()


def _cache_folder():
    """The extension's user folder for data it can rebuild (a checkout's: Blender's user datafiles).

    This module is a subpackage's (bl_ext.<repository>.handshape.handshape_addon); Blender
    names an extension by its first three components. A folder it cannot name costs only
    the cache: registering must not fail for it."""
    package = (__package__ or "").split(".")
    try:
        if package[0] == "bl_ext" and len(package) >= 3:
            return bpy.utils.extension_path_user(".".join(package[:3]), path="cache")
        return bpy.utils.user_resource("DATAFILES", path="handshape/cache")
    except (RuntimeError, ValueError):
        return None


def registered():
    return hasattr(bpy.types.Scene, "handshape")


def register():
    for module in MODULES:
        module.register()
    bpy.app.handlers.load_post.append(_forget_surfaces_on_load)
    disk_cache.set_folder(_cache_folder())


def unregister():
    if _forget_surfaces_on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_forget_surfaces_on_load)
    forget_surfaces()
    disk_cache.set_folder(None)
    for module in reversed(MODULES):
        module.unregister()
