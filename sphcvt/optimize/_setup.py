"""Argument handling shared by the optimizers: starting sets, densities, options."""

from __future__ import annotations

import numbers
from typing import Callable

import numpy as np

from .._validate import as_generator, positive_float, positive_int
from ..density import Density, as_density
from ..sphere.sampling import monte_carlo_points
from ..sphere.voronoi import validate_sphere_points
from .result import StopRule

__all__ = ["prepare", "check_common", "project"]


def prepare(points, density, *, radius: float, rng) -> tuple[np.ndarray, Density, np.random.Generator, float]:
    """Validate the common inputs of an optimizer.

    Parameters
    ----------
    points : int or (n, 3) array_like of float
        A generator count ``n`` (then a Monte Carlo set drawn by ``density`` with ``rng`` is
        used, as in the paper) or the starting generators on the sphere of ``radius``.
    density : optional
        ρ (see :func:`sphcvt.density.as_density`).
    radius : float
        Sphere radius.
    rng : numpy.random.Generator or int
        Random generator or seed.

    Returns
    -------
    points : (n, 3) ndarray of float64
    density : Density
    rng : numpy.random.Generator
    radius : float
    """
    radius = positive_float(radius, name="radius")
    rng = as_generator(rng)
    rho = as_density(density)
    if isinstance(points, numbers.Integral) and not isinstance(points, bool):
        pts = monte_carlo_points(int(points), rho, rng, radius=radius)
    else:
        pts = validate_sphere_points(points, radius=radius, check_duplicates=True)
    return pts, rho, rng, radius


def check_common(stop: StopRule | None, degree, progress, callback: Callable | None) -> tuple[StopRule, int | None]:
    """Validate ``stop``, ``degree``, ``progress``, ``callback``; return ``(stop, degree)``."""
    if stop is None:
        stop = StopRule()
    if not isinstance(stop, StopRule):
        raise TypeError(f"stop must be a StopRule, got {type(stop).__name__}")
    if degree is not None:
        degree = positive_int(degree, name="degree")
    if progress is not None and not (hasattr(progress, "update")
                                     and hasattr(progress, "set_postfix_str")):
        raise TypeError("progress must have update() and set_postfix_str() (e.g. a tqdm bar)")
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable, got {type(callback).__name__}")
    return stop, degree


def project(x: np.ndarray, fallback: np.ndarray, radius: float) -> np.ndarray:
    """The paper's ``proj``: ``R x / |x|`` row-wise; rows with ``x = 0`` take ``fallback``."""
    norm = np.sqrt(np.einsum("ij,ij->i", x, x))
    ok = norm > 0
    out = np.array(fallback, dtype=float, copy=True)
    out[ok] = x[ok] * (radius / norm[ok])[:, None]
    return out
