"""The exact Hessian of the CVT energy in a convex polygon (Iri, Murota & Ohya 1984; Asami 1991).

The Voronoi edges of the clipped cells (:class:`sphcvt.tessellation.planar.PolygonVoronoi`)
are straight segments; their moments ``∫ρ``, ``∫ρ x``, ``∫ρ x x^T`` (Gauss-Legendre along each
segment: 2 points are exact for a constant density) give the blocks of
:func:`sphcvt.tessellation.hessian.euclidean_blocks`.  Edges on the polygon's boundary do not
move with the generators and contribute nothing.  At a stable CVT the Hessian is positive
definite (a polygon has no rigid motions that keep the energy), so Newton's method needs no
shift there.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._validate import positive_int

from .hessian import assemble_blocks, euclidean_blocks, hessian_density, segment_moments

__all__ = ["polygon_energy_hessian", "polygon_voronoi_edges"]


def polygon_voronoi_edges(diagram) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The interior Voronoi edges of a clipped diagram: cell pairs ``(ne, 2)`` (i < j) and
    the end points ``a, b`` ``(ne, 2)`` of each edge."""
    from .planar import _next_position

    nxt = _next_position(diagram.cell_ptr)
    owner = np.repeat(np.arange(diagram.n_cells), diagram.cell_sizes)
    j = diagram.cell_neighbors
    keep = j > owner
    p = np.flatnonzero(keep)
    cells = np.stack([owner[p], j[p]], axis=1).astype(np.int64)
    return cells, diagram.vertices[p], diagram.vertices[nxt[p]]


def polygon_energy_hessian(evaluation, density=None, *, nodes: int = 8) -> sp.csr_matrix:
    """The Hessian of the CVT energy at an evaluated generator set in a polygon.

    Parameters
    ----------
    evaluation : Evaluation
        An evaluation on a :class:`~sphcvt.surfaces.Polygon` with the same ``density``.
    density : None, float, str, callable or Density, optional
        ρ (``None``: the evaluation's own, :func:`~sphcvt.tessellation.hessian.hessian_density`).
    nodes : int
        Gauss-Legendre points per Voronoi edge for a non-constant density (8: exact for
        ρ of degree 13 along the edge; with 4 the Hessian of a Monte Carlo start under
        ``exp(-20 |x|^2)`` in the hexagon of circumradius 2 was off by 1e-3 relative).

    Returns
    -------
    scipy.sparse.csr_matrix, shape (2n, 2n)
        Symmetric; acts on ``v.reshape(-1)`` for ``v`` of shape (n, 2).  Units: density ×
        length^2.
    """
    nodes = positive_int(nodes, name="nodes")
    rho = hessian_density(evaluation, density)
    cells, a, b = polygon_voronoi_edges(evaluation.diagram)
    T0, T1, T2, origin = segment_moments(a, b, rho, nodes=nodes)
    i, j = cells[:, 0], cells[:, 1]
    diag, off = euclidean_blocks(evaluation.points, evaluation.moments.mass, i, j, T0, T1, T2,
                                 origin)
    return assemble_blocks(diag, off, i, j)
