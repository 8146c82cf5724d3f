"""Cells of a geodesic Voronoi (or power) diagram on a mesh, with sub-triangle accuracy.

After one multi-source solve every node carries a label and its generator's distance.  A
triangle whose vertices carry different labels is split by the piecewise-linear minimum of the
labels' distance interpolants (the other labels' values at a vertex come from a one-layer
extension: the same local update, restricted to that label's neighbours).  Each node then holds
the weights ``∫ ρ φ_v`` of the parts of its star in each cell, which give every cell
quantity by a sum over nodes:

* mass π(S_k) = Σ_v w_vk,
* first moment Σ_v w_vk X_v (exact for ρ linear on triangles),
* energy Σ_v w_vk u_k(X_v)² (the K-means functional (3)),
* the centroid objective F_k(Y) = Σ_v w_vk d(Y, X_v)² of the geodesic centroid step,
* dπ_k/dw_j, the boundary integrals ∫ ρ / |∇(u_k - u_j)| ds used by Newton on power weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _fmm
from .eikonal import EikonalSolution, EikonalSolver

__all__ = ["Partition", "partition"]


@dataclass
class Partition:
    """Node weights of the cells of a diagram (see the module docstring).

    Attributes
    ----------
    K : int
    labels, values : (n,) int, float
        From the solve.
    own : (n,) float
        Weight of each node in its own cell.
    f_node, f_label, f_weight, f_value : (f,) arrays
        Weights of nodes in neighbouring cells (node, cell, weight, extended distance).
    b_k, b_j, b_val : (b,) arrays
        Boundary integrals between cells k and j (seen from k).
    """

    K: int
    labels: np.ndarray
    values: np.ndarray
    own: np.ndarray
    f_node: np.ndarray
    f_label: np.ndarray
    f_weight: np.ndarray
    f_value: np.ndarray
    b_k: np.ndarray
    b_j: np.ndarray
    b_val: np.ndarray

    @property
    def masses(self) -> np.ndarray:
        """π(S_k) (K,)."""
        ok = self.labels >= 0
        return (np.bincount(self.labels[ok], self.own[ok], minlength=self.K)
                + np.bincount(self.f_label, self.f_weight, minlength=self.K))[:self.K]

    def cell_energies(self, offsets=None) -> np.ndarray:
        """Σ_v w_vk d_k(X_v)² per cell (d_k = u + w_k for power diagrams)."""
        w = np.zeros(self.K) if offsets is None else np.asarray(offsets, float)
        ok = self.labels >= 0
        d_own = self.values[ok] + w[self.labels[ok]]
        d_f = self.f_value + w[self.f_label]
        return (np.bincount(self.labels[ok], self.own[ok] * d_own ** 2, minlength=self.K)
                + np.bincount(self.f_label, self.f_weight * d_f ** 2, minlength=self.K))

    def energy(self, offsets=None) -> float:
        """The K-means functional Σ_k ∫_{S_k} ρ d(x, y_k)² dx."""
        return float(self.cell_energies(offsets).sum())

    def entries(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every (node, cell, weight > 0) of the diagram, own and foreign: (e,) arrays."""
        ok = np.flatnonzero(self.labels >= 0)
        nodes = np.concatenate([ok, self.f_node])
        labs = np.concatenate([self.labels[ok], self.f_label])
        wts = np.concatenate([self.own[ok], self.f_weight])
        keep = wts > 0
        return nodes[keep], labs[keep], wts[keep]

    def cells(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """For every cell, its nodes and their weights (own and foreign)."""
        nodes, labs, wts = self.entries()
        order = np.argsort(labs, kind="stable")
        bounds = np.searchsorted(labs[order], np.arange(self.K + 1))
        return [(nodes[order[bounds[k]:bounds[k + 1]]], wts[order[bounds[k]:bounds[k + 1]]])
                for k in range(self.K)]

    def mass_jacobian(self) -> np.ndarray:
        """J = dπ/dw (K, K): J_kj = -b_kj (j ≠ k), J_kk = Σ_j b_kj (symmetric, J·1 = 0)."""
        J = np.zeros((self.K, self.K))
        np.add.at(J, (self.b_k, self.b_j), -self.b_val)
        np.add.at(J, (self.b_k, self.b_k), self.b_val)
        return 0.5 * (J + J.T)


def partition(solver: EikonalSolver, solution: EikonalSolution, rho_nodes: np.ndarray,
              K: int) -> Partition:
    """Split the mesh of ``solver`` into the ``K`` cells of ``solution``.

    Parameters
    ----------
    rho_nodes : (n,) float
        Density times area element at the nodes.
    """
    m = solver.mesh
    lab = np.ascontiguousarray(solution.labels, dtype=np.int64)
    u = np.ascontiguousarray(solution.values, dtype=np.float64)
    tri, star_ptr, star_tri, _ = m.march_arrays
    own, fn, fl, fw, fv, bk, bj, bv = _fmm.partition(
        tri, m.loc, star_ptr, star_tri, solver.kinds, solver.svals, solver.gm, u,
        lab, np.ascontiguousarray(rho_nodes, dtype=np.float64))
    # merge foreign entries of the same (node, cell)
    if len(fn):
        key = fn * K + fl
        uk, inv = np.unique(key, return_inverse=True)
        fw = np.bincount(inv, fw)
        fv = np.bincount(inv, fv) / np.bincount(inv)  # one value per (node, cell) anyway
        fn, fl = uk // K, uk % K
    return Partition(K, lab, u, own, fn.astype(np.int64), fl.astype(np.int64), fw, fv,
                     bk, bj, bv)
