"""A spatially coherent order of generators (Morton / Z-order keys).

Compiled loops over triangles, edges and pieces gather point and vertex data; in a spatially
coherent order these gathers hit the cache (about 3x faster moments at a million cells).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["spatial_order"]


@njit(cache=True)
def _morton_keys(x, lo, hi):  # pragma: no cover - compiled
    """63-bit Morton keys of points in the box [lo, hi] (21 bits per coordinate, 2 or 3
    coordinates)."""
    n, dim = x.shape
    keys = np.empty(n, np.int64)
    scale = float((1 << 21) - 1)
    q = np.zeros(3, np.int64)
    for i in range(n):
        for c in range(dim):
            span = hi[c] - lo[c]
            f = (x[i, c] - lo[c]) / span if span > 0 else 0.0
            f = min(max(f, 0.0), 1.0)
            q[c] = int(f * scale)
        key = 0
        for b in range(20, -1, -1):
            for c in range(dim):
                key = (key << 1) | ((q[c] >> b) & 1)
        keys[i] = key
    return keys


def spatial_order(points: np.ndarray, lo=None, hi=None) -> np.ndarray:
    """A permutation putting nearby points next to each other (Morton order), ``(n,)``.

    Parameters
    ----------
    points : (n, dim) float
        Points, dim 2 or 3.
    lo, hi : (dim,) float, optional
        A box holding the points (default: the unit sphere's box [-1, 1]^dim after scaling
        each point to unit length for 3-D points; the bounding box of the points otherwise).
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if lo is None or hi is None:
        if pts.shape[1] == 3:
            pts = pts / np.sqrt(np.einsum("ij,ij->i", pts, pts))[:, None]
            lo, hi = np.full(3, -1.0), np.full(3, 1.0)
        else:
            lo, hi = pts.min(axis=0), pts.max(axis=0)
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    return np.argsort(_morton_keys(pts, lo, hi), kind="stable")
