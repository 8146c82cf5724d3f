"""The interface between a surface and the CVT optimizers.

An optimizer needs only four things from the surface it works on, so the sphere, and later the
torus, developable surface, planar polygons and triangle meshes, plug into the same code:

* ``project(x)`` -- the closest point of the surface (the retraction after a step);
* ``tangent(z, v)`` -- ``v`` projected to the tangent planes at ``z`` (vector transport);
* ``evaluate(z, density, *, degree)`` -- an :class:`sphcvt.sphere.energy.Evaluation`-like
  object with ``energy``, tangent ``gradient``, ``moments`` (mass, first moment, energy per cell,
  constrained centroids) and ``diagram`` (with ``areas`` and CSR adjacency);
* ``sample(n, density, rng)`` -- ``n`` points distributed by the density (Monte Carlo starts,
  MacQueen's and probabilistic Lloyd's samples).

:class:`Sphere` implements it for a sphere of any radius.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ._validate import as_points, positive_float

__all__ = ["Surface", "Sphere"]


@runtime_checkable
class Surface(Protocol):
    """What an optimizer needs from a surface (see the module docstring)."""

    def project(self, x: np.ndarray) -> np.ndarray: ...

    def tangent(self, z: np.ndarray, v: np.ndarray) -> np.ndarray: ...

    def evaluate(self, z: np.ndarray, density=None, *, degree: int | None = None): ...

    def sample(self, n: int, density, rng) -> np.ndarray: ...


class Sphere:
    """The sphere of radius ``radius`` centred at the origin.

    Parameters
    ----------
    radius : float
        Radius (any length unit).
    """

    def __init__(self, radius: float = 1.0) -> None:
        self.radius = positive_float(radius, name="radius")

    def project(self, x) -> np.ndarray:
        """Radial projection of ``x`` (m, 3) onto the sphere."""
        x = as_points(x, name="x")
        return self.radius * x / np.sqrt(np.einsum("ij,ij->i", x, x))[:, None]

    def tangent(self, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``v`` (m, 3) projected to the tangent planes at ``z`` (m, 3)."""
        from .sphere.energy import tangent_project

        return tangent_project(z, v)

    def evaluate(self, z, density=None, *, degree: int | None = None):
        """Energy, tangent gradient, diagram and moments of the generators ``z``."""
        from .sphere.energy import evaluate

        return evaluate(z, density, radius=self.radius, degree=degree)

    def sample(self, n: int, density, rng) -> np.ndarray:
        """``n`` points distributed by ``density`` (rejection sampling, Procedure 1)."""
        from .sphere.sampling import sample

        return sample(n, density, rng, radius=self.radius)

    def __repr__(self) -> str:
        return f"Sphere(radius={self.radius})"
