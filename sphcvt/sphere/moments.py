"""Cell moments of a spherical Voronoi diagram: mass, first moment, energy, centroids.

For cell V_i with generator z_i and density ρ:

* mass            m_i = ∫_{V_i} ρ dA
* first moment    M_i = ∫_{V_i} ρ x dA
* energy          E_i = ∫_{V_i} ρ |x - z_i|^2 dA
* centroid        c_i = M_i / m_i (inside the ball), and the constrained centroid
                  c_i^* = R c_i / |c_i|, its projection to the sphere (Du, Gunzburger & Ju 2003).

Constant density uses closed forms, exact to rounding: the area is a sum of spherical
triangle areas, ``∫ x dA = R^3 / 2 Σ_e θ_e n_e`` over the cell's edges (θ_e the arc angle,
n_e the unit normal of the edge's great circle, counter-clockwise), and on a sphere of radius R
``E_i = 2 R^2 m_i - 2 z_i · M_i``.  Any other density uses a quadrature rule of selectable
degree on the fan triangles (z_i, v_j, v_{j+1}); it converges to the exact moments as the
degree rises.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import positive_int
from ..density import Density, as_density, check_not_all_zero
from ._kernels import edge_first_moments
from .triangle_rules import spherical_triangle_rule
from .voronoi import SphereVoronoi

__all__ = ["CellMoments", "cell_moments", "DEFAULT_DEGREE"]

DEFAULT_DEGREE = 4
_CHUNK = 1 << 17  # fan triangles per quadrature block (bounds memory)


@dataclass
class CellMoments:
    """Moments of the cells of a diagram.

    Attributes
    ----------
    mass : (n,) ndarray of float
        ∫ρ dA per cell (unit^2 times density units).
    first_moment : (n, 3) ndarray of float
        ∫ρ x dA per cell.
    energy : (n,) ndarray of float
        ∫ρ |x - z_i|^2 dA per cell.
    points : (n, 3) ndarray of float
        The generators z_i.
    radius : float
        Sphere radius.
    """

    mass: np.ndarray
    first_moment: np.ndarray
    energy: np.ndarray
    points: np.ndarray
    radius: float

    @property
    def centroid(self) -> np.ndarray:
        """(n, 3) float: mass centroids ``M_i / m_i`` (inside the ball)."""
        return self.first_moment / self.mass[:, None]

    @property
    def constrained_centroid(self) -> np.ndarray:
        """(n, 3) float: centroids projected to the sphere, ``R M_i / |M_i|``."""
        fm = self.first_moment
        return self.radius * fm / np.sqrt(np.einsum("ij,ij->i", fm, fm))[:, None]

    @property
    def total_energy(self) -> float:
        """Σ_i E_i."""
        return float(self.energy.sum())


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
    if not isinstance(diagram, SphereVoronoi):
        raise TypeError(f"diagram must be a SphereVoronoi, got {type(diagram).__name__}")
    rho = as_density(density)
    if rho.is_constant:
        return _constant_moments(diagram, rho)
    degree = DEFAULT_DEGREE if degree is None else positive_int(degree, name="degree")
    return _quadrature_moments(diagram, rho, degree)


def _constant_moments(vor: SphereVoronoi, rho: Density) -> CellMoments:
    R = vor.radius
    value = float(rho(vor.points[:1])[0])
    M = edge_first_moments(vor.unit_vertices, vor.cell_ptr, vor.cell_vertices)
    M *= value * R**3
    mass = value * vor.areas
    E = 2.0 * R**2 * mass - 2.0 * np.einsum("ij,ij->i", vor.points, M)
    np.maximum(E, 0.0, out=E)
    return CellMoments(mass=mass, first_moment=M, energy=E, points=vor.points, radius=R)


def _quadrature_moments(vor: SphereVoronoi, rho: Density, degree: int) -> CellMoments:
    R = vor.radius
    n = vor.n_cells
    idx = vor.cell_index
    unit_pts = vor.points / R
    v = vor.unit_vertices
    nc = len(idx)
    mass = np.zeros(n)
    M = np.zeros((n, 3))
    E = np.zeros(n)
    for lo in range(0, nc, _CHUNK):
        hi = min(lo + _CHUNK, nc)
        cells = idx[lo:hi]
        z = unit_pts[cells]
        a = v[vor.cell_vertices[lo:hi]]
        b = v[vor.cell_vertices[vor.next_position[lo:hi]]]
        nodes, w = spherical_triangle_rule(z, a, b, degree)
        m_, q = w.shape
        x = (nodes * R).reshape(-1, 3)
        vals = rho(x).reshape(m_, q) * w * R**2
        d = nodes - z[:, None, :]
        d2 = np.einsum("mqi,mqi->mq", d, d) * R**2
        mass += np.bincount(cells, weights=vals.sum(1), minlength=n)
        fm = np.einsum("mq,mqi->mi", vals, nodes) * R
        for j in range(3):
            M[:, j] += np.bincount(cells, weights=fm[:, j], minlength=n)
        E += np.bincount(cells, weights=(vals * d2).sum(1), minlength=n)
    check_not_all_zero(mass, rho.name)
    return CellMoments(mass=mass, first_moment=M, energy=E, points=vor.points, radius=R)
