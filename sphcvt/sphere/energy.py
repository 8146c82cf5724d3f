"""The CVT energy on the sphere, its tangent gradient and the centroidal residuals.

:func:`evaluate` builds the Voronoi diagram of a point set, its cell moments, the energy
``F = Σ_i ∫_{V_i} ρ |x - z_i|^2 dA`` and the gradient ``∂F/∂z_i = 2 m_i (z_i - c_i)``
projected to the tangent plane of the sphere at z_i -- one
:class:`~sphcvt.tessellation.evaluation.Evaluation`, the type every surface's evaluator
returns.  Optimizers use the flip-repair evaluator (:meth:`sphcvt.Sphere.evaluator`) instead,
which computes the same moments with the same engine without rebuilding the hull.
"""

from __future__ import annotations

import numpy as np

from .._validate import positive_int
from ..density import as_density
from ..tessellation.evaluation import (CellMoments, Evaluation, ResidualMeasures,
                                       centroidal_residuals, energy_noise)
from ..tessellation.exact import exact_sum
from .moments import diagram_moments
from ..tessellation.triangle_rules import DEFAULT_DEGREE, triangle_rule
from .voronoi import SphereVoronoi, diagram_of

__all__ = ["Evaluation", "ResidualMeasures", "evaluate", "evaluate_diagram", "tangent_project",
           "centroidal_residuals"]


def tangent_project(points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Project ``vectors`` (n, 3) to the tangent planes of the sphere at ``points`` (n, 3)
    (:meth:`sphcvt.Sphere.tangent`)."""
    from ..surfaces import Sphere

    return Sphere().tangent(points, vectors)


def sphere_energy_noise(mass: np.ndarray, energy: float, *, radius: float,
                        constant: bool) -> float:
    """:func:`~sphcvt.tessellation.evaluation.energy_noise` of a sphere's total energy (R^4
    units): with a constant density ``E_i = 2 R^2 m_i - 2 z_i·M_i`` cancels, so the scale is
    ``2 R^2 Σ|m_i|``; otherwise ``|E|``."""
    if constant:
        return energy_noise(energy, cancelling=2.0 * radius * radius
                            * float(np.sum(np.abs(mass))))
    return energy_noise(energy)


def _default_noise(density, radius):
    def noise(mass, energy):
        return sphere_energy_noise(mass, energy, radius=radius,
                                   constant=density.is_constant)

    return noise


def evaluate_diagram(vor: SphereVoronoi, density, *, surface=None, rule=None, values=None,
                     noise=None, smooth: float = 0.0) -> Evaluation:
    """The :class:`Evaluation` of a diagram's generators (moments by the engine).

    Parameters
    ----------
    vor : SphereVoronoi
        The diagram.
    density : Density
        ρ.
    surface : Sphere, optional
        The sphere (default ``Sphere(vor.radius)``).
    rule : (bary, weights), optional
        Triangle rule for a non-constant density (default degree 4).
    values : callable, optional
        Density values at quadrature nodes.
    noise : callable, optional
        ``noise(mass, energy)``: the energy's rounding-error estimate.
    smooth : float
        See :func:`sphcvt.tessellation.engine.sphere_moments` (0: ρ at every node).
    """
    from ..surfaces import Sphere

    surface = Sphere(vor.radius) if surface is None else surface
    if rule is None and not density.is_constant:
        rule = triangle_rule(DEFAULT_DEGREE)
    areas, mass, M, E, kite = diagram_moments(vor, density, rule=rule, values=values,
                                              smooth=smooth)
    z = vor.points
    mom = CellMoments(mass=mass, first_moment=M, energy=E, points=z, surface=surface)
    grad = surface.tangent(z, mom.ambient_gradient)
    energy = exact_sum(E)  # correctly rounded: the same total in any order (issue 16)
    noise = noise or _default_noise(density, vor.radius)
    return Evaluation(z, energy, grad, mom, areas, surface=surface,
                      edges=np.asarray(vor.edge_cells), kite_mass=kite,
                      noise=noise(mass, energy), diagram=vor, density=density)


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
        Quadrature degree for non-constant densities (default 4).
    check_duplicates : bool
        Check for near-duplicate generators (off by default inside optimizers).
    diagram : SphereVoronoi, optional
        A diagram of exactly these points on the sphere of ``radius``, to reuse (checked).

    Returns
    -------
    Evaluation
    """
    rho = as_density(density)
    vor = diagram_of(diagram, points, radius) if diagram is not None else SphereVoronoi(
        points, radius=radius, check_duplicates=check_duplicates)
    rule = None
    if not rho.is_constant:
        rule = triangle_rule(DEFAULT_DEGREE if degree is None
                             else positive_int(degree, name="degree"))
    return evaluate_diagram(vor, rho, rule=rule)
