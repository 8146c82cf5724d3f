"""Closest points on a triangle mesh: a bounding-volume hierarchy over its triangles (numba).

:class:`TriangleBVH` sorts the triangles along a Morton curve of their centroids
(:mod:`sphcvt.tessellation.ordering`) and builds a binary tree of axis-aligned boxes over
ranges of that order (leaves of at most :data:`LEAF` triangles), a "linear BVH": linear build
time, boxes of spatially coherent triangle groups.  A query descends the tree nearest box
first and prunes every box farther than the best triangle found so far, so it returns the
exact closest point (Ericson, *Real-Time Collision Detection*, §5.1.5, for the point-triangle
distance) in about logarithmic time, whatever the triangle sizes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .ordering import _morton_keys

__all__ = ["TriangleBVH", "closest_point_triangle", "LEAF"]

#: most triangles in a leaf
LEAF = 4


@njit(cache=True, inline="always")
def closest_point_triangle(ax, ay, az, bx, by, bz, cx, cy, cz, px, py, pz
                           ):  # pragma: no cover - compiled
    """Closest point of the triangle ``abc`` to ``p`` (Ericson's Voronoi-region test,
    *Real-Time Collision Detection* §5.1.5): its barycentric coordinates ``(u, v, w)``, the
    point being ``u a + v b + w c``, exact zeros for the vertices off the closest feature.
    The one implementation of this test (the BVH's queries, the geodesic meshes' point
    location)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return 1.0, 0.0, 0.0
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return 0.0, 1.0, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return 1.0 - v, v, 0.0
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return 0.0, 0.0, 1.0
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return 1.0 - w, 0.0, w
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return 0.0, 1.0 - w, w
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    return 1.0 - v - w, v, w


@njit(cache=True)
def _build(order, V, T, leaf):  # pragma: no cover - compiled
    """Nodes of the tree over ``order``: ranges ``(lo, hi)``, children (-1 for leaves) and
    boxes (node, 2, 3), parents before children."""
    nt = order.shape[0]
    cap = 2 * nt + 1  # leaves hold at least one triangle
    lo = np.empty(cap, np.int64)
    hi = np.empty(cap, np.int64)
    left = np.full(cap, -1, np.int64)
    right = np.full(cap, -1, np.int64)
    box = np.empty((cap, 2, 3))
    stack = np.empty(64, np.int64)
    lo[0] = 0
    hi[0] = nt
    count = 1
    top = 0
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        node = stack[top]
        if hi[node] - lo[node] <= leaf:
            continue
        mid = (lo[node] + hi[node]) // 2
        a = count
        b = count + 1
        count += 2
        lo[a] = lo[node]
        hi[a] = mid
        lo[b] = mid
        hi[b] = hi[node]
        left[node] = a
        right[node] = b
        stack[top] = a
        stack[top + 1] = b
        top += 2
    for node in range(count - 1, -1, -1):
        if left[node] < 0:
            for c in range(3):
                box[node, 0, c] = np.inf
                box[node, 1, c] = -np.inf
            for r in range(lo[node], hi[node]):
                t = order[r]
                for k in range(3):
                    for c in range(3):
                        x = V[T[t, k], c]
                        if x < box[node, 0, c]:
                            box[node, 0, c] = x
                        if x > box[node, 1, c]:
                            box[node, 1, c] = x
        else:
            for c in range(3):
                box[node, 0, c] = min(box[left[node], 0, c], box[right[node], 0, c])
                box[node, 1, c] = max(box[left[node], 1, c], box[right[node], 1, c])
    return lo[:count].copy(), hi[:count].copy(), left[:count].copy(), right[:count].copy(), \
        box[:count].copy()


@njit(cache=True, inline="always")
def _box_dist2(box, node, p0, p1, p2):  # pragma: no cover - compiled
    d = 0.0
    t = max(box[node, 0, 0] - p0, 0.0, p0 - box[node, 1, 0])
    d += t * t
    t = max(box[node, 0, 1] - p1, 0.0, p1 - box[node, 1, 1])
    d += t * t
    t = max(box[node, 0, 2] - p2, 0.0, p2 - box[node, 1, 2])
    d += t * t
    return d


@njit(cache=True, nogil=True)
def _query(x, V, T, order, lo, hi, left, right, box):  # pragma: no cover - compiled
    """Closest points (m, 3), their triangles (m,), squared distances (m,) and barycentric
    coordinates (m, 3)."""
    m = x.shape[0]
    out = np.empty((m, 3))
    bary = np.empty((m, 3))
    tri = np.empty(m, np.int64)
    dist = np.empty(m)
    stack = np.empty(128, np.int64)
    for q in range(m):
        p0 = x[q, 0]
        p1 = x[q, 1]
        p2 = x[q, 2]
        best = np.inf
        bt = -1
        b0 = 0.0
        b1 = 0.0
        b2 = 0.0
        u0 = 1.0
        u1 = 0.0
        u2 = 0.0
        top = 1
        stack[0] = 0
        while top > 0:
            top -= 1
            node = stack[top]
            if _box_dist2(box, node, p0, p1, p2) >= best:
                continue
            if left[node] < 0:
                for r in range(lo[node], hi[node]):
                    t = order[r]
                    va = V[T[t, 0]]
                    vb = V[T[t, 1]]
                    vc = V[T[t, 2]]
                    w0, w1, w2 = closest_point_triangle(va[0], va[1], va[2], vb[0], vb[1],
                                                        vb[2], vc[0], vc[1], vc[2], p0, p1, p2)
                    c0 = w0 * va[0] + w1 * vb[0] + w2 * vc[0]
                    c1 = w0 * va[1] + w1 * vb[1] + w2 * vc[1]
                    c2 = w0 * va[2] + w1 * vb[2] + w2 * vc[2]
                    d = (c0 - p0) ** 2 + (c1 - p1) ** 2 + (c2 - p2) ** 2
                    if d < best:
                        best = d
                        bt = t
                        b0 = c0
                        b1 = c1
                        b2 = c2
                        u0 = w0
                        u1 = w1
                        u2 = w2
                continue
            a = left[node]
            b = right[node]
            da = _box_dist2(box, a, p0, p1, p2)
            db = _box_dist2(box, b, p0, p1, p2)
            if da <= db:
                stack[top] = b
                stack[top + 1] = a
            else:
                stack[top] = a
                stack[top + 1] = b
            top += 2
        out[q, 0] = b0
        out[q, 1] = b1
        out[q, 2] = b2
        tri[q] = bt
        dist[q] = best
        bary[q, 0] = u0
        bary[q, 1] = u1
        bary[q, 2] = u2
    return out, tri, dist, bary


class TriangleBVH:
    """Exact closest-point queries on a triangle mesh.

    Parameters
    ----------
    vertices : (nv, 3) float
        Vertex coordinates.
    triangles : (nt, 3) int
        Vertex indices of the triangles.
    """

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray) -> None:
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.triangles = np.ascontiguousarray(triangles, dtype=np.int64)
        cen = self.vertices[self.triangles].mean(axis=1)
        lo, hi = cen.min(axis=0), cen.max(axis=0)
        self.order = np.argsort(_morton_keys(cen, lo, hi), kind="stable").astype(np.int64)
        self._nodes = _build(self.order, self.vertices, self.triangles, LEAF)

    def query(self, x: np.ndarray, *, barycentric: bool = False) -> tuple[np.ndarray, ...]:
        """Closest points of the mesh to ``x`` ``(m, 3)``.

        Parameters
        ----------
        x : (m, 3) float
            Query points.
        barycentric : bool, optional
            Also return the closest points' barycentric coordinates in their triangles.

        Returns
        -------
        points : (m, 3) float
            The closest points.
        triangle : (m,) int64
            The triangle each lies on (one of them where several are equally close).
        distance : (m,) float
            The distances |x - points|.
        barycentric : (m, 3) float
            Only with ``barycentric=True``: ``points = Σ_k b_k V[triangles[triangle, k]]``,
            with exact zeros for the vertices off the closest feature (an edge: one zero, a
            vertex: two).
        """
        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        p, t, d2, b = _query(x, self.vertices, self.triangles, self.order, *self._nodes)
        return (p, t, np.sqrt(d2), b) if barycentric else (p, t, np.sqrt(d2))
