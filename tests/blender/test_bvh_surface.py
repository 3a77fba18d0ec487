"""Blender's BVH surface against the exact numpy mesh surface (double precision throughout)."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import corpus_shapes as shapes  # noqa: E402

from handshape_addon.blender.bvh import BVHSurface  # noqa: E402
from handshape_addon.solver.mesh_surface import MeshSurface  # noqa: E402

LATHES = {
    "cone": [(0, 0), (0.4, 0), (0, 1)],
    "frustum": [(0, 0), (0.45, 0), (0.25, 0.8), (0, 0.8)],
    "steep frustum": [(0, 0), (0.3, 0), (0.1, 1.0), (0, 1.0)],
}


@pytest.mark.parametrize("profile", list(LATHES))
def test_points_nearest_a_sliver_or_an_apex_are_signed_as_the_exact_surface_signs_them(profile):
    """A lathe's tall side quads split into slivers and its fan of faces at an apex: the tree's
    closest point is single precision, enough on a sliver to land a corner's nearest point on
    an edge, whose pseudo-normal then says inside for points far outside."""
    vertices, faces = shapes.lathe(LATHES[profile], 40)
    vertices = np.asarray(vertices) * (0.07 / np.ptp(vertices, axis=0).max()) + [0.3, 0.05, 0.0]
    triangles = np.array([(f[0], f[k], f[k + 1]) for f in faces for k in range(1, len(f) - 1)])
    bvh, exact = BVHSurface(vertices, triangles), MeshSurface(vertices, triangles)
    rng = np.random.default_rng(3)
    direction = rng.normal(size=(20000, 3))
    points = np.asarray(exact.centre_of_mass) + direction / np.linalg.norm(direction, axis=1, keepdims=True) \
        * rng.uniform(0.0, 0.15, (20000, 1))
    np.testing.assert_allclose(bvh.sdf(points), exact.sdf(points), atol=1e-6)
