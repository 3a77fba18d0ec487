"""The surface a grasp touches (SPEC 10): any triangle mesh as the boundary of its solid.

A mesh that is one closed, consistently wound piece, none of its faces folded onto another,
bounds its solid with every face, and the
angle-weighted pseudo-normal of the nearest feature (Baerentzen and Aanaes 2005) signs every
distance exactly. Anything else, a soup of overlapping parts, an open scan, flipped or doubled
faces, is first made a `Solid` (inside where the winding number is >= 1/2): the grasped surface
is its boundary, wound outward, without the faces buried in other parts. The pseudo-normal still
signs a point whose nearest feature it can vouch for, the winding number the others:
- the inside of a face that lies alone (no other part comes near it) on a closed part;
- any feature of such a face whose edges and corners are manifold, consistently wound and not
  folded in the boundary mesh (the rim of a clipped face is not).
Both the numpy and the BVH surface read their mesh through here.
"""
from __future__ import annotations

import numpy as np

from .mesh_topology import edge_topology, folded_edges
from .solid import Solid, parts, unique_rows


def merged_mesh(vertices, triangles):
    """(vertices, triangles) with coincident vertices merged: a mesh split along its seams (as
    glTF stores one) is still one piece."""
    vertices, index = unique_rows(np.asarray(vertices, float) + 0.0)  # + 0.0: -0 is 0
    return vertices, index[np.asarray(triangles)]


def is_one_closed_piece(vertices, triangles):
    """Whether the triangles form one closed surface, every edge shared by two triangles that
    run it opposite ways and none folded: its faces are its solid's boundary."""
    part, flip, closed = parts(triangles, len(vertices))
    # Wound inside out as a whole is fine (the surfaces flip it); a few faces flipped are not.
    if not (part.max() == 0 and closed.all() and (flip.all() or not flip.any())):
        return False
    edge_id, uses = edge_topology(triangles, len(vertices))
    return not folded_edges(vertices, triangles, edge_id, uses).any()


class GraspedMesh:
    """`vertices`, `triangles` of the grasped surface (merged vertices and non-degenerate
    triangles in, the caller's cleaning), and `solid` (None for one closed piece). For a solid,
    also the `note` for the user, and per surface triangle whether the pseudo-normal signs
    points nearest to its face (`face_sure`) or to any of its features (`sure`)."""

    def __init__(self, vertices, triangles):
        self.solid = None
        self.vertices, self.triangles = vertices, triangles
        if is_one_closed_piece(vertices, triangles):
            return
        try:
            solid = Solid(vertices, triangles)
        except ValueError:  # every face cancels with its reverse
            return
        if not solid.boundary.any():
            return  # it encloses nothing, even by winding number: refused as any flat mesh is
        self.solid = solid
        self.note = self._describe(triangles, len(vertices))
        self.vertices, self.triangles, self.face_sure = solid.boundary_mesh()
        self.sure = self.face_sure & self._manifold_corners()

    def _describe(self, triangles, n_vertices):
        """What made the mesh a solid to be worked out, for the user."""
        _, uses = edge_topology(triangles, n_vertices)
        holes = int(np.count_nonzero(uses == 1))
        what = [f"{self.solid.part_count} parts"] if self.solid.part_count > 1 else []
        what += [f"{holes} boundary edges"] if holes else []
        what = " and ".join(what) or "inconsistently wound or doubled faces"
        return f"the mesh has {what}: grasped as the solid its winding number encloses"

    def _manifold_corners(self):
        """Per triangle: every corner of it touches only edges shared by two triangles of the
        boundary mesh that run them opposite ways."""
        n = len(self.vertices)
        edge_id, uses = edge_topology(self.triangles, n)
        directed = self.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        forward = np.bincount(edge_id.ravel(), directed[:, 0] < directed[:, 1], len(uses))
        good_edge = (uses == 2) & (forward == 1) & ~folded_edges(self.vertices, self.triangles, edge_id, uses)
        bad_vertex = np.zeros(n, bool)
        bad_vertex[directed[~good_edge[edge_id.ravel()]].ravel()] = True
        return ~bad_vertex[self.triangles].any(axis=1)

    def inside(self, points, pseudo_inside, triangle, on_face):
        """Inside the solid, for points (N, 3) whose nearest surface triangle is `triangle` (N,),
        on its face inside where `on_face`, and whose pseudo-normal says `pseudo_inside`."""
        if self.solid is None:
            return pseudo_inside
        sure = self.sure[triangle] | (self.face_sure[triangle] & on_face)
        inside = pseudo_inside.copy()
        doubt = np.flatnonzero(~sure)
        if len(doubt):
            inside[doubt] = self.solid.inside(points[doubt])
        return inside
