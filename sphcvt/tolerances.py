"""One place for the tolerances sphcvt uses (``sphcvt.tol``).

All tolerances are *relative*: they are multiplied by the relevant scale (usually the sphere
radius) before use.  Change them on the shared object, e.g. ``sphcvt.tol.on_sphere = 1e-8``.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Tolerances", "tol"]


@dataclass
class Tolerances:
    """Tolerances used across sphcvt.

    Attributes
    ----------
    on_sphere : float
        Largest accepted ``| |x| - r | / r`` for an input point to count as lying on the sphere.
    on_sphere_project : float
        Points off the sphere by more than ``on_sphere`` but at most this much (relative) are
        projected onto it with a warning instead of refused: the threshold of scipy's
        ``SphericalVoronoi`` (coordinates rounded to 8 decimals are off by ~1e-8).
    duplicate : float
        Two generators closer than ``duplicate * r`` (chord length) are reported as duplicates.
    coplanar : float
        Relative size of the smallest singular value of the centred point cloud below which all
        points are declared to lie on one circle (the hull is flat).
    zero : float
        Generic relative zero, e.g. for zero-length Voronoi edges.
    """

    on_sphere: float = 1e-10
    on_sphere_project: float = 1e-6
    duplicate: float = 1e-10
    coplanar: float = 1e-12
    zero: float = 1e-14


tol = Tolerances()
