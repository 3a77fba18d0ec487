"""Batch benchmark (issue 13): objects per second with 1 and 2 worker processes, the time per
object split into load, plan, write and preview, and the memory of a worker.

    HOME=/tmp/benchhome .venv-bpy50/bin/python benchmarks/batch.py [--objects 200] [--rounds 3]
                                                                   [--previews 4] [--json out/bench_batch.json]

Makes `--objects` meshes of about 5k triangles (ellipsoids and rounded boxes, as OBJ, STL and
PLY, from 3 cm to 2 m, fitted to 6-9 cm) and grasps them with `--jobs 1` and `--jobs 2` (PINCH, no
previews; a .blend written per object), `--rounds` times, the order of the two swapped each
round: this machine's speed drifts by 10-15% within minutes, so a speed-up is the ratio of the
two runs of one round, and the figures are medians over the rounds. Then `--previews` of them
with previews. A worker's memory is the largest peak resident size among this process's
finished children (the workers and preview processes).
Not a test: nothing here passes or fails; on a machine shared with other work, say so beside
the figures.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from handshape_addon import cli  # noqa: E402

TARGET_SPEEDUP = 1.8
TARGET_PER_CORE = 5.0  # objects per second per core, 5k triangles, no previews
TRIANGLES = 5120
SUFFIXES = (".obj", ".stl", ".ply")
SIZES = (0.03, 0.3, 2.0, 0.1)


def make_meshes(folder, count):
    """`count` meshes of 5120 triangles (an icosphere of 5 subdivisions, stretched or squared)."""
    folder.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    saved, devnull = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)  # the exporters' chatter would bury the table
    try:
        _export_meshes(folder, count)
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _export_meshes(folder, count):
    exporters = {".obj": bpy.ops.wm.obj_export, ".stl": bpy.ops.wm.stl_export, ".ply": bpy.ops.wm.ply_export}
    for k in range(count):
        bpy.ops.wm.read_homefile(use_empty=True)
        size = SIZES[k % len(SIZES)]
        bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=5, radius=size / 2)
        obj = bpy.context.active_object
        assert len(obj.data.polygons) == TRIANGLES
        obj.scale = (1.0, 0.6 + 0.1 * (k % 4), 1.0 + 0.25 * (k % 3))
        if k % 2:
            obj.modifiers.new("square", "CAST").cast_type = "CUBOID"
        suffix = SUFFIXES[k % len(SUFFIXES)]
        exporters[suffix](filepath=str(folder / f"mesh{k:03d}{suffix}"))
    bpy.ops.wm.read_homefile(use_empty=True)


def run(folder, jobs, out, extra=()):
    start = time.perf_counter()
    status = cli.command(["grasp", "--input", str(folder), "--fit", "6-9cm", "--jobs", str(jobs), "--json", str(out),
                          "--output", str(out.with_suffix("")), *map(str, extra)])
    seconds = time.perf_counter() - start
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    stages = {stage: statistics.median(line["times"][stage] for line in lines if stage in line.get("times", {}))
              for stage in ("load", "plan", "write", "preview") if any(stage in line.get("times", {}) for line in lines)}
    return {"jobs": jobs, "objects": len(lines), "status": status, "seconds": seconds,
            "objects_per_s": len(lines) / seconds, "valid": sum(bool(line.get("valid")) for line in lines),
            "median_s": stages}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--previews", type=int, default=4)
    parser.add_argument("--json")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="handshape-bench-batch-"))
    make_meshes(work / "in", args.objects)
    make_meshes(work / "few", args.previews)
    make_meshes(work / "warm", 1)
    # Untimed: the first batch after a solver change builds its opposition library (seconds),
    # which every later worker loads from disk; timing it would favour the runs after it.
    warm = run(work / "warm", 1, work / "warm.jsonl")
    rounds = []
    for k in range(args.rounds):
        order = (1, 2) if k % 2 == 0 else (2, 1)
        runs = {jobs: run(work / "in", jobs, work / f"round{k}-jobs{jobs}.jsonl") for jobs in order}
        rounds.append([runs[1], runs[2]])
    rows = [row for pair in rounds for row in pair]
    if args.previews:
        rows.append(dict(run(work / "few", 1, work / "previews.jsonl", ("--preview", work / "png")),
                         jobs="1 + previews"))
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    speedups = [two["objects_per_s"] / one["objects_per_s"] for one, two in rounds]
    rate = {jobs: statistics.median(pair[jobs - 1]["objects_per_s"] for pair in rounds) for jobs in (1, 2)}
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end")
    print(f"{'round':>5} {'jobs':>14} {'objects':>7} {'valid':>5} {'wall s':>7} {'obj/s':>6}  median s per object")
    for k, r in enumerate(rows):
        stages = "  ".join(f"{name} {v:.3f}" for name, v in r["median_s"].items())
        number = k // 2 + 1 if k < 2 * len(rounds) else ""
        print(f"{number!s:>5} {r['jobs']!s:>14} {r['objects']:>7} {r['valid']:>5} {r['seconds']:>7.1f} "
              f"{r['objects_per_s']:>6.2f}  {stages}")
    inside = sum(rounds[0][0]["median_s"].values())
    print(f"warm-up, untimed: 1 object in {warm['seconds']:.1f} s (a worker's start, the opposition library)")
    print(f"in a worker, one object (the medians of round 1, 1 worker): {inside:.3f} s, {1 / inside:.2f} objects/s; "
          "the wall rates add each worker's start (bpy and the add-on, about a second)")
    print(f"speed-up 1 -> 2 workers, per round: {', '.join(f'{x:.2f}x' for x in speedups)}; median "
          f"{statistics.median(speedups):.2f}x (target {TARGET_SPEEDUP}x), scaling efficiency "
          f"{statistics.median(speedups) / 2:.0%}")
    print(f"objects/s per core, medians over the rounds: {rate[1]:.2f} with 1 worker, {rate[2] / 2:.2f} with 2 "
          f"(target {TARGET_PER_CORE})")
    print(f"largest worker peak memory: {peak_mb:.0f} MB")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"rows": rows, "speedups": speedups, "worker_peak_mb": peak_mb,
                                               "load_average": os.getloadavg()}, indent=1))


if __name__ == "__main__":
    main()
