"""Exact references the geodesic solver is checked against (tests and validation only).

* :func:`rectangle_lloyd` -- Lloyd's algorithm for the Euclidean CVT of a rectangle with exact
  cells: the Voronoi diagram of the generators and their mirror images in the four sides,
  whose cells of the original generators are exactly the cells clipped to the rectangle.
* :func:`developable_reference` -- the CVT of the developable surface z = -x² as the CVT of the
  unrolled rectangle, mapped back to the parameter plane.
* :func:`sampled_power_masses` -- masses of the exact Euclidean additively weighted diagram
  argmin_k |x - y_k| - w_k in a rectangle, by a fine midpoint grid.
"""

from __future__ import annotations

import numpy as np

from .manifolds import roll_parabola, unroll_parabola

__all__ = ["rectangle_lloyd", "developable_reference", "sampled_power_masses",
           "polygon_centroid"]


def polygon_centroid(poly: np.ndarray) -> tuple[float, np.ndarray]:
    """Area and centroid of a simple polygon (m, 2) (shoelace formula)."""
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = 0.5 * cross.sum()
    c = np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6 * a)
    return abs(a), c


def rectangle_lloyd(points, bounds, *, tol: float = 1e-12, max_iter: int = 100000):
    """Euclidean CVT of the rectangle ``bounds`` = (x0, x1, y0, y1) by Lloyd's algorithm with
    exact cells, from ``points`` (K, 2).  Returns (generators, iterations)."""
    from scipy.spatial import Voronoi

    x0, x1, y0, y1 = bounds
    p = np.array(points, dtype=float, copy=True)
    for it in range(1, max_iter + 1):
        mir = [p,
               np.c_[2 * x0 - p[:, 0], p[:, 1]], np.c_[2 * x1 - p[:, 0], p[:, 1]],
               np.c_[p[:, 0], 2 * y0 - p[:, 1]], np.c_[p[:, 0], 2 * y1 - p[:, 1]]]
        vor = Voronoi(np.concatenate(mir))
        new = np.empty_like(p)
        for k in range(len(p)):
            reg = vor.regions[vor.point_region[k]]
            poly = vor.vertices[reg]
            c = poly.mean(axis=0)
            ang = np.arctan2(poly[:, 1] - c[1], poly[:, 0] - c[0])
            _, new[k] = polygon_centroid(poly[np.argsort(ang)])
        move = np.abs(new - p).max()
        p = new
        if move < tol:
            return p, it
    return p, max_iter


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
