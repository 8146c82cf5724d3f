"""The frame shared by the line-search optimizers on the product of spheres (L-BFGS, PNLCG).

Validation of the common options, the fast evaluator, the spatial ordering, the recorder, the
checkpointer and the preconditioner cache; the start (or the resumed state); one strong-Wolfe
line search with its statistics; checkpoint writing and the result.  Each method keeps only
its own direction update and the state that goes with it.
"""

from __future__ import annotations

import numpy as np

from .._validate import positive_float, positive_int
from ..errors import InputError
from ..sphere.repair import Evaluator
from ._history import Recorder
from ._riemann import (Ordering, PreconditionerCache, check_checkpoint_args,
                       evaluate_from_arrays, signature, triangulation_arrays)
from ._setup import check_common, prepare
from .checkpoint import Checkpointer, recorder_state, restore_recorder
from .linesearch import strong_wolfe
from .result import CCVTResult

__all__ = ["LineSearchRun", "check_wolfe", "check_energy_tol"]


def check_wolfe(c1, c2) -> tuple[float, float]:
    """Validate the Wolfe constants: ``0 < c1 < c2 < 1``."""
    c1 = positive_float(c1, name="c1")
    c2 = positive_float(c2, name="c2")
    if not c1 < c2 < 1:
        raise InputError(f"the Wolfe constants need 0 < c1 < c2 < 1, got c1={c1}, c2={c2}")
    return c1, c2


def check_energy_tol(energy_tol) -> float:
    """Validate Hager & Zhang's ε: a float in [0, 1)."""
    energy_tol = float(energy_tol)
    if not np.isfinite(energy_tol) or not 0 <= energy_tol < 1:
        raise InputError(f"energy_tol must be in [0, 1), got {energy_tol}")
    return energy_tol


class LineSearchRun:
    """One run of a line-search optimizer: everything but the search direction.

    Parameters
    ----------
    name : str
        Method name (recorded in results and checkpoints).
    points, density, radius, stop, rng, degree, progress, callback, checkpoint,
    checkpoint_every, resume, c1, c2, max_linesearch, energy_tol, repair :
        The optimizer's arguments (see :func:`sphcvt.optimize.lbfgs.lbfgs`).
    options : dict
        The method's own options, part of the checkpoint signature.
    laplacian : dict, optional
        Options of the graph-Laplacian (or exact-Hessian) preconditioner (``every``,
        ``shift``, ``solver``, ``cycles``, ``kind``); None: no preconditioner.
    counters : tuple of str
        Method-specific line-search statistics, started at 0.

    Attributes
    ----------
    ev : FastEvaluation
        The current iterate's evaluation.
    iterations, evaluations : int
    converged : bool
        Whether the current iterate meets the tolerance.
    resumed : tuple (state, arrays) or None
        The checkpoint's state and arrays when resuming (for the method's own state).
    """

    def __init__(self, name: str, points, density, *, radius, stop, rng, degree, progress,
                 callback, checkpoint, checkpoint_every, resume, c1, c2, max_linesearch,
                 energy_tol, repair, options: dict, laplacian: dict | None = None,
                 counters: tuple[str, ...] = ()) -> None:
        self.stop, self.degree = check_common(stop, degree, progress, callback)
        every = check_checkpoint_args(checkpoint, checkpoint_every, resume)
        self.c1, self.c2 = check_wolfe(c1, c2)
        self.max_linesearch = positive_int(max_linesearch, name="max_linesearch")
        self.energy_tol = check_energy_tol(energy_tol)
        z, self.rho, _, self.radius = prepare(points, density, radius=radius, rng=rng)
        self.n = n = len(z)
        self.pre = None if laplacian is None else PreconditionerCache(**laplacian,
                                                                       density=self.rho)
        options = dict(options, c1=self.c1, c2=self.c2, max_linesearch=self.max_linesearch,
                       energy_tol=self.energy_tol)
        if self.pre is not None:
            options.update(update_every=self.pre.every, shift=self.pre.shift,
                           solver=self.pre.solver, cycles=self.pre.cycles)
            if self.pre.kind != "laplacian":
                options.update(preconditioner_kind=self.pre.kind)
        self.evaluator = Evaluator(self.rho, radius=self.radius, degree=self.degree,
                                   repair=repair)
        self.ck = Checkpointer(checkpoint, every, method=name,
                               signature=signature(n, self.rho, self.radius, self.degree,
                                                   options))
        self.order = Ordering.of(z)
        self.rec = Recorder(name, self.stop, progress=progress,
                            callback=self.order.callback(callback))
        self.ls = {"line_searches": 0, "trial_evaluations": 0, "approximate": 0,
                   "failures": 0, **{k: 0 for k in counters}}
        self.resumed = None
        if resume:
            state, arrays = self.ck.load()
            self.order = Ordering(arrays["perm"])
            self.rec.callback = self.order.callback(callback)
            z = np.array(arrays["points"], dtype=float)
            self.ev = evaluate_from_arrays(self.evaluator, z, arrays)
            self.iterations = int(state["iterations"])
            self.evaluations = int(state["evaluations"])
            self.ls.update(state["ls"])
            restore_recorder(self.rec, state["recorder"], arrays)
            if self.pre is not None:
                self.pre.restore(state["pre"], arrays, n)
            self.converged = bool(self.rec.residual) and self.rec.residual[-1] <= self.stop.tol
            self.resumed = (state, arrays)
        else:
            z = self.order.inside(z)
            self.ev = self.evaluator.evaluate(z)
            self.iterations, self.evaluations = 0, 1
            self.converged = self.rec.record(self.ev, iteration=0)

    def running(self) -> bool:
        """Whether to take another iteration (not converged, budget left, not stopped);
        refreshes the preconditioner when it is due."""
        if self.converged or self.rec.out_of_budget(iterations=self.iterations,
                                                    evaluations=self.evaluations):
            return False
        if self.pre is not None:
            self.pre.refresh(self.ev, self.iterations)
        return True

    def precondition(self, g: np.ndarray) -> np.ndarray:
        """The graph-Laplacian preconditioner applied to the tangent field ``g``."""
        return self.pre.apply(self.ev.points, g)

    def search(self, direction: np.ndarray, dphi0: float, *, alpha0: float = 1.0):
        """A strong-Wolfe line search from the current iterate; returns its result."""
        ev = self.ev
        res = strong_wolfe(lambda p: self.evaluator.evaluate(p, base=ev), ev.points, direction,
                           ev.energy, dphi0, radius=self.radius, alpha0=alpha0, c1=self.c1,
                           c2=self.c2, noise=max(ev.energy_noise,
                                                 self.energy_tol * abs(ev.energy)),
                           max_evals=min(self.max_linesearch,
                                         self.stop.max_evals - self.evaluations))
        self.evaluations += res.evaluations
        self.ls["line_searches"] += 1
        self.ls["trial_evaluations"] += res.evaluations
        if not res.ok:
            self.ls["failures"] += 1
        elif res.status == "approximate":
            self.ls["approximate"] += 1
        return res

    def budget_left(self) -> bool:
        """Whether evaluations are left (a failed search may then be retried)."""
        return self.evaluations < self.stop.max_evals

    def failure_message(self) -> str:
        """The message of a run that ends on a failed line search."""
        stop = self.stop
        message = ("stopped: no sufficient decrease along the search direction "
                   f"({stop.criterion} = {stop.value(self.ev):.3e}, tol {stop.tol:.1e})")
        if not self.rho.is_constant:
            message += ("; the quadrature energy and gradient disagree at this accuracy: "
                        "raise degree (or energy_tol)")
        return message

    def accept(self, evaluation) -> None:
        """Move to the accepted iterate ``evaluation`` and record it."""
        self.ev = evaluation
        self.iterations += 1
        self.converged = self.rec.record(evaluation, iteration=self.iterations)

    def save_if_due(self, state: dict, arrays: dict) -> None:
        """Write a checkpoint with the method's ``state`` and ``arrays`` when one is due."""
        if not self.ck.due(self.iterations):
            return
        rstate, rarrays = recorder_state(self.rec)
        full_state = {"iterations": self.iterations, "evaluations": self.evaluations,
                      "ls": self.ls, "recorder": rstate, **state}
        full_arrays = {"points": self.ev.points, "perm": self.order.perm, **rarrays,
                       **triangulation_arrays(self.ev), **arrays}
        if self.pre is not None:
            pstate, parrays = self.pre.state()
            full_state["pre"] = pstate
            full_arrays.update(parrays)
        self.ck.save(full_state, full_arrays)

    def result(self, message: str, info: dict, *, preconditioner_key: str) -> CCVTResult:
        """The run's :class:`CCVTResult` (in the caller's point order)."""
        converged = self.converged and not self.rec.stopped_by_callback
        info = {"density": self.rho.name, "degree": self.degree, **info,
                "line_search": dict(self.ls), "evaluator": dict(self.evaluator.stats),
                "checkpoints": self.ck.saves, "checkpoint_seconds": self.ck.seconds}
        if self.pre is not None:
            info[preconditioner_key] = self.pre.info()
        return self.order.finish(self.rec.result(self.ev, iterations=self.iterations,
                                                 evaluations=self.evaluations,
                                                 converged=converged, message=message,
                                                 info=info))
