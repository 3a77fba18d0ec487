"""What the numpy and the BVH mesh surfaces both measure of a triangle mesh: which vertices
it uses, its principal extents, its edges, volume, centre of mass and pseudo-normal sums.

Pure numpy, no bpy; every function keeps the operation order its callers always had, so
both surfaces give the same numbers bit for bit.
"""
from __future__ import annotations

import numpy as np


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


def signed_volumes(relative):
    """Signed volume of the tetrahedron each triangle closes with the origin; `relative` (F, 3, 3)
    holds the corners relative to that origin. Positive for triangles wound outward."""
    return np.einsum("ij,ij->i", relative[:, 0], np.cross(relative[:, 1], relative[:, 2])) / 6.0


def edge_topology(triangles, n_vertices):
    """(the undirected edge id of each triangle's edges AB, BC, CA (F, 3), how many triangles use each edge)."""
    edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, edge_id, uses = np.unique(edges[:, 0] * n_vertices + edges[:, 1], return_inverse=True, return_counts=True)
    return edge_id.reshape(-1, 3), uses


def open_edges(uses):
    """(boundary edges, edges shared by more than two triangles): both zero for a closed mesh."""
    return int(np.count_nonzero(uses == 1)), int(np.count_nonzero(uses > 2))


def solid_centre(origin, relative, tetra, volume):
    """Centre of mass of a closed mesh's solid: the centroids of the tetrahedra its triangles close
    with `origin`, weighted by their signed volumes `tetra` (which sum to `volume`)."""
    return origin + (tetra[:, None] * (relative.sum(axis=1) / 4)).sum(axis=0) / volume


def shell_centre(corners, face_areas, area):
    """Centre of mass of the surface itself (for an open mesh): triangle centroids weighted by area."""
    return (face_areas[:, None] * corners.sum(axis=1)).sum(axis=0) / (3 * area)


def edge_normal_sums(face_normals, edge_id):
    """(E, 3): per edge the sum of the normals of the triangles sharing it (the edge pseudo-normal, unnormalised)."""
    return np.column_stack([np.bincount(edge_id.ravel(), np.repeat(face_normals[:, i], 3)) for i in range(3)])


def vertex_normal_sums(triangles, corner_angles, face_normals, n_vertices):
    """(V, 3): per vertex the normals of its triangles weighted by their angles there (the vertex
    pseudo-normal of Baerentzen and Aanaes 2005, unnormalised)."""
    return np.column_stack([np.bincount(triangles.ravel(), (corner_angles * face_normals[:, None, i]).ravel(),
                                        n_vertices) for i in range(3)])


FOLD = -0.999  # two faces across an edge whose normals are this close to opposite lie folded onto each other


def folded_edges(vertices, triangles, edge_id, uses):
    """Per edge: its two faces are folded onto each other (a concave polygon triangulated over
    itself), where the faces of a closed piece overlap and no pseudo-normal can be trusted."""
    corners = vertices[triangles]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    order = np.argsort(edge_id.ravel(), kind="stable")
    face = order // 3
    start = np.r_[0, np.cumsum(uses)[:-1]]
    two = np.flatnonzero(uses == 2)
    folded = np.zeros(len(uses), bool)
    a, b = face[start[two]], face[start[two] + 1]
    folded[two] = np.einsum("ij,ij->i", normals[a], normals[b]) < FOLD
    return folded


def crumpled_vertices(vertices, triangles):
    """Per vertex: its fan of triangles does not lie on one side of the plane across its
    pseudo-normal (a triangle's normal points against it). Such a fan turns over on itself,
    as where a surface passes through itself, and the pseudo-normal there does not tell which
    side of the surface a point is on."""
    corners = vertices[triangles]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    normals = cross / np.maximum(double_area, 1e-300)[:, None]
    # From any corner the two edges span twice the triangle's area: no cross product per corner.
    angles = np.arctan2(np.broadcast_to(double_area[:, None], (len(triangles), 3)),
                        np.einsum("fki,fki->fk", corners[:, [1, 2, 0]] - corners, corners[:, [2, 0, 1]] - corners))
    pseudo = vertex_normal_sums(triangles, angles, normals, len(vertices))[triangles]   # (F, 3, 3)
    against = np.einsum("fki,fi->fk", pseudo, normals) < 0
    crumpled = np.zeros(len(vertices), bool)
    crumpled[triangles[against]] = True
    return crumpled
