"""The iteration loop shared by the sampling optimizers (MacQueen, probabilistic Lloyd).

These methods never need a Voronoi diagram to move the generators; the loop evaluates the
current generators *exactly* (diagram + moments, one "evaluation") every ``eval_every``
iterations and at the end, so that the energy, the residuals of the stopping rule and the final
report are exact, not sampled.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .._validate import positive_float, positive_int
from ..sphere.energy import evaluate
from ._history import Recorder
from .result import CCVTResult, StopRule

__all__ = ["sampled_loop", "check_loop_options"]


def check_loop_options(eval_every, move_tol) -> tuple[int, float | None]:
    """Validate ``eval_every`` (int >= 1) and ``move_tol`` (None or float > 0)."""
    eval_every = positive_int(eval_every, name="eval_every")
    if move_tol is not None:
        move_tol = positive_float(move_tol, name="move_tol")
    return eval_every, move_tol


def sampled_loop(method: str, step: Callable[[np.ndarray], np.ndarray], z: np.ndarray, rho, *,
                 radius: float, stop: StopRule, degree: int | None, progress, callback,
                 eval_every: int, move_tol: float | None, info: Callable[[], dict]
                 ) -> CCVTResult:
    """Iterate ``z <- step(z)`` with exact evaluations, stopping rule and caps.

    Parameters
    ----------
    method : str
        Name for the result.
    step : callable
        One iteration: ``(n, 3)`` generators -> new ``(n, 3)`` generators.
    z : (n, 3) ndarray of float
        Starting generators.
    rho : Density
        The density (for the exact evaluations).
    radius, stop, degree, progress, callback
        As for every optimizer.
    eval_every : int
        Evaluate exactly (and test ``stop``) every this many iterations.
    move_tol : float or None
        Also stop when the RMS displacement of the generators in one iteration, divided by the
        mean spacing ``sqrt(4 pi R^2 / n)``, falls below this (the paper's criterion for a
        sampled method: iterating further only moves the points within sampling error).
    info : callable
        Returns the method's ``info`` dict at the end.

    Returns
    -------
    CCVTResult
    """
    rec = Recorder(method, stop, progress=progress, callback=callback)
    n = len(z)
    spacing = np.sqrt(4.0 * np.pi / n) * radius
    ev = evaluate(z, rho, radius=radius, degree=degree)
    evaluations, iterations = 1, 0
    converged = rec.record(ev, iteration=0)
    moves: list[float] = []
    message = ""
    while not converged and not rec.out_of_budget(iterations=iterations,
                                                  evaluations=evaluations):
        new = step(z)
        d = new - z
        move = float(np.sqrt(np.einsum("ij,ij->", d, d) / n)) / spacing
        moves.append(move)
        z = new
        iterations += 1
        settled = move_tol is not None and move < move_tol
        capped = stop.max_iter is not None and iterations >= stop.max_iter
        if iterations % eval_every == 0 or settled or capped:
            ev = evaluate(z, rho, radius=radius, degree=degree)
            evaluations += 1
            converged = rec.record(ev, iteration=iterations)
            if settled and not converged and not rec.stopped_by_callback:
                converged = True
                message = (f"converged: RMS move {move:.3e} of the mean spacing "
                           f"(move_tol {move_tol:.1e}); {stop.criterion} = "
                           f"{stop.value(ev):.3e}")
    if rec.iterations[-1] != iterations:  # pragma: no cover - the loop always ends evaluated
        ev = evaluate(z, rho, radius=radius, degree=degree)
        evaluations += 1
        rec.record(ev, iteration=iterations)
    converged = converged and not rec.stopped_by_callback
    extra = dict(info())
    extra["move_history"] = np.asarray(moves)
    extra["density"] = rho.name
    return rec.result(ev, iterations=iterations, evaluations=evaluations, converged=converged,
                      message=message, info=extra)
