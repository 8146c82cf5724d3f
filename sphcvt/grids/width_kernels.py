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

__all__ = ["circle_density", "circle_table", "circle_density_tabulated", "grid_density",
           "uniform_inverse_step", "fast_density", "CIRCLE_TABLE_NODES_PER_WIDTH"]

#: nodes per transition width ``w`` of the tabulated circle density (cubic interpolation in the
#: chord to the centre): measured relative error 3e-14 - 3e-13 against :func:`circle_density`
#: on 10^6 random points in and around the transition (60-15 km, 30-120 km, 3-60 km, 1-30 km,
#: a 15,000 km cap; 8192 nodes gave up to 1.3e-12), 12-14 ns a point against 44-52 ns (the
#: arctangent and tanh of every point); the 60-15 km table has 197,642 nodes (1.6 MB)
CIRCLE_TABLE_NODES_PER_WIDTH = 16384
#: the most nodes a table may have (16 MB); a longer one is evaluated by the formula
_CIRCLE_TABLE_MAX_NODES = 1 << 21
#: ``|4 s / w - 2|`` beyond which ``tanh`` is ±1 in double precision (from 19.1 on): the
#: table spans ``s`` in ``[-5 w, 6 w]`` and the width is ``fine`` / ``coarse`` outside
_TANH_SATURATED = 22.0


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


def circle_table(c, radius_km: float, fine: float, coarse: float, w: float, rkm: float,
                 h_min: float) -> tuple | None:
    """A table of :func:`circle_density` against the chord ``v = |x̂ - c|`` to the centre.

    The width's ``tanh`` profile varies only for ``s`` in ``[-5 w, 6 w]`` (beyond it ``tanh``
    is ±1 in double precision), so ρ is tabulated there at ``CIRCLE_TABLE_NODES_PER_WIDTH``
    nodes per ``w``, by the formula itself (:func:`circle_density` at points at those chords),
    and is ``ρ(centre)`` / ``ρ(antipode)`` inside / outside the band.  ρ is smooth in ``v``
    on ``[0, 2)`` (``angle = 2 asin(v / 2)``), so cubic interpolation converges at ``O(dv^4)``
    even when the band reaches the centre (where ρ has a cone point: one-sided stencils).

    Returns
    -------
    (v_lo, dv, table, rho_in, rho_out) or None
        None when the band reaches within ~6° of the antipode (where ``v`` is a singular
        coordinate) or would need more than 2^21 nodes: evaluate :func:`circle_density`.
    """
    c = np.ascontiguousarray(c, dtype=np.float64)
    a_lo = max(0.0, (radius_km - 5.0 * w) / rkm)
    a_hi = (radius_km + 6.0 * w) / rkm
    if a_hi >= np.pi or np.cos(a_hi / 2.0) < 0.05:
        return None
    v_lo, v_hi = 2.0 * np.sin(a_lo / 2.0), 2.0 * np.sin(a_hi / 2.0)
    # d(angle)/dv = 1 / cos(angle / 2) grows outward: the spacing is set at the band's far end
    dv = (w / rkm) / CIRCLE_TABLE_NODES_PER_WIDTH * np.cos(a_hi / 2.0)
    n = max(3, int(np.ceil((v_hi - v_lo) / dv)))
    if n + 1 > _CIRCLE_TABLE_MAX_NODES:
        return None
    ang = 2.0 * np.arcsin(np.minimum((v_lo + np.arange(n + 1) * dv) / 2.0, 1.0))
    t = np.cross(c, [0.3, 0.5, 0.8] if abs(c[2]) < 0.9 else [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    nodes = np.cos(ang)[:, None] * c + np.sin(ang)[:, None] * t
    table = circle_density(nodes, c, radius_km, fine, coarse, w, rkm, h_min)
    ends = circle_density(np.stack([c, -c]), c, radius_km, fine, coarse, w, rkm, h_min)
    return float(v_lo), float(dv), table, float(ends[0]), float(ends[1])


@njit(cache=True)
def circle_density_tabulated(x, c, v_lo, dv, table, rho_in, rho_out):  # pragma: no cover
    """:func:`circle_density` at points ``x (m, 3)`` from :func:`circle_table`'s table:
    cubic Lagrange interpolation in the chord to the centre, one-sided at the table's ends."""
    m = x.shape[0]
    out = np.empty(m)
    n = table.shape[0] - 1
    inv = 1.0 / dv
    for i in range(m):
        x0 = x[i, 0]
        x1 = x[i, 1]
        x2 = x[i, 2]
        r = 1.0 / np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        d0 = x0 * r - c[0]
        d1 = x1 * r - c[1]
        d2 = x2 * r - c[2]
        q = (np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - v_lo) * inv
        if q < 0.0:
            out[i] = rho_in
        elif q >= n:
            out[i] = rho_out
        else:
            j = min(max(int(q) - 1, 0), n - 3)
            f = q - j
            f1 = f - 1.0
            f2 = f - 2.0
            f3 = f - 3.0
            # the Lagrange basis on the nodes j, j+1, j+2, j+3 (at 0, 1, 2, 3)
            out[i] = (-(1.0 / 6.0) * f1 * f2 * f3 * table[j] + 0.5 * f * f2 * f3 * table[j + 1]
                      - 0.5 * f * f1 * f3 * table[j + 2] + (1.0 / 6.0) * f * f1 * f2 * table[j + 3])
    return out


@njit(cache=True)
def _interval(axis, n_top, q, inv_step):  # pragma: no cover - compiled
    """The largest ``k`` in ``[0, n_top]`` with ``axis[k] <= q`` (0 when there is none), as a
    binary search finds it; on a (nearly) uniform axis (``inv_step > 0``: every node within
    half a step of ``axis[0] + k step``) from the first guess ``(q - axis[0]) / step``,
    corrected by at most a step or two."""
    if inv_step > 0.0:
        k = int((q - axis[0]) * inv_step)
        k = min(max(k, 0), n_top)
        while k > 0 and axis[k] > q:
            k -= 1
        while k < n_top and axis[k + 1] <= q:
            k += 1
        return k
    lo = 0
    hi = n_top + 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if axis[mid] <= q:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True)
def grid_density(x, glon, glat, gw, h_min, inv_dlon=0.0, inv_dlat=0.0):  # pragma: no cover
    """ρ of a lon/lat tensor grid of widths (km), interpolated bilinearly (periodic in lon,
    clamped in lat) exactly as :func:`sphcvt.density.interp_lonlat`; ``inv_dlon`` /
    ``inv_dlat`` > 0 (:func:`uniform_inverse_step`) find the cell without a binary search."""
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
        lo = _interval(glon, nlon - 1, lq, inv_dlon)
        a = glon[lo]
        b = glon[lo + 1] if lo + 1 < nlon else glon[0] + 360.0
        fx = (lq - a) / (b - a)
        fx = min(max(fx, 0.0), 1.0)
        c0 = lo
        c1 = lo + 1 if lo + 1 < nlon else 0
        latq = min(max(lat, glat[0]), glat[nlat - 1])
        lo = _interval(glat, nlat - 2, latq, inv_dlat)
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


def uniform_inverse_step(axis: np.ndarray) -> float:
    """``1 / step`` of an increasing axis whose every node lies within half a step of
    ``axis[0] + k step`` (``step`` the mean spacing); 0.0 for any other axis."""
    if len(axis) < 2:
        return 0.0
    step = (axis[-1] - axis[0]) / (len(axis) - 1)
    if not step > 0.0:
        return 0.0
    k = np.arange(len(axis))
    if np.max(np.abs(axis - (axis[0] + k * step))) > 0.5 * step:
        return 0.0
    return float(1.0 / step)


def fast_density(kernel: tuple, h_min: float):
    """A ``fast(x) -> ρ`` evaluator for a width's ``kernel`` description (None if unknown)."""
    kind = kernel[0]
    if kind == "circle":
        c, radius_km, fine, coarse, w, rkm = kernel[1:]
        c = np.ascontiguousarray(c, dtype=np.float64)
        tab = circle_table(c, radius_km, fine, coarse, w, rkm, h_min)
        if tab is not None:
            return lambda x: circle_density_tabulated(np.ascontiguousarray(x, dtype=np.float64),
                                                      c, *tab)
        return lambda x: circle_density(np.ascontiguousarray(x, dtype=np.float64), c,
                                        radius_km, fine, coarse, w, rkm, h_min)
    if kind == "grid":
        glon, glat, gw = (np.ascontiguousarray(a, dtype=np.float64) for a in kernel[1:])
        inv_lon, inv_lat = uniform_inverse_step(glon), uniform_inverse_step(glat)
        return lambda x: grid_density(np.ascontiguousarray(x, dtype=np.float64), glon, glat,
                                      gw, h_min, inv_lon, inv_lat)
    return None
