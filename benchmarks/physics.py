"""Test Grip benchmark (SPEC 11, issue 14): how many grasps hold, and how long a check takes.

    HOME=/tmp/h .venv-bpy50/bin/python benchmarks/physics.py [--quick] [--corpus [first|all]] [--friction 0.5]
        [--ranking EPSILON|HOLD] [--approach PALM_NORMAL|HOLD] [--types WRAP] [--json out.json]

Over the thesis matrix (box, cylinder, sphere x thin, medium, thick x pinch, tripod,
five-finger), the lateral cases and the wrap primitives of benchmarks/wrap.py: each grasp is
planned (or wrapped) as the operators do, then Test Grip runs on the posed hand. Prints, per
grasp type, how many valid grasps held in all six directions and in how many directions on
average, and the median time of one Test Grip (target: at most 2 s on 2 cores) and of the plan
or wrap before it. `--corpus` adds the first mesh of each family of the messy corpus
(benchmarks/corpus_meshes.py), `--corpus all` every mesh of it: every precision type that fits
it, and a wrap. `--ranking HOLD` plans as the Hold ranking does (the top candidates simulated,
the one that holds in the most directions posed), `--approach HOLD` wraps as the Best Hold
approach does (the palm normal, then the other sides while the object drops).
"""
from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
import time
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import handshape_addon  # noqa: E402
from handshape_addon import api  # noqa: E402
from handshape_addon.errors import HandshapeError  # noqa: E402

LOCATION = (0.3, 0.05, 0.0)
SIZES = {"thin": (0.015, 0.02), "medium": (0.04, 0.045), "thick": (0.07, 0.07)}
TYPES = ("PINCH", "TRIPOD", "FIVE_FINGER", "LATERAL", "WRAP")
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


def run_case(grasp, shape, dims, friction, ranking, approach):
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    hand = api.add_hand()
    return grip_figures(hand, api.add_object(shape=shape, dimensions=dims, location=LOCATION), grasp, friction,
                        ranking, approach)


def corpus_rows(friction, ranking, approach, meshes, types):
    """Every precision type that fits each corpus mesh (the first of each family, or all), and its wrap."""
    import corpus
    from corpus_meshes import cases

    chosen = cases()
    for case in corpus.first_of_each_family(chosen) if meshes == "first" else chosen:
        for grasp in types:
            corpus.fresh_scene()
            hand = api.add_hand()
            with corpus.quiet():
                target = case.build()
            try:
                figures = grip_figures(hand, target, grasp, friction, ranking, approach)
            except HandshapeError as exc:
                if any(s in str(exc) for s in corpus.SIZE_REFUSALS):
                    continue  # the type does not fit the object
                figures = {"valid": False}
            yield grasp, case.name, figures


def grip_figures(hand, target, grasp, friction, ranking, approach):
    """Plan (or wrap) as the operators do, then Test Grip on the posed hand."""
    t0 = time.perf_counter()
    if grasp == "WRAP":
        api.wrap(hand, target, approach=approach, friction=friction)
        valid = True
    else:
        valid = api.calculate(hand, target, grasp, friction=friction, ranking=ranking).valid
    if not valid:
        return {"valid": False}
    t1 = time.perf_counter()
    result = api.test_grip(hand, target, friction=friction)
    return {"valid": True, "holds": result.holds, "held": result.held_count, "seconds": time.perf_counter() - t1,
            "grasp_seconds": t1 - t0, "pads": result.pads, "directions": result.directions}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few cases only")
    parser.add_argument("--corpus", nargs="?", const="first", choices=("first", "all"),
                        help="also the messy corpus: the first mesh of each family (the default), or all of them")
    parser.add_argument("--friction", type=float, default=0.5)
    parser.add_argument("--ranking", default="EPSILON", choices=("EPSILON", "CENTROID", "HOLD"))
    parser.add_argument("--approach", default="PALM_NORMAL", choices=("PALM_NORMAL", "HOLD"),
                        help="the wraps' approach (HOLD: Best Hold)")
    parser.add_argument("--types", default=",".join(TYPES), help=f"grasp types to run (default {','.join(TYPES)})")
    parser.add_argument("--json", help="write every case's figures here")
    args = parser.parse_args()
    handshape_addon.register()
    rows = []
    types = args.types.split(",")
    primitives = ((grasp, name, run_case(grasp, shape, dims, args.friction, args.ranking, args.approach))
                  for grasp, name, shape, dims in precision_cases(args.quick) + wrap_cases(args.quick)
                  if grasp in types)
    corpus = corpus_rows(args.friction, args.ranking, args.approach, args.corpus, types) if args.corpus else ()
    for grasp, name, figures in itertools.chain(primitives, corpus):
        row = {"grasp": grasp, "case": name, **figures}
        rows.append(row)
        figures = (" ".join(f"{s * 1000:.0f}mm/{t:.0f}deg" for s, t in row["directions"])
                   if row["valid"] else "no valid grasp")
        print(f"{grasp:<12}{name:<34}{'holds' if row.get('holds') else 'slips':<7}{row.get('held', '-')!s:>3}/6 "
              f"{row.get('seconds', 0.0):5.2f} s  {figures}", flush=True)
    print(f"\nfriction {args.friction:g}, ranking {args.ranking}, wrap approach {args.approach}")
    print(f"{'grasp':<12}{'valid':>6}{'held 6/6':>10}{'mean dirs':>11}{'median s':>10}{'plan/wrap s':>13}")
    for grasp in dict.fromkeys(r["grasp"] for r in rows):
        done = [r for r in rows if r["grasp"] == grasp and r["valid"]]
        held = sum(r["holds"] for r in done)
        mean = statistics.mean(r["held"] for r in done) if done else float("nan")
        median = statistics.median(r["seconds"] for r in done) if done else float("nan")
        grasping = statistics.median(r["grasp_seconds"] for r in done) if done else float("nan")
        print(f"{grasp:<12}{len(done):>6}{held:>6} ({100 * held / max(len(done), 1):3.0f}%){mean:>9.1f}{median:>10.2f}"
              f"{grasping:>13.2f}")
    times = [r["seconds"] for r in rows if r["valid"]]
    print(f"all: median {statistics.median(times):.2f} s, slowest {max(times):.2f} s per Test Grip")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
