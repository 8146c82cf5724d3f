"""The eikonal solver: H(x, Du) = 1 on a :class:`~sphcvt.geodesic.mesh.TriMesh`.

:class:`EikonalSolver` lowers a Hamiltonian to the mesh once and keeps work buffers, so that the
many small solves of the centroid step (one source, stopped once a cell is covered) cost only the
nodes they touch.  One multi-source solve labels every node with its nearest generator (the
geodesic Voronoi diagram, or with offsets -w_k the geodesic power diagram) in
O(nodes log nodes), independent of the number of generators.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_points, positive_int
from ..errors import InputError
from . import _fmm
from .hamiltonians import Hamiltonian, as_hamiltonian, lower
from .mesh import TriMesh

__all__ = ["EikonalSolver", "EikonalSolution", "distance", "MAX_RINGS"]

#: the most rings of exactly initialised nodes around a source (beyond, the metric frozen at
#: the segment's midpoint is no longer more accurate than the march, and each source's
#: initialisation -- a walk per node to check that the source sees it -- grows as rings³)
MAX_RINGS = 10


@dataclass
class EikonalSolution:
    """The result of a multi-source solve.

    Attributes
    ----------
    values : (n,) float
        u(X_i) = min_k (d(y_k, X_i) - w_k).
    labels : (n,) int
        The generator k reaching each node first (-1: unreachable).
    order : (n,) int
        Nodes in acceptance order.
    sources : (K, dim) float
        The generators as located on the mesh.
    inside : (K,) bool
        Whether each generator lay in the mesh (else it was moved to the closest point).
    """

    values: np.ndarray
    labels: np.ndarray
    order: np.ndarray
    sources: np.ndarray
    inside: np.ndarray


class EikonalSolver:
    """Fast-marching solver for one mesh and one Hamiltonian.

    Parameters
    ----------
    mesh : TriMesh
    hamiltonian : Hamiltonian or str, optional
        Default Euclidean.  On 3-d surface meshes only the Euclidean (isotropic) one applies.
    rings : int
        Rings of nodes around a source's triangle that start with the exact local distance
        ‖X - Y‖ (metric at the midpoint of the segment; on 3-d meshes the chord), default 3,
        at most :data:`MAX_RINGS`.  On 2-d meshes only the nodes the source sees start so
        (their straight segment to the source lies in the mesh): a node behind a re-entrant
        corner or a hole gets its distance from the march, around the obstacle.
    """

    def __init__(self, mesh: TriMesh, hamiltonian: Hamiltonian | str | None = None, *,
                 rings: int = 3) -> None:
        if not isinstance(mesh, TriMesh):
            raise TypeError(f"mesh must be a TriMesh, got {type(mesh).__name__}")
        self.mesh = mesh
        self.hamiltonian = as_hamiltonian(hamiltonian)
        self.rings = positive_int(rings, name="rings", minimum=0)
        if self.rings > MAX_RINGS:
            raise InputError(f"rings must be <= {MAX_RINGS}, got {rings}")
        if mesh.dim == 3 and not self.hamiltonian.isotropic:
            raise InputError(f"metric {self.hamiltonian.name!r} needs a 2-d (parameter) mesh; "
                             "3-d surface meshes take the Euclidean metric only")
        pts2 = mesh.points if mesh.dim == 2 else np.zeros((mesh.n_nodes, 2))
        self.kinds, self.svals, self.gm = lower(self.hamiltonian, pts2)
        self._alloc()

    def clone(self) -> "EikonalSolver":
        """A solver for the same mesh and Hamiltonian with its own work buffers (for threads)."""
        other = object.__new__(EikonalSolver)
        other.__dict__.update({k: v for k, v in self.__dict__.items() if not k.startswith("_")})
        other._alloc()
        return other

    def _alloc(self) -> None:
        n = self.mesh.n_nodes
        it = self.mesh.march_arrays[0].dtype
        self._u = np.full(n, np.inf)
        self._state = np.zeros(n, np.int8)
        self._lab = np.full(n, -1, it)
        self._pa = np.full(n, -1, it)
        self._pb = np.full(n, -1, it)
        self._pl = np.ones(n)
        self._order = np.empty(n, it)
        self._hpos = np.full(n, -1, it)
        self._heap = np.empty(n, it)
        self._hkey = np.empty(n)
        self._touched = np.empty(n, it)
        self._abar = np.zeros(n)
        self._need = np.zeros(n)
        self._mark = np.zeros(n, np.int8)

    # -- geometry of a source point ---------------------------------------------------------
    def source_values(self, y) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        """Initial nodes, values and d(value)/dY for a source at ``y`` (dim,), and the located
        point (wrapped, or projected when outside), and whether it was inside."""
        m = self.mesh
        t, b, p, inside = m._locate(np.asarray(y, dtype=np.float64).reshape(1, m.dim))
        t, b, p, inside = int(t[0]), b[0], p[0], bool(inside[0])
        if m.dim == 2:
            nodes, vals, grads = _fmm.source_init_2d(
                m.triangles, m.loc, m.star_ptr, m.star_tri, self.kinds, self.svals, self.gm,
                t, b[0], b[1], b[2], self.rings, self._mark, m.boundary_distance)
        else:
            nodes, vals, grads = _fmm.source_init_3d(
                m.triangles, m.points, m.star_ptr, m.star_tri, t, p[0], p[1], p[2], self.rings,
                self._mark)
        self._last_triangle = t
        return nodes, vals, np.ascontiguousarray(grads), p, inside

    # -- solves -------------------------------------------------------------------------------
    def solve(self, sources, *, offsets=None) -> EikonalSolution:
        """u = min_k (d(y_k, ·) - w_k) and the labels, in one march from all sources.

        Parameters
        ----------
        sources : (K, dim) float
            Generators (parameter coordinates, or points of a 3-d surface mesh).
        offsets : (K,) float, optional
            Weights w_k of a power diagram (u(y_k) = -w_k); default 0.
        """
        m = self.mesh
        ys = as_points(sources, name="sources", dim=m.dim)
        K = len(ys)
        w = np.zeros(K) if offsets is None else np.asarray(offsets, dtype=float)
        if w.shape != (K,) or not np.isfinite(w).all():
            raise InputError(f"offsets must be {K} finite numbers")
        nodes, vals, labs, located, inside = [], [], [], np.empty_like(ys), np.zeros(K, bool)
        for k in range(K):
            nd, vl, _, p, ok = self.source_values(ys[k])
            nodes.append(nd)
            vals.append(vl - w[k])
            labs.append(np.full(len(nd), k, np.int64))
            located[k], inside[k] = p, ok
        tri, star_ptr, star_tri, star_j = m.march_arrays
        it = tri.dtype
        u = np.full(m.n_nodes, np.inf)
        state = np.zeros(m.n_nodes, np.int8)
        lab = np.full(m.n_nodes, -1, it)
        hpos = np.full(m.n_nodes, -1, it)
        order = np.empty(m.n_nodes, it)
        none = np.empty(0, it)   # no stencils kept (``track`` off): only cell_objective's need them
        nacc, _ = _fmm.march(tri, m.loc, star_ptr, star_tri, star_j, self.kinds, self.svals,
                             self.gm, np.concatenate(nodes), np.concatenate(vals),
                             np.concatenate(labs), self._need, 0, False, u, state, lab, none,
                             none, np.empty(0), order, hpos, self._heap, self._hkey,
                             self._touched)
        return EikonalSolution(u, lab.astype(np.int64), order[:nacc].astype(np.int64), located,
                               inside)

    def objective(self, y, nodes, weights, *, power: float = 2.0):
        """F(Y) = Σ_j weights_j d(Y, X_nodes_j)^power and dF/dY, by a march from Y stopped once
        every node of ``nodes`` is reached, and the reverse sweep.

        Returns (F, grad, located point, inside).  ``grad`` is in parameter coordinates
        (2-d) or tangent to the source triangle (3-d).
        """
        m = self.mesh
        src, vals, grads, p, inside = self.source_values(y)
        need = self._need
        nodes = np.asarray(nodes, dtype=np.int64)
        need[nodes] = weights
        n_need = int(np.count_nonzero(need[nodes] > 0))
        try:
            tri, star_ptr, star_tri, star_j = m.march_arrays
            F, g = _fmm.cell_objective(tri, m.loc, star_ptr, star_tri, star_j, self.kinds,
                                       self.svals, self.gm, src, vals, grads, need, n_need,
                                       float(power), self._u, self._state, self._lab, self._pa,
                                       self._pb, self._pl, self._order, self._hpos, self._heap,
                                       self._hkey, self._touched, self._abar)
        finally:
            need[nodes] = 0.0
        if m.dim == 3:
            P = m.points[m.triangles[self._last_triangle]]
            a, b = P[1] - P[0], P[2] - P[0]
            nrm = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                            a[0] * b[1] - a[1] * b[0]])
            nrm /= np.sqrt(nrm @ nrm)
            g = g - (g @ nrm) * nrm
        return F, g, p, inside


def distance(mesh: TriMesh, sources, hamiltonian=None, *, offsets=None) -> EikonalSolution:
    """One multi-source solve (convenience wrapper around :class:`EikonalSolver`)."""
    return EikonalSolver(mesh, hamiltonian).solve(sources, offsets=offsets)
