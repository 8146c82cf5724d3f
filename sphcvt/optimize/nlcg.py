"""Preconditioned nonlinear conjugate gradients (Polak-Ribière+) on a surface.

Hateley, Wei & Chen (2015, §2.4): with a symmetric positive definite preconditioner ``A``,
``x_k = -A^{-1} g_k``, ``β_k = max(0, g_k^T A^{-1} (g_k - g_{k-1}) / g_{k-1}^T A^{-1} g_{k-1})``
(Polak-Ribière, clipped at 0 -- PR+), ``p_k = x_k + β_k p_{k-1}``.  On a curved surface the
previous gradient and direction are transported by projection onto the current tangent planes,
the step follows the surface's retraction (on the sphere ``R (z + α p) / |z + α p|``) and
satisfies the strong Wolfe
conditions (``c2 = 0.1`` by default, as nonlinear CG needs).  The first trial step of each line
search is ``α_{k-1} φ'_{k-1}(0) / φ'_k(0)`` (Nocedal & Wright §3.5), capped at 10 ``α_{k-1}``.

Preconditioners: ``"laplacian"`` -- the graph Laplacian of eq. (8) (see
:mod:`sphcvt.optimize.preconditioners`), rebuilt every ``update_every`` iterations;
``"hessian"`` -- the exact Hessian with a modified Cholesky factorisation (for comparison);
``"mass"`` -- ``(2 diag(m))^{-1}`` (Lloyd-scaled gradient); ``"none"`` -- plain NLCG.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..errors import InputError
from ._descent import LineSearchRun
from .checkpoint import DEFAULT_CHECKPOINT_SECONDS
from .lbfgs import _repair_option
from .linesearch import inner
from .result import CCVTResult, StopRule

__all__ = ["pnlcg"]

PRECONDITIONERS = ("laplacian", "hessian", "mass", "none")


def pnlcg(points, density=None, *, surface=None, radius: float = 1.0,
          stop: StopRule | None = None, rng=0, degree: int | None = None, progress=None,
          callback: Callable | None = None, checkpoint=None, checkpoint_every: int = 10,
          checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS, resume: bool = False,
          preconditioner: str = "laplacian", update_every: int = 20, shift: float = 1.0,
          solver: str | None = None, cycles: int = 1, c1: float = 1e-4, c2: float = 0.1,
          max_linesearch: int = 20, energy_tol: float = 0.0, repair: bool = True
          ) -> CCVTResult:
    """Preconditioned nonlinear CG (PR+) for a constrained CVT on a surface.

    Parameters
    ----------
    points, density, surface, radius, stop, rng, degree, progress, callback, checkpoint,
    checkpoint_every, checkpoint_seconds, resume, max_linesearch, energy_tol, repair :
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
    if preconditioner not in PRECONDITIONERS:
        raise InputError(f"preconditioner must be one of {PRECONDITIONERS}, "
                         f"got {preconditioner!r}")
    laplacian = None
    if preconditioner in ("laplacian", "hessian"):
        laplacian = {"every": update_every, "shift": shift, "solver": solver, "cycles": cycles,
                     "kind": preconditioner}
    common = dict(surface=surface, radius=radius)
    run = LineSearchRun("pnlcg", points, density, **common, stop=stop, rng=rng,
                        degree=degree, progress=progress, callback=callback,
                        checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                        checkpoint_seconds=checkpoint_seconds, resume=resume, c1=c1, c2=c2,
                        max_linesearch=max_linesearch, energy_tol=energy_tol,
                        evaluator_options=_repair_option(common, repair),
                        options={"preconditioner": preconditioner}, laplacian=laplacian,
                        counters=("restarts",))
    tangent = run.surface.tangent
    ls = run.ls
    p_prev = g_prev = x_prev = None
    alpha_prev = 1.0
    dphi_prev = None
    if run.resumed is not None:
        state, arrays = run.resumed
        alpha_prev = float(state.get("alpha_prev", 1.0))
        dphi_prev = state.get("dphi_prev")
        if "p_prev" in arrays:
            p_prev, g_prev, x_prev = (np.array(arrays[k]) for k in ("p_prev", "g_prev",
                                                                   "x_prev"))
    message = ""

    def precondition(g: np.ndarray) -> np.ndarray:
        if laplacian is not None:
            return -run.precondition(g)
        m = run.ev.moments.mass
        if preconditioner == "mass":
            return -g / (2.0 * np.where(m > 0, m, np.inf))[:, None]
        return -g / (2.0 * float(np.mean(m)))

    with run.guard():
        while run.running():
            ev = run.ev
            g = ev.gradient
            x = precondition(g)
            restart = p_prev is None
            if not restart:
                gp = tangent(ev.points, g_prev)
                den = -inner(g_prev, x_prev)
                beta = max(0.0, -inner(x, g - gp) / den) if den > 0 else 0.0
                p = x + beta * tangent(ev.points, p_prev)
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
            res = run.search(p, dphi0, alpha0=alpha0)
            if not res.ok:
                if p_prev is not None and run.budget_left():
                    p_prev = g_prev = x_prev = None
                    dphi_prev = None
                    continue
                if run.recover():
                    continue
                message = run.failure_message()
                break
            new = res.evaluation
            # keep the previous quantities at the new point's tangent planes
            p_prev = tangent(new.points, p)
            g_prev = tangent(new.points, g)
            x_prev = tangent(new.points, x)
            alpha_prev, dphi_prev = res.alpha, dphi0
            run.accept(new)
            run.commit({"alpha_prev": alpha_prev, "dphi_prev": dphi_prev},
                       {"p_prev": p_prev, "g_prev": g_prev, "x_prev": x_prev})
    return run.result(message, {"preconditioner": preconditioner},
                      preconditioner_key="laplacian")
