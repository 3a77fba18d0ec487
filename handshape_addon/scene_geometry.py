"""Blender objects -> solver surfaces, in the hand's armature space.

Planning happens in the armature's own space, so the hand can stand anywhere, rotated or
uniformly scaled: the target is brought into that space (its modifiers evaluated, its
parents and transforms applied), and the wrist pose comes back as a pose of the root bone.
A primitive from Add Object whose mesh and transform still describe it exactly becomes an
analytic surface; anything else is a triangle mesh.
"""
from __future__ import annotations

import bpy
import numpy as np

from .solver.progress import run, scaled
from .solver.surface import Box, Cylinder, Sphere, Surface


class TargetError(ValueError):
    """A target the planner cannot use, with the message for the user."""


def _matrix(m):
    return np.array([[m[r][c] for c in range(4)] for r in range(4)])


def hand_space(hand, obj):
    """4x4 from the object's local space to the hand's armature space (similarity expected)."""
    return np.linalg.inv(_matrix(hand.matrix_world)) @ _matrix(obj.matrix_world)


def check_target(target):
    if target is None:
        raise TargetError("No target: add one with Add Object or pick a mesh and click Use Selected")
    if target.type != "MESH":
        kind = target.type.lower()
        raise TargetError(f"Target '{target.name}' is {'an' if kind[0] in 'aeiou' else 'a'} {kind}, not a mesh: "
                          "pick a mesh object")
    if target.library is not None or (target.data is not None and target.data.library is not None):
        raise TargetError(f"Target '{target.name}' is linked from a library: make it local first "
                          "(Object > Relations > Make Local)")
    if target.handshape.skin_of:
        raise TargetError(f"'{target.name}' is the skin of a hand, not a target: pick the mesh to grasp")


def _analytic(obj, m):
    """The analytic primitive for an Add Object primitive whose geometry is untouched, or None."""
    hs = obj.handshape
    if not hs.primitive or len(obj.modifiers) or obj.data.shape_keys is not None:
        return None
    dims = np.array(hs.primitive_size)
    corners = np.array([v[:] for v in obj.bound_box])
    # The tessellation lies within 0.2 % of the ideal shape; anything further off was
    # edited in Edit Mode, and then the mesh is the truth.
    if not np.allclose(corners.max(axis=0) - corners.min(axis=0), dims, rtol=2e-3, atol=1e-7) or \
            not np.allclose(corners.mean(axis=0), 0.0, atol=2e-3 * dims.max()):
        return None
    linear = m[:3, :3]
    scale = np.linalg.norm(linear, axis=0)
    rotation = linear / scale
    if abs(np.linalg.det(rotation) - 1) > 1e-6 or not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6):
        return None  # sheared or mirrored: only the mesh describes it
    size = dims * scale
    centre = m[:3, 3]
    if hs.primitive == "BOX":
        return Box(centre, rotation, size)
    # World matrices are single precision: scales agree to about 1e-7 when they are equal.
    if hs.primitive == "CYLINDER" and abs(size[0] - size[1]) < 1e-5 * size[0]:
        return Cylinder(centre, rotation, size[0] / 2, size[2])
    if hs.primitive == "SPHERE" and np.ptp(size) < 1e-5 * size[0]:
        return Sphere(centre, size[0] / 2, rotation)
    return None


def evaluated_triangles(obj, depsgraph, matrix):
    """(vertices (V, 3) in the space of `matrix`, triangles (F, 3)) of the evaluated mesh."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mesh.calc_loop_triangles()
        verts = np.empty(len(mesh.vertices) * 3)
        mesh.vertices.foreach_get("co", verts)
        tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
    finally:
        evaluated.to_mesh_clear()
    verts = verts.reshape(-1, 3)
    verts = verts @ matrix[:3, :3].T + matrix[:3, 3]
    return verts, tris.reshape(-1, 3)


def surface_for(hand, target, depsgraph=None, with_mesh=False, check_size=None):
    """The target as a solver surface in the hand's armature space; raises TargetError.

    With `with_mesh`, also the evaluated triangles (vertices, triangles) in that space.
    """
    return run(surface_steps(hand, target, depsgraph, with_mesh, check_size))


def used_vertices(triangles, n_vertices):
    """Mask of the vertices some triangle uses (linear time: no sort of the corners)."""
    mask = np.zeros(n_vertices, bool)
    mask[np.asarray(triangles).ravel()] = True
    return mask


def principal_extents(points):
    """The spans of `points` along their principal axes, largest first."""
    centred = points - points.mean(axis=0)
    _, axes = np.linalg.eigh(centred.T @ centred)
    return np.sort(np.ptp(centred @ axes, axis=0))[::-1]


def surface_steps(hand, target, depsgraph=None, with_mesh=False, check_size=None):
    """`surface_for` as a solve (solver/progress.py): a mesh's search structures are built a
    piece at a time, so Esc can stop even a huge one.

    `check_size(extents)`, given a mesh's principal extents (largest first) before those
    structures are built, can refuse a size the grasp cannot take at once, even on a
    million triangles."""
    check_target(target)
    m = hand_space(hand, target)
    depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
    analytic = _analytic(target, m)
    if analytic is not None and not with_mesh:
        return analytic
    verts, tris = evaluated_triangles(target, depsgraph, m)
    if analytic is not None:
        return analytic, (verts, tris)
    yield 0.1, "reading the mesh"
    if len(tris) == 0:
        raise TargetError(f"Target '{target.name}' has no faces: a grasp needs a closed surface, so fill it "
                          "(Edit Mode > Face > Fill) or pick another mesh")
    bad = int((~(np.abs(verts) < 1e30).all(axis=1)).sum())  # NaN, inf, or FLT_MAX (how RNA stores inf)
    if bad:
        raise TargetError(f"Target '{target.name}' has {bad} {'vertex' if bad == 1 else 'vertices'} with NaN or "
                          "infinite coordinates: fix or delete them in Edit Mode")
    if check_size is not None:
        check_size(principal_extents(verts[used_vertices(tris, len(verts))]))
        yield 0.2, "measuring the mesh"
    surface = yield from scaled(BVHSurface.steps(verts, tris), 0.2, 1.0)
    if surface.area <= 0:
        raise TargetError(f"Target '{target.name}' has only faces of zero area: pick another mesh")
    if abs(surface.volume) < 1e-6 * surface.torque_scale ** 3 or surface.extents[-1] < 1e-5:
        raise TargetError(f"Target '{target.name}' encloses no volume (flat or open): a grasp needs a closed "
                          "solid, so give it thickness (Solidify modifier) or pick another mesh")
    return (surface, (verts, tris)) if with_mesh else surface


def hand_scale_ok(hand):
    """(uniform, scale): the armature's world scale must be uniform for the skin to stay capsules."""
    s = np.linalg.norm(_matrix(hand.matrix_world)[:3, :3], axis=0)
    return bool(np.ptp(s) <= 1e-4 * s.max()), float(s.mean())




class BVHSurface(Surface):
    """A closed triangle mesh answered by Blender's BVH tree: exact closest points in C.

    Inside/outside comes from the angle-weighted pseudo-normal of the closest feature (the
    face, an edge or a vertex of the nearest triangle; Baerentzen and Aanaes 2005), exact for
    closed meshes. Mass properties come from numpy.
    """

    kind = "MESH"

    def __init__(self, vertices, triangles):
        run(self._build(vertices, triangles))

    @classmethod
    def steps(cls, vertices, triangles):
        """The build as a solve (solver/progress.py), so Esc can stop it even on millions of
        triangles: no piece of it takes much more than a second there. Returns the surface."""
        surface = cls.__new__(cls)
        yield from surface._build(vertices, triangles)
        return surface

    def _build(self, vertices, triangles):
        from mathutils.bvhtree import BVHTree
        stage = "building the mesh's search tree"
        v, f = np.asarray(vertices, float), np.asarray(triangles, np.int64)
        corners = v[f]
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        area2 = np.sqrt(np.einsum("ij,ij->i", cross, cross))
        keep = area2 > 1e-14 * max(float(np.ptp(v, axis=0).max()), 1e-9) ** 2
        if not keep.all():
            corners, cross, area2, f = corners[keep], cross[keep], area2[keep], f[keep]
        yield 0.1, stage
        origin = v.mean(axis=0)
        rel = corners - origin
        tetra = np.einsum("ij,ij->i", rel[:, 0], np.cross(rel[:, 1], rel[:, 2])) / 6.0
        self.volume = float(tetra.sum())
        if self.volume < 0:  # inside-out (a mirroring transform): flip so normals point out
            f, corners, rel, cross, tetra, self.volume = f[:, ::-1], corners[:, ::-1], rel[:, ::-1], -cross, -tetra, \
                -self.volume
        self.face_normals = cross / area2[:, None]
        self.face_areas = area2 / 2
        self.area = float(self.face_areas.sum())
        yield 0.2, stage
        edges = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        _, edge_id, uses = np.unique(edges[:, 0] * len(v) + edges[:, 1], return_inverse=True, return_counts=True)
        self.holes = int((uses == 1).sum())
        self.closed = self.holes == 0 and not (uses > 2).any()
        self._corners = corners
        yield 0.35, stage
        self._features = yield from self._pseudo_normals(f, corners, area2, edge_id.reshape(-1, 3), len(v))
        if self.closed and self.volume > 0:
            self.centre_of_mass = origin + (tetra[:, None] * rel.sum(axis=1)).sum(axis=0) / (4 * self.volume)
        else:
            self.centre_of_mass = (self.face_areas[:, None] * corners.sum(axis=1)).sum(axis=0) / (3 * self.area)
        del rel, tetra
        used = v[used_vertices(f, len(v))]
        self.bounds = (used.min(axis=0), used.max(axis=0))
        self.torque_scale = float(np.linalg.norm(used - self.centre_of_mass, axis=1).max())
        self.extents = principal_extents(used)
        # Lists for the tree, a slice at a time: one tolist() of a million rows takes seconds.
        lists = []
        for array in (v, f):
            rows = []
            for start in range(0, len(array), 100_000):
                rows += array[start:start + 100_000].tolist()
                yield 0.7 + 0.2 * (len(lists) + start / len(array)) / 2, stage
            lists.append(rows)
        self._tree = BVHTree.FromPolygons(*lists, all_triangles=True)

    def _pseudo_normals(self, f, corners, area2, edge_id, n_vertices):
        """(F, 7, 3): per triangle the normals of its face, its edges AB, BC, CA and its corners."""
        face = self.face_normals
        sums = np.column_stack([np.bincount(edge_id.ravel(), np.repeat(face[:, i], 3)) for i in range(3)])
        feats = np.empty((len(f), 7, 3))
        feats[:, 0] = face
        feats[:, 1:4] = sums[edge_id]
        del sums
        yield 0.45, "building the mesh's search tree"
        # The corner angles: from any corner, the two edges span twice the triangle's area.
        to_next, to_prev = corners[:, [1, 2, 0]] - corners, corners[:, [2, 0, 1]] - corners
        angle = np.arctan2(np.broadcast_to(area2[:, None], (len(f), 3)), np.einsum("fki,fki->fk", to_next, to_prev))
        del to_next, to_prev
        yield 0.5, "building the mesh's search tree"
        vsum = np.column_stack([np.bincount(f.ravel(), (angle * face[:, None, i]).ravel(), n_vertices)
                                for i in range(3)])
        feats[:, 4:] = vsum[f]
        del vsum
        yield 0.55, "building the mesh's search tree"
        for start in range(0, len(f), 200_000):
            part = feats[start:start + 200_000, 1:]
            part /= np.maximum(np.sqrt(np.einsum("fki,fki->fk", part, part))[..., None], 1e-300)
            yield 0.55 + 0.1 * start / len(f), "building the mesh's search tree"
        return feats

    def _nearest(self, points):
        p = np.asarray(points, float)
        find = self._tree.find_nearest
        # Plain lists in and out: per-point numpy indexing would cost more than the query.
        hits = [find(q) for q in p.reshape(-1, 3).tolist()]
        loc = np.array([h[0] for h in hits], float).reshape(p.shape)
        index = np.fromiter((h[2] for h in hits), np.int64, len(hits)).reshape(p.shape[:-1])
        return p, loc, index

    def _feature_normals(self, loc, index):
        """The pseudo-normal of the feature (face, edge, corner) each closest point lies on."""
        c = self._corners[index]
        e0, e1, w = c[..., 1, :] - c[..., 0, :], c[..., 2, :] - c[..., 0, :], loc - c[..., 0, :]
        d00, d01, d11 = (np.einsum("...i,...i", a, b) for a, b in ((e0, e0), (e0, e1), (e1, e1)))
        d20, d21 = np.einsum("...i,...i", w, e0), np.einsum("...i,...i", w, e1)
        den = np.maximum(d00 * d11 - d01 * d01, 1e-300)
        b1, b2 = (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den
        b0 = 1 - b1 - b2
        tol = 1e-6
        on = np.stack([b0 < tol, b1 < tol, b2 < tol], axis=-1)       # off corner A, B, C
        feature = np.zeros(index.shape, np.int64)                     # the face
        edge_of = {(False, False, True): 1, (True, False, False): 2, (False, True, False): 3}  # AB, BC, CA
        corner_of = {(False, True, True): 4, (True, False, True): 5, (True, True, False): 6}   # A, B, C
        for pattern, fid in list(edge_of.items()) + list(corner_of.items()):
            feature = np.where(np.all(on == np.array(pattern), axis=-1), fid, feature)
        return self._features[index, feature]

    def closest(self, points):
        _, loc, index = self._nearest(points)
        return loc, self.face_normals[index]

    def sdf(self, points):
        p, loc, index = self._nearest(points)
        v = p - loc
        dist = np.linalg.norm(v, axis=-1)
        along = np.einsum("...i,...i", v, self._feature_normals(loc, index))
        return np.where(along < 0, -dist, dist)

    def sample(self, n, rng):
        tri = rng.choice(len(self.face_areas), size=n, p=self.face_areas / self.area)
        r1, r2 = rng.random(n), rng.random(n)
        s = np.sqrt(r1)
        c = self._corners[tri]
        pts = (1 - s)[:, None] * c[:, 0] + (s * (1 - r2))[:, None] * c[:, 1] + (s * r2)[:, None] * c[:, 2]
        return pts, self.face_normals[tri]


class BVHOverlapQuery:
    """Collision queries for the wrap: skin gaps from the distance of each capsule's axis to
    the surface (Blender's BVH tree), and Blender's BVH overlap test between the posed
    capsule meshes and the target's tree (built once per wrap) to confirm every stop.
    """

    def __init__(self, surface, verts, tris, model):
        from mathutils.bvhtree import BVHTree

        from .solver.geometry import capsule_mesh
        from .solver.kinematics import SEGMENTS, segment_length, segment_radius
        from .solver.wrap import SurfaceQuery
        # The surface's own tree when it has one: the target's tree is built once per wrap.
        self.tree = getattr(surface, "_tree", None) or BVHTree.FromPolygons(
            np.asarray(verts, float).tolist(), np.asarray(tris).tolist(), all_triangles=True)
        self._distance = SurfaceQuery(surface)
        self._meshes = {}
        for s in SEGMENTS:
            v, f = capsule_mesh(segment_length(model, s), segment_radius(model, s), around=12, cap_rings=3)
            self._meshes[round(segment_radius(model, s), 9), round(segment_length(model, s), 9)] = (v, f)
        self._bvh = BVHTree

    def _overlaps(self, head, tail, radius):
        axis = tail - head
        length = float(np.linalg.norm(axis))
        v, f = self._meshes.get((round(float(radius), 9), round(length, 9)), (None, None))
        if v is None:
            from .solver.geometry import capsule_mesh
            v, f = capsule_mesh(length, float(radius), around=12, cap_rings=3)
        y = axis / max(length, 1e-12)
        helper = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(y, helper)
        x /= np.linalg.norm(x)
        z = np.cross(x, y)
        world = head + v @ np.column_stack([x, y, z]).T
        capsule = self._bvh.FromPolygons([tuple(p) for p in world], [tuple(t) for t in f])
        return bool(self.tree.overlap(capsule))

    def gaps(self, heads, tails, radii):
        return self._distance.gaps(heads, tails, radii)

    def overlapping(self, heads, tails, radii):
        """Whether any capsule's mesh overlaps the target's triangles: the final word on a stop.

        The capsule meshes are inscribed in the capsules (within 0.2 mm), so only capsules
        the distance puts within 0.5 mm of the surface are tested.
        """
        gaps = self._distance.gaps(heads, tails, radii)
        return any(self._overlaps(heads[i], tails[i], radii[i]) for i in np.flatnonzero(gaps < 0.5e-3))
