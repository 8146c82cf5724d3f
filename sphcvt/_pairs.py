"""Pairs of close points, bounded for repeated points.

A KD-tree's ``query_pairs`` lists every pair closer than ``r``: a point repeated ``k`` times
gives ``k (k - 1) / 2`` pairs -- 2e8 pairs, 10 GB and minutes for 20,000 copies of one row in a
points file (the fuzz audit, stop 36).  :func:`close_pairs` joins each exact copy to the first
point at its place instead (``k - 1`` pairs) and searches the distinct places alone, so its
output is at most linear in the copies.  Telling whether there are exact copies at all costs a
hash of the coordinates' bits and one sort (about 70 ms for 10^6 points, against 0.8 s for the
tree's search).
"""

from __future__ import annotations

import numpy as np

__all__ = ["exact_copies", "close_pairs"]

_MIX = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xC2B2AE3D27D4EB4F),
        np.uint64(0x165667B19E3779F9))


def exact_copies(points) -> np.ndarray | None:
    """For each point, the lowest index of a point at exactly the same place (itself for the
    first copy), or None when every point is at a place of its own.

    Parameters
    ----------
    points : (n, d) array_like of float
        Finite coordinates (``-0.0`` and ``0.0`` are the same place).

    Returns
    -------
    (n,) int64 or None
    """
    P = np.ascontiguousarray(points, dtype=np.float64) + 0.0   # -0.0 -> 0.0
    if P.ndim != 2 or len(P) < 2:
        return None
    bits = P.view(np.uint64)
    h = np.zeros(len(P), dtype=np.uint64)
    for c in range(P.shape[1]):
        h ^= bits[:, c] * _MIX[c % 3] + np.uint64(c)
    s = np.sort(h)
    if not (s[1:] == s[:-1]).any():
        return None
    _, first, inverse = np.unique(P, axis=0, return_index=True, return_inverse=True)
    target = first[inverse.ravel()].astype(np.int64)
    return None if (target == np.arange(len(P))).all() else target   # a hash collision


def close_pairs(points, r: float, *, p: float = 2.0) -> np.ndarray:
    """Pairs ``(i, j)``, ``i < j``, of points at most ``r`` apart (the ``p``-norm), in
    lexicographic order: every pair of distinct places, and each exact copy of a point with
    the first point at its place only (not with the other copies, nor with the first copy's
    neighbours).

    Parameters
    ----------
    points : (n, d) array_like of float
    r : float
        Distance bound (the coordinates' units).
    p : float
        Minkowski norm of the distance (``numpy.inf`` the largest coordinate difference).

    Returns
    -------
    (m, 2) int64
    """
    from scipy.spatial import cKDTree

    P = np.ascontiguousarray(points, dtype=np.float64)
    first = exact_copies(P)
    if first is None:
        pairs = cKDTree(P).query_pairs(r, p=p, output_type="ndarray").reshape(-1, 2)
    else:
        reps = np.flatnonzero(first == np.arange(len(P)))
        among = cKDTree(P[reps]).query_pairs(r, p=p, output_type="ndarray").reshape(-1, 2)
        copies = np.flatnonzero(first != np.arange(len(P)))
        pairs = np.concatenate([reps[among], np.stack([first[copies], copies], axis=1)])
    pairs = np.sort(pairs.astype(np.int64), axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
