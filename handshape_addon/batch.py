"""One input of the command line (cli.py): open or import it, plan or wrap, key, save, report.

Returns a JSON-ready record per input; an input that cannot be read is a record too.
"""
from __future__ import annotations

import time
from pathlib import Path

import bpy
from mathutils import Vector

from . import api, registration

# Where a new hand puts the object: in front of its fingers, palm side (hand frame, metres).
OBJECT_IN_HAND_FRAME = (0.3, 0.05, 0.0)
IMPORTERS = {".obj": lambda f: bpy.ops.wm.obj_import(filepath=f), ".stl": lambda f: bpy.ops.wm.stl_import(filepath=f),
             ".ply": lambda f: bpy.ops.wm.ply_import(filepath=f),
             ".glb": lambda f: bpy.ops.import_scene.gltf(filepath=f),
             ".gltf": lambda f: bpy.ops.import_scene.gltf(filepath=f)}


def ensure_registered():
    """Register the add-on's classes in a bpy module that has not (python -m handshape_addon.cli)."""
    if not registration.registered():
        registration.register()


def _load(path, object_name):
    """Open or import the input; return (target object, error message or None)."""
    if path.suffix.lower() == ".blend":
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path))
        except RuntimeError as exc:
            return None, f"cannot open {path}: {exc}"
        ensure_registered()
        scene = bpy.context.scene
        target = bpy.data.objects.get(object_name) if object_name else scene.handshape.target
        if target is None:
            return None, f"{path}: no object {object_name!r}" if object_name else f"{path}: give --object"
        return target, None
    bpy.ops.wm.read_homefile(use_empty=True)
    ensure_registered()
    before = set(bpy.data.objects)
    try:
        IMPORTERS[path.suffix.lower()](str(path))
    except (RuntimeError, KeyError) as exc:
        return None, f"cannot read {path}: {exc}"
    meshes = [o for o in set(bpy.data.objects) - before if o.type == "MESH"]
    if not meshes:
        return None, f"cannot read {path}: no mesh in it"
    return max(meshes, key=lambda o: len(o.data.polygons)), None


def _hand_for(target):
    """The scene's hand, or a new right hand placed so that the object sits in front of its fingers."""
    hand = bpy.context.scene.handshape.hand
    if hand is not None:
        return hand
    bpy.context.view_layer.update()
    corners = [target.matrix_world @ Vector(c) for c in target.bound_box]
    centre = sum(corners, Vector()) / 8
    return api.add_hand(location=tuple(centre - Vector(OBJECT_IN_HAND_FRAME)))


def _grasp(hand, target, grasp, friction, frames, record):
    """Wrap or plan and animate; the metrics go into `record`."""
    if grasp == "WRAP":
        frames = frames or (1, 60)
        result = api.wrap(hand, target, frame_start=frames[0], frame_end=frames[1])
        record.update(valid=True, contact_ratio=result.contact_ratio, penetration=result.max_penetration,
                      contacts=list(result.contacts), warnings=list(result.warnings))
        return
    frames = frames or (1, 40)
    result = api.calculate(hand, target, api.PlanOptions(grasp=grasp, friction=friction))
    m = result.best.metrics if result.best else {}
    record.update(valid=result.valid, epsilon=m.get("epsilon"), u=m.get("u"), gap=m.get("max_gap"),
                  penetration=m.get("max_penetration"), force_closure=m.get("force_closure"), reason=result.reason)
    if result.valid:
        api.animate(hand, frames[0], frames[1])


def grasp_file(path, grasp, object_name=None, friction=0.5, frames=None, output=None, preview=None):
    """Grasp one input file; returns (record dict, readable)."""
    record = {"input": str(path), "grasp": grasp}
    target, error = _load(path, object_name)
    if error:
        record.update(valid=False, error=error)
        return record, False
    record["object"] = target.name
    start = time.perf_counter()
    try:
        hand = _hand_for(target)
        bpy.context.scene.handshape.target = target
        _grasp(hand, target, grasp, friction, frames, record)
    except api.HandshapeError as exc:
        record.update(valid=False, reason=str(exc))
    record["time"] = time.perf_counter() - start
    if record.get("epsilon") is not None and record["epsilon"] != record["epsilon"]:
        record["epsilon"] = None  # not computed (NaN is not JSON)
    if output:
        Path(output).parent.mkdir(parents=True, exist_ok=True)
        bpy.ops.wm.save_as_mainfile(filepath=str(output))
        record["blend"] = str(output)
    if preview and record.get("valid"):
        record["preview"] = api.render_preview(hand, target, str(preview))
    return record, True
