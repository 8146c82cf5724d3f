"""Closest points on a triangle mesh: a bounding-volume hierarchy over its triangles (numba).

:class:`TriangleBVH` sorts the triangles along a Morton curve of their centroids
(:mod:`sphcvt.tessellation.ordering`) and builds a binary tree of axis-aligned boxes over
ranges of that order (leaves of at most :data:`LEAF` triangles), a "linear BVH": linear build
time, boxes of spatially coherent triangle groups.  A query descends the tree nearest box
first and prunes every box farther than the best triangle found so far, so it returns the
exact closest point (:func:`closest_point_on_triangle`: a projection to the triangle's plane,
accurate on slivers too) in about logarithmic time, whatever the triangle sizes.  Of
triangles equally close to rounding the lowest-numbered one is returned (a point on a crease
gets the same tangent plane wherever the mesh is placed and however it is turned).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .ordering import _morton_keys

__all__ = ["TriangleBVH", "closest_point_triangle", "closest_point_on_triangle", "LEAF",
           "TIE_ULPS", "triangles_intersect"]

#: most triangles in a leaf
LEAF = 4


@njit(cache=True, inline="always")
def _closest_on_segment(ax, ay, az, bx, by, bz, px, py, pz):  # pragma: no cover - compiled
    """The closest point of the segment ``ab`` to ``p``: its parameter ``t`` in [0, 1]
    (exactly 0 or 1 at the ends) and the point, taken from the nearer end (an end itself when
    ``t`` is clamped), and its squared distance from ``p``."""
    ex, ey, ez = bx - ax, by - ay, bz - az
    ee = ex * ex + ey * ey + ez * ez
    t = 0.0
    if ee > 0.0:
        t = ((px - ax) * ex + (py - ay) * ey + (pz - az) * ez) / ee
        t = min(1.0, max(0.0, t))
    if t == 0.0:
        qx, qy, qz = ax, ay, az
    elif t == 1.0:
        qx, qy, qz = bx, by, bz
    elif t <= 0.5:
        qx, qy, qz = ax + t * ex, ay + t * ey, az + t * ez
    else:
        s = 1.0 - t
        qx, qy, qz = bx - s * ex, by - s * ey, bz - s * ez
    d = (qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2
    return t, qx, qy, qz, d


@njit(cache=True, inline="always")
def closest_point_on_triangle(ax, ay, az, bx, by, bz, cx, cy, cz, px, py, pz
                              ):  # pragma: no cover - compiled
    """Closest point of the triangle ``abc`` to ``p``: its barycentric coordinates
    ``(u, v, w)`` and the point ``(qx, qy, qz)``.

    ``p`` is projected to the triangle's plane, whose normal is the cross product of the two
    edges at the corner opposite the longest edge (their angle is the largest: the normal's
    rounding is ``ε / sin`` of it, the best of the three).  Where the projection ``q`` lies in
    the triangle (its three signed-area coordinates ``>= 0``) it is the closest point, returned
    as it is (not rebuilt from the coordinates, whose rounding grows with the aspect ratio);
    else the closest point lies on the boundary, the nearest of the three edges' closest
    points (a vertex where one clamps), with exact zeros for the vertices off that edge (an
    edge: one zero, a vertex: two).  Every rounding is ``ε`` times the triangle's lengths over
    the sine of its largest angle; Ericson's Voronoi-region test (*Real-Time Collision
    Detection* §5.1.5), used before, forms differences of products of dot products whose
    rounding is that ratio squared (2e-8 of the size on triangles of aspect 5000, where
    projections of points on the mesh moved them)."""
    lab = (bx - ax) ** 2 + (by - ay) ** 2 + (bz - az) ** 2
    lbc = (cx - bx) ** 2 + (cy - by) ** 2 + (cz - bz) ** 2
    lca = (ax - cx) ** 2 + (ay - cy) ** 2 + (az - cz) ** 2
    if lbc >= lab and lbc >= lca:      # the corner a faces the longest edge
        ox, oy, oz, ux, uy, uz, wx, wy, wz = ax, ay, az, bx, by, bz, cx, cy, cz
    elif lca >= lab:                   # b
        ox, oy, oz, ux, uy, uz, wx, wy, wz = bx, by, bz, cx, cy, cz, ax, ay, az
    else:                              # c
        ox, oy, oz, ux, uy, uz, wx, wy, wz = cx, cy, cz, ax, ay, az, bx, by, bz
    e1x, e1y, e1z = ux - ox, uy - oy, uz - oz
    e2x, e2y, e2z = wx - ox, wy - oy, wz - oz
    nx = e1y * e2z - e1z * e2y
    ny = e1z * e2x - e1x * e2z
    nz = e1x * e2y - e1y * e2x
    nn = nx * nx + ny * ny + nz * nz
    if nn > 0.0:
        s = ((px - ox) * nx + (py - oy) * ny + (pz - oz) * nz) / nn
        qx, qy, qz = px - s * nx, py - s * ny, pz - s * nz
        # signed areas (times 2 |n|) of the sub-triangles opposite each corner
        bqx, bqy, bqz = bx - qx, by - qy, bz - qz
        cqx, cqy, cqz = cx - qx, cy - qy, cz - qz
        aqx, aqy, aqz = ax - qx, ay - qy, az - qz
        u = ((bqy * cqz - bqz * cqy) * nx + (bqz * cqx - bqx * cqz) * ny
             + (bqx * cqy - bqy * cqx) * nz)
        v = ((cqy * aqz - cqz * aqy) * nx + (cqz * aqx - cqx * aqz) * ny
             + (cqx * aqy - cqy * aqx) * nz)
        w = ((aqy * bqz - aqz * bqy) * nx + (aqz * bqx - aqx * bqz) * ny
             + (aqx * bqy - aqy * bqx) * nz)
        if u >= 0.0 and v >= 0.0 and w >= 0.0:
            tot = u + v + w
            return u / tot, v / tot, w / tot, qx, qy, qz
    # on the boundary: the nearest of the three edges (the first of equally near ones)
    t, qx, qy, qz, d = _closest_on_segment(ax, ay, az, bx, by, bz, px, py, pz)
    u, v, w = 1.0 - t, t, 0.0
    t2, rx, ry, rz, d2 = _closest_on_segment(bx, by, bz, cx, cy, cz, px, py, pz)
    if d2 < d:
        u, v, w, qx, qy, qz, d = 0.0, 1.0 - t2, t2, rx, ry, rz, d2
    t3, rx, ry, rz, d3 = _closest_on_segment(cx, cy, cz, ax, ay, az, px, py, pz)
    if d3 < d:
        u, v, w, qx, qy, qz = t3, 0.0, 1.0 - t3, rx, ry, rz
    return u, v, w, qx, qy, qz


@njit(cache=True, inline="always")
def closest_point_triangle(ax, ay, az, bx, by, bz, cx, cy, cz, px, py, pz
                           ):  # pragma: no cover - compiled
    """The barycentric coordinates ``(u, v, w)`` of :func:`closest_point_on_triangle`'s
    closest point (the point being ``u a + v b + w c``), exact zeros for the vertices off the
    closest feature.  The one implementation of this test (the BVH's queries, the geodesic
    meshes' point location)."""
    u, v, w, _, _, _ = closest_point_on_triangle(ax, ay, az, bx, by, bz, cx, cy, cz, px, py,
                                                 pz)
    return u, v, w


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


#: distances from a query point to two triangles within this many rounding units of the
#: coordinates (``ε`` times the largest coordinate of the mesh and of the point) are a tie
TIE_ULPS = 16.0


@njit(cache=True, nogil=True)
def _query(x, V, T, order, lo, hi, left, right, box, tie0):  # pragma: no cover - compiled
    """Closest points (m, 3), their triangles (m,), squared distances (m,) and barycentric
    coordinates (m, 3).  Of triangles equally close to rounding (distances within ``tie0 +``
    :data:`TIE_ULPS` ``ε |x|_∞``) the one of the lowest index is taken: the choice (the
    tangent plane of a point on a crease) then depends on the mesh, not on its place and
    orientation in space, which order the tree's traversal."""
    m = x.shape[0]
    out = np.empty((m, 3))
    bary = np.empty((m, 3))
    tri = np.empty(m, np.int64)
    dist = np.empty(m)
    stack = np.empty(128, np.int64)
    eps = TIE_ULPS * np.finfo(np.float64).eps
    for q in range(m):
        p0 = x[q, 0]
        p1 = x[q, 1]
        p2 = x[q, 2]
        tie = tie0 + eps * max(abs(p0), abs(p1), abs(p2))
        best = np.inf      # the distance (not squared) of the triangle kept
        reach2 = np.inf    # (best + tie)^2: boxes farther than this cannot hold a tie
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
            if _box_dist2(box, node, p0, p1, p2) > reach2:
                continue
            if left[node] < 0:
                for r in range(lo[node], hi[node]):
                    t = order[r]
                    va = V[T[t, 0]]
                    vb = V[T[t, 1]]
                    vc = V[T[t, 2]]
                    # the triangle's own box first: most of a leaf's triangles are farther
                    g = 0.0
                    for c in range(3):
                        lo_c = min(va[c], vb[c], vc[c])
                        hi_c = max(va[c], vb[c], vc[c])
                        pc = p0 if c == 0 else (p1 if c == 1 else p2)
                        e = max(lo_c - pc, 0.0, pc - hi_c)
                        g += e * e
                    if g > reach2:
                        continue
                    w0, w1, w2, c0, c1, c2 = closest_point_on_triangle(
                        va[0], va[1], va[2], vb[0], vb[1], vb[2], vc[0], vc[1], vc[2],
                        p0, p1, p2)
                    d2 = (c0 - p0) ** 2 + (c1 - p1) ** 2 + (c2 - p2) ** 2
                    if d2 > reach2:
                        continue
                    d = np.sqrt(d2)
                    if d < best - tie or (d <= best + tie and t < bt):
                        best = d
                        reach2 = (best + tie) ** 2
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
        dist[q] = best * best
        bary[q, 0] = u0
        bary[q, 1] = u1
        bary[q, 2] = u2
    return out, tri, dist, bary


@njit(cache=True, inline="always")
def _unit_normal(ax, ay, az, bx, by, bz, cx, cy, cz):  # pragma: no cover - compiled
    """The unit normal of the triangle ``abc`` (zeros for a degenerate one)."""
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = cx - ax, cy - ay, cz - az
    nx = uy * vz - uz * vy
    ny = uz * vx - ux * vz
    nz = ux * vy - uy * vx
    nn = np.sqrt(nx * nx + ny * ny + nz * nz)
    if nn > 0.0:
        return nx / nn, ny / nn, nz / nn
    return 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def _side(d, eps):  # pragma: no cover - compiled
    """-1, 0 or 1: a signed distance below ``eps`` in size counts as on the plane."""
    if d > eps:
        return 1
    if d < -eps:
        return -1
    return 0


@njit(cache=True)
def _interval(p, d, s):  # pragma: no cover - compiled
    """Where a triangle crosses the other's plane, along the planes' common line: its
    vertices' positions ``p`` (3,) along the line, signed distances ``d`` (3,) and sides
    ``s`` (3,) (not all of one side, not all 0); returns ``(lo, hi)`` (Möller 1997)."""
    # the vertex alone on its side (or the one off the plane): k; the others m1, m2
    if s[0] * s[1] > 0:
        k, m1, m2 = 2, 0, 1
    elif s[0] * s[2] > 0:
        k, m1, m2 = 1, 0, 2
    elif s[1] * s[2] > 0 or s[0] != 0:
        k, m1, m2 = 0, 1, 2
    elif s[1] != 0:
        k, m1, m2 = 1, 0, 2
    else:
        k, m1, m2 = 2, 0, 1
    t1 = p[m1] if s[m1] == 0 else p[k] + (p[m1] - p[k]) * d[k] / (d[k] - d[m1])
    t2 = p[m2] if s[m2] == 0 else p[k] + (p[m2] - p[k]) * d[k] / (d[k] - d[m2])
    if s[k] == 0:   # k on the plane too (two vertices on it): the edge between them
        t1 = p[k]
    return min(t1, t2), max(t1, t2)


@njit(cache=True)
def _coplanar_overlap(A, B, n, eps):  # pragma: no cover - compiled
    """Whether the coplanar triangles ``A`` and ``B`` (3, 3) with the unit normal ``n``
    overlap or come within ``eps``: no edge normal in the plane separates them (the
    separating axis test, exact for two convex polygons)."""
    for T in range(2):
        P = A if T == 0 else B
        for e in range(3):
            ex = P[(e + 1) % 3, 0] - P[e, 0]
            ey = P[(e + 1) % 3, 1] - P[e, 1]
            ez = P[(e + 1) % 3, 2] - P[e, 2]
            # the in-plane normal of the edge, n x e, unit
            ax = n[1] * ez - n[2] * ey
            ay = n[2] * ex - n[0] * ez
            az = n[0] * ey - n[1] * ex
            aa = np.sqrt(ax * ax + ay * ay + az * az)
            if aa == 0.0:
                continue
            ax, ay, az = ax / aa, ay / aa, az / aa
            lo_a, hi_a, lo_b, hi_b = np.inf, -np.inf, np.inf, -np.inf
            for k in range(3):
                qa = ax * A[k, 0] + ay * A[k, 1] + az * A[k, 2]
                qb = ax * B[k, 0] + ay * B[k, 1] + az * B[k, 2]
                lo_a, hi_a = min(lo_a, qa), max(hi_a, qa)
                lo_b, hi_b = min(lo_b, qb), max(hi_b, qb)
            if lo_a > hi_b + eps or lo_b > hi_a + eps:
                return False
    return True


@njit(cache=True)
def triangles_intersect(A, B, eps):  # pragma: no cover - compiled
    """Whether the triangles ``A`` and ``B`` (3, 3) (corners as rows, non-degenerate)
    intersect or come within ``eps`` of each other, coplanar ones included (they then
    overlap): Möller's interval test (*A fast triangle-triangle intersection test*, 1997),
    each plane's signed distances within ``eps`` counted as 0, and the separating axis test
    in the plane for coplanar pairs.  Meant for triangles that share no vertex."""
    work = np.empty((6, 3))
    sides = np.empty((2, 3), np.int64)
    return _intersect(A, B, eps, work, sides)


@njit(cache=True)
def _intersect(A, B, eps, work, sides):  # pragma: no cover - compiled
    """:func:`triangles_intersect` with its scratch arrays given (``work`` (6, 3) float,
    ``sides`` (2, 3) int: no allocation in the search's inner loop)."""
    na, nb, da, db, pa, pb = work[0], work[1], work[2], work[3], work[4], work[5]
    sa, sb = sides[0], sides[1]
    na[0], na[1], na[2] = _unit_normal(A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2],
                                       A[2, 0], A[2, 1], A[2, 2])
    nb[0], nb[1], nb[2] = _unit_normal(B[0, 0], B[0, 1], B[0, 2], B[1, 0], B[1, 1], B[1, 2],
                                       B[2, 0], B[2, 1], B[2, 2])
    for k in range(3):
        db[k] = (na[0] * (B[k, 0] - A[0, 0]) + na[1] * (B[k, 1] - A[0, 1])
                 + na[2] * (B[k, 2] - A[0, 2]))
        sb[k] = _side(db[k], eps)
    if (sb[0] > 0 and sb[1] > 0 and sb[2] > 0) or (sb[0] < 0 and sb[1] < 0 and sb[2] < 0):
        return False
    for k in range(3):
        da[k] = (nb[0] * (A[k, 0] - B[0, 0]) + nb[1] * (A[k, 1] - B[0, 1])
                 + nb[2] * (A[k, 2] - B[0, 2]))
        sa[k] = _side(da[k], eps)
    if (sa[0] > 0 and sa[1] > 0 and sa[2] > 0) or (sa[0] < 0 and sa[1] < 0 and sa[2] < 0):
        return False
    # the planes' common line
    lx = na[1] * nb[2] - na[2] * nb[1]
    ly = na[2] * nb[0] - na[0] * nb[2]
    lz = na[0] * nb[1] - na[1] * nb[0]
    ll = np.sqrt(lx * lx + ly * ly + lz * lz)
    if (sb[0] == 0 and sb[1] == 0 and sb[2] == 0) or (sa[0] == 0 and sa[1] == 0
                                                      and sa[2] == 0) or ll < 1e-12:
        return _coplanar_overlap(A, B, na, eps)
    lx, ly, lz = lx / ll, ly / ll, lz / ll
    for k in range(3):
        pa[k] = lx * A[k, 0] + ly * A[k, 1] + lz * A[k, 2]
        pb[k] = lx * B[k, 0] + ly * B[k, 1] + lz * B[k, 2]
    lo_a, hi_a = _interval(pa, da, sa)
    lo_b, hi_b = _interval(pb, db, sb)
    return not (lo_a > hi_b + eps or lo_b > hi_a + eps)


@njit(cache=True)
def _self_intersections(V, T, order, lo, hi, left, right, box, eps, limit
                        ):  # pragma: no cover - compiled
    """Pairs ``(i, j)``, ``i < j``, of triangles that share no vertex and intersect
    (:func:`triangles_intersect`), in order of ``i``: at most ``limit`` (the search stops
    there).  Each triangle's box, grown by ``eps``, descends the tree; only the triangles of
    the leaves it meets whose own boxes it meets are tested."""
    nt = T.shape[0]
    out = np.empty((limit, 2), np.int64)
    found = 0
    stack = np.empty(128, np.int64)
    A = np.empty((3, 3))
    B = np.empty((3, 3))
    work = np.empty((6, 3))
    sides = np.empty((2, 3), np.int64)
    blo = np.empty(3)
    bhi = np.empty(3)
    for i in range(nt):
        for k in range(3):
            for c in range(3):
                A[k, c] = V[T[i, k], c]
        for c in range(3):
            blo[c] = min(A[0, c], A[1, c], A[2, c]) - eps
            bhi[c] = max(A[0, c], A[1, c], A[2, c]) + eps
        top = 1
        stack[0] = 0
        while top > 0:
            top -= 1
            node = stack[top]
            if (box[node, 0, 0] > bhi[0] or box[node, 1, 0] < blo[0]
                    or box[node, 0, 1] > bhi[1] or box[node, 1, 1] < blo[1]
                    or box[node, 0, 2] > bhi[2] or box[node, 1, 2] < blo[2]):
                continue
            if left[node] >= 0:
                stack[top] = left[node]
                stack[top + 1] = right[node]
                top += 2
                continue
            for r in range(lo[node], hi[node]):
                j = order[r]
                if j <= i:
                    continue
                shared = False
                for a in range(3):
                    for b in range(3):
                        if T[i, a] == T[j, b]:
                            shared = True
                if shared:
                    continue
                apart = False
                for c in range(3):
                    x0 = V[T[j, 0], c]
                    x1 = V[T[j, 1], c]
                    x2 = V[T[j, 2], c]
                    if min(x0, x1, x2) > bhi[c] or max(x0, x1, x2) < blo[c]:
                        apart = True
                if apart:
                    continue
                for k in range(3):
                    for c in range(3):
                        B[k, c] = V[T[j, k], c]
                if _intersect(A, B, eps, work, sides):
                    out[found, 0] = i
                    out[found, 1] = j
                    found += 1
                    if found == limit:
                        return out
    return out[:found].copy()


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
        # the rounding of a distance computed from the vertices' coordinates
        self._tie = TIE_ULPS * float(np.finfo(np.float64).eps) * float(
            np.abs(self.vertices).max(initial=0.0))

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
            The triangle each lies on: of several equally close to rounding (a point on an
            edge or a vertex, or beyond a convex crease) the one of the lowest index, a
            choice that does not depend on the mesh's place or orientation in space.
        distance : (m,) float
            The distances |x - points|.
        barycentric : (m, 3) float
            Only with ``barycentric=True``: ``points = Σ_k b_k V[triangles[triangle, k]]``,
            with exact zeros for the vertices off the closest feature (an edge: one zero, a
            vertex: two).
        """
        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        p, t, d2, b = _query(x, self.vertices, self.triangles, self.order, *self._nodes,
                             self._tie)
        return (p, t, np.sqrt(d2), b) if barycentric else (p, t, np.sqrt(d2))

    def self_intersections(self, *, eps: float, limit: int = 5) -> np.ndarray:
        """Pairs of triangles that share no vertex yet intersect or come within ``eps`` of
        each other (coplanar overlaps included).

        Parameters
        ----------
        eps : float
            Distances up to this count as contact (the coordinates' units; >= 0).
        limit : int
            The search stops after this many pairs.

        Returns
        -------
        (k, 2) int64
            ``(i, j)`` with ``i < j``, in order of ``i``; empty for an embedded mesh.

        Notes
        -----
        Triangles sharing a vertex or an edge are neighbours and are not tested (two
        triangles folded flat across their common edge are refused by
        :func:`sphcvt.surfaces.mesh.validate_mesh`; a neighbour crossing at a shared vertex
        alone is not found).  Each triangle's box walks the tree;
        about a dozen neighbours' boxes meet it on a fine mesh, so the cost is about one
        closest-point query per triangle.
        """
        from .._validate import positive_int

        limit = positive_int(limit, name="limit")
        eps = float(eps)
        if not (np.isfinite(eps) and eps >= 0):
            from ..errors import InputError

            raise InputError(f"eps must be a finite number >= 0, got {eps}")
        return _self_intersections(self.vertices, self.triangles, self.order, *self._nodes,
                                   eps, limit)
