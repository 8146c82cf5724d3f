"""The iteration loop shared by the sampling optimizers (MacQueen, probabilistic Lloyd).

These methods never need a Voronoi diagram to move the generators; the loop evaluates the
current generators *exactly* (diagram + moments, one "evaluation", with the surface's evaluator)
every ``eval_every`` iterations and at the end, so that the energy, the residuals of the
stopping rule and the final report are exact, not sampled.  Checkpoints (at evaluated
iterations) hold the method's counters, the sampler's state and the random generator's state,
so a resumed run draws the same samples as an uninterrupted one.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .._validate import positive_float, positive_int
from ._run import Run
from .result import CCVTResult

__all__ = ["sampled_loop", "check_loop_options", "check_sampling"]


def check_sampling(sampling, surface, radius) -> str:
    """``sampling`` if the surface's sampler has it (before any work), else an InputError
    naming ``sampling`` (it said "method")."""
    from ..sampling import check_sampling_method
    from ..surfaces import resolve_surface

    return check_sampling_method(resolve_surface(surface, radius), sampling, name="sampling")


def check_loop_options(eval_every, move_tol) -> tuple[int, float | None]:
    """Validate ``eval_every`` (int >= 1) and ``move_tol`` (None or float > 0)."""
    eval_every = positive_int(eval_every, name="eval_every")
    if move_tol is not None:
        move_tol = positive_float(move_tol, name="move_tol")
    return eval_every, move_tol


def sampled_loop(run: Run, step: Callable[[np.ndarray], np.ndarray], *, eval_every: int,
                 move_tol: float | None, info: Callable[[], dict],
                 state: Callable[[], tuple[dict, dict]]) -> CCVTResult:
    """Iterate ``z <- step(z)`` with exact evaluations, stopping rule, caps and checkpoints.

    Parameters
    ----------
    run : Run
        The run (start evaluated, or resumed).
    step : callable
        One iteration: ``(n, dim)`` generators -> new ``(n, dim)`` generators.
    eval_every : int
        Evaluate exactly (and test ``stop``) every this many iterations.
    move_tol : float or None
        Also stop when the RMS displacement of the generators in one iteration, divided by the
        mean spacing ``sqrt(area / n)``, falls below this (the paper's criterion for a
        sampled method: iterating further only moves the points within sampling error).
    info : callable
        Returns the method's ``info`` dict at the end.
    state : callable
        Returns the method's ``(state, arrays)`` to checkpoint.

    Returns
    -------
    CCVTResult
    """
    stop = run.stop
    n = run.n
    spacing = run.surface.spacing(n)
    moves: list[float] = []
    if run.resumed is not None:
        moves = [float(m) for m in run.resumed[1].get("moves", ())]
    z = run.ev.points
    message = ""
    with run.guard():
        while run.running():
            new = step(z)
            d = new - z
            move = float(np.sqrt(np.einsum("ij,ij->", d, d) / n)) / spacing
            moves.append(move)
            z = new
            run.iterations += 1
            it = run.iterations
            settled = move_tol is not None and move < move_tol
            capped = stop.max_iter is not None and it >= stop.max_iter
            if it % eval_every == 0 or settled or capped:
                ev = run.evaluate(z)
                run.accept(ev, iterations=0)
                if settled and not run.converged and not run.rec.stopped_by_callback:
                    run.converged = True
                    message = (f"converged: RMS move {move:.3e} of the mean spacing "
                               f"(move_tol {move_tol:.1e}); {stop.criterion} = "
                               f"{stop.value(ev):.3e}")
                mstate, marrays = state()
                run.commit(mstate, {**marrays, "moves": np.asarray(moves)})
    if run.rec.iterations[-1] != run.iterations:  # pragma: no cover - always ends evaluated
        run.accept(run.evaluate(z), iterations=0)
    extra = dict(info())
    extra["move_history"] = np.asarray(moves)
    return run.result(message, extra)
