"""Row-wise vector helpers shared by every layer (no dependencies inside the package)."""

from __future__ import annotations

import numpy as np

__all__ = ["unit_rows"]


def unit_rows(x: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
    """``x / |x|`` along the last axis (numpy's :func:`numpy.linalg.norm`).

    Parameters
    ----------
    x : (..., d) float
        Vectors; a zero row gives NaN (0 / 0), as the division does.
    out : (..., d) float64, optional
        Where to write the result (``x`` itself for an in-place normalisation).

    Returns
    -------
    (..., d) float64
    """
    x = np.asarray(x, dtype=float)
    return np.divide(x, np.linalg.norm(x, axis=-1, keepdims=True), out=out)
