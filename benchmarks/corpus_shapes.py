"""Closed, outward-wound polygon meshes as numpy vertices and face tuples (no Blender needed).

The corpus (corpus_meshes.py) combines and damages these; each builder returns one part
`(vertices (n, 3), [face vertex tuples])`, centred near the origin, in metres.
"""
import math

import numpy as np
from scipy.spatial import ConvexHull


def signed_volume(verts, faces):
    """Volume by the divergence theorem: positive when the faces wind outward."""
    total = 0.0
    for f in faces:
        a = verts[f[0]]
        for b, c in zip(f[1:-1], f[2:]):
            total += np.dot(a, np.cross(verts[b], verts[c])) / 6.0
    return total


def outward(verts, faces):
    """The part with its faces reversed if they wind inward (one closed part)."""
    return (verts, faces) if signed_volume(verts, faces) >= 0 else (verts, [tuple(reversed(f)) for f in faces])


def box(size, centre=(0.0, 0.0, 0.0)):
    half = np.asarray(size, float) / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * half
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return outward(corners + np.asarray(centre, float), faces)


def circle(radius, segments, phase=0.0):
    t = phase + np.linspace(0, 2 * math.pi, segments, endpoint=False)
    return np.column_stack([radius * np.cos(t), radius * np.sin(t)])


def prism(outline, height, caps=(True, True)):
    """A simple polygon (n, 2) extruded along z over [-height/2, height/2]; the caps are
    the last faces (bottom, then top), left out where `caps` says so."""
    x, y = np.asarray(outline, float).T
    if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0:
        outline = outline[::-1]  # counter-clockwise, so that the faces below wind outward
    n = len(outline)
    verts = np.vstack([np.column_stack([outline, np.full(n, -height / 2)]),
                       np.column_stack([outline, np.full(n, height / 2)])])
    sides = [(i, (i + 1) % n, n + (i + 1) % n, n + i) for i in range(n)]
    bottom, top = tuple(reversed(range(n))), tuple(range(n, 2 * n))
    return verts, sides + [f for f, keep in zip((bottom, top), caps) if keep]


def cylinder(radius, height, segments=32, caps=(True, True)):
    return prism(circle(radius, segments), height, caps)


def annulus(outer, inner, height):
    """A prism with a hole: the outer and inner outlines (same point count, same winding)."""
    n = len(outer)
    z0, z1 = -height / 2, height / 2
    verts = np.vstack([np.column_stack([outer, np.full(n, z0)]), np.column_stack([outer, np.full(n, z1)]),
                       np.column_stack([inner, np.full(n, z0)]), np.column_stack([inner, np.full(n, z1)])])
    ob, ot, ib, it = 0, n, 2 * n, 3 * n
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [(ob + i, ob + j, ot + j, ot + i), (ib + j, ib + i, it + i, it + j),
                  (ot + i, ot + j, it + j, it + i), (ob + j, ob + i, ib + i, ib + j)]
    return outward(verts, faces)


def lathe(profile, segments=32):
    """A surface of revolution about z from (r, z) points that start and end on the axis."""
    rings = profile[1:-1]
    t = np.linspace(0, 2 * math.pi, segments, endpoint=False)
    verts = [[0.0, 0.0, profile[0][1]]]
    for r, z in rings:
        verts += [[r * math.cos(a), r * math.sin(a), z] for a in t]
    verts.append([0.0, 0.0, profile[-1][1]])
    last = len(verts) - 1
    faces = [(0, 1 + (j + 1) % segments, 1 + j) for j in range(segments)]
    for i in range(len(rings) - 1):
        a, b = 1 + i * segments, 1 + (i + 1) * segments
        faces += [(a + j, a + (j + 1) % segments, b + (j + 1) % segments, b + j) for j in range(segments)]
    top = 1 + (len(rings) - 1) * segments
    faces += [(top + j, top + (j + 1) % segments, last) for j in range(segments)]
    return outward(np.array(verts), faces)


def sphere(radius, segments=24):
    polar = np.linspace(0, math.pi, segments // 2 + 1)
    return lathe([(radius * math.sin(p), -radius * math.cos(p)) for p in polar], segments)


def torus(major, minor, segments=32, sides=16):
    u = np.linspace(0, 2 * math.pi, segments, endpoint=False)
    v = np.linspace(0, 2 * math.pi, sides, endpoint=False)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    ring = major + minor * np.cos(vv)
    verts = np.column_stack([(ring * np.cos(uu)).ravel(), (ring * np.sin(uu)).ravel(), (minor * np.sin(vv)).ravel()])
    faces = [(i * sides + j, ((i + 1) % segments) * sides + j, ((i + 1) % segments) * sides + (j + 1) % sides,
              i * sides + (j + 1) % sides) for i in range(segments) for j in range(sides)]
    return outward(verts, faces)


def hull(points):
    """The convex hull of points as outward triangles (scipy's facet planes give the side)."""
    h = ConvexHull(points)
    used = np.unique(h.simplices)
    index = {v: k for k, v in enumerate(used)}
    faces = []
    for simplex, plane in zip(h.simplices, h.equations):
        a, b, c = points[simplex]
        tri = tuple(index[v] for v in simplex)
        faces.append(tri if np.dot(np.cross(b - a, c - a), plane[:3]) > 0 else tri[::-1])
    return points[used], faces


def gear_outline(teeth, root, tip, samples_per_tooth=8):
    """A spur gear's outline: the radius steps between root and tip, half a pitch each."""
    n = teeth * samples_per_tooth
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)
    phase = (np.arange(n) % samples_per_tooth) / samples_per_tooth
    r = np.where((phase >= 0.25) & (phase < 0.75), tip, root)
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def transformed(part, rotation_z=0.0, offset=(0.0, 0.0, 0.0), rotation_x=0.0):
    verts, faces = part
    cz, sz, cx, sx = math.cos(rotation_z), math.sin(rotation_z), math.cos(rotation_x), math.sin(rotation_x)
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return verts @ (rz @ rx).T + np.asarray(offset, float), faces


def joined(parts):
    """One vertex and face list of several parts, each keeping its own vertices."""
    verts, faces, base = [], [], 0
    for v, f in parts:
        verts.append(np.asarray(v, float))
        faces += [tuple(i + base for i in face) for face in f]
        base += len(v)
    return np.vstack(verts), faces
