"""Bookkeeping shared by every optimizer: histories, stopping test, progress, the result."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from .result import CCVTResult, StopRule, grad_sqrt_scaled

__all__ = ["Recorder"]


class Recorder:
    """Record an optimizer's progress and build its :class:`CCVTResult`.

    Parameters
    ----------
    method : str
        Optimizer name for the result.
    stop : StopRule
        Stopping rule (its criterion is recorded in ``residual_history``).
    progress : object with ``update(k)`` and ``set_postfix_str(s)``, optional
        A progress bar (e.g. tqdm); advanced by one per recorded iteration.
    callback : callable, optional
        ``callback(iteration, evaluation)`` after every recorded iteration; returning ``True``
        stops the optimizer (``message = "stopped by callback"``).
    """

    def __init__(self, method: str, stop: StopRule, *, progress=None,
                 callback: Callable | None = None) -> None:
        if not isinstance(stop, StopRule):
            raise TypeError(f"stop must be a StopRule, got {type(stop).__name__}")
        self.method = method
        self.stop = stop
        self.progress = progress
        self.callback = callback
        self.t0 = time.perf_counter()
        self.energy: list[float] = []
        self.residual: list[float] = []
        self.times: list[float] = []
        self.iterations: list[int] = []
        self.stopped_by_callback = False

    def record(self, evaluation, *, iteration: int) -> bool:
        """Append one iteration; return True when the tolerance is met (or the callback stops)."""
        value = self.stop.value(evaluation)
        self.energy.append(float(evaluation.energy))
        self.residual.append(value)
        self.times.append(time.perf_counter() - self.t0)
        self.iterations.append(int(iteration))
        if self.progress is not None:
            self.progress.update(1)
            self.progress.set_postfix_str(self.status())
        if self.callback is not None and self.callback(iteration, evaluation):
            self.stopped_by_callback = True
            return True
        return value <= self.stop.tol

    def revise(self, evaluation) -> bool:
        """Replace the last record's energy and criterion by those of ``evaluation`` (the same
        iterate evaluated more exactly; no callback, no progress step); return True when the
        tolerance is met."""
        value = self.stop.value(evaluation)
        self.energy[-1] = float(evaluation.energy)
        self.residual[-1] = value
        return value <= self.stop.tol

    def rate(self, window: int = 10) -> float | None:
        """The observed convergence rate: the geometric mean factor by which the criterion
        shrank per iteration over the last ``window`` records (None before two records)."""
        if len(self.residual) < 2:
            return None
        k = min(window, len(self.residual) - 1)
        a, b = self.residual[-1 - k], self.residual[-1]
        steps = self.iterations[-1] - self.iterations[-1 - k]
        if not (a > 0 and b > 0 and steps > 0):
            return None
        return float((b / a) ** (1.0 / steps))

    def status(self) -> str:
        """One line for a progress bar: the criterion, its rate per iteration and, from that
        rate, the iterations still needed (no estimate while it is not shrinking)."""
        value = self.residual[-1]
        text = f"{self.stop.criterion}={value:.2e} (tol {self.stop.tol:.0e})"
        rate = self.rate()
        if rate is not None:
            text += f" x{rate:.3f}/it"
            if value > self.stop.tol > 0 and 0 < rate < 1 - 1e-9:
                left = np.log(self.stop.tol / value) / np.log(rate)
                text += f" ~{int(np.ceil(left))} it left"
        return text

    def out_of_budget(self, *, iterations: int, evaluations: int) -> bool:
        """True when the evaluation or iteration cap is reached."""
        if evaluations >= self.stop.max_evals:
            return True
        return self.stop.max_iter is not None and iterations >= self.stop.max_iter

    def result(self, evaluation, *, iterations: int, evaluations: int, converged: bool,
               message: str = "", info: dict | None = None) -> CCVTResult:
        """The :class:`CCVTResult` for the final ``evaluation``."""
        if self.stopped_by_callback:
            message = "stopped by callback"
        elif not message:
            message = ("converged: " if converged else "not converged: ") + (
                f"{self.stop.criterion} = {self.stop.value(evaluation):.3e} "
                f"(tol {self.stop.tol:.1e})")
        return CCVTResult(
            points=np.array(evaluation.points),
            method=self.method,
            energy=float(evaluation.energy),
            energy_history=np.asarray(self.energy, dtype=float),
            iterations=int(iterations),
            evaluations=int(evaluations),
            r_max=evaluation.r_max,
            r_rms=evaluation.r_rms,
            grad_scaled=evaluation.grad_scaled,
            seconds=time.perf_counter() - self.t0,
            converged=bool(converged),
            message=message,
            residual_history=np.asarray(self.residual, dtype=float),
            time_history=np.asarray(self.times, dtype=float),
            iteration_history=np.asarray(self.iterations, dtype=np.int64),
            info=dict(info or {}),
            grad_sqrt_scaled=grad_sqrt_scaled(evaluation),
        )
