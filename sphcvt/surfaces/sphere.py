"""The sphere of radius R centred at the origin: the surface with closed forms and flip repair."""

from __future__ import annotations

import numpy as np

from .._threads import run_ranges
from .._validate import sphere_radius
from ..errors import InputError
from .base import Surface

__all__ = ["Sphere"]


def _rows3(a, name: str) -> np.ndarray:
    """``a`` as C-contiguous float64 rows of three (a copy only where it is not)."""
    a = np.ascontiguousarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{name} must have shape (m, 3), got {a.shape}")
    return a


class Sphere(Surface):
    """The sphere of radius ``radius`` centred at the origin.

    Parameters
    ----------
    radius : float
        Radius R (any length unit; areas in unit^2).

    Notes
    -----
    The tessellation is the spherical Voronoi diagram built from the convex hull
    (:class:`sphcvt.SphereVoronoi`); the evaluator (:class:`sphcvt.sphere.repair.Evaluator`)
    keeps the Delaunay triangulation between calls and repairs it by edge flips, with the
    closed-form moments of the moment engine for a constant density.  ``proj`` is the radial
    projection ``R x / |x|`` of Du, Gunzburger & Ju (2003).
    """

    dim = 3
    min_points = 4

    def __init__(self, radius: float = 1.0) -> None:
        self.radius = sphere_radius(radius)
        self.name = "sphere" if self.radius == 1.0 else f"sphere({self.radius:g})"

    # ------------------------------------------------------------------ geometry
    @property
    def area(self) -> float:
        """``4 π R^2``."""
        return 4.0 * np.pi * self.radius**2

    @property
    def length_scale(self) -> float:
        """The radius R."""
        return self.radius

    @property
    def euler_characteristic(self) -> int:
        return 2

    def project(self, x: np.ndarray) -> np.ndarray:
        """``R x / |x|`` row-wise: the radial projection ``proj`` of Du, Gunzburger & Ju.

        Parameters
        ----------
        x : (m, 3) float
            Points (any norm).

        Returns
        -------
        (m, 3) float64
            A new array; rows with ``x = 0`` are NaN (compiled rows,
            :func:`sphcvt.sphere._kernels.project_rows`, the projection
            :meth:`retract` ends with).
        """
        from ..sphere._kernels import project_rows

        x = _rows3(x, "x")
        out = np.empty_like(x)
        run_ranges(lambda lo, hi: project_rows(x, self.radius, out, lo, hi), len(x))
        return out

    def constrained_centroid(self, first_moment: np.ndarray, mass: np.ndarray, *,
                             fallback: np.ndarray) -> np.ndarray:
        """``R M_i / |M_i|`` (:meth:`project` of the centroid); zero-mass cells and
        ``M_i = 0`` keep ``fallback``."""
        positive = mass > 0
        fm = first_moment if positive.all() else np.where(positive[:, None], first_moment, 0.0)
        out = self.project(fm)
        keep = np.isnan(out).any(axis=1)  # M_i = 0 (also |M_i|^2 underflowing to 0), or not a number
        if keep.any():
            out[keep] = np.asarray(fallback, dtype=float)[keep]
        return out

    def tangent(self, points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
        """``v - (v·u) u`` with ``u = z / R`` row-wise.

        Parameters
        ----------
        points : (m, 3) float
            Points on the sphere.
        vectors : (m, 3) float
            Vectors at them (the same shape; no broadcasting).

        Returns
        -------
        (m, 3) float64
            A new array (compiled rows, :func:`sphcvt.sphere._kernels.tangent_rows`).
        """
        from ..sphere._kernels import tangent_rows

        z, v = _rows3(points, "points"), _rows3(vectors, "vectors")
        if z.shape != v.shape:
            raise InputError(f"points {z.shape} and vectors {v.shape} differ in shape")
        out = np.empty_like(v)
        run_ranges(lambda lo, hi: tangent_rows(z, v, self.radius, out, lo, hi), len(z))
        return out

    def retract(self, points: np.ndarray, direction: np.ndarray, alpha: float
                ) -> tuple[np.ndarray, np.ndarray]:
        """``R (z + α d) / |z + α d|``; the velocity is returned as ``(R / |z + α d|) d``,
        whose inner product with any tangent field at the new points equals that of the
        exact velocity ``(R / |w|) P d``.

        Parameters
        ----------
        points, direction : (m, 3) float
            Points on the sphere and a direction at each (the same shape).
        alpha : float
            The step (one scalar).

        Returns
        -------
        new, velocity : (m, 3) float64
        """
        from ..sphere._kernels import retract_rows

        z, d = _rows3(points, "points"), _rows3(direction, "direction")
        if z.shape != d.shape:
            raise InputError(f"points {z.shape} and direction {d.shape} differ in shape")
        new, vel = np.empty_like(z), np.empty_like(d)
        a = float(alpha)
        run_ranges(lambda lo, hi: retract_rows(z, d, a, self.radius, new, vel, lo, hi), len(z))
        return new, vel

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        r = self.radius
        return np.full(3, -r), np.full(3, r)

    # ------------------------------------------------------------------ points
    def validate_points(self, points, *, name: str = "points", normalize: bool = False,
                        check_duplicates: bool = True, min_count: int | None = None
                        ) -> np.ndarray:
        """See :func:`sphcvt.sphere.voronoi.validate_sphere_points`."""
        from ..sphere.voronoi import validate_sphere_points

        return validate_sphere_points(points, radius=self.radius, normalize=normalize, name=name,
                                      min_count=self.min_points if min_count is None
                                      else min_count, check_duplicates=check_duplicates)

    #: proposals of the rejection sampler: exact uniform, or the cube of Procedure 1
    sampling_methods = ("auto", "uniform", "procedure1")

    def uniform(self, m: int, rng: np.random.Generator, *, method: str = "uniform"
                ) -> np.ndarray:
        """About ``m`` uniform points: normalised Gaussians (``"uniform"``), or Procedure 1's
        cube rejection (``"procedure1"``: fewer than ``m``, by the factor ``π / 6``)."""
        if method == "procedure1":
            xyz = 2.0 * rng.random((m, 3)) - 1.0
            r = np.sqrt(np.einsum("ij,ij->i", xyz, xyz))
            keep = (r > 0) & (r <= 1.0)
            return xyz[keep] / r[keep, None] * self.radius
        from ..sphere.pointsets import uniform_random

        return uniform_random(m, rng, radius=self.radius)

    def probe_points(self, k: int) -> np.ndarray:
        """The Fibonacci spiral of ``k`` points."""
        from ..sphere.pointsets import fibonacci

        return fibonacci(k, radius=self.radius)

    # ------------------------------------------------------------------ evaluation
    def evaluator(self, density=None, *, degree: int | None = None, repair: bool = True,
                  max_flip_fraction: float = 0.25, smooth: float | None = None):
        """A :class:`sphcvt.sphere.repair.Evaluator` (flip repair of the last triangulation;
        ``repair=False`` builds a fresh hull every time; ``smooth``: see there)."""
        from ..sphere.repair import Evaluator

        return Evaluator(density, surface=self, degree=degree, repair=repair,
                         max_flip_fraction=max_flip_fraction, smooth=smooth)

    def evaluator_defaults(self, density, tol: float) -> dict:
        """``smooth`` for a non-constant density: interpolate ρ linearly on the fans over
        which it varies by less than :func:`sphcvt.sphere.repair.smooth_for` (``tol``)."""
        if density.is_constant:
            return {}
        from ..sphere.repair import smooth_for

        return {"smooth": smooth_for(tol)}

    def evaluate(self, points, density=None, *, degree: int | None = None):
        """One evaluation of ``points`` (validated) -- a convenience for a single call."""
        pts = self.validate_points(points, check_duplicates=False)
        return self.evaluator(density, degree=degree).evaluate(pts)

    def tessellate(self, points):
        """:class:`sphcvt.SphereVoronoi` of ``points``."""
        from ..sphere.voronoi import SphereVoronoi

        return SphereVoronoi(points, radius=self.radius, check_duplicates=False)

    def energy_hessian(self, evaluation, density=None, **options):
        """The Riemannian Hessian: :func:`sphcvt.sphere.hessian.energy_hessian`."""
        from ..sphere.hessian import energy_hessian

        return energy_hessian(evaluation, density, **options)

    def refine(self, points: np.ndarray, evaluation, *, method: str = "delaunay"
               ) -> np.ndarray:
        """One new generator per Delaunay edge: the projected midpoint of the edge
        (``"delaunay"``; the icosahedral grid of level L becomes level L + 1, n -> 4n - 6) or
        of its Voronoi edge (``"voronoi"``, Hateley et al.'s choice)."""
        if method == "delaunay":
            return super().refine(points, evaluation)
        from ..sphere.repair import voronoi_edge_midpoints

        mid = voronoi_edge_midpoints(evaluation, self)
        return np.concatenate([points, mid])

    def refined_count(self, n: int) -> int:
        """``4 n - 6``."""
        return 4 * int(n) - 6

    def signature(self) -> dict:
        return {"surface": "sphere", "radius": float(self.radius)}

    def __repr__(self) -> str:
        return f"Sphere(radius={self.radius})"
