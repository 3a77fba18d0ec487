"""Small vectorised geometry used by the planner: rotations and segment distances."""
import numpy as np


def normalize(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def rotation_between(a, b):
    """Rotations (..., 3, 3) taking unit vectors a to unit vectors b (Rodrigues, antiparallel safe)."""
    a, b = normalize(np.asarray(a, float)), normalize(np.asarray(b, float))
    v = np.cross(a, b)
    c = np.einsum("...i,...i", a, b)
    # For a and b opposite, turn by pi about any axis perpendicular to a.
    helper = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    perp = normalize(np.cross(a, helper))
    k = np.where((c < -1 + 1e-9)[..., None], perp, v)
    s2 = np.einsum("...i,...i", k, k)
    kx = skew(k)
    factor = np.where(c < -1 + 1e-9, 2.0 / np.maximum(s2, 1e-12), 1.0 / (1.0 + np.maximum(c, -1 + 1e-9)))
    eye = np.broadcast_to(np.eye(3), kx.shape)
    opposite = (c < -1 + 1e-9)[..., None, None]
    return np.where(opposite, eye + factor[..., None, None] * (kx @ kx), eye + kx + factor[..., None, None] * (kx @ kx))


def axis_angle(axis, angle):
    axis = normalize(np.asarray(axis, float))
    kx = skew(axis)
    angle = np.asarray(angle, float)[..., None, None]
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * (kx @ kx)


def skew(k):
    z = np.zeros(k.shape[:-1])
    return np.stack([np.stack([z, -k[..., 2], k[..., 1]], -1),
                     np.stack([k[..., 2], z, -k[..., 0]], -1),
                     np.stack([-k[..., 1], k[..., 0], z], -1)], -2)


def segment_distance(p1, q1, p2, q2):
    """Distance between segments p1-q1 and p2-q2 (arrays (..., 3)), after Ericson (2005) 5.1.9."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...i,...i", d1, d1)
    e = np.einsum("...i,...i", d2, d2)
    f = np.einsum("...i,...i", d2, r)
    c = np.einsum("...i,...i", d1, r)
    b = np.einsum("...i,...i", d1, d2)
    denom = a * e - b * b
    s = np.where(denom > 1e-18, np.clip((b * f - c * e) / np.where(denom > 1e-18, denom, 1.0), 0, 1), 0.0)
    t = (b * s + f) / np.maximum(e, 1e-18)
    s = np.where(t < 0, np.clip(-c / np.maximum(a, 1e-18), 0, 1), np.where(t > 1, np.clip((b - c) / np.maximum(a, 1e-18), 0, 1), s))
    t = np.clip(t, 0, 1)
    return np.linalg.norm(p1 + d1 * s[..., None] - (p2 + d2 * t[..., None]), axis=-1)


def distance_to_box(points, bounds):
    """Distance (...,) of points (..., 3) to the axis-aligned box bounds = (lowest, highest
    corner); 0 inside it."""
    lo, hi = (np.asarray(b, float) for b in bounds)
    return np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=-1)


def transform_points(matrix, points):
    """Apply (..., 4, 4) transforms to points (..., 3)."""
    return np.einsum("...ij,...j->...i", matrix[..., :3, :3], points) + matrix[..., :3, 3]


def transform_groups(matrices, points):
    """Apply each (N, 4, 4) transform to its own group of points (N, ..., 3): one small matrix
    product per group, where a broadcasting einsum walks every point in Python-free but slow loops."""
    flat = points.reshape(len(points), -1, 3)
    moved = flat @ matrices[:, :3, :3].transpose(0, 2, 1) + matrices[:, None, :3, 3]
    return moved.reshape(points.shape)


def axis_points(heads, tails, t):
    """Points along capsule axes: (..., 3) heads and tails at fractions t (T,) -> (..., T, 3)."""
    return heads[..., None, :] + (tails - heads)[..., None, :] * t[:, None]


def closest_on_triangles(points, corners):
    """Closest points of points (N, 3) on triangles (N, 3, 3) and the feature each lies on:
    0 the face, 1-3 the edges AB, BC, CA, 4-6 the corners A, B, C.

    Ericson's region test (Real-Time Collision Detection 5.1.5), its regions assigned in
    reverse so that, as with his early returns, the first matching test wins.
    """
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    ab, ac = b - a, c - a

    def dots(q):
        return np.einsum("ij,ij->i", ab, points - q), np.einsum("ij,ij->i", ac, points - q)
    (d1, d2), (d3, d4), (d5, d6) = dots(a), dots(b), dots(c)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        total = va + vb + vc
        v, w = vb / total, vc / total
        along_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        regions = (
            ((va <= 0) & (d4 >= d3) & (d5 >= d6), 1 - along_bc, along_bc, 2),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), 0.0, d2 / (d2 - d6), 3),
            ((d6 >= 0) & (d5 <= d6), 0.0, 1.0, 6),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), d1 / (d1 - d3), 0.0, 1),
            ((d3 >= 0) & (d4 <= d3), 1.0, 0.0, 5),
            ((d1 <= 0) & (d2 <= 0), 0.0, 0.0, 4),
        )
        feature = np.zeros(len(points), np.int64)
        for region, region_v, region_w, region_feature in regions:
            v = np.where(region, region_v, v)
            w = np.where(region, region_w, w)
            feature[region] = region_feature
    return a + v[:, None] * ab + w[:, None] * ac, feature
