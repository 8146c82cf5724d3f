"""Row-wise vector helpers shared by every layer (no dependencies inside the package)."""

from __future__ import annotations

import numpy as np

__all__ = ["unit_rows", "row_norms", "power_of_two_scale", "reject_normal", "tangent_frame"]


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


def reject_normal(vectors, normals: np.ndarray) -> np.ndarray:
    """``v - (v·n) n`` row-wise: the vectors' parts in the planes of the unit normals.

    Parameters
    ----------
    vectors : (m, d) float
        Vectors (any shape the normals have).
    normals : (m, d) float
        Unit normals.

    Returns
    -------
    (m, d) float64
        A new array.
    """
    v = np.asarray(vectors, dtype=float)
    return v - np.einsum("ij,ij->i", v, normals)[:, None] * normals


def tangent_frame(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangent vectors ``(e1, e2)`` of unit normals, with ``(e1, e2, n)``
    right-handed: ``e1 = n x h / |n x h|`` for the helper axis ``h = x`` (``y`` where
    ``|n_x| >= 0.9``), ``e2 = n x e1``.

    Parameters
    ----------
    normals : (m, 3) float
        Unit normals; a zero row gives zero tangents (not NaN).

    Returns
    -------
    e1, e2 : (m, 3) float64
    """
    n = np.asarray(normals, dtype=float)
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(n, helper)
    e1 /= np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-300)
    return e1, np.cross(n, e1)


def row_norms(x) -> np.ndarray:
    """``|x|`` along the last axis, without overflow or underflow.

    Rows whose sum of squares would leave the doubles (norms beyond ~1e145 or below ~1e-145:
    points scaled by 1e200 had read as the origin) are divided by their largest coordinate
    first.

    Parameters
    ----------
    x : (..., d) float

    Returns
    -------
    (...) float64
        0 for a zero row.
    """
    x = np.asarray(x, dtype=float)
    n2 = np.einsum("...i,...i->...", x, x)
    out = np.sqrt(n2)
    far = ~((n2 > 1e-290) & (n2 < 1e290))
    if far.any():
        xf = x[far]
        m = np.abs(xf).max(axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = xf / m[..., None]
            out[far] = np.where(m > 0, m * np.sqrt(np.einsum("...i,...i->...", u, u)), 0.0)
    return out


def power_of_two_scale(top: float) -> float:
    """The power of two ``c = 2^-k`` with ``c * top`` in ``[1/2, 1)``; 1 for ``top`` zero or
    not finite.

    Multiplying by ``c`` is exact, so quantities brought to order one this way (a density's
    scale of 1e+-200 in gradient differences or line-search slopes) give the same ratios,
    bit for bit, as the unscaled ones wherever those did not over- or underflow.
    """
    top = abs(float(top))
    if not (np.isfinite(top) and top > 0.0):
        return 1.0
    return float(np.ldexp(1.0, -int(np.frexp(top)[1])))
