"""The messy-mesh corpus (issue 11): every precision grasp that fits each mesh, and a wrap.

    HOME=/tmp/corpushome .venv-bpy50/bin/python benchmarks/corpus.py [--json out/corpus.json]
        [--families soup,gear] [--cases gear-spur] [--quick] [--limit N]
    blender -b --factory-startup --python benchmarks/corpus.py -- --quick

The meshes come from corpus_meshes.py (deterministic, 3-12 cm, one fresh scene each, the
object in front of the palm of a new right hand at the origin). For each one:
- every precision type (PINCH, TRIPOD, FIVE_FINGER, LATERAL) is planned with `hs.plan`; a
  refusal for the object's size ("too large/small for a ... grasp") means the type does not
  fit and is skipped, any other refusal is a failure. A case is valid by `result.valid`. A
  valid one is posed (its best candidate) and measured independently (corpus_measure.py):
  each contact bone's skin within 1 mm of the mesh surface (BVH nearest), and no skin
  sample deeper than 1 mm inside the union of the mesh's parts (ray parity).
- a wrap (`hs.wrap`, after resetting the hand) is good when every digit that can reach
  touches and the penetration is at most 0.5 mm. A digit can reach when some setting of
  the joints the wrap closes (thumb TM, MCP, IP; a finger's MCP, PIP, DIP: a 7^3 grid over
  their limits, the other joints and the wrist as the wrap left them) brings one of its
  phalanges within 1 mm of the mesh without its skin overlapping another digit's by more
  than 1 mm; it touches when one of them is in WrapResult.contacts. Independently, no skin
  sample of the wrapped hand may be deeper than 0.5 mm in the mesh (reported, not counted).
Prints per family: cases, valid (good), median and 90th-percentile time, then each failure
with its report (the result's reason or the refusal). Not a test: nothing passes or fails.
`--quick` runs the first mesh of each family (about 2 minutes on two cores).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

import bpy
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
import corpus_measure as measure  # noqa: E402
from corpus_meshes import cases  # noqa: E402

import handshape_addon  # noqa: E402
from handshape_addon import api as hs  # noqa: E402
from handshape_addon.solver import DOF_NAMES, load_model  # noqa: E402

from handshape_addon.errors import HandshapeError  # noqa: E402

PRECISION = ("PINCH", "TRIPOD", "FIVE_FINGER", "LATERAL")
CONTACT_TOL = 1e-3 + 0.25e-3     # 1 mm, plus what sampling the capsule axis at 33 points can add
PRECISION_DEPTH = 1e-3
WRAP_PENETRATION = 0.5e-3
SIZE_REFUSALS = ("too large for a", "too small for a", "too large to wrap", "too small to wrap")


@contextlib.contextmanager
def quiet():
    """Silence the importers' and exporters' chatter on the process's stdout and stderr."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)
    try:
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved + [null]:
            os.close(fd)


def fresh_scene():
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    if not hasattr(bpy.types.Scene, "handshape"):
        handshape_addon.register()


def bone_name(hand, segment):
    return f"{segment}.{'R' if hand.handshape.side == 'RIGHT' else 'L'}"


def pose_candidate(hand, candidate):
    hs.set_joint_angles(hand, {d: math.degrees(a) for d, a in zip(DOF_NAMES, candidate.angles)}, update=False)
    hs.set_wrist(hand, [list(r) for r in candidate.wrist])


def refused(record, exc, start):
    """The record of a refusal: for the object's size (the type does not fit: skipped) or not."""
    skipped = any(s in str(exc) for s in SIZE_REFUSALS)
    record.update(status="skipped" if skipped else "refused", reason=str(exc), ms=(time.perf_counter() - start) * 1000)
    return record


def run_precision(hand, obj, solid, grasp):
    """One precision record: status valid / invalid / refused / skipped (size), time, checks."""
    record = {"kind": "precision", "grasp": grasp}
    start = time.perf_counter()
    try:
        result = hs.plan(hand, obj, grasp=grasp)
    except HandshapeError as exc:
        return refused(record, exc, start)
    record["ms"] = (time.perf_counter() - start) * 1000
    record.update(status="valid" if result.valid else "invalid", reason=result.reason)
    if result.valid:
        best = result.best
        pose_candidate(hand, best)
        check = measure.posed_check(hand, solid, [bone_name(hand, c.segment) for c in best.contacts], PRECISION_DEPTH)
        record["contact_gaps_mm"] = {b: g * 1000 for b, g in check["contact_gaps"].items()}
        record["deep_skin_samples"] = len(check["deep"])
        record["independent_ok"] = not check["deep"] and max(check["contact_gaps"].values()) <= CONTACT_TOL
        hs.reset_pose(hand)
    return record


def run_wrap(hand, obj, solid):
    """One wrap record: status good / bad / refused / skipped (size), time, reach and touch."""
    record = {"kind": "wrap", "grasp": "WRAP"}
    hs.reset_pose(hand)
    start = time.perf_counter()
    try:
        result = hs.wrap(hand, obj)
    except HandshapeError as exc:
        return refused(record, exc, start)
    record["ms"] = (time.perf_counter() - start) * 1000
    hsp = hand.handshape
    model = load_model(hsp.rig_file or None, hand_length=hsp.hand_length, side=hsp.side)
    wrist = np.array(hand.matrix_world) @ np.asarray(result.wrist)  # the wrap's wrist is in armature space
    reach = measure.reachable_digits(model, wrist, result.angles, solid)
    touching = {d for d in measure.CLOSING if set(measure.phalanges(d)) & set(result.contacts)}
    missing = sorted(reach - touching)
    deep = measure.posed_check(hand, solid, [], WRAP_PENETRATION)["deep"]
    good = not missing and result.max_penetration <= WRAP_PENETRATION
    record.update(status="good" if good else "bad", reach=sorted(reach), touching=sorted(touching),
                  contact_ratio=result.contact_ratio, penetration_mm=result.max_penetration * 1000,
                  deep_skin_samples=len(deep), warnings=list(result.warnings))
    if not good:
        record["reason"] = "; ".join(
            ([f"can reach but not touching: {', '.join(missing)}"] if missing else [])
            + ([f"penetration {result.max_penetration * 1000:.2f} mm"]
               if result.max_penetration > WRAP_PENETRATION else []))
    return record


def run_case(case):
    fresh_scene()
    hand = hs.add_hand()
    with quiet():
        obj = case.build()
    solid = measure.Solid(*measure.evaluated_mesh(obj))
    records = [run_precision(hand, obj, solid, grasp) for grasp in PRECISION]
    # The first plan that gets past the size check builds the mesh's surface; later plans and
    # the wrap reuse it (blender/target.py keeps the last one).
    planned = [r for r in records if r["status"] != "skipped"]
    if planned:
        planned[0]["first_on_mesh"] = True
    records.append(run_wrap(hand, obj, solid))
    for r in records:
        r.update(case=case.name, family=case.family)
    return records


def percentile(values, q):
    """The q-quantile by linear interpolation (statistics has no single percentile)."""
    return float(np.percentile(values, q * 100)) if values else math.nan


def summary(records):
    """{(family, kind): {cases, valid, median_ms, p90_ms, skipped, failures}}; skipped types are not cases."""
    out = {}
    for r in records:
        row = out.setdefault((r["family"], r["kind"]), {"cases": 0, "valid": 0, "skipped": 0, "times": [],
                                                         "failures": [], "independent_fails": []})
        if r["status"] == "skipped":
            row["skipped"] += 1
            continue
        row["cases"] += 1
        row["times"].append(r["ms"])
        if r["status"] in ("valid", "good"):
            row["valid"] += 1
            if r.get("independent_ok") is False or r.get("deep_skin_samples"):
                row["independent_fails"].append(r)
        else:
            row["failures"].append(r)
    for row in out.values():
        times = row.pop("times")
        row["median_ms"] = statistics.median(times) if times else math.nan
        row["p90_ms"] = percentile(times, 0.9)
    return out


def print_tables(records):
    table = summary(records)
    families = list(dict.fromkeys(r["family"] for r in records))
    for kind, title in (("precision", "Precision (valid by result.valid)"),
                        ("wrap", "Wrap (good: every digit that can reach touches, penetration <= 0.5 mm)")):
        print(f"\n{title}\n{'family':12s} {'cases':>5s} {'valid':>5s} {'%':>5s} {'median ms':>10s} {'p90 ms':>8s} "
              f"{'skipped':>7s}")
        rows = [table[(f, kind)] for f in families if (f, kind) in table]
        for family, row in zip([f for f in families if (f, kind) in table], rows):
            share = 100 * row["valid"] / row["cases"] if row["cases"] else math.nan
            print(f"{family:12s} {row['cases']:5d} {row['valid']:5d} {share:5.0f} {row['median_ms']:10.0f} "
                  f"{row['p90_ms']:8.0f} {row['skipped']:7d}")
        times = [r["ms"] for r in records if r["kind"] == kind and r["status"] != "skipped"]
        total, valid = sum(x["cases"] for x in rows), sum(x["valid"] for x in rows)
        print(f"{'all':12s} {total:5d} {valid:5d} {100 * valid / max(total, 1):5.0f} "
              f"{statistics.median(times) if times else math.nan:10.0f} {percentile(times, 0.9):8.0f}")
    plans = [r for r in records if r["kind"] == "precision" and r["status"] != "skipped"]
    first = [r["ms"] for r in plans if r.get("first_on_mesh")]
    later = [r["ms"] for r in plans if not r.get("first_on_mesh")]
    for label, chosen in (("first plan on each mesh (builds its surface)", first),
                          ("later plans on the same mesh", later)):
        if chosen:
            print(f"{label}: {len(chosen)} plans, median {statistics.median(chosen):.0f} ms, "
                  f"p90 {percentile(chosen, 0.9):.0f} ms")
    print("\nFailures")
    for (family, kind), row in table.items():
        for r in row["failures"]:
            print(f"  {r['case']:38s} {r['grasp']:11s} {r['status']:8s} {r.get('reason') or ''}")
        for r in row["independent_fails"]:
            print(f"  {r['case']:38s} {r['grasp']:11s} valid, but measured: contact gaps (mm) "
                  f"{r.get('contact_gaps_mm')}, {r.get('deep_skin_samples')} skin samples too deep")


def selected(args):
    chosen = cases()
    if args.families:
        wanted = args.families.split(",")
        unknown = set(wanted) - {c.family for c in chosen}
        if unknown:
            sys.exit(f"unknown families {', '.join(sorted(unknown))}: "
                     f"use {', '.join(dict.fromkeys(c.family for c in chosen))}")
        chosen = [c for c in chosen if c.family in wanted]
    if args.cases:
        names = args.cases.split(",")
        chosen = [c for c in chosen if any(name in c.name for name in names)]
    if args.quick:
        chosen = first_of_each_family(chosen)
    return chosen[:args.limit] if args.limit else chosen


def first_of_each_family(chosen):
    return [c for k, c in enumerate(chosen) if k == 0 or c.family != chosen[k - 1].family]


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--json", help="write every case as JSON here")
    p.add_argument("--families", help="comma-separated families (default: all)")
    p.add_argument("--cases", help="comma-separated parts of case names (e.g. gear-spur,ring-mug)")
    p.add_argument("--quick", action="store_true", help="the first mesh of each family only")
    p.add_argument("--limit", type=int, help="at most this many meshes")
    args = p.parse_args(argv)
    records = []
    chosen = selected(args)
    for k, case in enumerate(chosen):
        start = time.perf_counter()
        case_records = run_case(case)
        records += case_records
        marks = " ".join(f"{r['grasp'].lower()}:{r['status']}" for r in case_records)
        print(f"[{k + 1}/{len(chosen)}] {case.name:38s} {time.perf_counter() - start:6.1f} s  {marks}", flush=True)
    print_tables(records)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"blender": bpy.app.version_string, "cases": records}, indent=1))
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
