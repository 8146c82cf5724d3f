"""The moment engine: masses, first moments, energies and kite masses from fan triangles.

Every surface hands its cells to this module as fan triangles ``(z_i, a, b)`` and gets back

* ``area_i``   -- ``∫_{V_i} dA``;
* ``m_i``      -- ``∫_{V_i} ρ dA``;
* ``M_i``      -- ``∫_{V_i} ρ x dA``;
* ``E_i``      -- ``∫_{V_i} ρ |x - z_i|^2 dA``;
* ``kite_e``   -- ``∫_{τ_ij ∪ τ_ji} ρ dA``: the two fan triangles of the Voronoi edge between
  adjacent cells i and j (Hateley, Wei & Chen 2015, eq. 8).

Two layouts, each with closed forms for a constant density and quadrature rules otherwise:

Sphere (edge layout)
    One row ``(t, t2, p1, p2)`` per Delaunay edge: the Voronoi edge runs from vertex ``t2`` to
    vertex ``t`` counter-clockwise around cell ``p1``; cell ``p1`` owns the fan triangle
    ``(z_p1, v_t2, v_t)`` and ``p2`` the reverse.  Closed forms: spherical excess, ``∫ x dA =
    ½ Σ_e θ_e n_e`` and ``E_i = 2 R^2 m_i - 2 z_i · M_i``; quadrature: a planar rule on the flat
    triangle mapped radially (Jacobian ``det / |y|^3``).  Both the diagram path
    (:func:`sphcvt.sphere.moments.cell_moments`) and the flip-repair evaluator use it.

Flat triangles (pieces layout)
    Rows ``(cell, neighbour)`` with three corners each in R^2 or R^3 and the point ``z_cell``
    the energy is measured from: planar domains (cells clipped to the polygon, fanned from the
    generator), restricted Voronoi pieces on meshes.  Closed forms
    (:func:`~sphcvt.tessellation.kernels.flat_tri_moments`) or the same planar rules.
    ``neighbour >= 0`` marks a fan triangle that lies against the Voronoi edge shared with that
    cell (kite masses); ``-1`` a triangle against the domain's boundary or an interior piece.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .._threads import owners, parts_here, run_parts, run_ranges
from ..density import check_not_all_zero
from .kernels import (comp_add, det3, edge_arc_moment, flat_tri_jacobian, flat_tri_moments,
                      sph_fan_nodes_into, sph_rule_node, sph_tri_area)

__all__ = ["triangle_edges", "sphere_constant_moments", "sphere_constant_moments_tri",
           "sphere_moments", "constant_energy", "flat_moments", "DensityValues",
           "sph_tri_areas", "sph_fan_rule", "adjacency_kites"]

_QCHUNK = 1 << 16  # Delaunay edges (two fan triangles each) or pieces per quadrature block

#: a cell over which a density varies by at most this much (relative) is integrated with the
#: constant-density closed forms (with ``smooth > 0``)
FLAT = 1e-12

#: the largest side (radians) of a fan integrated by one radially mapped rule: larger fans
#: (cells of a few generators, or of sets crowded into part of the sphere) are split by
#: normalised midpoints into 4^k pieces below it.  One mapped rule's error grows fast with the
#: size (constant ρ, degree 4: 5e-6 relative at 0.5 rad, 4e-3 at 1.5, 6e-2 at 2.0; degree 12
#: at 2.0: 1e-4): five generators near a great circle had summed their masses to 2.7x ∫ρ
BIG_FAN = 0.5
#: the most midpoint splittings of one fan (4^3 pieces: sides of π / 8 at most)
_MAX_SPLIT = 3

#: the fewest cells of a part of a diagram's moments (each part scans every edge; below
#: twice this, one thread)
PARALLEL_MIN_CELLS = 10000

#: a compiled density is evaluated by one thread per this many points (at least one)
PARALLEL_MIN_POINTS = 50000


# --------------------------------------------------------------------------- the sphere
@njit(cache=True, nogil=True)
def _count_edges(tri, nbr, lo, hi):  # pragma: no cover - compiled
    ne = 0
    for t in range(lo, hi):
        for k in range(3):
            if t < nbr[t, k]:
                ne += 1
    return ne


@njit(cache=True, nogil=True)
def _edges_into(tri, nbr, lo, hi, out, e):  # pragma: no cover - compiled
    for t in range(lo, hi):
        for k in range(3):
            t2 = nbr[t, k]
            if t < t2:
                out[e, 0] = t
                out[e, 1] = t2
                out[e, 2] = tri[t, (k + 1) % 3]
                out[e, 3] = tri[t, (k + 2) % 3]
                e += 1


def triangle_edges(tri, nbr):
    """Delaunay edges once each: ``(t, t2, p1, p2)`` with ``t < t2`` and ``p1 -> p2`` the edge
    in triangle ``t`` (so the Voronoi edge ``v[t2] -> v[t]`` is counter-clockwise around p1);
    ``(ne, 4) int64`` in triangle order (threads fill consecutive ranges)."""
    ranges = run_ranges(lambda lo, hi: (lo, hi, _count_edges(tri, nbr, lo, hi)),
                        tri.shape[0])
    starts = np.cumsum([0] + [c for _, _, c in ranges])
    out = np.empty((int(starts[-1]), 4), np.int64)
    run_parts(lambda k, _: _edges_into(tri, nbr, ranges[k][0], ranges[k][1], out,
                                       int(starts[k])), len(ranges))
    return out


@njit(cache=True, inline="always")
def _edge_constant(p1, p2, z0, z1, z2, y0, y1, y2, A0, A1, A2, B0, B1, B2):  # pragma: no cover
    """The Voronoi edge ``A -> B`` between cells ``p1`` (generator ``z``, on the left) and
    ``p2`` (``y``): the two fan-triangle areas ``(z, A, B)``, ``(y, B, A)`` and the arc's first
    moment as ``p1``'s share (:func:`~sphcvt.tessellation.kernels.edge_arc_moment`).

    Scalars in and out: an array argument of an inlined helper costs a reference count per
    call, a third of the loop's time at 10^6 cells (measured)."""
    m0, m1, m2 = edge_arc_moment(p1, p2, A0, A1, A2, B0, B1, B2)
    a1 = sph_tri_area(z0, z1, z2, A0, A1, A2, B0, B1, B2)
    a2 = sph_tri_area(y0, y1, y2, B0, B1, B2, A0, A1, A2)
    return a1, a2, m0, m1, m2


@njit(cache=True, inline="always")
def _add_row(acc, err, p, a, m0, m1, m2):  # pragma: no cover - compiled
    """Add one fan triangle's area ``a`` and arc moment ``m`` to row ``p`` of the compensated
    sums ``acc (n, 4)`` (area, fm_x, fm_y, fm_z) with their running errors ``err (n, 4)``."""
    s0, c0 = comp_add(acc[p, 0], err[p, 0], a)
    s1, c1 = comp_add(acc[p, 1], err[p, 1], m0)
    s2, c2 = comp_add(acc[p, 2], err[p, 2], m1)
    s3, c3 = comp_add(acc[p, 3], err[p, 3], m2)
    acc[p, 0], acc[p, 1], acc[p, 2], acc[p, 3] = s0, s1, s2, s3
    err[p, 0], err[p, 1], err[p, 2], err[p, 3] = c0, c1, c2, c3


@njit(cache=True)
def _fold(acc, err):  # pragma: no cover - compiled
    """Add the running errors into the sums, in place."""
    for p in range(acc.shape[0]):
        for j in range(acc.shape[1]):
            acc[p, j] += err[p, j]


@njit(cache=True)
def sphere_constant_moments(u, v, e4, kite):  # pragma: no cover - compiled
    """Unit-sphere cell areas ``(n,)`` and ``∫ x dA`` ``(n, 3)`` (closed forms) from the edge
    layout ``e4 (ne, 4)``; the kite areas are written into ``kite (ne,)``.  Each cell's sums
    are compensated (:func:`~sphcvt.tessellation.kernels.comp_add`) and each edge's terms
    independent of its direction in ``e4``: the result does not depend on the order of the
    edges or of the triangles they came from."""
    n = u.shape[0]
    acc = np.zeros((n, 4))
    err = np.zeros((n, 4))
    for e in range(e4.shape[0]):
        t, t2, p1, p2 = e4[e, 0], e4[e, 1], e4[e, 2], e4[e, 3]
        a1, a2, m0, m1, m2 = _edge_constant(p1, p2, u[p1, 0], u[p1, 1], u[p1, 2], u[p2, 0],
                                            u[p2, 1], u[p2, 2], v[t2, 0], v[t2, 1], v[t2, 2],
                                            v[t, 0], v[t, 1], v[t, 2])
        _add_row(acc, err, p1, a1, m0, m1, m2)
        _add_row(acc, err, p2, a2, -m0, -m1, -m2)
        kite[e] = a1 + a2
    _fold(acc, err)
    return acc[:, 0], acc[:, 1:]


@njit(cache=True, nogil=True)
def _constant_moments_part(u, v, tri, nbr, owner, part, acc, err):  # pragma: no cover
    """:func:`sphere_constant_moments_tri`'s sums of the cells of part ``part`` (``owner[p]
    == part``) into ``acc``/``err`` (not folded): each cell's terms in triangle order, so any
    split gives the same values bitwise.  (The edge walk of :func:`triangle_edges` written
    out here: an edge list costs 32 bytes an edge, and the closed forms need none.)"""
    for t in range(tri.shape[0]):
        for k in range(3):
            t2 = nbr[t, k]
            if t2 <= t:
                continue
            p1 = tri[t, (k + 1) % 3]
            p2 = tri[t, (k + 2) % 3]
            mine1 = owner[p1] == part
            mine2 = owner[p2] == part
            if not (mine1 or mine2):
                continue
            a1, a2, m0, m1, m2 = _edge_constant(p1, p2, u[p1, 0], u[p1, 1], u[p1, 2],
                                                u[p2, 0], u[p2, 1], u[p2, 2], v[t2, 0],
                                                v[t2, 1], v[t2, 2], v[t, 0], v[t, 1], v[t, 2])
            if mine1:
                _add_row(acc, err, p1, a1, m0, m1, m2)
            if mine2:
                _add_row(acc, err, p2, a2, -m0, -m1, -m2)


def sphere_constant_moments_tri(u, v, tri, nbr):
    """As :func:`sphere_constant_moments`, looping over the triangles' edges directly (no edge
    list, no kites): the hot path of the sphere's constant-density evaluation, the cells
    shared among the kernels' threads (:func:`sphcvt.set_num_threads`; bitwise the same
    areas and moments for any count).  Returns areas ``(n,)`` and ``∫ x dA`` ``(n, 3)``."""
    n = u.shape[0]
    parts = max(1, min(parts_here(), n // PARALLEL_MIN_CELLS))
    acc = np.zeros((n, 4))
    err = np.zeros((n, 4))
    owner = owners(n, parts)
    run_parts(lambda k, _: _constant_moments_part(u, v, tri, nbr, owner, k, acc, err), parts)
    _fold(acc, err)
    return acc[:, 0], acc[:, 1:]


@njit(cache=True, inline="always")
def _fan_corners(side, t, t2, p1, p2):  # pragma: no cover - compiled
    """Cell and corner vertices of side ``side`` of the edge ``(t, t2, p1, p2)``: side 0 is
    ``(p1, v[t2], v[t])``, side 1 ``(p2, v[t], v[t2])``.  Scalars only: an array argument of
    an inlined helper costs reference counting on every call (measured: a third of a loop)."""
    if side == 0:
        return p1, t2, t
    return p2, t, t2


@njit(cache=True, nogil=True)
def _sphere_fan_nodes(u, v, e4, fans, bary, w):  # pragma: no cover - compiled
    """Quadrature nodes (m, q, 3) and area weights (m, q) of the fans ``fans`` (fan f is
    side ``f % 2`` of edge ``f // 2``)."""
    m = fans.shape[0]
    q = w.shape[0]
    nodes = np.empty((m, q, 3))
    wts = np.empty((m, q))
    for r in range(m):
        e = fans[r] // 2
        p, ia, ib = _fan_corners(fans[r] % 2, e4[e, 0], e4[e, 1], e4[e, 2], e4[e, 3])
        sph_fan_nodes_into(nodes, wts, r, bary, w, u[p, 0], u[p, 1], u[p, 2],
                           v[ia, 0], v[ia, 1], v[ia, 2], v[ib, 0], v[ib, 1], v[ib, 2])
    return nodes, wts


@njit(cache=True, nogil=True)
def _sphere_fan_nodes_split(u, v, e4, fans, bary, w, k):  # pragma: no cover - compiled
    """:func:`_sphere_fan_nodes` of fans split ``k`` times by normalised midpoints: nodes
    ``(m, 4^k q, 3)`` and weights ``(m, 4^k q)``, the pieces tiling each fan exactly (their
    new sides are great-circle arcs shared by two pieces)."""
    m = fans.shape[0]
    q = w.shape[0]
    pieces = 1 << (2 * k)
    nodes = np.empty((m, pieces * q, 3))
    wts = np.empty((m, pieces * q))
    cur = np.empty((pieces, 3, 3))
    nxt = np.empty((pieces, 3, 3))
    mid = np.empty((3, 3))
    for r in range(m):
        e = fans[r] // 2
        p, ia, ib = _fan_corners(fans[r] % 2, e4[e, 0], e4[e, 1], e4[e, 2], e4[e, 3])
        for j in range(3):
            cur[0, 0, j] = u[p, j]
            cur[0, 1, j] = v[ia, j]
            cur[0, 2, j] = v[ib, j]
        cnt = 1
        for _ in range(k):
            for t in range(cnt):
                for s in range(3):  # mid[s]: the midpoint of the side from corner s to s + 1
                    nn = 0.0
                    for j in range(3):
                        x = cur[t, s, j] + cur[t, (s + 1) % 3, j]
                        mid[s, j] = x
                        nn += x * x
                    nn = np.sqrt(nn)
                    for j in range(3):
                        mid[s, j] /= nn
                for j in range(3):
                    a_, b_, c_ = cur[t, 0, j], cur[t, 1, j], cur[t, 2, j]
                    ab, bc, ca = mid[0, j], mid[1, j], mid[2, j]
                    nxt[4 * t, 0, j], nxt[4 * t, 1, j], nxt[4 * t, 2, j] = a_, ab, ca
                    nxt[4 * t + 1, 0, j], nxt[4 * t + 1, 1, j], nxt[4 * t + 1, 2, j] = ab, b_, bc
                    nxt[4 * t + 2, 0, j], nxt[4 * t + 2, 1, j], nxt[4 * t + 2, 2, j] = ca, bc, c_
                    nxt[4 * t + 3, 0, j], nxt[4 * t + 3, 1, j], nxt[4 * t + 3, 2, j] = ab, bc, ca
            cnt *= 4
            cur, nxt = nxt, cur
        for t in range(cnt):
            z0, z1, z2 = cur[t, 0, 0], cur[t, 0, 1], cur[t, 0, 2]
            a0, a1, a2 = cur[t, 1, 0], cur[t, 1, 1], cur[t, 1, 2]
            b0, b1, b2 = cur[t, 2, 0], cur[t, 2, 1], cur[t, 2, 2]
            det = det3(z0, z1, z2, a0 - z0, a1 - z1, a2 - z2, b0 - z0, b1 - z1, b2 - z2)
            for i in range(q):
                x0, x1, x2, wt = sph_rule_node(bary[i, 0], bary[i, 1], bary[i, 2], w[i], det,
                                               z0, z1, z2, a0, a1, a2, b0, b1, b2)
                nodes[r, t * q + i, 0] = x0
                nodes[r, t * q + i, 1] = x1
                nodes[r, t * q + i, 2] = x2
                wts[r, t * q + i] = wt
    return nodes, wts


@njit(cache=True, inline="always")
def _add_fan(acc, err, p, a, s, s0, s1, s2, se):  # pragma: no cover - compiled
    """Add a fan's area ``a``, mass ``s``, first moment and energy to row ``p`` of the
    compensated sums ``acc (n, 6)`` (area, mass, fm_xyz, energy) with errors ``err (n, 6)``."""
    acc[p, 0], err[p, 0] = comp_add(acc[p, 0], err[p, 0], a)
    acc[p, 1], err[p, 1] = comp_add(acc[p, 1], err[p, 1], s)
    acc[p, 2], err[p, 2] = comp_add(acc[p, 2], err[p, 2], s0)
    acc[p, 3], err[p, 3] = comp_add(acc[p, 3], err[p, 3], s1)
    acc[p, 4], err[p, 4] = comp_add(acc[p, 4], err[p, 4], s2)
    acc[p, 5], err[p, 5] = comp_add(acc[p, 5], err[p, 5], se)


@njit(cache=True, nogil=True)
def _sphere_fan_accumulate(u, e4, fans, nodes, vals, acc, err, kite,
                           kite_b):  # pragma: no cover - compiled
    """Add ``Σ vals``, ``Σ vals x`` and ``Σ vals |x - z|^2`` of each fan to its cell's
    compensated sums (and its mass to its edge's kite: side 0's to ``kite``, side 1's to
    ``kite_b``, which is ``kite`` itself for one part)."""
    q = nodes.shape[1]
    for r in range(fans.shape[0]):
        e = fans[r] // 2
        side = fans[r] % 2
        p, _, _ = _fan_corners(side, e4[e, 0], e4[e, 1], e4[e, 2], e4[e, 3])
        s = 0.0
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        se = 0.0
        for i in range(q):
            val = vals[r, i]
            x0 = nodes[r, i, 0]
            x1 = nodes[r, i, 1]
            x2 = nodes[r, i, 2]
            d0 = x0 - u[p, 0]
            d1 = x1 - u[p, 1]
            d2 = x2 - u[p, 2]
            s += val
            s0 += val * x0
            s1 += val * x1
            s2 += val * x2
            se += val * (d0 * d0 + d1 * d1 + d2 * d2)
        _add_fan(acc, err, p, 0.0, s, s0, s1, s2, se)
        if side == 0:
            kite[e] += s
        else:
            kite_b[e] += s


@njit(cache=True, inline="always")
def _fan_split(z0, z1, z2, a0, a1, a2, b0, b1, b2, cos_big):  # pragma: no cover - compiled
    """How many midpoint splittings the fan (z, a, b) of unit vectors needs (0: none) for
    its sides to stay below ``arccos(cos_big)``."""
    c = min(z0 * a0 + z1 * a1 + z2 * a2, z0 * b0 + z1 * b1 + z2 * b2)
    c = min(c, a0 * b0 + a1 * b1 + a2 * b2)
    if c >= cos_big:
        return 0
    top = np.arccos(max(c, -1.0))
    k = 1
    while k < _MAX_SPLIT and top > BIG_FAN * (1 << k):
        k += 1
    return k


@njit(cache=True, nogil=True)
def _sphere_density_moments(u, v, e4, rho_z, rho_v, bary, w, smooth, flat, acc, err,
                            kite, kite_b, owner, part):  # pragma: no cover - compiled
    """Moments of a non-constant density from its values at the generators (``rho_z``) and
    Voronoi vertices (``rho_v``), in three tiers:

    * a cell over whose generator and vertices ρ varies by at most ``flat`` (relative) takes
      the constant-density closed forms with ρ = its generator's value;
    * any other fan over whose three corners ρ varies by at most ``smooth`` is integrated with
      ρ interpolated linearly from its corners;
    * the remaining fans' ids are returned, to be integrated with ρ at the rule's nodes (fan f:
      side ``f % 2`` of edge ``f // 2``), with the midpoint splittings each needs
      (:func:`_fan_split`): a fan with a side above :data:`BIG_FAN` is always among them,
      and its cell is never flat (ρ at a large cell's corners says little of its inside).

    Every fan's area is added on the way.  The sums ``acc``/``err`` are those of
    :func:`_add_fan`; each edge's arc moment is :func:`edge_arc_moment` (the same from either
    side), so a cell's moments do not depend on the order of the edges.

    Only the cells of part ``part`` (``owner[p] == part``, :func:`sphcvt._threads.owners`) are
    computed, each with its fans in edge order, so any split gives a single part's sums
    bitwise; the kites' side-0 masses go to ``kite``, side 1's to ``kite_b`` (the same array
    for one part: two parts may own the two sides of an edge).
    """
    n = u.shape[0]
    ne = e4.shape[0]
    q = w.shape[0]
    is_flat = np.zeros(n, np.bool_)
    cos_big = np.cos(BIG_FAN)
    if flat >= 0.0:  # (a negative ``flat``: no cell is flat, and ρ's range is not needed)
        lo = rho_z.copy()
        hi = rho_z.copy()
        big = np.zeros(n, np.bool_)
        for e in range(ne):
            for c in range(2, 4):
                p = e4[e, c]
                if owner[p] != part:
                    continue
                for k in range(2):
                    r = rho_v[e4[e, k]]
                    if r < lo[p]:
                        lo[p] = r
                    if r > hi[p]:
                        hi[p] = r
                if not big[p]:
                    t, t2 = e4[e, 0], e4[e, 1]
                    big[p] = _fan_split(u[p, 0], u[p, 1], u[p, 2], v[t, 0], v[t, 1], v[t, 2],
                                        v[t2, 0], v[t2, 1], v[t2, 2], cos_big) > 0
        for p in range(n):
            is_flat[p] = hi[p] - lo[p] <= flat * hi[p] and not big[p]
    rough = np.empty(2 * ne, np.int64)
    split = np.empty(2 * ne, np.int64)
    nr = 0
    c0 = c1 = c2 = 0.0  # the edge's arc moment as its cell p1's share, for both sides
    arc_of = -1  # the edge whose arc moment c0, c1, c2 hold
    for f in range(2 * ne):
        e = f // 2
        side = f % 2
        p = e4[e, 2 + side]
        if owner[p] != part:
            continue
        p, ia, ib = _fan_corners(side, e4[e, 0], e4[e, 1], e4[e, 2], e4[e, 3])
        a_f = sph_tri_area(u[p, 0], u[p, 1], u[p, 2], v[ia, 0], v[ia, 1], v[ia, 2],
                           v[ib, 0], v[ib, 1], v[ib, 2])
        ra = rho_z[p]
        if is_flat[p]:
            if arc_of != e:  # the arc's moment once per edge (and part)
                t, t2 = e4[e, 0], e4[e, 1]
                c0, c1, c2 = edge_arc_moment(e4[e, 2], e4[e, 3], v[t2, 0], v[t2, 1],
                                             v[t2, 2], v[t, 0], v[t, 1], v[t, 2])
                arc_of = e
            sg = 1.0 if side == 0 else -1.0
            _add_fan(acc, err, p, a_f, ra * a_f, ra * (sg * c0), ra * (sg * c1),
                     ra * (sg * c2), 0.0)
            if side == 0:
                kite[e] += ra * a_f
            else:
                kite_b[e] += ra * a_f
            continue
        rb = rho_v[ia]
        rc = rho_v[ib]
        top = max(ra, max(rb, rc))
        bot = min(ra, min(rb, rc))
        z0, z1, z2 = u[p, 0], u[p, 1], u[p, 2]
        a0, a1, a2 = v[ia, 0], v[ia, 1], v[ia, 2]
        b0, b1, b2 = v[ib, 0], v[ib, 1], v[ib, 2]
        k = _fan_split(z0, z1, z2, a0, a1, a2, b0, b1, b2, cos_big)
        if k > 0 or top - bot > smooth * top:
            rough[nr] = f
            split[nr] = k
            nr += 1
            _add_fan(acc, err, p, a_f, 0.0, 0.0, 0.0, 0.0, 0.0)
            continue
        det = det3(z0, z1, z2, a0 - z0, a1 - z1, a2 - z2, b0 - z0, b1 - z1, b2 - z2)
        s = 0.0
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        se = 0.0
        for i in range(q):
            x0, x1, x2, wt = sph_rule_node(bary[i, 0], bary[i, 1], bary[i, 2], w[i], det,
                                           z0, z1, z2, a0, a1, a2, b0, b1, b2)
            val = wt * (bary[i, 0] * ra + bary[i, 1] * rb + bary[i, 2] * rc)
            d0 = x0 - u[p, 0]
            d1 = x1 - u[p, 1]
            d2 = x2 - u[p, 2]
            s += val
            s0 += val * x0
            s1 += val * x1
            s2 += val * x2
            se += val * (d0 * d0 + d1 * d1 + d2 * d2)
        _add_fan(acc, err, p, a_f, s, s0, s1, s2, se)
        if side == 0:
            kite[e] += s
        else:
            kite_b[e] += s
    for p in range(n):  # the closed-form energy of the flat cells: 2 m - 2 z.M on |x| = 1
        if is_flat[p] and owner[p] == part:
            for j in range(5):
                acc[p, j] += err[p, j]
                err[p, j] = 0.0
            ep = 2.0 * acc[p, 1] - 2.0 * (u[p, 0] * acc[p, 2] + u[p, 1] * acc[p, 3]
                                          + u[p, 2] * acc[p, 4])
            acc[p, 5] = ep if ep > 0.0 else 0.0
            err[p, 5] = 0.0
    return rough[:nr].copy(), split[:nr].copy()


@njit(cache=True)
def sph_tri_areas(a, b, c):  # pragma: no cover - compiled
    """Signed areas ``(m,)`` of the spherical triangles ``(a, b, c)`` of unit vectors."""
    m = a.shape[0]
    out = np.empty(m)
    for i in range(m):
        out[i] = sph_tri_area(a[i, 0], a[i, 1], a[i, 2], b[i, 0], b[i, 1], b[i, 2],
                              c[i, 0], c[i, 1], c[i, 2])
    return out


@njit(cache=True)
def sph_fan_rule(z, a, b, bary, w):  # pragma: no cover - compiled
    """Nodes ``(m, q, 3)`` and weights ``(m, q)`` of a planar rule on the spherical triangles
    ``(z, a, b)`` (unit vectors), mapped radially."""
    m = z.shape[0]
    q = w.shape[0]
    nodes = np.empty((m, q, 3))
    wts = np.empty((m, q))
    for r in range(m):
        sph_fan_nodes_into(nodes, wts, r, bary, w, z[r, 0], z[r, 1], z[r, 2],
                           a[r, 0], a[r, 1], a[r, 2], b[r, 0], b[r, 1], b[r, 2])
    return nodes, wts


def constant_energy(radius: float, mass: np.ndarray, points: np.ndarray,
                    first_moment: np.ndarray) -> np.ndarray:
    """``E_i = 2 R^2 m_i - 2 z_i · M_i`` on the sphere of radius R (|x| = |z| = R), clipped
    at 0 against rounding."""
    E = 2.0 * radius * radius * mass - 2.0 * np.einsum("ij,ij->i", points, first_moment)
    np.maximum(E, 0.0, out=E)
    return E


class DensityValues:
    """ρ at quadrature nodes, checked once: the nodes are finite points on the surface by
    construction, so only the returned values are validated (``Density.__call__`` would
    re-validate the points).  A density with a ``fast`` attribute (a compiled evaluator, e.g.
    the built-in cell widths') is evaluated by it."""

    def __init__(self, density) -> None:
        self.density = density
        fast = getattr(density, "fast", None)
        self._eval = fast or density.evaluate
        #: whether several threads may call it at once (a compiled ``nogil`` evaluator: the
        #: built-in widths'); other densities are called by the calling thread only
        self.threadsafe = fast is not None

    def _values(self, x: np.ndarray) -> np.ndarray:
        if not self.threadsafe:
            return np.asarray(self._eval(x))
        pieces = run_ranges(lambda lo, hi: (hi - lo, np.asarray(self._eval(x[lo:hi]))), len(x),
                            min_items=PARALLEL_MIN_POINTS)
        if len(pieces) == 1:
            return pieces[0][1]
        if any(p.shape != (m,) for m, p in pieces):
            return np.asarray(self._eval(x))  # a shape the caller reports
        return np.concatenate([p for _, p in pieces])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        values = self._values(x)
        if values.shape != (len(x),):
            return self.density(x)  # the density's own error message (or broadcast)
        values = values.astype(np.float64, copy=False)
        lo = values.min() if len(values) else 0.0
        if not np.isfinite(lo) or lo < 0 or not np.isfinite(values.max()):
            return self.density(x)  # raises DensityError with the density's message
        return values


def sphere_moments(points: np.ndarray, u: np.ndarray, v: np.ndarray, e4: np.ndarray, *,
                   radius: float, density, rule=None, values: DensityValues | None = None,
                   smooth: float = 0.0, stats: dict | None = None):
    """All moments of a spherical Voronoi diagram in the edge layout.

    Parameters
    ----------
    points : (n, 3) float
        Generators on the sphere of ``radius``.
    u : (n, 3) float
        The same on the unit sphere.
    v : (nt, 3) float
        Voronoi vertices on the unit sphere.
    e4 : (ne, 4) int64
        The edge layout (see the module notes).
    radius : float
        Sphere radius R (lengths scale by R, areas by R^2).
    density : Density
        ρ, evaluated at points of norm R.
    rule : (bary (q, 3), weights (q,)), optional
        Planar triangle rule for a non-constant density.
    values : DensityValues, optional
        The density evaluator to use at the nodes.
    smooth : float
        With ``smooth > 0`` ρ is evaluated at the generators and Voronoi vertices first: cells
        over which it varies by at most :data:`FLAT` take the closed forms, fans over whose
        three corners it varies by at most ``smooth`` (relative to its largest value there)
        are integrated with ρ interpolated linearly from the corners, the others at the
        rule's nodes; 0 evaluates ρ at every node.
    stats : dict, optional
        Counts ``fans`` and ``rough_fans`` (those integrated at the nodes) are added here.

    Returns
    -------
    area, mass : (n,) float
        Cell areas and masses (R^2 units).
    first_moment : (n, 3) float
        ``∫ ρ x dA`` (R^3 units).
    energy : (n,) float
        ``∫ ρ |x - z_i|^2 dA`` (R^4 units).
    kite : (ne,) float
        Kite masses (R^2 units).
    """
    R = radius
    ne = len(e4)
    if density.is_constant:
        value = density.constant_value([0.0, 0.0, R])
        kite = np.empty(ne)
        area, fm = sphere_constant_moments(u, v, e4, kite)
        mass = value * R * R * area
        M = fm * (value * R**3)
        E = constant_energy(R, mass, points, M)
        return area * (R * R), mass, M, E, kite * (value * R * R)
    bary, w = rule
    vals = values if values is not None else DensityValues(density)
    n = len(u)
    acc = np.zeros((n, 6))  # area, mass, fm, energy: compensated sums (order-independent)
    err = np.zeros((n, 6))
    kite = np.zeros(ne)
    # parts of at least PARALLEL_MIN_CELLS cells (each part scans every edge)
    parts = max(1, min(parts_here(), n // PARALLEL_MIN_CELLS))
    kite_b = kite if parts == 1 else np.zeros(ne)
    if smooth > 0:
        # ρ at the corners (generators and Voronoi vertices): fans where it hardly varies are
        # integrated with it interpolated, the others at the rule's nodes
        rho_z, rho_v = vals(points), vals(v * R)
        tier_smooth, tier_flat = smooth, FLAT
    else:
        # ρ at every node: the tiers' kernel with thresholds no cell or fan meets lists every
        # fan (each cell's in edge order) and adds its closed-form area on the way -- the sums
        # a separate constant-density pass gave bitwise, in the parts' threads
        rho_z, rho_v = np.ones(n), np.ones(len(v))
        tier_smooth = tier_flat = -1.0
    counted = [0] * parts
    owner = owners(n, parts)

    def integrate_rough(found, step: int) -> None:
        # the fans a rule covers whole, then those split k = 1, 2, ... times (each cell's in
        # edge order within each group: the same order for any split into parts)
        rough, split = found
        groups = [(0, rough)] if not split.any() else [
            (k, rough[split == k]) for k in range(_MAX_SPLIT + 1) if (split == k).any()]
        for k, group in groups:
            chunk = max(1, step >> (2 * k))
            for lo in range(0, len(group), chunk):
                fans = group[lo:lo + chunk]
                nodes, wts = (_sphere_fan_nodes(u, v, e4, fans, bary, w) if k == 0 else
                              _sphere_fan_nodes_split(u, v, e4, fans, bary, w, k))
                m_, q = wts.shape
                rho = vals(nodes.reshape(-1, 3) * R).reshape(m_, q)
                _sphere_fan_accumulate(u, e4, fans, nodes, rho * wts, acc, err, kite, kite_b)

    def part_job(k: int, parts: int):
        # each part integrates its own cells in edge order, so any number of parts gives the
        # same sums bitwise; a compiled density is evaluated in the part too, any other by
        # the calling thread afterwards (it may not be thread-safe, and the caller's numpy
        # error state and thread-bound resources are not the workers')
        rough = _sphere_density_moments(u, v, e4, rho_z, rho_v, bary, w, tier_smooth,
                                        tier_flat, acc, err, kite, kite_b, owner, k)
        counted[k] = len(rough[0])
        if not vals.threadsafe:
            return rough
        integrate_rough(rough, max(1, 2 * _QCHUNK // parts))
        return None

    for rough in run_parts(part_job, parts):
        if rough is not None:  # a part's cells take their rough fans in edge order
            integrate_rough(rough, 2 * _QCHUNK)
    if kite_b is not kite:
        kite += kite_b
        del kite_b
    if stats is not None:
        stats["rough_fans"] = stats.get("rough_fans", 0) + sum(counted)
        stats["fans"] = stats.get("fans", 0) + 2 * ne
    _fold(acc, err)
    del err
    area = acc[:, 0]
    mass = acc[:, 1]
    check_not_all_zero(mass, density.name)
    return area * (R * R), mass * (R * R), acc[:, 2:5] * R**3, acc[:, 5] * R**4, kite * (R * R)


# --------------------------------------------------------------------------- flat triangles
@njit(cache=True)
def _flat_constant(cell, nb, tri, z, n, value):  # pragma: no cover - compiled
    """Closed-form moments of flat fan triangles; tri is (m, 3, dim)."""
    dim = tri.shape[2]
    area = np.zeros(n)
    fm = np.zeros((n, dim))
    en = np.zeros(n)
    tri_mass = np.empty(tri.shape[0])
    for r in range(tri.shape[0]):
        i = cell[r]
        a, m0, m1, m2, e = flat_tri_moments(z[i], tri[r, 0], tri[r, 1], tri[r, 2], dim)
        area[i] += a
        fm[i, 0] += value * m0
        fm[i, 1] += value * m1
        if dim == 3:
            fm[i, 2] += value * m2
        en[i] += value * e
        tri_mass[r] = value * a
    return area, fm, en, tri_mass


@njit(cache=True)
def _flat_nodes(tri, lo, hi, bary, w):  # pragma: no cover - compiled
    """Nodes (m, q, dim) and area weights (m, q) of a planar rule on flat triangles lo:hi."""
    dim = tri.shape[2]
    m = hi - lo
    q = w.shape[0]
    nodes = np.empty((m, q, dim))
    wts = np.empty((m, q))
    for j in range(m):
        r = lo + j
        a = tri[r, 0]
        b = tri[r, 1]
        c = tri[r, 2]
        jac = flat_tri_jacobian(a, b, c, dim)
        for i in range(q):
            for k in range(dim):
                nodes[j, i, k] = bary[i, 0] * a[k] + bary[i, 1] * b[k] + bary[i, 2] * c[k]
            wts[j, i] = w[i] * jac
    return nodes, wts


@njit(cache=True)
def _flat_accumulate(cell, lo, z, nodes, vals, mass, fm, en, tri_mass):  # pragma: no cover
    m = nodes.shape[0]
    q = nodes.shape[1]
    dim = nodes.shape[2]
    for j in range(m):
        r = lo + j
        i = cell[r]
        s = 0.0
        se = 0.0
        for k in range(q):
            val = vals[j, k]
            s += val
            d2 = 0.0
            for c in range(dim):
                x = nodes[j, k, c]
                fm[i, c] += val * x
                d = x - z[i, c]
                d2 += d * d
            se += val * d2
        mass[i] += s
        en[i] += se
        tri_mass[r] = s


def flat_moments(cell: np.ndarray, tri: np.ndarray, z: np.ndarray, *, density, rule=None,
                 values: DensityValues | None = None):
    """Moments of cells given as flat fan triangles (pieces layout).

    Parameters
    ----------
    cell : (m,) int64
        The cell of each triangle.
    tri : (m, 3, dim) float
        Triangle corners (in R^2: counter-clockwise for a positive area).
    z : (n, dim) float
        The generators (energies are measured from them).
    density : Density
        ρ.
    rule : (bary, weights), optional
        Planar rule for a non-constant density.
    values : DensityValues, optional
        The density evaluator at the nodes.

    Returns
    -------
    area, mass : (n,) float
    first_moment : (n, dim) float
    energy : (n,) float
    tri_mass : (m,) float
        ``∫ ρ dA`` of each triangle (for kite masses).
    """
    n = len(z)
    cell = np.ascontiguousarray(cell, dtype=np.int64)
    tri = np.ascontiguousarray(tri, dtype=np.float64)
    if density.is_constant:
        value = density.constant_value(z[:1])
        area, fm, en, tri_mass = _flat_constant(cell, cell, tri, z, n, value)
        return area, value * area, fm, en, tri_mass
    bary, w = rule
    vals = values if values is not None else DensityValues(density)
    dim = z.shape[1]
    mass = np.zeros(n)
    fm = np.zeros((n, dim))
    en = np.zeros(n)
    tri_mass = np.empty(len(cell))
    for lo in range(0, len(cell), _QCHUNK):
        hi = min(lo + _QCHUNK, len(cell))
        nodes, wts = _flat_nodes(tri, lo, hi, bary, w)
        m_, q = wts.shape
        rho = vals(nodes.reshape(-1, dim)).reshape(m_, q)
        _flat_accumulate(cell, lo, z, nodes, rho * wts, mass, fm, en, tri_mass)
    area, _, _, _ = _flat_constant(cell, cell, tri, z, n, 1.0)
    check_not_all_zero(mass, density.name)
    return area, mass, fm, en, tri_mass


def adjacency_kites(cell: np.ndarray, neighbour: np.ndarray, tri_mass: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Adjacent cell pairs and kite masses from fan triangles tagged with the neighbour
    across their outer edge (pieces layout; a negative tag: the domain's boundary).

    Returns
    -------
    edges : (ne, 2) int64
        ``i < j`` pairs, each once, sorted.
    kite_mass : (ne,) float
        The summed masses of the triangles of i against j and of j against i.
    boundary_mass : (n,) float
        Per cell, the mass of its triangles against the boundary (eq. 8's ``τ_k``).
    """
    keep = neighbour >= 0
    i = cell[keep]
    j = neighbour[keep]
    lo = np.minimum(i, j)
    hi = np.maximum(i, j)
    n = int(max(cell.max(initial=-1), neighbour.max(initial=-1))) + 1
    key = lo.astype(np.int64) * n + hi
    uniq, inv = np.unique(key, return_inverse=True)
    kite = np.bincount(inv, weights=tri_mass[keep], minlength=len(uniq))
    edges = np.stack([uniq // n, uniq % n], axis=1).astype(np.int64)
    boundary = np.bincount(cell[~keep], weights=tri_mass[~keep], minlength=n)
    return edges, kite, boundary
