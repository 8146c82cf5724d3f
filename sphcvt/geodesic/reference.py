"""Exact references the geodesic solver is checked against (tests and validation only).

* :func:`rectangle_lloyd` -- the Euclidean CVT of a rectangle by the library's Lloyd iteration
  on a polygon (exactly clipped Voronoi cells; :mod:`sphcvt.surfaces.polygon`).
* :func:`developable_reference` -- the CVT of the developable surface z = -x² as the CVT of the
  unrolled rectangle, mapped back to the parameter plane.
* :func:`sampled_power_masses` -- masses of the exact Euclidean additively weighted diagram
  argmin_k |x - y_k| - w_k in a rectangle, by a fine midpoint grid.
"""

from __future__ import annotations

import numpy as np

from .manifolds import roll_parabola, unroll_parabola

__all__ = ["rectangle_lloyd", "developable_reference", "sampled_power_masses"]


def rectangle_lloyd(points, bounds, *, tol: float = 1e-12, max_iter: int = 100000):
    """Euclidean CVT of the rectangle ``bounds`` = (x0, x1, y0, y1) from ``points`` (K, 2):
    the library's Lloyd iteration on a :class:`sphcvt.surfaces.polygon.Polygon` (Voronoi cells
    clipped exactly, closed-form moments).  Returns (generators, iterations)."""
    from ..optimize import StopRule
    from ..optimize.lloyd import lloyd
    from ..surfaces.polygon import Polygon

    x0, x1, y0, y1 = bounds
    square = Polygon([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    res = lloyd(np.asarray(points, float), surface=square,
                stop=StopRule(tol=tol, max_evals=max_iter + 1))
    return np.asarray(res.points), int(res.iterations)


def developable_reference(points, bounds=(-1.0, 1.0, 0.0, 1.0), *, tol: float = 1e-12):
    """Geodesic CVT of z = -x² over ``bounds`` from parameter points (K, 2): unroll
    x -> s(x), Euclidean CVT of the rectangle, roll back.  Returns (generators, iterations)."""
    p = np.asarray(points, float)
    x0, x1, y0, y1 = bounds
    flat = np.c_[unroll_parabola(p[:, 0]), p[:, 1]]
    rb = (float(unroll_parabola(x0)), float(unroll_parabola(x1)), y0, y1)
    q, it = rectangle_lloyd(flat, rb, tol=tol)
    return np.c_[roll_parabola(q[:, 0]), q[:, 1]], it


def sampled_power_masses(generators, weights, bounds=(0.0, 1.0, 0.0, 1.0), *,
                         n: int = 1000, density=None) -> np.ndarray:
    """Masses of the cells argmin_k |x - y_k| - w_k on an n × n midpoint grid of the rectangle
    (ρ = 1 unless ``density`` (callable on (m, 2)) is given)."""
    x0, x1, y0, y1 = bounds
    gx = x0 + (np.arange(n) + 0.5) * (x1 - x0) / n
    gy = y0 + (np.arange(n) + 0.5) * (y1 - y0) / n
    cell = (x1 - x0) * (y1 - y0) / n ** 2
    y = np.asarray(generators, float)
    w = np.asarray(weights, float)
    out = np.zeros(len(y))
    for row in np.array_split(np.arange(n), max(1, n // 100)):
        X, Y = np.meshgrid(gx, gy[row])
        P = np.stack([X.ravel(), Y.ravel()], axis=1)
        d = np.sqrt(((P[:, None, :] - y[None]) ** 2).sum(axis=2)) - w[None]
        lab = d.argmin(axis=1)
        r = np.ones(len(P)) if density is None else density(P)
        out += np.bincount(lab, r * cell, minlength=len(y))
    return out
