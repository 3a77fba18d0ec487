"""Fit the thumb's CMC position and base rotation (see rigs/human_hand.toml, [thumb]).

A hill climb over cmc (x, y, z as fractions of HL) and base_rotation_deg, scoring how many
object-width bins every grasp type covers with opposition poses of the planner's library:

    .venv-bpy50/bin/python scripts/fit_thumb_base.py [--iterations 250] [--seed 2]

Prints every improvement; the data file holds the rounded best.
"""
import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from handshape_addon.solver import load_model, precision  # noqa: E402
from handshape_addon.solver.precision import templates  # noqa: E402
from handshape_addon.solver.model import rotation_xyz  # noqa: E402

BINS = [0.01, 0.02, 0.03, 0.045, 0.06, 0.08, 0.10]


def coverage(base, cmc, rotation):
    thumb = dataclasses.replace(base.thumb, cmc=np.array(cmc) * base.hand_length,
                                base_rotation=rotation_xyz(rotation))
    model = dataclasses.replace(base, thumb=thumb, source=f"fit {cmc} {rotation}")
    counts = {}
    for grasp in precision.GRASPS:
        try:
            counts[grasp] = np.histogram(precision.opposition_library(model, grasp)["width"], bins=BINS)[0]
        except precision.PlanningError:
            counts[grasp] = np.zeros(len(BINS) - 1, int)
    # A key pinch holds thin things: only its first four bins count.
    score = sum(int(np.minimum(c[:4] if g == "LATERAL" else c, 3).sum()) for g, c in counts.items())
    return score, counts


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=250)
    parser.add_argument("--seed", type=int, default=2)
    args = parser.parse_args()
    templates.LIBRARY_WIDTHS = np.arange(0.01, 0.10, 0.005)
    base = load_model()
    rng = np.random.default_rng(args.seed)
    cmc, rot = np.array([0.151, 0.036, 0.174]), np.array([1.0, 16.0, 25.0])
    best, counts = coverage(base, cmc, rot)
    print("start", best, cmc.tolist(), rot.tolist())
    for i in range(args.iterations):
        c = np.clip(cmc + rng.normal(scale=0.015, size=3), [0.05, 0.0, 0.04], [0.22, 0.14, 0.2])
        r = np.clip(rot + rng.normal(scale=8, size=3), -70, 70)
        score, counts = coverage(base, c, r)
        if score >= best:
            best, cmc, rot = score, c, r
            print(i, score, np.round(c, 3).tolist(), np.round(r, 1).tolist(),
                  {g: v.tolist() for g, v in counts.items()}, flush=True)


if __name__ == "__main__":
    main()
