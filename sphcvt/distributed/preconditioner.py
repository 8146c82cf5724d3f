"""The graph-Laplacian preconditioner applied blockwise (block Jacobi over the partition).

The global preconditioner of Hateley, Wei & Chen (:class:`~sphcvt.optimize.preconditioners.
LaplacianPreconditioner`) factors one n x n shifted graph Laplacian on the client.  Past a few
million cells that matrix and its AMG hierarchy no longer belong on one machine, and its
V-cycles are serial.  :class:`BlockPreconditioner` keeps only the diagonal blocks of the same
matrix -- the owned cells of each block, with the couplings to other blocks dropped from the
off-diagonal but kept in the diagonal -- and each block builds and applies its own
preconditioner on its worker, in parallel.

Each diagonal block is a principal submatrix of the symmetric positive definite ``A_σ``, so it
is symmetric positive definite, and so is the block-diagonal operator: L-BFGS keeps its
descent guarantee.  It is much weaker than the global one (each block is Dirichlet-like at
its boundary, which caps its gain on the smoothest modes): from the icosahedral start P-L-BFGS
needed 25-32 evaluations in 2-16 blocks against 11 globally at 163,842 cells, 38 against 13 at
2,621,442, and stalled at r_rms ~ 3.5e-4 at 10^7 cells.  ``DistributedSphere``'s ``"auto"`` therefore
keeps the global preconditioner up to :data:`~sphcvt.distributed.surface.GLOBAL_PRECONDITIONER_MAX`
cells; this one is for meshes whose Laplacian does not fit on the client.  (A piecewise-constant
two-level correction on top, aggregates of 64-4,096 cells, was tried: 27-36 evaluations against
32, not kept.)
"""

from __future__ import annotations

import time

import numpy as np

from .._validate import positive_float, positive_int, sphere_radius

__all__ = ["BlockPreconditioner"]


class BlockPreconditioner:
    """``g -> P A_b^{-1} P g`` block by block (same arguments as
    :class:`~sphcvt.optimize.preconditioners.LaplacianPreconditioner`, plus the session whose
    partition gives the blocks).

    Attributes
    ----------
    setup_seconds : float
        Wall time of the set-up (partitioning the edges on the client and the slowest block's
        build).
    solver : str
    blocks : int
    """

    def __init__(self, session, edges, kite_mass, n: int, *, areas_mean: float,
                 radius: float = 1.0, shift: float = 1.0, solver: str | None = None,
                 cycles: int = 1, surface=None, mass=None, boundary_mass=None) -> None:
        from ..optimize.preconditioners import default_solver

        t0 = time.perf_counter()
        sphere_radius(radius)
        shift = positive_float(shift, name="shift")
        areas_mean = positive_float(areas_mean, name="areas_mean")
        cycles = positive_int(cycles, name="cycles")
        self.solver = default_solver() if solver is None else solver
        self.session = session
        part = session.partition
        owner = session.owner
        edges = np.asarray(edges, dtype=np.int64)
        w = np.abs(np.asarray(kite_mass, dtype=float))
        i, j = edges[:, 0], edges[:, 1]
        diag = np.bincount(i, weights=w, minlength=n) + np.bincount(j, weights=w, minlength=n)
        if boundary_mass is not None:
            diag = diag + 2.0 * np.abs(np.asarray(boundary_mass, dtype=float))
        pos = np.empty(n, np.int64)  # position of each cell within its block
        for b in range(part.blocks):
            o = part.owned(b)
            pos[o] = np.arange(len(o))
        same = owner[i] == owner[j]
        blk = owner[i]
        mass = None if mass is None else np.asarray(mass, dtype=float)
        specs = []
        for b in range(part.blocks):
            o = part.owned(b)
            sel = same & (blk == b)
            eb = np.stack([pos[i[sel]], pos[j[sel]]], axis=1)
            wb = w[sel]
            inner = (np.bincount(eb[:, 0], weights=wb, minlength=len(o))
                     + np.bincount(eb[:, 1], weights=wb, minlength=len(o)))
            cross = np.maximum(diag[o] - inner, 0.0) / 2.0
            specs.append(((eb, wb), {"areas_mean": areas_mean, "shift": shift,
                                     "solver": self.solver, "cycles": cycles,
                                     "mass": None if mass is None else mass[o],
                                     "cross": cross}))
        self.blocks = part.blocks
        self.block_seconds = session.build_preconditioner(specs)
        self.setup_seconds = time.perf_counter() - t0

    def apply(self, points: np.ndarray, g: np.ndarray) -> np.ndarray:
        """The preconditioned tangent field at ``points``."""
        return self.session.apply_preconditioner(np.ascontiguousarray(points),
                                                 np.ascontiguousarray(g))
