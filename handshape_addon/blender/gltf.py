"""The keyed hand and the object it grasps as one binary glTF (.glb), by Blender's own exporter.

A data set takes the hand as a skinned mesh on its armature with the keys sampled per frame
(the armature's constraints and drivers, the DIP coupling among them, baked into the bones'
motion: another engine evaluates none of them), and the object where the grasp found it.
The capsules are collision proxies, not the hand's look: only an older hand without its
smooth mesh exports them instead.
"""
from __future__ import annotations

from pathlib import Path

import bpy

from . import rig


def export_grasp(hand, target, filepath):
    """Write `hand` (armature, its smooth skin, its action) and `target` to `filepath` (.glb).

    Selection and visibility are the exporter's inputs: they are set for the export and put
    back after it, so the scene is as it was."""
    path = Path(filepath)
    path.parent.mkdir(parents=True, exist_ok=True)
    view_layer = bpy.context.view_layer
    objects = [hand, *rig.rendered(hand), target]
    saved_selection = {o.name: o.select_get() for o in view_layer.objects}
    saved_hidden = {o.name: (o.hide_get(), o.hide_select) for o in objects}
    saved_active = view_layer.objects.active
    try:
        for o in view_layer.objects:
            o.select_set(False)
        for o in objects:
            o.hide_select = False
            o.hide_set(False)
            o.select_set(True)
        view_layer.objects.active = hand
        bpy.ops.export_scene.gltf(filepath=str(path), export_format="GLB", use_selection=True,
                                  export_animations=True, export_force_sampling=True, export_skins=True)
    finally:
        for o in view_layer.objects:
            o.select_set(saved_selection.get(o.name, False))
        for o in objects:
            o.hide_set(saved_hidden[o.name][0])
            o.hide_select = saved_hidden[o.name][1]
        view_layer.objects.active = saved_active
    return str(path)
