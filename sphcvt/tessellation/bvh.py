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
def closest_point_triangle(p0, p1, p2, a, b, c):  # pragma: no cover - compiled
    """Closest point of the triangle ``(a, b, c)`` to ``p`` (Ericson's Voronoi-region test);
    returns its coordinates."""
    ab0 = b[0] - a[0]
    ab1 = b[1] - a[1]
    ab2 = b[2] - a[2]
    ac0 = c[0] - a[0]
    ac1 = c[1] - a[1]
    ac2 = c[2] - a[2]
    ap0 = p0 - a[0]
    ap1 = p1 - a[1]
    ap2 = p2 - a[2]
    d1 = ab0 * ap0 + ab1 * ap1 + ab2 * ap2
    d2 = ac0 * ap0 + ac1 * ap1 + ac2 * ap2
    if d1 <= 0.0 and d2 <= 0.0:
        return a[0], a[1], a[2]
    bp0 = p0 - b[0]
    bp1 = p1 - b[1]
    bp2 = p2 - b[2]
    d3 = ab0 * bp0 + ab1 * bp1 + ab2 * bp2
    d4 = ac0 * bp0 + ac1 * bp1 + ac2 * bp2
    if d3 >= 0.0 and d4 <= d3:
        return b[0], b[1], b[2]
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return a[0] + v * ab0, a[1] + v * ab1, a[2] + v * ab2
    cp0 = p0 - c[0]
    cp1 = p1 - c[1]
    cp2 = p2 - c[2]
    d5 = ab0 * cp0 + ab1 * cp1 + ab2 * cp2
    d6 = ac0 * cp0 + ac1 * cp1 + ac2 * cp2
    if d6 >= 0.0 and d5 <= d6:
        return c[0], c[1], c[2]
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return a[0] + w * ac0, a[1] + w * ac1, a[2] + w * ac2
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return (b[0] + w * (c[0] - b[0]), b[1] + w * (c[1] - b[1]),
                b[2] + w * (c[2] - b[2]))
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    return (a[0] + ab0 * v + ac0 * w, a[1] + ab1 * v + ac1 * w, a[2] + ab2 * v + ac2 * w)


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


@njit(cache=True)
def _query(x, V, T, order, lo, hi, left, right, box):  # pragma: no cover - compiled
    """Closest points (m, 3), their triangles (m,) and squared distances (m,)."""
    m = x.shape[0]
    out = np.empty((m, 3))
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
                    c0, c1, c2 = closest_point_triangle(p0, p1, p2, V[T[t, 0]], V[T[t, 1]],
                                                        V[T[t, 2]])
                    d = (c0 - p0) ** 2 + (c1 - p1) ** 2 + (c2 - p2) ** 2
                    if d < best:
                        best = d
                        bt = t
                        b0 = c0
                        b1 = c1
                        b2 = c2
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
    return out, tri, dist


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

    def query(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest points of the mesh to ``x`` ``(m, 3)``.

        Returns
        -------
        points : (m, 3) float
            The closest points.
        triangle : (m,) int64
            The triangle each lies on (one of them where several are equally close).
        distance : (m,) float
            The distances |x - points|.
        """
        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        p, t, d2 = _query(x, self.vertices, self.triangles, self.order, *self._nodes)
        return p, t, np.sqrt(d2)
