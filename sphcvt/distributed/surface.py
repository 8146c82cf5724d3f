""":class:`DistributedSphere`: the sphere whose evaluations run block by block on Dask.

The surface is the argument of every optimizer, so distributing the work is a choice of
surface::

    from distributed import Client
    from sphcvt.distributed import DistributedSphere
    from sphcvt.optimize import run

    with Client("tcp://scheduler:8786") as client:
        res = run("multilevel", 10_000_000, None, surface=DistributedSphere(1.0, client=client))

Everything else -- the optimizers, the multilevel cascade, checkpoints, progress bars,
``generate_grid`` -- is the sphere's.  Generator sets of fewer than ``min_cells`` generators
(small meshes, the coarse levels of a cascade) are evaluated in the client's process by the
sphere's own serial evaluator: distributing them would cost more than it saves, and their
numbers are then exactly those of :class:`~sphcvt.surfaces.Sphere`.
"""

from __future__ import annotations

import math
from collections import OrderedDict

from .._validate import positive_float, positive_int
from ..errors import InputError
from ..surfaces.sphere import Sphere

__all__ = ["DistributedSphere", "PRECONDITIONERS", "GLOBAL_PRECONDITIONER_MAX"]

#: largest mesh whose graph-Laplacian preconditioner ``"auto"`` builds on the client for the
#: whole mesh (blockwise beyond).  Block Jacobi is much weaker: P-L-BFGS from the icosahedral
#: start needed 13 evaluations with the global preconditioner and 38 blockwise at 2,621,442
#: cells on 2 workers (the global one gives the serial run's count and residual), 25-32 against
#: 11 at 163,842 cells in 2-16 blocks, and stalled at r_rms ~ 3.5e-4 at 10^7 cells; the client
#: already holds every n-vector, and its peak was 4.2 GB at 2.6M cells with the global one.
GLOBAL_PRECONDITIONER_MAX = 20_000_000

#: where P-L-BFGS applies the graph-Laplacian preconditioner
PRECONDITIONERS = ("auto", "global", "blockwise")


class DistributedSphere(Sphere):
    """The sphere of ``radius``, evaluated block by block on a Dask cluster.

    Parameters
    ----------
    radius : float
        Sphere radius R.
    client : distributed.Client, optional
        The cluster (None: the blocks run in this process, one after another -- the same
        numbers, useful for tests and small machines).
    blocks : int, optional
        Number of blocks B.  Default: at least one per worker and one per ``block_cells``
        generators, rounded up to a multiple of the workers.  For a given B the results are
        bitwise the same on any number of workers.
    min_cells : int
        Generator sets smaller than this are evaluated in this process by the sphere's serial
        evaluator (0: always block by block).
    block_cells : int
        Target generators per block for the default B.
    preconditioner : {"auto", "global", "blockwise"}
        Where P-L-BFGS applies the graph-Laplacian preconditioner: on the client for the whole
        mesh (``"global"``), per block on the workers (``"blockwise"``, block Jacobi:
        :class:`~sphcvt.distributed.preconditioner.BlockPreconditioner`), or globally up to
        ``global_preconditioner_max`` cells and blockwise beyond (``"auto"``; default
        :data:`GLOBAL_PRECONDITIONER_MAX`, 2e7: block Jacobi costs about 3x the evaluations).
    global_preconditioner_max : int
        See ``preconditioner``.
    initial_halo : float
        Halo radius of a new partition's first evaluation, in mean generator spacings
        ``sqrt(4 π R^2 / n)``; later halos come from the cells' Voronoi radii.  Too thin a
        halo is detected and grown (never a wrong cell), so this sets cost only.

    Notes
    -----
    A DistributedSphere pickles as the plain :class:`~sphcvt.surfaces.Sphere` of its radius
    (results can travel; the client and the blocks stay behind).  Its checkpoint signature is
    the sphere's: a serial run's checkpoint resumes on Dask and the other way round (to
    rounding; a distributed run resumed on Dask continues bitwise).
    """

    def __init__(self, radius: float = 1.0, *, client=None, blocks: int | None = None,
                 min_cells: int = 100_000, block_cells: int = 1_000_000,
                 preconditioner: str = "auto",
                 global_preconditioner_max: int = GLOBAL_PRECONDITIONER_MAX,
                 initial_halo: float = 5.0) -> None:
        super().__init__(radius)
        if client is not None and not (hasattr(client, "submit")
                                       and hasattr(client, "scheduler_info")):
            raise TypeError(f"client must be a distributed.Client, got {type(client).__name__}")
        self.client = client
        self.blocks = None if blocks is None else positive_int(blocks, name="blocks")
        self.min_cells = positive_int(min_cells, name="min_cells", minimum=0)
        self.block_cells = positive_int(block_cells, name="block_cells")
        if preconditioner not in PRECONDITIONERS:
            raise InputError(f"preconditioner must be one of {PRECONDITIONERS}, "
                             f"got {preconditioner!r}")
        self.preconditioner = preconditioner
        self.global_preconditioner_max = positive_int(global_preconditioner_max,
                                                      name="global_preconditioner_max",
                                                      minimum=0)
        self.initial_halo = positive_float(initial_halo, name="initial_halo")
        self._sessions: OrderedDict = OrderedDict()
        self.name = "sphere" if self.radius == 1.0 else f"sphere({self.radius:g})"

    # ------------------------------------------------------------------ evaluation
    def evaluator(self, density=None, *, degree: int | None = None, repair: bool = True,
                  max_flip_fraction: float = 0.25, smooth: float | None = None):
        """A :class:`~sphcvt.distributed.evaluator.DistributedEvaluator`."""
        from .evaluator import DistributedEvaluator

        return DistributedEvaluator(self, density, degree=degree, repair=repair,
                                    max_flip_fraction=max_flip_fraction, smooth=smooth)

    def workers(self) -> int:
        """Number of Dask workers alive (1 without a client)."""
        if self.client is None:
            return 1
        return max(1, len(self.client.scheduler_info(n_workers=-1)["workers"]))

    def blocks_for(self, n: int) -> int:
        """The number of blocks used for ``n`` generators."""
        if n < self.min_cells:
            return 1
        if self.blocks is not None:
            return max(1, min(self.blocks, n // 4))
        w = self.workers()
        b = max(w, math.ceil(n / self.block_cells))
        return min(w * math.ceil(b / w), max(1, n // 4))

    def session_for(self, points, *, partition=None, h=None, create: bool = True):
        """The :class:`~sphcvt.distributed.session.Session` for this many generators (made on
        first use; ``partition``/``h``: a resumed checkpoint's, which replaces any)."""
        from .session import Session

        n = len(points)
        s = self._sessions.get(n)
        if partition is None and s is not None and not s.closed:
            self._sessions.move_to_end(n)
            return s
        if not create:
            return None
        if s is not None:
            s.close()
        blocks = partition.blocks if partition is not None else self.blocks_for(n)
        client = self.client if n >= self.min_cells else None
        s = Session(self.radius, points, blocks, client, partition=partition, h=h,
                    initial_halo=self.initial_halo)
        self._sessions[n] = s
        while len(self._sessions) > 2:  # a cascade moves on: free the coarse level's blocks
            _, old = self._sessions.popitem(last=False)
            old.close()
        return s

    def preconditioner_for(self, n: int) -> str:
        """``"global"`` or ``"blockwise"``: where P-L-BFGS's preconditioner of ``n`` generators
        is applied (``preconditioner``; ``"auto"``: global up to
        ``global_preconditioner_max``)."""
        if self.preconditioner == "auto":
            return "global" if n <= self.global_preconditioner_max else "blockwise"
        return self.preconditioner

    def laplacian_preconditioner(self, edges, kite_mass, n: int, **kwargs):
        """The graph-Laplacian preconditioner P-L-BFGS uses on this surface (see
        ``preconditioner``): global, or a
        :class:`~sphcvt.distributed.preconditioner.BlockPreconditioner` over the blocks of the
        session for ``n`` generators."""
        from ..optimize.preconditioners import LaplacianPreconditioner

        s = self._sessions.get(n)
        if (self.preconditioner_for(n) == "global" or s is None or s.closed
                or s.partition.blocks == 1):
            return LaplacianPreconditioner(edges, kite_mass, n, **kwargs)
        from .preconditioner import BlockPreconditioner

        return BlockPreconditioner(s, edges, kite_mass, n, **kwargs)

    # ------------------------------------------------------------------ bookkeeping
    def info(self) -> dict:
        """The latest session's counts (halo sizes, retries, bytes, seconds, workers)."""
        if not self._sessions:
            return {}
        return next(reversed(self._sessions.values())).info()

    def memory(self) -> dict:
        """The latest session's per-block sizes and per-worker resident memory."""
        if not self._sessions:
            return {}
        return next(reversed(self._sessions.values())).memory()

    def close(self) -> None:
        """Release every block (their workers' memory)."""
        for s in self._sessions.values():
            s.close()
        self._sessions.clear()

    def __reduce__(self):
        return (Sphere, (self.radius,))

    def __repr__(self) -> str:
        where = "local" if self.client is None else "dask"
        return f"DistributedSphere(radius={self.radius}, {where})"
