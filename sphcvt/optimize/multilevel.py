"""Multilevel (grid-cascading) CCVT: coarse CVT -> refine (about 4x) -> optimise, repeated.

Hateley, Wei & Chen (2015, §6) optimise on a coarse grid with a relaxed tolerance, refine so that
every cell keeps roughly the same share of the energy, and use the refined set as the initial
guess on the fine grid; they suggest cascading over more grids.  On the sphere the refinement
adds one generator per Delaunay edge: the (projected) midpoint of the edge (``refine="delaunay"``,
which maps the icosahedral grid of level L exactly onto level L + 1 and turns n generators into
4n - 6), or the midpoint of the dual Voronoi edge (``refine="voronoi"``, Hateley's choice).  In
a converged CVT the Voronoi edge bisects the Delaunay edge, so both are close; each old cell is
split into four of about a quarter of its mass, and the energy of the refined set is about a
quarter of the coarse one (the optimal energy scales as ``N^{-1}`` in two dimensions).
"""

from __future__ import annotations

import numbers
import time
from typing import Callable

import numpy as np

from .._validate import positive_float, positive_int
from ..errors import InputError
from ..sphere.repair import Evaluator
from ._setup import check_common, prepare
from ._riemann import check_checkpoint_args
from .checkpoint import CheckpointTarget, load_checkpoint
from .result import CCVTResult, StopRule

__all__ = ["multilevel", "refine", "coarse_count", "auto_levels"]

REFINEMENTS = ("delaunay", "voronoi")

#: smallest coarsest level chosen by :func:`auto_levels`, for constant and variable densities
AUTO_COARSE_MIN = {"constant": 12, "variable": 2000}

#: relative deviation of the cascade's final count from the requested one that
#: :func:`auto_levels` accepts
AUTO_COUNT_RTOL = 0.01


def coarse_count(n: int, levels: int) -> int:
    """The coarse generator count whose ``levels`` refinements give about ``n`` (exact for
    ``n = 4^levels (n0 - 2) + 2``, e.g. the icosahedral counts)."""
    n = positive_int(n, name="n", minimum=4)
    levels = positive_int(levels, name="levels", minimum=0)
    return max(12, int(round((n - 2) / 4**levels)) + 2)


def auto_levels(n: int, *, constant: bool = True) -> int:
    """The deepest cascade that starts from a small coarse grid and ends near ``n`` generators.

    The coarsest level has ``n0 = coarse_count(n, L)`` generators and the cascade ends with
    ``4^L (n0 - 2) + 2``.  Chosen: the largest L with ``n0 >=`` :data:`AUTO_COARSE_MIN` and a
    final count within :data:`AUTO_COUNT_RTOL` (1 %) of ``n`` (L = 0, a single level, when
    none qualifies).  For constant density the floor is 12: a coarse CVT of a dozen or a few
    dozen Monte Carlo generators has few defects, midpoint refinement keeps them as isolated
    cells, and every finer level then starts nearly converged (for the icosahedral counts
    ``10 * 4^k + 2`` the coarse set converges to the icosahedron and the cascade is exact).
    A variable density needs a coarse grid that resolves it, so its floor is 2000 generators
    (a heuristic: under the 30/120 km density of ``validation/bench_ccvt.py`` coarse levels
    of a few dozen cells could not reach their tolerance, and 400-650-cell starts were no
    cheaper than 2000+-cell ones: 564 vs 534 evaluations at 10,242, 888 vs 919 at 100,000).

    Parameters
    ----------
    n : int
        Requested final generator count.
    constant : bool
        Whether the density is constant.

    Returns
    -------
    int
        Number of refinements, >= 0.
    """
    n = positive_int(n, name="n", minimum=4)
    floor = AUTO_COARSE_MIN["constant" if constant else "variable"]
    best = 0
    levels = 1
    while (n - 2) / 4**levels + 2 >= floor - 0.5:
        n0 = coarse_count(n, levels)
        final = 4**levels * (n0 - 2) + 2
        if n0 >= floor and abs(final - n) <= AUTO_COUNT_RTOL * n:
            best = levels
        levels += 1
    return best


def refine(points, *, radius: float = 1.0, method: str = "delaunay", evaluation=None
           ) -> np.ndarray:
    """Refine a generator set about 4x: add one generator per Delaunay (= Voronoi) edge.

    Parameters
    ----------
    points : (n, 3) array_like of float
        Generators on the sphere of ``radius`` (typically a CVT).
    radius : float
        Sphere radius.
    method : {"delaunay", "voronoi"}
        New generators at the projected midpoints of the Delaunay edges (``z_i + z_j``
        normalised) or of the Voronoi edges (the two Voronoi vertices' sum normalised).
    evaluation : FastEvaluation, optional
        An evaluation of exactly these points (reused for its triangulation).

    Returns
    -------
    (n + ne, 3) ndarray of float
        The old generators followed by the new ones; ``ne = 3n - 6``.
    """
    if method not in REFINEMENTS:
        raise InputError(f"refine must be one of {REFINEMENTS}, got {method!r}")
    radius = positive_float(radius, name="radius")
    from ..sphere.voronoi import validate_sphere_points

    z = validate_sphere_points(points, radius=radius, check_duplicates=False)
    if evaluation is None or getattr(evaluation, "triangulation", None) is None:
        evaluation = Evaluator(None, radius=radius).evaluate(z)
    edges = evaluation.edges
    if method == "delaunay":
        mid = z[edges[:, 0]] + z[edges[:, 1]]
    else:
        tr = evaluation.triangulation
        u = z / radius
        tri = tr.triangles
        a, b, c = u[tri[:, 0]], u[tri[:, 1]], u[tri[:, 2]]
        v = np.cross(b - a, c - a)
        v /= np.linalg.norm(v, axis=1)[:, None]
        # the two triangles of each edge: recover them from the adjacency
        from ..sphere.repair import _edges

        e4 = _edges(tr.triangles, tr.neighbors)
        mid = v[e4[:, 0]] + v[e4[:, 1]]
        bad = np.einsum("ij,ij->i", mid, mid) < 1e-24
        mid[bad] = (z[edges[bad, 0]] + z[edges[bad, 1]]) / radius
    mid *= (radius / np.linalg.norm(mid, axis=1))[:, None]
    return np.concatenate([z, mid])


def multilevel(points, density=None, *, radius: float = 1.0, stop: StopRule | None = None,
               rng=0, degree: int | None = None, progress=None, callback: Callable | None = None,
               checkpoint=None, checkpoint_every: int = 10, resume: bool = False,
               levels: int | None = None, optimizer: str = "plbfgs",
               coarse_optimizer: str | None = None, coarse_tol: float = 1e-4,
               refine_method: str = "delaunay", optimizer_options: dict | None = None,
               coarse_budget: float = 0.5, coarse_max_evals: int = 2000,
               method: str | None = None) -> CCVTResult:
    """Grid-cascading CCVT: optimise, refine about 4x, optimise again, ``levels`` times.

    Parameters
    ----------
    points : int or (n, 3) array_like of float
        An int is the *final* generator count n: the coarse grid has
        :func:`coarse_count` ``(n, levels)`` Monte Carlo generators drawn by ``density``
        (the final count is ``4^levels (n0 - 2) + 2``, exactly n for icosahedral counts).
        An array is the coarse starting set.
    density, radius, stop, rng, degree, progress, callback :
        As for the other optimizers.  ``stop`` applies to the finest level (its
        ``max_evals`` caps the evaluations of all levels together); coarse levels stop at
        ``coarse_tol`` on the same criterion.
    checkpoint, checkpoint_every, resume :
        Checkpointing of the level in progress (the file also records the level); resuming
        skips finished levels and continues the level in progress exactly.
    levels : int, optional
        Number of refinements (0: a single-level run of ``optimizer``).  Default: with an int
        ``points``, :func:`auto_levels` (the deepest cascade from a coarse level of at least
        12 generators for constant density, 2000 otherwise, that ends within 1 % of n); with
        an array, 2.
    optimizer : str
        Optimizer of every level (a name of :data:`sphcvt.optimize.METHODS`, not
        ``"multilevel"``).
    coarse_optimizer : str, optional
        Optimizer of the coarse levels (default ``optimizer``).
    coarse_tol : float
        Tolerance of the coarse levels.
    refine_method : {"delaunay", "voronoi"}
        See :func:`refine`.
    optimizer_options : dict, optional
        Extra keyword options of ``optimizer`` (e.g. ``{"memory": 7}``), passed to every
        level.
    coarse_budget : float
        Each coarse level may spend at most this fraction of the evaluations left, so the
        cascade always reaches the finest level.
    coarse_max_evals : int
        A further cap on the evaluations of each coarse level (a tiny coarse level that
        cannot reach ``coarse_tol`` -- e.g. a few dozen cells under a steep density -- should
        not use the budget of the fine one).
    method : str, optional
        Alias of ``optimizer`` (``run("multilevel", ...)`` cannot pass a ``method=``
        keyword, so ``optimizer`` is the documented name).

    Returns
    -------
    CCVTResult
        The finest level's result (its energy, residual and time histories; times count from
        the start of the cascade); ``evaluations`` counts all levels, ``info["levels"]`` has
        one summary per level (n, evaluations, seconds, energies after refinement and after
        optimisation) and ``info["fine_equivalent_evaluations"]`` weighs each level's
        evaluations by its size relative to the finest.
    """
    from . import METHODS, get_method

    stop, degree = check_common(stop, degree, progress, callback)
    every = check_checkpoint_args(checkpoint, checkpoint_every, resume)
    coarse_max_evals = positive_int(coarse_max_evals, name="coarse_max_evals")
    coarse_tol = float(coarse_tol)
    if not np.isfinite(coarse_tol) or coarse_tol < 0:
        raise InputError(f"coarse_tol must be a finite number >= 0, got {coarse_tol}")
    if method is not None:
        optimizer = method
    coarse_budget = positive_float(coarse_budget, name="coarse_budget")
    if coarse_budget > 1:
        raise InputError(f"coarse_budget must be in (0, 1], got {coarse_budget}")
    method, coarse_method = optimizer, coarse_optimizer
    for label, name in (("optimizer", method), ("coarse_optimizer", coarse_method or method)):
        if name == "multilevel" or name not in METHODS:
            raise InputError(f"{label} must be one of "
                             f"{sorted(k for k in METHODS if k != 'multilevel')}, got {name!r}")
    if refine_method not in REFINEMENTS:
        raise InputError(f"refine_method must be one of {REFINEMENTS}, got {refine_method!r}")
    options = dict(optimizer_options or {})
    if not all(isinstance(k, str) for k in options):
        raise TypeError("optimizer_options must be a dict with str keys")
    radius = positive_float(radius, name="radius")
    count = isinstance(points, numbers.Integral) and not isinstance(points, bool)
    if levels is None:
        if count:
            from ..density import as_density

            levels = auto_levels(int(points), constant=as_density(density).is_constant)
        else:
            levels = 2
    levels = positive_int(levels, name="levels", minimum=0)
    start = coarse_count(int(points), levels) if count else points
    z, rho, rng, radius = prepare(start, density, radius=radius, rng=rng)
    coarse_method = coarse_method or method
    summaries: list[dict] = []
    first_level = 0
    ck_path = checkpoint
    if resume:
        meta, arrays = load_checkpoint(ck_path)
        outer = meta.get("outer")
        if outer is None or outer.get("driver") != "multilevel":
            raise InputError(f"checkpoint {str(ck_path)!r} was not written by multilevel")
        if outer.get("levels") != levels:
            raise InputError(f"checkpoint {str(ck_path)!r} is for a different number of levels "
                             f"({outer.get('levels')}, now {levels})")
        first_level = int(outer["level"])
        summaries = list(outer["summaries"])
        z = np.array(arrays["outer_level_start"], dtype=float)
    used = sum(s["evaluations"] for s in summaries)
    res = None
    for level in range(first_level, levels + 1):
        fine = level == levels
        name = method if fine else coarse_method
        left = max(1, stop.max_evals - used)
        rule = StopRule(tol=stop.tol if fine else coarse_tol, criterion=stop.criterion,
                        max_evals=left if fine else max(1, min(coarse_max_evals,
                                                               int(coarse_budget * left))),
                        max_iter=stop.max_iter if fine else None)
        outer_state = {"driver": "multilevel", "levels": levels, "level": level,
                       "summaries": summaries}
        kwargs = dict(options)
        kwargs.update(radius=radius, stop=rule, rng=rng, degree=degree,
                      callback=callback if fine else None, progress=progress if fine else None)
        if ck_path is not None and name != "lloyd":
            kwargs.update(checkpoint=CheckpointTarget(ck_path, extra_state=outer_state,
                                                      extra_arrays={"level_start": z}),
                          checkpoint_every=every, resume=resume and level == first_level)
        res = get_method(name)(z, rho, **kwargs)
        used += res.evaluations
        summaries.append({"level": level, "n": len(z), "method": name,
                          "evaluations": res.evaluations, "iterations": res.iterations,
                          "seconds": res.seconds, "energy": res.energy, "r_rms": res.r_rms,
                          "r_max": res.r_max, "converged": res.converged,
                          "start_energy": float(res.energy_history[0])
                          if len(res.energy_history) else None})
        if fine:
            break
        t0 = time.perf_counter()
        ev = Evaluator(rho, radius=radius, degree=degree).evaluate(res.points)
        z = refine(res.points, radius=radius, method=refine_method, evaluation=ev)
        summaries[-1]["refine_seconds"] = time.perf_counter() - t0
    n_fine = len(res.points)
    # the fine level's histories, timed from the start of the cascade
    before_fine = float(sum(s["seconds"] + s.get("refine_seconds", 0.0) for s in summaries[:-1]))
    fine_equiv = sum(s["evaluations"] * s["n"] / n_fine for s in summaries)
    info = dict(res.info)
    info.update(levels=summaries, fine_method=method, coarse_method=coarse_method,
                refine=refine_method, fine_equivalent_evaluations=fine_equiv,
                time_history_from="cascade start",
                coarse_tol=coarse_tol)
    message = res.message
    return CCVTResult(points=res.points, method="multilevel", energy=res.energy,
                      energy_history=res.energy_history, iterations=sum(
                          s["iterations"] for s in summaries),
                      evaluations=used, r_max=res.r_max, r_rms=res.r_rms,
                      grad_scaled=res.grad_scaled,
                      seconds=float(sum(s["seconds"] + s.get("refine_seconds", 0.0)
                                        for s in summaries)),
                      converged=bool(res.converged), message=message,
                      residual_history=res.residual_history,
                      time_history=np.asarray(res.time_history) + before_fine,
                      **_iteration_history(res), info=info)


def _iteration_history(res) -> dict:
    ih = getattr(res, "iteration_history", None)
    return {} if ih is None else {"iteration_history": ih}
