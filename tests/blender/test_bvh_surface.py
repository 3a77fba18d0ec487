"""Blender's BVH surface against exact answers: the numpy mesh surface's signs (double precision
throughout) and analytic ray exits (the planner opposes the thumb where the finger contact's
inward normal leaves the object)."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import corpus_shapes as shapes  # noqa: E402

from handshape_addon.blender.bvh import BVHSurface  # noqa: E402
from handshape_addon.solver.mesh_surface import MeshSurface  # noqa: E402
from handshape_addon.solver.surface import Box  # noqa: E402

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


# A unit cube's corners and its 12 outward-wound triangles.
CORNERS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
TRIANGLES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def box_mesh(size, centre):
    return CORNERS * size + centre, TRIANGLES.copy()


def test_exit_points_are_the_boxs_own():
    size, centre = np.array([0.08, 0.05, 0.03]), np.array([0.1, 0.2, -0.1])
    box = Box(centre, np.eye(3), size)
    mesh = BVHSurface(*box_mesh(size, centre))
    assert mesh.volume > 0  # wound outward, as the test means
    rng = np.random.default_rng(9)
    starts, normals = box.sample(300, rng)
    directions = -normals + 0.5 * rng.normal(size=(300, 3))
    directions[:20] = normals[:20]  # outward: they never enter
    got = mesh.exit_point(starts, directions)
    want = box.exit_point(starts, directions)
    entered = ~np.isnan(want).any(axis=1)
    assert entered.sum() > 200 and not entered[:20].any()
    assert np.isnan(got[~entered]).all()
    np.testing.assert_allclose(got[entered], want[entered], atol=1e-7)


def test_a_ray_through_a_soup_leaves_where_the_union_ends():
    """Two boxes overlapping in x 3-4 cm: the faces buried in the overlap do not stop the ray."""
    a, b = box_mesh(np.array([0.04, 0.02, 0.02]), np.array([0.02, 0.0, 0.0])), \
        box_mesh(np.array([0.04, 0.02, 0.02]), np.array([0.05, 0.0, 0.0]))
    soup = BVHSurface(np.vstack([a[0], b[0]]), np.vstack([a[1], b[1] + 8]))
    rng = np.random.default_rng(3)
    yz = rng.uniform(-0.008, 0.008, size=(50, 2))
    starts = np.column_stack([np.zeros(50), yz])
    got = soup.exit_point(starts, np.tile([1.0, 0.0, 0.0], (50, 1)))
    np.testing.assert_allclose(got, np.column_stack([np.full(50, 0.07), yz]), atol=1e-7)
    back = soup.exit_point(got, np.tile([-1.0, 0.0, 0.0], (50, 1)))
    np.testing.assert_allclose(back, starts, atol=1e-7)
