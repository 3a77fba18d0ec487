"""One object of a batch, inside a bpy (or Blender) process: open or import it, fit its size,
plan or wrap each grasp type asked, key, save, and report JSON-ready records (records.py).

`run_task` is what a batch worker (worker.py) runs per object; the parent (cli.py, pool.py)
never imports this module, so a crash here costs one object, not the batch.
"""
from __future__ import annotations

import hashlib
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector

from . import api, characters, grip, pool, records, registration
from .blender import gltf, rig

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


def file_hash(path):
    """SHA-256 of the input, so a data set names exactly which bytes each line grasped."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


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
    fresh_scene()
    before = set(bpy.data.objects)
    try:
        IMPORTERS[path.suffix.lower()](str(path))
    except (RuntimeError, KeyError) as exc:
        return None, f"cannot read {path}: {exc}"
    meshes = [o for o in set(bpy.data.objects) - before if o.type == "MESH"]
    if not meshes:
        return None, f"cannot read {path}: no mesh in it"
    return max(meshes, key=lambda o: len(o.data.polygons)), None


def fit_size(fit, seed, path):
    """The largest side (metres) `fit` asks for this object: (low, high) drawn from a generator
    seeded by the seed and the file's name, so the size of an object does not depend on the
    order or the worker that grasps it."""
    low, high = fit
    return low if low == high else random.Random(f"{seed}/{path.name}").uniform(low, high)


def _fit(target, size):
    """Scale the object uniformly so its largest world side is `size`; returns the factor."""
    bpy.context.view_layer.update()
    corners = [target.matrix_world @ Vector(c) for c in target.bound_box]
    largest = max(max(c[i] for c in corners) - min(c[i] for c in corners) for i in range(3))
    if largest <= 0.0:
        return 1.0  # nothing to scale: the planner refuses a flat or empty object with its own reason
    factor = size / largest
    target.scale = target.scale * factor
    bpy.context.view_layer.update()
    return factor


def _hand_for(target, own_hand):
    """The hand to grasp `target` with: the input file's own hand if `own_hand` and it has one;
    else this process's hand (the one a fresh scene holds, or a new one), placed so that the
    object sits in front of its fingers."""
    hand = bpy.context.scene.handshape.hand
    if hand is not None and own_hand:
        return hand
    bpy.context.view_layer.update()
    corners = [target.matrix_world @ Vector(c) for c in target.bound_box]
    location = tuple(sum(corners, Vector()) / 8 - Vector(OBJECT_IN_HAND_FRAME))
    if hand is None:
        return new_hand(location)
    place_hand(hand, location)
    return hand


_saved = {}  # this process's files: its first hand ("hand") and an empty scene holding it ("scene")


def fresh_scene():
    """Make the scene empty but for this process's hand. The first time, an empty scene is given
    a new hand and written to a file; later, that file is opened: 12 ms, against 7 for an empty
    scene and 11 to 17 more to append the hand into it."""
    path = _saved.get("scene")
    if path is not None:
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path))
            ensure_registered()
            return
        except RuntimeError:
            pass  # the file is gone (a cleaned temporary folder): write it again
    bpy.ops.wm.read_homefile(use_empty=True)
    ensure_registered()
    new_hand((0.0, 0.0, 0.0))
    path = Path(tempfile.mkdtemp(prefix="handshape-scene-")) / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True, compress=False)
    _saved["scene"] = path


def place_hand(hand, location):
    """Put the scene's hand at `location`, the only object selected, and active."""
    layer = bpy.context.view_layer
    for obj in layer.objects:
        obj.select_set(False)
    hand.location = location
    layer.objects.active = hand
    hand.select_set(True)
    bpy.context.scene.handshape.hand = hand


def new_hand(location):
    """A new right hand at `location`, made the scene's hand. The first is built; later ones (an
    input .blend without a hand) are appended from that one's file: 11 ms, against 42 to build
    one again."""
    path = _saved.get("hand")
    if path is None:
        hand = api.add_hand(location=location)
        path = Path(tempfile.mkdtemp(prefix="handshape-hand-")) / "hand.blend"
        blocks = {hand, hand.data, *hand.children, *(child.data for child in hand.children)}
        blocks.update(m for child in hand.children for m in child.data.materials if m is not None)
        bpy.data.libraries.write(str(path), blocks)
        _saved["hand"] = path
        return hand
    with bpy.data.libraries.load(str(path), link=False) as (source, appended):
        appended.objects = list(source.objects)
    for library in [lib for lib in bpy.data.libraries if Path(bpy.path.abspath(lib.filepath)) == path]:
        bpy.data.libraries.remove(library)  # appended is local: nothing of the file stays
    for obj in appended.objects:
        bpy.context.collection.objects.link(obj)
    hand = next(obj for obj in appended.objects if obj.type == "ARMATURE")
    for skin in rig.skins(hand).values():
        skin.hide_set(True)  # hidden in the view layer, as rig.py leaves them: a file keeps no view layer
    place_hand(hand, location)
    return hand


def _grasp(hand, target, grasp, task, wrist):
    """Wrap or plan and animate; returns one record body per rank (records.py), with the
    physics check of each valid one when the task asks for it."""
    frames = task.get("frames")
    friction = task.get("friction", 0.5)
    if grasp == "WRAP":
        frames = frames or (1, 60)
        result = api.wrap(hand, target, approach=task.get("approach", "PALM_NORMAL"), frame_start=frames[0],
                          frame_end=frames[1], wrist=wrist, friction=friction)
        bodies, poses = [records.wrap_record(hand, target, result)], [result]
    else:
        frames = frames or (1, 40)
        options = api.PlanOptions(grasp=grasp, friction=friction, keep=max(task.get("candidates", 1), 1),
                                  seed=task.get("seed", 0))
        result = api.calculate(hand, target, options, wrist=wrist)
        if result.valid:
            api.animate(hand, frames[0], frames[1])
        bodies, poses = records.plan_records(hand, target, result, options.keep), result.candidates
    if task.get("physics"):
        # A character plans in world space with the model of its own hand.
        model, space = (characters.character_rig(hand).model, np.eye(4)) if characters.is_character(hand) else (
            api.model_for(hand), None)
        for body, posed in zip(bodies, poses):
            if body["valid"]:
                segments = grip.candidate_segments(hand, model, posed.angles, posed.wrist, space)
                body.update(records.hold_fields(grip.simulate_segments(hand, target, segments, friction,
                                                                       space=space)[0]))
    return bodies


def grasp_one(path, grasp, task, outputs):
    """Grasp one input with one grasp type: the records of its ranks and the times of each stage."""
    times = {}
    start = time.perf_counter()
    base = {"input": str(path), "grasp": grasp}
    target, error = _load(path, task.get("object"))
    if error:
        return [dict(base, valid=False, error=error, unreadable=True)], {"load": time.perf_counter() - start}
    own_file = path.suffix.lower() == ".blend"  # else a mesh, in this worker's fresh scene
    base.update(object=target.name, scale=1.0)
    if task.get("fit"):
        base["scale"] = _fit(target, fit_size(task["fit"], task.get("seed", 0), path))
    times["load"] = time.perf_counter() - start
    start = time.perf_counter()
    try:
        hand = _hand_for(target, own_hand=own_file)
        bpy.context.scene.handshape.target = target
        base["wrist_mode"] = task.get("wrist") or ("KEEP" if characters.is_character(hand) else "MOVE")
        bodies = _grasp(hand, target, grasp, task, base["wrist_mode"])
    except api.HandshapeError as exc:
        bodies = [{"rank": 1, "valid": False, "reason": str(exc)}]
    times["plan"] = time.perf_counter() - start
    start = time.perf_counter()
    blend = outputs.get("blend")
    if blend:
        Path(blend).parent.mkdir(parents=True, exist_ok=True)
        # A mesh's scene was opened from this worker's uncompressed file: compress as the user's
        # preferences say for a new file (an input .blend keeps its own choice).
        given = {} if own_file else {"compress": bpy.context.preferences.filepaths.use_file_compression}
        bpy.ops.wm.save_as_mainfile(filepath=str(blend), **given)
        base["blend"] = str(blend)
    if outputs.get("gltf") and bodies[0].get("valid"):
        base["gltf"] = gltf.export_grasp(hand, target, outputs["gltf"])
    times["write"] = time.perf_counter() - start
    base["time"] = times["plan"]
    return [dict(base, **body) for body in bodies], times


def run_task(task):
    """The messages of one object (a dict from the parent): per grasp type, its lines, then
    its preview (rendered by a process of its own). The lines go first: a preview that outlives
    --timeout leaves them with the parent."""
    path = Path(task["input"])
    digest = file_hash(path) if path.is_file() else None
    for grasp in task["types"]:
        outputs = task["outputs"].get(grasp, {})
        lines, times = grasp_one(path, grasp, task, outputs)
        for line in lines:
            line.update(hash=digest, times=times)
        yield {"lines": lines}
        preview = outputs.get("preview")
        if not preview:
            continue
        if not lines[0].get("valid"):
            yield {"grasp": grasp, "preview_error": "no valid grasp to show"}
            continue
        yield dict(_preview(task, outputs.get("blend"), preview), grasp=grasp)


def _preview(task, blend, png):
    """Render the grasp just made in a process of its own: a Blender without an EGL library
    aborts in the renderer, and that must not take this worker and the object's other grasp
    types with it. Returns the message: the preview, or why there is none."""
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="handshape-preview-") as folder:
        if not blend:
            blend = str(Path(folder) / "grasp.blend")
            bpy.ops.wm.save_as_mainfile(filepath=blend, copy=True)
        try:
            done = subprocess.run(pool.launcher("batch", f"render_saved({blend!r}, {png!r})"), capture_output=True,
                                  text=True, timeout=task.get("timeout"))
        except subprocess.TimeoutExpired:
            return {"preview_error": f"the render took longer than {task['timeout']:g} s"}
    if done.returncode < 0:
        return {"preview_error": f"Blender aborted while rendering ({pool.signal_name(done.returncode)}): "
                                 f"{pool.last_lines(done.stdout + done.stderr)}"}
    if done.returncode != 0:
        return {"preview_error": f"the render failed: {pool.last_lines(done.stderr)}"}
    return {"preview": png, "seconds": time.perf_counter() - start}


def render_saved(blend, png):
    """The preview process: render the saved grasp of `blend` to `png`, then leave (status 0
    when written; without the bpy 4.2 module's teardown, which can crash)."""
    status = 0
    try:
        bpy.ops.wm.open_mainfile(filepath=blend)
        ensure_registered()
        scene = bpy.context.scene
        api.render_preview(scene.handshape.hand, scene.handshape.target, png)
    except (api.HandshapeError, RuntimeError) as exc:
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        status = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
