"""A grasp measured on a character's skin mesh (solver/skin_contact.py), against shapes whose
distances are known in closed form."""
import numpy as np
import pytest

from handshape_addon.solver.geometry import capsule_mesh
from handshape_addon.solver.skin_contact import (RECALIBRATION_LIMIT, SkinMeasure, measure_skin, recalibrated_radii,
                                                 skin_samples)

FLOOR_BOUNDS = ((-1.0, -1.0, -1.0), (1.0, 1.0, 0.0))


def floor_distance(points):
    """Signed distance to the half-space z <= 0 (the object), negative inside it."""
    return np.asarray(points)[:, 2]


def test_samples_cover_every_triangle_no_sparser_than_asked():
    verts = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.013, 0.0], [0.004, 0.004, 0.0005]])
    tris = np.array([[0, 1, 2], [0, 1, 3]])
    weights = {"a": np.array([1.0, 0.0, 0.0, 1.0]), "b": np.array([0.0, 1.0, 1.0, 0.0])}
    samples = skin_samples(verts, tris, weights, spacing=0.001)
    # Dense points of the triangles (0.1 mm) are all within a lattice cell of some sample.
    rng = np.random.default_rng(0)
    bary = rng.dirichlet(np.ones(3), 4000)
    dense = np.vstack([bary @ verts[t] for t in tris])
    gaps = np.linalg.norm(dense[:, None] - samples.points[None], axis=2).min(axis=1)
    assert gaps.max() <= 0.001
    for corner in verts:  # the corners themselves are sampled
        assert np.linalg.norm(samples.points - corner, axis=1).min() < 1e-12
    # Weights interpolate linearly: here a + b is 1 at every corner, so everywhere.
    np.testing.assert_allclose(samples.weights["a"] + samples.weights["b"], 1.0)
    origin = np.flatnonzero(np.linalg.norm(samples.points, axis=1) < 1e-12)
    assert samples.weights["a"][origin] == pytest.approx(1.0)


def test_a_capsule_skin_over_a_floor_measures_its_lowest_point():
    verts, faces = capsule_mesh(0.03, 0.008, around=24, cap_rings=6)
    tris = np.array([tri for f in faces for tri in ([f[:3], (f[0], f[2], f[3])] if len(f) == 4 else [f])])
    verts = np.asarray(verts, float)
    lowest = verts[:, 2].min()
    weights = {"DEF-f_index.03.R": (verts[:, 1] > 0.015).astype(float), "DEF-thumb.03.R": np.zeros(len(verts))}
    bones = {"index_distal": "DEF-f_index.03.R", "thumb_distal": "DEF-thumb.03.R"}
    for height in (0.0005, -0.002):
        found = measure_skin(skin_samples(verts + (0.0, 0.0, height - lowest), tris, weights), bones,
                             ("index_distal",), floor_distance, FLOOR_BOUNDS)
        assert found.gaps["index_distal"] == pytest.approx(height, abs=1e-9)
        assert found.deepest == pytest.approx(max(0.0, -height), abs=1e-9)
        assert "thumb_distal" not in found.nearest  # its skin has no vertices
    assert found.deepest_segment == "index_distal"
    assert found.failures() == ["index distal's skin sinks 2.0 mm into it"]
    assert found.miss == pytest.approx(0.002)


def test_skin_far_from_the_object_is_not_measured_but_reported():
    verts = np.array([[0.0, 0.0, 0.5], [0.01, 0.0, 0.5], [0.0, 0.01, 0.5]])
    found = measure_skin(skin_samples(verts, [[0, 1, 2]], {"bone": np.ones(3)}), {"index_distal": "bone"},
                         ("index_distal",), floor_distance, ((-1.0, -1.0, -1.0), (1.0, 1.0, 0.0)))
    assert found.gaps == {"index_distal": np.inf}
    assert found.failures() == ["index distal's skin is nowhere near the object"]


def test_recalibrated_radii_put_the_capsule_where_the_skin_is():
    radii = {"index_distal": 0.008, "thumb_distal": 0.009, "middle_distal": 0.008, "ring_distal": 0.008}
    found = SkinMeasure({"index_distal": 0.0015, "thumb_distal": -0.002, "middle_distal": -0.001,
                         "ring_distal": 0.004}, ("index_distal", "thumb_distal"), 0.002, "thumb_distal")
    out = recalibrated_radii(radii, found, {"index_distal": 0.0002, "thumb_distal": 0.0})
    assert out["index_distal"] == pytest.approx(0.008 - 0.0013)   # the skin stands off: thinner
    assert out["thumb_distal"] == pytest.approx(0.011)            # the skin sinks in: thicker
    assert out["middle_distal"] == pytest.approx(0.009)           # not a contact, but it sank
    assert out["ring_distal"] == 0.008                            # not a contact and outside: as it was
    wild = recalibrated_radii(radii, SkinMeasure({"index_distal": 0.05}, ("index_distal",), 0.0, None), {})
    assert wild["index_distal"] == pytest.approx(0.008 * (1 - RECALIBRATION_LIMIT))


def test_near_a_box_only_the_moved_triangles_that_reach_it_are_sampled():
    # Three triangles 5 cm apart along x: only the first comes within NEAR of the box, and the
    # third is moved by no bone asked about.
    tri = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    verts = np.vstack([tri, tri + (0.05, 0.0, 0.0), tri + (0.005, 0.0, 0.0)])
    weights = {"bone": np.array([1.0] * 6 + [0.0] * 3)}
    box = ((-0.02, -0.02, -0.02), (-0.005, 0.02, 0.02))
    samples = skin_samples(verts, [[0, 1, 2], [3, 4, 5], [6, 7, 8]], weights, near=box)
    assert len(samples.points) and samples.points[:, 0].max() <= 0.01 + 1e-12
    assert (samples.weights["bone"] > 0).all()
