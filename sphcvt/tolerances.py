"""One place for the tolerances sphcvt uses (``sphcvt.tol``).

All tolerances are *relative*: they are multiplied by the relevant scale -- a surface's
:attr:`~sphcvt.surfaces.Surface.length_scale` (the sphere's radius), its area, or the size of
the quantity compared -- before use.  Change them on the shared object, e.g.
``sphcvt.tol.on_surface = 1e-8``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

__all__ = ["Tolerances", "tol"]


@dataclass
class Tolerances:
    """Tolerances used across sphcvt.

    Attributes
    ----------
    on_surface : float
        Largest accepted distance of an input point from the surface, relative to the
        surface's length scale (the sphere: ``| |x| - r | / r``).  The same test everywhere
        (diagrams, optimizers, mesh norms, interpolation).
    on_surface_project : float
        Sphere points off by more than ``on_surface`` but at most this much (relative) are
        projected onto it with a :class:`~sphcvt.errors.ProjectionWarning` instead of refused:
        the threshold of scipy's ``SphericalVoronoi`` (coordinates rounded to 8 decimals are
        off by ~1e-8).
    duplicate : float
        Two generators closer than ``duplicate * length_scale`` are reported as duplicates.
    coplanar : float
        Relative size of the smallest singular value of the centred point cloud below which all
        points are declared to lie on one circle (the hull is flat).
    zero : float
        Generic relative zero, e.g. for zero-length Voronoi edges or degenerate triangles
        (a cross product below ``zero`` times its scale).
    flip : float
        Lawson flips on the sphere happen when ``orient3d > flip * |b-a| |c-a| |d-a|``.
    cover : float
        A tessellation whose cell areas sum to the surface's area within ``cover`` (relative)
        covers it once; a repaired triangulation failing this is rebuilt from scratch.
    hull_resolution : float
        The closest two generators of a spherical Voronoi diagram may be (relative to the
        radius).  The convex hull places a Voronoi vertex of a triangle with side s to about
        eps / s (relative error eps / s² of the cell width: 10 % at 3e-8), so closer sets
        are refused (:class:`~sphcvt.errors.DegenerateInputError` naming the pair), not
        answered wrongly; up to 100 times this the empty-circle property is verified.
    """

    on_surface: float = 1e-10
    on_surface_project: float = 1e-6
    duplicate: float = 1e-10
    coplanar: float = 1e-12
    zero: float = 1e-14
    flip: float = 1e-12
    cover: float = 1e-8
    hull_resolution: float = 3e-8

    def __setattr__(self, name: str, value) -> None:
        """Only the tolerances above, each a real number in [0, 1) (relative): a misspelt
        name or a string would otherwise be kept silently and never used, or fail deep
        inside a computation."""
        if name not in _FIELDS and name != "on_sphere":
            raise AttributeError(f"sphcvt.tol has no tolerance {name!r}; the tolerances are "
                                 f"{', '.join(sorted(_FIELDS))}")
        if name in _FIELDS:
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise TypeError(f"sphcvt.tol.{name} must be a real number, got "
                                f"{type(value).__name__}")
            value = float(value)
            if not (math.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f"sphcvt.tol.{name} must be in [0, 1) (a relative "
                                 f"tolerance), got {value!r}")
        object.__setattr__(self, name, value)

    @property
    def on_sphere(self) -> float:
        """Alias of :attr:`on_surface` (the sphere's name for it)."""
        return self.on_surface

    @on_sphere.setter
    def on_sphere(self, value: float) -> None:
        self.on_surface = value


_FIELDS = frozenset(f.name for f in fields(Tolerances))

tol = Tolerances()
