"""The fast search stand-in of a triangle mesh: its signed distance on a voxel grid.

The planner's search asks a surface's signed distance tens of thousands of times a plan; a
mesh answers exactly through its BVH (and its solid's winding-number sign), which costs far
more per point than a trilinear look-up. Validation still asks the exact surface.
"""
from __future__ import annotations

import os

import numpy as np

from .surface import Surface


def proxy_for(surface: Surface):
    """The fast search stand-in of a surface: itself when its queries are already cheap. A
    mesh's proxy is built once and kept on the surface (`search_proxy`), so it goes when the
    surface goes: a cache beside them, keyed by the surface, would be held by the proxy's own
    reference to it, and keep every mesh ever planned (4 MB each at 5k triangles)."""
    if surface.kind != "MESH":
        return surface
    proxy = getattr(surface, "search_proxy", None)
    if proxy is None:
        proxy = surface.search_proxy = GridProxy(surface)
    return proxy


EXACT_BAND = 14e-3           # metres from the shell: a touching capsule's axis (radii up to 12 mm) and 2 to spare
REGION_PROBES = 16           # nodes of a region off the shell that ask the solid
MIXED_REGION_PROBES = 512    # when those disagree: the region runs through a hole
EXACT_SAMPLE_BAND = 2e-3     # metres off the shell voxels: band nodes whose nearest sample the kd-tree finds
BESIDE_PLANE = 0.5           # a shell node nearer its sample's plane than this times its distance asks its sign


def query_threads():
    """Threads for the kd-tree's queries: every core (-1), unless the process was given a thread
    budget the way numerical libraries are (OMP_NUM_THREADS: a batch worker, a Dask worker)."""
    budget = os.environ.get("OMP_NUM_THREADS", "")
    return int(budget) if budget.isdigit() and int(budget) > 0 else -1


def dilated(voxels):
    """The voxels and their six face neighbours (ndimage.binary_dilation's default cross, in a
    tenth of its time)."""
    out = voxels.copy()
    for axis in range(3):
        lower = [slice(None)] * 3
        upper = [slice(None)] * 3
        lower[axis], upper[axis] = slice(None, -1), slice(1, None)
        out[tuple(upper)] |= voxels[tuple(lower)]
        out[tuple(lower)] |= voxels[tuple(upper)]
    return out


def enclosed(labels, count):
    """Nodes of the regions off the shell (labelled 1..count, the shell 0) that do not reach the
    grid's border: binary_fill_holes' answer from the labels the solid's path makes anyway."""
    border = np.zeros(count + 1, bool)
    for axis in range(3):
        for end in (0, -1):
            border[np.take(labels, end, axis=axis)] = True
    border[0] = True
    return ~border[labels]


def voxel_distances(nearest):
    """Each node's distance in voxels to the node `nearest` (3, *shape) names: the distance
    transform's own sum, in integers until the root."""
    shape = nearest.shape[1:]
    squared = np.zeros(shape, np.int32)
    for axis in range(3):
        along = [1, 1, 1]
        along[axis] = shape[axis]
        step = nearest[axis] - np.arange(shape[axis], dtype=np.int32).reshape(along)
        squared += step * step
    return np.sqrt(squared, dtype=np.float64)


class GridProxy(Surface):
    """The fast search stand-in of a mesh: its signed distance on a voxel grid, trilinear.

    Built once per mesh. Oriented surface samples (spaced well under a voxel) mark the
    surface voxels and answer `closest`; nodes within EXACT_BAND of them take the distance to
    their nearest sample and its tangent plane (within a fraction of a millimetre of the mesh
    wherever a skin can touch; `_nearest_samples`), farther nodes the Euclidean distance
    transform of the surface voxels, signed by filling the closed shell. Outside the grid the
    distance grows with the distance to the grid.
    """

    kind = "PROXY"

    def __init__(self, exact: Surface, margin=EXACT_BAND + 4e-3, max_nodes=100, voxel=2e-3):
        from scipy import ndimage
        from scipy.spatial import cKDTree
        self.exact = exact
        self.centre_of_mass, self.torque_scale, self.extents = exact.centre_of_mass, exact.torque_scale, exact.extents
        area = float(np.sum(exact.face_areas))
        lo, hi = exact.bounds
        lo, hi = np.asarray(lo) - margin, np.asarray(hi) + margin
        self.voxel = max(voxel, float((hi - lo).max()) / max_nodes)
        self.lo = lo
        self.shape = np.ceil((hi - lo) / self.voxel).astype(int) + 1
        n = int(np.clip(area / (0.5 * self.voxel) ** 2, 2000, 400000))
        points, normals = exact.sample(n, np.random.default_rng(12345))
        cells = np.clip(np.round((points - lo) / self.voxel).astype(int), 0, self.shape - 1)
        shell = np.zeros(self.shape, bool)
        shell[tuple(cells.T)] = True
        shell = dilated(shell)
        inside = self._inside_voxels(exact, shell)
        nearest_shell_voxel = ndimage.distance_transform_edt(~shell, return_distances=False, return_indices=True)
        far = voxel_distances(nearest_shell_voxel) * self.voxel
        grid = np.where(inside, -far, far)
        # Nodes as far out as a capsule's axis lies when its skin touches: the distance
        # transform of the voxels is 2 mm short there. And beyond a convex edge the nearest
        # sample's tangent plane is up to 5 mm short. The distance to the nearest sample is
        # right there and at most about half the sample spacing long on a face, where the
        # plane is right: the larger of the plane's and the sample's (less that half
        # spacing) is within a fraction of a millimetre of the mesh wherever a skin can touch.
        band = far <= EXACT_BAND
        nodes = np.argwhere(band)
        xyz = lo + nodes * self.voxel
        # Sliding-midpoint splits and larger leaves find the same nearest samples (ties aside)
        # in less time: a 5k-triangle mesh's proxy built and queried in 61 ms instead of 69,
        # its grid bit for bit the same.
        self.tree = cKDTree(points, leafsize=32, balanced_tree=False)
        self.points, self.normals = points, normals
        i = self._nearest_samples(xyz, nodes, far[band] <= EXACT_SAMPLE_BAND, shell, nearest_shell_voxel)
        to_sample = np.linalg.norm(xyz - points[i], axis=1)
        plane = np.einsum("ij,ij->i", xyz - points[i], normals[i])
        distance = np.maximum(np.abs(plane), to_sample - 0.25 * self.voxel)
        # Off the shell the fill signs a node; on it, the plane, unless the node lies well off to
        # the side of its sample: beyond a convex edge the nearest sample may be on the other
        # face, whose plane the node is below (or in, when the faces lie on the grid's planes).
        # The exact surface signs those few (a few hundred nodes).
        on_shell = shell[band]
        negative = np.where(on_shell, plane < 0, inside[band])
        beside = np.flatnonzero(on_shell & (np.abs(plane) < BESIDE_PLANE * to_sample) & (to_sample > 0.5 * self.voxel))
        negative[beside] = exact.inside(xyz[beside])
        grid[tuple(nodes.T)] = np.where(negative, -distance, distance)
        self.grid = grid

    def _nearest_samples(self, xyz, nodes, close, shell, nearest_shell_voxel):
        """Each band node's nearest sample: the tree's answer on the shell voxels and close to
        them; farther out, the nearest sample of the node's nearest shell voxel. A kd-tree query
        from far off a densely sampled sheet visits many leaves (about 3 us, against 1 us close
        by, and most band nodes are far), and a sample a voxel or so to the side of the nearest
        moves the tangent plane's distance there by a fraction of a millimetre, on a face not
        at all."""
        flat = np.ravel_multi_index(nodes.T, self.shape)
        on_shell = shell.reshape(-1)[flat]
        sample_of_voxel = np.zeros(shell.size, np.intp)
        sample_of_voxel[flat[on_shell]] = self.tree.query(xyz[on_shell], workers=query_threads())[1]
        out = sample_of_voxel[np.ravel_multi_index(nearest_shell_voxel[:, nodes[:, 0], nodes[:, 1], nodes[:, 2]],
                                                   self.shape)]
        asked = close & ~on_shell
        out[asked] = self.tree.query(xyz[asked], workers=query_threads())[1]
        return out

    def _inside_voxels(self, exact, shell):
        """Nodes inside the object, off the shell. A closed piece: filled from the shell. A solid
        (solver/grasped.py) may leak through a hole in its faces, so each connected region off
        the shell asks the solid at a few of its nodes; a region they disagree on (it runs
        through a hole) takes, node by node, the answer of the nearest of more asked nodes."""
        from scipy import ndimage
        from scipy.spatial import cKDTree
        grasped = getattr(exact, "grasped", None)
        labels, count = ndimage.label(~shell)
        if grasped is None or grasped.solid is None:
            return enclosed(labels, count)
        flat = labels.ravel()
        order = np.argsort(flat, kind="stable")
        starts = np.searchsorted(flat[order], np.arange(1, count + 2))
        sizes = np.diff(starts)
        # Up to REGION_PROBES nodes a region, spread over it, all asked at once.
        probes = np.minimum(sizes, REGION_PROBES)
        region = np.repeat(np.arange(count), probes)
        rank = np.arange(len(region)) - np.repeat(np.cumsum(probes) - probes, probes)
        asked = order[starts[region] + (rank * (sizes[region] - 1)) // np.maximum(probes[region] - 1, 1)]
        answer = exact.inside(self._node_points(asked))
        votes = np.bincount(region, answer, count)
        inside = np.zeros(flat.shape, bool)
        inside[order[starts[0]:]] = np.repeat(votes == probes, sizes)
        for r in np.flatnonzero((votes > 0) & (votes < probes)):
            nodes = order[starts[r]:starts[r + 1]]
            asked = nodes[np.linspace(0, len(nodes) - 1, min(len(nodes), MIXED_REGION_PROBES)).astype(int)]
            asked_points = self._node_points(asked)
            _, nearest = cKDTree(asked_points).query(self._node_points(nodes))
            answer = exact.inside(asked_points)
            inside[nodes] = answer[nearest]
        return inside.reshape(shell.shape)

    def _node_points(self, flat_index):
        return self.lo + np.column_stack(np.unravel_index(flat_index, self.shape)) * self.voxel

    def _interpolate(self, points):
        p = np.asarray(points, float)
        f = (p - self.lo) / self.voxel
        top = self.shape - 1
        fc = np.clip(f, 0, top - 1e-9)
        d = (f - fc) * self.voxel
        outside = np.sqrt((d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2])  # |d|, as norm sums
        i = np.floor(fc)
        t = fc - i
        tx, ty, tz = t[..., 0], t[..., 1], t[..., 2]
        # The eight corners by flat index into the grid (one take each, not a 3-array gather).
        # fc < top, so each lower corner is below the top and its upper neighbours exist: the
        # corners are fixed offsets from the lower one's index.
        ny, nz = int(self.shape[1]), int(self.shape[2])
        sx = ny * nz
        i = i.astype(np.intp)
        base = i[..., 0] * sx + i[..., 1] * nz + i[..., 2]
        g = self.grid.reshape(-1).take
        ux, uy = 1 - tx, 1 - ty
        c00 = g(base) * ux + g(base + sx) * tx
        c10 = g(base + nz) * ux + g(base + (sx + nz)) * tx
        c01 = g(base + 1) * ux + g(base + (sx + 1)) * tx
        c11 = g(base + (nz + 1)) * ux + g(base + (sx + nz + 1)) * tx
        value = (c00 * uy + c10 * ty) * (1 - tz) + (c01 * uy + c11 * ty) * tz
        return value + outside

    def sdf(self, points):
        return self._interpolate(points)

    def closest(self, points):
        # Fewer calls than sdf, and they steer the digits: the nearest sample's own face
        # normal and tangent plane, not the grid's finite differences.
        p = np.asarray(points, float)
        _, i = self.tree.query(p.reshape(-1, 3))
        i = i.reshape(p.shape[:-1])
        n = self.normals[i]
        along = np.einsum("...i,...i", p - self.points[i], n)
        return p - along[..., None] * n, n

    def sample(self, n, rng):
        return self.exact.sample(n, rng)
