"""Evidence that a five-finger grasp of a 2 cm sphere exists for the default hand (HL 0.19 m).

    .venv-bpy50/bin/python scripts/sphere_five_finger_evidence.py            # the grasp and its margins
    .venv-bpy50/bin/python scripts/sphere_five_finger_evidence.py --scan     # + smallest and larger diameters
    .venv-bpy50/bin/python scripts/sphere_five_finger_evidence.py --search   # + found again from random starts (minutes)
    .venv-bpy50/bin/python scripts/sphere_five_finger_evidence.py --planner  # + what planner.plan finds

The grasp is judged by the planner's own validation (`planner._evaluate`, SPEC section 3,
approach path included) on the analytic sphere, with the wrist placing the sphere at the
tests' location (0.3, 0.05, 0). bpy-free.
"""
import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from handshape_addon.solver import load_model, planner
from handshape_addon.solver import sphere_search as ss
from handshape_addon.solver.model import DOF_NAMES
from handshape_addon.solver.surface import Sphere

WHERE = np.array([0.3, 0.05, 0.0])


def report(model, diameter, grasp):
    radius = diameter / 2
    cand = ss.evaluate(model, radius, "FIVE_FINGER", grasp.angles, grasp.centre, sphere_centre=WHERE)[0]
    m = ss.margins(model, radius, "FIVE_FINGER", grasp.angles, grasp.centre)
    print(f"  planner._evaluate: valid={cand.valid} failures={cand.failures}")
    print(f"  sphere centre in the hand frame H: {np.round(grasp.centre * 1000, 2)} mm; wrist = identity rotation, "
          f"translation {np.round((WHERE - grasp.centre) * 1000, 2)} mm")
    print("  joint angles (deg): " + ", ".join(f"{n} {math.degrees(a):.2f}" for n, a in zip(DOF_NAMES, grasp.angles)))
    print("  contact gaps (mm): " + ", ".join(f"{d} {g * 1000:+.3f}" for d, g in m["contact_gap"].items())
          + f"   (tolerance 1 mm; margin {m['contact_margin'] * 1000:.3f} mm)")
    print("  pad angles (deg): " + ", ".join(f"{d} {a:.1f}" for d, a in m["pad_angle_deg"].items())
          + f"   (cone 70; margin {m['pad_margin_deg']:.1f})")
    seg, depth = m["deepest"]
    print(f"  deepest segment: {seg} {depth * 1000:.3f} mm (tolerance 1 mm; margin {m['penetration_margin'] * 1000:.3f} mm)")
    a, b, ov = m["worst_overlap"]
    print(f"  worst skin overlap: {a} / {b} {ov * 1000:.3f} mm (tolerance 1 mm; margin {m['overlap_margin'] * 1000:.3f} mm)")
    t, f = m["opposition_deg"]
    print(f"  opposition: thumb {t:.2f} deg, fingers {f:.2f} deg (limit 20; margin {m['opposition_margin_deg']:.2f})")
    print("  MCP inequalities (difference, margin; deg): "
          + ", ".join(f"{k} {v[0]:.1f} ({v[1]:.1f})" for k, v in m["mcp_deg"].items()))
    print(f"  DOFs at a joint limit: {', '.join(m['at_limit']) or 'none'}")
    print(f"  epsilon, u: {cand.metrics.get('epsilon')}, {cand.metrics['u'] * 1000:.2f} mm")
    return cand.valid


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--diameter", type=float, default=0.02)
    parser.add_argument("--hand-length", type=float, default=0.19)
    parser.add_argument("--side", default="RIGHT")
    parser.add_argument("--scan", action="store_true")
    parser.add_argument("--search", action="store_true")
    parser.add_argument("--planner", action="store_true")
    args = parser.parse_args()
    model = load_model(hand_length=args.hand_length, side=args.side)

    print(f"FIVE_FINGER, sphere {args.diameter * 100:.2f} cm, hand {args.hand_length} m {args.side}")
    t = time.perf_counter()
    grasp = ss.from_seed(model, args.diameter / 2)
    print(f"seed 'nest' carried to this sphere by sphere_search.from_seed ({time.perf_counter() - t:.1f} s, "
          f"penalty {grasp.penalty:.2g}):")
    valid = report(model, args.diameter, grasp)

    if args.planner:
        t = time.perf_counter()
        result = planner.plan(model, Sphere(WHERE, args.diameter / 2), "FIVE_FINGER")
        print(f"\nplanner.plan ({time.perf_counter() - t:.1f} s): valid={result.valid}; {result.reason}")

    if args.scan:
        t = time.perf_counter()
        found = ss.smallest_diameter(model)
        if found is None:
            print("\nthe seed's family gives no valid grasp at the seed's own diameter")
        else:
            smallest, g = found
            print(f"\nsmallest diameter with a valid grasp of this family: {smallest * 100:.2f} cm "
                  f"({time.perf_counter() - t:.0f} s; continuation down in 0.01 cm steps; "
                  f"{(smallest - 1e-4) * 100:.2f} cm fails locally):")
            report(model, smallest, g)
        for d in (0.025, 0.03, 0.04, 0.045, 0.05, 0.06, 0.07, 0.08):
            g = ss.from_seed(model, d / 2)
            ok = ss.evaluate(model, d / 2, "FIVE_FINGER", g.angles, g.centre)[0].valid
            print(f"  {d * 100:.1f} cm: valid={ok}")

    if args.search:
        t = time.perf_counter()
        found = ss.search(model, args.diameter / 2, rng=np.random.default_rng(0))
        print(f"\nsphere_search.search from random starts ({time.perf_counter() - t:.0f} s): best penalty "
              f"{found[0].penalty:.3g}")
        report(model, args.diameter, found[0])
    return 0 if valid else 1


if __name__ == "__main__":
    sys.exit(main())
