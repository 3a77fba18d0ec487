"""Batch grasps from the command line.

    blender -b --command handshape grasp --input scene.blend --object Cup --type TRIPOD \\
        --output out.blend --json out.json --preview out.png
    python -m handshape_addon.cli grasp --input meshes/ --type WRAP --output out/ --json out/grasps.jsonl

--input is a .blend (with --object, the mesh to grasp; its scene's hand, or a new one), a mesh
file (.obj, .stl, .ply, .glb, .gltf) or a folder of them (one JSON line, one .blend and one
preview per object, then a summary). The exit status is non-zero only when an input could
not be read.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

GRASP_TYPES = ("PINCH", "TRIPOD", "FIVE_FINGER", "LATERAL", "WRAP")
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf")
# Where a new hand puts the object: in front of its fingers, palm side (hand frame, metres).
OBJECT_IN_HAND_FRAME = (0.3, 0.05, 0.0)


def parser():
    p = argparse.ArgumentParser(prog="handshape", description="Handshape: plan grasps headless.")
    sub = p.add_subparsers(dest="command", required=True)
    g = sub.add_parser("grasp", help="plan (or wrap), key the animation, save, report")
    g.add_argument("--input", required=True, help=".blend, mesh file or folder of mesh files")
    g.add_argument("--object", help="in a .blend: the mesh object to grasp (default: the scene's target)")
    g.add_argument("--type", default="PINCH", choices=GRASP_TYPES, help="grasp type (default PINCH)")
    g.add_argument("--friction", type=float, default=0.5)
    g.add_argument("--frames", type=int, nargs=2, default=None, metavar=("START", "END"),
                   help="frame range of the keys (default 1 40; 1 60 for WRAP)")
    g.add_argument("--output", help="the .blend to write (a folder for a folder input)")
    g.add_argument("--json", help="metrics as JSON (one line per object for a folder input)")
    g.add_argument("--preview", help="contact-sheet PNG (a folder for a folder input)")
    return p


def _ensure_registered():
    import bpy
    if not hasattr(bpy.types.Scene, "handshape"):
        from . import register
        register()


def _load(path, object_name):
    """Open or import the input; return (target object, error message or None)."""
    import bpy
    if path.suffix.lower() == ".blend":
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path))
        except RuntimeError as exc:
            return None, f"cannot open {path}: {exc}"
        _ensure_registered()
        scene = bpy.context.scene
        target = bpy.data.objects.get(object_name) if object_name else scene.handshape.target
        if target is None:
            return None, f"{path}: no object {object_name!r}" if object_name else f"{path}: give --object"
        return target, None
    bpy.ops.wm.read_homefile(use_empty=True)
    _ensure_registered()
    importers = {".obj": lambda f: bpy.ops.wm.obj_import(filepath=f), ".stl": lambda f: bpy.ops.wm.stl_import(filepath=f),
                 ".ply": lambda f: bpy.ops.wm.ply_import(filepath=f),
                 ".glb": lambda f: bpy.ops.import_scene.gltf(filepath=f),
                 ".gltf": lambda f: bpy.ops.import_scene.gltf(filepath=f)}
    before = set(bpy.data.objects)
    try:
        importers[path.suffix.lower()](str(path))
    except (RuntimeError, KeyError) as exc:
        return None, f"cannot read {path}: {exc}"
    meshes = [o for o in set(bpy.data.objects) - before if o.type == "MESH"]
    if not meshes:
        return None, f"cannot read {path}: no mesh in it"
    return max(meshes, key=lambda o: len(o.data.polygons)), None


def _hand_for(target):
    """The scene's hand, or a new right hand placed so that the object sits in front of its fingers."""
    import bpy
    from mathutils import Vector

    from . import api
    hand = bpy.context.scene.handshape.hand
    if hand is not None:
        return hand
    bpy.context.view_layer.update()
    corners = [target.matrix_world @ Vector(c) for c in target.bound_box]
    centre = sum(corners, Vector()) / 8
    return api.add_hand(location=tuple(centre - Vector(OBJECT_IN_HAND_FRAME)))


def grasp_one(path, args, output=None, preview=None):
    """Grasp one input; returns (record dict, readable)."""
    import bpy

    from . import api
    record = {"input": str(path), "grasp": args.type}
    target, error = _load(path, args.object)
    if error:
        record.update(valid=False, error=error)
        return record, False
    record["object"] = target.name
    start = time.perf_counter()
    try:
        hand = _hand_for(target)
        bpy.context.scene.handshape.target = target
        if args.type == "WRAP":
            frames = args.frames or (1, 60)
            result = api.wrap(hand, target, frame_start=frames[0], frame_end=frames[1])
            record.update(valid=True, contact_ratio=result.contact_ratio, penetration=result.max_penetration,
                          contacts=list(result.contacts), warnings=list(result.warnings))
        else:
            frames = args.frames or (1, 40)
            result = api.calculate(hand, target, args.type, args.friction)
            m = result.best.metrics if result.best else {}
            record.update(valid=result.valid, epsilon=m.get("epsilon"), u=m.get("u"), gap=m.get("max_gap"),
                          penetration=m.get("max_penetration"), force_closure=m.get("force_closure"),
                          reason=result.reason)
            if result.valid:
                api.animate(hand, frames[0], frames[1])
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


def _write_json(path, records):
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text("".join(json.dumps(r) + "\n" for r in records))


def run(argv):
    args = parser().parse_args(argv)
    source = Path(args.input)
    if source.is_dir():
        inputs = sorted(p for p in source.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
        out_dir = Path(args.output) if args.output else None
        prev_dir = Path(args.preview) if args.preview else None
        records, unreadable = [], 0
        for path in inputs:
            record, readable = grasp_one(path, args, out_dir / f"{path.stem}.blend" if out_dir else None,
                                         prev_dir / f"{path.stem}.png" if prev_dir else None)
            unreadable += not readable
            records.append(record)
            print(json.dumps(record), flush=True)
            _write_json(args.json, records)  # after every object: a long batch leaves partial results
        valid = sum(bool(r.get("valid")) for r in records)
        print(f"handshape: {len(records)} inputs, {valid} grasped, {len(records) - valid - unreadable} without a "
              f"valid grasp, {unreadable} unreadable", flush=True)
        return 1 if unreadable else 0
    if not source.exists():
        print(f"handshape: {source} does not exist", file=sys.stderr)
        return 1
    record, readable = grasp_one(source, args, args.output, args.preview)
    _write_json(args.json, [record])
    print(json.dumps(record), flush=True)
    return 0 if readable else 1


def command(argv):
    """Entry point of `blender --command handshape ...` (bpy.utils.register_cli_command)."""
    return run(list(argv))


if __name__ == "__main__":
    import os
    _ensure_registered()
    status = run(sys.argv[1:])
    sys.stdout.flush()
    sys.stderr.flush()
    # The bpy 4.2 module can crash while the interpreter tears it down, after all the work
    # is done: leave without the teardown so the exit status is the command's own.
    os._exit(status)
