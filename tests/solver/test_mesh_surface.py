import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from handshape_addon.solver import mesh_surface
from handshape_addon.solver.grid_proxy import GridProxy, dilated, enclosed, query_threads, voxel_distances
from handshape_addon.solver.mesh_surface import MeshSurface
from handshape_addon.solver.surface import Box, Cylinder, Sphere

# Corners of the unit cube as bits (x, y, z) of the index, faces wound outward.
CUBE_CORNERS = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], float) - 0.5
CUBE_TRIANGLES = np.array([[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
                           [2, 6, 7], [2, 7, 3], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]])


def box_mesh(size, centre=(0, 0, 0), rotation=np.eye(3)):
    return (CUBE_CORNERS * size) @ np.asarray(rotation).T + centre, CUBE_TRIANGLES.copy()


def uv_sphere(rings, segments, radius=1.0):
    """Poles plus rings-1 rings of `segments` vertices, all on the sphere."""
    polar = np.linspace(0, np.pi, rings + 1)[1:-1]
    around = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    p, a = np.meshgrid(polar, around, indexing="ij")
    ring_points = np.stack([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a), np.cos(p)], axis=-1).reshape(-1, 3)
    vertices = np.vstack([[0, 0, 1], ring_points, [0, 0, -1]]) * radius
    j = np.arange(segments)

    def ring(i, k):
        return 1 + i * segments + k % segments

    south = len(vertices) - 1
    faces = [np.column_stack([np.zeros(segments, int), ring(0, j), ring(0, j + 1)])]
    for i in range(rings - 2):
        faces.append(np.column_stack([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]))
        faces.append(np.column_stack([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]))
    faces.append(np.column_stack([np.full(segments, south), ring(rings - 2, j + 1), ring(rings - 2, j)]))
    return vertices, np.concatenate(faces)


def cylinder_mesh(radius, height, segments):
    """Axis along z; each cap a fan from its centre."""
    angle = 2 * np.pi * np.arange(segments) / segments
    rim = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    vertices = np.vstack([np.column_stack([rim, np.full(segments, -height / 2)]),
                          np.column_stack([rim, np.full(segments, height / 2)]),
                          [[0, 0, -height / 2], [0, 0, height / 2]]])
    j, k = np.arange(segments), (np.arange(segments) + 1) % segments
    bottom, top = 2 * segments, 2 * segments + 1
    faces = np.concatenate([np.column_stack([j, k, k + segments]), np.column_stack([j, k + segments, j + segments]),
                            np.column_stack([np.full(segments, bottom), k, j]),
                            np.column_stack([np.full(segments, top), j + segments, k + segments])])
    return vertices, faces


def torus_mesh(major, minor, around, tube):
    u = 2 * np.pi * np.arange(around) / around
    v = 2 * np.pi * np.arange(tube) / tube
    uu, vv = np.meshgrid(u, v, indexing="ij")
    rho = major + minor * np.cos(vv)
    vertices = np.stack([rho * np.cos(uu), rho * np.sin(uu), minor * np.sin(vv)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(around), np.arange(tube), indexing="ij")
    a, b = i * tube + j, ((i + 1) % around) * tube + j
    c, d = ((i + 1) % around) * tube + (j + 1) % tube, i * tube + (j + 1) % tube
    faces = np.concatenate([np.column_stack([a.ravel(), b.ravel(), c.ravel()]),
                            np.column_stack([a.ravel(), c.ravel(), d.ravel()])])
    return vertices, faces


def torus_sdf(points, major, minor):
    return np.hypot(np.hypot(points[:, 0], points[:, 1]) - major, points[:, 2]) - minor


def brute_force_closest(points, corners):
    """Closest points on the triangles `corners` (F, 3, 3), trying every triangle: the plane
    projection where it falls inside, else the nearest point of the three edges."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    best_distance = np.full(len(points), np.inf)
    best_point = np.zeros_like(points)
    for start, end in ((a, b), (b, c), (c, a)):
        edge = end - start
        t = np.clip(np.einsum("pfi,fi->pf", points[:, None] - start, edge) / np.einsum("fi,fi->f", edge, edge), 0, 1)
        candidate = start + t[..., None] * edge
        _keep_nearer(points, candidate, best_distance, best_point)
    projected = points[:, None] - np.einsum("pfi,fi->pf", points[:, None] - a, normal)[..., None] * normal
    inside = np.ones(projected.shape[:2], bool)
    for start, end in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("pfi,fi->pf", np.cross(end - start, projected - start), normal) >= 0
    _keep_nearer(points, np.where(inside[..., None], projected, np.inf), best_distance, best_point)
    return best_distance, best_point


def _keep_nearer(points, candidates, best_distance, best_point):
    distance = np.linalg.norm(points[:, None] - candidates, axis=2)
    pick = np.argmin(distance, axis=1)
    nearest = distance[np.arange(len(points)), pick]
    better = nearest < best_distance
    best_distance[better] = nearest[better]
    best_point[better] = candidates[np.arange(len(points)), pick][better]


def crossings_inside(points, corners):
    """Inside by the parity of a ray's crossings (Möller-Trumbore), independent of any normal."""
    direction = np.array([0.5773, 0.5774, 0.5775])  # along no edge or face of these meshes
    a, ab, ac = corners[:, 0], corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    pvec = np.cross(direction, ac)
    det = np.einsum("fi,fi->f", ab, pvec)
    tvec = points[:, None] - a
    u = np.einsum("pfi,fi->pf", tvec, pvec) / det
    qvec = np.cross(tvec, ab)
    v = np.einsum("pfi,i->pf", qvec, direction) / det
    t = np.einsum("pfi,fi->pf", qvec, ac) / det
    hits = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return hits.sum(axis=1) % 2 == 1


def random_rotation(seed):
    return Rotation.random(random_state=seed).as_matrix()


def points_near_box_features(rng, half, count):
    """Points about a millimetre from random corners (first half) and edge points (second half)."""
    features = rng.choice([-1.0, 1.0], size=(count, 3)) * half
    on_edge = np.arange(count) >= count // 2
    free_axis = rng.integers(0, 3, count)[on_edge]
    features[np.flatnonzero(on_edge), free_axis] = rng.uniform(-1, 1, on_edge.sum()) * half[free_axis]
    return features + rng.normal(scale=1e-3, size=(count, 3))


def test_box_mesh_matches_analytic_box():
    rng = np.random.default_rng(1)
    size, centre, rotation = np.array([0.08, 0.05, 0.03]), np.array([0.3, -0.1, 0.2]), random_rotation(2)
    box = Box(centre, rotation, size)
    mesh = MeshSurface(*box_mesh(size, centre, rotation))
    local = np.vstack([rng.uniform(-1, 1, (400, 3)) * size, points_near_box_features(rng, size / 2, 400)])
    points = local @ rotation.T + centre
    np.testing.assert_allclose(mesh.sdf(points), box.sdf(points), atol=1e-9)
    got, got_normals = mesh.closest(points)
    want, want_normals = box.closest(points)
    np.testing.assert_allclose(got, want, atol=1e-9)
    # On a face's interior the pseudo-normal is the face normal, as for the analytic box.
    on_face = np.count_nonzero(np.abs(np.abs((want - centre) @ rotation) - size / 2) < 1e-9, axis=1) == 1
    assert on_face.sum() > 300
    np.testing.assert_allclose(got_normals[on_face], want_normals[on_face], atol=1e-9)
    assert mesh.closed and mesh.holes == 0 and mesh.warnings == []
    assert mesh.torque_scale == pytest.approx(box.torque_scale)
    np.testing.assert_allclose(mesh.extents, box.extents, atol=1e-12)
    corners = (CUBE_CORNERS * size) @ rotation.T + centre
    np.testing.assert_allclose(mesh.bounds[0], corners.min(axis=0))
    np.testing.assert_allclose(mesh.bounds[1], corners.max(axis=0))


def test_sphere_mesh_is_within_its_tessellation_error():
    radius = 0.05
    mesh = MeshSurface(*uv_sphere(24, 48, radius))
    sphere = Sphere([0, 0, 0], radius)
    # Every vertex lies on the sphere and the mesh is convex, so it lies between the sphere
    # and the largest sphere inside it, whose radius is the mesh's depth at the centre.
    tessellation = radius + float(mesh.sdf(np.zeros(3)))
    assert 0 < tessellation < 0.01 * radius
    rng = np.random.default_rng(3)
    points = rng.uniform(-2 * radius, 2 * radius, (2000, 3))
    assert np.abs(mesh.sdf(points) - sphere.sdf(points)).max() <= tessellation + 1e-15
    assert 4 / 3 * np.pi * (radius - tessellation) ** 3 < mesh.volume < 4 / 3 * np.pi * radius ** 3
    np.testing.assert_allclose(mesh.centre_of_mass, 0, atol=1e-15)
    # Across the rings' symmetry the principal axes may miss the vertices by half a segment.
    np.testing.assert_allclose(mesh.extents, 2 * radius, rtol=1 - np.cos(np.pi / 48) + 1e-12)


def test_capped_cylinder_mesh_is_within_its_tessellation_error():
    radius, height, segments = 0.03, 0.1, 64
    mesh = MeshSurface(*cylinder_mesh(radius, height, segments))
    cylinder = Cylinder([0, 0, 0], np.eye(3), radius, height)
    sagitta = radius * (1 - np.cos(np.pi / segments))
    rng = np.random.default_rng(4)
    points = rng.uniform(-1, 1, (3000, 3)) * [2 * radius, 2 * radius, height]
    np.testing.assert_allclose(mesh.sdf(points), cylinder.sdf(points), atol=sagitta + 1e-15)
    clear = np.abs(cylinder.sdf(points)) > sagitta
    assert np.array_equal(mesh.inside(points[clear]), cylinder.inside(points[clear]))
    polygon_area = segments / 2 * radius ** 2 * np.sin(2 * np.pi / segments)
    assert mesh.volume == pytest.approx(polygon_area * height, rel=1e-12)


def test_torus_inside_and_outside_match_the_analytic_torus():
    major, minor = 0.06, 0.025
    mesh = MeshSurface(*torus_mesh(major, minor, 96, 48))
    assert mesh.closed and mesh.warnings == []
    rng = np.random.default_rng(5)
    points = rng.uniform(-1, 1, (4000, 3)) * [major + 2 * minor, major + 2 * minor, 2 * minor]
    exact = torus_sdf(points, major, minor)
    clear = np.abs(exact) > 1e-3
    assert np.count_nonzero(exact[clear] < 0) > 500  # the test means something inside the tube
    assert np.array_equal(mesh.inside(points[clear]), exact[clear] < 0)
    sagittas = minor * (1 - np.cos(np.pi / 48)) + (major + minor) * (1 - np.cos(np.pi / 96))
    assert np.abs(mesh.sdf(points) - exact).max() < 2 * sagittas
    # The hole: the centre is outside, at the inner equator's distance.
    assert mesh.sdf(np.zeros(3)) == pytest.approx(major - minor, rel=1e-3)
    np.testing.assert_allclose(mesh.centre_of_mass, 0, atol=1e-15)


def test_volume_and_centre_of_mass():
    size = np.array([0.1, 0.2, 0.3])
    box = MeshSurface(*box_mesh(size))
    assert box.volume == pytest.approx(np.prod(size), rel=1e-12)
    np.testing.assert_allclose(box.centre_of_mass, 0, atol=1e-15)
    centre = np.array([1.5, -2.0, 0.7])
    shifted = MeshSurface(*box_mesh(size, centre, random_rotation(6)))
    assert shifted.volume == pytest.approx(np.prod(size), rel=1e-12)
    np.testing.assert_allclose(shifted.centre_of_mass, centre, atol=1e-12)
    # A pyramid's volume centroid is a quarter of the way up, its vertex mean a fifth and its
    # surface's centroid elsewhere again: only the first is the centre of mass.
    base, apex_height = 0.1, 0.12
    vertices = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0], [0, 0, 0]], float) * [base / 2, base / 2, 0]
    vertices[4, 2] = apex_height
    pyramid = MeshSurface(vertices + centre, [[0, 2, 1], [0, 3, 2], [0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    assert pyramid.closed
    assert pyramid.volume == pytest.approx(base ** 2 * apex_height / 3, rel=1e-12)
    np.testing.assert_allclose(pyramid.centre_of_mass, centre + [0, 0, apex_height / 4], atol=1e-15)


def test_inside_out_mesh_is_flipped():
    size = np.array([0.04, 0.05, 0.06])
    vertices, triangles = box_mesh(size)
    mesh = MeshSurface(vertices, triangles[:, ::-1])
    assert any("flipped" in w for w in mesh.warnings)
    assert mesh.volume == pytest.approx(np.prod(size))
    assert mesh.sdf(np.zeros(3)) == pytest.approx(-0.02)
    _, normal = mesh.closest(np.array([0.0, 0.0, 0.1]))
    np.testing.assert_allclose(normal, [0, 0, 1])


def test_an_open_mesh_is_grasped_as_the_solid_its_winding_number_encloses():
    vertices, triangles = box_mesh(np.ones(3))
    top = (vertices[triangles][:, :, 2] > 0).all(axis=1)
    mesh = MeshSurface(vertices, triangles[~top])
    # Without its top the box still encloses, by winding number, the whole box (SPEC 10).
    assert mesh.grasped.solid is not None and mesh.closed and mesh.holes == 0
    assert any("winding number" in w for w in mesh.warnings)
    assert mesh.volume == pytest.approx(1.0, rel=0.03)
    np.testing.assert_allclose(mesh.centre_of_mass, [0, 0, 0], atol=0.02)
    assert mesh.sdf(np.array([0.0, 0.0, -0.3])) == pytest.approx(-0.2)
    # Under the missing top is inside, above it outside; the distance is to the faces there are.
    assert mesh.sdf(np.array([0.0, 0.0, 0.45])) < 0 < mesh.sdf(np.array([0.0, 0.0, 0.7]))


def test_a_soup_of_overlapping_parts_is_grasped_by_its_outer_surface():
    a, ta = box_mesh(np.ones(3))
    b, tb = box_mesh(np.ones(3))
    vertices, triangles = np.vstack([a, b + 0.5]), np.vstack([ta, tb + len(a)])
    mesh = MeshSurface(vertices, triangles)
    # The union of two unit boxes overlapping in an eighth: volume 2 - 1/8.
    assert mesh.volume == pytest.approx(2 - 1 / 8, rel=0.01)
    # Inside the overlap the nearest faces are buried ones, which the surface no longer has:
    # the depth is to the union's outer surface, its concave edge at x = 0.5, y = 0.
    assert mesh.sdf(np.array([0.25, 0.25, 0.25])) == pytest.approx(-np.sqrt(1 / 8), abs=1e-6)
    points, normals = mesh.sample(400, np.random.default_rng(0))
    inside_a = (np.abs(points) < 0.5 - 1e-9).all(axis=1)
    inside_b = (np.abs(points - 0.5) < 0.5 - 1e-9).all(axis=1)
    assert not (inside_a | inside_b).any()  # no sample on a buried face
    outside = points + 1e-4 * normals
    assert not ((np.abs(outside) < 0.5).all(axis=1) | (np.abs(outside - 0.5) < 0.5).all(axis=1)).any()


def test_coincident_vertices_are_merged_and_degenerate_triangles_dropped():
    vertices, triangles = box_mesh(np.ones(3))
    split = vertices[triangles].reshape(-1, 3)  # every triangle with its own three vertices
    sliver = [[0, 1, 1]]
    mesh = MeshSurface(split, np.vstack([np.arange(len(split)).reshape(-1, 3), sliver]))
    assert mesh.closed and len(mesh.vertices) == 8 and len(mesh.triangles) == 12
    assert mesh.warnings == ["dropped 1 zero-area triangle"]


def test_inconsistent_winding_and_non_manifold_edges_are_mended_by_the_solid():
    vertices, triangles = box_mesh(np.ones(3))
    triangles[0] = triangles[0, ::-1]
    mesh = MeshSurface(vertices, triangles)
    assert mesh.closed and mesh.volume == pytest.approx(1.0, rel=1e-9)
    assert mesh.sdf(np.zeros(3)) == pytest.approx(-0.5) and mesh.sdf(np.array([0.0, 0.0, 0.9])) == pytest.approx(0.4)
    # Two tetrahedra sharing one edge: that edge has four triangles; each is a solid of its own.
    tetrahedron = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, -1]], float)
    second = np.array([0, 1, 4, 5])[np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [0, 2, 3]])]
    mesh = MeshSurface(vertices, np.vstack([tetrahedron, second]))
    assert mesh.closed and mesh.volume == pytest.approx(2 / 6, rel=0.01)
    assert mesh.sdf(np.array([0.1, 0.1, 0.1])) < 0 and mesh.sdf(np.array([0.1, -0.1, -0.1])) < 0
    assert mesh.sdf(np.array([0.1, 0.3, -0.3])) > 0


@pytest.mark.parametrize("vertices, triangles, message", [
    (np.zeros((3, 3)), np.zeros((0, 3), int), "no triangles"),
    (np.zeros((3, 2)), [[0, 1, 2]], r"shape \(V, 3\)"),
    (np.zeros((3, 3)), [[0, 1]], r"shape \(F, 3\)"),
    (np.eye(3), [[0.0, 1.0, 2.0]], "must be integers"),
    ([[0, 0, 0], [1, 0, np.nan], [0, 1, 0]], [[0, 1, 2]], "finite coordinates.*vertex 1"),
    (np.eye(3), [[0, 1, 3]], r"lie in \[0, 3\), got 0..3"),
    (np.eye(3), [[0, -1, 2]], r"lie in \[0, 3\), got -1..2"),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], "zero area"),
])
def test_bad_input_raises_value_error(vertices, triangles, message):
    with pytest.raises(ValueError, match=message):
        MeshSurface(vertices, triangles)


@pytest.mark.parametrize("shape", ["perturbed sphere", "fan-capped cylinder"])
def test_closest_is_exact_against_brute_force(shape):
    rng = np.random.default_rng(7)
    if shape == "perturbed sphere":
        vertices, triangles = uv_sphere(24, 44)  # 2024 triangles
        vertices *= 1 + 0.15 * rng.uniform(-1, 1, (len(vertices), 1))
        scale = 1.0
    else:  # long slivers and fans: a badly shaped mesh of a simple solid
        vertices, triangles = cylinder_mesh(0.5, 2.0, 200)
        scale = 1.2
    mesh = MeshSurface(vertices, triangles)
    assert mesh.closed
    points = np.vstack([rng.uniform(-1.5, 1.5, (160, 3)) * scale, rng.uniform(-0.6, 0.6, (80, 3)) * scale,
                        rng.normal(size=(30, 3)) * 5])
    corners = mesh.vertices[mesh.triangles]
    want_distance, want_point = brute_force_closest(points, corners)
    got_point, _ = mesh.closest(points)
    np.testing.assert_allclose(np.linalg.norm(points - got_point, axis=1), want_distance, rtol=0, atol=1e-13)
    np.testing.assert_allclose(got_point, want_point, atol=1e-9)
    sdf = mesh.sdf(points)
    np.testing.assert_allclose(np.abs(sdf), want_distance, atol=1e-13)
    assert np.array_equal(sdf < 0, crossings_inside(points, corners))


def test_small_blocks_and_chunks_give_the_same_answers(monkeypatch):
    rng = np.random.default_rng(12)
    vertices, triangles = uv_sphere(16, 30)
    mesh = MeshSurface(vertices * (1 + 0.1 * rng.uniform(-1, 1, (len(vertices), 1))), triangles)
    points = np.vstack([rng.uniform(-0.3, 0.3, (200, 3)), rng.uniform(-2, 2, (200, 3))])
    want_points, want_normals = mesh.closest(points)
    monkeypatch.setattr(mesh_surface, "_POINT_BLOCK", 37)
    monkeypatch.setattr(mesh_surface, "_PAIR_CHUNK", 16)
    got_points, got_normals = mesh.closest(points)
    np.testing.assert_array_equal(got_points, want_points)
    np.testing.assert_array_equal(got_normals, want_normals)


def test_exit_point_marches_through_the_mesh():
    size, centre, rotation = np.array([0.08, 0.05, 0.03]), np.array([0.1, 0.2, -0.1]), random_rotation(8)
    box = Box(centre, rotation, size)
    mesh = MeshSurface(*box_mesh(size, centre, rotation))
    rng = np.random.default_rng(9)
    starts, normals = box.sample(200, rng)
    directions = -normals + 0.5 * rng.normal(size=(200, 3))
    got = mesh.exit_point(starts, directions)
    want = box.exit_point(starts, directions)
    entered = ~np.isnan(want).any(axis=1)
    assert entered.sum() > 150
    np.testing.assert_allclose(got[entered], want[entered], atol=1e-5 * size.max())


def test_sample_lies_on_the_surface_spread_by_area():
    size = np.array([0.1, 0.2, 0.4])
    mesh = MeshSurface(*box_mesh(size))
    points, normals = mesh.sample(20000, np.random.default_rng(10))
    np.testing.assert_allclose(mesh.sdf(points), 0, atol=1e-14)
    assert np.allclose(np.abs(normals).max(axis=1), 1) and np.allclose(np.linalg.norm(normals, axis=1), 1)
    share = np.abs(normals).mean(axis=0)  # each axis's share of samples = its pair of faces' share of area
    face_areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
    np.testing.assert_allclose(share, face_areas / face_areas.sum(), atol=0.01)


def test_query_shapes_and_non_finite_points():
    mesh = MeshSurface(*box_mesh(np.ones(3)))
    points = np.random.default_rng(11).uniform(-1, 1, (4, 5, 3))
    points[1, 2] = np.nan
    closest, normals = mesh.closest(points)
    sdf = mesh.sdf(points)
    assert closest.shape == normals.shape == (4, 5, 3) and sdf.shape == (4, 5)
    assert np.isnan(sdf[1, 2]) and np.isnan(closest[1, 2]).all()
    assert np.isfinite(np.delete(sdf.ravel(), 7)).all()
    assert mesh.sdf(np.array([0.0, 0.0, 2.0])) == pytest.approx(1.5)


def test_the_search_proxy_of_an_open_box_knows_its_inside():
    """Flood-filling the sampled shell leaks through the missing top; the proxy asks the solid."""
    vertices, triangles = box_mesh(np.full(3, 0.06))
    top = (vertices[triangles][:, :, 2] > 0).all(axis=1)
    mesh = MeshSurface(vertices, triangles[~top])
    proxy = GridProxy(mesh)
    inside = np.array([[0.0, 0.0, 0.0], [0.01, -0.01, -0.02], [0.0, 0.0, 0.02]])
    outside = np.array([[0.0, 0.0, 0.05], [0.05, 0.0, 0.0]])
    assert (proxy.sdf(inside) < 0).all() and (proxy.sdf(outside) > 0).all()
    np.testing.assert_allclose(proxy.sdf(inside[:2]), mesh.sdf(inside[:2]), atol=2.5e-3)


@pytest.mark.parametrize("shape, shift", [("box", 0.0), ("box", 0.5e-3), ("box", 1e-3), ("box", 1.5e-3),
                                          ("sphere", 0.0), ("sphere", 1e-3)])
def test_the_search_proxy_is_within_a_fraction_of_a_millimetre_where_a_skin_can_touch(shape, shift):
    """Out to where a touching capsule's axis lies (its radius, up to 12 mm): on faces, at convex
    edges and corners, and on a curved surface, near the shell and far from it; wherever the
    grid's nodes fall (its margin longer by fractions of the 2 mm voxel): nodes beside a box's
    edge, or in its faces' planes, were once signed inside."""
    vertices, triangles = box_mesh(np.array([0.06, 0.04, 0.02])) if shape == "box" else uv_sphere(24, 48, 0.03)
    mesh = MeshSurface(vertices, triangles)
    proxy = GridProxy(mesh, margin=0.02 + shift)
    rng = np.random.default_rng(3)
    points, normals = mesh.sample(4000, rng)
    off = points + normals * rng.uniform(0, 12e-3, (len(points), 1))
    exact = mesh.sdf(off)
    error = np.abs(proxy.sdf(off) - exact)
    assert np.percentile(error, 99) < 0.4e-3 and error.max() < 1e-3
    assert np.percentile(error[exact > 6e-3], 99) < 0.4e-3


def test_the_proxy_keeps_to_a_thread_budget(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert query_threads() == -1  # every core
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert query_threads() == 1
    monkeypatch.setenv("OMP_NUM_THREADS", "many")
    assert query_threads() == -1


def test_a_cap_triangulated_over_itself_is_measured_by_its_solid():
    """A box whose top is a fan around a point beyond its edge (a concave polygon triangulated
    over itself): closed and consistently wound, yet its faces fold onto each other there, so
    the pseudo-normals cannot be trusted; the winding number can."""
    vertices, triangles = box_mesh(np.ones(3))
    top = (vertices[triangles][:, :, 2] > 0).all(axis=1)
    corners = [i for i in range(len(vertices)) if vertices[i, 2] > 0]
    ring = sorted(corners, key=lambda i: np.arctan2(vertices[i, 1], vertices[i, 0]))
    vertices = np.vstack([vertices, [0.9, 0.0, 0.5]])  # beyond the top's edge x = 0.5, in its plane
    fan = [[len(vertices) - 1, ring[k], ring[(k + 1) % 4]] for k in range(4)]
    mesh = MeshSurface(vertices, np.vstack([triangles[~top], fan]))
    assert mesh.grasped.solid is not None
    inside = np.array([[0.0, 0.0, 0.45], [0.3, 0.2, 0.3]])
    outside = np.array([[0.7, 0.0, 0.45], [0.0, 0.0, 0.6], [0.45, 0.3, 0.55]])
    assert (mesh.sdf(inside) < 0).all() and (mesh.sdf(outside) > 0).all()
    assert mesh.volume == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("seed", range(4))
def test_a_part_that_passes_through_itself_is_signed_by_its_solid(seed):
    """A scan-like blob, its vertices scattered so far that its surface passes through itself
    and corners' fans turn over, beside a part of its own (so the mesh is a soup): closed and
    alone, its faces would be trusted, and their pseudo-normals call far points inside."""
    rng = np.random.default_rng(seed)
    vertices, triangles = uv_sphere(8, 16, 0.03)
    vertices = vertices + rng.normal(scale=0.003, size=vertices.shape)
    other, other_triangles = box_mesh(0.01, centre=(0.2, 0.0, 0.0))
    mesh = MeshSurface(np.vstack([vertices, other]), np.vstack([triangles, other_triangles + len(vertices)]))
    direction = rng.normal(size=(5000, 3))
    points = direction / np.linalg.norm(direction, axis=1, keepdims=True) * rng.uniform(0.0, 0.1, (5000, 1))
    np.testing.assert_array_equal(mesh.sdf(points) < 0, mesh.grasped.solid.inside(points))


def test_the_proxys_voxel_steps_give_scipys_answers():
    from scipy import ndimage
    rng = np.random.default_rng(3)
    nodes = np.indices((23, 17, 40)).transpose(1, 2, 3, 0)
    # A sealed shell, one with a hole, and scattered specks, as sampling leaves them.
    sealed = np.abs(np.linalg.norm(nodes - (11, 8, 10), axis=-1) - 6) < 0.8
    holed = np.abs(np.linalg.norm(nodes - (11, 8, 29), axis=-1) - 6) < 0.8
    holed[11, 8, 29:] = False
    shell = sealed | holed | (rng.random(nodes.shape[:-1]) < 0.01)
    labels, count = ndimage.label(~shell)
    assert 0 < enclosed(labels, count).sum() < (np.linalg.norm(nodes - (11, 8, 10), axis=-1) < 6).sum()
    for voxels in (shell, rng.random(shell.shape) < 0.2):
        assert np.array_equal(dilated(voxels), ndimage.binary_dilation(voxels))
        labels, count = ndimage.label(~voxels)
        assert np.array_equal(enclosed(labels, count), ndimage.binary_fill_holes(voxels) & ~voxels)
        nearest = ndimage.distance_transform_edt(~voxels, return_distances=False, return_indices=True)
        assert np.array_equal(voxel_distances(nearest), ndimage.distance_transform_edt(~voxels))


def test_a_meshs_search_proxy_goes_with_its_mesh():
    """Built once per surface, and freed with it: a batch plans thousands of meshes."""
    import gc
    import weakref

    from handshape_addon.solver.grid_proxy import proxy_for
    vertices, triangles = box_mesh(np.full(3, 0.04))
    mesh = MeshSurface(vertices, triangles)
    proxy = proxy_for(mesh)
    assert proxy_for(mesh) is proxy
    gone = weakref.ref(mesh), weakref.ref(proxy)
    del mesh, proxy
    gc.collect()
    assert gone[0]() is None and gone[1]() is None
