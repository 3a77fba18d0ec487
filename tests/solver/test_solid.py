"""The solid of a triangle soup (solver/solid.py) against brute force and analytic shapes."""
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from handshape_addon.solver.progress import run
from handshape_addon.solver.solid import Solid

BOX_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def box(low, high):
    """An axis-aligned box wound outward; vertex k has the high x, y, z where bit 2, 1, 0 of k is set."""
    unit = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    return np.asarray(low, float) + unit * (np.asarray(high, float) - low), BOX_FACES.copy()


def uv_sphere(radius, stacks, centre=(0, 0, 0)):
    slices = 2 * stacks
    theta, phi = np.meshgrid(np.linspace(0, np.pi, stacks + 1)[1:-1], np.linspace(0, 2 * np.pi, slices, endpoint=False),
                             indexing="ij")
    ring = np.column_stack([np.sin(theta.ravel()) * np.cos(phi.ravel()), np.sin(theta.ravel()) * np.sin(phi.ravel()),
                            np.cos(theta.ravel())])
    vertices = np.vstack([[0, 0, 1], ring, [0, 0, -1]]) * radius + centre
    at = lambda i, j: 1 + i * slices + j % slices  # noqa: E731
    j = np.arange(slices)
    faces = [np.column_stack([np.zeros(slices, int), at(0, j), at(0, j + 1)])]
    for i in range(stacks - 2):
        faces += [np.column_stack([at(i, j), at(i + 1, j), at(i + 1, j + 1)]),
                  np.column_stack([at(i, j), at(i + 1, j + 1), at(i, j + 1)])]
    faces.append(np.column_stack([at(stacks - 2, j), np.full(slices, len(vertices) - 1), at(stacks - 2, j + 1)]))
    return vertices, np.vstack(faces)


def torus(major, minor, rings=32, sides=16):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, rings, endpoint=False), np.linspace(0, 2 * np.pi, sides, endpoint=False),
                       indexing="ij")
    vertices = np.column_stack([((major + minor * np.cos(v)) * np.cos(u)).ravel(),
                                ((major + minor * np.cos(v)) * np.sin(u)).ravel(), (minor * np.sin(v)).ravel()])
    i, j = np.meshgrid(np.arange(rings), np.arange(sides), indexing="ij")
    at = lambda a, b: (a % rings) * sides + b % sides  # noqa: E731
    quads = np.stack([at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)], axis=-1).reshape(-1, 4)
    return vertices, np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def soup(*meshes):
    vertices, faces, offset = [], [], 0
    for v, f in meshes:
        vertices.append(v)
        faces.append(f + offset)
        offset += len(v)
    return np.vstack(vertices), np.vstack(faces)


def flipped(mesh):
    return mesh[0], mesh[1][:, ::-1]


def exact_winding(vertices, faces, points):
    """Brute force: every triangle's solid angle (Van Oosterom-Strackee) at every point."""
    a, b, c = (vertices[faces[:, k]][None] - points[:, None] for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
    dot = lambda x, y: (x * y).sum(axis=2)  # noqa: E731
    angle = 2 * np.arctan2(dot(a, np.cross(b, c)), la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la)
    return angle.sum(axis=1) / (4 * np.pi)


RNG = np.random.default_rng(7)
TWO_BOXES = soup(box([0, 0, 0], [1, 1, 1]), box([0.5, 0.5, 0.5], [1.5, 1.5, 1.5]))


@pytest.mark.parametrize("mesh", [uv_sphere(1.0, 24), TWO_BOXES, torus(1.0, 0.3),
                                  soup(uv_sphere(1.0, 16), box([0.5, -0.3, -0.3], [1.6, 0.3, 0.3]))],
                         ids=["sphere", "two boxes", "torus", "sphere and box"])
def test_fast_winding_matches_brute_force(mesh):
    vertices, faces = mesh
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    points = RNG.uniform(low - 0.3, high + 0.3, (600, 3))
    fast = Solid(vertices, faces).winding(points)
    exact = exact_winding(vertices, faces, points)
    assert np.abs(fast - exact).max() < 0.08  # BETA = 2, second order: measured below 0.06
    assert np.median(np.abs(fast - exact)) < 0.01
    clear = np.abs(exact - 0.5) > 0.1
    assert (fast[clear] >= 0.5).tolist() == (exact[clear] >= 0.5).tolist()


def test_the_summed_winding_number_is_exact_and_the_tree_agrees_with_it(monkeypatch):
    # Where the tree would open most of its leaves every triangle is summed: exact anywhere.
    from handshape_addon.solver import winding
    vertices, faces = soup(uv_sphere(1.0, 16), box([0.5, -0.3, -0.3], [1.6, 0.3, 0.3]))
    points = RNG.uniform(vertices.min(axis=0) - 2.0, vertices.max(axis=0) + 2.0, (3000, 3))
    exact = exact_winding(vertices, faces, points)
    monkeypatch.setattr(winding, "DIRECT_SHARE", 0.0)
    assert np.abs(Solid(vertices, faces).winding(points) - exact).max() < 1e-12
    monkeypatch.setattr(winding, "DIRECT_SHARE", np.inf)
    assert np.abs(Solid(vertices, faces).winding(points) - exact).max() < 0.08


def test_inside_of_analytic_shapes():
    sphere = Solid(*uv_sphere(1.0, 32))
    points = RNG.uniform(-1.3, 1.3, (4000, 3))
    radius = np.linalg.norm(points, axis=1)
    # The polygon lies between the inscribed radius cos(pi / 64) and 1.
    clear = (radius < 0.99) | (radius > 1.01)
    assert (sphere.inside(points)[clear] == (radius < 1)[clear]).all()
    cube = Solid(*box([0, 0, 0], [1, 1, 1]))
    points = RNG.uniform(-0.5, 1.5, (4000, 3))
    assert (cube.inside(points) == ((points > 0) & (points < 1)).all(axis=1)).all()
    assert cube.inside(np.zeros((2, 3, 3)) + 0.5).shape == (2, 3)


def test_union_of_two_overlapping_boxes():
    solid = Solid(*TWO_BOXES)
    points = np.array([[0.75, 0.75, 0.75], [0.25, 0.25, 0.25], [1.25, 1.25, 1.25], [1.25, 0.25, 0.25],
                       [0.25, 1.25, 1.25], [2, 2, 2]])
    assert solid.inside(points).tolist() == [True, True, True, False, False, False]
    assert solid.winding(points[:1])[0] == pytest.approx(2.0, abs=0.01)  # overlapping parts add up


def test_torus_hole_is_outside():
    solid = Solid(*torus(1.0, 0.3))
    assert solid.inside(np.array([[0, 0, 0], [1, 0, 0], [0, -1, 0.2], [0, 0, 0.5], [1.4, 0, 0]])).tolist() \
        == [False, True, True, False, False]


def test_faces_buried_in_another_part_are_not_boundary():
    # Box A's face x = 1 lies wholly inside B; its faces y = 0, 1 and z = 0, 1 stick out of B.
    a, b = box([0, 0, 0], [1, 1, 1]), box([0.5, -1, -1], [2, 2, 2])
    solid = Solid(*soup(a, b))
    corners = soup(a, b)[0][soup(a, b)[1]]
    on_x1 = np.isclose(corners[:, :, 0], 1).all(axis=1) & (np.arange(24) < 12)
    assert not solid.boundary[on_x1].any()
    assert solid.boundary[~on_x1].all()  # the rest of A crosses B's wall; all of B's faces show
    inner = Solid(*soup(box([0, 0, 0], [3, 3, 3]), box([1, 1, 1], [2, 2, 2])))
    assert inner.boundary.tolist() == [True] * 12 + [False] * 12


def test_hollow_shell_keeps_its_cavity():
    outer, inner = box([0, 0, 0], [1, 1, 1]), flipped(box([0.1, 0.1, 0.1], [0.9, 0.9, 0.9]))
    solid = Solid(*soup(outer, inner))
    assert solid.inside(np.array([[0.5, 0.5, 0.5], [0.05, 0.5, 0.5], [0.5, 0.95, 0.5], [1.1, 0.5, 0.5]])).tolist() \
        == [False, True, True, False]
    assert solid.boundary.all()
    centres = soup(outer, inner)[0][soup(outer, inner)[1]].mean(axis=1)
    # Inner walls face the cavity (toward the middle), outer walls away from it.
    toward_middle = np.einsum("ij,ij->i", solid.outward, np.array([0.5, 0.5, 0.5]) - centres) > 0
    assert toward_middle.tolist() == [False] * 12 + [True] * 12
    assert solid.volume == pytest.approx(1 - 0.8 ** 3, rel=0.01)


def test_flipped_parts_count_as_solid_with_outward_normals():
    # Box A wound inward, box B half its triangles reversed, overlapping.
    a = flipped(box([0, 0, 0], [1, 1, 1]))
    b = box([0.5, 0.5, 0.5], [1.5, 1.5, 1.5])
    b[1][::2] = b[1][::2, ::-1]
    vertices, faces = soup(a, b)
    solid = Solid(vertices, faces)
    assert solid.inside(np.array([[0.25, 0.25, 0.25], [0.75, 0.75, 0.75], [1.25, 1.25, 1.25]])).all()
    reference = Solid(*TWO_BOXES)
    assert solid.boundary.tolist() == reference.boundary.tolist()
    assert np.allclose(solid.outward, reference.outward)
    centres = vertices[faces].mean(axis=1)
    part_centre = np.where((np.arange(24) < 12)[:, None], 0.5, 1.0)
    assert (np.einsum("ij,ij->i", solid.outward, centres - part_centre) > 0).all()
    assert solid.volume == pytest.approx(reference.volume)


def test_volume_and_centre_of_mass_of_a_union():
    # A cube and a slab sticking out of it: 1 + 2 * 0.5 * 0.5 - 0.5 * 0.5 * 0.5 of overlap.
    solid = Solid(*soup(box([0, 0, 0], [1, 1, 1]), box([0.5, 0.25, 0.25], [2.5, 0.75, 0.75])))
    pieces = [(1.0, [0.5, 0.5, 0.5]), (1.5 * 0.25, [1.75, 0.5, 0.5])]
    volume = sum(v for v, _ in pieces)
    centre = sum(v * np.array(c) for v, c in pieces) / volume
    assert solid.volume == pytest.approx(volume, rel=0.005)
    assert np.allclose(solid.centre_of_mass, centre, atol=0.005)
    sphere = Solid(*uv_sphere(1.0, 48, centre=(1, 2, 3)))
    polygon = Solid(*uv_sphere(1.0, 48)).volume
    assert polygon == pytest.approx(4 / 3 * np.pi, rel=0.01)
    assert sphere.volume == pytest.approx(polygon, rel=0.002)
    assert np.allclose(sphere.centre_of_mass, [1, 2, 3], atol=0.002)


def test_open_box_is_solid_deep_inside():
    vertices, faces = box([0, 0, 0], [1, 1, 1])
    open_box = Solid(vertices, faces[:-2])  # the face z = 1 is missing
    # 1 minus the missing square's solid angle over 4 pi: 5/6 at the centre, 1/2 on the square
    # (a plane figure is a hemisphere seen from inside it), less above: the solid is the box.
    w = open_box.winding(np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 0.98], [0.9, 0.2, 0.99], [0.5, 0.5, 1.02]]))
    assert w[0] == pytest.approx(5 / 6, abs=0.01)
    assert w[1] > 0.5 and w[2] > 0.5 and w[3] < 0.5
    assert open_box.volume == pytest.approx(1.0, rel=0.03)
    assert np.allclose(open_box.centre_of_mass, 0.5, atol=0.02)
    assert open_box.boundary.all()


def test_degenerate_and_duplicate_faces_change_nothing():
    vertices, faces = TWO_BOXES
    clean = Solid(vertices, faces)
    # Every vertex duplicated, a face repeated three times, zero-area faces of every kind.
    messy_vertices = np.vstack([vertices, vertices, [[5, 5, 5]]])
    messy_faces = np.vstack([faces, faces[:3] + len(vertices), faces[:1], faces[:1], [[0, 0, 1], [0, 8, 0], [0, 1, 1]],
                             [[16, 16, 16]], [[0, 4, 0 + len(vertices)]]])
    messy = Solid(messy_vertices, messy_faces)
    points = RNG.uniform(-0.5, 2, (500, 3))
    assert np.allclose(messy.winding(points), clean.winding(points))
    assert messy.volume == pytest.approx(clean.volume)
    assert messy.boundary[:24].tolist() == clean.boundary.tolist()
    assert messy.boundary[24:29].tolist() == clean.boundary[[0, 1, 2, 0, 0]].tolist()
    assert not messy.boundary[29:].any() and not messy.outward[29:].any()


def test_a_face_and_its_reverse_cancel():
    # Two cubes side by side, each closed: the wall between them is a face and its reverse.
    a, b = box([0, 0, 0], [1, 1, 1]), box([1, 0, 0], [2, 1, 1])
    vertices, faces = soup(a, b)
    solid = Solid(vertices, faces)
    wall = np.isclose(vertices[faces][:, :, 0], 1).all(axis=1)
    assert wall.sum() == 4 and not solid.boundary[wall].any() and solid.boundary[~wall].all()
    assert solid.inside(np.array([[1.0, 0.5, 0.5]]))[0]
    assert solid.volume == pytest.approx(2.0, rel=0.005)


def test_boundary_mesh_is_closed_and_outward():
    vertices, faces, alone = Solid(*soup(box([0, 0, 0], [3, 3, 3]), box([1, 1, 1], [2, 2, 2]))).boundary_mesh()
    assert len(faces) == 12 and alone.all()  # the buried box is gone and comes near no face
    corners = vertices[faces]
    signed_volume = np.einsum("ij,ij->i", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])).sum() / 6
    assert signed_volume == pytest.approx(27.0)


def test_faces_crossed_by_another_part_are_not_alone():
    vertices, faces, alone = Solid(*TWO_BOXES).boundary_mesh()
    corners = vertices[faces]
    # Faces at 0 or 1.5 on some axis lie where only one box is: alone. The others are cut by
    # the other box's surface (the overlap is [0.5, 1]^3).
    far = (np.isclose(corners, 0.0).all(axis=1) | np.isclose(corners, 1.5).all(axis=1)).any(axis=1)
    assert alone[far].all() and not alone[~far].any()


@pytest.mark.parametrize("shift", [0.5, 0.3], ids=["on the midpoints", "between them"])
def test_faces_partly_buried_are_clipped_to_the_union(shift):
    vertices, faces, _ = Solid(*soup(box([0, 0, 0], [1, 1, 1]), box([shift] * 3, [1 + shift] * 3))).boundary_mesh()
    corners = vertices[faces]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    # Each box loses three squares of the overlap's side, 1 - shift, to the other.
    assert np.linalg.norm(cross, axis=1).sum() / 2 == pytest.approx(12 - 6 * (1 - shift) ** 2, rel=0.02)
    weights = RNG.dirichlet(np.ones(3), len(faces))
    samples = np.einsum("nk,nkj->nj", weights, corners)
    within = lambda low, high: ((samples > low + 1e-9) & (samples < high - 1e-9)).all(axis=1)  # noqa: E731
    if shift == 0.5:
        assert not (within(0, 1) | within(shift, 1 + shift)).any()
    # Off the curves by more than a piece (1/16 of a face's diagonal), nothing is buried.
    deep = lambda low, high: ((samples > low + 0.09) & (samples < high - 0.09)).all(axis=1)  # noqa: E731
    assert not (deep(0, 1) | deep(shift, 1 + shift)).any()
    # Wound outward: the pieces enclose the union's volume.
    signed_volume = np.einsum("ij,ij->i", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])).sum() / 6
    assert signed_volume == pytest.approx(2 - (1 - shift) ** 3, rel=0.02)


def test_signed_distance_takes_the_sign_of_the_solid():
    solid = Solid(*TWO_BOXES)
    d = solid.signed_distance(np.array([[0.75, 0.75, 0.75], [3, 3, 3]]), np.array([0.25, 1.5]))
    assert d.tolist() == [-0.25, 1.5]


def test_steps_report_progress_and_build_the_same_solid():
    seen = []
    solid = run(Solid.steps(*TWO_BOXES), lambda fraction, stage: seen.append(fraction))
    assert seen == sorted(seen) and seen[0] == 0.0 and seen[-1] == 1.0 and len(seen) >= 4
    assert solid.boundary.tolist() == Solid(*TWO_BOXES).boundary.tolist()


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_vertices_are_refused(bad):
    vertices, faces = box([0, 0, 0], [1, 1, 1])
    vertices[3, 1] = bad
    with pytest.raises(ValueError, match="finite"):
        Solid(vertices, faces)


def _enclosed(box_index, boxes):
    """Whether the surface of a box lies in the union of the others (at its corners, edge
    midpoints and face centres): a flipped box there is a cavity by the Solid's rule."""
    x, y, z, size, _ = boxes[box_index]
    grid = np.array([[x, y, z]]) + size * np.stack(np.meshgrid(*[[0, 0.5, 1]] * 3), axis=-1).reshape(-1, 3)
    others = [b for k, b in enumerate(boxes) if k != box_index]
    return all(any(all(b[i] <= p[i] <= b[i] + b[3] for i in range(3)) for b in others) for p in grid)


@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(0.2, 1), st.booleans()),
                min_size=1, max_size=4))
def test_unions_of_random_boxes_flipped_or_not(boxes):
    # (A box and its exact reverse cancel face by face: that soup is refused as enclosing nothing.)
    assume(len({b[:4] for b in boxes}) == len(boxes))
    assume(not any(flip and _enclosed(k, boxes) for k, (*_, flip) in enumerate(boxes)))
    meshes = [(flipped if flip else (lambda m: m))(box([x, y, z], [x + size, y + size, z + size]))
              for x, y, z, size, flip in boxes]
    solid = Solid(*soup(*meshes))
    points = np.random.default_rng(len(boxes)).uniform(-1.2, 2.2, (300, 3))
    low = np.array([b[:3] for b in boxes])
    high = low + np.array([b[3] for b in boxes])[:, None]
    within = ((points[:, None] > low) & (points[:, None] < high)).all(axis=2)
    margin = np.minimum(np.abs(points[:, None] - low), np.abs(points[:, None] - high)).min(axis=(1, 2))
    clear = margin > 1e-6
    assert (solid.inside(points)[clear] == within.any(axis=1)[clear]).all()
