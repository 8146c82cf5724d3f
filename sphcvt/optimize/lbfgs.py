"""L-BFGS and preconditioned L-BFGS on a surface (Liu et al. 2009; Hateley et al. 2015).

The CVT energy ``F(z) = Σ_i ∫_{V_i} ρ |x - z_i|^2 dA`` of generators on a surface S is
minimised over ``S^n`` with the Riemannian L-BFGS method:

* gradient: the tangent gradient ``g_i = 2 P_i (m_i z_i - M_i)`` (Liu et al., eq. 7);
* the surface's retraction (on the sphere of radius R ``z_i(α) = R (z_i + α d_i) / |z_i + α
  d_i|``, in a polygon the step itself, stopped at the boundary); vector transport by
  projection onto the tangent planes (each secant pair ``s_k = P(z_{k+1} - z_k)``, ``y_k =
  g_{k+1} - P g_k`` is formed in the tangent space at ``z_{k+1}``; the search direction is
  projected to the current tangent space);
* the two-loop recursion with M pairs and an initial inverse Hessian ``H_0``: ``γ I`` with the
  usual ``γ = s^T y / y^T y`` (``h0="scalar"``), ``γ (2D)^{-1}`` with D = diag(m_i), i.e. Lloyd's
  step as the first guess (``h0="mass"``), or, for :func:`plbfgs`, the graph-Laplacian
  preconditioner ``P A_σ^{-1} P`` of Hateley, Wei & Chen (eq. 8), rebuilt every T iterations
  (P-L-BFGS(M, T)); each pair is kept as ``(s, c y)`` with ``c`` a power of two that brings
  ``y`` to order one (:func:`_pair_scale`), so a density scaled by 1e200 or 1e-200 takes the
  same steps as the unscaled one (``y^T y`` had overflowed or underflowed);
* a strong Wolfe line search that stays reliable when energy differences fall below rounding
  noise (:mod:`sphcvt.optimize.linesearch`).

The energy and gradient come from the surface's evaluator (on the sphere
:class:`sphcvt.sphere.repair.Evaluator`, which repairs the previous Delaunay triangulation by
edge flips instead of recomputing the convex hull).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .._validate import positive_int
from .._vectors import power_of_two_scale
from ..errors import InputError
from ._descent import LineSearchRun
from .checkpoint import DEFAULT_CHECKPOINT_SECONDS
from .linesearch import inner
from .result import CCVTResult, StopRule

__all__ = ["lbfgs", "plbfgs"]

H0_CHOICES = ("scalar", "mass", "laplacian", "hessian")


#: from this many generators on, the secant pairs (s, y) are stored in float32: the history
#: is the largest state an L-BFGS run holds (2 M n 3 numbers: 220 MB in float64 at 655,362
#: generators and M = 7), and a relative rounding of 6e-8 in s and y is far below what the
#: quasi-Newton model resolves (the inner products are still accumulated in float64)
FLOAT32_HISTORY_MIN = 100_000


def _pair_scale(y: np.ndarray) -> float:
    """The power of two ``c`` that brings ``max |c y|`` into ``[1/2, 1)``: each secant pair
    keeps ``c y`` and ``c`` (:func:`sphcvt._vectors.power_of_two_scale`).

    The gradient differences ``y`` carry the density's scale: a density times 1e200 makes
    ``y^T y`` overflow to inf (the pair test then refused every pair) and one times 1e-200
    makes it underflow to 0, and float32 histories hold neither."""
    return power_of_two_scale(np.max(np.abs(y), initial=0.0))


def _quasi_newton(name: str, points, density, *, memory: int, h0: str, update_every: int,
                  shift: float, solver, cycles: int, repair: bool, **common) -> CCVTResult:
    memory = positive_int(memory, name="memory", minimum=0)
    if h0 not in H0_CHOICES:
        raise InputError(f"h0 must be one of {H0_CHOICES}, got {h0!r}")
    laplacian = None
    if h0 in ("laplacian", "hessian"):
        laplacian = {"every": update_every, "shift": shift, "solver": solver, "cycles": cycles,
                     "kind": h0}
    common["evaluator_options"] = _repair_option(common, repair)
    run = LineSearchRun(name, points, density, options={"memory": memory, "h0": h0},
                        laplacian=laplacian, counters=("resets", "first_step_accepted"),
                        **common)
    n, ls, tangent = run.n, run.ls, run.surface.tangent
    # the secant pairs: s, c y and the power of two c of each (:func:`_pair_scale`)
    S: list[np.ndarray] = []
    Y: list[np.ndarray] = []
    C: list[float] = []
    if run.resumed is not None:
        arrays = run.resumed[1]
        S = [np.array(a) for a in arrays.get("S", ())]
        Y = [np.array(a) for a in arrays.get("Y", ())]
        # a checkpoint written before the pairs were scaled holds y itself (c = 1)
        C = [float(c) for c in np.ravel(arrays.get("Yscale", np.ones(len(Y))))]
    message = ""

    def forget() -> None:
        S.clear()
        Y.clear()
        C.clear()

    def apply_h0(q: np.ndarray) -> np.ndarray:
        """H_0 q: the preconditioner, or γ M q with M = (2 diag(m))^{-1} or (2 mean(m))^{-1} I
        and γ = s^T y / y^T M y of the newest pair (γ = 1 before the first pair), formed
        from the stored ``c y`` as ``c s^T (c y) / (c y)^T M (c y)`` (no overflow)."""
        if laplacian is not None:
            return run.precondition(q)
        m = run.ev.moments.mass
        if h0 == "mass":
            scale = (1.0 / (2.0 * np.where(m > 0, m, np.inf)))[:, None]
        else:
            scale = 1.0 / (2.0 * float(np.mean(m)))
        if S:
            my = scale * Y[-1]
            ymy = inner(Y[-1], my)
            if ymy > 0:
                scale = scale * (C[-1] * (inner(S[-1], Y[-1]) / ymy))
        return scale * q

    with run.guard():
        while run.running():
            if run.take_restart():  # moved outside a line search: the pairs no longer apply
                forget()
            ev = run.ev
            g = ev.gradient
            # two-loop recursion on the stored pairs (s, y' = c y): with ρ' = 1 / y'^T s,
            # a = ρ s^T q = c ρ' s^T q and q - a y = q - (ρ' s^T q) y'; b = ρ y^T r = ρ' y'^T r
            q = -g
            alphas = []
            for s, y, c in zip(reversed(S), reversed(Y), reversed(C)):
                rho_i = 1.0 / inner(y, s)
                a = rho_i * inner(s, q)
                q = q - a * y
                alphas.append((a * c, rho_i))
            r = apply_h0(q)
            for (s, y), (a, rho_i) in zip(zip(S, Y), reversed(alphas)):
                b = rho_i * inner(y, r)
                r = r + (a - b) * s
            d = tangent(ev.points, r)
            del q, r
            dphi0 = inner(g, d)
            if not dphi0 < 0 and S:
                forget()
                ls["resets"] += 1
                d = tangent(ev.points, apply_h0(-g))
                dphi0 = inner(g, d)
            res = run.search(d, dphi0)
            if not res.ok:
                if S and run.budget_left():
                    forget()
                    ls["resets"] += 1
                    continue
                if run.recover():
                    forget()
                    continue
                message = run.failure_message()
                break
            if res.evaluations == 1 and res.alpha == 1.0:
                ls["first_step_accepted"] += 1
            new = res.evaluation
            s = tangent(new.points, new.points - ev.points)
            y = new.gradient - tangent(new.points, g)
            c = _pair_scale(y)
            y = c * y   # the pair's test and the recursion are homogeneous in y
            sy = inner(s, y)
            if memory > 0 and sy > 1e-12 * np.sqrt(inner(s, s) * inner(y, y)):
                if n >= FLOAT32_HISTORY_MIN:
                    s, y = s.astype(np.float32), y.astype(np.float32)
                S.append(s)
                Y.append(y)
                C.append(c)
                if len(S) > memory:
                    del S[0], Y[0], C[0]
            run.accept(new)
            run.commit({}, {"S": S, "Y": Y, "Yscale": np.array(C, dtype=np.float64)})
            # the previous iterate's evaluation is not held through the next preconditioner
            # build (about 90 MB at 4.7e5 cells)
            ev = new = res = g = d = s = y = None
    return run.result(message, {"memory": memory, "h0": h0},
                      preconditioner_key="preconditioner")


def lbfgs(points, density=None, *, surface=None, radius: float = 1.0,
          stop: StopRule | None = None, rng=0, degree: int | None = None, progress=None,
          callback: Callable | None = None, checkpoint=None, checkpoint_every: int = 10,
          checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS, resume: bool = False,
          memory: int = 7, h0: str = "mass", c1: float = 1e-4, c2: float = 0.9,
          max_linesearch: int = 20, energy_tol: float = 0.0, repair: bool = True
          ) -> CCVTResult:
    """Riemannian L-BFGS(M) for a constrained CVT on a surface (Liu et al. 2009, §4.2).

    Parameters
    ----------
    points : int or (n, dim) array_like of float
        Starting generators on the surface, or a count n (a Monte Carlo start drawn by
        ``density`` with ``rng``).
    density : None, float, str, callable or Density, optional
        ρ (``None``: ρ = 1, closed-form moments).
    surface : Surface, optional
        The surface (default ``Sphere(radius)``).
    radius : float
        Sphere radius R (shorthand for ``surface=Sphere(radius)``).
    stop : StopRule, optional
        Tolerance on ``r_rms`` (or ``r_max``, ``grad_scaled``) and caps; every Voronoi
        evaluation, line-search trials included, counts against ``max_evals``.
    rng : numpy.random.Generator, int or None
        Used only to draw a Monte Carlo start (None: fresh entropy).
    degree : int, optional
        Quadrature degree of the moments for a non-constant density (default: chosen from
        the density and ``stop.tol``, raised automatically if a line search shows the
        quadrature energy and gradient disagree).
    progress : tqdm-like, optional
        Advanced once per iteration.
    callback : callable, optional
        ``callback(iteration, evaluation)``; returning True stops.
    checkpoint : str or PathLike, optional
        Checkpoint file (``.npz``), written atomically every ``checkpoint_every`` iterations,
        every ``checkpoint_seconds`` of wall-clock time, and when interrupted.
    checkpoint_every : int
        Iterations between checkpoints.
    checkpoint_seconds : float or None
        Wall-clock seconds between checkpoints (None: by iteration count only).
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
        On the sphere: reuse the previous triangulation by edge flips (default) instead of a
        fresh hull.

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
    return _quasi_newton("lbfgs", points, density, surface=surface, radius=radius, stop=stop,
                         rng=rng, degree=degree, progress=progress, callback=callback,
                         checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                         checkpoint_seconds=checkpoint_seconds, resume=resume, memory=memory,
                         h0=h0, update_every=1, shift=1.0, solver=None, cycles=1, c1=c1, c2=c2,
                         max_linesearch=max_linesearch, repair=repair, energy_tol=energy_tol)


def plbfgs(points, density=None, *, surface=None, radius: float = 1.0,
           stop: StopRule | None = None, rng=0, degree: int | None = None, progress=None,
           callback: Callable | None = None, checkpoint=None, checkpoint_every: int = 10,
           checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS,
           resume: bool = False, memory: int = 7, update_every: int = 20, shift: float = 1.0,
           solver: str | None = None, cycles: int = 1, c1: float = 1e-4, c2: float = 0.9,
           max_linesearch: int = 20, energy_tol: float = 0.0, repair: bool = True,
           preconditioner: str = "laplacian") -> CCVTResult:
    """P-L-BFGS(M, T) with the graph-Laplacian preconditioner (Hateley, Wei & Chen 2015).

    As :func:`lbfgs`, with ``H_0 = P A_σ^{-1} P`` where ``A`` is the graph Laplacian of eq. (8)
    on the Voronoi adjacency (``a_ij = -mass(τ_ij ∪ τ_ji)``, ``a_ii = Σ_j |a_ij|``), shifted by
    ``σ diag(A)`` (σ = ``shift`` × mean cell area / R^2; the closed sphere makes A singular)
    and rebuilt every ``update_every`` iterations.

    Parameters
    ----------
    points, density, surface, radius, stop, rng, degree, progress, callback, checkpoint,
    checkpoint_every, checkpoint_seconds, resume, memory, c1, c2, max_linesearch, energy_tol,
    repair :
        As for :func:`lbfgs`.
    update_every : int
        T: iterations between rebuilds of the Laplacian and its solver.
    shift : float
        Relative shift of the Laplacian (see above).
    solver : {"amg", "splu", "jacobi", "ic0"}, optional
        Inner solver: pyamg smoothed-aggregation V-cycles (default when pyamg is installed),
        scipy's sparse LU, the diagonal, or the zero-fill incomplete Cholesky factorisation.
    cycles : int
        AMG V-cycles per application.
    preconditioner : {"laplacian", "hessian"}
        ``"hessian"``: ``H_0`` is the exact Hessian of the energy
        (:func:`sphcvt.sphere.hessian.energy_hessian`) made definite by a modified Cholesky
        factorisation (:class:`~sphcvt.optimize.preconditioners.HessianPreconditioner`),
        rebuilt every ``update_every`` iterations -- for comparison (an exact sparse
        factorisation of a 3n x 3n matrix: up to about 10^5 generators).

    Returns
    -------
    CCVTResult
        ``info["preconditioner"]`` has the solver, builds and seconds spent.
    """
    if preconditioner not in ("laplacian", "hessian"):
        raise InputError(f"preconditioner must be 'laplacian' or 'hessian', "
                         f"got {preconditioner!r}")
    return _quasi_newton("plbfgs", points, density, surface=surface, radius=radius, stop=stop,
                         rng=rng, degree=degree, progress=progress, callback=callback,
                         checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                         checkpoint_seconds=checkpoint_seconds, resume=resume, memory=memory,
                         h0=preconditioner,
                         update_every=update_every, shift=shift, solver=solver, cycles=cycles,
                         c1=c1, c2=c2, max_linesearch=max_linesearch, repair=repair,
                         energy_tol=energy_tol)


def _repair_option(common: dict, repair: bool) -> dict:
    """``{"repair": repair}`` for the sphere's evaluator (other evaluators keep no state)."""
    from ..surfaces import Sphere, resolve_surface

    from .._validate import as_flag

    repair = as_flag(repair, name="repair")
    surface = resolve_surface(common.get("surface"), common.get("radius", 1.0))
    return {"repair": repair} if isinstance(surface, Sphere) else {}
