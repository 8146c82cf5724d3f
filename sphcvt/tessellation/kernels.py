"""The formulas of the moment engine, once each, as compiled (numba) inline kernels.

Every cell of every surface is integrated as a union of *fan triangles* ``(z, a, b)``: the
generator (or an in-plane anchor) and two consecutive corners of the cell (or of a clipped
piece of it).  These kernels hold the closed forms and the quadrature maps of one such triangle:

Spherical triangles (unit sphere; the sphere's fast path)
    * :func:`det3` -- the triple product ``a · (b × c)``;
    * :func:`sph_tri_area` -- the signed area ``2 atan2(det(z, a, b), 1 + z·a + a·b + b·z)``
      (Van Oosterom & Strackee 1983, determinant on differences for small triangles);
    * :func:`arc_moment` -- ``½ θ n`` of a directed great-circle arc: its share of ``∫ x dA``;
    * :func:`facet_normal` -- ``(b - a) × (c - a)``: the direction of a triangle's circumcentre;
    * :func:`sph_rule_node` -- a planar rule's node mapped radially onto the sphere with its
      Jacobian ``det(z, a, b) / |y|^3``.

Flat triangles in R^2 or R^3 (planar surfaces, restricted Voronoi pieces)
    * :func:`flat_tri_moments` -- area, ``∫ x dA`` and ``∫ |x - p|^2 dA`` in closed form
      (second moment about a point ``p``: ``A/6 (|e1|^2 + |e2|^2 + e1·e2) + ...``).

Kernels are ``inline="always"`` so the loops that use them (over CSR cells, Delaunay edges,
clipped pieces) compile them in place.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["det3", "sph_tri_area", "arc_moment", "facet_normal", "sph_rule_node",
           "sph_fan_nodes_into", "flat_tri_jacobian", "flat_tri_moments", "circumcentres"]


@njit(cache=True, inline="always")
def det3(a0, a1, a2, b0, b1, b2, c0, c1, c2):  # pragma: no cover - compiled
    """``a · (b × c)``."""
    return a0 * (b1 * c2 - b2 * c1) + a1 * (b2 * c0 - b0 * c2) + a2 * (b0 * c1 - b1 * c0)


@njit(cache=True, inline="always")
def sph_tri_area(z0, z1, z2, a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """Signed spherical excess of the triangle ``(z, a, b)`` of unit vectors (steradians)."""
    det = det3(z0, z1, z2, a0 - z0, a1 - z1, a2 - z2, b0 - z0, b1 - z1, b2 - z2)
    den = 1.0 + (z0 * a0 + z1 * a1 + z2 * a2) + (a0 * b0 + a1 * b1 + a2 * b2) + (
        b0 * z0 + b1 * z1 + b2 * z2)
    return 2.0 * np.arctan2(det, den)


@njit(cache=True, inline="always")
def arc_moment(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """``½ θ n`` of the directed great-circle arc ``a -> b`` (unit vectors; θ the arc length,
    n the unit normal ``a x b / |a x b|``): the arc's share of a cell's ``∫ x dA``."""
    c0 = a1 * b2 - a2 * b1
    c1 = a2 * b0 - a0 * b2
    c2 = a0 * b1 - a1 * b0
    s = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    if s > 0.0:
        f = 0.5 * np.arctan2(s, a0 * b0 + a1 * b1 + a2 * b2) / s
    else:
        f = 0.0
    return f * c0, f * c1, f * c2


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


@njit(cache=True)
def circumcentres(u, tri, rel_zero):  # pragma: no cover - compiled
    """Circumcentres on the unit sphere of counter-clockwise triangles of unit vectors.

    Returns ``(v, ok)``: ``v[t]`` the normalised :func:`facet_normal` of triangle t, and
    ``ok`` False when a triangle is degenerate (normal below ``rel_zero`` times its scale).
    """
    nt = tri.shape[0]
    v = np.empty((nt, 3))
    ok = True
    for t in range(nt):
        c0, c1, c2, scale = facet_normal(u, tri[t, 0], tri[t, 1], tri[t, 2])
        norm = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if norm <= rel_zero * scale:
            ok = False
            norm = 1.0
        v[t, 0] = c0 / norm
        v[t, 1] = c1 / norm
        v[t, 2] = c2 / norm
    return v, ok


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
