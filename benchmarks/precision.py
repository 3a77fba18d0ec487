"""Precision-grasp benchmark: the planner against a generic optimiser on the thesis object matrix.

    .venv-bpy50/bin/python benchmarks/precision.py [--repeats 7] [--baseline-repeats 3]
                                                   [--json out/bench_precision.json] [--quick] [--full]

Prints a table and the SPEC targets beside the measured figures; writes the same as JSON.
Not a test: nothing here passes or fails, the numbers are for the reader. `--quick` runs a
subset with 2 repeats (under a minute); `--full` adds the meshes to the baseline.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import scipy

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from handshape_addon.solver import (load_model,  # noqa: E402
                                    )
from handshape_addon.solver import precision  # noqa: E402
from handshape_addon.solver.mesh_surface import MeshSurface  # noqa: E402
from handshape_addon.solver.precision.polish import GraspPenalty  # noqa: E402
from handshape_addon.solver.precision.validate import evaluate  # noqa: E402
from handshape_addon.solver.surface import Box, Cylinder, Sphere  # noqa: E402

CENTRE = (0.3, 0.05, 0.0)
MU = 0.5
SPEC_PRIMITIVE_MS = 50.0
SPEC_MESH_20K_MS = 200.0
SPEC_GROWTH = 3.0
# Stacks n of a UV sphere; it has 4 n (n - 1) triangles: 960, 19880 and 100488.
MESH_STACKS = {"1k": 16, "20k": 71, "100k": 159}
MESH_DIAMETER = 0.045


# -- cases ----------------------------------------------------------------------------------

def uv_sphere(diameter, stacks):
    """A closed, outward-wound UV sphere (vertices on the sphere) with 2 * stacks slices."""
    slices = 2 * stacks
    r = diameter / 2
    polar = np.linspace(0, np.pi, stacks + 1)[1:-1]
    azimuth = np.linspace(0, 2 * np.pi, slices, endpoint=False)
    ring = np.stack(np.meshgrid(polar, azimuth, indexing="ij"), -1).reshape(-1, 2)
    vertices = np.vstack([[0, 0, r],
                          r * np.column_stack([np.sin(ring[:, 0]) * np.cos(ring[:, 1]),
                                               np.sin(ring[:, 0]) * np.sin(ring[:, 1]), np.cos(ring[:, 0])]),
                          [0, 0, -r]]) + np.asarray(CENTRE)
    bottom = len(vertices) - 1
    j = np.arange(slices)
    k = (j + 1) % slices
    tris = [np.column_stack([np.zeros(slices, int), 1 + j, 1 + k])]
    for i in range(stacks - 2):
        a, b = 1 + i * slices + j, 1 + i * slices + k
        c, d = a + slices, b + slices
        tris += [np.column_stack([a, c, d]), np.column_stack([a, d, b])]
    last = 1 + (stacks - 2) * slices
    tris.append(np.column_stack([last + j, np.full(slices, bottom), last + k]))
    return vertices, np.vstack(tris)


def primitive_cases(quick):
    box_widths, cyl_diameters, sphere_diameters = (0.015, 0.04, 0.07), (0.015, 0.04, 0.07), (0.02, 0.045, 0.07)
    if quick:
        box_widths, cyl_diameters, sphere_diameters = (0.04,), (0.04,), (0.045,)
    shapes = ([(f"box {w * 100:g} cm", Box(CENTRE, np.eye(3), (w, 0.06, 0.08)), w) for w in box_widths]
              + [(f"cylinder {d * 100:g} cm", Cylinder(CENTRE, np.eye(3), d / 2, 0.10), d) for d in cyl_diameters]
              + [(f"sphere {d * 100:g} cm", Sphere(CENTRE, d / 2), d) for d in sphere_diameters])
    cases = []
    for grasp in ("PINCH", "TRIPOD", "FIVE_FINGER", "LATERAL"):
        for name, surface, size in shapes:
            # The key pinch is only meant for thin objects (thesis matrix).
            if grasp == "LATERAL" and (surface.kind == "SPHERE" or size > 0.045):
                continue
            cases.append({"case": name, "grasp": grasp, "kind": "primitive", "surface": surface})
    return cases


def mesh_surface(vertices, triangles):
    """Blender's BVH-backed surface when bpy is importable (the SPEC's targets are for the bpy
    module, where Handshape plans on it), else the pure-numpy MeshSurface."""
    try:
        from handshape_addon.blender.bvh import BVHSurface
    except ImportError:
        return MeshSurface(vertices, triangles)
    return BVHSurface(vertices, triangles)


def mesh_cases(quick):
    cases = []
    for label, stacks in MESH_STACKS.items():
        if quick and label != "1k":
            continue
        vertices, triangles = uv_sphere(MESH_DIAMETER, stacks)
        t0 = time.perf_counter()
        surface = mesh_surface(vertices, triangles)
        build_ms = (time.perf_counter() - t0) * 1000
        for grasp in ("PINCH", "TRIPOD"):
            cases.append({"case": f"mesh sphere {label}", "grasp": grasp, "kind": "mesh", "mesh": label,
                          "triangles": len(triangles), "surface_kind": type(surface).__name__, "mesh_build_ms": build_ms,
                          "surface": surface})
    return cases


# -- the planner ----------------------------------------------------------------------------

def run_planner(model, surface, grasp, repeats):
    t0 = time.perf_counter()
    try:
        precision.plan(model, surface, precision.PlanOptions(grasp, friction=MU, seed=0))
    except precision.PlanningError as exc:
        return {"refused": str(exc)}
    first_ms = (time.perf_counter() - t0) * 1000
    times, valid, seed0 = [], [], None
    for seed in range(repeats):
        t0 = time.perf_counter()
        result = precision.plan(model, surface, precision.PlanOptions(grasp, friction=MU, seed=seed))
        times.append((time.perf_counter() - t0) * 1000)
        valid.append(result.valid)
        if seed == 0:
            seed0 = result
    best = seed0.best
    return {"first_ms": first_ms, "times_ms": times, "median_ms": statistics.median(times), "worst_ms": max(times),
            "valid_rate": float(np.mean(valid)), "seed0_valid": seed0.valid,
            "epsilon": best.metrics["epsilon"] if best else None, "u": best.metrics["u"] if best else None,
            "reason": seed0.reason}


# -- the baseline: one generic optimiser over the whole pose ----------------------------------
#
# The penalty and its L-BFGS-B minimisation are the solver's own (handshape_addon/solver/
# polish.py, where the planner uses them to polish candidates when its search finds none
# valid); here they run alone from random starts, as a generic optimiser would.

RESTARTS = 5
MAXITER = 150
FEASIBLE = 0.25   # the best restart is taken as soon as one gets this far inside the tolerances
class Baseline(GraspPenalty):
    def solve(self, seed):
        """The lowest-penalty pose over the restarts, judged by the planner's own validation."""
        rng = np.random.default_rng(seed)
        best_x, best_f, iterations = None, np.inf, 0
        for _ in range(RESTARTS):
            x, f, nit = self.minimise(self.random_start(rng), MAXITER)
            iterations += nit
            if f < best_f:
                best_x, best_f = x, f
            if best_f < FEASIBLE:
                break
        q, wrist = self.decode(best_x[None])
        candidate = evaluate(self.model, self.surface, self.grasp, q, wrist, MU)[0]
        return candidate, best_f, iterations


def run_baseline(model, surface, grasp, repeats):
    baseline = Baseline(model, surface, grasp)
    times, valid, penalties, iterations, failures = [], [], [], [], Counter()
    for seed in range(repeats):
        t0 = time.perf_counter()
        candidate, penalty, nit = baseline.solve(seed)
        times.append((time.perf_counter() - t0) * 1000)
        if seed == 0:
            seed0 = candidate
        valid.append(candidate.valid)
        penalties.append(float(penalty))
        iterations.append(nit)
        failures.update(f.split(":")[0] for f in candidate.failures)
    return {"times_ms": times, "median_ms": statistics.median(times), "worst_ms": max(times),
            "valid_rate": float(np.mean(valid)), "penalties": penalties, "iterations": iterations,
            "failures": dict(failures), "seed0_valid": seed0.valid,
            "epsilon": seed0.metrics["epsilon"], "u": seed0.metrics["u"]}


# -- report ---------------------------------------------------------------------------------

def fmt(value, spec="{:.0f}"):
    return "-" if value is None or (isinstance(value, float) and not math.isfinite(value)) else spec.format(value)


def mm(metres):
    return None if metres is None else metres * 1000


def print_table(rows):
    header = (f"{'case':<22}{'grasp':<13}{'plan med':>9}{'worst':>7}{'valid':>7}"
              f"{'base med':>10}{'b.valid':>8}{'ratio':>7}{'first':>7}{'eps0':>7}{'u0 mm':>7}")
    print(header)
    print("-" * len(header))
    for r in rows:
        p, b = r.get("planner", {}), r.get("baseline")
        if "refused" in p:
            print(f"{r['case']:<22}{r['grasp']:<13}  refused: {p['refused']}")
            continue
        ratio = b["median_ms"] / p["median_ms"] if b else None
        print(f"{r['case']:<22}{r['grasp']:<13}{fmt(p['median_ms']):>9}{fmt(p['worst_ms']):>7}"
              f"{fmt(p['valid_rate'], '{:.2f}'):>7}{fmt(b and b['median_ms']):>10}"
              f"{fmt(b and b['valid_rate'], '{:.2f}'):>8}{fmt(ratio, '{:.1f}x'):>7}{fmt(p['first_ms']):>7}"
              f"{fmt(p['epsilon'], '{:.3f}'):>7}{fmt(mm(p['u']), '{:.1f}'):>7}")


def summarise(rows):
    ran = [r for r in rows if "refused" not in r["planner"]]
    prim = [r for r in ran if r["kind"] == "primitive"]
    mesh = [r for r in ran if r["kind"] == "mesh"]
    pooled = lambda rs, who, key: [x for r in rs if r.get(who) for x in r[who][key]]  # noqa: E731
    rate = lambda rs, who: (float(np.mean([r[who]["valid_rate"] for r in rs if r.get(who)]))  # noqa: E731
                            if any(r.get(who) for r in rs) else None)
    s = {"planner_primitive_median_ms": statistics.median(pooled(prim, "planner", "times_ms")) if prim else None,
         "planner_primitive_worst_case_median_ms": max((r["planner"]["median_ms"] for r in prim), default=None),
         "planner_primitive_valid_rate": rate(prim, "planner"),
         "planner_mesh_valid_rate": rate(mesh, "planner"),
         "baseline_valid_rate": rate(ran, "baseline"),
         "first_call_ms": {}, "mesh_build_ms": {}, "mesh_median_ms": {}, "growth_1k_100k": {}}
    for r in ran:
        s["first_call_ms"].setdefault(r["grasp"], r["planner"]["first_ms"])
    for r in mesh:
        s["mesh_build_ms"][f"{r['mesh']} ({r['triangles']} triangles)"] = r["mesh_build_ms"]
        s["mesh_median_ms"][f"{r['mesh']} {r['grasp']}"] = r["planner"]["median_ms"]
    for grasp in ("PINCH", "TRIPOD"):
        small, large = (s["mesh_median_ms"].get(f"{m} {grasp}") for m in ("1k", "100k"))
        if small and large:
            s["growth_1k_100k"][grasp] = large / small
    both = [r for r in ran if r.get("baseline")]
    if both:
        s["baseline_median_ms"] = statistics.median(pooled(both, "baseline", "times_ms"))
        s["planner_median_ms_same_cases"] = statistics.median(pooled(both, "planner", "times_ms"))
        s["baseline_over_planner"] = s["baseline_median_ms"] / s["planner_median_ms_same_cases"]
        s["baseline_failures"] = dict(sum((Counter(r["baseline"]["failures"]) for r in both), Counter()))
        # The baseline seeks any feasible pose, the planner ranks by quality: compare it where both
        # found one, or speed and validity alone would flatter the baseline.
        paired = [r for r in both if r["planner"]["seed0_valid"] and r["baseline"]["seed0_valid"]]
        for key in ("u", "epsilon"):
            for who in ("planner", "baseline"):
                values = [r[who][key] for r in paired if math.isfinite(r[who][key])]
                s[f"{who}_seed0_median_{key}"] = statistics.median(values) if values else None
        s["quality_cases"] = len(paired)
    return s


def print_summary(s):
    print()
    for key, value in s["mesh_build_ms"].items():
        print(f"mesh build {key}: {value:.0f} ms")
    print("first call per grasp (includes building its opposition library): "
          + ", ".join(f"{g} {v:.0f} ms" for g, v in s["first_call_ms"].items()))
    print(f"planner median over primitive runs: {fmt(s['planner_primitive_median_ms'])} ms "
          f"(slowest case median {fmt(s['planner_primitive_worst_case_median_ms'])} ms)"
          f"   SPEC <= {SPEC_PRIMITIVE_MS:.0f} ms")
    for grasp in ("PINCH", "TRIPOD"):
        if f"20k {grasp}" in s["mesh_median_ms"]:
            print(f"planner median on the 20k mesh, {grasp}: {s['mesh_median_ms'][f'20k {grasp}']:.0f} ms"
                  f"   SPEC <= {SPEC_MESH_20K_MS:.0f} ms")
    for grasp, growth in s["growth_1k_100k"].items():
        print(f"growth of the planner median, 1k -> 100k triangles, {grasp}: {growth:.2f}x"
              f"   SPEC <= {SPEC_GROWTH:.0f}x")
    print(f"valid rate: planner primitives {fmt(s['planner_primitive_valid_rate'], '{:.2f}')}, "
          f"planner meshes {fmt(s['planner_mesh_valid_rate'], '{:.2f}')}, "
          f"baseline {fmt(s['baseline_valid_rate'], '{:.2f}')}")
    if "baseline_median_ms" in s:
        print(f"baseline median {s['baseline_median_ms']:.0f} ms vs planner {s['planner_median_ms_same_cases']:.0f} ms "
              f"on the same cases: {s['baseline_over_planner']:.1f}x")
        print(f"seed-0 quality where both are valid ({s['quality_cases']} cases), median: "
              f"u planner {fmt(mm(s['planner_seed0_median_u']), '{:.1f}')} mm, "
              f"baseline {fmt(mm(s['baseline_seed0_median_u']), '{:.1f}')} mm; "
              f"epsilon planner {fmt(s['planner_seed0_median_epsilon'], '{:.3f}')}, "
              f"baseline {fmt(s['baseline_seed0_median_epsilon'], '{:.3f}')}")
        print("baseline failures (runs): " + (", ".join(f"{k} {v}" for k, v in
                                                       sorted(s["baseline_failures"].items(), key=lambda kv: -kv[1]))
                                              or "none"))


def provenance():
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return None
    # The planner is tuned often: say which version was measured.
    status = git("status", "--porcelain", "--", "handshape_addon/solver")
    return {"commit": git("rev-parse", "HEAD"), "solver_modified": bool(status) if status is not None else None,
            "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "machine": platform.machine(), "cpus": os.cpu_count()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="timed planner calls per case (seeds 0..n-1)")
    ap.add_argument("--baseline-repeats", type=int, default=3,
                    help="baseline runs per case (seeds 0..n-1); each is several optimisations")
    ap.add_argument("--json", default=str(ROOT / "out" / "bench_precision.json"))
    ap.add_argument("--quick", action="store_true", help="2 repeats, one size per shape, the 1k mesh")
    ap.add_argument("--full", action="store_true", help="run the baseline on the meshes too")
    args = ap.parse_args(argv)
    repeats = 2 if args.quick else args.repeats
    baseline_repeats = min(args.baseline_repeats, repeats)

    t_start = time.perf_counter()
    model = load_model()
    rows = primitive_cases(args.quick) + mesh_cases(args.quick)
    for row in rows:
        surface = row.pop("surface")
        row["planner"] = run_planner(model, surface, row["grasp"], repeats)
        if "refused" not in row["planner"] and (row["kind"] == "primitive" or args.full):
            row["baseline"] = run_baseline(model, surface, row["grasp"], baseline_repeats)
        print(f"  {row['case']} {row['grasp']}: done ({time.perf_counter() - t_start:.0f} s)", file=sys.stderr)

    print(f"planner: {repeats} timed calls per case after one warm-up; baseline: L-BFGS-B, {baseline_repeats} "
          f"runs per case, {RESTARTS} restarts of at most {MAXITER} iterations; times in ms\n")
    print_table(rows)
    summary = summarise(rows)
    print_summary(summary)
    elapsed = time.perf_counter() - t_start
    print(f"\ntotal {elapsed:.0f} s")

    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    config = {"repeats": repeats, "baseline_repeats": baseline_repeats, "quick": args.quick, "full": args.full,
              "mu": MU, "centre": CENTRE, "baseline": {"method": "L-BFGS-B", "restarts": RESTARTS, "maxiter": MAXITER,
                                                      "feasible_penalty": FEASIBLE},
              "spec": {"primitive_median_ms": SPEC_PRIMITIVE_MS, "mesh_20k_median_ms": SPEC_MESH_20K_MS,
                       "growth_1k_100k": SPEC_GROWTH}}
    out.write_text(json.dumps({"config": config, "provenance": provenance(), "cases": rows, "summary": summary,
                               "seconds": elapsed}, indent=1))
    print(f"written {out}")


if __name__ == "__main__":
    main()
