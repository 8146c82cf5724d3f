"""Compiled (numba) evaluation of the built-in cell widths' SCVT densities ``(h_min / h)^4``.

A variable-resolution grid's density is evaluated at millions of points per evaluation
(generators, Voronoi vertices, quadrature nodes); through numpy (xyz -> lon/lat -> distance ->
width -> ρ) that costs about 0.9 µs a point and dominated the evaluation.  The widths built by
:func:`~sphcvt.grids.resolution.refined_circle` and
:func:`~sphcvt.grids.resolution.from_lonlat_grid` carry a ``kernel`` description, and
:meth:`~sphcvt.grids.resolution.CellWidth.density` gives the density a ``fast`` evaluator that
runs these loops instead -- the same formulas, evaluated directly on Cartesian points.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["circle_density", "grid_density", "fast_density"]


@njit(cache=True)
def circle_density(x, c, radius_km, fine, coarse, w, rkm, h_min):  # pragma: no cover
    """ρ of :func:`~sphcvt.grids.resolution.refined_circle` at points ``x (m, 3)`` (any
    radius): ``h = fine + (coarse - fine) (1 + tanh(4 s / w - 2)) / 2``, ``s`` the great-circle
    distance (km) to the centre ``c`` (unit vector) minus ``radius_km``."""
    m = x.shape[0]
    out = np.empty(m)
    for i in range(m):
        x0 = x[i, 0]
        x1 = x[i, 1]
        x2 = x[i, 2]
        nx = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        x0 /= nx
        x1 /= nx
        x2 /= nx
        k0 = x1 * c[2] - x2 * c[1]
        k1 = x2 * c[0] - x0 * c[2]
        k2 = x0 * c[1] - x1 * c[0]
        ang = np.arctan2(np.sqrt(k0 * k0 + k1 * k1 + k2 * k2), x0 * c[0] + x1 * c[1] + x2 * c[2])
        s = rkm * ang - radius_km
        h = fine + (coarse - fine) * 0.5 * (1.0 + np.tanh(4.0 * s / w - 2.0))
        r = h_min / h
        r2 = r * r
        out[i] = r2 * r2
    return out


@njit(cache=True)
def grid_density(x, glon, glat, gw, h_min):  # pragma: no cover - compiled
    """ρ of a lon/lat tensor grid of widths (km), interpolated bilinearly (periodic in lon,
    clamped in lat) exactly as :func:`sphcvt.density.interp_lonlat`."""
    m = x.shape[0]
    nlon = glon.shape[0]
    nlat = glat.shape[0]
    out = np.empty(m)
    deg = 180.0 / np.pi
    for i in range(m):
        lon = np.arctan2(x[i, 1], x[i, 0]) * deg
        lat = np.arctan2(x[i, 2], np.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1])) * deg
        lq = (lon - glon[0]) % 360.0 + glon[0]
        # column: the last interval wraps to glon[0] + 360
        lo = 0
        hi = nlon  # search in the extended axis of nlon + 1 entries
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if glon[mid] <= lq:
                lo = mid
            else:
                hi = mid
        a = glon[lo]
        b = glon[lo + 1] if lo + 1 < nlon else glon[0] + 360.0
        fx = (lq - a) / (b - a)
        fx = min(max(fx, 0.0), 1.0)
        c0 = lo
        c1 = lo + 1 if lo + 1 < nlon else 0
        latq = min(max(lat, glat[0]), glat[nlat - 1])
        lo = 0
        hi = nlat - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if glat[mid] <= latq:
                lo = mid
            else:
                hi = mid
        fy = (latq - glat[lo]) / (glat[lo + 1] - glat[lo])
        v00 = gw[lo, c0]
        v01 = gw[lo, c1]
        v10 = gw[lo + 1, c0]
        v11 = gw[lo + 1, c1]
        h = (1 - fy) * ((1 - fx) * v00 + fx * v01) + fy * ((1 - fx) * v10 + fx * v11)
        r = h_min / h
        r2 = r * r
        out[i] = r2 * r2
    return out


def fast_density(kernel: tuple, h_min: float):
    """A ``fast(x) -> ρ`` evaluator for a width's ``kernel`` description (None if unknown)."""
    kind = kernel[0]
    if kind == "circle":
        c, radius_km, fine, coarse, w, rkm = kernel[1:]
        c = np.ascontiguousarray(c, dtype=np.float64)
        return lambda x: circle_density(np.ascontiguousarray(x, dtype=np.float64), c,
                                        radius_km, fine, coarse, w, rkm, h_min)
    if kind == "grid":
        glon, glat, gw = (np.ascontiguousarray(a, dtype=np.float64) for a in kernel[1:])
        return lambda x: grid_density(np.ascontiguousarray(x, dtype=np.float64), glon, glat,
                                      gw, h_min)
    return None
