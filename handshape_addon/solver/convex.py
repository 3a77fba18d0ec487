"""An approximate convex decomposition of a triangle mesh, for the physics check: MuJoCo
collides a mesh as its convex hull, so a mug would be a solid lump with no handle hole.

Each loose part is one piece if it is convex within CONCAVITY (no surface point deeper than
that inside the part's hull: the concavity measure of V-HACD and CoACD); otherwise it is cut
in two by the plane through its centre across its longest principal axis, and each half
again, MAX_DEPTH times at most. A half is the surface points on its side and the points
where the mesh's edges cross the plane (the outline of the cut), so its hull is that of the
half of the solid. Coincident vertices are merged first, so a mesh split along its seams (an
unwelded box, as glTF and STL store one) is one part, not six flat faces; a flat piece (a lone
sheet, which encloses nothing) is left out, as MuJoCo cannot collide it. CoACD would cut
better, but it is a compiled dependency for every platform the extension ships to; these
pieces only need to be good to a few millimetres.
"""
from __future__ import annotations

import numpy as np

from .solid import unique_rows

CONCAVITY = 2e-3        # metres
MAX_DEPTH = 4           # at most 2**4 pieces a loose part
MIN_POINTS = 8          # fewer surface points than this: too small to split further
OUTLINE_REACH = 2e-3    # metres, at least, from a piece's points to the outline that closes it
SAMPLES_PER_AREA = 1e5  # surface samples per m2 besides the vertices (1 per cm2)


def loose_parts(triangles, n_vertices):
    """Triangle index arrays, one per connected set of triangles (sharing vertices)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    tris = np.asarray(triangles)
    rows = np.repeat(tris[:, 0], 2)
    cols = tris[:, 1:].ravel()
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    _, labels = connected_components(graph, directed=False)
    face_labels = labels[tris[:, 0]]
    return [np.flatnonzero(face_labels == k) for k in np.unique(face_labels)]


def surface_points(verts, tris, rng):
    """The vertices of the triangles and area-weighted samples on them."""
    corners = verts[tris]
    areas = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1) / 2
    count = int(min(SAMPLES_PER_AREA * areas.sum(), 20000))
    picked = rng.choice(len(tris), size=count, p=areas / areas.sum()) if count and areas.sum() > 0 else []
    a, b = rng.random((2, len(picked)))
    flip = a + b > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    c = corners[picked]
    samples = c[:, 0] + a[:, None] * (c[:, 1] - c[:, 0]) + b[:, None] * (c[:, 2] - c[:, 0])
    return np.vstack([verts[np.unique(tris)], samples])


def is_solid(points):
    """Whether the points' hull has volume: not all on a plane or a line (thinner than 1e-9 of
    their extent)."""
    from scipy.spatial import ConvexHull, QhullError

    extent = float(np.ptp(points, axis=0).max()) if len(points) else 0.0
    if len(points) < 4 or extent <= 0:
        return False
    try:
        return ConvexHull(points).volume > 1e-9 * extent ** 3
    except QhullError:
        return False


def concavity(points):
    """How deep the deepest point lies inside the hull of all of them (0 for a convex set)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(points)
    except QhullError:
        return 0.0  # flat or degenerate: nothing to cut
    depth = -(points @ hull.equations[:, :3].T + hull.equations[:, 3])
    return float(depth.min(axis=1).max())


def _cut_outline(verts, tris, centre, axis):
    """Points where the triangles' edges cross the plane through `centre` normal to `axis`."""
    side = (verts - centre) @ axis
    edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    s0, s1 = side[edges[:, 0]], side[edges[:, 1]]
    crossing = (s0 < 0) != (s1 < 0)
    e, s0, s1 = edges[crossing], s0[crossing], s1[crossing]
    t = (s0 / (s0 - s1))[:, None]
    return verts[e[:, 0]] + t * (verts[e[:, 1]] - verts[e[:, 0]])


def _own_outline(points, outline):
    """The plane crosses the whole part, elsewhere too: only its outline where this piece's
    surface meets it closes the piece (within a few sample spacings of the piece's points)."""
    from scipy.spatial import cKDTree

    if not len(outline):
        return outline
    tree = cKDTree(points)
    spacing = np.median(tree.query(points, k=2)[0][:, 1])
    near = tree.query(outline, distance_upper_bound=max(3 * spacing, OUTLINE_REACH))[0] < np.inf
    return outline[near]


def _split(points, outline_of, depth):
    """Convex point sets covering `points` (a piece of the solid's surface, with its cuts)."""
    if depth >= MAX_DEPTH or len(points) < MIN_POINTS or concavity(points) <= CONCAVITY:
        return [points]
    centre = points.mean(axis=0)
    spread = points - centre
    axis = np.linalg.eigh(spread.T @ spread)[1][:, -1]
    outline = _own_outline(points, outline_of(centre, axis))
    side = spread @ axis
    pieces = []
    for half in (side < 0, side >= 0):
        part = np.vstack([points[half], outline])
        if len(part) >= 4:
            pieces += _split(part, outline_of, depth + 1)
    return pieces


def convex_pieces(verts, tris, seed=0):
    """Point sets (each (M, 3)) whose convex hulls together approximate the mesh's solid."""
    verts, index = unique_rows(np.asarray(verts, float) + 0.0)  # + 0.0: -0 is 0
    tris = index[np.asarray(tris)]
    rng = np.random.default_rng(seed)
    pieces = []
    for faces in loose_parts(tris, len(verts)):
        part = tris[faces]
        pieces += _split(surface_points(verts, part, rng), lambda c, a, p=part: _cut_outline(verts, p, c, a), 0)
    return [p for p in pieces if is_solid(p)]
