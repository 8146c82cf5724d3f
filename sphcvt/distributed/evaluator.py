"""The distributed evaluator: the sphere's evaluator protocol over blocks on Dask workers.

:class:`DistributedEvaluator` is what :meth:`DistributedSphere.evaluator
<sphcvt.distributed.DistributedSphere.evaluator>` returns.  It honours the protocol every
optimizer uses -- ``evaluate(points, base=None) -> Evaluation``, ``checkpoint_arrays``,
``restore``, ``stats`` -- so L-BFGS, P-L-BFGS, PNLCG, Lloyd, Anderson and the multilevel cascade
drive it from the client unchanged.  The evaluation itself happens in the blocks of a
:class:`~sphcvt.distributed.session.Session`; this class assembles their owned rows into one
:class:`~sphcvt.tessellation.evaluation.Evaluation` (energy, tangent gradient, cell moments,
areas, lazily the edges and kite masses of the preconditioner).

Point sets the blocks cannot triangulate (all generators in one hemisphere, degenerate
triangles) are evaluated by the sphere's own serial evaluator, as the serial path does.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..density import check_not_all_zero
from ..tessellation.evaluation import CellMoments, Evaluation
from ..tolerances import tol
from .partition import Partition

__all__ = ["DistributedEvaluator"]

_keys = itertools.count()


class DistributedEvaluator:
    """Evaluate CVT energies of successive generator sets block by block (see the module notes).

    Parameters
    ----------
    surface : DistributedSphere
        The sphere (with its client and block options).
    density, degree, repair, max_flip_fraction, smooth :
        As for :class:`sphcvt.sphere.repair.Evaluator` (validated by it: it also serves the
        degenerate cases).
    """

    def __init__(self, surface, density=None, *, degree: int | None = None, repair: bool = True,
                 max_flip_fraction: float = 0.25, smooth: float | None = None) -> None:
        from ..sphere.repair import Evaluator

        self.surface = surface
        self._serial = Evaluator(density, surface=surface, degree=degree, repair=repair,
                                 max_flip_fraction=max_flip_fraction, smooth=smooth)
        self.density = self._serial.density
        self.degree = self._serial.degree
        self.smooth = self._serial.smooth
        self.repair = self._serial.repair
        self.max_flip_fraction = self._serial.max_flip_fraction
        self.radius = surface.radius
        self.key = f"ev{next(_keys)}"
        self._counts = {"distributed_evaluations": 0, "distributed_core": 0}
        self._session = None

    # ------------------------------------------------------------------ protocol
    @property
    def stats(self) -> dict:
        """Counts of this evaluator: the serial evaluator's (small generator sets), the
        distributed evaluations, and the last session's (``dask_*``: halo builds, retries,
        bytes sent and received, seconds on the client and waiting for blocks, ...)."""
        out = {**self._serial.stats, **self._counts}
        if self._session is not None:
            out.update({f"dask_{k}": v for k, v in self._session.info().items()})
        return out

    def evaluate(self, points: np.ndarray, *, base=None) -> Evaluation:
        """Energy, gradient and moments of ``points`` ((n, 3) on the sphere; not re-validated).

        Sets of fewer than the surface's ``min_cells`` generators are evaluated by the
        sphere's serial evaluator (the same numbers as :class:`~sphcvt.surfaces.Sphere`);
        larger ones block by block.  ``base`` is used by the serial path only: each block
        repairs its own last triangulation, and its results do not depend on where a repair
        starts.
        """
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if len(pts) < self.surface.min_cells:
            return self._serial.evaluate(pts, base=base)
        return self._evaluate(pts, self.surface.session_for(pts))

    __call__ = evaluate

    def _evaluate(self, pts: np.ndarray, session) -> Evaluation:
        self._counts["distributed_evaluations"] += 1
        self._session = session
        session.configure(self.key, self.density, self.degree, self.smooth)
        out = session.evaluate(self.key, pts, repair=self.repair,
                               max_flip_fraction=self.max_flip_fraction)
        if out is None:
            return self._fallback(pts, session)
        eval_id, results = out
        mass, M, E, areas, grad, energy, area, flips = session.assemble(results)
        full = 4.0 * np.pi * self.radius**2
        if abs(area - full) > tol.cover * full:  # pragma: no cover - impossible when exact
            raise RuntimeError(f"the blocks' cells cover {area / full:.12f} of the sphere")
        if not self.density.is_constant:
            check_not_all_zero(mass, self.density.name)
        noise = self._serial._noise(mass, energy)
        mom = CellMoments(mass=mass, first_moment=M, energy=E, points=pts, surface=self.surface)
        options = {"repair": self.repair, "max_flip_fraction": self.max_flip_fraction}

        def kites():
            got = None
            if not session.closed:
                got = session.kites(eval_id, pts, self.key, **options)
            if got is None:  # the session is gone or the points degenerate: serially
                ev = self._serial.evaluate(pts)
                return ev.edges, ev.kite_mass
            return got

        return Evaluation(pts, energy, grad, mom, areas, surface=self.surface, kites=kites,
                          noise=noise, flips=flips, density=self.density)

    def _fallback(self, pts: np.ndarray, session) -> Evaluation:
        self._counts["distributed_core"] += 1
        session.stats["serial_fallbacks"] += 1
        return self._serial.evaluate(pts)

    def checkpoint_arrays(self, evaluation) -> dict[str, np.ndarray]:
        """The partition and halo radii of the session that evaluated ``evaluation`` (the
        blocks' triangulations are not saved: a resumed block triangulates afresh, and the
        results do not depend on it); the serial evaluator's state for a small set."""
        if evaluation.triangulation is not None or len(evaluation.points) < self.surface.min_cells:
            return self._serial.checkpoint_arrays(evaluation)
        session = self.surface.session_for(evaluation.points, create=False)
        if session is None:
            return {}
        return {**session.partition.arrays(), "dask_halo_h": session.halo_radii()}

    def restore(self, points: np.ndarray, arrays: dict) -> Evaluation:
        """Re-evaluate ``points`` with the saved partition and halo radii (a checkpoint of a
        serial run is evaluated on a fresh partition)."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if len(pts) < self.surface.min_cells:
            return self._serial.restore(pts, arrays)
        if "dask_block_ptr" in arrays:
            part = Partition.from_arrays(arrays, len(pts))
            h = np.asarray(arrays["dask_halo_h"], dtype=np.float64)
            session = self.surface.session_for(pts, partition=part, h=h)
        else:
            session = self.surface.session_for(pts)
        return self._evaluate(pts, session)
