"""Batch grasps from the command line.

    blender -b --command handshape grasp --input scene.blend --object Cup --type TRIPOD \\
        --output out.blend --json out.json --preview out.png
    python -m handshape_addon.cli grasp --input meshes/ --type PINCH,WRAP --fit 5-10cm --jobs 2 \\
        --timeout 120 --output out/ --json out/grasps.jsonl --resume --export-gltf out/

--input is a .blend (with --object, the mesh to grasp; its scene's hand, or a new one), a mesh
file (.obj, .stl, .ply, .glb, .gltf) or a folder of them. Each object is grasped in a worker
process (pool.py; the tasks of a Dask cluster with --scheduler, dask_pool.py), so a crash or a hang
costs that object's line only; each line is appended to --json the moment its object is done.
The exit status is non-zero when an input could not be read or an object failed. This module
parses, makes the tasks, writes the lines and the summary; it never imports bpy.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

from . import meter, pool

GRASP_TYPES = ("PINCH", "TRIPOD", "FIVE_FINGER", "LATERAL", "WRAP")  # solver.precision.GRASPS and the wrap
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf")  # batch.IMPORTERS
UNITS = {"mm": 0.001, "cm": 0.01, "m": 1.0}
WRIST_MODES = ("MOVE", "KEEP")  # api's wrist: the parent process imports no bpy, so not from there


def grasp_types(text):
    """`PINCH,TRIPOD,WRAP` -> ("PINCH", "TRIPOD", "WRAP")."""
    types = tuple(dict.fromkeys(t.strip().upper() for t in text.split(",") if t.strip()))
    unknown = [t for t in types if t not in GRASP_TYPES]
    if unknown or not types:
        raise argparse.ArgumentTypeError(f"unknown grasp type {', '.join(unknown) or text!r}: use "
                                         f"{', '.join(GRASP_TYPES)}, several with commas")
    return types


def fit_range(text):
    """`8cm` -> (0.08, 0.08); `5-10cm` -> (0.05, 0.10); metres."""
    match = re.fullmatch(r"\s*([0-9.]+)\s*(?:-\s*([0-9.]+))?\s*(mm|cm|m)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"{text!r}: give a size with its unit, 8cm, or a range, 5-10cm")
    low = float(match[1]) * UNITS[match[3]]
    high = float(match[2]) * UNITS[match[3]] if match[2] else low
    if not 0.0 < low <= high:
        raise argparse.ArgumentTypeError(f"{text!r}: the sizes must be positive, the smaller first")
    return low, high


def parser():
    p = argparse.ArgumentParser(prog="handshape", description="Handshape: plan grasps headless.")
    sub = p.add_subparsers(dest="command", required=True)
    g = sub.add_parser("grasp", help="plan (or wrap), key the animation, save, report")
    g.add_argument("--input", required=True, help=".blend, mesh file or folder of mesh files")
    g.add_argument("--object", help="in a .blend: the mesh object to grasp (default: the scene's target)")
    g.add_argument("--type", default=("PINCH",), type=grasp_types,
                   help="grasp types, comma-separated: a line per object and type (default PINCH)")
    g.add_argument("--friction", type=float, default=0.5)
    g.add_argument("--wrist", choices=WRIST_MODES,
                   help="MOVE places the hand for the grasp (a Handshape hand's default; a character's through its "
                        "IK hand control), KEEP closes only the digits from where the hand is (a character's default)")
    g.add_argument("--approach", choices=("PALM_NORMAL", "HOLD"), default="PALM_NORMAL",
                   help="the WRAP's approach: along the palm normal (default), or HOLD (Best Hold: while the physics "
                        "check drops the object, the palm from the other sides; the wrap holding in most directions)")
    g.add_argument("--frames", type=int, nargs=2, default=None, metavar=("START", "END"),
                   help="frame range of the keys (default 1 40; 1 60 for WRAP)")
    g.add_argument("--fit", type=fit_range, help="scale each object so its largest side is this size (8cm), "
                                                 "or a size drawn per object from a range (5-10cm)")
    g.add_argument("--seed", type=int, default=0, help="seed of the planner and of --fit's sizes (default 0)")
    g.add_argument("--candidates", type=int, default=1, metavar="K",
                   help="a line for each of the K best candidates of a precision grasp, with its rank")
    g.add_argument("--output", help="the .blend to write (a folder for a folder input)")
    g.add_argument("--json", help="metrics as JSON lines, appended as each object finishes")
    g.add_argument("--preview", help="contact-sheet PNG (a folder for a folder input)")
    g.add_argument("--export-gltf", metavar="GLB", help="the keyed hand and the object as binary glTF, for a valid "
                                                        "grasp (a folder for a folder input)")
    g.add_argument("--physics", action="store_true",
                   help="simulate each valid grasp holding its object (Test Grip): holds and per-direction figures")
    g.add_argument("--resume", action="store_true", help="skip the objects and types --json already holds")
    g.add_argument("--timeout", type=float, help="seconds an object may take before it is stopped")
    g.add_argument("--jobs", type=int, default=1, help="worker processes on this machine (default 1)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="send the objects to this Dask scheduler (tcp://host:8786) instead of --jobs; needs distributed")
    return p


def _outputs(args, path, folder):
    """{type: {"blend": path, "preview": path}} of one input: one file per type when there are several."""
    out = {}
    for grasp in args.type:
        suffix = f"_{grasp.lower()}" if len(args.type) > 1 else ""
        files = {}
        for key, given, ext in (("blend", args.output, ".blend"), ("preview", args.preview, ".png"),
                                ("gltf", args.export_gltf, ".glb")):
            if given and folder:
                files[key] = str(Path(given) / f"{path.stem}{suffix}{ext}")
            elif given:
                files[key] = str(Path(given).with_name(f"{Path(given).stem}{suffix}{Path(given).suffix}"))
        out[grasp] = files
    return out


def tasks_of(args, source, done=frozenset()):
    """One task per input object, without the grasp types `done` holds for it."""
    folder = source.is_dir()
    inputs = sorted(p for p in source.iterdir() if p.suffix.lower() in MESH_SUFFIXES) if folder else [source]
    tasks = []
    for path in inputs:
        types = [t for t in args.type if (str(path), t) not in done]
        if types:
            tasks.append({"input": str(path), "object": args.object, "types": types, "friction": args.friction,
                          "frames": args.frames, "fit": args.fit, "seed": args.seed, "candidates": args.candidates,
                          "wrist": args.wrist, "approach": args.approach, "physics": args.physics,
                          "timeout": args.timeout,
                          "outputs": _outputs(args, path, folder)})
    return tasks


def finished_lines(path):
    """(input, grasp) pairs a JSON-lines file holds; a last line cut short by a kill is dropped
    from the file, so the lines appended after it stay one per line."""
    path = Path(path)
    if not path.exists():
        return set()
    data = path.read_bytes()
    complete = data[:data.rfind(b"\n") + 1]
    if len(complete) < len(data):
        os.truncate(path, len(complete))
    done = set()
    for line in complete.decode().splitlines():
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        done.add((record.get("input"), record.get("grasp")))
    return done


class Output:
    """Where the lines go: appended to --json and flushed at once (or to stdout without it)."""

    def __init__(self, path, resume):
        self.file = None
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            self.file = open(path, "a" if resume else "w")

    def write(self, lines):
        text = "".join(json.dumps(line) + "\n" for line in lines)
        stream = self.file or sys.stdout
        stream.write(text)  # one write per object: a kill leaves whole objects, at most one line cut
        stream.flush()
        if self.file:
            os.fsync(self.file.fileno())

    def close(self):
        if self.file:
            self.file.close()


def _engine(args):
    """What runs the tasks: worker processes here, or a Dask cluster (raises ImportError without Dask)."""
    if args.scheduler:
        from . import dask_pool  # Dask is optional: only a batch sent to a cluster needs it
        return lambda tasks: dask_pool.run(tasks, args.scheduler, args.timeout)
    return lambda tasks: pool.run_local(tasks, max(args.jobs, 1), args.timeout)


def _summary(counts, objects, skipped, seconds):
    rate = objects / seconds if seconds > 0 else 0.0
    return (f"handshape: {objects} inputs in {seconds:.1f} s ({rate:.2f} objects/s), {counts['lines']} lines: "
            f"{counts['grasped']} grasped, {counts['invalid']} without a valid grasp, {counts['unreadable']} "
            f"unreadable, {counts['failed']} failed (crash, timeout or error)"
            + (f"; {skipped} inputs already done (--resume)" if skipped else ""))


def _count(counts, lines):
    for line in lines:
        counts["lines"] += 1
        kind = ("unreadable" if line.get("unreadable") else "failed") if line.get("error") else \
            "grasped" if line.get("valid") else "invalid"
        counts[kind] += line.get("rank", 1) == 1


def command(argv):
    """`handshape grasp ...`: the entry point of `blender --command handshape` (bpy.utils.register_cli_command)
    and of `python -m handshape_addon.cli`; returns the exit status."""
    args = parser().parse_args(list(argv))
    source = Path(args.input)
    if not source.exists():
        print(f"handshape: {source} does not exist", file=sys.stderr)
        return 1
    try:
        engine = _engine(args)
    except ImportError as exc:
        print(f"handshape: --scheduler needs Dask's distributed package ({exc}): pip install distributed",
              file=sys.stderr)
        return 2
    done = finished_lines(args.json) if args.resume and args.json else set()
    tasks = tasks_of(args, source, done)
    skipped = len(tasks_of(args, source)) - len(tasks)
    output = Output(args.json, args.resume)
    counts = dict.fromkeys(("lines", "grasped", "invalid", "unreadable", "failed"), 0)
    progress = meter.Meter(len(tasks))
    start = time.monotonic()
    try:
        for _, lines in engine(tasks):
            output.write(lines)
            _count(counts, lines)
            progress.update(any(line.get("error") for line in lines))
    finally:
        progress.close()
        output.close()
    print(_summary(counts, len(tasks), skipped, time.monotonic() - start), flush=True)
    return 1 if counts["unreadable"] or counts["failed"] else 0


if __name__ == "__main__":
    sys.exit(command(sys.argv[1:]))
