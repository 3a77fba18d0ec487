"""The solid of a triangle soup (SPEC 10): inside where the generalized winding number is >= 1/2.

The winding number (solver/winding.py) is 1 inside a closed outward-wound surface and 0
outside; overlapping parts add up, a hole leaves it near 1 deep inside.

First the soup is cleaned: coincident vertices merge, zero-area triangles drop, duplicates count
once, a triangle and its reverse cancel (an internal double wall). A *part* is the triangles
joined by manifold edges (two triangles each); its winding is made consistent across them, then
it faces outward (positive volume) unless it lies inside the other parts (their winding just off
its largest faces >= 1/2): then it is a cavity, like the inner wall of a hollow shell, and stays
inward. So a part flipped wholesale is solid and a shell of two opposite surfaces hollow; a
flipped part wholly inside others is, by the same rule, a cavity.
"""
from __future__ import annotations

from functools import cached_property

import numpy as np

from .mesh_topology import crumpled_vertices, edge_topology, folded_edges, signed_volumes, solid_centre
from .progress import run
from .winding import WindingTree, dot, quartered

_POINT_BLOCK = 2048  # queries per traversal, so its (point, node) pairs stay a few MB
_SAMPLE_BLOCK = 8192  # boundary samples between two progress steps
_CAVITY_SAMPLES = 9  # faces of a part the cavity test looks past
_RAYS = 128  # per axis of the volume's ray grid when the closed parts overlap
_OPEN_RAYS = 64  # rays per axis when a part is open: a winding query per stretch between crossings
# A clipped face halves until its pieces are 1/16 of it or 0.5 mm (half the 1 mm contact
# tolerance, meshes in metres) near the curves crossing it: at most 4^4 pieces a face.
_CLIP_DEPTH, _CLIP_FLOOR = 4, 5e-4
_SUB_CENTROIDS = np.array([[4, 1, 1], [1, 4, 1], [1, 1, 4]]) / 6.0  # corner sub-triangles' centroids


def unique_rows(rows):
    """The distinct rows (n, 3) and each row's index among them (lexicographic sorts, far
    faster than np.unique(axis=0))."""
    order = np.lexsort(rows.T[::-1])
    ordered = rows[order]
    new = np.r_[True, (ordered[1:] != ordered[:-1]).any(axis=1)]
    index = np.empty(len(rows), np.intp)
    index[order] = np.cumsum(new) - 1
    return ordered[new], index


def _cleaned(vertices, triangles):
    """Merged vertices, the kept triangles, and per input triangle its kept row (-1: dropped or cancelled)."""
    vertices, triangles = np.asarray(vertices, dtype=float), np.asarray(triangles)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or triangles.ndim != 2 or triangles.shape[1] != 3:
        raise ValueError(f"need vertices (V, 3) and triangles (T, 3), got {vertices.shape}, {triangles.shape}")
    if not np.isfinite(vertices).all():
        raise ValueError("vertices must have finite coordinates")
    if not triangles.size or triangles.min() < 0 or triangles.max() >= len(vertices):
        raise ValueError(f"need triangles with indices in [0, {len(vertices)})")
    merged_vertices, merged = unique_rows(vertices + 0.0)  # + 0.0: -0 is 0
    merged = merged[triangles.astype(np.intp)]
    corners = merged_vertices[merged]
    double_area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    # Below this a cross product is mostly rounding: such a triangle bounds nothing.
    usable = np.flatnonzero(double_area > 1e-14 * float(np.linalg.norm(np.ptp(merged_vertices, axis=0))) ** 2)
    if not len(usable):
        raise ValueError("every triangle of the mesh has zero area")
    ordered = np.sort(merged[usable], axis=1)
    # A cyclic rotation of the sorted corners keeps the winding of (low, middle, high).
    parity = np.where(np.any([(merged[usable] == np.roll(ordered, turn, axis=1)).all(axis=1) for turn in range(3)],
                             axis=0), 1, -1)
    unique, group = unique_rows(ordered)
    net = np.bincount(group, parity, minlength=len(unique))
    kept = net != 0
    if not kept.any():
        raise ValueError("every triangle of the mesh cancels with its reverse: it encloses nothing")
    kept_triangles = np.where((net[kept] > 0)[:, None], unique[kept], unique[kept][:, [0, 2, 1]])
    row = np.full(len(triangles), -1)
    row[usable] = np.where(kept, np.cumsum(kept) - 1, -1)[group]
    return merged_vertices, kept_triangles, row


def parts(triangles, n_vertices):
    """Per triangle: its part, whether it must flip to agree with its part's winding, and
    whether its part is closed (every edge manifold and the winding consistent)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    count = len(triangles)
    directed = triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = directed.min(axis=1) * n_vertices + directed.max(axis=1)
    order = np.argsort(key, kind="stable")
    start = np.flatnonzero(np.r_[True, np.diff(key[order]) != 0])
    uses = np.diff(np.r_[start, len(key)])
    first, second = order[start[uses == 2]], order[start[uses == 2] + 1]
    same_direction = directed[first, 0] == directed[second, 0]
    # Two copies of each triangle, as given (t) and flipped (t + count): neighbours agree when
    # their shared edge runs opposite ways, so a consistent winding is a component not holding
    # both copies of anything.
    a, b = first // 3, second // 3
    ends = np.r_[np.where(same_direction, b + count, b), np.where(same_direction, b, b + count)]
    graph = coo_matrix((np.ones(2 * len(a)), (np.r_[a, a + count], ends)), shape=(2 * count, 2 * count))
    _, label = connected_components(graph, directed=False)
    as_given, flipped = label[:count], label[count:]
    part = np.unique(np.minimum(as_given, flipped), return_inverse=True)[1].reshape(-1)
    manifold_slot = np.empty(3 * count, bool)
    manifold_slot[order] = np.repeat(uses == 2, uses)
    fine = manifold_slot.reshape(-1, 3).all(axis=1) & (as_given != flipped)
    closed = np.bincount(part, ~fine, minlength=part.max() + 1) == 0
    return part, as_given > flipped, closed[part]


class Solid:
    """The solid of a triangle soup: `winding`, `inside`, and per input triangle `boundary`
    (it bounds the solid: just off its two sides, at its centroid or at one of its three
    corner sub-triangles' centroids, one side is inside and the other not) and `outward`
    (its unit normal toward the outside; for a buried triangle its part's outward; zero for a
    dropped or cancelled one). `volume` and `centre_of_mass` of the union: exact by the
    divergence theorem for closed parts that bury nothing of each other; otherwise along a grid
    of vertical rays, exact along each, so the error is that of the 2D midpoint rule (about
    2e-3 relative for a box at 128 x 128 rays; an open part's solid, decided at the middle of
    each stretch between crossings on 64 x 64 rays, about 1e-2). `Solid.steps(...)` builds one
    as a progress generator.

    A triangle of a closed part whose box meets no other part's box is boundary without a
    query: the others add nothing there. That is exact unless the part passes through itself,
    so a part that shows it does (folded edges, crumpled fans) is measured as an open one.
    """

    def __init__(self, vertices, triangles):
        run(self._build(vertices, triangles))

    @classmethod
    def steps(cls, vertices, triangles):
        """Builds a Solid, yielding (fraction, stage) between pieces; returns the Solid."""
        solid = cls.__new__(cls)
        yield from solid._build(vertices, triangles)
        return solid

    def _build(self, vertices, triangles):
        yield 0.0, "cleaning the mesh"
        self.vertices, kept, self._row = _cleaned(vertices, triangles)
        part, flip, self._closed = parts(kept, len(self.vertices))
        self._part = part
        self._triangles = np.where(flip[:, None], kept[:, [0, 2, 1]], kept)
        # A closed part whose faces fold onto each other (a concave polygon triangulated over
        # itself) overlaps itself: it is measured as an open part is, by its winding number.
        # So is one where a corner's fan crumples (a noisy scan's decimated spikes passing
        # through its surface): its faces, their edges and corners may face inward anywhere.
        edge_id, uses = edge_topology(self._triangles, len(self.vertices))
        folded = folded_edges(self.vertices, self._triangles, edge_id, uses)[edge_id].any(axis=1)
        folded |= crumpled_vertices(self.vertices, self._triangles)[self._triangles].any(axis=1)
        self._closed &= np.bincount(part, folded, part.max() + 1)[part] == 0
        yield 0.2, "building the winding-number tree"
        corners = self.vertices[self._triangles]
        self._tree = WindingTree(corners)
        origin = np.stack([np.bincount(part, corners[:, :, k].mean(axis=1)) for k in range(3)], axis=1) \
            / np.bincount(part)[:, None]
        relative = corners - origin[part][:, None]
        inward = np.bincount(part, dot(relative[:, 0], np.cross(relative[:, 1], relative[:, 2]))) < 0
        self._tree.weigh(np.where(inward[part], 0.0, 1.0))  # the others, for the cavity test
        yield 0.35, "telling cavities from flipped parts"
        flipped = inward & ~self._cavities(corners, part, inward)
        self._weight = np.where(flipped[part], -1.0, 1.0)
        self._tree.weigh(self._weight)
        self._scale = float(np.linalg.norm(np.ptp(corners.reshape(-1, 3), axis=0)))
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]) * self._weight[:, None]
        self._normals = cross / np.linalg.norm(cross, axis=1)[:, None]
        self._boundary, self._outward = yield from self._boundary_steps(corners)
        yield 1.0, "solid ready"

    def _cavities(self, corners, part, inward):
        """Whether each part lies inside the others: their winding just outside each of its
        largest triangles (off the side it does not face) is at least 1/2."""
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        area = np.linalg.norm(cross, axis=1)
        order = np.lexsort((-area, part))
        start = np.searchsorted(part[order], part[order])
        chosen = order[(np.arange(len(order)) - start < _CAVITY_SAMPLES) & inward[part[order]]]
        if not len(chosen):
            return np.zeros(len(inward), bool)
        # Off the part, so that another part's coplanar wall reads as one side, not 1/2.
        step = 1e-3 * area[chosen] / np.linalg.norm(corners[chosen] - np.roll(corners[chosen], 1, axis=1), axis=2).max(axis=1)
        outside = corners[chosen].mean(axis=1) - (step / area[chosen])[:, None] * cross[chosen]
        exposed = np.bincount(part[chosen], self._tree_winding(outside) < 0.5, len(inward))
        return inward & (exposed == 0)

    def _boundary_steps(self, corners):
        """Per kept triangle: whether it bounds the solid, and its outward unit normal."""
        fast = self._closed.copy()
        part_count = self._part.max() + 1
        if part_count > 1:
            order = np.argsort(self._part, kind="stable")
            starts = np.searchsorted(self._part[order], np.arange(part_count))
            low = np.minimum.reduceat(corners.min(axis=1)[order], starts)
            high = np.maximum.reduceat(corners.max(axis=1)[order], starts)
            fast &= ~self._tree.overlapping(low, high, self._part)
        boundary, votes = fast.copy(), fast.astype(float)
        offset = _side_steps(corners, self._normals, self._scale)
        slow = np.flatnonzero(~fast)
        for piece in range(4):
            # The centroid first; the corner sub-triangles only where it found no boundary.
            rows = slow if piece == 0 else slow[~boundary[slow]]
            weights = np.full(3, 1 / 3) if piece == 0 else _SUB_CENTROIDS[piece - 1]
            for begin in range(0, len(rows), _SAMPLE_BLOCK):
                block = rows[begin:begin + _SAMPLE_BLOCK]
                sample = np.einsum("j,njk->nk", weights, corners[block])
                back = self._tree_winding(sample - offset[block]) >= 0.5
                front = self._tree_winding(sample + offset[block]) >= 0.5
                boundary[block[back != front]] = True
                np.add.at(votes, block, back.astype(float) - front)
                yield 0.4 + 0.6 * (piece + begin / len(rows)) / 4, "finding the solid's boundary"
        return boundary, self._normals * np.where(votes >= 0, 1.0, -1.0)[:, None]

    def _tree_winding(self, points):
        out = np.empty(len(points))
        for begin in range(0, len(points), _POINT_BLOCK):
            out[begin:begin + _POINT_BLOCK] = self._tree.winding(points[begin:begin + _POINT_BLOCK])
        return out

    def winding(self, points):
        """Generalized winding number at points (..., 3): exact near the surface, to about
        1e-3 (second-order expansion, BETA = 2) farther off."""
        points = np.asarray(points, dtype=float)
        return self._tree_winding(points.reshape(-1, 3)).reshape(points.shape[:-1])

    def inside(self, points):
        """Whether points (..., 3) are in the solid (winding >= 1/2)."""
        return self.winding(points) >= 0.5

    def signed_distance(self, points, distance):
        """Distance to the boundary (unsigned, as measured by the caller) signed by the
        solid: negative inside, as Surface.sdf."""
        return np.where(self.inside(points), -np.abs(distance), np.abs(distance))

    @property
    def boundary(self):
        """(T,) bool per input triangle: it bounds the solid (not buried, not cancelled)."""
        return np.where(self._row >= 0, self._boundary[self._row], False)

    @property
    def outward(self):
        """(T, 3) unit normals per input triangle toward the outside of the solid."""
        return np.where((self._row >= 0)[:, None], self._outward[self._row], 0.0)

    def boundary_mesh(self):
        """(vertices, triangles, alone) of the solid's boundary, wound so its normals face outward.
        A boundary triangle `alone` (of a closed part, and no other part's triangle within its box)
        bounds the solid all over and comes whole; any other is clipped: only its pieces that bound
        the solid come (`_clipped`), so the mesh follows the curves where other parts cross it, to
        within a piece, with T-junctions along them."""
        alone = self._alone
        whole = np.flatnonzero(self._boundary & alone)
        corners = self.vertices[self._triangles[whole]]
        inward = dot(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), self._outward[whole]) < 0
        pieces = self._clipped(np.flatnonzero(self._boundary & ~alone))
        corners = np.concatenate([np.where(inward[:, None, None], corners[:, [0, 2, 1]], corners), pieces])
        vertices, index = unique_rows(corners.reshape(-1, 3))
        return vertices, index.reshape(-1, 3), np.arange(len(corners)) < len(whole)

    def _clipped(self, rows):
        """The pieces of kept triangles `rows` that bound the solid (the solid on one side just off
        a piece's centroid, not the other), as corners wound outward. A piece splits at its
        midpoints while another part's triangle may cross it, or, on an open part (whose winding
        varies along it), while its quarters disagree; pieces of closed parts crossing nothing
        bound the solid all over or nowhere."""
        corners, parent, kept = self.vertices[self._triangles[rows]], rows, []
        # (piece, triangle of another part) pairs that may cross: a quarter can only meet its piece's.
        piece, other = self._tree.meeting(corners.min(axis=1), corners.max(axis=1), self._part, self._part[rows])
        piece, other = np.divmod(np.unique(piece * len(self._triangles) + other), len(self._triangles))
        for depth in range(_CLIP_DEPTH + 1):
            crossing, in_plane = _crossing(corners[piece], self.vertices[self._triangles[other]], self._scale)
            piece, other = piece[crossing], other[crossing]
            flat = np.isin(np.arange(len(corners)), piece[in_plane[crossing]])
            longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
            splits = (depth < _CLIP_DEPTH) & (longest > _CLIP_FLOOR)
            split = splits & np.isin(np.arange(len(corners)), piece)
            varying = np.flatnonzero(splits & ~split & ~self._closed[parent])
            if len(varying):
                back, front = self._solid_by_sides(quartered(corners[varying]), np.repeat(parent[varying], 4),
                                                   np.zeros(4 * len(varying), bool))
                bounds = (back != front).reshape(-1, 4)
                split[varying[bounds.any(axis=1) & ~bounds.all(axis=1)]] = True
            settled, settled_parent = corners[~split], parent[~split]
            back, front = self._solid_by_sides(settled, settled_parent, flat[~split])
            bounds = back != front
            settled, outward = settled[bounds], self._normals[settled_parent[bounds]] * np.where(back[bounds], 1.0, -1.0)[:, None]
            inward = dot(np.cross(settled[:, 1] - settled[:, 0], settled[:, 2] - settled[:, 0]), outward) < 0
            kept.append(np.where(inward[:, None, None], settled[:, [0, 2, 1]], settled))
            corners, parent = quartered(corners[split]), np.repeat(parent[split], 4)
            onward = split[piece]
            piece = (4 * (np.cumsum(split) - 1)[piece[onward]][:, None] + np.arange(4)).ravel()
            other = np.repeat(other[onward], 4)
        return np.concatenate(kept)

    def _solid_by_sides(self, corners, parent, flat):
        """Whether the solid is just behind and just in front of the centroids of pieces
        (n, 3, 3) of kept triangles `parent` (their normals' sides). Across a piece the winding
        number drops by 1 (its weight) going front, unless another triangle lies in its plane
        (`flat`): there it is looked up on both sides."""
        step = _side_steps(corners, self._normals[parent], self._scale)
        centroid = corners.mean(axis=1)
        front = self._tree_winding(centroid + step)
        back = front + 1
        back[flat] = self._tree_winding(centroid[flat] - step[flat])
        return back >= 0.5, front >= 0.5

    @cached_property
    def _alone(self):
        """Per kept triangle: of a closed part, and no other part's triangle within its box."""
        corners = self.vertices[self._triangles]
        low, high = corners.min(axis=1), corners.max(axis=1)
        return self._closed & ~self._tree.overlapping(low, high, self._part, self._part)

    part_count = property(lambda self: int(self._part.max()) + 1)
    volume = property(lambda self: self._mass[0])
    centre_of_mass = property(lambda self: self._mass[1])

    @cached_property
    def _mass(self):
        """(volume, centre of mass): inside lengths along a grid of vertical rays."""
        corners = self.vertices[self._triangles]
        corners = np.where((self._weight < 0)[:, None, None], corners[:, [0, 2, 1]], corners)
        closed = bool(self._closed.all())
        if self._alone.all() and self._boundary.all():
            # Closed parts that bury nothing of each other: exact, by the divergence theorem.
            origin = corners.reshape(-1, 3).mean(axis=0)
            tetra = signed_volumes(corners - origin)
            volume = float(tetra.sum())
            if volume > 0:
                return volume, solid_centre(origin, corners - origin, tetra, volume)
        rays = _RAYS if closed else _OPEN_RAYS
        low, high = corners.min(axis=(0, 1)), corners.max(axis=(0, 1))
        step = (high - low)[:2] / rays
        first = low[:2] + np.array([0.5137, 0.4713]) * step  # odd offsets: rays rarely graze round-number edges
        ray, height, jump = _crossings(corners, first, step, rays)
        if not closed:
            # The box's floor and ceiling end the first and last stretch of every ray, so a
            # missing face (an open top) still leaves a stretch to decide.
            ray = np.r_[ray, np.repeat(np.arange(rays * rays), 2)]
            height = np.r_[height, np.tile([low[2], high[2]], rays * rays)]
            jump = np.r_[jump, np.zeros(2 * rays * rays)]
        order = np.lexsort((height, ray))
        ray, height, jump = ray[order], height[order], jump[order]
        same_ray = ray[1:] == ray[:-1]
        x, y = first[0] + (ray // rays) * step[0], first[1] + (ray % rays) * step[1]
        if closed:
            # The winding number of closed parts is constant between crossings, changed by each.
            count = np.cumsum(jump)
            before = np.r_[0, count][np.maximum.accumulate(np.where(np.r_[True, ~same_ray], np.arange(len(ray)), 0))]
            inside = same_ray & (count - before >= 0.5)[:-1]
        else:
            # An open part's winding varies between crossings: decided at the middle of each
            # stretch between two of them (one query a stretch, where the rays pass the solid).
            middle = (height[1:] + height[:-1]) / 2
            inside = np.zeros(len(middle), bool)
            stretch = np.flatnonzero(same_ray)
            inside[stretch] = self._tree_winding(np.column_stack([x[:-1], y[:-1], middle])[stretch]) >= 0.5
        length = np.where(inside, height[1:] - height[:-1], 0.0)
        volume = float(length.sum() * step[0] * step[1])
        if volume <= 0:
            return 0.0, (low + high) / 2
        centre = np.array([length @ x[:-1], length @ y[:-1], length @ (height[1:] + height[:-1]) / 2]) / length.sum()
        return volume, centre


def _side_steps(corners, normals, scale):
    """Steps along the normals (n, 3) off triangles (n, 3, 3): well inside the distance from a
    sample to its triangle's edges (a third of a height), above rounding at the mesh's scale."""
    height = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1) \
        / np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
    return np.maximum(1e-3 * height, 1e-10 * scale)[:, None] * normals


def _crossing(a, b, scale):
    """Per pair of triangles a[k], b[k] (n, 3, 3): whether b may cross a, and whether b lies in
    a's plane (within the side steps, _side_steps, so a's two sides may differ by more than a's
    own step). Crossing: no separating axis among their normals, the cross products of their
    edges and their edges' in-plane normals (Gottschalk's test, exact for coplanar ones too),
    and, for b in a's plane, a not wholly inside b (the solid changes only across b's edges)."""
    edge_a, edge_b = np.roll(a, -1, axis=1) - a, np.roll(b, -1, axis=1) - b
    normal_a, normal_b = np.cross(edge_a[:, 0], edge_a[:, 1]), np.cross(edge_b[:, 0], edge_b[:, 1])
    # b's in-plane edge normals come first: they point into b.
    axes = np.concatenate([np.cross(normal_b[:, None], edge_b), np.cross(normal_a[:, None], edge_a),
                           normal_a[:, None], normal_b[:, None],
                           np.cross(edge_a[:, :, None], edge_b[:, None]).reshape(-1, 9, 3)], axis=1)
    on_a, on_b = np.einsum("nkj,naj->nak", a, axes), np.einsum("nkj,naj->nak", b, axes)
    # Rounding at the mesh's scale: touching counts as crossing.
    tolerance = 1e-9 * scale * np.linalg.norm(axes, axis=2)
    apart = (on_a.max(axis=2) < on_b.min(axis=2) - tolerance) | (on_b.max(axis=2) < on_a.min(axis=2) - tolerance)
    longest = np.linalg.norm(edge_a, axis=2).max(axis=1)
    in_plane = np.abs(on_b[:, 6] - on_a[:, 6, :1]).max(axis=1) <= 1e-3 * longest * np.linalg.norm(axes[:, 6], axis=1)
    within = (on_a[:, :3] >= on_b[:, :3, :1] - tolerance[:, :3, None]).all(axis=(1, 2))
    return ~apart.any(axis=1) & ~(in_plane & within), in_plane


def _crossings(corners, first, step, rays):
    """Where the vertical rays at first + (i, j) * step cross the triangles: ray i * rays + j,
    height, and the change of winding number going up (-1 where the normal points up)."""
    flat = corners[:, :, :2]
    lowest = np.ceil((flat.min(axis=1) - first) / step).clip(0, rays).astype(np.intp)
    highest = np.floor((flat.max(axis=1) - first) / step).clip(-1, rays - 1).astype(np.intp)
    span = np.maximum(highest - lowest + 1, 0)
    count = span[:, 0] * span[:, 1]
    triangle = np.repeat(np.arange(len(corners)), count)
    local = np.arange(len(triangle)) - np.repeat(np.cumsum(count) - count, count)
    i, j = np.divmod(local, np.maximum(span[triangle, 1], 1)) + lowest[triangle].T
    point = first + np.column_stack([i, j]) * step
    a, b, c = (flat[triangle, k] for k in range(3))
    cross = lambda u, v: u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]  # noqa: E731
    area = cross(b - a, c - a)
    weight_a, weight_b, weight_c = cross(c - b, point - b), cross(a - c, point - c), cross(b - a, point - a)
    weights = np.stack([weight_a, weight_b, weight_c]) * np.sign(area)
    hit = (area != 0) & (weights >= 0).all(axis=0)
    z = corners[triangle, :, 2]
    height = (weight_a * z[:, 0] + weight_b * z[:, 1] + weight_c * z[:, 2]) / np.where(area != 0, area, 1)
    return (i * rays + j)[hit], height[hit], -np.sign(area[hit])
