"""Compiled loops of :mod:`sphcvt.grids.regions`: planar point-in-polygon (even-odd rule, edges
bucketed in horizontal slabs) and the first crossing of two non-adjacent segments (sweep over
x).  numba is imported on first use."""

from __future__ import annotations

import numpy as np

_KERNELS = {}


def _jit():
    if _KERNELS:
        return _KERNELS
    import numba

    @numba.njit(cache=True)
    def pip(px, py, ex0, ey0, ex1, ey1, slab_ptr, slab_edges, y0, dy, nslab):
        m = len(px)
        out = np.zeros(m, dtype=np.bool_)
        for i in range(m):
            x, y = px[i], py[i]
            s = int((y - y0) / dy)
            if s < 0:
                s = 0
            if s >= nslab:
                s = nslab - 1
            inside = False
            for k in range(slab_ptr[s], slab_ptr[s + 1]):
                e = slab_edges[k]
                ya, yb = ey0[e], ey1[e]
                if (ya > y) != (yb > y):
                    xc = ex0[e] + (y - ya) * (ex1[e] - ex0[e]) / (yb - ya)
                    if x < xc:
                        inside = not inside
            out[i] = inside
        return out

    @numba.njit(cache=True)
    def first_cross(s, rid, loc, size, order):
        n = len(order)
        for ii in range(n):
            i = order[ii]
            xi0 = min(s[i, 0], s[i, 2])
            xi1 = max(s[i, 0], s[i, 2])
            yi0 = min(s[i, 1], s[i, 3])
            yi1 = max(s[i, 1], s[i, 3])
            for jj in range(ii + 1, n):
                j = order[jj]
                if min(s[j, 0], s[j, 2]) > xi1:
                    break
                if max(s[j, 1], s[j, 3]) < yi0 or min(s[j, 1], s[j, 3]) > yi1:
                    continue
                if rid[i] == rid[j]:
                    d = abs(loc[i] - loc[j])
                    if d <= 1 or d == size[i] - 1:
                        continue  # adjacent sides share a vertex
                ax, ay, bx, by = s[i, 0], s[i, 1], s[i, 2], s[i, 3]
                cx, cy, dx, dy = s[j, 0], s[j, 1], s[j, 2], s[j, 3]
                d1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
                d2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
                d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
                d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
                if d1 * d2 < 0 and d3 * d4 < 0:
                    return i, j
        return -1, -1

    _KERNELS["pip"] = pip
    _KERNELS["first_cross"] = first_cross
    return _KERNELS


def points_in_rings(x: np.ndarray, y: np.ndarray, rings) -> np.ndarray:
    """Even-odd rule over closed rings (each ``(k, 2)``, first vertex repeated), ``(m,)`` bool."""
    k = _jit()
    segs = np.concatenate([np.concatenate([r[:-1], r[1:]], axis=1) for r in rings])
    ey0, ey1 = segs[:, 1], segs[:, 3]
    lo, hi = float(min(ey0.min(), ey1.min())), float(max(ey0.max(), ey1.max()))
    nslab = int(np.clip(len(segs) // 4, 1, 4096))
    dy = max((hi - lo) / nslab, 1e-12)
    s0 = np.clip(((np.minimum(ey0, ey1) - lo) / dy).astype(np.int64), 0, nslab - 1)
    s1 = np.clip(((np.maximum(ey0, ey1) - lo) / dy).astype(np.int64), 0, nslab - 1)
    counts = s1 - s0 + 1
    edge_of = np.repeat(np.arange(len(segs)), counts)
    slab_of = np.repeat(s0, counts) + (np.arange(counts.sum()) - np.repeat(np.cumsum(counts)
                                                                           - counts, counts))
    order = np.argsort(slab_of, kind="stable")
    slab_edges = edge_of[order].astype(np.int64)
    slab_ptr = np.concatenate([[0], np.cumsum(np.bincount(slab_of, minlength=nslab))]).astype(np.int64)
    return k["pip"](np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(y, dtype=float),
                    segs[:, 0].copy(), ey0.copy(), segs[:, 2].copy(), ey1.copy(), slab_ptr,
                    slab_edges, lo, dy, nslab)


def first_crossing(segs: np.ndarray, rid: np.ndarray, loc: np.ndarray, size: np.ndarray):
    """Indices of two crossing non-adjacent segments ``(x0, y0, x1, y1)``, or None."""
    k = _jit()
    order = np.argsort(np.minimum(segs[:, 0], segs[:, 2]), kind="stable").astype(np.int64)
    i, j = k["first_cross"](np.ascontiguousarray(segs, dtype=float), rid.astype(np.int64),
                            loc.astype(np.int64), size.astype(np.int64), order)
    return None if i < 0 else (int(i), int(j))
