"""Large inputs: Calculate and Wrap on a mesh of a million triangles, as the sidebar runs them.

    HOME=/tmp/benchhome .venv-bpy50/bin/python benchmarks/large.py [--triangles 1000000]
                                                                   [--json out/bench_large.json]

Each job runs in a fresh process (so its peak memory is its own) on a UV sphere target of
5 cm made in Blender, through the same stepped solve the GUI steps from its timer
(api.calculate_steps / api.wrap_steps). Measured: the whole time; the number of progress
steps; the longest step, which is how long Esc can wait before it is seen; peak resident
memory of the process (bpy included) and how much of it the job added. Then a cancel: the
same job stopped after about a second, the time the stop took, and whether the scene is
exactly as before. Not a test: the numbers are for the reader (SPEC 9: at most 2 GB).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JOBS = ("TRIPOD", "WRAP")
LIMIT_GB = 2.0


def peak_rss_gb():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 2 ** 20
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20


def rss_gb():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 2 ** 20
    return float("nan")


def make_target(triangles):
    """A 5 cm UV sphere of about `triangles` triangles, written with foreach_set (fast)."""
    import bpy
    import numpy as np
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from precision import CENTRE, uv_sphere
    stacks = max(8, int(round((triangles / 4) ** 0.5)))
    vertices, tris = uv_sphere(0.05, stacks)
    mesh = bpy.data.meshes.new("Large")
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", (vertices - CENTRE).astype("f4").ravel())
    mesh.loops.add(tris.size)
    mesh.loops.foreach_set("vertex_index", tris.astype("i4").ravel())
    mesh.polygons.add(len(tris))
    mesh.polygons.foreach_set("loop_start", (3 * np.arange(len(tris))).astype("i4"))
    mesh.update()
    obj = bpy.data.objects.new("Large", mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = CENTRE
    return obj


def job(name, triangles, cancel_after):
    """Run in a child process: one job, printed as one JSON line."""
    sys.path.insert(0, str(ROOT))
    import bpy
    import handshape_addon
    handshape_addon.register()
    from handshape_addon import api
    from handshape_addon.blender import keys
    hand = api.add_hand()
    target = make_target(triangles)
    bpy.context.view_layer.update()
    n_tris = len(target.data.polygons)  # all triangles
    before_gb = rss_gb()

    def state():
        return (api.get_joint_angles(hand), api.get_wrist(hand), len(hand.handshape.candidates),
                sorted(fc.data_path for fc in keys.action_fcurves(hand)), sorted(bpy.data.objects.keys()))

    def solve():
        if name == "WRAP":
            return api.wrap_steps(hand, target, frame_start=1, frame_end=60)
        return api.calculate_steps(hand, target, name)

    out = {"job": name, "triangles": n_tris, "rss_before_gb": before_gb}
    if cancel_after is None:
        steps, longest, fractions = 0, 0.0, []
        t0 = last = time.perf_counter()
        it = solve()
        try:
            while True:
                fraction, stage = next(it)
                now = time.perf_counter()
                longest, last = max(longest, now - last), now
                steps += 1
                fractions.append(fraction)
        except StopIteration as done:
            result = done.value
        now = time.perf_counter()
        longest = max(longest, now - last)  # the last step writes the result into the scene
        out.update(seconds=now - t0, steps=steps, longest_step_s=longest, peak_gb=peak_rss_gb(),
                   ok=bool(result.valid if name != "WRAP" else result.contacts))
    else:
        start = state()
        it = solve()
        t0 = time.perf_counter()
        for fraction, stage in it:
            if time.perf_counter() - t0 > cancel_after:
                break
        t1 = time.perf_counter()
        it.close()
        out.update(cancelled_at=fraction, cancelled_stage=stage, stop_s=time.perf_counter() - t1,
                   unchanged=state() == start)
    print("LARGE " + json.dumps(out), flush=True)
    os._exit(0)


def child(name, triangles, cancel_after=None):
    env = dict(os.environ, HOME=tempfile.mkdtemp(prefix="handshape-large-"))
    cmd = [sys.executable, __file__, "--child", name, "--triangles", str(triangles)]
    if cancel_after is not None:
        cmd += ["--cancel-after", str(cancel_after)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    for line in out.stdout.splitlines():
        if line.startswith("LARGE "):
            return json.loads(line[6:])
    raise RuntimeError(f"{name} failed:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--triangles", type=int, default=1_000_000)
    ap.add_argument("--json", type=Path, default=ROOT / "out" / "bench_large.json")
    ap.add_argument("--child")
    ap.add_argument("--cancel-after", type=float)
    args = ap.parse_args()
    if args.child:
        job(args.child, args.triangles, args.cancel_after)
    rows = []
    for name in JOBS:
        run = child(name, args.triangles)
        stop = child(name, args.triangles, cancel_after=1.0)
        rows.append({**run, "cancel": stop})
    print(f"large inputs: one fresh process per job; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores; memory = peak resident set of the whole process (bpy included)")
    print(f"{'job':8} {'triangles':>10} {'time s':>7} {'steps':>6} {'longest step s':>15} {'peak GB':>8} "
          f"{'added GB':>9} {'cancel: stop ms':>16} {'unchanged':>10}")
    for r in rows:
        c = r["cancel"]
        print(f"{r['job']:8} {r['triangles']:>10} {r['seconds']:>7.2f} {r['steps']:>6} {r['longest_step_s']:>15.2f} "
              f"{r['peak_gb']:>8.2f} {r['peak_gb'] - r['rss_before_gb']:>9.2f} {c['stop_s'] * 1000:>16.1f} "
              f"{str(c['unchanged']):>10}")
    worst = max(r["peak_gb"] for r in rows)
    print(f"peak memory {worst:.2f} GB (limit {LIMIT_GB:.0f} GB): {'within' if worst <= LIMIT_GB else 'OVER'}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rows, indent=1))
    print(f"written {args.json}")


if __name__ == "__main__":
    main()
