"""Quadrature rules on the reference triangle, and their use on spherical triangles.

A rule of degree ``d`` integrates every polynomial of total degree <= d on the reference
triangle {s, t >= 0, s + t <= 1} exactly.  Degrees 1 and 2 use the classical 1- and 3-point
symmetric rules, degree 3 and 4 Dunavant's 6-point rule (1985, positive weights, interior
nodes), degree 5 Radon's 7-point rule (closed form); higher degrees use the conical
(collapsed) Gauss-Jacobi x Gauss-Legendre product rule with ceil((d + 1) / 2)^2 points
(Stroud).  The symmetric rules need about half the points of the product rule of the same
degree, which is what a variable density's moments cost.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.special import roots_jacobi, roots_legendre

from .._validate import positive_int

__all__ = ["triangle_rule", "spherical_triangle_rule", "gauss_legendre", "DEFAULT_DEGREE",
           "MAX_DEGREE"]


def gauss_legendre(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """The Gauss-Legendre rule of ``nodes`` points on [0, 1] (exact to degree 2 nodes - 1).

    Returns
    -------
    s : (nodes,) float
        Points in (0, 1), increasing.
    w : (nodes,) float
        Weights, summing to 1.
    """
    t, w = roots_legendre(positive_int(nodes, name="nodes"))
    return 0.5 * (np.asarray(t) + 1.0), 0.5 * np.asarray(w)

#: quadrature degree of the moments for a non-constant density when none is asked for
DEFAULT_DEGREE = 4

#: the highest degree accepted (the conical product rule then has 121 points per triangle)
MAX_DEGREE = 20


@lru_cache(maxsize=64)
def _rule(degree: int) -> tuple[np.ndarray, np.ndarray]:
    if degree <= 1:
        return np.array([[1 / 3, 1 / 3, 1 / 3]]), np.array([0.5])
    if degree == 2:
        bary = np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])
        return bary, np.full(3, 1 / 6)
    if degree <= 4:  # Dunavant (1985), degree 4, 6 points
        return _symmetric([(0.44594849091596488632, 0.22338158967801146570),
                           (0.09157621350977074346, 0.10995174365532186764)])
    if degree == 5:  # Radon (1948), degree 5, 7 points
        r = np.sqrt(15.0)
        bary, w = _symmetric([((6 - r) / 21, (155 - r) / 1200), ((6 + r) / 21, (155 + r) / 1200)])
        return (np.vstack([[1 / 3, 1 / 3, 1 / 3], bary]), np.concatenate([[0.225 / 2], w]))
    q = (degree + 2) // 2
    xj, wj = roots_jacobi(q, 1.0, 0.0)  # weight (1 - x) on [-1, 1]
    xl, wl = roots_legendre(q)
    xi = (xj + 1) / 2  # in [0, 1], weight (1 - xi) after scaling
    wxi = wj / 4  # (1 - x) dx = 2 (1 - xi) * 2 dxi  -> factor 1/4
    eta = (xl + 1) / 2
    weta = wl / 2
    s = np.repeat(xi, q)
    t = (1 - s) * np.tile(eta, q)
    w = np.repeat(wxi, q) * np.tile(weta, q)
    bary = np.stack([1 - s - t, s, t], axis=1)
    return bary, w


def _symmetric(orbits) -> tuple[np.ndarray, np.ndarray]:
    """Nodes ``(1 - 2a, a, a)`` and its permutations with weight ``w`` (of a rule whose weights
    sum to 1) for each ``(a, w)``; weights returned summing to 1/2 (the triangle's area)."""
    bary, wts = [], []
    for a, w in orbits:
        c = 1.0 - 2.0 * a
        bary += [[c, a, a], [a, c, a], [a, a, c]]
        wts += [w / 2] * 3
    return np.array(bary), np.array(wts)


def triangle_rule(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric nodes ``(q, 3)`` and weights ``(q,)`` (summing to 1/2) of a degree-``degree`` rule.

    Parameters
    ----------
    degree : int
        Polynomial degree integrated exactly on the reference triangle, >= 1.
    """
    degree = positive_int(degree, name="degree")
    if degree > MAX_DEGREE:
        from ..errors import InputError

        raise InputError(f"degree must be <= {MAX_DEGREE}, got {degree}")
    bary, w = _rule(degree)
    return bary.copy(), w.copy()


def spherical_triangle_rule(z: np.ndarray, a: np.ndarray, b: np.ndarray, degree: int):
    """Quadrature nodes and weights on spherical triangles ``(z, a, b)`` of the unit sphere.

    The flat triangle is mapped radially onto the sphere; the Jacobian of that map is
    ``det(z, a, b) / |y|^3`` for the flat point ``y``, so the weights include it and the rule
    converges to the exact spherical integral as ``degree`` grows.

    Parameters
    ----------
    z, a, b : (m, 3) ndarray of float
        Unit vectors, corners of counter-clockwise spherical triangles.
    degree : int
        Degree of the underlying planar rule.

    Returns
    -------
    nodes : (m, q, 3) ndarray of float
        Unit vectors.
    weights : (m, q) ndarray of float
        Area weights (steradians), signed like the triangle's orientation.
    """
    from ..tessellation.engine import sph_fan_rule

    bary, w = triangle_rule(degree)
    f = np.ascontiguousarray
    return sph_fan_rule(f(z, dtype=float), f(a, dtype=float), f(b, dtype=float), f(bary), w)
