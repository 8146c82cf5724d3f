"""Preconditioned nonlinear conjugate gradients (Polak-Ribière+) on a surface.

Hateley, Wei & Chen (2015, §2.4): with a symmetric positive definite preconditioner ``A``,
``x_k = -A^{-1} g_k``, ``β_k = max(0, g_k^T A^{-1} (g_k - g_{k-1}) / g_{k-1}^T A^{-1} g_{k-1})``
(Polak-Ribière, clipped at 0 -- PR+), ``p_k = x_k + β_k p_{k-1}``.  On a curved surface the
previous gradient and direction are transported by projection onto the current tangent planes,
the step follows the surface's retraction (on the sphere ``R (z + α p) / |z + α p|``) and
satisfies the strong Wolfe
conditions (``c2 = 0.9`` with the Hessian's initial step, ``0.1`` with the previous step's).

First trial step of each line search (``initial_step``):

* ``"hessian"`` -- Hateley et al.'s ``α⁰_k = F_k^T A_k^{-1} F_k / |p_k^T H(z_k) p_k|`` (§2.4)
  with the exact Hessian ``H`` of the surface (:meth:`sphcvt.surfaces.Surface.energy_hessian`:
  polygons, intervals, the sphere) and ``A_k`` the preconditioner (the identity for plain
  NLCG, ``2 diag(m)`` for ``"mass"``).  On a conjugate direction after an exact line search
  ``F^T A^{-1} F = -F^T p``, so ``α⁰`` is the minimiser of the quadratic model along ``p``;
  it meets the strong Wolfe conditions at once in most iterations (one evaluation per
  iteration) at the price of one Hessian assembly per iteration (no Voronoi diagram: built
  from the evaluation's faces, ~0.7 of an evaluation for 2,000 sites in a polygon).  Where
  ``α⁰`` is not finite and positive the rule below is used.
* ``"quadratic"`` -- the minimiser of the quadratic model along ``p``, ``-g_k^T p_k /
  p_k^T H p_k`` (``"previous"``'s rule where ``p^T H p <= 0``): after an inexact line search
  (``c2 = 0.9``) ``-g^T p`` is not ``F^T A^{-1} F``, and Hateley et al.'s ``α⁰`` then overshoots
  the minimiser about twofold every few iterations (measured on their Table 3: 28 of 275 line
  searches needed a second evaluation, 16 of 248 with this rule).  Not the default: over 20
  starts of their Tables 4 and 5 it saved nothing (``validation/hateley_tables.py
  --nlcg-initial-step quadratic``; the closing note of stop 35).
* ``"previous"`` -- ``α_{k-1} φ'_{k-1}(0) / φ'_k(0)`` (Nocedal & Wright §3.5), capped at
  10 ``α_{k-1}``; costs nothing, about two evaluations per iteration.
* ``"auto"`` (default) -- ``"hessian"`` on surfaces with an exact Hessian other than the
  sphere (polygons, intervals), ``"previous"`` elsewhere (the sphere keeps its behaviour: its
  Hessian, with the curvature term, is built per iteration at the cost of another
  evaluation and the multi-million-site grids run on it; the torus, the developable surface
  and meshes have no Hessian).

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
INITIAL_STEPS = ("auto", "hessian", "quadratic", "previous")
BETAS = ("pr+", "pr", "hs+", "prfr")


def _initial_step_rule(initial_step: str, surface) -> str:
    """The rule ``initial_step`` stands for on ``surface`` ("hessian" or "previous")."""
    from ..surfaces import Sphere

    if initial_step not in INITIAL_STEPS:
        raise InputError(f"initial_step must be one of {INITIAL_STEPS}, got {initial_step!r}")
    if initial_step == "auto":
        return "hessian" if surface.has_hessian and not isinstance(surface, Sphere) \
            else "previous"
    if initial_step in ("hessian", "quadratic") and not surface.has_hessian:
        raise InputError(f"initial_step={initial_step!r} needs a surface with an exact Hessian "
                         f"(polygon, interval, sphere), got {surface!r}; use 'previous'")
    return initial_step


def conjugacy(rule: str, x: np.ndarray, y: np.ndarray, p_prev: np.ndarray,
              g_prev: np.ndarray, x_prev: np.ndarray, g: np.ndarray | None = None) -> float:
    """The coefficient β of ``p_k = x_k + β p_{k-1}``.

    Parameters
    ----------
    rule : {"pr+", "pr", "hs+", "prfr"}
        Polak-Ribière clipped at 0, unclipped, Hestenes-Stiefel clipped at 0, or
        Polak-Ribière bounded by Fletcher-Reeves, ``max(-β_FR, min(β_PR, β_FR))`` (Gilbert &
        Nocedal 1992, whose convergence result assumes strong Wolfe steps with ``c2 < 1/2``;
        as we read it, the default of Overton's NLCG code, which Hateley et al. used).
    x : (n, dim) float
        ``x_k = -A_k^{-1} g_k``, the preconditioned steepest-descent direction.
    y : (n, dim) float
        ``g_k - g_{k-1}`` (the old gradient transported).
    p_prev : (n, dim) float
        The previous direction (transported).
    g_prev, x_prev : (n, dim) float
        The previous gradient and ``-A_{k-1}^{-1} g_{k-1}``.
    g : (n, dim) float, optional
        The gradient ``g_k`` (needed by ``"prfr"`` only).

    Returns
    -------
    float
        PR: ``g_k^T A_k^{-1} y / g_{k-1}^T A_{k-1}^{-1} g_{k-1}``; HS:
        ``g_k^T A_k^{-1} y / p_{k-1}^T y``; FR: ``g_k^T A_k^{-1} g_k / g_{k-1}^T A_{k-1}^{-1}
        g_{k-1}``; 0 where the denominator is not positive.
    """
    if rule not in BETAS:
        raise InputError(f"beta must be one of {BETAS}, got {rule!r}")
    if rule == "prfr" and g is None:
        raise InputError("beta='prfr' needs the gradient g")
    den = inner(p_prev, y) if rule == "hs+" else -inner(g_prev, x_prev)
    if not den > 0:
        return 0.0
    b = -inner(x, y) / den
    if rule == "prfr":
        fr = -inner(x, g) / den
        return max(-fr, min(b, fr))
    return b if rule == "pr" else max(0.0, b)


def pnlcg(points, density=None, *, surface=None, radius: float = 1.0,
          stop: StopRule | None = None, rng=0, degree: int | None = None, progress=None,
          callback: Callable | None = None, checkpoint=None, checkpoint_every: int = 10,
          checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS, resume: bool = False,
          preconditioner: str = "laplacian", update_every: int = 20, shift: float = 1.0,
          solver: str | None = None, cycles: int = 1, c1: float = 1e-4, c2: float | None = None,
          max_linesearch: int = 20, energy_tol: float = 0.0, repair: bool = True,
          initial_step: str = "auto", beta: str = "pr+") -> CCVTResult:
    """Preconditioned nonlinear CG (PR+ by default) for a constrained CVT on a surface.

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
        Wolfe constants; ``c2`` None: 0.9 with the Hessian's initial step (it is already
        close to the minimiser along ``p``, so the directions stay conjugate; Hateley et al.'s
        counts are reproduced with it, see ``validation/hateley_tables.py``), 0.1 with the
        previous step's (which needs the tighter search to keep them conjugate).
    initial_step : {"auto", "hessian", "quadratic", "previous"}
        First trial step of each line search (module notes): Hateley et al.'s Hessian-based
        ``α⁰``, the quadratic model's minimiser, or Nocedal & Wright's from the previous step;
        ``"auto"``: the Hessian's on polygons and intervals, the previous step's elsewhere.
    beta : {"pr+", "pr", "hs+", "prfr"}
        The conjugacy coefficient, with ``y = g_k - g_{k-1}`` (transported) and ``A`` the
        preconditioner: Polak-Ribière ``g_k^T A_k^{-1} y / g_{k-1}^T A_{k-1}^{-1} g_{k-1}``
        clipped at 0 (``"pr+"``) or not (``"pr"``, Hateley et al.'s stated choice),
        Hestenes-Stiefel ``g_k^T A_k^{-1} y / p_{k-1}^T y`` clipped at 0 (``"hs+"``), or PR
        bounded by Fletcher-Reeves ``max(-β_FR, min(β_PR, β_FR))`` (``"prfr"``; as we read it,
        the default of Overton's NLCG code, which Hateley et al. used; its theory wants
        ``c2 < 1/2``).  A
        direction that is not a descent direction is replaced by the preconditioned gradient
        whichever the rule.

    Returns
    -------
    CCVTResult
        ``info`` has line-search statistics, ``restarts`` (β = 0 or a non-descent
        direction replaced by the preconditioned gradient), ``initial_step`` (the rule used)
        and ``first_trial_accepted`` (line searches that took their first trial step).
    """
    if preconditioner not in PRECONDITIONERS:
        raise InputError(f"preconditioner must be one of {PRECONDITIONERS}, "
                         f"got {preconditioner!r}")
    if beta not in BETAS:
        raise InputError(f"beta must be one of {BETAS}, got {beta!r}")
    laplacian = None
    if preconditioner in ("laplacian", "hessian"):
        laplacian = {"every": update_every, "shift": shift, "solver": solver, "cycles": cycles,
                     "kind": preconditioner}
    common = dict(surface=surface, radius=radius)
    from ..surfaces import resolve_surface

    rule = _initial_step_rule(initial_step, resolve_surface(surface, radius))
    if c2 is None:
        c2 = 0.9 if rule in ("hessian", "quadratic") else 0.1
    run = LineSearchRun("pnlcg", points, density, **common, stop=stop, rng=rng,
                        degree=degree, progress=progress, callback=callback,
                        checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                        checkpoint_seconds=checkpoint_seconds, resume=resume, c1=c1, c2=c2,
                        max_linesearch=max_linesearch, energy_tol=energy_tol,
                        evaluator_options=_repair_option(common, repair),
                        # beta only when not the default: older checkpoints stay valid
                        options={"preconditioner": preconditioner, "initial_step": rule,
                                 **({} if beta == "pr+" else {"beta": beta})},
                        laplacian=laplacian,
                        counters=("restarts", "first_trial_accepted", "hessian_steps"))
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

    def hessian_step(ev, g: np.ndarray, x: np.ndarray, p: np.ndarray) -> float | None:
        """Hateley et al.'s ``F^T A^{-1} F / |p^T H p|``, or the quadratic model's minimiser
        ``-g^T p / p^T H p`` (None where it is no step)."""
        H = run.surface.energy_hessian(ev, run.rho)
        pf = p.reshape(-1)
        curvature = float(pf @ (H @ pf))
        if rule == "quadratic":
            alpha = -inner(g, p) / curvature if curvature > 0 else np.nan
        else:
            curvature = abs(curvature)
            alpha = -inner(g, x) / curvature if curvature > 0 else np.nan
        return float(alpha) if np.isfinite(alpha) and alpha > 0 else None

    with run.guard():
        while run.running():
            if run.take_restart():  # moved outside a line search: restart the directions
                p_prev = g_prev = x_prev = None
                dphi_prev = None
            ev = run.ev
            g = ev.gradient
            x = precondition(g)
            restart = p_prev is None
            if not restart:
                y = g - tangent(ev.points, g_prev)
                pp = tangent(ev.points, p_prev)
                b = conjugacy(beta, x, y, pp, g_prev, x_prev, g)
                p = x + b * pp
                restart = b == 0.0
            else:
                p = x
            dphi0 = inner(g, p)
            if not dphi0 < 0:
                p = x
                dphi0 = inner(g, p)
                restart = True
            if restart and p_prev is not None:
                ls["restarts"] += 1
            alpha0 = hessian_step(ev, g, x, p) if rule in ("hessian", "quadratic") else None
            if alpha0 is not None:
                ls["hessian_steps"] += 1
            elif dphi_prev is not None and dphi0 < 0:
                alpha0 = min(alpha_prev * dphi_prev / dphi0, 10.0 * alpha_prev)
                if not np.isfinite(alpha0) or alpha0 <= 0:
                    alpha0 = 1.0
            else:
                alpha0 = 1.0
            res = run.search(p, dphi0, alpha0=alpha0)
            if res.ok and res.alpha == alpha0:
                ls["first_trial_accepted"] += 1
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
    return run.result(message, {"preconditioner": preconditioner, "initial_step": rule,
                                "beta": beta},
                      preconditioner_key="laplacian")
