"""MacQueen's method for CCVTs (Du, Gunzburger & Ju 2003, Algorithm 1), on any surface.

One sample ``y`` drawn by ρ at a time: its nearest generator ``z_i*`` moves to
``proj((j z_i* + y) / (j + 1))`` and its counter ``j`` grows by one, so every generator is the
(projected) running mean of the samples it has won.  The method is sequential by nature; the
samples are drawn in vectorised batches and the sequential sweep runs in a compiled kernel
(numba).  The nearest generator is found by a brute-force scan, O(n) per sample: fine for the
few hundred generators the method is used with (on the sphere ``|y - z|^2 = 2 R^2 - 2 y·z``,
so the largest dot product wins).  ``proj`` is the radial projection on the sphere and nothing
in a convex polygon (a running mean of points of a convex set stays in it); on other surfaces
the sweep keeps the unprojected means within a batch and projects the generators after it.

An "iteration" here is one batch of ``samples_per_iteration`` samples (default: n, one per
generator on average); the exact evaluation and the stopping rule run every ``eval_every``
iterations.  MacQueen's method converges very slowly, and its final energy depends on the start
(the paper, section 3.1).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numba import njit

from .._validate import check_memory, positive_float, positive_int, sphere_radius
from ..errors import InputError
from ._run import Run
from ._sampled import check_loop_options, check_sampling, sampled_loop
from .checkpoint import DEFAULT_CHECKPOINT_SECONDS
from .result import CCVTResult, StopRule

__all__ = ["macqueen", "macqueen_sweep"]


@njit(cache=True, nogil=True)
def _sweep(z: np.ndarray, j: np.ndarray, y: np.ndarray, radius: float,
           jmax: float) -> None:  # pragma: no cover - compiled
    """Sequential MacQueen updates of ``z`` (in place) for the samples ``y``, in order.

    ``radius > 0``: generators on the sphere of that radius (nearest by the largest dot
    product, radial projection after each update); ``radius = 0``: flat (nearest by the
    squared distance, no projection)."""
    k = z.shape[0]
    dim = z.shape[1]
    w = np.empty(dim)
    for s in range(y.shape[0]):
        best = -np.inf
        bi = 0
        for i in range(k):
            if radius > 0.0:
                d = 0.0
                for c in range(dim):
                    d += z[i, c] * y[s, c]
            else:
                d = 0.0
                for c in range(dim):
                    t = z[i, c] - y[s, c]
                    d -= t * t
            if d > best:
                best = d
                bi = i
        jj = j[bi]
        norm = 0.0
        for c in range(dim):
            w[c] = (jj * z[bi, c] + y[s, c]) / (jj + 1.0)
            norm += w[c] * w[c]
        norm = np.sqrt(norm)
        if radius > 0.0:
            if norm > 0.0:  # proj; the mean of two antipodal points keeps the generator
                for c in range(dim):
                    z[bi, c] = w[c] * radius / norm
        else:
            for c in range(dim):
                z[bi, c] = w[c]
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
        Sphere radius; 0 for flat (planar) generators: nearest by distance, no projection.
    max_count : float, optional
        Cap of the counters (None: Algorithm 1, no cap).
    """
    if not (isinstance(z, np.ndarray) and z.dtype == np.float64 and z.ndim == 2
            and z.shape[1] in (2, 3) and z.flags.c_contiguous and z.flags.writeable):
        raise TypeError("z must be a writeable C-contiguous (n, 3) or (n, 2) float64 array")
    if not (isinstance(counts, np.ndarray) and counts.dtype == np.float64
            and counts.shape == (len(z),) and counts.flags.writeable):
        raise TypeError("counts must be a writeable (n,) float64 array")
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    if samples.ndim != 2 or samples.shape[1] != z.shape[1]:
        raise ValueError(f"samples must have shape (m, {z.shape[1]}), got {samples.shape}")
    jmax = np.inf if max_count is None else positive_float(max_count, name="max_count")
    radius = 0.0 if radius == 0 else sphere_radius(radius)
    _sweep(z, counts, samples, radius, float(jmax))


def macqueen(points, density=None, *, surface=None, radius: float = 1.0,
             stop: StopRule | None = None, rng=0, degree: int | None = None, progress=None,
             callback: Callable | None = None, checkpoint=None, checkpoint_every: int = 10,
             checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS,
             resume: bool = False, samples_per_iteration: int | None = None,
             sampling: str = "auto", eval_every: int = 1, move_tol: float | None = None,
             max_count: float | None = None) -> CCVTResult:
    """Algorithm 1 of Du, Gunzburger & Ju (2003): MacQueen's method.

    Parameters
    ----------
    points : int or (n, dim) array_like of float
        Starting generators on the surface, or a count n: then a Monte Carlo set drawn by
        ``density`` with ``rng`` is the start.
    density : None, float, str, callable or Density, optional
        ρ; ``None`` means ρ = 1.
    surface : Surface, optional
        The surface (default ``Sphere(radius)``).
    radius : float, optional
        Sphere radius R (shorthand for ``surface=Sphere(radius)``).
    stop : StopRule, optional
        Tolerance on the exact residual criterion, and caps; ``max_evals`` counts exact
        evaluations (the start plus one per ``eval_every`` iterations).
    rng : numpy.random.Generator, int or None
        Random generator or seed for the Monte Carlo start and every sample.
    degree : int, optional
        Quadrature degree of the exact evaluations for a non-constant density.
    progress, callback
        As for :func:`sphcvt.optimize.lloyd.lloyd` (per exact evaluation).
    checkpoint, checkpoint_every, checkpoint_seconds, resume :
        Checkpoints at evaluated iterations (counters, sampler and random-generator state);
        a resumed run draws the same samples as an uninterrupted one.
    samples_per_iteration : int, optional
        Samples per iteration (default n).
    sampling : {"auto", "uniform", "procedure1"}, optional
        Proposal of the rejection sampler (``"procedure1"`` on the sphere only).
    eval_every : int, optional
        Exact evaluation every this many iterations.
    move_tol : float, optional
        Stop when the RMS generator move of an iteration, relative to the mean spacing
        ``sqrt(area / n)``, is below this.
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
        ``bound``, ``sampling`` and ``move_history``.
    """
    from ..surfaces import Polygon, Sphere, resolve_surface

    eval_every, move_tol = check_loop_options(eval_every, move_tol)
    jmax = np.inf if max_count is None else positive_float(max_count, name="max_count")
    if jmax < 1:
        raise InputError(f"max_count must be >= 1, got {max_count}")
    if samples_per_iteration is not None:
        samples_per_iteration = positive_int(samples_per_iteration, name="samples_per_iteration")
    sampling = check_sampling(sampling, surface, radius)
    if samples_per_iteration is not None:   # (the default, n, is the start's own size)
        dim = resolve_surface(surface, radius).dim
        check_memory(8 * dim * samples_per_iteration, name="samples_per_iteration",
                     what=f"{samples_per_iteration:,} samples per iteration")
    run = Run("macqueen", points, density, surface=surface, radius=radius, stop=stop, rng=rng,
              degree=degree, progress=progress, callback=callback, checkpoint=checkpoint,
              checkpoint_every=checkpoint_every, checkpoint_seconds=checkpoint_seconds,
              resume=resume, options={"samples_per_iteration": samples_per_iteration,
                                      "sampling": sampling, "eval_every": eval_every,
                                      "move_tol": move_tol, "max_count": max_count},
              accuracy=1e-3)  # MacQueen stalls a few percent above the CVT energy
    surf, n, rng = run.surface, run.n, run.rng
    m = n if samples_per_iteration is None else samples_per_iteration
    sampler = surf.sampler(run.rho, method=sampling)
    kernel_radius = surf.radius if isinstance(surf, Sphere) else 0.0
    project_after = not isinstance(surf, (Sphere, Polygon))
    j = np.ones(n)
    total = {"samples": 0}
    if run.resumed is not None:
        state, arrays = run.resumed
        j = np.array(arrays.get("counts", j), dtype=float)
        total["samples"] = int(state.get("samples", 0))
        if "sampler" in state:
            sampler.restore(state["sampler"])

    # the sweep costs n operations per sample: cut it into chunks of about 2e7 operations so
    # that Ctrl-C (handled between compiled calls) is never more than a few tens of ms away
    chunk = max(1, int(2e7 // max(n, 1)))

    def step(z: np.ndarray) -> np.ndarray:
        y = sampler.sample(m, rng)
        total["samples"] += m
        out = np.array(z, dtype=np.float64, order="C", copy=True)
        for lo in range(0, m, chunk):
            _sweep(out, j, y[lo:lo + chunk], kernel_radius, jmax)
        return surf.project(out) if project_after else out

    def info() -> dict:
        return {"samples": total["samples"], "samples_per_iteration": m,
                "acceptance_rate": sampler.acceptance_rate, "bound": sampler.bound,
                "sampling": sampler.method, "eval_every": eval_every, "move_tol": move_tol,
                "max_count": max_count}

    def state():
        return ({"samples": total["samples"], "sampler": sampler.state()},
                {"counts": j.copy()})

    return sampled_loop(run, step, eval_every=eval_every, move_tol=move_tol, info=info,
                        state=state)
