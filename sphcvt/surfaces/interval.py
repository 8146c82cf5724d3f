"""The interval [a, b]: a one-dimensional surface (Hateley, Wei & Chen 2015, §4).

Points are ``(n, 1)``; the Voronoi cells are the segments between the midpoints of consecutive
generators, ``V_i = (d_{i-1}, d_i)`` with ``d_i = (z_i + z_{i+1}) / 2``, ``d_0 = a``,
``d_n = b`` (:mod:`sphcvt.tessellation.interval`).  Every optimizer of
:data:`sphcvt.optimize.METHODS` runs on it, the graph Laplacian is eq. (10) of the paper and the
exact Hessian the tridiagonal matrix of eq. (9).
"""

from __future__ import annotations

import numbers

import numpy as np

from .._validate import as_points, positive_int
from ..errors import InputError, duplicate_pairs_error
from ..tolerances import tol
from .base import Surface

__all__ = ["Interval"]


def _real(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if not np.isfinite(value):
        raise InputError(f"{name} must be finite, got {value}")
    return value


class Interval(Surface):
    """The closed interval ``[a, b]`` of the real line; points are ``(n, 1)``.

    Parameters
    ----------
    a, b : float
        The end points, ``a < b`` (length unit).

    Notes
    -----
    "Area" is length here: :attr:`area` is ``b - a``, cell areas are cell lengths and masses
    are ``∫ ρ dx``.  Moments are closed forms for a constant density and Gauss-Legendre rules
    of the evaluator's degree otherwise (Hateley et al. use 3 points, degree 5, the default
    degree 4 gives the same rule).  :meth:`refine` splits every cell at its generator and puts
    the new generators at the midpoints of the two halves (n -> 2n: a uniform grid of n maps
    onto the uniform grid of 2n, Hateley et al.'s "successive uniform refinements", so the
    cascade from 32 generators reaches the tables' 2^L exactly).
    """

    dim = 1
    min_points = 1

    def __init__(self, a: float = 0.0, b: float = 1.0) -> None:
        a = _real(a, "a")
        b = _real(b, "b")
        if not b > a:
            raise InputError(f"an interval needs a < b, got a={a}, b={b}")
        from .._validate import RADIUS_RANGE, surface_length

        surface_length(b - a, name="its length b - a")
        if max(abs(a), abs(b)) > RADIUS_RANGE[1]:
            raise InputError(f"an interval's ends must lie within +-{RADIUS_RANGE[1]:g}, got "
                             f"a={a:g}, b={b:g}")
        self.a = a
        self.b = b
        self.name = f"interval({a:g}, {b:g})"

    # ------------------------------------------------------------------ geometry
    @property
    def area(self) -> float:
        """The length ``b - a``."""
        return self.b - self.a

    @property
    def length_scale(self) -> float:
        """The length ``b - a``."""
        return self.b - self.a

    @property
    def euler_characteristic(self) -> int:
        return 1

    @property
    def boundary(self) -> np.ndarray:
        """(2, 1) float: the end points."""
        return np.array([[self.a], [self.b]])

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([self.a]), np.array([self.b])

    def project(self, x: np.ndarray) -> np.ndarray:
        """The closest points of the interval: ``x`` clipped to ``[a, b]``."""
        return np.clip(np.asarray(x, dtype=float), self.a, self.b)

    def tangent(self, points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
        """The line is its own tangent space: ``vectors`` (a copy)."""
        return np.array(vectors, dtype=float, copy=True)

    def retract(self, points: np.ndarray, direction: np.ndarray, alpha: float
                ) -> tuple[np.ndarray, np.ndarray]:
        """``z + α d`` folded back into ``[a, b]`` by reflection at the end points.

        The boundary of an interval is two points: stopping every generator that would leave
        at the end point (the polygon's projection) would put all of them on the same point
        and make them coincide, for good (a cell of zero mass has zero gradient).  Reflecting
        keeps them apart (as Hateley et al.'s reflection of generators across the boundary),
        is continuous in α and has the exact velocity ``±d``.
        """
        w = np.asarray(points, dtype=float) + alpha * np.asarray(direction, dtype=float)
        L = self.b - self.a
        u = np.mod(w - self.a, 2.0 * L)
        back = u > L
        new = self.a + np.where(back, 2.0 * L - u, u)
        vel = np.where(back, -1.0, 1.0) * np.asarray(direction, dtype=float)
        return new, vel

    def spacing(self, n: int) -> float:
        """The mean generator spacing ``(b - a) / n``."""
        return self.area / positive_int(n, name="n")

    # ------------------------------------------------------------------ points
    def validate_points(self, points, *, name: str = "points", normalize: bool = False,
                        check_duplicates: bool = True, min_count: int | None = None
                        ) -> np.ndarray:
        """Validate generators in the interval; returns an ``(n, 1)`` float64 copy.

        A flat ``(n,)`` array is read as n points.  Points outside by at most
        ``sphcvt.tol.on_surface`` times the length are moved onto the end point; points
        farther out are refused (``normalize=True`` clips them instead).
        """
        arr = np.asarray(points) if not isinstance(points, np.ndarray) else points
        if getattr(arr, "ndim", None) == 1:
            arr = arr.reshape(-1, 1)
        pts = as_points(arr, name=name, dim=1,
                        min_count=self.min_points if min_count is None else min_count)
        L = self.length_scale
        out = np.maximum(self.a - pts[:, 0], pts[:, 0] - self.b)
        far = out > tol.on_surface * L
        if far.any() and not normalize:
            i = int(np.flatnonzero(far)[0])
            raise InputError(f"{name} must lie in [{self.a:g}, {self.b:g}]: {int(far.sum())} "
                             f"rows are outside it (row {i} = {float(pts[i, 0])!r})")
        pts = self.project(pts)
        if check_duplicates and len(pts) > 1:
            order = np.argsort(pts[:, 0], kind="stable")
            gap = np.diff(pts[order, 0])
            close = np.flatnonzero(gap <= tol.duplicate * L)
            if len(close):
                raise duplicate_pairs_error(
                    name, [(order[k], order[k + 1]) for k in close], f"{tol.duplicate} * length")
        return pts

    def uniform(self, m: int, rng: np.random.Generator) -> np.ndarray:
        """``m`` points uniform in ``[a, b]``, ``(m, 1)``."""
        return self.a + (self.b - self.a) * rng.random((m, 1))

    def probe_points(self, k: int) -> np.ndarray:
        """The midpoints of ``k`` equal cells, ``(k, 1)``."""
        k = max(int(k), 1)
        return (self.a + (self.b - self.a) * (np.arange(k) + 0.5) / k)[:, None]

    def grid(self, n: int) -> np.ndarray:
        """The uniform CVT of ρ = 1: the midpoints of ``n`` equal cells, ``(n, 1)``."""
        return self.probe_points(positive_int(n, name="n"))

    # ------------------------------------------------------------------ evaluation
    def evaluator(self, density=None, *, degree: int | None = None, **options):
        """A :class:`sphcvt.tessellation.interval.IntervalEvaluator`."""
        from ..tessellation.interval import IntervalEvaluator

        return IntervalEvaluator(self, density, degree=degree, **options)

    def tessellate(self, points):
        """:class:`sphcvt.tessellation.interval.IntervalVoronoi` of ``points``."""
        from ..tessellation.interval import IntervalVoronoi

        return IntervalVoronoi(self, points)

    def evaluate(self, points, density=None, *, degree: int | None = None):
        """One evaluation of ``points`` (validated) -- a convenience for a single call."""
        pts = self.validate_points(points, check_duplicates=False)
        return self.evaluator(density, degree=degree).evaluate(pts)

    def energy_hessian(self, evaluation, density=None, **options):
        """The exact (tridiagonal) Hessian of eq. (9):
        :func:`sphcvt.tessellation.interval.interval_energy_hessian`."""
        from ..tessellation.interval import interval_energy_hessian

        return interval_energy_hessian(evaluation, density, **options)

    def refine(self, points: np.ndarray, evaluation=None) -> np.ndarray:
        """Twice the generators: every cell ``(d_{i-1}, d_i)`` is split at its generator and
        the new generators are the midpoints of the halves, ``(d_{i-1} + z_i) / 2`` and
        ``(z_i + d_i) / 2`` (the old generators are not kept)."""
        z = np.sort(np.asarray(points, dtype=float)[:, 0])
        d = np.concatenate([[self.a], 0.5 * (z[1:] + z[:-1]), [self.b]])
        left = 0.5 * (d[:-1] + z)
        right = 0.5 * (z + d[1:])
        return np.stack([left, right], axis=1).reshape(-1, 1)

    def refined_count(self, n: int) -> int:
        """``2 n`` (exact)."""
        return 2 * int(n)

    def signature(self) -> dict:
        return {"surface": "interval", "a": self.a, "b": self.b}

    def __repr__(self) -> str:
        return f"Interval({self.a!r}, {self.b!r})"
