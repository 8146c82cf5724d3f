"""Preconditioned nonlinear conjugate gradients (Polak-Ribière+) on the product of spheres.

Hateley, Wei & Chen (2015, §2.4): with a symmetric positive definite preconditioner ``A``,
``x_k = -A^{-1} g_k``, ``β_k = max(0, g_k^T A^{-1} (g_k - g_{k-1}) / g_{k-1}^T A^{-1} g_{k-1})``
(Polak-Ribière, clipped at 0 -- PR+), ``p_k = x_k + β_k p_{k-1}``.  On the sphere the previous
gradient and direction are transported by projection onto the current tangent planes, the
step follows the retraction ``R (z + α p) / |z + α p|`` and satisfies the strong Wolfe
conditions (``c2 = 0.1`` by default, as nonlinear CG needs).  The first trial step of each line
search is ``α_{k-1} φ'_{k-1}(0) / φ'_k(0)`` (Nocedal & Wright §3.5), capped at 10 ``α_{k-1}``.

Preconditioners: ``"laplacian"`` -- the graph Laplacian of eq. (8) (see
:mod:`sphcvt.optimize.preconditioners`), rebuilt every ``update_every`` iterations;
``"mass"`` -- ``(2 diag(m))^{-1}`` (Lloyd-scaled gradient); ``"none"`` -- plain NLCG.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .._validate import positive_int
from ..errors import InputError
from ..sphere.repair import Evaluator
from ._history import Recorder
from ._riemann import (Ordering, PreconditionerCache, check_checkpoint_args,
                       evaluate_from_arrays, signature, triangulation_arrays)
from ._setup import check_common, prepare
from .checkpoint import Checkpointer, recorder_state, restore_recorder
from .lbfgs import _check_energy_tol, _check_wolfe
from .linesearch import inner, strong_wolfe, transport
from .result import CCVTResult, StopRule

__all__ = ["pnlcg"]

PRECONDITIONERS = ("laplacian", "mass", "none")


def pnlcg(points, density=None, *, radius: float = 1.0, stop: StopRule | None = None, rng=0,
          degree: int | None = None, progress=None, callback: Callable | None = None,
          checkpoint=None, checkpoint_every: int = 10, resume: bool = False,
          preconditioner: str = "laplacian", update_every: int = 20, shift: float = 1.0,
          solver: str | None = None, cycles: int = 1, c1: float = 1e-4, c2: float = 0.1,
          max_linesearch: int = 20, energy_tol: float = 0.0, repair: bool = True
          ) -> CCVTResult:
    """Preconditioned nonlinear CG (PR+) for a constrained CVT on the sphere.

    Parameters
    ----------
    points, density, radius, stop, rng, degree, progress, callback, checkpoint,
    checkpoint_every, resume, max_linesearch, energy_tol, repair :
        As for :func:`sphcvt.optimize.lbfgs.lbfgs`.
    preconditioner : {"laplacian", "mass", "none"}
        See the module notes.
    update_every, shift, solver, cycles :
        Graph-Laplacian options, as for :func:`sphcvt.optimize.lbfgs.plbfgs`.
    c1, c2 : float
        Wolfe constants (``c2 = 0.1`` keeps the directions conjugate).

    Returns
    -------
    CCVTResult
        ``info`` has line-search statistics and ``restarts`` (β = 0 or a non-descent
        direction replaced by the preconditioned gradient).
    """
    stop, degree = check_common(stop, degree, progress, callback)
    every = check_checkpoint_args(checkpoint, checkpoint_every, resume)
    if preconditioner not in PRECONDITIONERS:
        raise InputError(f"preconditioner must be one of {PRECONDITIONERS}, "
                         f"got {preconditioner!r}")
    c1, c2 = _check_wolfe(c1, c2)
    max_linesearch = positive_int(max_linesearch, name="max_linesearch")
    energy_tol = _check_energy_tol(energy_tol)
    z, rho, _, radius = prepare(points, density, radius=radius, rng=rng)
    n = len(z)
    pre = None
    options = {"preconditioner": preconditioner, "c1": c1, "c2": c2,
               "max_linesearch": max_linesearch, "energy_tol": energy_tol}
    if preconditioner == "laplacian":
        pre = PreconditionerCache(every=update_every, shift=shift, solver=solver, cycles=cycles)
        options.update(update_every=pre.every, shift=pre.shift, solver=pre.solver,
                       cycles=pre.cycles)
    evaluator = Evaluator(rho, radius=radius, degree=degree, repair=repair)
    ck = Checkpointer(checkpoint, every, method="pnlcg",
                      signature=signature(n, rho, radius, degree, options))
    order = Ordering.of(z)
    z = order.inside(z)
    rec = Recorder("pnlcg", stop, progress=progress, callback=order.callback(callback))
    ls = {"line_searches": 0, "trial_evaluations": 0, "approximate": 0, "restarts": 0,
          "failures": 0}
    p_prev = g_prev = x_prev = None
    alpha_prev = 1.0
    dphi_prev = None
    if resume:
        state, arrays = ck.load()
        order = Ordering(arrays["perm"])
        rec.callback = order.callback(callback)
        z = np.array(arrays["points"], dtype=float)
        ev = evaluate_from_arrays(evaluator, z, arrays)
        iterations, evaluations = int(state["iterations"]), int(state["evaluations"])
        ls.update(state["ls"])
        alpha_prev = float(state["alpha_prev"])
        dphi_prev = state["dphi_prev"]
        if "p_prev" in arrays:
            p_prev, g_prev, x_prev = (np.array(arrays[k]) for k in ("p_prev", "g_prev",
                                                                   "x_prev"))
        restore_recorder(rec, state["recorder"], arrays)
        if pre is not None:
            pre.restore(state["pre"], arrays, n)
        converged = bool(rec.residual) and rec.residual[-1] <= stop.tol
    else:
        ev = evaluator.evaluate(z)
        iterations, evaluations = 0, 1
        converged = rec.record(ev, iteration=0)
    message = ""

    def precondition(g: np.ndarray) -> np.ndarray:
        if pre is not None:
            return -pre.apply(ev.points, g)
        if preconditioner == "mass":
            m = ev.moments.mass
            return -g / (2.0 * np.where(m > 0, m, np.inf))[:, None]
        return -g / (2.0 * float(np.mean(ev.moments.mass)))

    while not converged and not rec.out_of_budget(iterations=iterations,
                                                  evaluations=evaluations):
        g = ev.gradient
        if pre is not None:
            pre.refresh(ev, iterations)
        x = precondition(g)
        restart = p_prev is None
        if not restart:
            gp = transport(ev.points, g_prev)
            den = -inner(g_prev, x_prev)
            beta = max(0.0, -inner(x, g - gp) / den) if den > 0 else 0.0
            p = x + beta * transport(ev.points, p_prev)
            restart = beta == 0.0
        else:
            p = x
        dphi0 = inner(g, p)
        if not dphi0 < 0:
            p = x
            dphi0 = inner(g, p)
            restart = True
        if restart and p_prev is not None:
            ls["restarts"] += 1
        alpha0 = 1.0
        if dphi_prev is not None and dphi0 < 0:
            alpha0 = min(alpha_prev * dphi_prev / dphi0, 10.0 * alpha_prev)
            if not np.isfinite(alpha0) or alpha0 <= 0:
                alpha0 = 1.0
        budget = stop.max_evals - evaluations
        res = strong_wolfe(lambda q: evaluator.evaluate(q, base=ev), ev.points, p, ev.energy,
                           dphi0, radius=radius, alpha0=alpha0, c1=c1, c2=c2,
                           noise=max(ev.energy_noise, energy_tol * abs(ev.energy)),
                           max_evals=min(max_linesearch, budget))
        evaluations += res.evaluations
        ls["line_searches"] += 1
        ls["trial_evaluations"] += res.evaluations
        if not res.ok:
            ls["failures"] += 1
            if p_prev is not None and evaluations < stop.max_evals:
                p_prev = g_prev = x_prev = None
                dphi_prev = None
                continue
            message = ("stopped: no sufficient decrease along the search direction "
                       f"({stop.criterion} = {stop.value(ev):.3e}, tol {stop.tol:.1e})")
            if not rho.is_constant:
                message += ("; the quadrature energy and gradient disagree at this accuracy: "
                            "raise degree (or energy_tol)")
            break
        if res.status == "approximate":
            ls["approximate"] += 1
        new = res.evaluation
        # keep the previous quantities at the new point's tangent planes
        p_prev = transport(new.points, p)
        g_prev = transport(new.points, g)
        x_prev = transport(new.points, x)
        alpha_prev, dphi_prev = res.alpha, dphi0
        ev = new
        iterations += 1
        converged = rec.record(ev, iteration=iterations)
        if ck.due(iterations):
            rstate, rarrays = recorder_state(rec)
            state = {"iterations": iterations, "evaluations": evaluations, "ls": ls,
                     "recorder": rstate, "alpha_prev": alpha_prev, "dphi_prev": dphi_prev}
            arrays = {"points": ev.points, "perm": order.perm, **rarrays,
                      **triangulation_arrays(ev),
                      "p_prev": p_prev, "g_prev": g_prev, "x_prev": x_prev}
            if pre is not None:
                pstate, parrays = pre.state()
                state["pre"] = pstate
                arrays.update(parrays)
            ck.save(state, arrays)
    converged = converged and not rec.stopped_by_callback
    info = {"density": rho.name, "degree": degree, "preconditioner": preconditioner,
            "line_search": dict(ls), "evaluator": dict(evaluator.stats),
            "checkpoints": ck.saves}
    if pre is not None:
        info["laplacian"] = pre.info()
    return order.finish(rec.result(ev, iterations=iterations, evaluations=evaluations,
                                   converged=converged, message=message, info=info))
