"""One evaluation type for every surface: energy, tangent gradient, cell moments, adjacency.

Every evaluator (:meth:`sphcvt.surfaces.Surface.evaluator`) returns an :class:`Evaluation`.
The optimizers read only what is defined here, so a new surface plugs in by producing these
arrays from its own tessellation:

* ``points`` -- the generators z_i, ``(n, dim)``;
* ``energy`` -- ``F = Σ_i ∫_{V_i} ρ |x - z_i|^2 dA``;
* ``gradient`` -- the tangent gradient ``P_i 2 (m_i z_i - M_i)`` (Liu et al. 2009, eq. 7);
* ``moments`` -- :class:`CellMoments`: masses ``m_i``, first moments ``M_i``, cell energies,
  and the constrained centroids of Du, Gunzburger & Ju's Theorem 2.1 (the surface's
  projection of ``M_i / m_i``);
* ``areas`` -- cell areas;
* ``edges``, ``kite_mass``, ``boundary_mass`` -- the adjacency (each pair of cells sharing a
  Voronoi edge once), the mass of the two fan triangles of each edge and, per cell, of its fan
  triangles against the domain's boundary (Hateley, Wei & Chen 2015, eq. 8), for the
  graph-Laplacian preconditioner (may be computed on first access);
* ``energy_noise`` -- an estimate of the rounding error of ``energy`` (line searches);
* ``diagram`` -- the surface's full tessellation object (built on first access when the
  evaluator did not need it).
"""

from __future__ import annotations

import functools

from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Evaluation", "CellMoments", "ResidualMeasures", "centroidal_residuals",
           "energy_noise"]


def energy_noise(energy: float, *, cancelling: float | None = None) -> float:
    """An estimate of the absolute rounding error of a total energy: ``64 ε |E|`` for energies
    integrated term by term, or ``64 ε cancelling`` when each term is a difference of larger
    ones (the sphere's constant density ``E_i = 2 R^2 m_i - 2 z_i·M_i``: ``cancelling =
    2 R^2 Σ|m_i|``); 64 covers the terms' own rounding, summed.  The line searches treat energy
    changes below it as noise."""
    scale = abs(float(energy)) if cancelling is None else float(cancelling)
    return float(64.0 * np.finfo(float).eps * scale)


@dataclass
class CellMoments:
    """Moments of the cells of a tessellation.

    Attributes
    ----------
    mass : (n,) float
        ``m_i = ∫_{V_i} ρ dA`` (length^2 times density units).
    first_moment : (n, dim) float
        ``M_i = ∫_{V_i} ρ x dA``.
    energy : (n,) float
        ``E_i = ∫_{V_i} ρ |x - z_i|^2 dA``.
    points : (n, dim) float
        The generators z_i.
    surface : Surface
        The surface the cells live on (gives the constrained centroid).
    """

    mass: np.ndarray
    first_moment: np.ndarray
    energy: np.ndarray
    points: np.ndarray
    surface: object

    @property
    def radius(self) -> float:
        """The sphere radius (spheres only)."""
        return self.surface.radius

    @property
    def centroid(self) -> np.ndarray:
        """(n, dim) float: mass centroids ``M_i / m_i`` (off a curved surface)."""
        return self.first_moment / self.mass[:, None]

    @property
    def ambient_gradient(self) -> np.ndarray:
        """(n, dim) float: the energy's gradient in the ambient space, ``2 (m_i z_i - M_i)``
        (the one formula; the tangent gradient is its projection to the surface, and on a
        creased mesh the line search's one-sided slope takes it as it is)."""
        return 2.0 * (self.mass[:, None] * self.points - self.first_moment)

    @functools.cached_property
    def constrained_centroid(self) -> np.ndarray:
        """(n, dim) float: the constrained centroids ``proj(M_i / m_i)`` on the surface;
        cells of zero mass keep their generator.  Projected once and kept (the residuals, a
        Lloyd step and the optimizers' checks share it)."""
        return self.surface.constrained_centroid(self.first_moment, self.mass,
                                                 fallback=self.points)

    @property
    def total_energy(self) -> float:
        """Σ_i E_i."""
        return float(self.energy.sum())

    def reordered(self, index: np.ndarray) -> "CellMoments":
        """The same moments with the cells taken in the order ``index``."""
        return CellMoments(mass=self.mass[index], first_moment=self.first_moment[index],
                           energy=self.energy[index], points=self.points[index],
                           surface=self.surface)


def centroidal_residuals(moments: CellMoments, areas: np.ndarray) -> np.ndarray:
    """Dimensionless residuals ``r_i = |z_i - c_i^*| / sqrt(A_i)`` (c_i^* constrained centroid).

    Cells of zero mass (a density that vanishes on the whole cell) get residual 0.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        d = moments.points - moments.constrained_centroid
        r = np.sqrt(np.einsum("ij,ij->i", d, d)) / np.sqrt(areas)
    return np.where((moments.mass > 0) & (areas > 0), r, 0.0)


class ResidualMeasures:
    """Centroidal residuals and scaled gradient norm of an evaluation.

    Needs ``moments``, ``gradient`` and ``cell_areas``.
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

    @property
    def grad_sqrt_scaled(self) -> float:
        """``||D^{-1/2} ∇F||`` with D = diag(m_i): each cell's gradient divided by the square
        root of its mass (see :func:`sphcvt.optimize.result.grad_sqrt_scaled`); cells of zero
        mass contribute 0."""
        m = np.asarray(self.moments.mass, dtype=float)
        g = np.asarray(self.gradient, dtype=float)
        w = np.where(m > 0, 1.0 / np.where(m > 0, m, 1.0), 0.0)
        return float(np.sqrt(np.einsum("ij,ij,i->", g, g, w)))


class Evaluation(ResidualMeasures):
    """Everything one energy evaluation knows (see the module notes).

    Parameters
    ----------
    points : (n, dim) float
        Generators.
    energy : float
        Σ_i E_i.
    gradient : (n, dim) float
        Tangent gradient of the energy.
    moments : CellMoments
        Cell moments.
    areas : (n,) float
        Cell areas.
    surface : Surface
        The surface.
    edges : (ne, 2) int64, optional
        Adjacent cell pairs, each once.
    kite_mass : (ne,) float, optional
        Mass of the two fan triangles of each edge.
    kites : callable, optional
        ``kites() -> (edges, kite_mass)`` or ``(edges, kite_mass, boundary_mass)``, computed
        on first access of any.
    boundary_mass : (n,) float, optional
        Mass of each cell's fan triangles against the boundary (None: a closed surface).
    noise : float
        Absolute rounding-error estimate of ``energy``.
    diagram : object, optional
        The tessellation; else ``tessellate()`` builds it on first access.
    tessellate : callable, optional
        ``tessellate() -> diagram``.
    state : object, optional
        Evaluator-specific state (e.g. the sphere's Delaunay triangulation, reused by the
        next evaluation's repair).
    flips : int
        Sphere: edge flips of the repair (-1: a fresh hull; -2: the diagram path).
    density : Density, optional
        The density ρ the moments were integrated with (None: not recorded), for what is
        computed from the evaluation later (:func:`sphcvt.energy_hessian`).
    """

    def __init__(self, points, energy, gradient, moments, areas, *, surface, edges=None,
                 kite_mass=None, kites: Callable | None = None, boundary_mass=None,
                 noise: float = 0.0,
                 diagram=None, tessellate: Callable | None = None, state=None,
                 flips: int = -2, density=None) -> None:
        self.points = points
        self.energy = float(energy)
        self.gradient = gradient
        self.moments = moments
        self.areas = areas
        self.surface = surface
        self._edges = edges
        self._kite_mass = kite_mass
        self._kites = kites
        self._boundary_mass = boundary_mass
        self.energy_noise = float(noise)
        self._diagram = diagram
        self._tessellate = tessellate
        self.state = state
        self.flips = int(flips)
        self.density = density
        self._residuals = None

    def _load_kites(self) -> None:
        if self._kites is not None and (self._edges is None or self._kite_mass is None):
            out = self._kites()
            self._edges, self._kite_mass = out[0], out[1]
            if len(out) > 2:
                self._boundary_mass = out[2]
            self._kites = None

    @property
    def edges(self) -> np.ndarray:
        """(ne, 2) int64: pairs of adjacent cells, each once."""
        self._load_kites()
        return self._edges

    @property
    def kite_mass(self) -> np.ndarray:
        """(ne,) float: ``∫_{τ_ij ∪ τ_ji} ρ dA`` of each edge (Hateley et al., eq. 8)."""
        self._load_kites()
        return self._kite_mass

    @property
    def boundary_mass(self):
        """(n,) float or None: mass of each cell's fan triangles against the boundary."""
        self._load_kites()
        return self._boundary_mass

    @property
    def diagram(self):
        """The surface's tessellation of ``points`` (built on first access)."""
        if self._diagram is None:
            if self._tessellate is not None:
                self._diagram = self._tessellate()
            else:
                self._diagram = self.surface.tessellate(self.points)
        return self._diagram

    @property
    def cell_areas(self) -> np.ndarray:
        """(n,) float: the cell areas."""
        return self.areas

    @property
    def triangulation(self):
        """The sphere's Delaunay triangulation (None elsewhere, or on the diagram path)."""
        from ..sphere.repair import Triangulation

        return self.state if isinstance(self.state, Triangulation) else None

    @property
    def constrained_centroids(self) -> np.ndarray:
        """(n, dim) float: the Lloyd map ``proj(M_i / m_i)`` (zero-mass cells keep z_i)."""
        return self.moments.constrained_centroid

    def reordered(self, index: np.ndarray) -> "Evaluation":
        """This evaluation with the cells in the order ``index`` (for the user's view of an
        optimizer's internally reordered generators); adjacency and diagram are rebuilt from
        the points on access."""
        inv = np.empty_like(index)
        inv[index] = np.arange(len(index))
        edges = kite = boundary = None
        if self._edges is not None or self._kites is not None:
            e = self.edges
            edges = None if e is None else inv[e]
            kite = self.kite_mass
            b = self.boundary_mass
            boundary = None if b is None else b[index]
        return Evaluation(self.points[index], self.energy, self.gradient[index],
                          self.moments.reordered(index), self.areas[index],
                          surface=self.surface, edges=edges, kite_mass=kite,
                          boundary_mass=boundary, noise=self.energy_noise, flips=self.flips,
                          density=self.density)

    def __repr__(self) -> str:
        return (f"Evaluation(n={len(self.points)}, energy={self.energy:.6g}, "
                f"r_rms={self.r_rms:.3g}, surface={self.surface!r})")
