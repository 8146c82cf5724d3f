"""Compiled (numba) evaluation of the built-in cell widths' SCVT densities ``(h_min / h)^4``.

A variable-resolution grid's density is evaluated at millions of points per evaluation
(generators, Voronoi vertices, quadrature nodes); through numpy (xyz -> lon/lat -> distance ->
width -> ρ) that costs 70-900 ns a point and dominated the evaluation.  The built-in widths
carry a ``kernel`` description, and :meth:`~sphcvt.grids.resolution.CellWidth.density` gives
the density a ``fast`` evaluator from it:

* :func:`~sphcvt.grids.resolution.refined_circle`: ρ depends on the angle to the centre only;
  tabulated against the chord to the centre by the formula itself (:func:`circle_table`,
  cubic interpolation, relative error ~1e-13), the formula (:func:`circle_density`) where no
  table applies;
* the EC and RRS presets (:func:`~sphcvt.grids.presets.preset`): ρ depends on latitude only;
  tabulated per hemisphere against the chord to the pole from the density's own evaluation
  (:func:`zonal_table`), with EC's switch at 40 degrees as a segment end;
* :func:`~sphcvt.grids.resolution.from_lonlat_grid`: bilinear on the grid, cells found in
  O(1) on uniform axes (:func:`grid_density`), exactly as
  :func:`sphcvt.density.interp_lonlat`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ["circle_density", "circle_table", "zonal_table", "radial_table", "radial_tabulated",
           "RadialTable", "grid_density", "uniform_inverse_step", "fast_density",
           "CIRCLE_TABLE_NODES_PER_WIDTH", "ZONAL_TABLE_NODES"]

#: nodes per transition width ``w`` of the tabulated circle density (cubic interpolation in the
#: chord to the centre): measured relative error 3e-14 - 3e-13 against :func:`circle_density`
#: on 10^6 random points in and around the transition (60-15 km, 30-120 km, 3-60 km, 1-30 km,
#: a 15,000 km cap; 8192 nodes gave up to 1.3e-12; a review found up to 5e-12 for bands
#: reaching near the antipode, where the chord's spacing in angle grows), 12-14 ns a point
#: against 44-52 ns (the
#: arctangent and tanh of every point); the 60-15 km table has 197,642 nodes (1.6 MB)
CIRCLE_TABLE_NODES_PER_WIDTH = 16384
#: nodes per hemisphere of a tabulated zonal density (a width that depends on latitude only)
ZONAL_TABLE_NODES = 1 << 18
#: the most nodes a table may have (16 MB); a longer one is evaluated by the formula
_MAX_TABLE_NODES = 1 << 21
#: a tabulated segment's end nodes are evaluated this far (radians) inside it, so that a
#: width with a jump at a segment's end (EC's switch at 40 degrees) gives each side its own
#: limit, far beyond the rounding of the latitude (~1e-16 rad)
_INSIDE = 1e-12


class RadialTable(NamedTuple):
    """ρ tabulated against the chord ``v = |x̂ - c|`` to a centre (and, for ``hemi``, against
    ``|x̂ + c|`` where ``x̂ · c < 0``), in segments of uniform spacing; see
    :func:`radial_table`."""

    c: np.ndarray            # (3,) unit centre
    hemi: bool               # two sides: x̂ · c >= 0 from c, else from -c
    seg_v0: np.ndarray       # (S,) chord where each segment starts
    seg_inv: np.ndarray      # (S,) 1 / its spacing
    seg_start: np.ndarray    # (S,) int64 index of its first node in ``table``
    seg_n: np.ndarray        # (S,) int64 number of intervals (>= 3)
    side_first: np.ndarray   # (3,) int64: side k has segments side_first[k]:side_first[k + 1]
    rho_below: np.ndarray    # (2,) ρ for chords below a side's first segment
    rho_above: np.ndarray    # (2,) ρ for chords beyond its last segment
    table: np.ndarray        # (N,) ρ at the nodes


def radial_table(c, sides, values, *, hemi: bool) -> RadialTable:
    """Tabulate a density that depends on the angle to a centre only.

    ρ is smooth in the chord ``v = 2 sin(angle / 2)`` wherever it is smooth in the angle
    (``angle = 2 asin(v / 2)`` is analytic for ``v < 2``), also at the centre, where a
    function of the angle has a cone point: interpolating in ``v`` with one-sided stencils
    there converges at ``O(dv^4)``.

    Parameters
    ----------
    c : (3,) float
        The centre (unit vector).
    sides : list of list of (a0, a1, n)
        One list for the side seen from ``c`` (and one for the side seen from ``-c`` with
        ``hemi``): segments of angle ``[a0, a1]`` (radians from that side's centre, increasing
        and adjacent), each with ``n >= 3`` uniform intervals in the chord.  Where two segments
        meet ρ may jump: each one's end node there is evaluated ``1e-12`` rad inside it (an
        error of ``1e-12 |dρ/dangle|`` where ρ is smooth there).
    values : callable
        ``values(points (m, 3) on the unit sphere) -> ρ (m,)``: the density's own formula.
    hemi : bool
        Two sides (a zonal width: ``c`` the North pole): beyond a side's last segment (the
        equator, to rounding) ρ is that segment's last value.  Otherwise ρ beyond the last
        segment is ``ρ(-c)`` and before the first ``ρ(c)``.
    """
    c = np.ascontiguousarray(c, dtype=np.float64)
    t = np.cross(c, [0.3, 0.5, 0.8] if abs(c[2]) < 0.9 else [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    v0s, invs, starts, ns, first, below, above, parts = [], [], [], [], [0], [], [], []
    start = 0
    for k, segs in enumerate(sides):
        cs = c if k == 0 else -c
        for s_, (a0, a1, n) in enumerate(segs):
            n = int(n)
            v0, v1 = 2.0 * np.sin(a0 / 2.0), 2.0 * np.sin(a1 / 2.0)
            dv = (v1 - v0) / n
            ang = 2.0 * np.arcsin(np.minimum((v0 + np.arange(n + 1) * dv) / 2.0, 1.0))
            # ends shared with a neighbouring segment (possible jumps) are evaluated inside
            inside = min(_INSIDE, 1e-3 * (a1 - a0) / n)
            if s_ > 0:
                ang[0] += inside
            if s_ < len(segs) - 1:
                ang[-1] -= inside
            pts = np.cos(ang)[:, None] * cs + np.sin(ang)[:, None] * t
            parts.append(np.asarray(values(pts), dtype=np.float64))
            v0s.append(v0)
            invs.append(1.0 / dv)
            starts.append(start)
            ns.append(n)
            start += n + 1
        first.append(len(v0s))
        ends = np.asarray(values(np.stack([cs, -cs])), dtype=np.float64)
        below.append(ends[0])
        above.append(parts[-1][-1] if hemi else ends[1])
    if len(sides) == 1:
        first.append(first[-1])
        below.append(below[0])
        above.append(above[0])
    return RadialTable(c, bool(hemi), np.array(v0s), np.array(invs),
                       np.array(starts, dtype=np.int64), np.array(ns, dtype=np.int64),
                       np.array(first, dtype=np.int64), np.array(below), np.array(above),
                       np.concatenate(parts))


@njit(cache=True, nogil=True)
def _radial_tabulated(x, c, hemi, seg_v0, seg_inv, seg_start, seg_n, side_first, rho_below,
                      rho_above, table):  # pragma: no cover - compiled
    """ρ at points ``x (m, 3)`` (any nonzero finite radius; NaN at the origin or a non-finite
    point) from a :class:`RadialTable`: cubic Lagrange interpolation in the chord, one-sided
    at each segment's ends."""
    m = x.shape[0]
    out = np.empty(m)
    for i in range(m):
        x0 = x[i, 0]
        x1 = x[i, 1]
        x2 = x[i, 2]
        # scaled by the largest component first: no overflow or underflow at any radius; the
        # origin and non-finite points give NaN (which the engine's checks refuse)
        big = max(abs(x0), max(abs(x1), abs(x2)))
        if not (big > 0.0 and big < np.inf):
            out[i] = np.nan
            continue
        x0 /= big
        x1 /= big
        x2 /= big
        r = 1.0 / np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        x0 *= r
        x1 *= r
        x2 *= r
        side = 0
        sign = 1.0
        if hemi and x0 * c[0] + x1 * c[1] + x2 * c[2] < 0.0:
            side = 1
            sign = -1.0
        d0 = x0 - sign * c[0]
        d1 = x1 - sign * c[1]
        d2 = x2 - sign * c[2]
        v = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        k = side_first[side]
        last = side_first[side + 1] - 1
        if v < seg_v0[k]:
            out[i] = rho_below[side]
            continue
        # a point exactly at a join belongs to the segment nearer the centre (EC: |lat| = 40
        # is on the poleward side, as ec_width_km has it)
        while k < last and v > seg_v0[k + 1]:
            k += 1
        q = (v - seg_v0[k]) * seg_inv[k]
        n = seg_n[k]
        if q >= n:
            if k == last:
                out[i] = rho_above[side]
                continue
            q = float(n)  # rounding at a join: the segment's own last node
        j = min(max(int(q) - 1, 0), n - 3)
        f = q - j
        f1 = f - 1.0
        f2 = f - 2.0
        f3 = f - 3.0
        b = seg_start[k] + j
        # the Lagrange basis on the nodes j, j+1, j+2, j+3 (at 0, 1, 2, 3)
        out[i] = (-(1.0 / 6.0) * f1 * f2 * f3 * table[b] + 0.5 * f * f2 * f3 * table[b + 1]
                  - 0.5 * f * f1 * f3 * table[b + 2] + (1.0 / 6.0) * f * f1 * f2 * table[b + 3])
    return out


def radial_tabulated(x, tab: RadialTable) -> np.ndarray:
    """ρ at points ``x (m, 3)`` (any radius) from a :class:`RadialTable`."""
    return _radial_tabulated(np.ascontiguousarray(x, dtype=np.float64), tab.c, tab.hemi,
                             tab.seg_v0, tab.seg_inv, tab.seg_start, tab.seg_n,
                             tab.side_first, tab.rho_below, tab.rho_above, tab.table)


@njit(cache=True, nogil=True)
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
                 h_min: float) -> RadialTable | None:
    """:func:`circle_density` tabulated against the chord to the centre (:func:`radial_table`).

    The width's ``tanh`` profile varies only for ``s`` in ``[-5 w, 6 w]`` (``|4 s / w - 2|``
    at most 22; beyond 19.1 ``tanh`` is ±1 in double precision), so ρ is tabulated there at
    ``CIRCLE_TABLE_NODES_PER_WIDTH`` nodes per ``w``, by the formula itself, and is
    ``ρ(centre)`` / ``ρ(antipode)`` inside / outside the band.

    Returns
    -------
    RadialTable or None
        None when the band reaches within ~6° of the antipode (where the chord is a singular
        coordinate) or would need more than 2^21 nodes: evaluate :func:`circle_density`.
    """
    c = np.ascontiguousarray(c, dtype=np.float64)
    # the band of resolution._profile's tanh(4 s / w - 2) where tanh is not ±1
    a_lo = max(0.0, (radius_km - 5.0 * w) / rkm)
    a_hi = (radius_km + 6.0 * w) / rkm
    if a_hi >= np.pi or np.cos(a_hi / 2.0) < 0.05:
        return None
    # d(angle)/dv = 1 / cos(angle / 2) grows outward: the spacing is set at the band's far end
    dv = (w / rkm) / CIRCLE_TABLE_NODES_PER_WIDTH * np.cos(a_hi / 2.0)
    n = max(3, int(np.ceil(2.0 * (np.sin(a_hi / 2.0) - np.sin(a_lo / 2.0)) / dv)))
    if n + 1 > _MAX_TABLE_NODES:
        return None
    return radial_table(c, [[(a_lo, a_hi, n)]], lambda p: circle_density(
        p, c, radius_km, fine, coarse, w, rkm, h_min), hemi=False)


def zonal_table(values, breaks_deg=()) -> RadialTable:
    """A density that depends on latitude only, tabulated per hemisphere against the chord to
    its pole (:func:`radial_table`, ``ZONAL_TABLE_NODES`` nodes a hemisphere).

    Parameters
    ----------
    values : callable
        ``values(points (m, 3)) -> ρ``: the density's own evaluation.
    breaks_deg : sequence of float
        Absolute latitudes (degrees, in (0, 90)) where the width may jump (EC's switch at 40
        degrees): segments end there, each side evaluated on its own side.
    """
    b = sorted({float(a) for a in breaks_deg if 0.0 < float(a) < 90.0}, reverse=True)
    cuts = [0.0] + [np.radians(90.0 - a) for a in b] + [np.pi / 2.0]
    chord = lambda a: 2.0 * np.sin(a / 2.0)  # noqa: E731
    total = chord(np.pi / 2.0)
    segs = [(a0, a1, max(3, int(np.ceil(ZONAL_TABLE_NODES * (chord(a1) - chord(a0)) / total))))
            for a0, a1 in zip(cuts[:-1], cuts[1:])]
    return radial_table(np.array([0.0, 0.0, 1.0]), [segs, segs], values, hemi=True)


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


def fast_density(kernel: tuple, h_min: float, evaluate=None):
    """A ``fast(x) -> ρ`` evaluator for a width's ``kernel`` description (None if unknown).

    Kernels: ``("circle", c, radius_km, fine, coarse, w, rkm)`` (tabulated by
    :func:`circle_table`, else the formula), ``("grid", glon, glat, gw)`` (bilinear), and
    ``("zonal", breaks_deg)``: a width of latitude only, tabulated by :func:`zonal_table` from
    ``evaluate(points) -> ρ``, the density's own evaluation."""
    kind = kernel[0]
    if kind == "circle":
        c, radius_km, fine, coarse, w, rkm = kernel[1:]
        c = np.ascontiguousarray(c, dtype=np.float64)
        tab = circle_table(c, radius_km, fine, coarse, w, rkm, h_min)
        if tab is not None:
            return lambda x: radial_tabulated(x, tab)
        return lambda x: circle_density(np.ascontiguousarray(x, dtype=np.float64), c,
                                        radius_km, fine, coarse, w, rkm, h_min)
    if kind == "grid":
        glon, glat, gw = (np.ascontiguousarray(a, dtype=np.float64) for a in kernel[1:])
        inv_lon, inv_lat = uniform_inverse_step(glon), uniform_inverse_step(glat)
        return lambda x: grid_density(np.ascontiguousarray(x, dtype=np.float64), glon, glat,
                                      gw, h_min, inv_lon, inv_lat)
    if kind == "zonal":
        if evaluate is None:
            return None
        tab = zonal_table(evaluate, kernel[1])
        return lambda x: radial_tabulated(x, tab)
    return None
