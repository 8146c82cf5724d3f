"""Probabilistic Lloyd's method for CCVTs (Du, Gunzburger & Ju 2003, Algorithm 3), on any surface.

Every iteration draws ``q`` points ``y_r`` by ρ (rejection sampling, the paper's Procedure 1 or
an exact uniform proposal), gives each to its nearest generator (a KD-tree query: the
Euclidean nearest generator is the one whose restricted Voronoi cell holds the point), and
moves every generator ``z_i`` that received a non-empty set ``W_i`` with average ``y_i^*`` to ::

    z_i <- proj( ((α1 j_i + β1) z_i + (α2 j_i + β2) y_i^*) / (j_i + 1) ),   j_i <- j_i + 1,

``proj`` the surface's projection (``R x / |x|`` on the sphere), with α1 + α2 = 1,
β1 + β2 = 1, α2 > 0, β2 > 0.  The paper's choice
α1 = β1 = 0 (the default) gives ``z_i <- proj(y_i^*)``: Lloyd's method with the centroids
estimated by sampling.  The positions then converge only to within the sampling error, which
shrinks like ``1 / sqrt(q / n)`` (samples per cell); ``move_tol`` stops the iteration once the
generators move by about that much per iteration.  No Voronoi diagram is needed to move the
points; the current generators are evaluated exactly (one diagram) every ``eval_every``
iterations and at the end, so energy and residuals in the result are exact.
"""

from __future__ import annotations

import numbers
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from .._validate import check_memory, positive_int
from ..errors import InputError
from ._run import Run, check_generator_count
from ._sampled import check_loop_options, check_sampling, sampled_loop
from .checkpoint import DEFAULT_CHECKPOINT_SECONDS
from .result import CCVTResult, StopRule

__all__ = ["probabilistic_lloyd", "relaxation_weights"]

#: default number of samples per generator and iteration (q = SAMPLES_PER_CELL * n)
SAMPLES_PER_CELL = 100

_QUERY_CHUNK = 1 << 18  # samples per KD-tree query


def relaxation_weights(alpha1: float | None, alpha2: float | None, beta1: float | None,
                       beta2: float | None) -> tuple[float, float, float, float]:
    """Complete and check Algorithm 3's constants: α1 + α2 = 1, β1 + β2 = 1, α2 > 0, β2 > 0.

    Either member of a pair may be ``None`` (then it is ``1 -`` the other); both ``None`` means
    the paper's choice (α1, α2) = (0, 1), and likewise for β.
    """
    def pair(a, b, na, nb):
        for v, nm in ((a, na), (b, nb)):
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float, np.floating,
                                                                            np.integer))):
                raise TypeError(f"{nm} must be a real number, got {type(v).__name__}")
            if v is not None and not np.isfinite(v):
                raise InputError(f"{nm} must be finite, got {v}")
        if a is None and b is None:
            a, b = 0.0, 1.0
        elif a is None:
            a = 1.0 - float(b)
        elif b is None:
            b = 1.0 - float(a)
        a, b = float(a), float(b)
        if abs(a + b - 1.0) > 1e-12:
            raise InputError(f"{na} + {nb} must be 1, got {na} = {a}, {nb} = {b}")
        if b <= 0:
            raise InputError(f"{nb} must be > 0 (i.e. {na} < 1), got {nb} = {b}")
        return a, b

    a1, a2 = pair(alpha1, alpha2, "alpha1", "alpha2")
    b1, b2 = pair(beta1, beta2, "beta1", "beta2")
    return a1, a2, b1, b2


def probabilistic_lloyd(points, density=None, *, surface=None, radius: float = 1.0,
                        stop: StopRule | None = None, rng=0, degree: int | None = None,
                        progress=None, callback: Callable | None = None, checkpoint=None,
                        checkpoint_every: int = 10,
                        checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS,
                        resume: bool = False, q: int | None = None,
                        alpha1: float | None = 0.0, alpha2: float | None = None,
                        beta1: float | None = 0.0, beta2: float | None = None,
                        sampling: str = "auto", eval_every: int = 1,
                        move_tol: float | None = None) -> CCVTResult:
    """Algorithm 3 of Du, Gunzburger & Ju (2003): probabilistic Lloyd.

    Parameters
    ----------
    points : int or (n, 3) array_like of float
        Starting generators on the surface, or a count n: then a Monte Carlo set drawn by
        ``density`` with ``rng`` is the start.
    density : None, float, str, callable or Density, optional
        ρ; ``None`` means ρ = 1.
    surface : Surface, optional
        The surface (default ``Sphere(radius)``).
    radius : float, optional
        Sphere radius R (shorthand for ``surface=Sphere(radius)``).
    stop : StopRule, optional
        Tolerance on the exact residual criterion, and caps.  ``max_evals`` counts exact
        evaluations (one per ``eval_every`` iterations, plus the start).  Sampling noise keeps
        the residuals at roughly ``0.4 / sqrt(q / n)``, so a small ``tol`` is only reached with
        a large ``q``; use ``move_tol`` or the caps to end a run.
    rng : numpy.random.Generator or int, optional
        Random generator or seed for the Monte Carlo start and every sample.
    degree : int, optional
        Quadrature degree of the exact evaluations for a non-constant density.
    progress, callback
        As for :func:`sphcvt.optimize.lloyd.lloyd` (per exact evaluation).
    q : int, optional
        Samples per iteration (default ``100 * n``).
    alpha1, alpha2, beta1, beta2 : float, optional
        Algorithm 3's constants (α1 + α2 = 1, β1 + β2 = 1, α2 > 0, β2 > 0); the default is the
        paper's α1 = β1 = 0.  Negative α1, β1 under-relax.
    sampling : {"auto", "uniform", "procedure1"}, optional
        Proposal of the rejection sampler (see :mod:`sphcvt.sampling`; ``"procedure1"`` on
        the sphere only).
    eval_every : int, optional
        Exact evaluation every this many iterations.
    checkpoint, checkpoint_every, checkpoint_seconds, resume :
        Checkpoints at evaluated iterations (counters, sampler and random-generator state);
        a resumed run draws the same samples as an uninterrupted one.
    move_tol : float, optional
        Stop when the RMS generator move of an iteration, relative to the mean spacing
        ``sqrt(area / n)``, is below this.  With α1 = β1 = 0 the moves settle within a few
        iterations at a noise floor of about ``0.5 / sqrt(q / n)`` (measured for n = 64 and
        256), while Lloyd's slow modes still lower the energy for a hundred iterations or more:
        a ``move_tol`` above the floor ends the run early, one below it never triggers.

    Returns
    -------
    CCVTResult
        ``info`` has ``q``, ``alpha1``, ``alpha2``, ``beta1``, ``beta2``, ``samples`` (total
        drawn), ``acceptance_rate`` and ``bound`` of the sampler, ``empty_cells`` (cells that
        received no sample, summed over iterations) and ``move_history``.
    """
    a1, a2, b1, b2 = relaxation_weights(alpha1, alpha2, beta1, beta2)
    eval_every, move_tol = check_loop_options(eval_every, move_tol)
    if q is not None:
        q = positive_int(q, name="q")
    n_start = int(points) if isinstance(points, numbers.Integral) else len(points)
    noise = 0.4 / np.sqrt((SAMPLES_PER_CELL * n_start if q is None else q) / max(n_start, 1))
    sampling = check_sampling(sampling, surface, radius)
    from ..surfaces import resolve_surface

    if isinstance(points, numbers.Integral) and not isinstance(points, bool):
        check_generator_count(n_start, name="points")   # before its default q is weighed
    # every iteration's samples and the index of their nearest generator
    per_sample = 8 * (resolve_surface(surface, radius).dim + 1)
    if q is not None:
        check_memory(per_sample * q, name="q", what=f"q = {q:,} samples per iteration")
    elif n_start > 0:
        check_memory(per_sample * SAMPLES_PER_CELL * n_start, name="points",
                     what=f"the default q = {SAMPLES_PER_CELL} n = "
                          f"{SAMPLES_PER_CELL * n_start:,} samples per iteration (pass a "
                          "smaller q)")
    run = Run("plloyd", points, density, surface=surface, radius=radius, stop=stop, rng=rng,
              degree=degree, progress=progress, callback=callback, checkpoint=checkpoint,
              checkpoint_every=checkpoint_every, checkpoint_seconds=checkpoint_seconds,
              resume=resume, options={"q": q, "alpha1": a1, "alpha2": a2, "beta1": b1,
                                      "beta2": b2, "sampling": sampling,
                                      "eval_every": eval_every, "move_tol": move_tol},
              accuracy=noise)
    surf, n, rng = run.surface, run.n, run.rng
    q = SAMPLES_PER_CELL * n if q is None else q
    sampler = surf.sampler(run.rho, method=sampling)
    j = np.ones(n)
    stats = {"samples": 0, "empty_cells": 0}
    if run.resumed is not None:
        state, arrays = run.resumed
        j = np.array(arrays.get("counts", j), dtype=float)
        stats.update(state.get("stats", {}))
        if "sampler" in state:
            sampler.restore(state["sampler"])
    dim = surf.dim

    def step(z: np.ndarray) -> np.ndarray:
        y = sampler.sample(q, rng)
        stats["samples"] += q
        tree = cKDTree(z)
        # queried in chunks: Ctrl-C is handled between them, not after all q samples
        owner = np.concatenate([tree.query(y[lo:lo + _QUERY_CHUNK])[1]
                                for lo in range(0, len(y), _QUERY_CHUNK)])
        count = np.bincount(owner, minlength=n).astype(float)
        sums = np.stack([np.bincount(owner, weights=y[:, c], minlength=n) for c in range(dim)],
                        1)
        hit = count > 0
        stats["empty_cells"] += int(n - hit.sum())
        ybar = sums[hit] / count[hit, None]
        jh = j[hit]
        new = ((a1 * jh + b1)[:, None] * z[hit] + (a2 * jh + b2)[:, None] * ybar) / (jh + 1)[:, None]
        out = z.copy()
        moved = surf.project(new)
        ok = np.isfinite(moved).all(axis=1)
        zh = z[hit]
        zh[ok] = moved[ok]
        out[hit] = zh
        j[hit] += 1.0
        return out

    def info() -> dict:
        return {"q": q, "alpha1": a1, "alpha2": a2, "beta1": b1, "beta2": b2,
                "samples": stats["samples"], "empty_cells": stats["empty_cells"],
                "acceptance_rate": sampler.acceptance_rate, "bound": sampler.bound,
                "sampling": sampler.method, "eval_every": eval_every, "move_tol": move_tol}

    def state():
        return {"stats": dict(stats), "sampler": sampler.state()}, {"counts": j.copy()}

    return sampled_loop(run, step, eval_every=eval_every, move_tol=move_tol, info=info,
                        state=state)
