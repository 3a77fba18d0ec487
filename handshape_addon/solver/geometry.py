"""Mesh geometry the rig displays, built bpy-free."""
import numpy as np


def capsule_mesh(length, radius, around=16, cap_rings=4):
    """Vertices and quad/triangle faces of a capsule along +y from 0 to `length`.

    The capsule is the skin of one segment: every point within `radius` of the segment.
    """
    rings = []  # (y, ring radius)
    for k in range(cap_rings, 0, -1):  # proximal cap, from the pole toward the equator
        a = np.pi / 2 * k / cap_rings
        rings.append((-radius * np.sin(a), radius * np.cos(a)))
    rings.append((0.0, radius))
    rings.append((length, radius))
    for k in range(1, cap_rings + 1):
        a = np.pi / 2 * k / cap_rings
        rings.append((length + radius * np.sin(a), radius * np.cos(a)))
    t = np.linspace(0.0, 2 * np.pi, around, endpoint=False)
    verts = []
    for y, r in rings[1:-1]:
        verts.extend(np.column_stack([r * np.cos(t), np.full(around, y), r * np.sin(t)]))
    south, north = len(verts), len(verts) + 1
    verts.append((0.0, -radius, 0.0))
    verts.append((0.0, length + radius, 0.0))
    faces = []
    n_rings = len(rings) - 2
    for ring in range(n_rings - 1):
        a, b = ring * around, (ring + 1) * around
        for j in range(around):
            j2 = (j + 1) % around
            faces.append((a + j, b + j, b + j2, a + j2))
    last = (n_rings - 1) * around
    for j in range(around):
        j2 = (j + 1) % around
        faces.append((south, j, j2))
        faces.append((last + j2, last + j, north))
    return np.array(verts, dtype=float), faces
