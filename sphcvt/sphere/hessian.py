"""The exact Hessian of the CVT energy on the product of spheres (Iri / Asami carried to S^2).

For generators ``z_i`` on the unit sphere the cells are ``V_i = {x : x.(z_i - z_j) >= 0}``
(the Voronoi edges lie on the great circles ``x.(z_i - z_j) = 0``), the energy is
``F = Σ_i ∫_{V_i} ρ |x - z_i|^2 dA`` and its Euclidean gradient ``g_i = 2 (m_i z_i - M_i)``.
Moving ``z_j`` by a tangent ``δ`` moves the edge ``e_ij`` of cell i by ``-(x.δ) / d_ij`` along
its outward normal (``d_ij = |z_i - z_j|``), so with ``S_ij = ∫_{e_ij} ρ x x^T ds`` (a line
integral along the arc) and ``P_i = I - z_i z_i^T``, the Riemannian Hessian has the blocks ::

    H_ij = (2 / d_ij) P_i S_ij P_j                              (i ~ j)
    H_ii = P_i [(2 m_i - z_i.g_i) I - Σ_j (2 / d_ij) S_ij] P_i

(the ``- z_i.g_i`` term is the curvature of the sphere: the Riemannian Hessian of a function
restricted to the sphere).  In the plane this is the Hessian of Iri, Murota & Ohya and of
Asami; for a regular hexagonal lattice ``H_ij = -(d L / 2) e e^T + (L^3 / 6 d) τ τ^T`` with L
the edge length, e the edge direction and τ the edge tangent.  The line integrals use
Gauss-Legendre points on each great-circle arc (exact for ρ = 1 up to rounding in the limit of
many points; 4 points give ~1e-12 relative for arcs of a degree).  For radius R the Hessian
with respect to ``z = R ẑ`` is ``R^2`` times that of the unit sphere (ρ evaluated at R x).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._validate import positive_int
from ..tessellation.triangle_rules import gauss_legendre
from ..tessellation.hessian import (assemble_blocks, euclidean_blocks, hessian_density,
                                    moments_from_nodes)

__all__ = ["energy_hessian", "voronoi_edge_arcs"]


def voronoi_edge_arcs(evaluation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Voronoi edges of an evaluation: cell pairs and the two end points of each arc.

    Parameters
    ----------
    evaluation : Evaluation or FastEvaluation
        Of generators on a sphere.

    Returns
    -------
    cells : (ne, 2) ndarray of int64
        The two cells of each edge.
    a, b : (ne, 3) ndarray of float
        Unit vectors of the arc's end points (the Voronoi vertices).
    """
    from .moments import voronoi_edges

    cells, ends, v = voronoi_edges(evaluation)
    return cells, v[ends[:, 0]], v[ends[:, 1]]


def energy_hessian(evaluation, density=None, *, nodes: int = 4) -> sp.csr_matrix:
    """The Riemannian Hessian of the CVT energy at an evaluated generator set.

    Parameters
    ----------
    evaluation : Evaluation or FastEvaluation
        An evaluation of the generators (``sphcvt.evaluate`` or the optimizers' evaluator).
    density : None, float, str, callable or Density, optional
        ρ (``None``: the density the evaluation was made with, ρ = 1 where it does not record
        one).  A density that differs from the recorded one at the generators is refused.
    nodes : int
        Gauss-Legendre points per Voronoi edge for the line integrals.

    Returns
    -------
    scipy.sparse.csr_matrix, shape (3n, 3n)
        Symmetric; acts on tangent fields flattened row-wise (``v.reshape(-1)`` for ``v`` of
        shape (n, 3)) and annihilates normal components.  Units: density × length^2.
    """
    nodes = positive_int(nodes, name="nodes")
    rho = hessian_density(evaluation, density)
    mom = evaluation.moments
    R = float(mom.radius)
    z = np.asarray(evaluation.points, dtype=float) / R
    m = np.asarray(mom.mass, dtype=float) / R**2
    cells, a, b = voronoi_edge_arcs(evaluation)
    i, j = cells[:, 0], cells[:, 1]

    # Gauss-Legendre on each arc a -> b (slerp parametrisation by arc length)
    s, w = gauss_legendre(nodes)
    cross = np.cross(a, b)
    sin_t = np.linalg.norm(cross, axis=1)
    theta = np.arctan2(sin_t, np.einsum("ij,ij->i", a, b))
    live = sin_t > 1e-15
    theta = np.where(live, theta, 0.0)
    sin_safe = np.where(live, sin_t, 1.0)
    phi = theta[:, None] * s[None, :]                                   # (ne, q)
    x = (np.sin(theta[:, None] - phi)[..., None] * a[:, None, :]
         + np.sin(phi)[..., None] * b[:, None, :]) / sin_safe[:, None, None]
    # a zero-length edge (co-circular generators) has weight 0; its nodes would be the zero
    # vector, where a density is undefined (0 * NaN = NaN): put them at the edge's point
    x = np.where(live[:, None, None], x, a[:, None, :])
    wts = theta[:, None] * w[None, :]                                   # (ne, q)
    if rho.is_constant:  # one value (at any point)
        wts = wts * rho.constant_value(R * a[:1])
    else:
        from ..tessellation.engine import DensityValues   # validated, scalars broadcast

        wts = wts * DensityValues(rho)(R * x.reshape(-1, 3)).reshape(wts.shape)
    # the Euclidean blocks of the arcs (one formula for every surface), then the Riemannian
    # Hessian: projected to the tangent planes, with the sphere's curvature term -(z_i.g_i) P_i
    T0, T1, T2 = moments_from_nodes(x, wts)
    diag, off = euclidean_blocks(z, m, i, j, T0, T1, T2)
    eye = np.eye(3)
    P = eye[None] - z[:, :, None] * z[:, None, :]                       # (n, 3, 3)
    g = mom.ambient_gradient / R**3          # in the unit sphere's scaling of z, m, M
    diag = diag - np.einsum("ij,ij->i", z, g)[:, None, None] * eye[None]
    diag = P @ diag @ P
    off = P[i] @ off @ P[j]                                             # block (i, j)
    return assemble_blocks(diag * R**2, off * R**2, i, j)
