"""Test Grip benchmark (SPEC 11, issue 14): how many grasps hold, and how long a check takes.

    HOME=/tmp/h .venv-bpy50/bin/python benchmarks/physics.py [--quick] [--friction 0.5] [--json out.json]
        [--engine bullet,mujoco]

Over the thesis matrix (box, cylinder, sphere x thin, medium, thick x pinch, tripod, five-finger),
the lateral cases and the wrap primitives of benchmarks/wrap.py: each grasp is planned (or
wrapped) as the operators do, then Test Grip runs on the posed hand. Prints, per grasp type,
how many valid grasps held in all six directions and in how many directions on average, and
the median time of one Test Grip (target: at most 2 s on 2 cores). With several engines
(--engine, grip.BACKENDS), each simulates the same planned pose, one table per engine.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import handshape_addon  # noqa: E402
from handshape_addon import api  # noqa: E402

LOCATION = (0.3, 0.05, 0.0)
SIZES = {"thin": (0.015, 0.02), "medium": (0.04, 0.045), "thick": (0.07, 0.07)}
WRAPS = [("CYLINDER", (d, d, 0.15)) for d in (0.03, 0.04, 0.06)] + [("BOX", (0.04, 0.04, 0.12))] + \
        [("SPHERE", (d, d, d)) for d in (0.05, 0.08)]


def precision_cases(quick):
    cases = []
    for grasp in ("PINCH", "TRIPOD", "FIVE_FINGER"):
        for shape in ("BOX", "CYLINDER", "SPHERE"):
            for size, (flat, ball) in SIZES.items():
                dims = {"BOX": (flat, 0.06, 0.08), "CYLINDER": (flat, flat, 0.10), "SPHERE": (ball,) * 3}[shape]
                cases.append((grasp, f"{shape.lower()} {size}", shape, dims))
    for shape in ("BOX", "CYLINDER"):
        for size in ("thin", "medium"):
            flat = SIZES[size][0]
            dims = (flat, 0.06, 0.08) if shape == "BOX" else (flat, flat, 0.10)
            cases.append(("LATERAL", f"{shape.lower()} {size}", shape, dims))
    return cases[::9] if quick else cases


def wrap_cases(quick):
    cases = [("WRAP", f"{shape.lower()} {'x'.join(f'{d * 100:g}' for d in dims)} cm", shape, dims)
             for shape, dims in WRAPS]
    return cases[:2] if quick else cases


def run_case(grasp, shape, dims, friction, engines):
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    hand = api.add_hand()
    target = api.add_object(shape=shape, dimensions=dims, location=LOCATION)
    if grasp == "WRAP":
        api.wrap(hand, target)
        valid = True
    else:
        valid = api.calculate(hand, target, grasp, friction=friction).valid
    if not valid:
        return {engine: {"valid": False} for engine in engines}
    out = {}
    for engine in engines:
        os.environ["HANDSHAPE_PHYSICS"] = engine
        t0 = time.perf_counter()
        result = api.test_grip(hand, target, friction=friction)
        out[engine] = {"valid": True, "holds": result.holds, "held": result.held_count,
                       "seconds": time.perf_counter() - t0, "pads": result.pads, "directions": result.directions}
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few cases only")
    parser.add_argument("--friction", type=float, default=0.5)
    parser.add_argument("--json", help="write every case's figures here")
    parser.add_argument("--engine", default="bullet", help="comma-separated engines, of bullet, mujoco")
    args = parser.parse_args()
    engines = args.engine.split(",")
    handshape_addon.register()
    rows = []
    for grasp, name, shape, dims in precision_cases(args.quick) + wrap_cases(args.quick):
        for engine, figures in run_case(grasp, shape, dims, args.friction, engines).items():
            row = {"grasp": grasp, "case": name, "engine": engine, **figures}
            rows.append(row)
            figures = (" ".join(f"{s * 1000:.0f}mm/{t:.0f}deg" for s, t in row["directions"])
                       if row["valid"] else "no valid grasp")
            print(f"{grasp:<12}{name:<22}{engine:<8}{'holds' if row.get('holds') else 'slips':<7}"
                  f"{row.get('held', '-')!s:>3}/6 {row.get('seconds', 0.0):5.2f} s  {figures}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    for engine in engines:
        table([r for r in rows if r["engine"] == engine], f"{engine}, friction {args.friction:g}")


def table(rows, title):
    print(f"\n{title}\n{'grasp':<12}{'valid':>6}{'held 6/6':>10}{'mean dirs':>11}{'median s':>10}")
    for grasp in dict.fromkeys(r["grasp"] for r in rows):
        done = [r for r in rows if r["grasp"] == grasp and r["valid"]]
        held = sum(r["holds"] for r in done)
        mean = statistics.mean(r["held"] for r in done) if done else float("nan")
        median = statistics.median(r["seconds"] for r in done) if done else float("nan")
        print(f"{grasp:<12}{len(done):>6}{held:>6} ({100 * held / max(len(done), 1):3.0f}%){mean:>9.1f}{median:>10.2f}")
    times = [r["seconds"] for r in rows if r["valid"]]
    print(f"all: median {statistics.median(times):.2f} s, slowest {max(times):.2f} s per Test Grip")


if __name__ == "__main__":
    main()
