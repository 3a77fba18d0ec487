"""The fast generalized winding number of a triangle soup (Barill et al. 2018).

w(q), the triangles' signed solid angles summed over 4 pi (Jacobson et al. 2013), is 1 inside a
closed outward-wound surface and 0 outside; overlapping parts add up. A binary tree of median
splits keeps per node the area-weighted centroid c, a radius r, the area vector sum N and
M = sum a (x - c)^T; a node more than BETA * r away contributes its second-order expansion,
nearer ones open down to leaves of exact solid angles (Van Oosterom and Strackee 1983).
"""
from __future__ import annotations

import numpy as np

BETA = 2.0  # a node is far when the query is more than BETA radii away (Barill's accuracy)
LEAF = 8    # triangles a leaf
PROBE = 256          # queries whose descent tells whether the tree pays for a batch of them
DIRECT_SHARE = 0.5   # when the probes open leaves for more than this share of the triangles...
DIRECT_BLOCK = 20000  # ...all triangles are summed exactly, this many solid angles at a time (in cache)


def dot(u, v):
    return np.einsum("ij,ij->i", u, v)


def solid_angles(relative):
    """Signed solid angles of triangles (..., 3, 3) given relative to the viewpoint (corners minus
    the point): Van Oosterom-Strackee. Component by component on contiguous rows: about twice as
    fast as with cross and einsum, and this is where the solid's queries spend their time."""
    rows = np.ascontiguousarray(np.moveaxis(relative.reshape(-1, 3, 3), 0, -1))
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = rows
    la, lb, lc = np.sqrt(ax * ax + ay * ay + az * az), np.sqrt(bx * bx + by * by + bz * bz), \
        np.sqrt(cx * cx + cy * cy + cz * cz)
    det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    ab, ac, bc = ax * bx + ay * by + az * bz, ax * cx + ay * cy + az * cz, bx * cx + by * cy + bz * cz
    return 2 * np.arctan2(det, la * lb * lc + ab * lc + ac * lb + bc * la)


def median_order(points, depth):
    """An order of points in which each node's index range, level by level, splits at its
    median along its widest axis: points stay sorted along each axis within every node, and
    a split is a stable partition of those three orders (no sort after the first)."""
    n, position = len(points), np.arange(len(points))
    by_axis = [np.argsort(points[:, k], kind="stable") for k in range(3)]
    for level in range(depth):
        starts = np.arange(2 ** level) * n // 2 ** level
        ends, middle = np.r_[starts[1:], n], (2 * np.arange(2 ** level) + 1) * n // 2 ** (level + 1)
        axis = np.argmax([points[by_axis[k][ends - 1], k] - points[by_axis[k][starts], k] for k in range(3)], axis=0)
        node = np.repeat(np.arange(2 ** level), ends - starts)
        left = np.empty(n, bool)
        for k in range(3):
            left[by_axis[k][axis[node] == k]] = (position < middle[node])[axis[node] == k]
        for k in range(3):
            goes_left = left[by_axis[k]]
            rank_left = np.cumsum(goes_left)
            rank_left -= np.r_[0, rank_left][starts][node] + 1
            reordered = np.empty(n, np.intp)
            reordered[np.where(goes_left, starts[node] + rank_left, middle[node] + position - starts[node] - rank_left - 1)] \
                = by_axis[k]
            by_axis[k] = reordered
    return by_axis[0]


def quartered(corners):
    """Triangles (n, 3, 3) split at their edges' midpoints, four a triangle in a row, wound as it is."""
    a, b, c = np.moveaxis(corners, 1, 0)
    ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
    return np.stack([np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))],
                    axis=1).reshape(-1, 3, 3)


def subdivided(corners):
    """Triangles far longer than most split into four at their midpoints (the same solid
    angles) with the input triangle of each piece: else a node holding one big triangle among
    small ones is near every query and opens to its leaves."""
    longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
    limit = max(4 * float(np.median(longest)), float(np.linalg.norm(np.ptp(corners.reshape(-1, 3), axis=0))) / 64)
    parent = np.arange(len(corners))
    while (longest > limit).any():
        big = longest > limit
        corners = np.concatenate([corners[~big], quartered(corners[big])])
        parent = np.concatenate([parent[~big], np.repeat(parent[big], 4)])
        longest = np.concatenate([longest[~big], np.repeat(longest[big] / 2, 4)])
    return corners, parent


class WindingTree:
    """Balanced binary tree over triangles in heap order (node i has children 2i+1, 2i+2);
    `source` holds the input triangle of each leaf slot."""

    def __init__(self, corners):
        corners, parent = subdivided(corners)
        n = len(corners)
        self.depth = max(0, int(np.ceil(np.log2(n / LEAF))))
        self.first_leaf = 2 ** self.depth - 1
        starts = np.arange(2 ** self.depth) * n // 2 ** self.depth
        sizes = np.diff(np.r_[starts, n])
        width = np.arange(sizes.max())
        self.valid = width < sizes[:, None]
        triangle = median_order(corners.mean(axis=1), self.depth)[np.where(self.valid, starts[:, None] + width, starts[:, None])]
        self.corners = corners[triangle]
        self.source = parent[triangle]
        cross = np.cross(self.corners[..., 1, :] - self.corners[..., 0, :], self.corners[..., 2, :] - self.corners[..., 0, :])
        self.area_vector = cross / 2
        self.centroid = self.corners.mean(axis=2)
        area = np.linalg.norm(cross, axis=2) * self.valid
        centre = np.einsum("lk,lkj->lj", area, self.centroid) / area.sum(axis=1)[:, None]
        reach = np.linalg.norm(self.corners - centre[:, None, None, :], axis=3).max(axis=2)
        inf = np.where(self.valid, 0, np.inf)[..., None]
        low, high = (self.corners.min(axis=2) + inf).min(axis=1), (self.corners.max(axis=2) - inf).max(axis=1)
        levels = [(area.sum(axis=1), centre, (reach * self.valid).max(axis=1), low, high)]
        while len(levels[-1][0]) > 1:
            area, centre, radius, low, high = (v.reshape(-1, 2, *v.shape[1:]) for v in levels[-1])
            mean = np.einsum("lk,lkj->lj", area, centre) / area.sum(axis=1)[:, None]
            # The farthest corner of the children's boxes, where that is nearer than their spheres.
            box_reach = np.linalg.norm(np.maximum(np.abs(low - mean[:, None]), np.abs(high - mean[:, None])), axis=2)
            radius = np.minimum(np.linalg.norm(centre - mean[:, None], axis=2) + radius, box_reach).max(axis=1)
            levels.append((area.sum(axis=1), mean, radius, low.min(axis=1), high.max(axis=1)))
        self.levels = levels[::-1]
        _, self.centre, self.radius, self.low, self.high = (np.concatenate(v) for v in zip(*self.levels))

    def weigh(self, weights):
        """Moments for triangles counted `weights` times (0 leaves one out, -1 flips it)."""
        self.leaf_weight = weights[self.source] * self.valid
        vector = self.area_vector * self.leaf_weight[..., None]
        leaf_centre = self.centre[self.first_leaf:]
        normal = vector.sum(axis=1)
        moment = np.einsum("lki,lkj->lij", vector, self.centroid - leaf_centre[:, None])
        normals, moments = [normal], [moment]
        for level in range(self.depth - 1, -1, -1):
            child_centre = self.levels[level + 1][1].reshape(-1, 2, 3)
            shift = child_centre - self.levels[level][1][:, None]
            child_normal = normals[-1].reshape(-1, 2, 3)
            moments.append(moments[-1].reshape(-1, 2, 3, 3).sum(axis=1)
                           + np.einsum("lki,lkj->lij", child_normal, shift))
            normals.append(child_normal.sum(axis=1))
        self.normal, self.moment = np.concatenate(normals[::-1]), np.concatenate(moments[::-1])
        counted = self.leaf_weight != 0
        self._counted_corners, self._counted_weight = self.corners[counted], self.leaf_weight[counted]

    def winding(self, points):
        """The winding number at points (n, 3), frontier by frontier from the root; or, where
        the queries lie so close among the triangles (a compact soup of overlapping parts, a
        mesh of few triangles) that the tree would open to most of its leaves, every triangle
        summed exactly, which costs less than the descent."""
        points = np.asarray(points, float)
        probes = points[:PROBE]
        total, owner, node = self._frontier(probes)
        opened = self.valid[node - self.first_leaf].sum()
        if opened > DIRECT_SHARE * len(probes) * len(self._counted_weight):
            return self._summed(points)
        if len(points) > len(probes):
            total, owner, node = self._frontier(points)
        leaf = node - self.first_leaf
        width = self.corners.shape[1]
        angles = solid_angles(self.corners[leaf] - points[owner][:, None, None, :])
        total += np.bincount(np.repeat(owner, width), angles * self.leaf_weight[leaf].ravel(), len(points))
        return total / (4 * np.pi)

    def _frontier(self, points):
        """The far nodes' expansions summed per point, and the (point, leaf node) pairs left near."""
        total = np.zeros(len(points))
        owner, node = np.arange(len(points)), np.zeros(len(points), np.intp)
        for level in range(self.depth + 1):
            offset = self.centre[node] - points[owner]
            squared = dot(offset, offset)
            far = squared > (BETA * self.radius[node]) ** 2
            if far.any():
                total += np.bincount(owner[far], self._expansion(offset[far], node[far], squared[far]), len(points))
            owner, node = owner[~far], node[~far]
            if level < self.depth:
                owner, node = np.repeat(owner, 2), (2 * node[:, None] + np.array([1, 2])).ravel()
        return total, owner, node

    def _summed(self, points):
        """The exact winding number: every counted triangle's solid angle, a block at a time."""
        corners, weight = self._counted_corners, self._counted_weight
        out = np.empty(len(points))
        block = max(1, DIRECT_BLOCK // max(len(weight), 1))
        for start in range(0, len(points), block):
            near = points[start:start + block]
            angles = solid_angles(corners[None] - near[:, None, None, :]).reshape(len(near), -1)
            out[start:start + block] = angles @ weight
        return out / (4 * np.pi)

    def _expansion(self, offset, node, squared):
        """Solid angle of far nodes to second order: r.N / d^3 + tr M / d^3 - 3 r.M r / d^5."""
        moment = self.moment[node]
        inverse_cube = squared ** -1.5
        return inverse_cube * (dot(offset, self.normal[node]) + np.trace(moment, axis1=1, axis2=2)
                               - 3 * np.einsum("ni,nij,nj->n", offset, moment, offset) / squared)

    def overlapping(self, low, high, owner_of_triangle, owner_of_box=None):
        """Triangles whose boxes overlap a box (low[k], high[k]) of an owner other than theirs:
        box k's owner is owner_of_box[k], by default k itself."""
        _, triangle = self.meeting(low, high, owner_of_triangle, owner_of_box)
        return np.isin(np.arange(len(owner_of_triangle)), triangle)

    def meeting(self, low, high, owner_of_triangle, owner_of_box=None):
        """(box, triangle) pairs whose boxes overlap, of different owners."""
        owner_of_box = np.arange(len(low)) if owner_of_box is None else owner_of_box
        box, node = np.arange(len(low)), np.zeros(len(low), np.intp)
        for level in range(self.depth + 1):
            meet = (self.low[node] <= high[box]).all(axis=1) & (self.high[node] >= low[box]).all(axis=1)
            box, node = box[meet], node[meet]
            if level < self.depth:
                box, node = np.repeat(box, 2), (2 * node[:, None] + np.array([1, 2])).ravel()
        corners = self.corners[node - self.first_leaf]
        meet = (corners.min(axis=2) <= high[box][:, None]).all(axis=2) & (corners.max(axis=2) >= low[box][:, None]).all(axis=2)
        triangle = self.source[node - self.first_leaf]
        meet &= self.valid[node - self.first_leaf] & (owner_of_triangle[triangle] != owner_of_box[box][:, None])
        return np.broadcast_to(box[:, None], meet.shape)[meet], triangle[meet]
