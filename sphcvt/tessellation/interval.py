"""Voronoi cells on an interval, their moments, the graph Laplacian and the exact Hessian.

On ``[a, b]`` with generators sorted as ``z_1 < ... < z_n`` the cells are
``V_i = (d_{i-1}, d_i)``, ``d_i = (z_i + z_{i+1}) / 2``, ``d_0 = a``, ``d_n = b``.  A cell's
moments are those of a segment ``(l, r)``: for a constant density ρ the closed forms ::

    m = ρ (r - l),   M = ρ (r^2 - l^2) / 2,   E = ρ ((r - z)^3 - (l - z)^3) / 3,

and otherwise Gauss-Legendre with ``degree // 2 + 1`` points per cell (exact for polynomial
ρ of the degree).

Hateley, Wei & Chen (2015, §4) give the exact Hessian, tridiagonal (eq. 9) ::

    ∂²E/∂z_i∂z_{i+1} = -ρ(d_i) (z_{i+1} - z_i) / 2,
    ∂²E/∂z_i²        = 2 m_i - ρ(d_i) (z_{i+1} - z_i) / 2 - ρ(d_{i-1}) (z_i - z_{i-1}) / 2,

the one-dimensional case of :func:`sphcvt.tessellation.hessian.euclidean_blocks` (the face
between two cells is the point d_i), and their graph Laplacian (eq. 10): the Hessian with its
diagonal replaced by the sum of the off-diagonals' magnitudes, plus -- as eq. (8) adds for the
fan triangles against the boundary -- twice the mass of the segments ``(a, z_1)`` and
``(z_n, b)`` to the end cells (then ``a_ii`` equals the Hessian's diagonal for the end cells of
a uniform grid too).  The evaluation hands the preconditioner these weights as its
``kite_mass`` (``ρ(d_i) (z_{i+1} - z_i) / 2``: the midpoint rule for half the mass of the
"kite" ``(z_i, z_{i+1})``; in the plane eq. (8)'s kite mass is, in the same way, the
Hessian's normal-normal off-diagonal block) and ``boundary_mass``.
"""

from __future__ import annotations

import numpy as np

from .._validate import positive_int
from ..density import as_density, check_not_all_zero
from .engine import DensityValues
from .evaluation import CellMoments, Evaluation, energy_noise
from .hessian import assemble_blocks, euclidean_blocks, hessian_density

__all__ = ["IntervalVoronoi", "IntervalEvaluator", "interval_energy_hessian",
           "segment_rule", "interval_moments"]



def segment_rule(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre points on [0, 1] and weights (sum 1) exact to polynomial ``degree``."""
    from .hessian import gauss_legendre

    return gauss_legendre(positive_int(degree, name="degree") // 2 + 1)


def interval_moments(left: np.ndarray, right: np.ndarray, z: np.ndarray, *, density,
                     rule=None, values: DensityValues | None = None):
    """Moments of the segments ``(left_i, right_i)`` about ``z_i``.

    Parameters
    ----------
    left, right : (n,) float
        Segment end points (``left <= right``).
    z : (n,) float
        The generators (energies are measured from them).
    density : Density
        ρ on ``(m, 1)`` points.
    rule : (s (q,), w (q,)), optional
        Rule on [0, 1] for a non-constant density (:func:`segment_rule`).
    values : DensityValues, optional
        The density evaluator at the nodes.

    Returns
    -------
    length, mass : (n,) float
    first_moment : (n,) float
    energy : (n,) float
    """
    length = right - left
    if density.is_constant:
        rho = density.constant_value(left[:1]) if len(left) else 1.0
        mass = rho * length
        M = 0.5 * rho * (right * right - left * left)
        E = rho * ((right - z) ** 3 - (left - z) ** 3) / 3.0
        return length, mass, M, E
    s, w = rule
    x = left[:, None] + length[:, None] * s[None, :]                  # (n, q)
    vals = values if values is not None else DensityValues(density)
    rho = vals(x.reshape(-1, 1)).reshape(x.shape) * (length[:, None] * w[None, :])
    mass = rho.sum(axis=1)
    M = np.einsum("nq,nq->n", rho, x)
    E = np.einsum("nq,nq->n", rho, (x - z[:, None]) ** 2)
    return length, mass, M, E


class IntervalVoronoi:
    """The Voronoi diagram of generators on an interval.

    Parameters
    ----------
    surface : Interval
        The interval.
    points : (n, 1) array_like of float
        Generators in it (validated; no duplicates).

    Attributes
    ----------
    points : (n, 1) float
    order : (n,) int64
        The generators from left to right.
    left, right : (n,) float
        Each cell's end points (in the generators' order).
    areas : (n,) float
        Cell lengths (sum: the interval's length).
    cell_neighbors : (n, 2) int64
        The cells on the left and on the right, -1 at an end of the interval.
    edge_cells : (n - 1, 2) int64
        Adjacent cells, i < j, one row per breakpoint (left to right).
    breakpoints : (n - 1,) float
        The points ``d_i`` between adjacent cells, left to right.
    """

    def __init__(self, surface, points, *, _validated: bool = False) -> None:
        self.surface = surface
        pts = (np.asarray(points, dtype=float) if _validated
               else surface.validate_points(points, name="points"))
        self.points = pts
        z = pts[:, 0]
        n = len(z)
        order = np.argsort(z, kind="stable")
        zs = z[order]
        d = np.concatenate([[surface.a], 0.5 * (zs[1:] + zs[:-1]), [surface.b]])
        self.order = order
        self.breakpoints = d[1:-1].copy()
        self.left = np.empty(n)
        self.right = np.empty(n)
        self.left[order] = d[:-1]
        self.right[order] = d[1:]
        self.areas = self.right - self.left
        nb = np.full((n, 2), -1, dtype=np.int64)
        nb[order[1:], 0] = order[:-1]
        nb[order[:-1], 1] = order[1:]
        self.cell_neighbors = nb
        self.edge_cells = np.sort(np.stack([order[:-1], order[1:]], axis=1), axis=1)

    @property
    def n_cells(self) -> int:
        return len(self.points)

    def cell(self, i: int) -> np.ndarray:
        """The end points ``(2,)`` of cell ``i``."""
        if not 0 <= i < self.n_cells:
            raise IndexError(f"cell index {i} out of range [0, {self.n_cells})")
        return np.array([self.left[i], self.right[i]])

    def summary(self) -> dict:
        """Counts and length statistics as a JSON-friendly dict."""
        return {"n_cells": self.n_cells, "n_edges": int(len(self.edge_cells)),
                "area_total": float(self.areas.sum()), "area_min": float(self.areas.min()),
                "area_max": float(self.areas.max())}

    def __repr__(self) -> str:
        return f"IntervalVoronoi(n_cells={self.n_cells}, surface={self.surface!r})"


class IntervalEvaluator:
    """CVT energy, gradient and moments of generator sets on an interval.

    Parameters
    ----------
    surface : Interval
        The interval.
    density : optional
        ρ (see :func:`sphcvt.density.as_density`; callables get ``(m, 1)`` arrays); constant
        densities use closed forms.
    degree : int, optional
        Polynomial degree of the Gauss-Legendre rule for non-constant densities (default 4:
        3 points, degree 5).
    """

    def __init__(self, surface, density=None, *, degree: int | None = None) -> None:
        from .triangle_rules import DEFAULT_DEGREE

        self.surface = surface
        self.density = as_density(density)
        self.degree = DEFAULT_DEGREE if degree is None else positive_int(degree, name="degree")
        self._rule = segment_rule(self.degree)
        self._values = DensityValues(self.density)
        self.stats = {"evaluations": 0}

    def evaluate(self, points: np.ndarray, *, base=None) -> Evaluation:
        """Energy, gradient and moments of ``points`` ((n, 1) in the interval; not validated)."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        self.stats["evaluations"] += 1
        surface = self.surface
        vor = IntervalVoronoi(surface, pts, _validated=True)
        z = pts[:, 0]
        length, mass, M, E = interval_moments(vor.left, vor.right, z, density=self.density,
                                              rule=self._rule, values=self._values)
        check_not_all_zero(mass, self.density.name)
        mom = CellMoments(mass=mass, first_moment=M[:, None], energy=E, points=pts,
                          surface=surface)
        grad = mom.ambient_gradient
        energy = float(E.sum())
        density, values = self.density, self._values

        def kites():
            e = vor.edge_cells
            o = vor.order
            h = np.diff(z[o])
            rho_d = _density_at(density, values, vor.breakpoints)
            kite = 0.5 * rho_d * h
            boundary = np.zeros(len(z))
            if len(z):
                first, last = o[0], o[-1]
                a, b = surface.a, surface.b
                lo, mlo, _, _ = interval_moments(np.array([a]), np.array([z[first]]),
                                                 np.array([a]), density=density,
                                                 rule=self._rule, values=values)
                hi, mhi, _, _ = interval_moments(np.array([z[last]]), np.array([b]),
                                                 np.array([b]), density=density,
                                                 rule=self._rule, values=values)
                boundary[first] += mlo[0]
                boundary[last] += mhi[0]
            return e, kite, boundary

        return Evaluation(pts, energy, grad, mom, length, surface=surface, kites=kites,
                          noise=energy_noise(energy), diagram=vor, density=self.density)

    __call__ = evaluate

    def checkpoint_arrays(self, evaluation) -> dict:
        """Nothing to save: the evaluator keeps no state."""
        return {}

    def restore(self, points: np.ndarray, arrays: dict) -> Evaluation:
        return self.evaluate(points)


def _density_at(density, values, x: np.ndarray) -> np.ndarray:
    """ρ at the points ``x`` (m,) of the line."""
    if len(x) == 0:
        return np.zeros(0)
    if density.is_constant:
        return np.full(len(x), density.constant_value(x[:1]))
    return values(np.ascontiguousarray(x[:, None]))


def interval_energy_hessian(evaluation, density=None):
    """The exact Hessian (eq. 9 of Hateley et al.) at an evaluated generator set.

    Parameters
    ----------
    evaluation : Evaluation
        An evaluation on an :class:`~sphcvt.surfaces.interval.Interval` with ``density``.
    density : optional
        ρ (``None``: the evaluation's own, :func:`~sphcvt.tessellation.hessian.hessian_density`).

    Returns
    -------
    scipy.sparse.csr_matrix, shape (n, n)
        Tridiagonal in the generators' left-to-right order (in the given order: a permuted
        tridiagonal matrix).
    """
    rho = hessian_density(evaluation, density)
    vor = evaluation.diagram
    e = vor.edge_cells
    d = vor.breakpoints
    # the face between two cells is the point d: ∫ρ f dσ = ρ(d) f(d) (moments about d)
    T0 = _density_at(rho, DensityValues(rho), d)
    zero = np.zeros((len(d), 1))
    diag, off = euclidean_blocks(evaluation.points, evaluation.moments.mass, e[:, 0], e[:, 1],
                                 T0, zero, zero[:, :, None], d[:, None])
    return assemble_blocks(diag, off, e[:, 0], e[:, 1])
