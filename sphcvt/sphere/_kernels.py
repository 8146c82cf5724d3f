"""Compiled (numba) loops behind the sphere's Voronoi diagram: orientation, cells and areas.

The formulas themselves live in :mod:`sphcvt.tessellation.kernels` (once each); kernels are
cached on disk after the first compilation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..tessellation.kernels import _sph_tri_area_split, det3, facet_normal
from .delaunay import _two_product

__all__ = ["orient_triangles", "voronoi_cells", "obtuse_rows", "tangent_rows", "project_rows",
           "retract_rows", "empty_circle_violations"]


@njit(cache=True, inline="always")
def _excess_terms(z0, z1, z2, a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """``(det, den)`` with ``E = 2 arg(den + i det)`` the signed excess of the spherical
    triangle ``(z, a, b)`` of unit vectors: the two terms of
    :func:`sphcvt.tessellation.kernels.sph_tri_area` (Van Oosterom & Strackee), kept apart so
    that the cell kernel can multiply a whole fan as complex numbers (one arctan2 a cell)."""
    det = det3(z0, z1, z2, a0 - z0, a1 - z1, a2 - z2, b0 - z0, b1 - z1, b2 - z2)
    za = z0 * a0 + z1 * a1 + z2 * a2
    ab = a0 * b0 + a1 * b1 + a2 * b2
    bz = b0 * z0 + b1 * z1 + b2 * z2
    if za < -0.5 or ab < -0.5 or bz < -0.5:
        # nearly antipodal corners: den has lost its digits; the subdivided formula of
        # sph_tri_area, as (cos E/2, sin E/2) so that the fan product stays one formula
        e = 0.5 * _sph_tri_area_split(z0, z1, z2, a0, a1, a2, b0, b1, b2)
        return np.sin(e), np.cos(e)
    return det, 1.0 + za + ab + bz


@njit(cache=True)
def orient_triangles(tri, nbr, unit, outward):  # pragma: no cover - compiled
    """Orient hull facets counter-clockwise from outside, in place; count facets per point.

    ``tri`` and ``nbr`` get columns 1 and 2 swapped where a facet's ``(b - a) x (c - a)`` points
    against its outward plane normal ``outward[t]`` (qhull's).  Returns the number of facets
    at each point, ``(n,)`` int64 (points missing from the hull have 0).
    """
    nt = tri.shape[0]
    counts = np.zeros(unit.shape[0], np.int64)
    for t in range(nt):
        i0 = tri[t, 0]
        i1 = tri[t, 1]
        i2 = tri[t, 2]
        c0, c1, c2, scale = facet_normal(unit, i0, i1, i2)
        if c0 * outward[t, 0] + c1 * outward[t, 1] + c2 * outward[t, 2] < 0:
            tri[t, 1] = i2
            tri[t, 2] = i1
            k = nbr[t, 1]
            nbr[t, 1] = nbr[t, 2]
            nbr[t, 2] = k
        counts[i0] += 1
        counts[i1] += 1
        counts[i2] += 1
    return counts


@njit(cache=True, inline="always")
def _facet_centre(P, i0, i1, i2, outward, t, out, j):  # pragma: no cover - compiled
    """out[j] = unit normal of the oriented facet (i0, i1, i2): its circumcentre on the sphere.

    A (near) zero float normal (tiny or sliver facets) is recomputed from the same differences
    with error-free products, or taken from ``outward[t]`` when such normals are given.
    """
    c0, c1, c2, scale = facet_normal(P, i0, i1, i2)
    norm = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    if norm <= 1e-14 * scale:
        if outward.shape[0] > 0:
            c0 = outward[t, 0]
            c1 = outward[t, 1]
            c2 = outward[t, 2]
        else:
            u0 = P[i1, 0] - P[i0, 0]
            u1 = P[i1, 1] - P[i0, 1]
            u2 = P[i1, 2] - P[i0, 2]
            w0 = P[i2, 0] - P[i0, 0]
            w1 = P[i2, 1] - P[i0, 1]
            w2 = P[i2, 2] - P[i0, 2]
            x1, x0 = _two_product(u1, w2)
            y1, y0 = _two_product(u2, w1)
            c0 = (x1 - y1) + (x0 - y0)
            x1, x0 = _two_product(u2, w0)
            y1, y0 = _two_product(u0, w2)
            c1 = (x1 - y1) + (x0 - y0)
            x1, x0 = _two_product(u0, w1)
            y1, y0 = _two_product(u1, w0)
            c2 = (x1 - y1) + (x0 - y0)
        norm = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if not norm > 0.0:  # exactly degenerate (duplicates): any direction
            c0 = P[i0, 0]
            c1 = P[i0, 1]
            c2 = P[i0, 2]
            norm = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    out[j, 0] = c0 / norm
    out[j, 1] = c1 / norm
    out[j, 2] = c2 / norm


@njit(cache=True)
def _voronoi_cells(T, N, order, P, outward, triangles, centres, cell_ptr,
                   cell_vertices, cell_neighbors, cell_edges, edge_cells, edge_vertices, areas,
                   head, count, edge_of):  # pragma: no cover - compiled
    nt = T.shape[0]
    n = P.shape[0]
    nc = 3 * nt
    ne = nc // 2
    ok = True
    count[:] = 0
    head[:] = -1
    for t in range(nt):
        for k in range(3):
            v = T[t, k]
            head[v] = 3 * t + k
            count[v] += 1
            triangles[t, k] = order[v]
        _facet_centre(P, T[t, 0], T[t, 1], T[t, 2], outward, t, centres, t)
    cell_ptr[0] = 0
    for i in range(n):
        if head[i] < 0:
            ok = False
        cell_ptr[order[i] + 1] = count[i]
    for p in range(n):
        cell_ptr[p + 1] += cell_ptr[p]
    if not ok or cell_ptr[n] != nc or nc % 2 != 0:
        return False, 0.0
    edge_of[:] = -1  # edge opposite each corner
    e = 0
    min_edge2 = np.inf
    for i in range(n):
        p = order[i]
        c = head[i]
        t = c // 3
        k = c % 3
        start = cell_ptr[p]
        deg = cell_ptr[p + 1] - start
        z0 = P[i, 0]
        z1 = P[i, 1]
        z2 = P[i, 2]
        # The cell's area is the sum of its fan triangles' excesses E_j = 2 arg(den_j + i det_j):
        # while every half-excess is in [0, pi/2) the complex numbers are multiplied instead
        # (one arctan2 a cell), counting the turns of pi the product makes.
        area = 0.0
        wr = 1.0
        wi = 0.0
        turns = 0
        prev = -1
        pk = 0
        # j = deg closes the fan on its first triangle
        for j in range(deg + 1):
            b = t
            if j > 0:
                # Voronoi edge prev -> t, dual to the Delaunay edge (i, r) opposite corner
                # pk + 1 of prev; its slot in t is opposite corner k + 2
                a = prev
                k1 = pk + 1 if pk < 2 else 0
                ed = edge_of[prev, k1]
                if ed < 0:
                    r = T[prev, (pk + 2) % 3]
                    rr = order[r]
                    if e >= ne or rr == p:
                        ok = False
                        break
                    ed = e
                    e += 1
                    edge_of[prev, k1] = ed
                    edge_of[t, (k + 2) % 3] = ed
                    if p < rr:
                        edge_cells[ed, 0] = p
                        edge_cells[ed, 1] = rr
                        edge_vertices[ed, 0] = a
                        edge_vertices[ed, 1] = b
                    else:
                        edge_cells[ed, 0] = rr
                        edge_cells[ed, 1] = p
                        edge_vertices[ed, 0] = b
                        edge_vertices[ed, 1] = a
                    d0 = P[r, 0] - z0
                    d1 = P[r, 1] - z1
                    d2 = P[r, 2] - z2
                    d = d0 * d0 + d1 * d1 + d2 * d2
                    if d < min_edge2:
                        min_edge2 = d
                cell_edges[start + j - 1] = ed
                det, den = _excess_terms(z0, z1, z2, centres[a, 0], centres[a, 1],
                                         centres[a, 2], centres[b, 0], centres[b, 1],
                                         centres[b, 2])
                if det >= 0.0 and den > 0.0:
                    xr = wr * den - wi * det
                    wi = wr * det + wi * den
                    wr = xr
                    if wi < 0.0:
                        wr = -wr
                        wi = -wi
                        turns += 1
                    m = abs(wr) + wi
                    if m > 1e100 or m < 1e-100:
                        wr /= m
                        wi /= m
                else:
                    area += 2.0 * (np.arctan2(wi, wr) + turns * np.pi) + 2.0 * np.arctan2(det,
                                                                                         den)
                    wr = 1.0
                    wi = 0.0
                    turns = 0
            if j == deg:
                break
            pos = start + j
            cell_vertices[pos] = b
            cell_neighbors[pos] = order[T[t, (k + 2) % 3]]
            # next triangle counter-clockwise around i: across the edge (r, i)
            tn = N[t, (k + 1) % 3]
            if T[tn, 0] == i:
                kn = 0
            elif T[tn, 1] == i:
                kn = 1
            elif T[tn, 2] == i:
                kn = 2
            else:
                ok = False
                break
            prev = t
            pk = k
            t = tn
            k = kn
        if not ok or 3 * t + k != head[i]:
            ok = False
            break
        areas[p] = area + 2.0 * (np.arctan2(wi, wr) + turns * np.pi)
    if not ok or e != ne:
        return False, 0.0
    return ok, min_edge2


def voronoi_cells(T, N, order, P, outward):
    """Voronoi diagram (CSR cells, edges, areas) from an oriented spherical Delaunay triangulation.

    A pass over the triangles computes the circumcentres; then one walk around every generator,
    in the triangulation's own point order (spatially coherent when the points follow a
    space-filling curve and the triangles their smallest vertex, as
    :func:`~sphcvt.sphere.delaunay.triangulate_unit` gives them), numbers the edges in
    first-visit order and writes each cell's counter-clockwise vertices, neighbours, edges and
    area.  Memory is touched almost in order, except for the cells' own CSR runs (in the output
    numbering).

    Parameters
    ----------
    T : (nt, 3) int32 or int64
        Counter-clockwise triangles, indices into ``P``.
    N : (nt, 3) same dtype
        ``N[t, k]`` is the triangle across the edge opposite ``T[t, k]``.
    order : (n,) int64
        Output (user) index of each point of ``P``: the cells and every index returned are in
        this numbering.
    P : (n, 3) float64
        Unit vectors.
    outward : (nt, 3) or (0, 3) float64
        Outward facet normals used where a facet's own normal is (near) zero, or none.

    Returns
    -------
    ok : bool
        False when ``T`` is not a closed triangulated surface with every point a vertex.
    triangles : (nt, 3) int64
        The triangles in output point numbering, in the order of ``T`` (so ``N`` stays their
        neighbour table).
    centres : (nt, 3) float64
        Voronoi vertices (unit vectors) of the triangles.
    cell_ptr, cell_vertices, cell_neighbors, cell_edges, edge_cells, edge_vertices
        See :class:`sphcvt.SphereVoronoi`.
    areas : (n,) float64
        Cell areas on the unit sphere.
    min_edge2 : float
        Smallest squared chord length of a Delaunay edge.
    """
    # Arrays are allocated by numpy, which asks for transparent huge pages: the walks below
    # touch them out of order, and 4 kB pages cost a TLB miss on most of those touches.
    nt = T.shape[0]
    n = P.shape[0]
    nc = 3 * nt
    # work arrays (corner and edge numbers < 3 nt) in 32 bits where they fit
    idx = np.int32 if 3 * nt < 2**31 - 1 else np.int64
    triangles = np.empty((nt, 3), np.int64)
    centres = np.empty((nt, 3))
    cell_ptr = np.empty(n + 1, np.int64)
    cell_vertices = np.empty(nc, np.int64)
    cell_neighbors = np.empty(nc, np.int64)
    cell_edges = np.empty(nc, np.int64)
    edge_cells = np.empty((nc // 2, 2), np.int64)
    edge_vertices = np.empty((nc // 2, 2), np.int64)
    areas = np.empty(n)
    ok, min_edge2 = _voronoi_cells(
        T, N, order, P, outward, triangles, centres, cell_ptr, cell_vertices,
        cell_neighbors, cell_edges, edge_cells, edge_vertices, areas, np.empty(n, idx),
        np.empty(n, idx), np.empty((nt, 3), idx))
    return (ok, triangles, centres, cell_ptr, cell_vertices, cell_neighbors,
            cell_edges, edge_cells, edge_vertices, areas, min_edge2)


@njit(cache=True)
def empty_circle_violations(tri, nbr, V, u, extra_slack, short, flagged):  # pragma: no cover
    """Count the Voronoi vertices nearer to a neighbouring triangle's far corner than to their
    own generators, beyond the rounding of the vertex.

    ``V[t]`` is the unit circumcentre of triangle ``tri[t]`` (of unit points ``u``), and
    ``nbr[t, k]`` the triangle across the edge opposite ``tri[t, k]``.  The corner of that
    triangle not in ``tri[t]`` must be at least as far from ``V[t]`` as ``tri[t]``'s own
    corners, within ``1e-13 + 8 eps / (shortest side) + extra_slack`` (chord lengths): the
    empty-circle test of every Delaunay edge from both sides, which holds everywhere exactly
    when the triangulation is the Delaunay one (Delaunay's lemma).  ``flagged[t]`` (out) is
    set where triangle ``t`` has a side shorter than ``short``.
    """
    eps = np.finfo(np.float64).eps
    bad = 0
    for t in range(tri.shape[0]):
        a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
        v0, v1, v2 = V[t, 0], V[t, 1], V[t, 2]
        own = np.sqrt((v0 - u[a, 0]) ** 2 + (v1 - u[a, 1]) ** 2 + (v2 - u[a, 2]) ** 2)
        side = np.inf
        for i, j in ((a, b), (b, c), (c, a)):
            d = np.sqrt((u[i, 0] - u[j, 0]) ** 2 + (u[i, 1] - u[j, 1]) ** 2
                        + (u[i, 2] - u[j, 2]) ** 2)
            side = min(side, d)
        flagged[t] = side < short
        slack = 1e-13 + 8.0 * eps / max(side, 1e-300) + extra_slack
        for k in range(3):
            s = nbr[t, k]
            for m in range(3):
                p = tri[s, m]
                if p != a and p != b and p != c:
                    d = np.sqrt((v0 - u[p, 0]) ** 2 + (v1 - u[p, 1]) ** 2
                                + (v2 - u[p, 2]) ** 2)
                    if own - d > slack:
                        bad += 1
                    break
    return bad


@njit(cache=True, inline="always")
def _dot3(x0, x1, x2, y0, y1, y2):  # pragma: no cover - compiled
    """``x · y`` of three components, summed ``(x0 y0 + x2 y2) + x1 y1`` -- the order in
    which numpy's ``einsum("ij,ij->i")`` sums C-contiguous rows of three on the machines
    measured (numpy 2.x, x86-64), so the loops below give the values of the numpy formulas
    they replaced; the order here is the specification."""
    return (x0 * y0 + x2 * y2) + x1 * y1


@njit(cache=True, inline="always")
def _tangent3(u0, u1, u2, v0, v1, v2):  # pragma: no cover - compiled
    """``v - (v·u) u``: the tangent part of ``v`` at the unit vector ``u``."""
    d = _dot3(v0, v1, v2, u0, u1, u2)
    return v0 - d * u0, v1 - d * u1, v2 - d * u2


@njit(cache=True, inline="always")
def _corner_dot(u, p, q, r):  # pragma: no cover - compiled
    """The dot product of the tangents at unit vector ``u[p]`` towards ``u[q]`` and ``u[r]``:
    its sign is that of the cosine of the triangle's spherical angle at ``p``."""
    a0, a1, a2 = _tangent3(u[p, 0], u[p, 1], u[p, 2], u[q, 0], u[q, 1], u[q, 2])
    b0, b1, b2 = _tangent3(u[p, 0], u[p, 1], u[p, 2], u[r, 0], u[r, 1], u[r, 2])
    return _dot3(a0, a1, a2, b0, b1, b2)


@njit(cache=True, nogil=True)
def obtuse_rows(u, tri, out, lo, hi):  # pragma: no cover - compiled
    """``out[t] = True`` where triangle ``tri[t]`` of unit vectors ``u`` has a spherical angle
    above 90 degrees (a negative tangent dot product at a corner), for ``lo <= t < hi``."""
    for t in range(lo, hi):
        a = tri[t, 0]
        b = tri[t, 1]
        c = tri[t, 2]
        out[t] = (_corner_dot(u, a, b, c) < 0.0 or _corner_dot(u, b, c, a) < 0.0
                  or _corner_dot(u, c, a, b) < 0.0)


@njit(cache=True, nogil=True)
def tangent_rows(z, v, radius, out, lo, hi):  # pragma: no cover - compiled
    """``out[i] = v[i] - (v[i]·u) u`` with ``u = z[i] / radius``, for ``lo <= i < hi``."""
    for i in range(lo, hi):
        out[i, 0], out[i, 1], out[i, 2] = _tangent3(
            z[i, 0] / radius, z[i, 1] / radius, z[i, 2] / radius, v[i, 0], v[i, 1], v[i, 2])


@njit(cache=True, inline="always")
def _radial_scale(w0, w1, w2, radius):  # pragma: no cover - compiled
    """``R / |w|``, the factor of the radial projection ``R w / |w|`` onto the sphere of
    radius R; NaN for ``w = 0``.  ``|w|^2`` is formed from ``w / max|w_k|`` where it would
    underflow or overflow (the moments of a density of 1e-200 or 1e200), NaN where even
    that factor is out of range."""
    n2 = _dot3(w0, w1, w2, w0, w1, w2)
    if 1e-290 < n2 < 1e290:
        return radius / np.sqrt(n2)
    m = max(abs(w0), abs(w1), abs(w2))
    if m == 0.0 or not np.isfinite(m):
        return np.nan
    a0, a1, a2 = w0 / m, w1 / m, w2 / m
    s = (radius / m) / np.sqrt(_dot3(a0, a1, a2, a0, a1, a2))
    return s if np.isfinite(s) and s > 0.0 else np.nan


@njit(cache=True, nogil=True)
def project_rows(x, radius, out, lo, hi):  # pragma: no cover - compiled
    """``out[i] = R x[i] / |x[i]|`` (NaN rows for ``x[i] = 0``), for ``lo <= i < hi``."""
    for i in range(lo, hi):
        s = _radial_scale(x[i, 0], x[i, 1], x[i, 2], radius)
        out[i, 0] = x[i, 0] * s
        out[i, 1] = x[i, 1] * s
        out[i, 2] = x[i, 2] * s


@njit(cache=True, nogil=True)
def retract_rows(z, d, alpha, radius, new, vel, lo, hi):  # pragma: no cover - compiled
    """``new[i] = R w / |w|`` with ``w = z[i] + α d[i]`` and ``vel[i] = (R / |w|) d[i]``, for
    ``lo <= i < hi`` (the projection of :func:`project_rows`)."""
    for i in range(lo, hi):
        w0 = z[i, 0] + alpha * d[i, 0]
        w1 = z[i, 1] + alpha * d[i, 1]
        w2 = z[i, 2] + alpha * d[i, 2]
        s = _radial_scale(w0, w1, w2, radius)
        new[i, 0] = w0 * s
        new[i, 1] = w1 * s
        new[i, 2] = w2 * s
        vel[i, 0] = d[i, 0] * s
        vel[i, 1] = d[i, 1] * s
        vel[i, 2] = d[i, 2] * s
