"""The operators: each reads its options, calls `api` and reports (shared behaviour in base.py)."""
import bpy

from . import grasp, hand, physics, preview

classes = hand.classes + grasp.classes + physics.classes + preview.classes
register, unregister = bpy.utils.register_classes_factory(classes)
