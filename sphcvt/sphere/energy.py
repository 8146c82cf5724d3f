"""The CVT energy on the sphere, its tangent gradient and the centroidal residuals.

This is the small interface the optimizers see: :func:`evaluate` builds the Voronoi diagram of
a point set, its cell moments, the energy ``F = Σ_i ∫_{V_i} ρ |x - z_i|^2 dA`` and the
gradient ``∂F/∂z_i = 2 m_i (z_i - c_i)`` projected to the tangent plane of the sphere at z_i.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..density import as_density
from .moments import CellMoments, cell_moments
from .voronoi import SphereVoronoi

__all__ = ["Evaluation", "ResidualMeasures", "evaluate", "tangent_project",
           "centroidal_residuals"]


def tangent_project(points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Project ``vectors`` (n, 3) to the tangent planes of the sphere at ``points`` (n, 3)."""
    u = points / np.sqrt(np.einsum("ij,ij->i", points, points))[:, None]
    return vectors - np.einsum("ij,ij->i", vectors, u)[:, None] * u


def centroidal_residuals(moments: CellMoments, areas: np.ndarray) -> np.ndarray:
    """Dimensionless residuals ``r_i = |z_i - c_i^*| / sqrt(A_i)`` (c_i^* constrained centroid).

    Cells of zero mass (a density that vanishes on the whole cell) get residual 0.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        d = moments.points - moments.constrained_centroid
        r = np.sqrt(np.einsum("ij,ij->i", d, d)) / np.sqrt(areas)
    return np.where(moments.mass > 0, r, 0.0)


class ResidualMeasures:
    """Centroidal residuals and scaled gradient norm of an evaluation.

    Shared by every evaluation type; needs ``moments``, ``gradient`` and ``cell_areas``.
    """

    @property
    def residuals(self) -> np.ndarray:
        """(n,) float: ``r_i = |z_i - c_i^*| / sqrt(A_i)`` (0 for cells of zero mass)."""
        cached = getattr(self, "_residuals", None)
        if cached is None:
            cached = centroidal_residuals(self.moments, self.cell_areas)
            self._residuals = cached
        return cached

    @property
    def r_max(self) -> float:
        """max_i r_i."""
        return float(self.residuals.max())

    @property
    def r_rms(self) -> float:
        """sqrt(mean_i r_i^2)."""
        r = self.residuals
        return float(np.sqrt(np.mean(r * r)))

    @property
    def grad_scaled(self) -> float:
        """Hateley, Wei & Chen's ``||D^{-1} ∇F||`` with D = diag(m_i) (Euclidean norm)."""
        m = self.moments.mass
        g = np.where(m[:, None] > 0, self.gradient / np.where(m > 0, m, 1.0)[:, None], 0.0)
        return float(np.sqrt(np.einsum("ij,ij->", g, g)))


@dataclass
class Evaluation(ResidualMeasures):
    """Everything one energy evaluation knows.

    Attributes
    ----------
    points : (n, 3) ndarray of float
        Generators.
    diagram : SphereVoronoi
        Their Voronoi diagram.
    moments : CellMoments
        Cell moments under the density.
    energy : float
        F = Σ_i E_i.
    gradient : (n, 3) ndarray of float
        Tangent gradient of F with respect to the generators.
    """

    points: np.ndarray
    diagram: SphereVoronoi
    moments: CellMoments
    energy: float
    gradient: np.ndarray

    @property
    def cell_areas(self) -> np.ndarray:
        """(n,) float: the cell areas."""
        return self.diagram.areas


def evaluate(points, density=None, *, radius: float = 1.0, degree: int | None = None,
             check_duplicates: bool = False, diagram: SphereVoronoi | None = None) -> Evaluation:
    """Energy, tangent gradient and moments of a generator set on the sphere.

    Parameters
    ----------
    points : (n, 3) array_like of float
        Generators on the sphere of ``radius``.
    density : optional
        ρ (see :func:`sphcvt.density.as_density`).
    radius : float
        Sphere radius.
    degree : int, optional
        Quadrature degree for non-constant densities.
    check_duplicates : bool
        Check for near-duplicate generators (off by default inside optimizers).
    diagram : SphereVoronoi, optional
        A diagram of exactly these points, to reuse.

    Returns
    -------
    Evaluation
    """
    rho = as_density(density)
    vor = diagram if diagram is not None else SphereVoronoi(
        points, radius=radius, check_duplicates=check_duplicates)
    mom = cell_moments(vor, rho, degree=degree)
    z = vor.points
    grad = tangent_project(z, 2.0 * (mom.mass[:, None] * z - mom.first_moment))
    return Evaluation(points=z, diagram=vor, moments=mom, energy=mom.total_energy, gradient=grad)
