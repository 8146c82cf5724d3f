"""Parametric surfaces through their induced metric g = JᵀJ on the parameter domain.

Camilli & Festa (2023), Test 4: the cylinder (29), the torus (30)-(31), the hyperbolic
paraboloid (32); and the developable surface z = -x², which is isometric to a rectangle (its
geodesic CVT is the Euclidean CVT of the unrolled rectangle, mapped back).

Each surface gives the parameter bounds, the periods, the metric (a callable on (m, 2)
parameter points returning (m, 2, 2)) and the embedding into R³.

The paper's (31) prints the torus metric as diag((R + r cos y)², r²), which belongs to the
parametrisation with the tube angle in y; with (30) as printed (tube angle x) the induced metric
is diag(r², (R + r cos x)²).  We use the metric induced by the embedding we return.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .._validate import positive_float
from ..errors import InputError
from ..surfaces.developable import parabola_arclength as unroll_parabola
from ..surfaces.developable import parabola_x_at_arclength as roll_parabola

__all__ = ["ParametricSurface", "cylinder", "torus", "hyperbolic_paraboloid", "developable",
           "unroll_parabola", "roll_parabola"]


@dataclass
class ParametricSurface:
    """A surface X(x, y) over a parameter rectangle.

    Attributes
    ----------
    name : str
    bounds : (x0, x1, y0, y1)
    periodic : (bool, bool)
    metric : callable (m, 2) -> (m, 2, 2)
        The induced metric g = JᵀJ.
    embed : callable (m, 2) -> (m, 3)
    """

    name: str
    bounds: tuple[float, float, float, float]
    periodic: tuple[bool, bool]
    metric: Callable[[np.ndarray], np.ndarray]
    embed: Callable[[np.ndarray], np.ndarray]

    def area_element(self, p) -> np.ndarray:
        g = self.metric(np.asarray(p, float))
        return np.sqrt(g[:, 0, 0] * g[:, 1, 1] - g[:, 0, 1] ** 2)


def _diag(a, b):
    out = np.zeros((len(a), 2, 2))
    out[:, 0, 0] = a
    out[:, 1, 1] = b
    return out


def cylinder(*, radius: float = 1.0,
             height: tuple[float, float] = (-1.0, 1.0)) -> ParametricSurface:
    """(29): X = (r cos x, r sin x, y) on [-π, π] × [y0, y1], periodic in x; g = diag(r², 1)."""
    r = positive_float(radius, name="radius")

    def metric(p):
        return _diag(np.full(len(p), r * r), np.ones(len(p)))

    def embed(p):
        p = np.asarray(p, float)
        return np.stack([r * np.cos(p[:, 0]), r * np.sin(p[:, 0]), p[:, 1]], axis=1)

    return ParametricSurface("cylinder", (-np.pi, np.pi, float(height[0]), float(height[1])),
                             (True, False), metric, embed)


def torus(*, R: float = 1.0, r: float = 0.5) -> ParametricSurface:
    """(30): X = ((r cos x + R) cos y, (r cos x + R) sin y, r sin x) on [-π, π]², periodic both
    ways; induced metric diag(r², (R + r cos x)²)."""
    R = positive_float(R, name="R")
    r = positive_float(r, name="r")
    if not R > r:   # R + r cos x vanishes at x = pi: a degenerate metric
        raise InputError(f"torus needs R > r > 0, got R={R:g}, r={r:g}")

    def metric(p):
        return _diag(np.full(len(p), r * r), (R + r * np.cos(p[:, 0])) ** 2)

    def embed(p):
        p = np.asarray(p, float)
        rho = r * np.cos(p[:, 0]) + R
        return np.stack([rho * np.cos(p[:, 1]), rho * np.sin(p[:, 1]), r * np.sin(p[:, 0])], 1)

    # the name carries other radii (a checkpoint's signature refuses a resume on another torus)
    name = "torus" if (R, r) == (1.0, 0.5) else f"torus({R:g},{r:g})"
    return ParametricSurface(name, (-np.pi, np.pi, -np.pi, np.pi), (True, True), metric, embed)


def hyperbolic_paraboloid(*, bounds=(-1.0, 1.0, -1.0, 1.0)) -> ParametricSurface:
    """(32): X = (x, y, xy); g = [[1 + y², xy], [xy, 1 + x²]]."""

    def metric(p):
        x, y = p[:, 0], p[:, 1]
        g = np.empty((len(p), 2, 2))
        g[:, 0, 0] = 1 + y * y
        g[:, 0, 1] = g[:, 1, 0] = x * y
        g[:, 1, 1] = 1 + x * x
        return g

    def embed(p):
        p = np.asarray(p, float)
        return np.stack([p[:, 0], p[:, 1], p[:, 0] * p[:, 1]], axis=1)

    return ParametricSurface("paraboloid", tuple(float(b) for b in bounds), (False, False),
                             metric, embed)


def developable(*, bounds=(-1.0, 1.0, 0.0, 1.0)) -> ParametricSurface:
    """The developable surface z = -x²: X = (x, y, -x²), g = diag(1 + 4x², 1).  The map
    (x, y) -> (s(x), y) (:func:`unroll_parabola`) is an isometry onto a rectangle."""

    def metric(p):
        return _diag(1 + 4 * p[:, 0] ** 2, np.ones(len(p)))

    def embed(p):
        p = np.asarray(p, float)
        return np.stack([p[:, 0], p[:, 1], -p[:, 0] ** 2], axis=1)

    return ParametricSurface("developable", tuple(float(b) for b in bounds), (False, False),
                             metric, embed)
