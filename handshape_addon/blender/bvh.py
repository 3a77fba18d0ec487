"""Blender's BVH tree as a solver surface and as the wrap's collision query.

Both answer in the hand's armature space from the evaluated target's triangles
(blender/target.py reads them); mass properties and topology come from
solver/mesh_topology.py, shared with the numpy mesh surface.
"""
from __future__ import annotations

import numpy as np
from mathutils.bvhtree import BVHTree

from ..solver import progress
from ..solver.geometry import capsule_mesh
from ..solver.geometry_ops import closest_on_triangles
from ..solver.grasped import GraspedMesh, merged_mesh
from ..solver.kinematics import SEGMENTS, segment_length, segment_radius
from ..solver.mesh_topology import (edge_normal_sums, edge_topology, open_edges, principal_extents, shell_centre,
                                     signed_volumes, solid_centre, used_vertices, vertex_normal_sums)
from ..solver.surface import Surface
from ..solver.wrap import SurfaceQuery


class BVHSurface(Surface):
    """A triangle mesh answered by Blender's BVH tree: exact closest points in C.

    Inside/outside comes from the angle-weighted pseudo-normal of the closest feature (the
    face, an edge or a vertex of the nearest triangle; Baerentzen and Aanaes 2005), exact for
    one closed piece; any other mesh is grasped as the boundary of its solid, signed by the
    winding number where the pseudo-normal cannot vouch (solver/grasped.py). Mass properties
    come from numpy.
    """

    kind = "MESH"

    def __init__(self, vertices, triangles):
        progress.run(self._build(vertices, triangles))

    @classmethod
    def steps(cls, vertices, triangles):
        """The build as a solve (solver/progress.py), so Esc can stop it even on millions of
        triangles: no piece of it takes much more than a second there. Returns the surface."""
        surface = cls.__new__(cls)
        yield from surface._build(vertices, triangles)
        return surface

    def _build(self, vertices, triangles):
        stage = "building the mesh's search tree"
        v, f = np.asarray(vertices, float), np.asarray(triangles, np.int64)
        corners = v[f]
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        area2 = np.sqrt(np.einsum("ij,ij->i", cross, cross))
        keep = area2 > 1e-14 * max(float(np.ptp(v, axis=0).max()), 1e-9) ** 2
        if not keep.all():
            corners, cross, area2, f = corners[keep], cross[keep], area2[keep], f[keep]
        yield 0.05, stage
        self.grasped = GraspedMesh(*merged_mesh(v, f))
        if self.grasped.solid is not None:
            v, f = self.grasped.vertices, self.grasped.triangles
            corners = v[f]
            cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
            area2 = np.sqrt(np.einsum("ij,ij->i", cross, cross))
        yield 0.1, stage
        origin = v.mean(axis=0)
        rel = corners - origin
        tetra = signed_volumes(rel)
        self.volume = float(tetra.sum())
        if self.volume < 0 and self.grasped.solid is None:  # inside-out (a mirroring transform): flip so normals point out
            f, corners, rel, cross, tetra, self.volume = f[:, ::-1], corners[:, ::-1], rel[:, ::-1], -cross, -tetra, \
                -self.volume
        self.face_normals = cross / area2[:, None]
        self.face_areas = area2 / 2
        self.area = float(self.face_areas.sum())
        yield 0.2, stage
        edge_id, uses = edge_topology(f, len(v))
        self.holes, non_manifold = open_edges(uses)
        self.closed = self.holes == 0 and non_manifold == 0
        self._corners = corners
        yield 0.35, stage
        self._features = yield from self._pseudo_normals(f, corners, area2, edge_id, len(v))
        if self.grasped.solid is not None:
            # The boundary is open along the rims of clipped faces; the solid it bounds is not.
            self.volume, self.centre_of_mass = self.grasped.solid.volume, self.grasped.solid.centre_of_mass
            self.closed, self.holes = True, 0
        elif self.closed and self.volume > 0:
            self.centre_of_mass = solid_centre(origin, rel, tetra, self.volume)
        else:
            self.centre_of_mass = shell_centre(corners, self.face_areas, self.area)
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
        self.tree = BVHTree.FromPolygons(*lists, all_triangles=True)

    def _pseudo_normals(self, f, corners, area2, edge_id, n_vertices):
        """(F, 7, 3): per triangle the normals of its face, its edges AB, BC, CA and its corners."""
        face = self.face_normals
        feats = np.empty((len(f), 7, 3))
        feats[:, 0] = face
        feats[:, 1:4] = edge_normal_sums(face, edge_id)[edge_id]
        yield 0.45, "building the mesh's search tree"
        # The corner angles: from any corner, the two edges span twice the triangle's area.
        to_next, to_prev = corners[:, [1, 2, 0]] - corners, corners[:, [2, 0, 1]] - corners
        angle = np.arctan2(np.broadcast_to(area2[:, None], (len(f), 3)), np.einsum("fki,fki->fk", to_next, to_prev))
        del to_next, to_prev
        yield 0.5, "building the mesh's search tree"
        feats[:, 4:] = vertex_normal_sums(f, angle, face, n_vertices)[f]
        yield 0.55, "building the mesh's search tree"
        for start in range(0, len(f), 200_000):
            part = feats[start:start + 200_000, 1:]
            length = np.sqrt(np.einsum("fki,fki->fk", part, part))[..., None]
            part /= np.maximum(length, 1e-300)
            # Faces meeting back to back (a fin, the rim of a clipped face) sum to no direction: the face's own.
            part[:] = np.where(length > 1e-12, part, face[start:start + 200_000, None, :])
            yield 0.55 + 0.1 * start / len(f), "building the mesh's search tree"
        return feats

    def _nearest(self, points):
        """(points, the tree's closest points on the mesh, their triangles)."""
        p = np.asarray(points, float)
        find = self.tree.find_nearest
        # Plain lists in and out: per-point numpy indexing would cost more than the query.
        hits = [find(q) for q in p.reshape(-1, 3).tolist()]
        loc = np.array([h[0] for h in hits], float).reshape(p.shape)
        index = np.fromiter((h[2] for h in hits), np.int64, len(hits)).reshape(p.shape[:-1])
        return p, loc, index

    def closest(self, points):
        _, loc, index = self._nearest(points)
        return loc, self.face_normals[index]

    def _unsigned(self, points):
        """(points, their offsets from the mesh, distances, nearest triangles, their features)."""
        p, _, index = self._nearest(points)
        # The tree's closest point is single precision: on a sliver, enough to put a corner's
        # nearest point on an edge, whose pseudo-normal can then call a far point inside. So
        # the point on the tree's triangle, and the feature it lies on, are found again.
        loc, feature = closest_on_triangles(p.reshape(-1, 3), self._corners[index.reshape(-1)])
        loc, feature = loc.reshape(p.shape), feature.reshape(index.shape)
        v = p - loc
        return p, v, np.linalg.norm(v, axis=-1), index, feature

    def _signed(self, p, v, dist, index, feature):
        pseudo_inside = np.einsum("...i,...i", v, self._features[index, feature]) < 0
        if self.grasped.solid is None:
            return np.where(pseudo_inside, -dist, dist)
        inside = self.grasped.inside(p.reshape(-1, 3), pseudo_inside.reshape(-1), index.reshape(-1),
                                     feature.reshape(-1) == 0)
        return np.where(inside.reshape(dist.shape), -dist, dist)

    def sdf(self, points):
        return self._signed(*self._unsigned(points))

    def least_sdf(self, points, floor):
        # A group with a point nearer the mesh than `floor` is below it whatever the signs:
        # its least distance stands in, and only the other groups are signed (the solid's
        # winding number costs far more a point than the tree's search).
        p, v, dist, index, feature = self._unsigned(points)
        least = dist.min(axis=-1)
        far = least >= floor
        if far.any():
            least[far] = self._signed(p[far], v[far], dist[far], index[far], feature[far]).min(axis=-1)
        return least

    def exit_point(self, starts, directions, steps=64, bisections=12):
        """Where rays from surface points `starts` going inward along `directions` leave the
        object: the first face each meets (Blender's ray cast, exact, a query a ray), where the
        side just past it is outside. Rays that do not enter give NaN; the rest (a ray through a
        crack between the clipped pieces of a solid's boundary) march as on any surface."""
        starts = np.asarray(starts, float)
        d = np.asarray(directions, float)
        d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)
        flat_starts, flat_d = starts.reshape(-1, 3), d.reshape(-1, 3)
        origins = flat_starts + 1e-4 * flat_d  # as the march's first step: off the start's own face
        entered = self.sdf(origins) < 0
        reach = 2.0 * self.torque_scale * (1 + 2.0 / steps)
        cast = self.tree.ray_cast
        out = np.full(flat_starts.shape, np.nan)
        rows = np.flatnonzero(entered)
        hits = [cast(o, r, reach)[0] for o, r in zip(origins[rows].tolist(), flat_d[rows].tolist())]
        found = np.array([h is not None for h in hits], bool)
        if found.any():
            hit = np.array([h[:] for h in hits if h is not None], float)
            leaves = self.sdf(hit + 1e-6 * self.torque_scale * flat_d[rows[found]]) >= 0
            out[rows[found][leaves]] = hit[leaves]
        unsure = np.flatnonzero(entered & np.isnan(out[:, 0]))
        if len(unsure):
            out[unsure] = Surface.exit_point(self, flat_starts[unsure], flat_d[unsure], steps, bisections)
        return out.reshape(starts.shape)

    def inside(self, points):
        if self.grasped.solid is None:
            return self.sdf(points) < 0.0
        return self.grasped.solid.inside(points)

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
        # The surface's own tree when it has one: the target's tree is built once per wrap.
        self.tree = surface.tree if isinstance(surface, BVHSurface) else BVHTree.FromPolygons(
            np.asarray(verts, float).tolist(), np.asarray(tris).tolist(), all_triangles=True)
        self._distance = SurfaceQuery(surface)
        self._meshes = {}
        for s in SEGMENTS:
            v, f = capsule_mesh(segment_length(model, s), segment_radius(model, s), around=12, cap_rings=3)
            self._meshes[round(segment_radius(model, s), 9), round(segment_length(model, s), 9)] = (v, f)

    def _overlaps(self, head, tail, radius):
        axis = tail - head
        length = float(np.linalg.norm(axis))
        v, f = self._meshes.get((round(float(radius), 9), round(length, 9)), (None, None))
        if v is None:
            v, f = capsule_mesh(length, float(radius), around=12, cap_rings=3)
        y = axis / max(length, 1e-12)
        helper = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(y, helper)
        x /= np.linalg.norm(x)
        z = np.cross(x, y)
        world = head + v @ np.column_stack([x, y, z]).T
        capsule = BVHTree.FromPolygons([tuple(p) for p in world], [tuple(t) for t in f])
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
