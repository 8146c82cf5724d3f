"""The frame of the line-search optimizers (L-BFGS, P-L-BFGS, PNLCG): :class:`Run` plus a
strong-Wolfe line search along the surface's retraction, its statistics, and the
preconditioner's life cycle (rebuilt every T iterations, saved in checkpoints).  Each method
keeps only its own direction update and the state that goes with it.
"""

from __future__ import annotations

import numpy as np

from .._validate import positive_float, positive_int
from ..errors import InputError
from ._run import Run
from .linesearch import strong_wolfe
from .preconditioners import PreconditionerCache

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


class LineSearchRun(Run):
    """One run of a line-search optimizer: everything but the search direction.

    Parameters
    ----------
    name, points, density :
        As for :class:`Run`.
    c1, c2, max_linesearch, energy_tol :
        Line-search options (see :func:`sphcvt.optimize.lbfgs.lbfgs`).
    options : dict
        The method's own options, part of the checkpoint signature.
    laplacian : dict, optional
        Options of the graph-Laplacian (or exact-Hessian) preconditioner (``every``,
        ``shift``, ``solver``, ``cycles``, ``kind``); None: no preconditioner.
    counters : tuple of str
        Method-specific line-search statistics, started at 0.
    **common :
        The remaining :class:`Run` arguments (surface, radius, stop, rng, degree, progress,
        callback, checkpoint, checkpoint_every, checkpoint_seconds, resume,
        evaluator_options).
    """

    def __init__(self, name: str, points, density, *, c1, c2, max_linesearch, energy_tol,
                 options: dict, laplacian: dict | None = None,
                 counters: tuple[str, ...] = (), **common) -> None:
        self.c1, self.c2 = check_wolfe(c1, c2)
        self.max_linesearch = positive_int(max_linesearch, name="max_linesearch")
        self.energy_tol = check_energy_tol(energy_tol)
        options = dict(options, c1=self.c1, c2=self.c2, max_linesearch=self.max_linesearch,
                       energy_tol=self.energy_tol)
        pre = None
        if laplacian is not None:
            pre = PreconditionerCache(**laplacian, density=None,
                                      surface=_surface_of(common))
            options.update(update_every=pre.every, shift=pre.shift, solver=pre.solver,
                           cycles=pre.cycles)
            if pre.kind != "laplacian":
                options.update(preconditioner_kind=pre.kind)
        self.ls = {"line_searches": 0, "trial_evaluations": 0, "approximate": 0,
                   "failures": 0, "degree_raised": 0, **{k: 0 for k in counters}}
        self.pre = pre
        super().__init__(name, points, density, options=options, **common)
        if pre is not None:
            pre.density = self.rho
            pre.surface = self.surface
        if self.resumed is not None:
            state, arrays = self.resumed
            self.ls.update(state["ls"])
            if self.pre is not None:
                self.pre.restore(state["pre"], arrays, self.n)

    def running(self) -> bool:
        """As :meth:`Run.running`; also refreshes the preconditioner when it is due."""
        if not super().running():
            return False
        if self.pre is not None:
            self.pre.refresh(self.ev, self.iterations)
        return True

    def precondition(self, g: np.ndarray) -> np.ndarray:
        """The preconditioner applied to the tangent field ``g``."""
        return self.pre.apply(self.ev.points, g)

    def search(self, direction: np.ndarray, dphi0: float, *, alpha0: float = 1.0):
        """A strong-Wolfe line search from the current iterate; returns its result."""
        ev = self.ev
        res = strong_wolfe(lambda p: self.evaluator.evaluate(p, base=ev), ev.points, direction,
                           ev.energy, dphi0, retract=self.surface.retract, alpha0=alpha0,
                           c1=self.c1, c2=self.c2,
                           noise=max(ev.energy_noise, self.energy_tol * abs(ev.energy)),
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

    def recover(self) -> bool:
        """After a failed line search with no quasi-Newton memory to drop: raise an
        automatically chosen quadrature degree (the energy and gradient may disagree at this
        accuracy) and go on; False when nothing is left to try."""
        if self.rho.is_constant or not self.budget_left() or not self.raise_degree():
            return False
        self.ls["degree_raised"] += 1
        if self.pre is not None:
            self.pre.refresh(self.ev, self.iterations, force=True)
        return True

    def failure_message(self) -> str:
        """The message of a run that ends on a failed line search."""
        stop = self.stop
        message = ("stopped: no sufficient decrease along the search direction "
                   f"({stop.criterion} = {stop.value(self.ev):.3e}, tol {stop.tol:.1e})")
        if not self.rho.is_constant:
            message += (f"; the quadrature energy and gradient disagree at this accuracy "
                        f"(degree {self.degree}): raise degree (or energy_tol)")
        return message

    def _extra_state(self) -> tuple[dict, dict]:
        state, arrays = {"ls": self.ls}, {}
        if self.pre is not None:
            pstate, parrays = self.pre.state()
            state["pre"] = pstate
            arrays.update(parrays)
        return state, arrays

    def result(self, message: str, info: dict, *, preconditioner_key: str = "preconditioner"):
        """The run's :class:`CCVTResult` (in the caller's point order)."""
        info = {**info, "line_search": dict(self.ls)}
        if self.pre is not None:
            info[preconditioner_key] = self.pre.info()
        return super().result(message, info)


def _surface_of(common: dict):
    from ..surfaces import resolve_surface

    return resolve_surface(common.get("surface"), common.get("radius", 1.0))
