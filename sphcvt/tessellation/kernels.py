"""The formulas of the moment engine, once each, as compiled (numba) inline kernels.

Every cell of every surface is integrated as a union of *fan triangles* ``(z, a, b)``: the
generator (or an in-plane anchor) and two consecutive corners of the cell (or of a clipped
piece of it).  These kernels hold the closed forms and the quadrature maps of one such triangle:

Spherical triangles (unit sphere; the sphere's fast path)
    * :func:`det3` -- the triple product ``a · (b × c)``;
    * :func:`sph_tri_area` -- the signed area ``2 atan2(det(z, a, b), 1 + z·a + a·b + b·z)``
      (Van Oosterom & Strackee 1983, determinant on differences for small triangles);
    * :func:`arc_moment` -- ``½ θ n`` of a directed great-circle arc: its share of ``∫ x dA``;
      :func:`edge_arc_moment` -- the same for a Voronoi edge, computed from one side chosen by
      the cells' numbers (so that the value does not depend on which side a loop reaches first);
    * :func:`facet_normal` -- ``(b - a) × (c - a)``: the direction of a triangle's circumcentre;
    * :func:`sph_rule_node` -- a planar rule's node mapped radially onto the sphere with its
      Jacobian ``det(z, a, b) / |y|^3``.

Flat triangles in R^2 or R^3 (planar surfaces, restricted Voronoi pieces)
    * :func:`flat_tri_moments` -- area, ``∫ x dA`` and ``∫ |x - p|^2 dA`` in closed form
      (second moment about a point ``p``: ``A/6 (|e1|^2 + |e2|^2 + e1·e2) + ...``).

Accumulation
    * :func:`two_sum` -- Knuth's error-free sum (also the building block of the exact
      predicates in :mod:`sphcvt.sphere.delaunay`); :func:`comp_add` -- one step of
      compensated summation (Ogita, Rump & Oishi 2005, Sum2: TwoSum and a running error term).
      Cells add their fan triangles with it: a cell's sum is then as accurate as if summed in
      twice the working precision and rounded once, so its value does not depend on the order
      in which a loop visits the terms (but for exact sums within ~ε² of a rounding boundary)
      -- a block of a distributed evaluation and the serial evaluator agree bitwise on every
      cell whatever their triangle orders (issue 16; measured on up to 655,362 cells).

Kernels are ``inline="always"`` so the loops that use them (over CSR cells, Delaunay edges,
clipped pieces) compile them in place.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .._threads import run_ranges

__all__ = ["det3", "sph_tri_area", "arc_moment", "edge_arc_moment", "two_sum", "comp_add",
           "facet_normal", "sph_rule_node", "sph_fan_nodes_into", "flat_tri_jacobian",
           "flat_tri_moments", "circumcentres"]


@njit(cache=True, inline="always")
def det3(a0, a1, a2, b0, b1, b2, c0, c1, c2):  # pragma: no cover - compiled
    """``a · (b × c)``."""
    return a0 * (b1 * c2 - b2 * c1) + a1 * (b2 * c0 - b0 * c2) + a2 * (b0 * c1 - b1 * c0)


@njit(cache=True, inline="always")
def sph_tri_area(z0, z1, z2, a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """Signed spherical excess of the triangle ``(z, a, b)`` of unit vectors (steradians).

    ``det² + den² = 2 (1 + z·a)(1 + a·b)(1 + b·z)``, so the rounding of ``den`` (~1e-16) is
    amplified where two corners are nearly antipodal (a cell reaching almost to the antipode
    of its generator: points in a tiny cap or a hemisphere).  Such triangles (a side longer
    than 2π/3) are cut at the midpoints of their sides instead (:func:`_sph_tri_area_split`),
    which leaves only the inherent sensitivity of a near-antipodal side's great circle.
    """
    za = z0 * a0 + z1 * a1 + z2 * a2
    ab = a0 * b0 + a1 * b1 + a2 * b2
    bz = b0 * z0 + b1 * z1 + b2 * z2
    if za < -0.5 or ab < -0.5 or bz < -0.5:
        return _sph_tri_area_split(z0, z1, z2, a0, a1, a2, b0, b1, b2)
    det = det3(z0, z1, z2, a0 - z0, a1 - z1, a2 - z2, b0 - z0, b1 - z1, b2 - z2)
    return 2.0 * np.arctan2(det, 1.0 + za + ab + bz)


@njit(cache=True)
def _sph_tri_area_split(z0, z1, z2, a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """:func:`sph_tri_area` of a triangle with a side near π: the signed sum over its
    midpoint subdivision (4 triangles, each side halved; repeated up to 8 levels deep).
    The midpoint of a minor arc ``x -> y`` is ``(x + y) / |x + y|``."""
    stack = np.empty((64, 9))
    depth = np.empty(64, np.int64)
    stack[0, 0], stack[0, 1], stack[0, 2] = z0, z1, z2
    stack[0, 3], stack[0, 4], stack[0, 5] = a0, a1, a2
    stack[0, 6], stack[0, 7], stack[0, 8] = b0, b1, b2
    depth[0] = 0
    top = 1
    total = 0.0
    while top > 0:
        top -= 1
        t = stack[top].copy()
        d = depth[top]
        za = t[0] * t[3] + t[1] * t[4] + t[2] * t[5]
        ab = t[3] * t[6] + t[4] * t[7] + t[5] * t[8]
        bz = t[6] * t[0] + t[7] * t[1] + t[8] * t[2]
        if (za >= -0.5 and ab >= -0.5 and bz >= -0.5) or d >= 8 or top + 4 > 64:
            det = det3(t[0], t[1], t[2], t[3] - t[0], t[4] - t[1], t[5] - t[2],
                       t[6] - t[0], t[7] - t[1], t[8] - t[2])
            total += 2.0 * np.arctan2(det, 1.0 + za + ab + bz)
            continue
        m = np.empty(9)  # midpoints of z-a, a-b, b-z
        for k, (p, q) in enumerate(((0, 3), (3, 6), (6, 0))):
            x0 = t[p] + t[q]
            x1 = t[p + 1] + t[q + 1]
            x2 = t[p + 2] + t[q + 2]
            r = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
            if r == 0.0:  # exactly antipodal: no minor arc; keep the plain formula
                r = 1.0
            m[3 * k], m[3 * k + 1], m[3 * k + 2] = x0 / r, x1 / r, x2 / r
        # (z, m_za, m_bz), (m_za, a, m_ab), (m_bz, m_ab, b), (m_za, m_ab, m_bz)
        for corners in ((t[0:3], m[0:3], m[6:9]), (m[0:3], t[3:6], m[3:6]),
                        (m[6:9], m[3:6], t[6:9]), (m[0:3], m[3:6], m[6:9])):
            stack[top, 0:3] = corners[0]
            stack[top, 3:6] = corners[1]
            stack[top, 6:9] = corners[2]
            depth[top] = d + 1
            top += 1
    return total


@njit(cache=True, inline="always")
def arc_moment(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """``½ θ n`` of the directed great-circle arc ``a -> b`` (unit vectors; θ the arc length,
    n the unit normal ``a x b / |a x b|``): the arc's share of a cell's ``∫ x dA``.

    ``a x b`` is evaluated as ``a x (b - a)``: for a short arc the difference is exact, so the
    normal keeps its relative accuracy (``a x b`` of nearly parallel vectors loses it: the
    centroid of a cell 1e-7 wide would be off by 1e-3 of its width)."""
    d0 = b0 - a0
    d1 = b1 - a1
    d2 = b2 - a2
    c0 = a1 * d2 - a2 * d1
    c1 = a2 * d0 - a0 * d2
    c2 = a0 * d1 - a1 * d0
    s = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    if s > 0.0:
        f = 0.5 * np.arctan2(s, a0 * b0 + a1 * b1 + a2 * b2) / s
    else:
        f = 0.0
    return f * c0, f * c1, f * c2


@njit(cache=True, inline="always")
def edge_arc_moment(p1, p2, a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """:func:`arc_moment` of the Voronoi edge ``a -> b`` (counter-clockwise around cell
    ``p1``, clockwise around ``p2``) as cell ``p1``'s share, evaluated from the side of the
    cell with the lower number: ``arc_moment(a, b)`` if ``p1 < p2``, else ``-arc_moment(b,
    a)`` (equal in exact arithmetic; in floating point they differ in the last bits, and the
    choice must not depend on the order in which a loop meets the edge)."""
    low = p1 < p2  # selects, not a branch (its outcome is random along a loop)
    x0, x1, x2 = (a0 if low else b0), (a1 if low else b1), (a2 if low else b2)
    y0, y1, y2 = (b0 if low else a0), (b1 if low else a1), (b2 if low else a2)
    sg = 1.0 if low else -1.0
    m0, m1, m2 = arc_moment(x0, x1, x2, y0, y1, y2)
    return sg * m0, sg * m1, sg * m2


@njit(cache=True, inline="always")
def two_sum(a, b):  # pragma: no cover - compiled
    """Knuth's TwoSum: ``(x, y)`` with ``x = fl(a + b)`` and ``x + y = a + b`` exactly."""
    x = a + b
    bv = x - a
    av = x - bv
    return x, (a - av) + (b - bv)


@njit(cache=True, inline="always")
def comp_add(s, c, x):  # pragma: no cover - compiled
    """One step of compensated summation: ``(fl(s + x), c + e)`` with ``e`` the exact
    rounding error of ``s + x`` (:func:`two_sum`); the sum is ``s + c`` at the end."""
    t, e = two_sum(s, x)
    return t, c + e


@njit(cache=True, inline="always")
def facet_normal(unit, i0, i1, i2):  # pragma: no cover - compiled
    """``(b - a) x (c - a)`` of the facet of points ``(i0, i1, i2)`` and the scale
    ``|b - a|^2 + |c - a|^2`` against which a (near) zero normal is judged."""
    u0 = unit[i1, 0] - unit[i0, 0]
    u1 = unit[i1, 1] - unit[i0, 1]
    u2 = unit[i1, 2] - unit[i0, 2]
    w0 = unit[i2, 0] - unit[i0, 0]
    w1 = unit[i2, 1] - unit[i0, 1]
    w2 = unit[i2, 2] - unit[i0, 2]
    c0 = u1 * w2 - u2 * w1
    c1 = u2 * w0 - u0 * w2
    c2 = u0 * w1 - u1 * w0
    return c0, c1, c2, u0 * u0 + u1 * u1 + u2 * u2 + w0 * w0 + w1 * w1 + w2 * w2


@njit(cache=True, inline="always")
def _dist2(u, i, j):  # pragma: no cover - compiled
    d0 = u[i, 0] - u[j, 0]
    d1 = u[i, 1] - u[j, 1]
    d2 = u[i, 2] - u[j, 2]
    return d0 * d0 + d1 * d1 + d2 * d2


@njit(cache=True, inline="always")
def _largest_angle_first(u, i0, i1, i2):  # pragma: no cover - compiled
    """The rotation of the counter-clockwise triangle ``(i0, i1, i2)`` that starts at its
    largest angle (opposite the longest edge; ties: the lowest vertex number).  Symmetric in
    the rotation given: the squared lengths are the same numbers from either end."""
    L0 = _dist2(u, i1, i2)  # opposite i0
    L1 = _dist2(u, i2, i0)  # opposite i1
    L2 = _dist2(u, i0, i1)  # opposite i2
    best, bl, bi = 0, L0, i0
    if L1 > bl or (L1 == bl and i1 < bi):
        best, bl, bi = 1, L1, i1
    if L2 > bl or (L2 == bl and i2 < bi):
        best = 2
    if best == 1:
        return i1, i2, i0
    if best == 2:
        return i2, i0, i1
    return i0, i1, i2


@njit(cache=True, nogil=True)
def _circumcentres_into(u, tri, rel_zero, v, lo, hi):  # pragma: no cover - compiled
    """:func:`circumcentres` of the triangles ``lo <= t < hi`` into ``v``; False when one of
    them is degenerate."""
    ok = True
    for t in range(lo, hi):
        i0, i1, i2 = _largest_angle_first(u, tri[t, 0], tri[t, 1], tri[t, 2])
        c0, c1, c2, scale = facet_normal(u, i0, i1, i2)
        norm = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if norm <= rel_zero * scale:
            ok = False
            norm = 1.0
        v[t, 0] = c0 / norm
        v[t, 1] = c1 / norm
        v[t, 2] = c2 / norm
    return ok


def circumcentres(u, tri, rel_zero):
    """Circumcentres on the unit sphere of counter-clockwise triangles of unit vectors.

    Returns ``(v, ok)``: ``v[t]`` the normalised :func:`facet_normal` of triangle t, and ``ok``
    False when a triangle is degenerate (normal below ``rel_zero`` times its scale).

    The normal is taken from the vertex at the triangle's largest angle (opposite its longest
    edge; equal lengths: the lower-numbered vertex), whatever the rotation the triangle is
    stored in: the two edges from there are the short ones, so the cross product is as
    accurate as the formula allows, and the rounding does not depend on the storage (the
    serial evaluator and a distributed block agree bitwise).  Large sets are split among
    the kernels' threads (:func:`sphcvt.set_num_threads`; the same values).
    """
    nt = tri.shape[0]
    v = np.empty((nt, 3))
    oks = run_ranges(lambda lo, hi: _circumcentres_into(u, tri, rel_zero, v, lo, hi), nt)
    return v, all(oks)


@njit(cache=True, inline="always")
def sph_rule_node(s0, s1, s2, w, det, z0, z1, z2, a0, a1, a2, b0, b1, b2):  # pragma: no cover
    """Node ``y / |y|`` of barycentric ``(s0, s1, s2)`` on the flat triangle ``(z, a, b)``,
    mapped radially to the unit sphere, and its weight ``w det / |y|^3`` (``det`` =
    ``det(z, a - z, b - z)``, twice the signed volume of the cone)."""
    y0 = s0 * z0 + s1 * a0 + s2 * b0
    y1 = s0 * z1 + s1 * a1 + s2 * b1
    y2 = s0 * z2 + s1 * a2 + s2 * b2
    ny = np.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    return y0 / ny, y1 / ny, y2 / ny, w * det / (ny * ny * ny)


@njit(cache=True, inline="always")
def sph_fan_nodes_into(nodes, wts, r, bary, w, z0, z1, z2, a0, a1, a2, b0, b1, b2
                       ):  # pragma: no cover - compiled
    """Write the nodes and weights of a planar rule on the spherical triangle ``(z, a, b)``
    (mapped radially, :func:`sph_rule_node`) into row ``r`` of ``nodes (m, q, 3)`` and
    ``wts (m, q)``."""
    det = det3(z0, z1, z2, a0 - z0, a1 - z1, a2 - z2, b0 - z0, b1 - z1, b2 - z2)
    for i in range(w.shape[0]):
        x0, x1, x2, wt = sph_rule_node(bary[i, 0], bary[i, 1], bary[i, 2], w[i], det,
                                       z0, z1, z2, a0, a1, a2, b0, b1, b2)
        nodes[r, i, 0] = x0
        nodes[r, i, 1] = x1
        nodes[r, i, 2] = x2
        wts[r, i] = wt


@njit(cache=True, inline="always")
def flat_tri_jacobian(a, b, c, dim):  # pragma: no cover - compiled
    """Twice the area of the flat triangle ``(a, b, c)``: signed (counter-clockwise
    positive) in R^2, ``|(b - a) x (c - a)|`` in R^3."""
    ab0 = b[0] - a[0]
    ab1 = b[1] - a[1]
    ac0 = c[0] - a[0]
    ac1 = c[1] - a[1]
    if dim == 2:
        return ab0 * ac1 - ab1 * ac0
    ab2 = b[2] - a[2]
    ac2 = c[2] - a[2]
    x0 = ab1 * ac2 - ab2 * ac1
    x1 = ab2 * ac0 - ab0 * ac2
    x2 = ab0 * ac1 - ab1 * ac0
    return np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)


@njit(cache=True, inline="always")
def flat_tri_moments(p, a, b, c, dim):  # pragma: no cover - compiled
    """Closed-form moments of the flat triangle ``(a, b, c)`` (points of R^dim, dim 2 or 3).

    Returns ``(area, m0, m1, m2, energy)``: the area (signed by orientation in R^2, positive
    in R^3), ``∫ x dA`` (m2 = 0 in R^2) and ``∫ |x - p|^2 dA``.  With ``e_k`` the corners
    relative to ``p`` the second moment is ``A/6 (|e_a|^2 + |e_b|^2 + |e_c|^2 + e_a·e_b +
    e_b·e_c + e_c·e_a)``.
    """
    area = 0.5 * flat_tri_jacobian(a, b, c, dim)
    if dim == 2:
        ea2 = 0.0
        eb2 = 0.0
        ec2 = 0.0
    else:
        ea2 = a[2] - p[2]
        eb2 = b[2] - p[2]
        ec2 = c[2] - p[2]
    ea0 = a[0] - p[0]
    ea1 = a[1] - p[1]
    eb0 = b[0] - p[0]
    eb1 = b[1] - p[1]
    ec0 = c[0] - p[0]
    ec1 = c[1] - p[1]
    s = (ea0 * ea0 + ea1 * ea1 + ea2 * ea2 + eb0 * eb0 + eb1 * eb1 + eb2 * eb2
         + ec0 * ec0 + ec1 * ec1 + ec2 * ec2
         + ea0 * eb0 + ea1 * eb1 + ea2 * eb2 + eb0 * ec0 + eb1 * ec1 + eb2 * ec2
         + ec0 * ea0 + ec1 * ea1 + ec2 * ea2)
    third = area / 3.0
    m0 = third * (a[0] + b[0] + c[0])
    m1 = third * (a[1] + b[1] + c[1])
    m2 = 0.0 if dim == 2 else third * (a[2] + b[2] + c[2])
    return area, m0, m1, m2, area * s / 6.0
