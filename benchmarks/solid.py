"""The solid of a mesh (solver/solid.py): build and query times, accuracy against brute force.

    .venv-bpy50/bin/python benchmarks/solid.py [--triangles 1000000] [--repeats 3]

Build: UV spheres of about 10k, 100k and --triangles triangles, and a soup of 15 overlapping
boxes and spheres. Query: 10,000 random points in the bounding box. Accuracy: on a soup of
small meshes, the fast winding number against the exact O(N T) sum: max and median error
away from the surface, and how often `inside` disagrees. Medians and 90th percentiles of
--repeats runs (keep it short: the machine is shared). Peak memory of the process at the end.
Not a test: figures for the reader.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "solver"))
from handshape_addon.solver.solid import Solid  # noqa: E402
from test_solid import box, exact_winding, soup, torus, uv_sphere  # noqa: E402


def peak_gb():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 2 ** 20
    return float("nan")


def timed(job, repeats):
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = job()
        times.append(time.perf_counter() - start)
    return np.median(times), np.percentile(times, 90), result


def kit_soup(rng, pieces=15):
    parts = []
    for k in range(pieces):
        centre = rng.uniform(-1, 1, 3)
        if k % 2:
            parts.append(uv_sphere(rng.uniform(0.3, 0.8), 24, centre))
        else:
            size = rng.uniform(0.3, 1.0, 3)
            parts.append(box(centre - size, centre + size))
    return soup(*parts)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--triangles", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    meshes = [(f"sphere {n // 1000}k", uv_sphere(1.0, max(8, int(round((n / 4) ** 0.5)))))
              for n in (10_000, 100_000, args.triangles)]
    meshes.insert(0, ("soup of 15 parts", kit_soup(rng)))
    print(f"{'mesh':<18}{'triangles':>10}{'build med':>11}{'p90':>8}{'10k query med':>15}{'p90':>8}"
          f"{'boundary':>10}{'volume':>9}{'(s)':>6}")
    for name, (vertices, faces) in meshes:
        build, build90, solid = timed(lambda: Solid(vertices, faces), args.repeats)
        points = rng.uniform(vertices.min(axis=0), vertices.max(axis=0), (10_000, 3))
        query, query90, _ = timed(lambda: solid.winding(points), args.repeats)
        start = time.perf_counter()
        volume = solid.volume
        print(f"{name:<18}{len(faces):>10}{build:>10.2f}s{build90:>7.2f}s{query:>14.3f}s{query90:>7.3f}s"
              f"{solid.boundary.mean():>10.3f}{volume:>9.4f}{time.perf_counter() - start:>6.2f}")
    print(f"peak memory {peak_gb():.2f} GB")

    print("\naccuracy against the exact winding number (2,000 points; error where the nearest\ntriangle centroid is farther than 1% of the diagonal; inside over all points)")
    cases = [("sphere 2k", uv_sphere(1.0, 22)), ("torus 2k", torus(1.0, 0.35, 48, 24)),
             ("soup of 15 parts", kit_soup(np.random.default_rng(1)))]
    for name, (vertices, faces) in cases:
        solid = Solid(vertices, faces)
        points = rng.uniform(vertices.min(axis=0) - 0.2, vertices.max(axis=0) + 0.2, (2000, 3))
        exact, fast = exact_winding(vertices, faces, points), solid.winding(points)
        diagonal = np.linalg.norm(np.ptp(vertices, axis=0))
        away = cKDTree(vertices[faces].mean(axis=1)).query(points)[0] > 0.01 * diagonal
        error = np.abs(fast - exact)[away]
        wrong = np.mean((fast >= 0.5) != (exact >= 0.5))
        print(f"{name:<18}{len(faces):>7} triangles: max error {error.max():.4f}, median {np.median(error):.5f}, "
              f"inside misclassified {100 * wrong:.2f}% of {len(points)}")


if __name__ == "__main__":
    main()
