"""Handshape: an anatomical hand rig for Blender that poses itself to grasp objects."""
from . import operators, properties, ui

_modules = (properties, operators, ui)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
