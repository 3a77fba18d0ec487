"""Wrap (power grasp) benchmark: closing times on primitives and on meshes through Blender's BVH.

    HOME=/tmp/benchhome .venv-bpy50/bin/python benchmarks/wrap.py [--repeats 5]
                                                                  [--json out/bench_wrap.json] [--quick]

Needs the bpy module (the meshes are queried with mathutils' BVH trees, as in the add-on).
Prints a table and the SPEC target beside the measured figures; writes the same as JSON.
Not a test: nothing here passes or fails, the numbers are for the reader. `--quick` runs
one primitive and the 1k mesh with 2 repeats.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

# The bpy wheel puts mathutils on the path only once bpy is imported.
import bpy
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from handshape_addon.blender.bvh import BVHOverlapQuery, BVHSurface  # noqa: E402
from handshape_addon.solver import load_model  # noqa: E402
from handshape_addon.solver import wrap as wrap_solver  # noqa: E402
from handshape_addon.solver.tolerances import WRAP_PENETRATION_TOL  # noqa: E402
from handshape_addon.solver.surface import Box, Cylinder, Sphere  # noqa: E402
# uv_sphere already places its sphere at precision's CENTRE, which is this benchmark's centre too.
from precision import CENTRE, MESH_STACKS, fmt, mm, uv_sphere  # noqa: E402

SPEC_MESH_20K_MS = 300.0
MESH_DIAMETER = 0.05
STEP_DEGREES = 2.0  # the Wrap operator's default


# -- cases ----------------------------------------------------------------------------------

def primitive_cases(quick):
    shapes = [(f"cylinder {d * 100:g} cm", Cylinder(CENTRE, np.eye(3), d / 2, 0.15)) for d in (0.03, 0.04, 0.06)]
    shapes += [("box 4x4x12 cm", Box(CENTRE, np.eye(3), (0.04, 0.04, 0.12)))]
    shapes += [(f"sphere {d * 100:g} cm", Sphere(CENTRE, d / 2)) for d in (0.05, 0.08)]
    if quick:
        shapes = shapes[1:2]
    return [{"case": name, "kind": "primitive", "surface": surface, "query": None} for name, surface in shapes]


def mesh_cases(model, quick):
    cases = []
    for label, stacks in MESH_STACKS.items():
        if quick and label != "1k":
            continue
        vertices, triangles = uv_sphere(MESH_DIAMETER, stacks)
        t0 = time.perf_counter()
        surface = BVHSurface(vertices, triangles)
        t1 = time.perf_counter()
        query = BVHOverlapQuery(surface, vertices, triangles, model)
        t2 = time.perf_counter()
        cases.append({"case": f"mesh sphere {label}", "kind": "mesh", "mesh": label, "triangles": len(triangles),
                      "surface_build_ms": (t1 - t0) * 1000, "query_build_ms": (t2 - t1) * 1000,
                      "surface": surface, "query": query})
    return cases


# -- measurement ----------------------------------------------------------------------------

def run_wrap(model, surface, query, repeats):
    t0 = time.perf_counter()
    try:
        result = wrap_solver.wrap(model, surface, query, step_degrees=STEP_DEGREES)
    except wrap_solver.WrapError as exc:
        return {"refused": str(exc)}
    first_ms = (time.perf_counter() - t0) * 1000
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        wrap_solver.wrap(model, surface, query, step_degrees=STEP_DEGREES)
        times.append((time.perf_counter() - t0) * 1000)
    # The wrap is deterministic (its object sampling has a fixed seed): the warm-up's result is every call's.
    return {"first_ms": first_ms, "times_ms": times, "median_ms": statistics.median(times), "worst_ms": max(times),
            "contact_ratio": result.contact_ratio, "max_penetration": result.max_penetration,
            "contacts": result.contacts, "stops": [list(stop) for stop in result.stops],
            "warnings": result.warnings}


# -- report ---------------------------------------------------------------------------------

def print_table(rows):
    header = (f"{'case':<22}{'triangles':>10}{'build':>8}{'median':>8}{'worst':>8}"
              f"{'ratio':>7}{'pen mm':>8}{'bones':>7}")
    print(header)
    print("-" * len(header))
    for r in rows:
        w = r["wrap"]
        if "refused" in w:
            print(f"{r['case']:<22}  refused: {w['refused']}")
            continue
        build = r["surface_build_ms"] + r["query_build_ms"] if r["kind"] == "mesh" else None
        print(f"{r['case']:<22}{fmt(r.get('triangles'), '{:d}'):>10}{fmt(build):>8}{fmt(w['median_ms']):>8}"
              f"{fmt(w['worst_ms']):>8}{fmt(w['contact_ratio'], '{:.2f}'):>7}"
              f"{fmt(mm(w['max_penetration']), '{:.2f}'):>8}{len(w['contacts']):>7}")


def summarise(rows):
    ran = [r for r in rows if "refused" not in r["wrap"]]
    mesh = {r["mesh"]: r for r in ran if r["kind"] == "mesh"}
    prim = [r for r in ran if r["kind"] == "primitive"]
    s = {"primitive_median_ms": statistics.median([t for r in prim for t in r["wrap"]["times_ms"]]) if prim else None,
         "mesh_build_ms": {f"{k} ({r['triangles']} triangles)": {"surface": r["surface_build_ms"],
                                                                 "query": r["query_build_ms"]}
                           for k, r in mesh.items()},
         "mesh_median_ms": {k: r["wrap"]["median_ms"] for k, r in mesh.items()},
         "max_penetration_mm": max((mm(r["wrap"]["max_penetration"]) for r in ran), default=None)}
    if "1k" in mesh and "100k" in mesh:
        s["growth_1k_100k"] = mesh["100k"]["wrap"]["median_ms"] / mesh["1k"]["wrap"]["median_ms"]
    return s


def print_summary(s, rows):
    print()
    for key, build in s["mesh_build_ms"].items():
        print(f"mesh build {key}: surface {build['surface']:.0f} ms, query {build['query']:.0f} ms")
    print(f"wrap median over primitive runs: {fmt(s['primitive_median_ms'])} ms")
    if "20k" in s["mesh_median_ms"]:
        r = next(r for r in rows if r.get("mesh") == "20k")
        # The add-on builds both for every Wrap, so the user waits for them too.
        print(f"wrap median on the 20k mesh: {s['mesh_median_ms']['20k']:.0f} ms "
              f"(+ {r['surface_build_ms'] + r['query_build_ms']:.0f} ms building surface and query)"
              f"   SPEC <= {SPEC_MESH_20K_MS:.0f} ms")
    if "growth_1k_100k" in s:
        print(f"growth of the wrap median, 1k -> 100k triangles: {s['growth_1k_100k']:.2f}x")
    print(f"largest penetration over all cases: {fmt(s['max_penetration_mm'], '{:.2f}')} mm"
          f"   SPEC <= {WRAP_PENETRATION_TOL * 1000:.1f} mm")


def provenance():
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return None
    # The wrap and its BVH query change often: say which version was measured.
    status = git("status", "--porcelain", "--", "handshape_addon/solver", "handshape_addon/blender/bvh.py")
    return {"commit": git("rev-parse", "HEAD"), "solver_modified": bool(status) if status is not None else None,
            "python": platform.python_version(), "numpy": np.__version__, "bpy": bpy.app.version_string,
            "machine": platform.machine(), "cpus": os.cpu_count()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed wrap calls per case")
    ap.add_argument("--json", default=str(ROOT / "out" / "bench_wrap.json"))
    ap.add_argument("--quick", action="store_true", help="2 repeats, one primitive and the 1k mesh")
    args = ap.parse_args(argv)
    repeats = 2 if args.quick else args.repeats

    t_start = time.perf_counter()
    model = load_model()
    rows = primitive_cases(args.quick) + mesh_cases(model, args.quick)
    for row in rows:
        surface, query = row.pop("surface"), row.pop("query")
        row["wrap"] = run_wrap(model, surface, query, repeats)
        print(f"  {row['case']}: done ({time.perf_counter() - t_start:.0f} s)", file=sys.stderr)

    print(f"wrap: {repeats} timed calls per case after one warm-up; times in ms; build = BVH surface + "
          f"overlap query; ratio = phalanges touching / {len(wrap_solver.PHALANGES)}; bones = segments touching\n")
    print_table(rows)
    summary = summarise(rows)
    print_summary(summary, rows)
    elapsed = time.perf_counter() - t_start
    print(f"\ntotal {elapsed:.0f} s")

    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    config = {"repeats": repeats, "quick": args.quick, "centre": CENTRE, "mesh_diameter": MESH_DIAMETER,
              "step_degrees": STEP_DEGREES, "spec": {"mesh_20k_median_ms": SPEC_MESH_20K_MS,
                                            "max_penetration_mm": WRAP_PENETRATION_TOL * 1000}}
    out.write_text(json.dumps({"config": config, "provenance": provenance(), "cases": rows, "summary": summary,
                               "seconds": elapsed}, indent=1))
    print(f"written {out}")


if __name__ == "__main__":
    main()
