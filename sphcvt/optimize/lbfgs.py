"""L-BFGS and preconditioned L-BFGS on the product of spheres (Liu et al. 2009; Hateley et al. 2015).

The CVT energy ``F(z) = Σ_i ∫_{V_i} ρ |x - z_i|^2 dA`` of generators on the sphere of radius R
is minimised over ``(S^2_R)^n`` with the Riemannian L-BFGS method:

* gradient: the tangent gradient ``g_i = 2 P_i (m_i z_i - M_i)`` (Liu et al., eq. 2 projected,
  their constrained-CVT gradient of §6);
* retraction ``z_i(α) = R (z_i + α d_i) / |z_i + α d_i|``; vector transport by projection onto
  the tangent planes (each secant pair ``s_k = P(z_{k+1} - z_k)``, ``y_k = g_{k+1} - P g_k`` is
  formed in the tangent space at ``z_{k+1}``; the search direction is projected to the current
  tangent space);
* the two-loop recursion with M pairs and an initial inverse Hessian ``H_0``: ``γ I`` with the
  usual ``γ = s^T y / y^T y`` (``h0="scalar"``), ``γ (2D)^{-1}`` with D = diag(m_i), i.e. Lloyd's
  step as the first guess (``h0="mass"``), or, for :func:`plbfgs`, the graph-Laplacian
  preconditioner ``P A_σ^{-1} P`` of Hateley, Wei & Chen (eq. 8), rebuilt every T iterations
  (P-L-BFGS(M, T));
* a strong Wolfe line search that stays reliable when energy differences fall below rounding
  noise (:mod:`sphcvt.optimize.linesearch`).

The energy and gradient come from :class:`sphcvt.sphere.repair.Evaluator`, which repairs the
previous Delaunay triangulation by edge flips instead of recomputing the convex hull.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .._validate import positive_float, positive_int
from ..errors import InputError
from ..sphere.repair import Evaluator
from ._history import Recorder
from ._riemann import (Ordering, PreconditionerCache, check_checkpoint_args,
                       evaluate_from_arrays, signature, triangulation_arrays)
from ._setup import check_common, prepare
from .checkpoint import Checkpointer, recorder_state, restore_recorder
from .linesearch import inner, strong_wolfe, transport
from .result import CCVTResult, StopRule

__all__ = ["lbfgs", "plbfgs"]

H0_CHOICES = ("scalar", "mass", "laplacian")


def _check_wolfe(c1, c2) -> tuple[float, float]:
    c1 = positive_float(c1, name="c1")
    c2 = positive_float(c2, name="c2")
    if not c1 < c2 < 1:
        raise InputError(f"the Wolfe constants need 0 < c1 < c2 < 1, got c1={c1}, c2={c2}")
    return c1, c2


def _check_energy_tol(energy_tol) -> float:
    energy_tol = float(energy_tol)
    if not np.isfinite(energy_tol) or not 0 <= energy_tol < 1:
        raise InputError(f"energy_tol must be in [0, 1), got {energy_tol}")
    return energy_tol


def _quasi_newton(name: str, points, density, *, radius, stop, rng, degree, progress, callback,
                  checkpoint, checkpoint_every, resume, memory: int, h0: str,
                  update_every: int, shift: float, solver, cycles: int, c1: float, c2: float,
                  max_linesearch: int, repair: bool, energy_tol: float) -> CCVTResult:
    stop, degree = check_common(stop, degree, progress, callback)
    every = check_checkpoint_args(checkpoint, checkpoint_every, resume)
    memory = positive_int(memory, name="memory", minimum=0)
    if h0 not in H0_CHOICES:
        raise InputError(f"h0 must be one of {H0_CHOICES}, got {h0!r}")
    c1, c2 = _check_wolfe(c1, c2)
    max_linesearch = positive_int(max_linesearch, name="max_linesearch")
    energy_tol = _check_energy_tol(energy_tol)
    z, rho, _, radius = prepare(points, density, radius=radius, rng=rng)
    n = len(z)
    pre = None
    if h0 == "laplacian":
        pre = PreconditionerCache(every=update_every, shift=shift, solver=solver, cycles=cycles)
    options = {"memory": memory, "h0": h0, "c1": c1, "c2": c2,
               "max_linesearch": max_linesearch, "energy_tol": energy_tol}
    if pre is not None:
        options.update(update_every=pre.every, shift=pre.shift, solver=pre.solver,
                       cycles=pre.cycles)
    evaluator = Evaluator(rho, radius=radius, degree=degree, repair=repair)
    ck = Checkpointer(checkpoint, every, method=name,
                      signature=signature(n, rho, radius, degree, options))
    order = Ordering.of(z)
    z = order.inside(z)
    rec = Recorder(name, stop, progress=progress, callback=order.callback(callback))
    S: list[np.ndarray] = []
    Y: list[np.ndarray] = []
    ls = {"line_searches": 0, "trial_evaluations": 0, "approximate": 0, "resets": 0,
          "failures": 0, "first_step_accepted": 0}
    if resume:
        state, arrays = ck.load()
        order = Ordering(arrays["perm"])
        rec.callback = order.callback(callback)
        z = np.array(arrays["points"], dtype=float)
        ev = evaluate_from_arrays(evaluator, z, arrays)
        S = [np.array(a) for a in arrays["S"]]
        Y = [np.array(a) for a in arrays["Y"]]
        iterations, evaluations = int(state["iterations"]), int(state["evaluations"])
        ls.update(state["ls"])
        restore_recorder(rec, state["recorder"], arrays)
        if pre is not None:
            pre.restore(state["pre"], arrays, n)
        converged = bool(rec.residual) and rec.residual[-1] <= stop.tol
    else:
        ev = evaluator.evaluate(z)
        iterations, evaluations = 0, 1
        converged = rec.record(ev, iteration=0)
    message = ""

    def apply_h0(q: np.ndarray) -> np.ndarray:
        """H_0 q: the preconditioner, or γ M q with M = (2 diag(m))^{-1} or (2 mean(m))^{-1} I
        and γ = s^T y / y^T M y of the newest pair (γ = 1 before the first pair)."""
        if h0 == "laplacian":
            return pre.apply(ev.points, q)
        m = ev.moments.mass
        if h0 == "mass":
            scale = (1.0 / (2.0 * np.where(m > 0, m, np.inf)))[:, None]
        else:
            scale = 1.0 / (2.0 * float(np.mean(m)))
        if S:
            my = scale * Y[-1]
            ymy = inner(Y[-1], my)
            if ymy > 0:
                scale = scale * (inner(S[-1], Y[-1]) / ymy)
        return scale * q

    while not converged and not rec.out_of_budget(iterations=iterations,
                                                  evaluations=evaluations):
        g = ev.gradient
        if pre is not None:
            pre.refresh(ev, iterations)
        # two-loop recursion
        q = -g
        alphas = []
        for s, y in zip(reversed(S), reversed(Y)):
            rho_i = 1.0 / inner(y, s)
            a = rho_i * inner(s, q)
            q = q - a * y
            alphas.append((a, rho_i))
        r = apply_h0(q)
        for (s, y), (a, rho_i) in zip(zip(S, Y), reversed(alphas)):
            b = rho_i * inner(y, r)
            r = r + (a - b) * s
        d = transport(ev.points, r)
        dphi0 = inner(g, d)
        if not dphi0 < 0 and S:
            S.clear()
            Y.clear()
            ls["resets"] += 1
            d = transport(ev.points, apply_h0(-g))
            dphi0 = inner(g, d)
        budget = stop.max_evals - evaluations
        res = strong_wolfe(lambda p: evaluator.evaluate(p, base=ev), ev.points, d, ev.energy,
                           dphi0, radius=radius, alpha0=1.0, c1=c1, c2=c2,
                           noise=max(ev.energy_noise, energy_tol * abs(ev.energy)),
                           max_evals=min(max_linesearch, budget))
        evaluations += res.evaluations
        ls["line_searches"] += 1
        ls["trial_evaluations"] += res.evaluations
        if not res.ok:
            ls["failures"] += 1
            if S and evaluations < stop.max_evals:
                S.clear()
                Y.clear()
                ls["resets"] += 1
                continue
            message = ("stopped: no sufficient decrease along the search direction "
                       f"({stop.criterion} = {stop.value(ev):.3e}, tol {stop.tol:.1e})")
            if not rho.is_constant:
                message += ("; the quadrature energy and gradient disagree at this accuracy: "
                            "raise degree (or energy_tol)")
            break
        if res.status == "approximate":
            ls["approximate"] += 1
        if res.evaluations == 1 and res.alpha == 1.0:
            ls["first_step_accepted"] += 1
        new = res.evaluation
        s = transport(new.points, new.points - ev.points)
        y = new.gradient - transport(new.points, g)
        sy = inner(s, y)
        if memory > 0 and sy > 1e-12 * np.sqrt(inner(s, s) * inner(y, y)):
            S.append(s)
            Y.append(y)
            if len(S) > memory:
                del S[0], Y[0]
        ev = new
        iterations += 1
        converged = rec.record(ev, iteration=iterations)
        if ck.due(iterations):
            rstate, rarrays = recorder_state(rec)
            state = {"iterations": iterations, "evaluations": evaluations, "ls": ls,
                     "recorder": rstate}
            arrays = {"points": ev.points, "perm": order.perm, **rarrays,
                      **triangulation_arrays(ev), "S": np.array(S).reshape(len(S), n, 3),
                      "Y": np.array(Y).reshape(len(Y), n, 3)}
            if pre is not None:
                pstate, parrays = pre.state()
                state["pre"] = pstate
                arrays.update(parrays)
            ck.save(state, arrays)
    converged = converged and not rec.stopped_by_callback
    info = {"density": rho.name, "degree": degree, "memory": memory, "h0": h0,
            "line_search": dict(ls), "evaluator": dict(evaluator.stats),
            "checkpoints": ck.saves, "checkpoint_seconds": ck.seconds}
    if pre is not None:
        info["preconditioner"] = pre.info()
    return order.finish(rec.result(ev, iterations=iterations, evaluations=evaluations,
                                   converged=converged, message=message, info=info))


def lbfgs(points, density=None, *, radius: float = 1.0, stop: StopRule | None = None, rng=0,
          degree: int | None = None, progress=None, callback: Callable | None = None,
          checkpoint=None, checkpoint_every: int = 10, resume: bool = False,
          memory: int = 7, h0: str = "mass", c1: float = 1e-4, c2: float = 0.9,
          max_linesearch: int = 20, energy_tol: float = 0.0, repair: bool = True
          ) -> CCVTResult:
    """Riemannian L-BFGS(M) for a constrained CVT on the sphere (Liu et al. 2009, §4.2).

    Parameters
    ----------
    points : int or (n, 3) array_like of float
        Starting generators on the sphere of ``radius``, or a count n (a Monte Carlo start
        drawn by ``density`` with ``rng``).
    density : None, float, str, callable or Density, optional
        ρ (``None``: ρ = 1, closed-form moments).
    radius : float
        Sphere radius R.
    stop : StopRule, optional
        Tolerance on ``r_rms`` (or ``r_max``, ``grad_scaled``) and caps; every Voronoi
        evaluation, line-search trials included, counts against ``max_evals``.
    rng : numpy.random.Generator or int
        Used only to draw a Monte Carlo start.
    degree : int, optional
        Quadrature degree of the moments for a non-constant density (default 4).
    progress : tqdm-like, optional
        Advanced once per iteration.
    callback : callable, optional
        ``callback(iteration, evaluation)``; returning True stops.
    checkpoint : str or PathLike, optional
        Checkpoint file (``.npz``), written atomically every ``checkpoint_every`` iterations.
    checkpoint_every : int
        Iterations between checkpoints.
    resume : bool
        Continue from ``checkpoint`` (the same problem and options); the result equals that
        of an uninterrupted run.
    memory : int
        Number M of secant pairs kept.
    h0 : {"mass", "scalar"}
        Initial inverse Hessian: ``γ (2 diag(m))^{-1}`` (Lloyd-scaled, default; better for
        non-uniform densities) or ``γ I``.
    c1, c2 : float
        Wolfe constants.
    max_linesearch : int
        Most evaluations per line search.
    energy_tol : float
        Hager & Zhang's ε: energies within ``max(rounding noise, energy_tol |F|)`` of the
        start count as equal, and the step is then judged by the derivative conditions
        (approximate Wolfe).  The rounding noise alone (``energy_tol = 0``, default) keeps
        the search working when energy differences drop below rounding; a positive value
        (Hager & Zhang use 1e-6) also tolerates quadrature moments whose energy and gradient
        ``2 m_i (z_i - c_i)`` disagree slightly (large cells, low ``degree``).
    repair : bool
        Reuse the previous triangulation by edge flips (default) instead of a fresh hull.

    Returns
    -------
    CCVTResult
        ``info`` has line-search statistics (``first_step_accepted``, ``approximate`` =
        steps accepted on the derivative test within the energy's rounding noise, resets,
        failures) and the evaluator's counts of repairs, hulls and flips.
    """
    if h0 not in ("mass", "scalar"):
        raise InputError(f"h0 must be 'mass' or 'scalar' for lbfgs, got {h0!r} "
                         "(use plbfgs for the graph-Laplacian preconditioner)")
    return _quasi_newton("lbfgs", points, density, radius=radius, stop=stop, rng=rng,
                         degree=degree, progress=progress, callback=callback,
                         checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                         resume=resume, memory=memory, h0=h0, update_every=1, shift=1.0,
                         solver=None, cycles=1, c1=c1, c2=c2, max_linesearch=max_linesearch,
                         repair=repair, energy_tol=energy_tol)


def plbfgs(points, density=None, *, radius: float = 1.0, stop: StopRule | None = None, rng=0,
           degree: int | None = None, progress=None, callback: Callable | None = None,
           checkpoint=None, checkpoint_every: int = 10, resume: bool = False,
           memory: int = 7, update_every: int = 20, shift: float = 1.0,
           solver: str | None = None, cycles: int = 1, c1: float = 1e-4, c2: float = 0.9,
           max_linesearch: int = 20, energy_tol: float = 0.0, repair: bool = True
           ) -> CCVTResult:
    """P-L-BFGS(M, T) with the graph-Laplacian preconditioner (Hateley, Wei & Chen 2015).

    As :func:`lbfgs`, with ``H_0 = P A_σ^{-1} P`` where ``A`` is the graph Laplacian of eq. (8)
    on the Voronoi adjacency (``a_ij = -mass(τ_ij ∪ τ_ji)``, ``a_ii = Σ_j |a_ij|``), shifted by
    ``σ diag(A)`` (σ = ``shift`` × mean cell area / R^2; the closed sphere makes A singular)
    and rebuilt every ``update_every`` iterations.

    Parameters
    ----------
    points, density, radius, stop, rng, degree, progress, callback, checkpoint,
    checkpoint_every, resume, memory, c1, c2, max_linesearch, energy_tol, repair :
        As for :func:`lbfgs`.
    update_every : int
        T: iterations between rebuilds of the Laplacian and its solver.
    shift : float
        Relative shift of the Laplacian (see above).
    solver : {"amg", "splu", "jacobi"}, optional
        Inner solver: pyamg smoothed-aggregation V-cycles (default when pyamg is installed),
        scipy's sparse LU, or the diagonal.
    cycles : int
        AMG V-cycles per application.

    Returns
    -------
    CCVTResult
        ``info["preconditioner"]`` has the solver, builds and seconds spent.
    """
    return _quasi_newton("plbfgs", points, density, radius=radius, stop=stop, rng=rng,
                         degree=degree, progress=progress, callback=callback,
                         checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                         resume=resume, memory=memory, h0="laplacian",
                         update_every=update_every, shift=shift, solver=solver, cycles=cycles,
                         c1=c1, c2=c2, max_linesearch=max_linesearch, repair=repair,
                         energy_tol=energy_tol)
