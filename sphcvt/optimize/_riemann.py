"""Plumbing shared by the Riemannian optimizers (lbfgs, plbfgs, pnlcg, anderson, multilevel).

The fast evaluator, the preconditioner's life cycle (rebuilt every T iterations, saved in
checkpoints), the problem signature for checkpoints and the triangulation round trip.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._validate import positive_float, positive_int
from ..errors import InputError
from ..sphere.repair import Evaluator, Triangulation, spatial_order
from .preconditioners import (SOLVERS, HessianPreconditioner, LaplacianPreconditioner,
                              default_solver, kite_data)

__all__ = ["PreconditionerCache", "signature", "triangulation_arrays", "evaluate_from_arrays",
           "check_checkpoint_args", "Ordering", "UserView"]


class Ordering:
    """The optimizers' internal, spatially coherent order of the generators, and back.

    Internal index i is the user's index ``perm[i]``; results, callbacks and the final points
    are given back in the user's order.
    """

    def __init__(self, perm: np.ndarray) -> None:
        self.perm = np.asarray(perm, dtype=np.int64)
        self.inv = np.empty_like(self.perm)
        self.inv[self.perm] = np.arange(len(self.perm))

    @classmethod
    def of(cls, points: np.ndarray) -> "Ordering":
        return cls(spatial_order(points))

    def inside(self, x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(x[self.perm])

    def outside(self, x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(x[self.inv])

    def callback(self, callback):
        """Wrap a user callback so that it sees evaluations in the user's order."""
        if callback is None:
            return None

        def wrapped(iteration, evaluation):
            return callback(iteration, UserView(evaluation, self))

        return wrapped

    def finish(self, result):
        """Put a result's points back into the user's order."""
        result.points = self.outside(result.points)
        return result


class UserView:
    """An evaluation seen in the user's order of the generators (for callbacks)."""

    def __init__(self, evaluation, order: Ordering) -> None:
        self._ev = evaluation
        self._order = order
        self._diagram = None

    energy = property(lambda self: self._ev.energy)
    r_rms = property(lambda self: self._ev.r_rms)
    r_max = property(lambda self: self._ev.r_max)
    grad_scaled = property(lambda self: self._ev.grad_scaled)
    points = property(lambda self: self._order.outside(self._ev.points))
    gradient = property(lambda self: self._order.outside(self._ev.gradient))
    residuals = property(lambda self: self._order.outside(self._ev.residuals))
    areas = property(lambda self: self._order.outside(self._ev.areas))

    @property
    def moments(self):
        from ..sphere.moments import CellMoments

        m = self._ev.moments
        o = self._order.outside
        return CellMoments(mass=o(m.mass), first_moment=o(m.first_moment),
                           energy=o(m.energy), points=o(m.points), radius=m.radius)

    @property
    def diagram(self):
        if self._diagram is None:
            from ..sphere.voronoi import SphereVoronoi

            self._diagram = SphereVoronoi(self.points, radius=self._ev.moments.radius,
                                          check_duplicates=False)
        return self._diagram


def check_checkpoint_args(checkpoint, checkpoint_every, resume) -> int:
    """Validate the checkpoint options; returns ``checkpoint_every`` as an int."""
    every = positive_int(checkpoint_every, name="checkpoint_every")
    if not isinstance(resume, bool):
        raise TypeError(f"resume must be a bool, got {type(resume).__name__}")
    if resume and checkpoint is None:
        raise InputError("resume=True needs checkpoint=<file>")
    return every


def signature(n: int, rho, radius: float, degree, options: dict) -> dict:
    """The problem description stored in (and checked against) a checkpoint."""
    return {"n": int(n), "radius": float(radius), "density": rho.name,
            "degree": None if degree is None else int(degree),
            "options": {k: options[k] for k in sorted(options)}}


def triangulation_arrays(evaluation, prefix: str = "") -> dict[str, np.ndarray]:
    """The triangulation of an evaluation as arrays for a checkpoint (empty if it has none)."""
    tr = getattr(evaluation, "triangulation", None)
    if tr is None:
        return {}
    return {prefix + "tri": tr.triangles, prefix + "nbr": tr.neighbors}


def evaluate_from_arrays(evaluator: Evaluator, points: np.ndarray, arrays: dict,
                         prefix: str = ""):
    """Re-evaluate ``points`` starting from a saved triangulation (exactly as before)."""
    if prefix + "tri" in arrays:
        base = Triangulation(np.array(arrays[prefix + "tri"], dtype=np.int64),
                             np.array(arrays[prefix + "nbr"], dtype=np.int64))
        return evaluator.evaluate(points, base=base)
    return evaluator.evaluate(points)


#: preconditioners the cache can build
KINDS = ("laplacian", "hessian")


class PreconditionerCache:
    """The graph-Laplacian (or exact-Hessian) preconditioner, rebuilt every ``every`` iterations.

    Parameters
    ----------
    every : int
        Rebuild period T (iterations).
    shift, solver, cycles :
        See :class:`~sphcvt.optimize.preconditioners.LaplacianPreconditioner`.
    kind : {"laplacian", "hessian"}
        The graph Laplacian of Hateley et al. or the exact Hessian with a modified Cholesky
        factorisation (:class:`~sphcvt.optimize.preconditioners.HessianPreconditioner`;
        ``solver`` and ``cycles`` do not apply: it is factored exactly).
    density : Density, optional
        ρ, needed by ``kind="hessian"``.
    """

    def __init__(self, *, every: int = 20, shift: float = 1.0, solver: str | None = None,
                 cycles: int = 1, kind: str = "laplacian", density=None) -> None:
        if kind not in KINDS:
            raise InputError(f"preconditioner must be one of {KINDS}, got {kind!r}")
        self.kind = kind
        self.density = density
        self.every = positive_int(every, name="update_every")
        self.shift = positive_float(shift, name="shift")
        self.solver = default_solver() if solver is None else solver
        if self.solver not in SOLVERS:
            raise InputError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        self.cycles = positive_int(cycles, name="cycles")
        self.built_at = None
        self.builds = 0
        self.setup_seconds = 0.0
        self.apply_seconds = 0.0
        self._pre = None
        self._data = None  # (edges, kite, areas_mean, radius) of the current build

    def _build(self, edges, kite, n, areas_mean, radius) -> None:
        self._pre = LaplacianPreconditioner(edges, kite, n, areas_mean=areas_mean,
                                            radius=radius, shift=self.shift,
                                            solver=self.solver, cycles=self.cycles)
        self._data = (np.asarray(edges), np.asarray(kite), float(areas_mean), float(radius))
        self.builds += 1
        self.setup_seconds += self._pre.setup_seconds

    def _build_hessian(self, H, points, mass, areas_mean, radius) -> None:
        self._pre = HessianPreconditioner(H, points, mass, areas_mean=areas_mean,
                                          radius=radius, shift=self.shift)
        self._data = (sp.csr_matrix(H), np.array(points), np.array(mass), float(areas_mean),
                      float(radius))
        self.builds += 1
        self.setup_seconds += self._pre.setup_seconds
        self.tau = self._pre.tau

    def refresh(self, evaluation, iteration: int, *, force: bool = False) -> None:
        """Rebuild from ``evaluation`` when ``every`` iterations have passed (or ``force``)."""
        if not (force or self._pre is None or iteration - self.built_at >= self.every):
            return
        areas_mean = float(np.mean(evaluation.areas))
        radius = evaluation.moments.radius
        if self.kind == "hessian":
            from ..sphere.hessian import energy_hessian

            self._build_hessian(energy_hessian(evaluation, self.density), evaluation.points,
                                evaluation.moments.mass, areas_mean, radius)
        else:
            edges, kite = kite_data(evaluation)
            self._build(edges, kite, len(evaluation.points), areas_mean, radius)
        self.built_at = int(iteration)

    def apply(self, points: np.ndarray, g: np.ndarray) -> np.ndarray:
        """``P A_σ^{-1} P g``."""
        import time

        t0 = time.perf_counter()
        out = self._pre.apply(points, g)
        self.apply_seconds += time.perf_counter() - t0
        return out

    def state(self) -> tuple[dict, dict]:
        """Checkpoint data: the build iteration and the Laplacian's edge data."""
        if self._pre is None:
            return {"built_at": None}, {}
        if self.kind == "hessian":
            H, z, m, am, radius = self._data
            return ({"built_at": self.built_at, "areas_mean": am, "radius": radius},
                    {"pre_h_data": H.data, "pre_h_indices": H.indices,
                     "pre_h_indptr": H.indptr, "pre_points": z, "pre_mass": m})
        edges, kite, am, radius = self._data
        return ({"built_at": self.built_at, "areas_mean": am, "radius": radius},
                {"pre_edges": edges, "pre_kite": kite})

    def restore(self, state: dict, arrays: dict, n: int) -> None:
        """Rebuild exactly the preconditioner that was in use when the checkpoint was written."""
        if state.get("built_at") is None:
            return
        if self.kind == "hessian":
            H = sp.csr_matrix((arrays["pre_h_data"], arrays["pre_h_indices"],
                               arrays["pre_h_indptr"]), shape=(3 * n, 3 * n))
            self._build_hessian(H, arrays["pre_points"], arrays["pre_mass"],
                                state["areas_mean"], state["radius"])
            self.built_at = int(state["built_at"])
            return
        self._build(arrays["pre_edges"], arrays["pre_kite"], n, state["areas_mean"],
                    state["radius"])
        self.built_at = int(state["built_at"])

    def info(self) -> dict:
        if self.kind == "hessian":
            return {"kind": "hessian", "shift": self.shift, "update_every": self.every,
                    "builds": self.builds, "tau": getattr(self, "tau", None),
                    "setup_seconds": self.setup_seconds, "apply_seconds": self.apply_seconds}
        return {"solver": self.solver, "shift": self.shift, "update_every": self.every,
                "cycles": self.cycles, "builds": self.builds,
                "setup_seconds": self.setup_seconds, "apply_seconds": self.apply_seconds}
