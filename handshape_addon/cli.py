"""Batch grasps from the command line.

    blender -b --command handshape grasp --input scene.blend --object Cup --type TRIPOD \\
        --output out.blend --json out.json --preview out.png
    python -m handshape_addon.cli grasp --input meshes/ --type WRAP --output out/ --json out/grasps.jsonl

--input is a .blend (with --object, the mesh to grasp; its scene's hand, or a new one), a mesh
file (.obj, .stl, .ply, .glb, .gltf) or a folder of them (one JSON line, one .blend and one
preview per object, then a summary). The exit status is non-zero only when an input could
not be read. The work on each input is batch.py's; this module parses and loops.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

GRASP_TYPES = ("PINCH", "TRIPOD", "FIVE_FINGER", "LATERAL", "WRAP")  # solver.precision.GRASPS and the wrap
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf")  # batch.IMPORTERS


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


def _write_json(path, records):
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text("".join(json.dumps(r) + "\n" for r in records))


def _grasp_folder(args, source, grasp_file):
    inputs = sorted(p for p in source.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    out_dir = Path(args.output) if args.output else None
    prev_dir = Path(args.preview) if args.preview else None
    records, unreadable = [], 0
    for path in inputs:
        record, readable = grasp_file(path, out_dir / f"{path.stem}.blend" if out_dir else None,
                                      prev_dir / f"{path.stem}.png" if prev_dir else None)
        unreadable += not readable
        records.append(record)
        print(json.dumps(record), flush=True)
        _write_json(args.json, records)  # after every object: a long batch leaves partial results
    valid = sum(bool(r.get("valid")) for r in records)
    print(f"handshape: {len(records)} inputs, {valid} grasped, {len(records) - valid - unreadable} without a "
          f"valid grasp, {unreadable} unreadable", flush=True)
    return 1 if unreadable else 0


def command(argv):
    """`handshape grasp ...`: the entry point of `blender --command handshape` (bpy.utils.register_cli_command)
    and of `python -m handshape_addon.cli`; returns the exit status."""
    args = parser().parse_args(list(argv))
    source = Path(args.input)
    if not source.exists():
        print(f"handshape: {source} does not exist", file=sys.stderr)
        return 1
    from . import batch  # bpy and the whole add-on: only once there is work, so --help stays light

    def grasp_file(path, output, preview):
        return batch.grasp_file(path, args.type, args.object, args.friction, args.frames, output, preview)

    if source.is_dir():
        return _grasp_folder(args, source, grasp_file)
    record, readable = grasp_file(source, args.output, args.preview)
    _write_json(args.json, [record])
    print(json.dumps(record), flush=True)
    return 0 if readable else 1


if __name__ == "__main__":
    from . import batch  # run by the bpy module: register the add-on before any file is read
    batch.ensure_registered()
    status = command(sys.argv[1:])
    sys.stdout.flush()
    sys.stderr.flush()
    # The bpy 4.2 module can crash while the interpreter tears it down, after all the work
    # is done: leave without the teardown so the exit status is the command's own.
    os._exit(status)
