"""Compiled (numba) closest-point projections and area Jacobians of the analytic surfaces.

Imported on first use by :mod:`sphcvt.surfaces.torus` and :mod:`sphcvt.surfaces.developable`
(so that ``import sphcvt`` loads no numba).  The map ``x -> y`` of a node of the inscribed
triangulation to its closest point on the surface has the area Jacobian
``J = |n_T · n(y)| / ((1 + t κ1)(1 + t κ2))``, ``t = (x - y)·n(y)``, κ the principal
curvatures (positive where the surface bends away from n): the parallel surface at distance t
has the area element ``(1 + t κ1)(1 + t κ2) dA`` and meets the triangle's plane at the angle
whose cosine is ``n_T · n``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["torus_project", "torus_map", "parabola_roots", "patch_project", "patch_map"]


# --------------------------------------------------------------------------- the torus
@njit(cache=True, inline="always")
def _torus_closest(x0, x1, x2, R, r):  # pragma: no cover - compiled
    """The paper's proj of one point: ``(y, n, t, rho)`` -- closest point, outward normal,
    signed distance ``(x - y)·n`` and distance of y from the axis; NaN where undefined."""
    d = np.sqrt(x0 * x0 + x1 * x1)
    nan = np.nan
    if not d > 0.0:
        return nan, nan, nan, nan, nan, nan, nan, nan
    c0 = R * x0 / d
    c1 = R * x1 / d
    w0 = x0 - c0
    w1 = x1 - c1
    w2 = x2
    dw = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if not dw > 0.0:
        return nan, nan, nan, nan, nan, nan, nan, nan
    n0 = w0 / dw
    n1 = w1 / dw
    n2 = w2 / dw
    y0 = c0 + r * n0
    y1 = c1 + r * n1
    return y0, y1, r * n2, n0, n1, n2, dw - r, np.sqrt(y0 * y0 + y1 * y1)


@njit(cache=True)
def torus_project(x, R, r):  # pragma: no cover - compiled
    out = np.empty_like(x)
    for k in range(x.shape[0]):
        y0, y1, y2, _, _, _, _, _ = _torus_closest(x[k, 0], x[k, 1], x[k, 2], R, r)
        out[k, 0] = y0
        out[k, 1] = y1
        out[k, 2] = y2
    return out


@njit(cache=True)
def torus_map(x, nrm, R, r):  # pragma: no cover - compiled
    """Closest points (m, q, 3) of nodes x (m, q, 3) of flat triangles with normals nrm (m, 3)
    and the area Jacobians (m, q) of the projection."""
    m, q, _ = x.shape
    y = np.empty((m, q, 3))
    J = np.empty((m, q))
    for a in range(m):
        for b in range(q):
            y0, y1, y2, n0, n1, n2, t, rho = _torus_closest(x[a, b, 0], x[a, b, 1], x[a, b, 2], R, r)
            y[a, b, 0] = y0
            y[a, b, 1] = y1
            y[a, b, 2] = y2
            k2 = (rho - R) / (r * rho)
            J[a, b] = abs(nrm[a, 0] * n0 + nrm[a, 1] * n1 + nrm[a, 2] * n2) / (
                (1.0 + t / r) * (1.0 + t * k2))
    return y, J



# --------------------------------------------------------------------------- the developable patch
@njit(cache=True, inline="always")
def _cubic_roots(x, z):  # pragma: no cover - compiled
    """Real roots of ``X^3 + p X + q`` with ``p = (2 z + 1)/2``, ``q = -x/2`` (NaN where
    missing), each polished by two Newton steps."""
    p = 0.5 * (2.0 * z + 1.0)
    q = -0.5 * x
    disc = (0.5 * q) ** 2 + (p / 3.0) ** 3
    r0 = np.nan
    r1 = np.nan
    r2 = np.nan
    if disc >= 0.0:
        sq = np.sqrt(disc)
        r0 = np.cbrt(-0.5 * q + sq) + np.cbrt(-0.5 * q - sq)
    else:
        m = 2.0 * np.sqrt(-p / 3.0)
        arg = min(1.0, max(-1.0, 3.0 * q / (p * m)))
        phi = np.arccos(arg) / 3.0
        r0 = m * np.cos(phi)
        r1 = m * np.cos(phi - 2.0 * np.pi / 3.0)
        r2 = m * np.cos(phi - 4.0 * np.pi / 3.0)
    out0 = r0
    out1 = r1
    out2 = r2
    for _ in range(2):
        if out0 == out0:
            d = 3.0 * out0 * out0 + p
            if d != 0.0:
                out0 -= (out0 * out0 * out0 + p * out0 + q) / d
        if out1 == out1:
            d = 3.0 * out1 * out1 + p
            if d != 0.0:
                out1 -= (out1 * out1 * out1 + p * out1 + q) / d
        if out2 == out2:
            d = 3.0 * out2 * out2 + p
            if d != 0.0:
                out2 -= (out2 * out2 * out2 + p * out2 + q) / d
    return out0, out1, out2


@njit(cache=True, inline="always")
def _closest_x(x, z):  # pragma: no cover - compiled
    """The closest X in [-1/2, 1/2] to ``(x, z)`` on the parabola ``Z = -X^2`` (the roots of
    the cubic in the interval and the two ends), and the unconstrained closest X."""
    r0, r1, r2 = _cubic_roots(x, z)
    best = np.inf
    X = 0.0
    bfree = np.inf
    Xf = 0.0
    for c in (r0, r1, r2, -0.5, 0.5):
        if c != c:
            continue
        d = (c - x) ** 2 + (c * c + z) ** 2
        if abs(c) <= 0.5 and d < best:
            best = d
            X = c
    for c in (r0, r1, r2):
        if c != c:
            continue
        d = (c - x) ** 2 + (c * c + z) ** 2
        if d < bfree:
            bfree = d
            Xf = c
    return X, Xf


@njit(cache=True)
def parabola_roots(x, z):  # pragma: no cover - compiled
    out = np.empty((x.shape[0], 3))
    for k in range(x.shape[0]):
        out[k, 0], out[k, 1], out[k, 2] = _cubic_roots(x[k], z[k])
    return out


@njit(cache=True)
def patch_project(P):  # pragma: no cover - compiled
    """Closest points of the patch (m, 3) and the unconstrained closest x (m,)."""
    m = P.shape[0]
    out = np.empty((m, 3))
    free = np.empty(m)
    for k in range(m):
        X, Xf = _closest_x(P[k, 0], P[k, 2])
        out[k, 0] = X
        out[k, 1] = min(0.5, max(-0.5, P[k, 1]))
        out[k, 2] = -X * X
        free[k] = Xf
    return out, free


@njit(cache=True)
def patch_map(x, nrm):  # pragma: no cover - compiled
    """Closest points (m, q, 3) of nodes x (m, q, 3) of flat triangles with normals nrm (m, 3)
    and the area Jacobians ``|n_T·n| / (1 + t κ)`` (m, q)."""
    m, q, _ = x.shape
    y = np.empty((m, q, 3))
    J = np.empty((m, q))
    for a in range(m):
        for b in range(q):
            X, _ = _closest_x(x[a, b, 0], x[a, b, 2])
            Y = min(0.5, max(-0.5, x[a, b, 1]))
            y[a, b, 0] = X
            y[a, b, 1] = Y
            y[a, b, 2] = -X * X
            s = 1.0 / np.sqrt(1.0 + 4.0 * X * X)
            n0 = 2.0 * X * s
            n2 = s
            t = (x[a, b, 0] - X) * n0 + (x[a, b, 2] + X * X) * n2
            kappa = 2.0 * s * s * s
            J[a, b] = abs(nrm[a, 0] * n0 + nrm[a, 2] * n2) / (1.0 + t * kappa)
    return y, J


