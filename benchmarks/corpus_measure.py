"""Independent measurements of a corpus mesh and of a hand posed on it (Blender's BVH trees).

Nothing here asks the planner. The solid is the union of the mesh's parts: vertices are
welded by position (an STL's loose triangles become one part again), connected faces make
a part, and a point is inside a part by ray parity (a majority vote of 15 rays spread evenly over the
sphere; a ray restarts 10 um past each hit, so a face doubled in place counts once). Normals
are never used, so flipped faces change nothing. On a part with holes or a fin (an open
sheet on a closed body) parity is an estimate: the share of rays that cross an odd number of
times is near the part's generalized winding number there, so the vote says inside where
the winding number is above one half. Three rays were too few: two that leave through the
same fin outvote the third.
"""
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree

import bpy



def _spread_directions(n):
    """n unit vectors in a Fibonacci spiral, turned off the axes (a ray along an axis grazes
    the faces of axis-aligned boxes)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = k * np.pi * (3.0 - np.sqrt(5.0)) + 0.3
    d = np.stack([np.sqrt(1.0 - z * z) * np.cos(phi), np.sqrt(1.0 - z * z) * np.sin(phi), z], axis=1)
    c, s = np.cos(0.41), np.sin(0.41)
    d = d @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T
    return [Vector(v).normalized() for v in d]


RAYS = _spread_directions(15)
# Offsets a point deeper than this must have all inside: the 6 axes and the 8 diagonals.
BALL = [Vector(d).normalized() for d in [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
        + [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]]


def evaluated_mesh(obj):
    """(world vertices (n, 3), [face vertex tuples]) of the object's evaluated mesh."""
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    co = np.empty(3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", co)
    faces = [tuple(p.vertices) for p in mesh.polygons]
    ev.to_mesh_clear()
    mw = np.array(obj.matrix_world)
    co = co.reshape(-1, 3)
    return co @ mw[:3, :3].T + mw[:3, 3], faces


def welded(verts, faces, digits=6):
    """Vertices merged where they coincide to a micrometre, faces re-indexed."""
    keys, index = {}, []
    for v in np.round(verts, digits):
        index.append(keys.setdefault(tuple(v), len(keys)))
    return np.array(list(keys)), [tuple(index[i] for i in f) for f in faces]


def parts(verts, faces):
    """[(welded vertices of the whole mesh, the part's faces)] per connected part, most faces first."""
    verts, faces = welded(verts, faces)
    parent = list(range(len(verts)))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i
    for f in faces:
        for i in f[1:]:
            parent[root(i)] = root(f[0])
    groups = {}
    for f in faces:
        groups.setdefault(root(f[0]), []).append(f)
    return sorted(([verts, fs] for fs in groups.values()), key=lambda p: -len(p[1]))


def edge_face_counts(faces):
    """{(a, b): how many faces use the edge} (vertex pairs sorted)."""
    counts = {}
    for f in faces:
        for a, b in zip(f, f[1:] + f[:1]):
            key = (min(a, b), max(a, b))
            counts[key] = counts.get(key, 0) + 1
    return counts


def boundary_edges(faces):
    return sum(1 for n in edge_face_counts(faces).values() if n == 1)


class Solid:
    """Inside tests on the union of a mesh's parts, and distances to its faces."""

    def __init__(self, verts, faces):
        self.parts = []
        for pv, pf in parts(verts, faces):
            used = pv[sorted({i for f in pf for i in f})]
            self.parts.append((BVHTree.FromPolygons(pv.tolist(), pf), used.min(axis=0), used.max(axis=0)))
        self.surface = BVHTree.FromPolygons(np.asarray(verts).tolist(), faces)

    def inside_part(self, k, point):
        bvh, lo, hi = self.parts[k]
        if np.any(point < lo) or np.any(point > hi):
            return False
        votes = 0
        for direction in RAYS:
            hits, origin = 0, Vector(point)
            for _ in range(256):
                loc = bvh.ray_cast(origin, direction)[0]
                if loc is None:
                    break
                hits += 1
                origin = loc + direction * 1e-5
            votes += hits % 2
        return 2 * votes > len(RAYS)

    def inside(self, point):
        point = np.asarray(point, float)
        return any(self.inside_part(k, point) for k in range(len(self.parts)))

    def distance(self, point):
        """Distance to the nearest face (of any part, buried ones too)."""
        return self.surface.find_nearest(Vector(point))[3]

    def deeper_than(self, point, depth):
        """Is the point inside, farther than `depth` from the solid's boundary?

        The nearest face is the depth when it lies on the boundary; a face buried in another
        part is nearer than the boundary, so then the point must also have every offset by
        `depth` along BALL inside.
        """
        if not self.inside(point):
            return False
        loc, _, _, dist = self.surface.find_nearest(Vector(point))
        if dist > depth:
            return True
        if not self.buried(np.array(loc)):
            return False
        p = Vector(point)
        return all(self.inside(p + d * depth) for d in BALL)

    def buried(self, surface_point):
        """Is a point of some part's surface inside another part?"""
        return any(self.inside_part(k, surface_point) for k, (bvh, _, _) in enumerate(self.parts)
                   if bvh.find_nearest(Vector(surface_point))[3] > 1e-6)


def skins(hand):
    """{bone name: world skin vertices (n, 3)} of the evaluated hand."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    out = {}
    for o in hand.children:
        bone = o.handshape.skin_of if hasattr(o, "handshape") else ""
        if bone:
            ev = o.evaluated_get(depsgraph)
            mw = np.array(ev.matrix_world)
            co = np.array([v.co for v in ev.data.vertices])
            out[bone] = co @ mw[:3, :3].T + mw[:3, 3]
    return out


def capsule_gap(solid, head, tail, radius, samples=33):
    """Skin-to-mesh distance of a capsule: along its axis, the nearest face minus the radius."""
    head, tail = np.asarray(head, float), np.asarray(tail, float)
    return min(solid.distance(head + t * (tail - head)) for t in np.linspace(0.0, 1.0, samples)) - radius


def posed_check(hand, solid, contact_bones, depth=1e-3):
    """{'contact_gaps': {bone: m}, 'deep': skin samples deeper than `depth`} of the evaluated pose.

    A contact bone's gap is the smaller of its skin mesh's nearest vertex (the mesh is
    inscribed in the capsule, so it reads a little far) and its capsule's axis distance.
    """
    from handshape_addon import api
    bpy.context.view_layer.update()
    skin = skins(hand)
    segments = api.segments(hand)
    gaps = {bone: min(min(solid.distance(v) for v in skin[bone]), capsule_gap(solid, *segments[bone]))
            for bone in contact_bones}
    deep = [(bone, tuple(v)) for bone, verts in skin.items() for v in verts if solid.deeper_than(v, depth)]
    return {"contact_gaps": gaps, "deep": deep}


def phalanges(digit):
    """The digit's segments that count as touching: not the fingers' metacarpals (the palm)."""
    from handshape_addon.solver import SEGMENTS
    return [s for s in SEGMENTS if s.startswith(digit + "_") and (digit == "thumb" or not s.endswith("metacarpal"))]


# The joints a wrap closes, per digit; a digit "can reach" if some setting of them touches.
CLOSING = {"thumb": ("thumb_tm", "thumb_mcp", "thumb_ip"),
           **{f: (f"{f}_mcp", f"{f}_pip", f"{f}_dip") for f in ("index", "middle", "ring", "little")}}


def _along(heads, tails, radii, n=9):
    """Points along each capsule axis (..., k * n, 3) and their radii (k * n,)."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    points = heads[..., :, None, :] + t * (tails - heads)[..., :, None, :]
    return points.reshape(*heads.shape[:-2], -1, 3), np.repeat(radii, n)


def reachable_digits(model, wrist, angles, solid, reach=1e-3, overlap=1e-3, steps=7):
    """Digits whose skin comes within `reach` of the mesh somewhere in the sweep of the joints
    a wrap closes (a `steps`^3 grid over their limits), the rest of the hand as posed and the
    wrist at `wrist` (world from H), leaving out settings where the digit's skin overlaps
    another digit's by more than `overlap` (the others block it there). Measured with the
    solver's kinematics and a BVH of the mesh."""
    from handshape_addon.solver import DOF_INDEX, SEGMENTS, capsules
    heads, tails, radii = capsules(model, np.asarray(angles, float))
    out = set()
    for digit, dofs in CLOSING.items():
        own = [SEGMENTS.index(s) for s in phalanges(digit)]
        others = [SEGMENTS.index(s) for d in CLOSING if d != digit for s in phalanges(d)]
        other_points, other_radii = _along(heads[others], tails[others], radii[others])
        grid = np.meshgrid(*[np.linspace(*model.limits[DOF_INDEX[d]], steps) for d in dofs], indexing="ij")
        q = np.tile(np.asarray(angles, float), (steps ** len(dofs), 1))
        for dof, values in zip(dofs, grid):
            q[:, DOF_INDEX[dof]] = values.ravel()
        h, t, _ = capsules(model, q)
        points, own_radii = _along(h[:, own], t[:, own], radii[own])
        gaps = np.linalg.norm(points[:, :, None, :] - other_points[None, None], axis=-1)
        free = ((own_radii[:, None] + other_radii[None, :]) - gaps).max(axis=(1, 2)) <= overlap
        world = points[free] @ wrist[:3, :3].T + wrist[:3, 3]
        if any(solid.distance(p) - r <= reach for row in world for p, r in zip(row, own_radii)):
            out.add(digit)
    return out
