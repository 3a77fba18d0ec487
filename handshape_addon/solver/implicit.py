"""Smooth implicit surfaces meshed on a grid: capsule distances, polynomial smooth-min, and
naive surface nets (one vertex per cell the surface crosses, one quad per crossing grid edge)
with the vertices then projected onto the exact zero level of the field."""
from __future__ import annotations

import numpy as np


def capsule_distance(points, head, tail, radius):
    """Signed distance (n,) from `points` (n, 3) to the capsule of radius `radius` on head-tail."""
    axis = tail - head
    q = points - head
    t = np.clip(q @ (axis / (axis @ axis)), 0.0, 1.0)
    q -= t[:, None] * axis
    return np.sqrt(np.einsum("ij,ij->i", q, q)) - radius


def triangle_distance(points, a, b, c, radius):
    """Signed distance (n,) from `points` to the slab of half-thickness `radius` round triangle abc."""
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    height = (points - a) @ n
    foot = points - height[:, None] * n
    inside = np.ones(len(points), dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.cross(v - u, foot - u) @ n >= 0
    edges = np.min([capsule_distance(points, u, v, 0.0) for u, v in ((a, b), (b, c), (c, a))], axis=0)
    return np.where(inside, np.abs(height), edges) - radius


class Grid:
    """Distances to capsules and slabs on a regular grid, each only within `reach` of its shape (the
    rest of the grid is further than `reach` from it, which a caller that only needs the field's sign
    there, like `surface_nets`, may treat as far)."""

    def __init__(self, lo, hi, cell):
        self.origin, self.cell = np.asarray(lo, dtype=float), float(cell)
        self.shape = tuple(int(n) for n in np.ceil((np.asarray(hi) - self.origin) / cell).astype(int) + 1)

    def _box(self, corners, margin):
        lo = np.floor((corners.min(axis=0) - margin - self.origin) / self.cell).astype(int)
        hi = np.ceil((corners.max(axis=0) + margin - self.origin) / self.cell).astype(int) + 1
        lo, hi = np.maximum(lo, 0), np.minimum(hi, self.shape)
        axes = [self.origin[a] + self.cell * np.arange(lo[a], hi[a]) for a in range(3)]
        box = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        return tuple(slice(a, b) for a, b in zip(lo, hi)), box.reshape(-1, 3), box.shape[:3]

    def capsule(self, head, tail, radius, reach):
        index, points, shape = self._box(np.array([head, tail]), radius + reach)
        return index, capsule_distance(points, head, tail, radius).reshape(shape)

    def triangle(self, a, b, c, radius, reach):
        index, points, shape = self._box(np.array([a, b, c]), radius + reach)
        return index, triangle_distance(points, a, b, c, radius).reshape(shape)


def trilinear(values, origin, cell, points):
    """(value (n,), gradient (n, 3)) of the trilinear interpolant of grid `values` at `points`."""
    u = (points - origin) / cell
    i = np.clip(np.floor(u).astype(int), 0, np.array(values.shape) - 2)
    f = u - i
    value = np.zeros(len(points))
    grad = np.zeros((len(points), 3))
    for corner in np.ndindex(2, 2, 2):
        c = np.array(corner)
        v = values[tuple((i + c).T)]
        factors = np.where(c, f, 1.0 - f)
        value += v * factors.prod(axis=1)
        for a in range(3):
            others = np.prod(np.delete(factors, a, axis=1), axis=1)
            grad[:, a] += v * others * (1.0 if c[a] else -1.0) / cell
    return value, grad


def smooth_min(a, b, k):
    """Polynomial smooth minimum: min(a, b) where they differ by more than `k`, below it (so the
    surface only ever grows, by at most k / 4) where they are close: a fillet of size ~k."""
    if k <= 0:
        return np.minimum(a, b)
    h = np.clip(k - np.abs(a - b), 0.0, None) / k
    return np.minimum(a, b) - h * h * k / 4.0


def _crossings(values, axis):
    """(indices (k, 3), inside at the low end (k,), crossing fraction (k,)) of the grid edges
    along `axis` whose ends differ in sign."""
    n = values.shape[axis]
    lo = values[tuple(slice(0, n - 1) if a == axis else slice(None) for a in range(3))]
    hi = values[tuple(slice(1, n) if a == axis else slice(None) for a in range(3))]
    ijk = np.argwhere((lo < 0) != (hi < 0))
    v0, v1 = lo[tuple(ijk.T)], hi[tuple(ijk.T)]
    return ijk, v0 < 0, v0 / (v0 - v1)


def surface_nets(values, origin, cell):
    """Vertices (n, 3) and quads (m, 4), outward facing, of the zero level of `values` sampled on a
    grid (nx, ny, nz) at `origin` + `cell` * index. Negative is inside; the border must be outside."""
    cells = tuple(n - 1 for n in values.shape)
    size = int(np.prod(cells))
    total, count = np.zeros((3, size)), np.zeros(size)
    edges = []
    for axis in range(3):
        ijk, inside_low, frac = _crossings(values, axis)
        point = ijk.astype(float)
        point[:, axis] += frac
        edges.append((ijk, inside_low))
        others = [a for a in range(3) if a != axis]
        for da, db in np.ndindex(2, 2):
            c = ijk.copy()
            c[:, others[0]] -= da
            c[:, others[1]] -= db
            ok = np.all((c >= 0) & (c < cells), axis=1)
            flat = np.ravel_multi_index(tuple(c[ok].T), cells)
            count += np.bincount(flat, minlength=size)
            for a in range(3):
                total[a] += np.bincount(flat, weights=point[ok, a], minlength=size)
    active = count > 0
    index = np.full(size, -1, dtype=np.int64)
    index[active] = np.arange(int(active.sum()))
    verts = origin + cell * (total[:, active] / count[active]).T
    # The four cells around an edge along `axis`, in the order that faces +axis.
    around = {0: ((0, -1, -1), (0, 0, -1), (0, 0, 0), (0, -1, 0)),
              1: ((-1, 0, -1), (-1, 0, 0), (0, 0, 0), (0, 0, -1)),
              2: ((-1, -1, 0), (0, -1, 0), (0, 0, 0), (-1, 0, 0))}
    quads = []
    for axis, (ijk, inside_low) in enumerate(edges):
        corner = np.stack([index[np.ravel_multi_index(tuple((ijk + np.array(o)).T), cells)]
                           for o in around[axis]], axis=1)
        corner[~inside_low] = corner[~inside_low][:, ::-1]
        quads.append(corner)
    return verts, np.concatenate(quads)


def project(points, values, origin, cell, iterations=2):
    """Points moved onto the zero level of the grid's trilinear interpolant by Newton steps
    (within a few hundredths of a cell of the field's own zero level where it is smooth)."""
    p = np.array(points, dtype=float)
    for _ in range(iterations):
        value, grad = trilinear(values, origin, cell, p)
        p -= (value / np.maximum(np.einsum("ij,ij->i", grad, grad), 1e-12))[:, None] * grad
    return p
