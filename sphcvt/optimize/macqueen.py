"""MacQueen's method for CCVTs on the sphere (Du, Gunzburger & Ju 2003, Algorithm 1).

One sample ``y`` drawn by ρ at a time: its nearest generator ``z_i*`` moves to
``proj((j z_i* + y) / (j + 1))`` and its counter ``j`` grows by one, so every generator is the
(projected) running mean of the samples it has won.  The method is sequential by nature; the
samples are drawn in vectorised batches and the sequential sweep runs in a compiled kernel
(numba).  The nearest generator is found by a
brute-force scan (on the sphere ``|y - z|^2 = 2 R^2 - 2 y·z``, so the largest dot product
wins), O(n) per sample: fine for the few hundred generators the method is used with.

An "iteration" here is one batch of ``samples_per_iteration`` samples (default: n, one per
generator on average); the exact evaluation and the stopping rule run every ``eval_every``
iterations.  MacQueen's method converges very slowly, and its final energy depends on the start
(the paper, section 3.1).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numba import njit

from .._validate import positive_float, positive_int
from ..sphere.sampling import DensitySampler
from ._sampled import check_loop_options, sampled_loop
from ._setup import check_common, prepare
from .result import CCVTResult, StopRule

__all__ = ["macqueen", "macqueen_sweep"]


@njit(cache=True, nogil=True)
def _sweep(z: np.ndarray, j: np.ndarray, y: np.ndarray, radius: float,
                  jmax: float) -> None:
    """Sequential MacQueen updates of ``z`` (in place) for the samples ``y``, in order."""
    k = z.shape[0]
    for s in range(y.shape[0]):
        y0, y1, y2 = y[s, 0], y[s, 1], y[s, 2]
        best = -np.inf
        bi = 0
        for i in range(k):
            d = z[i, 0] * y0 + z[i, 1] * y1 + z[i, 2] * y2
            if d > best:
                best = d
                bi = i
        jj = j[bi]
        w0 = (jj * z[bi, 0] + y0) / (jj + 1.0)
        w1 = (jj * z[bi, 1] + y1) / (jj + 1.0)
        w2 = (jj * z[bi, 2] + y2) / (jj + 1.0)
        norm = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        if norm > 0.0:  # proj; the mean of two antipodal points keeps the generator
            z[bi, 0] = w0 * radius / norm
            z[bi, 1] = w1 * radius / norm
            z[bi, 2] = w2 * radius / norm
        j[bi] = min(jj + 1.0, jmax)


def macqueen_sweep(z: np.ndarray, counts: np.ndarray, samples: np.ndarray, *,
                   radius: float = 1.0, max_count: float | None = None) -> None:
    """Apply MacQueen updates for ``samples`` in order, modifying ``z`` and ``counts`` in place.

    Parameters
    ----------
    z : (n, 3) ndarray of float64, C-contiguous
        Generators on the sphere of ``radius`` (updated).
    counts : (n,) ndarray of float64
        The counters ``j_i`` (updated).
    samples : (m, 3) ndarray of float64
        Samples on the sphere, processed in row order.
    radius : float
        Sphere radius.
    max_count : float, optional
        Cap of the counters (None: Algorithm 1, no cap).
    """
    if not (isinstance(z, np.ndarray) and z.dtype == np.float64 and z.ndim == 2
            and z.shape[1] == 3 and z.flags.c_contiguous and z.flags.writeable):
        raise TypeError("z must be a writeable C-contiguous (n, 3) float64 array")
    if not (isinstance(counts, np.ndarray) and counts.dtype == np.float64
            and counts.shape == (len(z),) and counts.flags.writeable):
        raise TypeError("counts must be a writeable (n,) float64 array")
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    if samples.ndim != 2 or samples.shape[1] != 3:
        raise ValueError(f"samples must have shape (m, 3), got {samples.shape}")
    jmax = np.inf if max_count is None else positive_float(max_count, name="max_count")
    _sweep(z, counts, samples, positive_float(radius, name="radius"), float(jmax))


def macqueen(points, density=None, *, radius: float = 1.0, stop: StopRule | None = None,
             rng=0, degree: int | None = None, progress=None, callback: Callable | None = None,
             samples_per_iteration: int | None = None, sampling: str = "auto",
             eval_every: int = 1, move_tol: float | None = None,
             max_count: float | None = None) -> CCVTResult:
    """Algorithm 1 of Du, Gunzburger & Ju (2003): MacQueen's method on the sphere.

    Parameters
    ----------
    points : int or (n, 3) array_like of float
        Starting generators on the sphere of ``radius``, or a count ``n >= 4``: then a Monte
        Carlo set drawn by ``density`` with ``rng`` is the start.
    density : None, float, str, callable or Density, optional
        ρ; ``None`` means ρ = 1.
    radius : float, optional
        Sphere radius R.
    stop : StopRule, optional
        Tolerance on the exact residual criterion, and caps; ``max_evals`` counts exact
        evaluations (the start plus one per ``eval_every`` iterations).
    rng : numpy.random.Generator or int, optional
        Random generator or seed for the Monte Carlo start and every sample.
    degree : int, optional
        Quadrature degree of the exact evaluations for a non-constant density.
    progress, callback
        As for :func:`sphcvt.optimize.lloyd.lloyd` (per exact evaluation).
    samples_per_iteration : int, optional
        Samples per iteration (default n).
    sampling : {"auto", "uniform", "procedure1"}, optional
        Proposal of the rejection sampler.
    eval_every : int, optional
        Exact evaluation every this many iterations.
    move_tol : float, optional
        Stop when the RMS generator move of an iteration, relative to the mean spacing
        ``sqrt(4 pi R^2 / n)``, is below this.
    max_count : float, optional
        *Not in the paper.*  Cap the counters ``j_i`` at this value, so that the step
        ``1 / (j_i + 1)`` stops shrinking and old samples are forgotten geometrically (a
        constant-gain stochastic approximation).  ``None`` (the default) is Algorithm 1 as
        published, whose ``1 / j`` gain makes the slow modes of the Lloyd map (contraction
        ``1 - mu`` with ``mu`` ~ 0.01 for a few hundred generators) decay only like ``j^-mu``:
        that is why MacQueen's method stalls a few percent above the CVT energy.

    Returns
    -------
    CCVTResult
        ``info`` has ``samples`` (total), ``samples_per_iteration``, ``acceptance_rate``,
        ``bound``, ``compiled`` (whether the numba kernel ran) and ``move_history``.
    """
    stop, degree = check_common(stop, degree, progress, callback)
    z, rho, rng, radius = prepare(points, density, radius=radius, rng=rng)
    n = len(z)
    m = n if samples_per_iteration is None else positive_int(
        samples_per_iteration, name="samples_per_iteration")
    eval_every, move_tol = check_loop_options(eval_every, move_tol)
    jmax = np.inf if max_count is None else positive_float(max_count, name="max_count")
    if jmax < 1:
        raise ValueError(f"max_count must be >= 1, got {max_count}")
    sampler = DensitySampler(rho, radius=radius, method=sampling)
    j = np.ones(n)
    total = {"samples": 0}

    def step(z: np.ndarray) -> np.ndarray:
        y = sampler.sample(m, rng)
        total["samples"] += m
        out = np.array(z, dtype=np.float64, order="C", copy=True)
        _sweep(out, j, y, radius, jmax)
        return out

    def info() -> dict:
        return {"samples": total["samples"], "samples_per_iteration": m,
                "acceptance_rate": sampler.acceptance_rate, "bound": sampler.bound,
                "sampling": sampler.method,
                "eval_every": eval_every, "move_tol": move_tol, "degree": degree,
                "max_count": max_count}

    return sampled_loop("macqueen", step, z, rho, radius=radius, stop=stop, degree=degree,
                        progress=progress, callback=callback, eval_every=eval_every,
                        move_tol=move_tol, info=info)
