"""Cell moments of a spherical Voronoi diagram: mass, first moment, energy, centroids.

For cell V_i with generator z_i and density ρ:

* mass            m_i = ∫_{V_i} ρ dA
* first moment    M_i = ∫_{V_i} ρ x dA
* energy          E_i = ∫_{V_i} ρ |x - z_i|^2 dA
* centroid        c_i = M_i / m_i (inside the ball), and the constrained centroid
                  c_i^* = R c_i / |c_i|, its projection to the sphere (Du, Gunzburger & Ju 2003).

The diagram is handed to the moment engine (:mod:`sphcvt.tessellation.engine`) in its edge
layout, the same fan triangles and formulas as the flip-repair evaluator: constant density uses
closed forms, exact to rounding (the area is a sum of spherical triangle areas,
``∫ x dA = R^3 / 2 Σ_e θ_e n_e`` over the cell's edges, and ``E_i = 2 R^2 m_i - 2 z_i · M_i``);
any other density a quadrature rule of selectable degree on the fan triangles
``(z_i, v_j, v_{j+1})``, converging to the exact moments as the degree rises.
"""

from __future__ import annotations

import numpy as np

from .._validate import positive_int
from ..density import as_density
from ..tessellation.engine import sphere_moments
from ..tessellation.evaluation import CellMoments
from ..tessellation.triangle_rules import DEFAULT_DEGREE, triangle_rule
from .voronoi import SphereVoronoi

__all__ = ["CellMoments", "cell_moments", "DEFAULT_DEGREE", "edge_layout", "diagram_moments",
           "voronoi_edges"]


def voronoi_edges(evaluation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Voronoi edges of an evaluation on the sphere, from its triangulation where it kept
    one (the repair path's), else from its diagram.

    Parameters
    ----------
    evaluation : Evaluation, FastEvaluation or SphereVoronoi

    Returns
    -------
    cells : (ne, 2) int64
        The two cells of each edge.
    ends : (ne, 2) int64
        Its end points, rows of ``v`` (a diagram's ``edge_vertices`` order).
    v : (nt, 3) float
        The Voronoi vertices as unit vectors.
    """
    tr = getattr(evaluation, "triangulation", None)
    if tr is not None:
        from ..tessellation.engine import triangle_edges
        from ..tessellation.kernels import circumcentres
        from ..tolerances import tol

        R = evaluation.moments.radius
        u = np.ascontiguousarray(evaluation.points / R)
        v, _ = circumcentres(u, tr.triangles, tol.zero)
        e4 = triangle_edges(tr.triangles, tr.neighbors)
        return (np.ascontiguousarray(e4[:, 2:4]), np.ascontiguousarray(e4[:, 1::-1]), v)
    vor = evaluation if hasattr(evaluation, "edge_cells") else evaluation.diagram
    return (np.asarray(vor.edge_cells, dtype=np.int64),
            np.asarray(vor.edge_vertices, dtype=np.int64), vor.unit_vertices)


def edge_layout(vor: SphereVoronoi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The diagram in the engine's edge layout: unit generators, unit vertices and
    ``(t, t2, p1, p2)`` rows (the Voronoi edge ``v[t2] -> v[t]`` counter-clockwise around p1)."""
    u = np.ascontiguousarray(vor.points / vor.radius)
    e4 = np.empty((vor.n_edges, 4), dtype=np.int64)
    e4[:, 0] = vor.edge_vertices[:, 1]
    e4[:, 1] = vor.edge_vertices[:, 0]
    e4[:, 2:4] = vor.edge_cells
    return u, vor.unit_vertices, e4


def diagram_moments(vor: SphereVoronoi, density, *, rule=None, values=None,
                    smooth: float = 0.0):
    """Areas, masses, first moments, energies and kite masses of a diagram's cells (see
    :func:`sphcvt.tessellation.engine.sphere_moments`)."""
    u, v, e4 = edge_layout(vor)
    return sphere_moments(vor.points, u, v, e4, radius=vor.radius, density=density, rule=rule,
                          values=values, smooth=smooth)


def cell_moments(diagram: SphereVoronoi, density=None, *, degree: int | None = None) -> CellMoments:
    """Mass, first moment and energy of every cell of ``diagram``.

    Parameters
    ----------
    diagram : SphereVoronoi
        The Voronoi diagram.
    density : None, float, str, callable or Density, optional
        ρ; see :func:`sphcvt.density.as_density`.  Constant densities use closed forms.
    degree : int, optional
        Degree of the triangle quadrature for non-constant densities (default 4).  Ignored for
        constant densities.

    Returns
    -------
    CellMoments
    """
    from ..surfaces import Sphere

    if not isinstance(diagram, SphereVoronoi):
        raise TypeError(f"diagram must be a SphereVoronoi, got {type(diagram).__name__}")
    rho = as_density(density)
    rule = None
    if not rho.is_constant:
        degree = DEFAULT_DEGREE if degree is None else positive_int(degree, name="degree")
        rule = triangle_rule(degree)
    _, mass, M, E, _ = diagram_moments(diagram, rho, rule=rule)
    return CellMoments(mass=mass, first_moment=M, energy=E, points=diagram.points,
                       surface=Sphere(diagram.radius))
