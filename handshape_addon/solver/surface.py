"""One surface interface for every target: analytic primitives and triangle meshes.

A surface answers, for points in world coordinates (arrays (..., 3), metres):
    sdf(points)      signed distance, negative inside
    closest(points)  (closest surface points, outward unit normals at them)
and knows
    centre_of_mass   (3,) volume centroid
    torque_scale     largest vertex (or surface point) distance from the centre of mass
    extents          (3,) full size along its principal axes, sorted descending
    sample(n, rng)   (points, outward normals) spread over the surface by area
`exit_point` marches through the object along a direction with the sdf: any surface works.
"""
from __future__ import annotations

import numpy as np

_EPS = 1e-12


def _normalize(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, _EPS)


class Surface:
    centre_of_mass: np.ndarray
    torque_scale: float
    extents: np.ndarray

    def sdf(self, points):
        raise NotImplementedError

    def closest(self, points):
        raise NotImplementedError

    def sample(self, n, rng):
        raise NotImplementedError

    def inside(self, points):
        return self.sdf(points) < 0.0

    def least_sdf(self, points, floor):
        """The smallest sdf of each group of points (..., K, 3), exact where it is >= `floor`;
        below, any value below `floor` (a surface whose sign is costly may skip it there)."""
        return self.sdf(points).min(axis=-1)

    def exit_point(self, starts, directions, steps=64, bisections=12):
        """Where rays from surface points `starts` going inward along `directions` leave the object.

        Marches with steps of at least 1/steps of the object's size (|sdf| where larger:
        it cannot cross the surface), then bisects the last step that came out. Rays that
        do not enter the object, or do not leave it within twice its size, give NaN.
        """
        starts = np.asarray(starts, float)
        d = _normalize(np.asarray(directions, float))
        h = 2.0 * self.torque_scale / steps
        size = 2.0 * self.torque_scale + 2 * h
        t = np.full(starts.shape[:-1], 1e-4)
        entered = self.sdf(starts + d * t[..., None]) < 0
        lo, hi = t.copy(), np.full(t.shape, np.nan)
        for _ in range(2 * steps):
            open_ = np.isnan(hi) & entered & (t <= size)
            if not open_.any():
                break
            s = self.sdf(starts + d * t[..., None])
            out = open_ & (s >= 0)
            hi[out] = t[out]
            inside = open_ & ~out
            lo[inside] = t[inside]
            t = np.where(inside, t + np.maximum(-s, h), t)
        ok = ~np.isnan(hi)
        lo_, hi_ = np.where(ok, lo, 0.0), np.where(ok, hi, 0.0)
        for _ in range(bisections):
            mid = (lo_ + hi_) / 2
            s = self.sdf(starts + d * mid[..., None])
            lo_, hi_ = np.where(s < 0, mid, lo_), np.where(s < 0, hi_, mid)
        out = starts + d * ((lo_ + hi_) / 2)[..., None]
        out[~ok] = np.nan
        return out


class _Placed(Surface):
    """A primitive in a local frame: world = rotation @ local + centre."""

    def __init__(self, centre, rotation):
        self.centre = np.asarray(centre, float).reshape(3)
        self.rotation = np.asarray(rotation, float).reshape(3, 3)
        self.centre_of_mass = self.centre.copy()
        self._identity = bool(np.array_equal(self.rotation, np.eye(3)))

    def _to_local(self, points):
        p = np.asarray(points, float) - self.centre
        return p if self._identity else p @ self.rotation

    def _local_components(self, points):
        """Local x, y, z of points (..., 3), each a contiguous (...) array."""
        p = np.asarray(points, float)
        if self._identity:
            return p[..., 0] - self.centre[0], p[..., 1] - self.centre[1], p[..., 2] - self.centre[2]
        d0, d1, d2 = p[..., 0] - self.centre[0], p[..., 1] - self.centre[1], p[..., 2] - self.centre[2]
        # Element-wise, not a BLAS product: the same rounding for every point, whatever the batch.
        r = self.rotation
        return tuple(d0 * r[0, k] + d1 * r[1, k] + d2 * r[2, k] for k in range(3))

    def _to_world(self, local, normals):
        return local @ self.rotation.T + self.centre, normals @ self.rotation.T

    def sdf(self, points):
        # Component-wise: reductions over a trailing axis of 3 are slow in numpy.
        return self._sdf_components(*self._local_components(points))

    def closest(self, points):
        q, n = self._local_closest(self._to_local(points))
        return self._to_world(q, n)

    def sample(self, n, rng):
        q, nn = self._local_sample(n, rng)
        return self._to_world(q, nn)

    def exit_point(self, starts, directions, **_):
        p = self._to_local(starts)
        d = _normalize(np.asarray(directions, float)) @ self.rotation
        t = self._local_exit(p, d)
        t = np.where(t > 1e-9, t, np.nan)
        return (p + d * t[..., None]) @ self.rotation.T + self.centre


class Box(_Placed):
    kind = "BOX"

    def __init__(self, centre, rotation, size):
        super().__init__(centre, rotation)
        self.size = np.asarray(size, float).reshape(3)
        self.half = self.size / 2.0
        self.torque_scale = float(np.linalg.norm(self.half))
        self.extents = np.sort(self.size)[::-1]
        self.volume = float(np.prod(self.size))

    def _local_sdf(self, p):
        return self._sdf_components(p[..., 0], p[..., 1], p[..., 2])

    def _sdf_components(self, x, y, z):
        qx, qy, qz = np.abs(x) - self.half[0], np.abs(y) - self.half[1], np.abs(z) - self.half[2]
        mx, my, mz = np.maximum(qx, 0.0), np.maximum(qy, 0.0), np.maximum(qz, 0.0)
        outside = np.sqrt(mx * mx + my * my + mz * mz)
        return outside + np.minimum(np.maximum(np.maximum(qx, qy), qz), 0.0)

    def _local_closest(self, p):
        q = np.abs(p) - self.half
        # Points within rounding of a face count as on it: their normal is the face's.
        is_out = q.max(axis=-1) > 1e-12
        clamped = np.clip(p, -self.half, self.half)
        out_n = _normalize(p - clamped)
        # Inside: push to the nearest face.
        axis = np.argmax(q, axis=-1)
        sign = np.where(np.take_along_axis(p, axis[..., None], -1)[..., 0] >= 0, 1.0, -1.0)
        in_q = p.copy()
        np.put_along_axis(in_q, axis[..., None], (sign * self.half[axis])[..., None], -1)
        in_n = np.zeros_like(p)
        np.put_along_axis(in_n, axis[..., None], sign[..., None], -1)
        return np.where(is_out[..., None], clamped, in_q), np.where(is_out[..., None], out_n, in_n)

    def _local_exit(self, p, d):
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = np.where(d >= 0, self.half, -self.half)
            ti = np.where(np.abs(d) > _EPS, (bound - p) / d, np.inf)
        return ti.min(axis=-1)

    def _local_sample(self, n, rng):
        sx, sy, sz = self.size
        areas = np.array([sy * sz, sy * sz, sx * sz, sx * sz, sx * sy, sx * sy])
        face = rng.choice(6, size=n, p=areas / areas.sum())
        u = rng.uniform(-1, 1, size=(n, 3)) * self.half
        axis, sign = face // 2, np.where(face % 2 == 0, 1.0, -1.0)
        u[np.arange(n), axis] = sign * self.half[axis]
        normals = np.zeros((n, 3))
        normals[np.arange(n), axis] = sign
        return u, normals


class Cylinder(_Placed):
    """Axis along local z."""

    kind = "CYLINDER"

    def __init__(self, centre, rotation, radius, height):
        super().__init__(centre, rotation)
        self.radius, self.height = float(radius), float(height)
        self.torque_scale = float(np.hypot(self.radius, self.height / 2))
        self.extents = np.sort([2 * self.radius, 2 * self.radius, self.height])[::-1]
        self.volume = float(np.pi * self.radius ** 2 * self.height)

    def _local_sdf(self, p):
        return self._sdf_components(p[..., 0], p[..., 1], p[..., 2])

    def _sdf_components(self, x, y, z):
        a, b = np.hypot(x, y) - self.radius, np.abs(z) - self.height / 2
        ma, mb = np.maximum(a, 0.0), np.maximum(b, 0.0)
        return np.minimum(np.maximum(a, b), 0.0) + np.sqrt(ma * ma + mb * mb)

    def _local_closest(self, p):
        r, hh = self.radius, self.height / 2
        rho = np.hypot(p[..., 0], p[..., 1])
        radial = np.stack([p[..., 0], p[..., 1], np.zeros_like(rho)], axis=-1)
        radial = np.where((rho > _EPS)[..., None], radial / np.maximum(rho, _EPS)[..., None], [1.0, 0.0, 0.0])
        zsign = np.where(p[..., 2] >= 0, 1.0, -1.0)
        dr, dz = rho - r, np.abs(p[..., 2]) - hh
        axial = np.zeros_like(p)
        axial[..., 2] = zsign
        outside = (dr > 0) | (dz > 0)
        # Outside: clamp to the solid.
        clamped = radial * np.minimum(rho, r)[..., None]
        clamped[..., 2] = np.clip(p[..., 2], -hh, hh)
        out_n = _normalize(p - clamped)
        # Inside (or on): nearest of the side and the caps.
        side = dr >= dz
        in_q = np.where(side[..., None], radial * r + axial * 0, p.copy())
        in_q[..., 2] = np.where(side, p[..., 2], zsign * hh)
        in_n = np.where(side[..., None], radial, axial)
        on = ~outside
        out_n = np.where((np.linalg.norm(p - clamped, axis=-1) < 1e-12)[..., None], in_n, out_n)
        q = np.where(on[..., None], in_q, clamped)
        return q, np.where(on[..., None], in_n, out_n)

    def _local_exit(self, p, d):
        a = d[..., 0] ** 2 + d[..., 1] ** 2
        b = p[..., 0] * d[..., 0] + p[..., 1] * d[..., 1]
        c = p[..., 0] ** 2 + p[..., 1] ** 2 - self.radius ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            t_side = np.where(a > _EPS, (-b + np.sqrt(np.maximum(b * b - a * c, 0.0))) / a, np.inf)
            bound = np.where(d[..., 2] >= 0, self.height / 2, -self.height / 2)
            t_cap = np.where(np.abs(d[..., 2]) > _EPS, (bound - p[..., 2]) / d[..., 2], np.inf)
        return np.minimum(t_side, t_cap)

    def _local_sample(self, n, rng):
        r, h = self.radius, self.height
        side_area, cap_area = 2 * np.pi * r * h, np.pi * r ** 2
        part = rng.choice(3, size=n, p=np.array([side_area, cap_area, cap_area]) / (side_area + 2 * cap_area))
        theta = rng.uniform(0, 2 * np.pi, n)
        rr = r * np.sqrt(rng.uniform(0, 1, n))
        pts = np.empty((n, 3))
        nrm = np.zeros((n, 3))
        s = part == 0
        pts[s] = np.column_stack([r * np.cos(theta[s]), r * np.sin(theta[s]), rng.uniform(-h / 2, h / 2, s.sum())])
        nrm[s] = np.column_stack([np.cos(theta[s]), np.sin(theta[s]), np.zeros(s.sum())])
        for k, zs in ((1, 1.0), (2, -1.0)):
            c = part == k
            pts[c] = np.column_stack([rr[c] * np.cos(theta[c]), rr[c] * np.sin(theta[c]), np.full(c.sum(), zs * h / 2)])
            nrm[c, 2] = zs
        return pts, nrm


class Sphere(_Placed):
    kind = "SPHERE"

    def __init__(self, centre, radius, rotation=np.eye(3)):
        super().__init__(centre, rotation)
        self.radius = float(radius)
        self.torque_scale = self.radius
        self.extents = np.full(3, 2 * self.radius)
        self.volume = float(4 / 3 * np.pi * self.radius ** 3)

    def _local_sdf(self, p):
        return self._sdf_components(p[..., 0], p[..., 1], p[..., 2])

    def _sdf_components(self, x, y, z):
        return np.sqrt(x * x + y * y + z * z) - self.radius

    def _local_closest(self, p):
        n = np.asarray(p, float).copy()
        tiny = np.linalg.norm(n, axis=-1) < _EPS
        n[tiny] = [0.0, 0.0, 1.0]
        n = _normalize(n)
        return n * self.radius, n

    def _local_exit(self, p, d):
        b = np.einsum("...i,...i", p, d)
        c = np.einsum("...i,...i", p, p) - self.radius ** 2
        return -b + np.sqrt(np.maximum(b * b - c, 0.0))

    def _local_sample(self, n, rng):
        v = _normalize(rng.normal(size=(n, 3)))
        return v * self.radius, v
