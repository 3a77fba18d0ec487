"""Triangle meshes as a Surface: exact closest points and signed distances.

The nearest triangle to a query is exact, never approximate. A k-d tree over the triangle
centroids gives k candidates, each measured exactly. A triangle whose centroid is D away can
be no closer than D - R (R: the largest centroid-to-corner distance), so once the k-th
centroid's D_k - R reaches the best candidate's distance, nothing else can beat it. Where it
does not (a query more than a triangle or so from the surface), a search for a ball of
radius best + R would take every triangle whose centroid lies in it, hundreds when the query
is far or deep inside; instead a hierarchy of oriented boxes opens only the boxes nearer than
the best candidate, and as boxes hug the surface those are few.

Inside/outside comes from the angle-weighted pseudo-normal of the closest feature (face,
edge or vertex; Bærentzen & Aanæs 2005): for a closed, consistently wound mesh the sign of
(p - closest) . pseudo-normal is the sign of the signed distance. Any other mesh is grasped as
the boundary of its solid, signed by the winding number where the pseudo-normal cannot vouch
(solver/grasped.py).
"""
from __future__ import annotations

import numpy as np

from .mesh_topology import (edge_normal_sums, edge_topology, open_edges, principal_extents, shell_centre,
                            signed_volumes, solid_centre, used_vertices, vertex_normal_sums)
from .grasped import GraspedMesh
from .surface import Surface, _normalize

# Where on its triangle a closest point lies; indexes the per-triangle pseudo-normal table.
_FACE, _EDGE_AB, _EDGE_BC, _EDGE_CA, _VERTEX_A, _VERTEX_B, _VERTEX_C = range(7)

# Queries run in blocks of points and box searches in chunks of (point, box) pairs, so the
# temporaries stay small enough for the cache and a huge batch never exhausts memory.
_POINT_BLOCK = 2048
_PAIR_CHUNK = 1 << 15


def _validated(vertices, triangles):
    vertices = np.asarray(vertices, dtype=float)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {vertices.shape}")
    triangles = np.asarray(triangles)
    if triangles.size == 0:
        raise ValueError("the mesh has no triangles")
    if triangles.ndim != 2 or triangles.shape[1] != 3:
        raise ValueError(f"triangles must have shape (F, 3), got {triangles.shape}")
    if not np.issubdtype(triangles.dtype, np.integer):
        raise ValueError(f"triangle indices must be integers, got dtype {triangles.dtype}")
    bad = np.flatnonzero(~np.isfinite(vertices).all(axis=1))
    if bad.size:
        raise ValueError(f"vertices must have finite coordinates: {bad.size} do not, the first is vertex {bad[0]}")
    low, high = int(triangles.min()), int(triangles.max())
    if low < 0 or high >= len(vertices):
        raise ValueError(f"triangle indices must lie in [0, {len(vertices)}), got {low}..{high}")
    return vertices, triangles.astype(np.intp)


def _count(n, noun):
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _z_order(points):
    """An order of points (n, 3) along a Morton curve: queries near each other in space then run
    together, and the trees' and triangles' rows they read stay in cache."""
    if len(points) < 2:
        return np.arange(len(points))
    low = points.min(axis=0)
    cell = ((points - low) * (1023 / max(float(np.ptp(points, axis=0).max()), 1e-300))).astype(np.uint32)
    for shift, mask in ((16, 0x030000FF), (8, 0x0300F00F), (4, 0x030C30C3), (2, 0x09249249)):
        cell = (cell | (cell << shift)) & mask  # spreads each coordinate's 10 bits three apart
    return np.argsort(cell[:, 0] | (cell[:, 1] << 1) | (cell[:, 2] << 2))


def _first_of_each_group(values, group_starts):
    """Index of the first smallest value in each run of `values` starting at `group_starts`."""
    group = np.zeros(len(values), np.intp)
    group[group_starts[1:]] = 1
    group = np.cumsum(group)
    at_smallest = np.flatnonzero(values == np.minimum.reduceat(values, group_starts)[group])
    return at_smallest[np.r_[True, group[at_smallest][1:] != group[at_smallest][:-1]]]


class _BoxTree:
    """A hierarchy of oriented boxes over the triangles, split at the median of the widest axis.

    Each box follows the principal axes of what it holds, so a patch of surface gets a thin
    box and the distance to the box is nearly the distance to the patch.
    """

    def __init__(self, corners, leaf_size=4):
        n = len(corners)
        # Leaves then hold more than leaf_size / 2 and at most leaf_size triangles.
        self.depth = max(0, int(np.ceil(np.log2(n / leaf_size))))
        centroids = corners.mean(axis=1)
        order = np.arange(n)
        for level in range(self.depth):
            starts, sizes = self._ranges(level, n)
            sorted_centroids = centroids[order]
            low = np.minimum.reduceat(sorted_centroids, starts)
            spread = np.maximum.reduceat(sorted_centroids, starts) - low
            axis = np.argmax(spread, axis=1)
            rows = np.arange(len(starts))
            # Each node's keys scaled into [0, 1) and offset by its number sort all nodes in one go.
            fraction = (sorted_centroids[np.arange(n), np.repeat(axis, sizes)] - np.repeat(low[rows, axis], sizes)) \
                / np.repeat(spread[rows, axis] * (1 + 1e-9) + 1e-300, sizes)
            order = order[np.argsort(np.repeat(rows, sizes) + fraction, kind="stable")]
        # Coordinate-major, so each box's reductions run along contiguous memory.
        coordinates = np.ascontiguousarray(corners[order].transpose(2, 0, 1))
        levels = []
        for level in range(self.depth + 1):
            # Short nodes repeat their last triangle, harmless for a box or a minimum.
            members = self._padded(*self._ranges(level, n))
            levels.append(self._fit(coordinates[:, members].reshape(3, len(members), -1).transpose(1, 0, 2)))
        # Heap order (the box at i has children 2i + 1 and 2i + 2), one row per quantity.
        self._boxes = np.ascontiguousarray(np.concatenate(levels).T)
        self._leaf_triangles = order[members]
        self._first_leaf = 2 ** self.depth - 1

    @staticmethod
    def _fit(points):
        """Oriented boxes around points (n, 3, m), as rows of centre, three unit axes, half sizes.

        Any orthonormal axes give a box that contains the points; the principal ones a thin box.
        """
        mean = points.mean(axis=2)
        centred = points - mean[:, :, None]
        _, axes = np.linalg.eigh(centred @ centred.transpose(0, 2, 1))
        local = axes.transpose(0, 2, 1) @ centred
        low, high = local.min(axis=2), local.max(axis=2)
        centre = mean + (axes @ ((low + high) / 2)[:, :, None])[:, :, 0]
        return np.column_stack([centre, axes.transpose(0, 2, 1).reshape(-1, 9), (high - low) / 2])

    @staticmethod
    def _padded(starts, sizes):
        return starts[:, None] + np.minimum(np.arange(sizes.max()), sizes[:, None] - 1)

    @staticmethod
    def _ranges(level, n):
        """Where each node of `level` starts among the sorted triangles, and how many it holds."""
        starts = np.arange(2 ** level) * n // 2 ** level
        return starts, np.diff(np.r_[starts, n])

    def _box_squared_distances(self, points, node):
        box = np.take(self._boxes, node, axis=1)
        offset = points - box[0:3]
        excess = np.abs(np.einsum("kij,ij->kj", box[3:12].reshape(3, 3, -1), offset))
        excess -= box[12:15]
        np.maximum(excess, 0.0, out=excess)
        return np.einsum("ij,ij->j", excess, excess)

    def improve(self, points, best_squared, best_triangle, squared_distances):
        """Where a triangle is nearer to points[:, i] than best_squared[i], takes it (in place).

        Level by level over (point, box) pairs, in chunks that each finish down to the leaves
        before the next starts, so a finished chunk tightens the bound for those waiting.
        """
        pending = [(np.arange(points.shape[1]), np.zeros(points.shape[1], np.intp), 0)]
        while pending:
            owner, node, level = pending.pop()
            while level < self.depth and len(owner):
                if len(owner) > _PAIR_CHUNK:
                    pending.append((owner[_PAIR_CHUNK:], node[_PAIR_CHUNK:], level))
                    owner, node = owner[:_PAIR_CHUNK], node[:_PAIR_CHUNK]
                owner = np.repeat(owner, 2)
                node = (2 * node[:, None] + np.array([1, 2])).ravel()
                nearer = self._box_squared_distances(np.take(points, owner, axis=1), node) < best_squared[owner]
                owner, node, level = owner[nearer], node[nearer], level + 1
            if not len(owner):
                continue
            triangles = self._leaf_triangles[node - self._first_leaf]
            squared = squared_distances(np.take(points, np.repeat(owner, triangles.shape[1]), axis=1),
                                        triangles.ravel())
            # Owners stay sorted through repeat and compaction, so each one's leaves are contiguous.
            starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]]) * triangles.shape[1]
            first = _first_of_each_group(squared, starts)
            who = owner[starts // triangles.shape[1]]
            better = squared[first] < best_squared[who]
            best_squared[who[better]] = squared[first[better]]
            best_triangle[who[better]] = triangles.ravel()[first[better]]


class MeshSurface(Surface):
    """A triangle mesh in world coordinates, as the boundary of its solid (SPEC 10).

    Besides the Surface interface it keeps `vertices` (coincident ones merged, so a mesh split
    along seams still counts as closed), `triangles` (zero-area ones dropped, wound outward;
    for a soup, an open or an inconsistently wound mesh those of its solid's boundary),
    `face_normals`, `face_areas`, `area`, `volume`, `bounds` (lowest and highest corner),
    `grasped` (solver/grasped.py), and for the caller to pass on: `closed` (its solid is
    bounded: every edge shared by exactly two triangles, or a solid by winding number),
    `holes` (boundary edges of a closed piece) and `warnings`.
    """

    kind = "MESH"

    def __init__(self, vertices, triangles, neighbours=8):
        from scipy.spatial import cKDTree  # scipy only once a mesh is measured: the solver imports without it

        vertices, triangles = _validated(vertices, triangles)
        self.warnings: list[str] = []
        vertices, merged = np.unique(vertices, axis=0, return_inverse=True)
        triangles = merged.reshape(-1)[triangles]

        corners = vertices[triangles]
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        double_area = np.linalg.norm(cross, axis=1)
        diagonal = float(np.linalg.norm(np.ptp(corners.reshape(-1, 3), axis=0)))
        # Relative to the mesh size: below this a cross product is mostly rounding, its normal noise.
        keep = double_area > 1e-14 * diagonal ** 2
        if not keep.any():
            raise ValueError("every triangle of the mesh has zero area")
        if not keep.all():
            self.warnings.append(f"dropped {_count(np.count_nonzero(~keep), 'zero-area triangle')}")
            triangles, corners, cross, double_area = triangles[keep], corners[keep], cross[keep], double_area[keep]
        self.grasped = GraspedMesh(vertices, triangles)
        if self.grasped.solid is not None:
            vertices, triangles = self.grasped.vertices, self.grasped.triangles
            corners = vertices[triangles]
            cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
            double_area = np.linalg.norm(cross, axis=1)

        used = vertices[used_vertices(triangles, len(vertices))]
        origin = used.mean(axis=0)
        relative = corners - origin
        tetra_volumes = signed_volumes(relative)
        self.volume = float(tetra_volumes.sum())
        if self.volume < 0 and self.grasped.solid is None:
            triangles, corners, relative = triangles[:, [0, 2, 1]], corners[:, [0, 2, 1]], relative[:, [0, 2, 1]]
            cross, tetra_volumes, self.volume = -cross, -tetra_volumes, -self.volume
            self.warnings.append("the triangles faced inward (negative volume): their winding was flipped")

        self.vertices = vertices
        self.triangles = triangles
        self.face_normals = cross / double_area[:, None]
        self.face_areas = double_area / 2.0
        self.area = float(self.face_areas.sum())
        edge_of_triangle = self._read_topology(len(vertices), warn=self.grasped.solid is None)
        self._feature_normals = self._pseudo_normals(corners, edge_of_triangle).reshape(-1, 3)

        if self.grasped.solid is not None:
            self._take_the_solid()
        elif self.closed and self.volume > 1e-9 * diagonal ** 3:
            self.centre_of_mass = solid_centre(origin, relative, tetra_volumes, self.volume)
        else:
            self.centre_of_mass = shell_centre(corners, self.face_areas, self.area)
        self.torque_scale = float(np.linalg.norm(used - self.centre_of_mass, axis=1).max())
        self.extents = principal_extents(used)
        self.bounds = (used.min(axis=0), used.max(axis=0))

        a, ab, ac = corners[:, 0], corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
        aa, abac, cc = np.einsum("ij,ij->i", ab, ab), np.einsum("ij,ij->i", ab, ac), np.einsum("ij,ij->i", ac, ac)
        bc2 = aa + cc - 2 * abac
        gram = double_area ** 2  # aa * cc - abac ** 2 without its cancellation on slivers
        # One row per quantity (gathers then read contiguous rows); the per-triangle constants
        # leave four dot products and no division per (point, triangle) pair.
        self._triangle_rows = np.ascontiguousarray(np.column_stack(
            [a, ab, ac, self.face_normals, aa, cc, bc2, abac, 1 / aa, 1 / cc, 1 / bc2,
             cc / gram, abac / gram, aa / gram]).T)

        centroids = corners.mean(axis=1)
        # A hair wider than measured so that rounding in the bound can never skip a triangle.
        self._reach = float(np.linalg.norm(corners - centroids[:, None], axis=2).max()) * (1 + 1e-9) + 1e-12 * diagonal
        self._tree = cKDTree(centroids)
        self._neighbours = min(int(neighbours), len(centroids))
        self._boxes = _BoxTree(corners)

    def _take_the_solid(self):
        """Volume, centre of mass and closedness from the solid: its boundary mesh is open
        along the rims of clipped faces, yet the solid it bounds is well defined."""
        solid = self.grasped.solid
        self.volume, self.centre_of_mass = solid.volume, solid.centre_of_mass
        self.closed, self.holes = True, 0
        self.warnings.append(self.grasped.note)

    def _read_topology(self, n_vertices, warn=True):
        """Sets closed and holes, warns (with `warn`: a solid's boundary is open along its
        clipped rims by design) about holes, non-manifold edges and inconsistent winding, and
        returns the undirected edge id of each triangle's edges AB, BC, CA."""
        edge_id, uses = edge_topology(self.triangles, n_vertices)
        self.holes, non_manifold = open_edges(uses)
        self.closed = self.holes == 0 and non_manifold == 0
        if not warn:
            return edge_id
        if self.holes:
            self.warnings.append(f"the mesh is open: {_count(self.holes, 'boundary edge')}")
        if non_manifold:
            self.warnings.append(f"{_count(non_manifold, 'edge')} shared by more than two triangles")
        shared_by_two = uses[edge_id.ravel()] == 2
        directed = self.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        keys = directed[shared_by_two, 0] * n_vertices + directed[shared_by_two, 1]
        same_way = len(keys) - len(np.unique(keys))
        if same_way:
            self.warnings.append(f"{_count(same_way, 'edge')} with the same direction in both triangles: the winding "
                                 "is inconsistent, so inside and outside are unreliable near them")
        return edge_id

    def _pseudo_normals(self, corners, edge_of_triangle):
        """(F, 7, 3): per triangle the normals of its face, edges AB, BC, CA and vertices A, B, C."""
        face = self.face_normals
        edge = _normalize(edge_normal_sums(face, edge_of_triangle)[edge_of_triangle])
        to_next = corners[:, [1, 2, 0]] - corners
        to_previous = corners[:, [2, 0, 1]] - corners
        angle = np.arctan2(np.linalg.norm(np.cross(to_next, to_previous), axis=2),
                           np.einsum("fki,fki->fk", to_next, to_previous))
        vertex = _normalize(vertex_normal_sums(self.triangles, angle, face, len(self.vertices))[self.triangles])
        features = np.concatenate([face[:, None, :], edge, vertex], axis=1)
        # Faces meeting back to back (a fin, the rim of a clipped face) sum to no direction: the face's own.
        return np.where(np.linalg.norm(features, axis=2, keepdims=True) > 0.5, features, face[:, None, :])

    def _squared_distances(self, points, triangle):
        """Squared distances from points[:, i] (3, N) to triangle[i] (N,).

        Inside the face's prism the distance to its plane, else the nearest of the three edge
        segments, all from dot products with the point. They pick the nearest triangle; its
        closest point is then recomputed without their cancellation.
        """
        rows = np.take(self._triangle_rows, triangle, axis=1)
        ap = points - rows[0:3]
        d1 = np.einsum("ij,ij->j", rows[3:6], ap)
        d2 = np.einsum("ij,ij->j", rows[6:9], ap)
        height = np.einsum("ij,ij->j", rows[9:12], ap)
        ap2 = np.einsum("ij,ij->j", ap, ap)
        aa, cc, bc2, abac, inv_aa, inv_cc, inv_bc2, v_d1, vw_d, w_d2 = rows[12:]
        v = v_d1 * d1 - vw_d * d2
        w = w_d2 * d2 - vw_d * d1
        in_prism = (v >= 0) & (w >= 0) & (v + w <= 1)
        t = np.clip(d1 * inv_aa, 0, 1)
        nearest_edge = ap2 - t * (2 * d1 - t * aa)
        t = np.clip(d2 * inv_cc, 0, 1)
        np.minimum(nearest_edge, ap2 - t * (2 * d2 - t * cc), out=nearest_edge)
        along_bc = d2 - d1 - abac + aa  # (p - b) . (c - b)
        t = np.clip(along_bc * inv_bc2, 0, 1)
        np.minimum(nearest_edge, ap2 - 2 * d1 + aa - t * (2 * along_bc - t * bc2), out=nearest_edge)
        return np.where(in_prism, height * height, nearest_edge)

    def _closest_features(self, points, triangle):
        """Closest points of points (n, 3) on triangle (n,) and the features they lie on.

        Ericson's region test (Real-Time Collision Detection 5.1.5), its regions assigned in
        reverse so that, as with his early returns, the first matching test wins.
        """
        rows = np.take(self._triangle_rows, triangle, axis=1)
        a, ab, ac = rows[0:3], rows[3:6], rows[6:9]
        ap = points.T - a
        d1, d2 = np.einsum("ij,ij->j", ab, ap), np.einsum("ij,ij->j", ac, ap)
        aa, cc, _, abac, inv_aa, inv_cc, inv_bc2, v_d1, vw_d, w_d2 = rows[12:]
        d3, d4, d5, d6 = d1 - aa, d2 - abac, d1 - abac, d2 - cc
        va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
        along_bc = (d4 - d3) * inv_bc2
        regions = (
            ((va <= 0) & (d4 >= d3) & (d5 >= d6), 1 - along_bc, along_bc, _EDGE_BC),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), 0.0, d2 * inv_cc, _EDGE_CA),
            ((d6 >= 0) & (d5 <= d6), 0.0, 1.0, _VERTEX_C),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), d1 * inv_aa, 0.0, _EDGE_AB),
            ((d3 >= 0) & (d4 <= d3), 1.0, 0.0, _VERTEX_B),
            ((d1 <= 0) & (d2 <= 0), 0.0, 0.0, _VERTEX_A),
        )
        v, w = v_d1 * d1 - vw_d * d2, w_d2 * d2 - vw_d * d1
        feature = np.full(len(triangle), _FACE)
        for region, region_v, region_w, region_feature in regions:
            v = np.where(region, region_v, v)
            w = np.where(region, region_w, w)
            feature[region] = region_feature
        return (a + v * ab + w * ac).T, feature

    def _nearest_triangles(self, points):
        """The exactly nearest triangle to each of points (n, 3)."""
        centroid_distance, triangle = self._tree.query(points, k=self._neighbours)
        centroid_distance, triangle = centroid_distance.reshape(len(points), -1), triangle.reshape(len(points), -1)
        points = np.ascontiguousarray(points.T)
        squared = self._squared_distances(np.repeat(points, self._neighbours, axis=1), triangle.ravel())
        pick = np.argmin(squared.reshape(triangle.shape), axis=1)
        best_squared = squared.reshape(triangle.shape)[np.arange(len(pick)), pick]
        best_triangle = triangle[np.arange(len(pick)), pick]
        if self._neighbours == len(self.triangles):
            return best_triangle
        # Beyond the k-th centroid no triangle is nearer than that distance minus the reach.
        # Rounding can make a squared distance a hair negative: a NaN would skip the search.
        unsure = np.flatnonzero(centroid_distance[:, -1] - self._reach < np.sqrt(np.maximum(best_squared, 0.0)))
        if unsure.size:
            unsure_squared, unsure_triangle = best_squared[unsure], best_triangle[unsure]
            self._boxes.improve(points[:, unsure], unsure_squared, unsure_triangle, self._squared_distances)
            best_triangle[unsure] = unsure_triangle
        return best_triangle

    def _query(self, points):
        """Closest points (..., 3), their features' pseudo-normals, and per point its nearest
        triangle and whether the closest point lies inside its face (flat, -1 where not finite)."""
        points = np.asarray(points, dtype=float)
        flat = points.reshape(-1, 3)
        closest = np.full(flat.shape, np.nan)
        normals = np.full(flat.shape, np.nan)
        triangles, on_face = np.full(len(flat), -1), np.zeros(len(flat), bool)
        # Non-finite queries (say, the NaN of a missed exit_point) answer NaN instead of breaking the batch.
        finite = np.flatnonzero(np.isfinite(flat).all(axis=1))
        finite = finite[_z_order(flat[finite])]
        for start in range(0, len(finite), _POINT_BLOCK):
            block = finite[start:start + _POINT_BLOCK]
            triangle = self._nearest_triangles(flat[block])
            closest[block], feature = self._closest_features(flat[block], triangle)
            normals[block] = np.take(self._feature_normals, 7 * triangle + feature, axis=0)
            triangles[block], on_face[block] = triangle, feature == _FACE
        return closest.reshape(points.shape), normals.reshape(points.shape), triangles, on_face

    def closest(self, points):
        """Exact closest points on the triangles and the pseudo-normals of the features they lie on."""
        closest, normals, _, _ = self._query(points)
        return closest, normals

    def sdf(self, points):
        points = np.asarray(points, dtype=float)
        closest, normals, triangle, on_face = self._query(points)
        offset = points - closest
        distance = np.linalg.norm(offset, axis=-1)
        pseudo_inside = np.einsum("...i,...i->...", offset, normals) < 0
        if self.grasped.solid is None:
            return np.where(pseudo_inside, -distance, distance)
        flat = points.reshape(-1, 3)
        finite = triangle >= 0
        inside = pseudo_inside.reshape(-1).copy()
        inside[finite] = self.grasped.inside(flat[finite], inside[finite], triangle[finite], on_face[finite])
        return np.where(inside.reshape(distance.shape), -distance, distance)

    def inside(self, points):
        if self.grasped.solid is None:
            return self.sdf(points) < 0.0
        return self.grasped.solid.inside(points)

    def sample(self, n, rng):
        triangle = rng.choice(len(self.triangles), size=n, p=self.face_areas / self.area)
        # sqrt makes the barycentric coordinates uniform over the triangle's area.
        root = np.sqrt(rng.random(n))
        along = rng.random(n)
        rows = np.take(self._triangle_rows, triangle, axis=1)
        points = rows[0:3] + root * (1 - along) * rows[3:6] + root * along * rows[6:9]
        return points.T, self.face_normals[triangle]
