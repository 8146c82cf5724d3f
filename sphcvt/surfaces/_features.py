"""Vectors at points on a surface's features (edges, corners): the one rule for their motion.

A point held on an edge of a polygon's boundary or of a triangle mesh's crease can move only
along that edge: the velocity of a retraction that folds points onto the edge, and the part
of a gradient that moves a generator held there, are the vectors' components along the edge
line.  At a corner (a vertex) nothing moves.
"""

from __future__ import annotations

import numpy as np

from .._vectors import unit_rows

__all__ = ["along_edges"]


def along_edges(vectors: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The components of ``vectors`` along the lines through ``a`` and ``b``.

    Parameters
    ----------
    vectors : (m, dim) float
        Vectors at points on the edges.
    a, b : (m, dim) float
        The edges' end points (distinct).

    Returns
    -------
    (m, dim) float
        ``(v·e) e`` with ``e = (b - a) / |b - a|``.
    """
    e = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    unit_rows(e, out=e)
    return np.einsum("ij,ij->i", np.asarray(vectors, dtype=float), e)[:, None] * e
