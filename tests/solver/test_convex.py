"""The approximate convex decomposition the physics check collides a mesh with."""
import numpy as np
from scipy.spatial import ConvexHull, Delaunay

from handshape_addon.solver.convex import CONCAVITY, concavity, convex_pieces, loose_parts


def torus(major=0.035, minor=0.012, around=48, tube=16, centre=(0.0, 0.0, 0.0)):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, around, endpoint=False),
                       np.linspace(0, 2 * np.pi, tube, endpoint=False), indexing="ij")
    verts = np.stack([(major + minor * np.cos(v)) * np.cos(u), (major + minor * np.cos(v)) * np.sin(u),
                      minor * np.sin(v)], -1).reshape(-1, 3) + centre
    tris = []
    for i in range(around):
        for j in range(tube):
            a, b = i * tube + j, ((i + 1) % around) * tube + j
            c, d = ((i + 1) % around) * tube + (j + 1) % tube, i * tube + (j + 1) % tube
            tris += [(a, b, c), (a, c, d)]
    return verts, np.array(tris)


def box(size=0.04, centre=(0.0, 0.0, 0.0)):
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size / 2 + centre
    return corners, ConvexHull(corners).simplices


def test_a_convex_mesh_is_one_piece():
    verts, tris = box()
    pieces = convex_pieces(verts, tris)
    assert len(pieces) == 1 and concavity(pieces[0]) <= 1e-12


def test_loose_parts_are_pieces_of_their_own():
    a, ta = box()
    b, tb = box(centre=(0.1, 0.0, 0.0))
    verts, tris = np.vstack([a, b]), np.vstack([ta, tb + len(a)])
    assert len(loose_parts(tris, len(verts))) == 2
    assert len(convex_pieces(verts, tris)) == 2


def test_a_ring_is_cut_into_convex_pieces_that_leave_its_hole_open():
    verts, tris = torus()
    pieces = convex_pieces(verts, tris)
    assert 4 <= len(pieces) <= 16
    assert all(concavity(p) <= CONCAVITY for p in pieces)
    hulls = [Delaunay(p) for p in pieces]
    # The pieces cover the ring's surface...
    covered = np.zeros(len(verts), bool)
    for h in hulls:
        covered |= h.find_simplex(verts, tol=1e-9) >= 0
    assert covered.mean() > 0.99
    # ...and none reaches into the hole: a rod of 15 mm radius through it touches nothing.
    angles = np.linspace(0, 2 * np.pi, 24)
    rod = np.array([[0.015 * np.cos(a), 0.015 * np.sin(a), z] for a in angles for z in (-0.01, 0.0, 0.01)])
    assert not any((h.find_simplex(rod) >= 0).any() for h in hulls)


def test_an_unwelded_box_is_one_piece_and_a_lone_sheet_none():
    verts, tris = box()
    # Each face with vertices of its own, as STL and glTF store a box split along its seams.
    unwelded = verts[tris].reshape(-1, 3)
    pieces = convex_pieces(unwelded, np.arange(len(unwelded)).reshape(-1, 3))
    assert len(pieces) == 1 and ConvexHull(pieces[0]).volume > 0.99 * 0.04 ** 3
    sheet = np.array([[0.1, 0, 0], [0.14, 0, 0], [0.14, 0.04, 0], [0.1, 0.04, 0]])
    both = np.vstack([verts, sheet])
    with_sheet = np.vstack([tris, np.array([[0, 1, 2], [0, 2, 3]]) + len(verts)])
    assert len(convex_pieces(both, with_sheet)) == 1
