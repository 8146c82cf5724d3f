"""Triangle meshes for the eikonal solver: planar, periodic parameter domains, 3-d surfaces.

A :class:`TriMesh` stores the nodes, the triangles, and for every triangle the local 2-d
coordinates of its three vertices (``loc``): the (unwrapped) parameter coordinates on planar and
periodic meshes -- a triangle across a periodic seam keeps its vertices side by side -- and an
isometric unfolding of the triangle on 3-d surface meshes.  The solver sees only ``loc``, so the
same code handles the disk, the torus and the sphere.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_points
from ..errors import DegenerateInputError, InputError

__all__ = ["TriMesh", "unfold_triangles"]


def unfold_triangles(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Isometric 2-d coordinates (t, 3, 2) of 3-d triangles: vertex 0 at the origin, vertex 1 on
    the positive x axis, vertex 2 in the upper half plane."""
    p0, p1, p2 = (points[triangles[:, j]] for j in range(3))
    e1 = p1 - p0
    e2 = p2 - p0
    l1 = np.linalg.norm(e1, axis=1)
    ux = e1 / l1[:, None]
    x2 = np.einsum("ij,ij->i", e2, ux)
    y2 = np.linalg.norm(e2 - x2[:, None] * ux, axis=1)
    loc = np.zeros((len(triangles), 3, 2))
    loc[:, 1, 0] = l1
    loc[:, 2, 0] = x2
    loc[:, 2, 1] = y2
    return loc


class TriMesh:
    """A conforming triangle mesh.

    Parameters
    ----------
    points : (n, 2) or (n, 3) float
        Node coordinates (parameter coordinates in the fundamental domain for periodic meshes).
    triangles : (t, 3) int
        Vertex indices.
    loc : (t, 3, 2) float, optional
        Local vertex coordinates per triangle (default: ``points[triangles]`` in 2-d, the
        isometric unfolding in 3-d).  Periodic meshes pass the unwrapped coordinates.
    period : (2,) float, optional
        Periods (0 for a non-periodic direction) of a 2-d parameter domain.
    origin : (2,) float, optional
        Lower-left corner of the fundamental domain of a periodic mesh.
    dx : float, optional
        The target edge length the mesh was made for (default: the mean edge length).
    """

    def __init__(self, points, triangles, *, loc=None, period=None, origin=None,
                 dx: float | None = None) -> None:
        pts = as_points(points, name="points", dim=(2, 3), min_count=3)
        tri = np.asarray(triangles)
        if tri.ndim != 2 or tri.shape[1] != 3 or len(tri) == 0:
            raise InputError(f"triangles must have shape (t, 3), got {tri.shape}")
        if not np.issubdtype(tri.dtype, np.integer):
            if np.issubdtype(tri.dtype, np.floating) and np.all(tri == np.round(tri)):
                tri = tri.astype(np.int64)
            else:
                raise InputError(f"triangles must hold integer indices, got dtype {tri.dtype}")
        tri = np.ascontiguousarray(tri, dtype=np.int64)
        if tri.min() < 0 or tri.max() >= len(pts):
            raise InputError(f"triangles index nodes outside 0..{len(pts) - 1}")
        self.points = pts
        self.triangles = tri
        self.dim = pts.shape[1]
        if loc is None:
            loc = pts[tri] if self.dim == 2 else unfold_triangles(pts, tri)
        loc = np.ascontiguousarray(loc, dtype=np.float64)
        if loc.shape != (len(tri), 3, 2):
            raise InputError(f"loc must have shape ({len(tri)}, 3, 2), got {loc.shape}")
        self.loc = loc
        e1 = loc[:, 1] - loc[:, 0]
        e2 = loc[:, 2] - loc[:, 0]
        self.areas = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        edges = np.concatenate([np.linalg.norm(loc[:, (j + 1) % 3] - loc[:, j], axis=1)
                                for j in range(3)])
        scale = edges.max()
        bad = self.areas <= 1e-12 * scale * scale
        if bad.any():
            raise DegenerateInputError(f"{int(bad.sum())} triangles have zero area "
                                       f"(first {np.flatnonzero(bad)[:5].tolist()})")
        used = np.zeros(len(pts), bool)
        used[tri.ravel()] = True
        if not used.all():
            raise InputError(f"{int((~used).sum())} nodes belong to no triangle")
        self.h_mean = float(edges.mean())
        self.h_max = float(edges.max())
        self.dx = float(dx) if dx is not None else self.h_mean
        per = np.zeros(2) if period is None else np.asarray(period, dtype=float)
        if per.shape != (2,) or (per < 0).any():
            raise InputError("period must be two numbers >= 0")
        if self.dim == 3 and per.any():
            raise InputError("periodic identification is for 2-d parameter meshes only")
        self.period = per
        self.origin = np.zeros(2) if origin is None else np.asarray(origin, dtype=float)
        order = np.argsort(tri.ravel(), kind="stable")
        self.star_tri = np.ascontiguousarray(order // 3, dtype=np.int64)
        counts = np.bincount(tri.ravel(), minlength=len(pts))
        self.star_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._tree = None
        self._march = None
        self._bdist = None

    @property
    def march_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(triangles, star_ptr, star_tri, star_j) for the fast-marching kernel: 32-bit indices
        (half the memory traffic of the march) and ``star_j[q]``, the position of node ``a``
        in its star's triangle ``star_tri[q]`` (int8).  Built once per mesh."""
        if self._march is None:
            it = np.int32 if 3 * self.n_triangles < 2 ** 31 - 1 else np.int64
            st = self.star_tri
            a = np.repeat(np.arange(self.n_nodes), np.diff(self.star_ptr))
            star_j = np.argmax(self.triangles[st] == a[:, None], axis=1).astype(np.int8)
            self._march = (np.ascontiguousarray(self.triangles, dtype=it),
                           np.ascontiguousarray(self.star_ptr, dtype=it),
                           np.ascontiguousarray(st, dtype=it), star_j)
        return self._march

    @property
    def boundary_distance(self) -> np.ndarray:
        """A lower bound (n,) of each node's distance to the mesh's boundary (edges of one
        triangle), in the coordinates of ``points`` (parameters, nearest periodic image):
        the distance to the nearest boundary node less half the longest boundary edge,
        at least 0; ``inf`` everywhere for a mesh without boundary (the torus).  The eikonal
        solver's source initialisation skips its visibility walk for nodes closer to the
        source than this (a disk that does not reach the boundary lies in the mesh).
        Built once per mesh."""
        if self._bdist is None:
            t = self.triangles
            e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
            key = e[:, 0] * self.n_nodes + e[:, 1]
            uk, cnt = np.unique(key, return_counts=True)
            bk = uk[cnt == 1]
            if len(bk) == 0:
                self._bdist = np.full(self.n_nodes, np.inf)
            else:
                from scipy.spatial import cKDTree

                a, b = bk // self.n_nodes, bk % self.n_nodes
                if self.dim == 2:
                    half = 0.5 * np.linalg.norm(self.min_image(self.points[a] - self.points[b]),
                                                axis=1).max()
                else:
                    half = 0.5 * np.linalg.norm(self.points[a] - self.points[b], axis=1).max()
                nodes = np.unique(np.concatenate([a, b]))
                if self.periodic:
                    tree = cKDTree(self._box_coordinates(self.points[nodes]),
                                   boxsize=self.period)
                    d, _ = tree.query(self._box_coordinates(self.points))
                else:
                    d, _ = cKDTree(self.points[nodes]).query(self.points)
                self._bdist = np.ascontiguousarray(np.maximum(d - half, 0.0))
        return self._bdist

    # -- sizes --------------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return len(self.points)

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    @property
    def periodic(self) -> bool:
        return bool(self.period.any())

    def __repr__(self) -> str:
        return (f"TriMesh(nodes={self.n_nodes}, triangles={self.n_triangles}, dim={self.dim}, "
                f"h_mean={self.h_mean:.3g}, period={self.period.tolist()})")

    # -- periodic helpers ---------------------------------------------------------------------
    def wrap(self, y) -> np.ndarray:
        """Points moved into the fundamental domain along the periodic directions."""
        y = np.array(y, dtype=float, copy=True)
        if self.dim == 2:
            for d in range(2):
                if self.period[d] > 0:
                    y[..., d] = self.origin[d] + np.mod(y[..., d] - self.origin[d],
                                                         self.period[d])
        return y

    def min_image(self, d) -> np.ndarray:
        """Displacements reduced to the nearest periodic image."""
        d = np.array(d, dtype=float, copy=True)
        if self.dim == 2:
            for k in range(2):
                if self.period[k] > 0:
                    d[..., k] -= self.period[k] * np.round(d[..., k] / self.period[k])
        return d

    # -- point location -----------------------------------------------------------------------
    def _point_locator(self):
        """A KD-tree of the triangle centroids of a planar mesh -- on a periodic mesh the
        wrapped centroids in a periodic tree (``boxsize``: a point by a seam finds the
        triangles across it); for a surface mesh the exact closest-point BVH
        (:class:`sphcvt.tessellation.bvh.TriangleBVH`)."""
        if self._tree is None:
            if self.dim == 2:
                from scipy.spatial import cKDTree

                c = self.loc.mean(axis=1)
                if self.periodic:
                    self._tree = cKDTree(self._box_coordinates(c), boxsize=self.period)
                else:
                    self._tree = cKDTree(c)
            else:
                from ..tessellation.bvh import TriangleBVH

                self._tree = TriangleBVH(self.points, self.triangles)
        return self._tree

    def _box_coordinates(self, y: np.ndarray) -> np.ndarray:
        """Points relative to ``origin``, in [0, period) along the periodic directions (the
        box of the periodic KD-tree; a value that rounds up to the period is put at 0)."""
        z = self.wrap(y) - self.origin
        for d in range(2):
            L = self.period[d]
            if L > 0:
                col = z[..., d]
                col[(col >= L) | (col < 0)] = 0.0
        return z

    def locate(self, y) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The triangle holding each point, or the closest point of the mesh.

        Parameters
        ----------
        y : (m, dim) float

        Returns
        -------
        tri : (m,) int
            Triangle index.
        bary : (m, 3) float
            Barycentric coordinates in that triangle (of the closest point).
        point : (m, dim) float
            The located point (``y`` itself, wrapped, when inside; else the closest point).
        inside : (m,) bool
            Whether ``y`` lies in the mesh (within 1e-9 of the mesh size).
        """
        y = as_points(y, name="y", dim=self.dim)
        return self._locate(y)

    def _locate(self, y: np.ndarray):
        """:meth:`locate` without argument checks (``y`` a float (m, dim) array)."""
        if self.dim == 3:  # the closest point of the surface, exact
            p, t, d, b = self._point_locator().query(y, barycentric=True)
            return t, b, p, d <= 1e-9 * self.h_mean
        if self.periodic:
            y = self.wrap(y)
        tree = self._point_locator()
        m = len(y)
        out_t = np.empty(m, dtype=np.int64)
        out_b = np.empty((m, 3))
        out_p = np.empty_like(y)
        inside = np.zeros(m, bool)
        from . import _fmm

        k = min(12, self.n_triangles)
        q = self._box_coordinates(y) if self.periodic else y
        _, cand = tree.query(q, k=k)
        cand = np.ascontiguousarray(cand.reshape(m, k), dtype=np.int64)
        for i in range(m):
            for kk in (k, 64):
                if kk != k:
                    _, c = tree.query(q[i], k=min(kk, self.n_triangles))
                    c = np.ascontiguousarray(np.atleast_1d(c), dtype=np.int64)
                else:
                    c = cand[i]
                t, b0, b1, b2, ok, _ = _fmm.locate_candidates(self.loc, c, y[i], self.period)
                if ok:
                    break
            out_t[i] = t
            out_b[i] = (b0, b1, b2)
            inside[i] = ok
            out_p[i] = y[i] if ok else self.wrap(out_b[i] @ self.loc[t])
        return out_t, out_b, out_p, inside
