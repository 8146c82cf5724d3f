"""Centroids of cells: the weighted mean (Algorithm 2, eq. (27)) and the geodesic centroid by
descent (Algorithm 3, step (ii), §5.1).

The geodesic centroid of cell k minimises F_k(Y) = Σ_v w_vk d(Y, X_v)^p (p = 2: the K-means
functional (3); p = 1 the median-type cost the paper writes in (5) and Algorithm 4).  Each
evaluation is one march from Y stopped when the cell is covered, and its gradient -- the
discrete version of the paper's δ_k = Σ ρ d n_Y -- comes from the reverse sweep through the
march (:func:`sphcvt.geodesic._fmm.cell_objective`).  The step is a quasi-Newton step (inverse
Hessian started at g(Y)⁻¹ / (2 M_k), exact for a constant metric) with backtracking on
F_k, iterated until the step is shorter than ``tol`` (the paper's |α_k| < ε_c).
"""

from __future__ import annotations

import numbers

import numpy as np

from ..errors import InputError
from .cells import Partition
from .eikonal import EikonalSolver
from .hamiltonians import Riemannian

__all__ = ["mean_centroids", "geodesic_centroid", "geodesic_centroids", "check_power",
           "MAX_POWER"]

#: the largest exponent p of the centroid cost d^p.  p = 2 is the CVT (the K-means functional
#: (3)), p = 1 the median-type cost of (5).  The descent (its first step scaled by the Hessian
#: of M d^p) is checked up to p = 10; as p grows the cost tends to the minimax centre's, a few
#: farthest nodes carry all of F and d^p leaves double precision (1e6 overflowed at once)
MAX_POWER = 16.0


def check_power(power) -> float:
    """``power`` as the exponent of the centroid cost: a real number in [1, MAX_POWER]
    (below 1, d^p is concave in d and the centroid step is no descent; NaN, inf, strings are
    refused), or raise naming ``power``."""
    if isinstance(power, bool) or not isinstance(power, numbers.Real):
        raise TypeError(f"power must be a real number in [1, {MAX_POWER:g}], got "
                        f"{type(power).__name__} {power!r}")
    p = float(power)
    if not (1.0 <= p <= MAX_POWER):
        raise InputError(f"power must lie in [1, {MAX_POWER:g}] (the exponent p of the "
                         f"centroid cost d^p: 2 for the CVT, 1 for the median), got {p}")
    return p


def mean_centroids(solver: EikonalSolver, part: Partition, generators: np.ndarray) -> np.ndarray:
    """Σ_v w_vk X_v / Σ_v w_vk per cell (nearest periodic images relative to the generator),
    moved to the closest point of the mesh when it falls outside (in a hole, beyond a
    re-entrant corner; on 3-d meshes always projected onto the mesh).  Empty cells keep their
    generator.

    The closest point is the constrained centroid: Σ_v w_vk |X_v - Y|² = M_k |Y - c_k|² + const
    is least over the domain at the point of the domain closest to the mean c_k, so the
    returned generators are the points the next solve uses (not means in a hole, snapped to
    the mesh by the solver while the cells belong to the snapped points)."""
    m = solver.mesh
    out = np.array(generators, dtype=float, copy=True)
    nodes, labs, w = part.entries()
    M = part.masses
    full = M > 0
    d = np.empty((m.dim, len(nodes)))
    for j in range(m.dim):   # column by column: 1-d gathers are several times faster
        d[j] = m.points[:, j][nodes] - out[:, j][labs]
    d = m.min_image(d.T)
    for j in range(m.dim):
        S = np.bincount(labs, w * d[:, j], minlength=part.K)[:part.K]
        out[full, j] += S[full] / M[full]
    _, _, p, _ = m.locate(out)   # wrapped when inside, else the closest point of the mesh
    return p


def _inverse_metric(solver: EikonalSolver, y: np.ndarray) -> np.ndarray:
    h = solver.hamiltonian
    parts = getattr(h, "parts", (h,))
    for p in parts:
        if isinstance(p, Riemannian):
            return np.linalg.inv(p.tensors(y[None])[0])
    return np.eye(len(y))


def geodesic_centroid(solver: EikonalSolver, nodes: np.ndarray, weights: np.ndarray,
                      start: np.ndarray, *, power: float = 2.0, tol: float,
                      max_steps: int = 30) -> tuple[np.ndarray, float, int]:
    """Minimise F(Y) = Σ weights d(Y, X_nodes)^power from ``start``.

    Returns (Y, F(Y), evaluations).
    """
    power = check_power(power)
    m = solver.mesh
    M = float(weights.sum())
    y = np.asarray(start, float)
    F, g, y, _ = solver.objective(y, nodes, weights, power=power)
    evals = 1
    if not np.isfinite(F) or M <= 0:
        return y, F, evals
    if m.dim == 2:
        # 1 / the Hessian of M |Y - c|^p at the p-mean distance d = (F / M)^(1/p):
        # 1 / (2 M) for p = 2, d / M = F / M² for p = 1 (tangential), d^(2-p) / (p (p-1) M)
        scale = 1.0 / (2.0 * M) if power == 2.0 else (
            (F / M) ** ((2.0 - power) / power) / (max(power * (power - 1.0), power) * M))
        Hinv = _inverse_metric(solver, y) * scale
    else:
        Hinv = np.eye(3) / (2.0 * M)
    for _ in range(max_steps):
        p = -Hinv @ g
        slope = float(g @ p)
        if slope >= 0:   # not a descent direction: restart from the scaled gradient
            Hinv = np.eye(len(y)) * (1.0 / (2.0 * M))
            p = -Hinv @ g
            slope = float(g @ p)
        t = 1.0
        accepted = False
        best = None
        while t > 1e-4:
            yt = y + t * p
            Ft, gt, yt_loc, _ = solver.objective(yt, nodes, weights, power=power)
            evals += 1
            if Ft <= F + 1e-4 * t * slope:
                accepted = True
                break
            if Ft < F and (best is None or Ft < best[0]):
                best = (Ft, gt, yt_loc)
            t *= 0.5
        if not accepted:
            # the discrete F is only piecewise smooth (the source's triangle changes): take the
            # best decrease seen, if any, before giving up
            if best is None:
                break
            Ft, gt, yt_loc = best
        s = m.min_image(yt_loc - y) if m.dim == 2 else yt_loc - y
        dg = gt - g
        sy = float(s @ dg)
        if m.dim == 2 and sy > 1e-300:   # BFGS update of the inverse Hessian
            rho = 1.0 / sy
            I = np.eye(2)
            Hinv = (I - rho * np.outer(s, dg)) @ Hinv @ (I - rho * np.outer(dg, s)) \
                + rho * np.outer(s, s)
        y, F, g = yt_loc, Ft, gt
        if np.linalg.norm(s) < tol:
            break
    return y, F, evals


def geodesic_centroids(solver: EikonalSolver, part: Partition, generators: np.ndarray, *,
                       power: float = 2.0, tol: float, threads: int | None = None
                       ) -> tuple[np.ndarray, int]:
    """:func:`geodesic_centroid` of every cell, started at its generator or at the cell's mean,
    whichever costs less.  Cells are independent: they run on ``threads`` threads (default: up
    to the number of CPUs, at most 4; the compiled kernels release the GIL), each with its own
    solver buffers, so the result does not depend on the thread count.  Returns the new
    generators and the number of marches."""
    import os
    from concurrent.futures import ThreadPoolExecutor

    power = check_power(power)
    out = np.array(generators, dtype=float, copy=True)
    means = mean_centroids(solver, part, generators)
    cells = part.cells()
    todo = [k for k, (nodes, w) in enumerate(cells) if len(nodes) and w.sum() > 0]
    nthreads = min(4, os.cpu_count() or 1) if threads is None else max(1, int(threads))
    nthreads = min(nthreads, max(1, len(todo)))
    solver.mesh._point_locator()   # build the shared point locator before the threads use it
    if solver.mesh.dim == 2:
        solver.mesh.boundary_distance   # and the boundary distances of the source values

    def work(s: EikonalSolver, ks) -> int:
        evals = 0
        for k in ks:
            nodes, w = cells[k]
            start = generators[k]
            F0 = s.objective(start, nodes, w, power=power)[0]
            F1 = s.objective(means[k], nodes, w, power=power)[0]
            evals += 2
            if F1 < F0:
                start = means[k]
            out[k], _, e = geodesic_centroid(s, nodes, w, start, power=power, tol=tol)
            evals += e
        return evals

    if nthreads == 1:
        return out, work(solver, todo)
    solvers = [solver] + [solver.clone() for _ in range(nthreads - 1)]
    chunks = [todo[i::nthreads] for i in range(nthreads)]
    with ThreadPoolExecutor(nthreads) as pool:
        evals = sum(pool.map(work, solvers, chunks))
    return out, evals
