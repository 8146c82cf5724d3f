"""Multilevel (grid-cascading) CCVT: coarse CVT -> refine (about 4x) -> optimise, repeated.

Hateley, Wei & Chen (2015, §6) optimise on a coarse grid with a relaxed tolerance, refine so that
every cell keeps roughly the same share of the energy, and use the refined set as the initial
guess on the fine grid; they suggest cascading over more grids.  The refinement adds one
generator per pair of adjacent cells (:meth:`sphcvt.surfaces.Surface.refine`): the projected
midpoint of the Delaunay edge (``refine="delaunay"``, which on the sphere maps the icosahedral
grid of level L exactly onto level L + 1 and turns n generators into 4n - 6), or, on the
sphere, the midpoint of the dual Voronoi edge (``refine="voronoi"``, Hateley's choice).  In a
converged CVT the Voronoi edge bisects the Delaunay edge, so both are close; each old cell is
split into four of about a quarter of its mass, and the energy of the refined set is about a
quarter of the coarse one (the optimal energy scales as ``N^{-1}`` in two dimensions).

Asked for ``n`` generators, the cascade ends with exactly ``n``: the finest level's start is
the refined set with the few surplus midpoints removed, or the few missing generators added at
random by the density away from the others (at most about 1 %: see :func:`auto_levels`).

The one cascade policy of the package (the grid generator uses it too): the depth from
:func:`auto_levels`, coarse levels stopped at :func:`default_coarse_tol`.
"""

from __future__ import annotations

import json
import numbers
import time
from collections.abc import Mapping
from typing import Callable

import numpy as np

from .._validate import (as_generator, available_memory, format_bytes, positive_float,
                         positive_int)
from ..density import as_density
from ..errors import DuplicatePointsError, InputError
from ..surfaces import Sphere, resolve_surface
from ._run import GENERATOR_BYTES, check_common, check_generator_count, start_points
from .checkpoint import (DEFAULT_CHECKPOINT_SECONDS, CheckpointTarget, check_checkpoint_args,
                         check_seed, load_checkpoint, restoring, seed_of)
from .result import CCVTResult, StopRule

__all__ = ["multilevel", "refine", "coarse_count", "auto_levels", "default_coarse_tol",
           "adjust_count"]

REFINEMENTS = ("delaunay", "voronoi")

#: smallest coarsest level chosen by :func:`auto_levels`, for constant and variable densities
AUTO_COARSE_MIN = {"constant": 12, "variable": 2000}

#: relative deviation of the cascade's final count from the requested one that
#: :func:`auto_levels` accepts
AUTO_COUNT_RTOL = 0.01


def _refined(n: int, levels: int, surface, *, limit: int | None = None) -> int:
    """``levels`` refinements of ``n`` generators, or the first count of the cascade above
    ``limit`` (the counts grow about 4x a level: a ``levels=10**9`` is not counted out, nor
    its 4^levels generators formed).  A count the refinement keeps (one generator of a
    polygon stays one) stays for every later level: the cascade ends there too."""
    for _ in range(levels):
        m = surface.refined_count(n)
        if m == n:
            break
        n = m
        if limit is not None and n > limit:
            break
    return n


def _sizes(n0: int, levels: int, surface, *, limit: int) -> list[int]:
    """The generator counts of a cascade from ``n0``: ``[n0, refined, ...]`` for up to
    ``levels`` refinements, cut after the first count above ``limit`` (a cascade ``levels=10**6``
    deep is not counted out)."""
    sizes = [int(n0)]
    while len(sizes) <= levels and sizes[-1] <= limit:
        sizes.append(int(surface.refined_count(sizes[-1])))
    return sizes


#: the deepest cascade whose depth is searched for a message's advice (4^64 generators are
#: beyond any memory)
_DEPTH_SEARCH = 64


def _check_depth(levels: int, surface, *, target: int | None = None,
                 given: int | None = None) -> None:
    """The one depth check of a cascade, made before any level runs; an
    :class:`InputError` naming ``levels`` says the deepest that would do.

    From a final count ``target`` alone (an int ``points``): the level before the finest must
    hold fewer than ``target`` generators (the cascade keeps it whole).  From ``given``
    starting points and ``target`` (``n``): ``target`` must lie between the level before the
    finest and twice the finest refinement.  From ``given`` points alone: every level,
    ``levels`` refinements of them, must fit in memory (:func:`check_generator_count`'s
    bytes a generator).  The counts are followed only as far as they matter, so a
    ``levels=10**6`` is refused at once.
    """
    if given is None:
        def last_coarse(k: int) -> tuple[int, bool]:   # the level before the finest
            sizes = _sizes(coarse_count(target, k, surface=surface), k - 1, surface,
                           limit=target)
            return sizes[-1], len(sizes) == k   # (count, exact: not cut off)

        before, whole = last_coarse(levels)
        if before >= target:
            start = coarse_count(target, levels, surface=surface)
            deepest = max((k for k in range(min(levels, _DEPTH_SEARCH))
                           if k == 0 or last_coarse(k)[0] < target), default=0)
            raise InputError(f"levels={levels} is too deep for n={target}: the coarsest level "
                             f"has at least {start} generators, and {levels - 1} refinement(s) "
                             f"of it already make {'' if whole else 'more than '}{before}; "
                             f"use levels <= {deepest}")
        return
    if target is not None:
        check_generator_count(target, name="n")
        if levels == 0 and given != target:
            raise InputError(f"n={target} needs at least one refinement of the {given} points "
                             "given (levels=0)")
        # adjust_count keeps the last coarse level and drops or adds new points: more than
        # that level, and at most twice the refinement (beyond, most would be random samples)
        sizes = _sizes(given, levels, surface, limit=2 * target)
        whole = len(sizes) == levels + 1
        before, refined = sizes[-2:] if len(sizes) > 1 else (given, given)
        if levels and not (whole and before < target <= 2 * refined):
            made = (f"they make {refined}, and n must lie in ({before}, {2 * refined}]"
                    if whole else f"{len(sizes) - 1} of them already make {refined}, more "
                    f"than twice n")
            raise InputError(f"n={target} cannot come from {levels} refinement(s) of the "
                             f"{given} points given: {made}; change levels or the start")
        return
    check_generator_count(given, name="points")   # the coarsest level
    limit = available_memory() // GENERATOR_BYTES
    sizes = _sizes(given, levels, surface, limit=limit)
    if sizes[-1] > limit:
        raise InputError(f"levels={levels} is too deep for the {given:,} points given: "
                         f"{len(sizes) - 1} refinement(s) of them make {sizes[-1]:,} generators, "
                         f"more than the {format_bytes(available_memory())} of memory "
                         f"available can optimise (at least {GENERATOR_BYTES} bytes each); use "
                         f"levels <= {len(sizes) - 2}")


def coarse_count(n: int, levels: int, *, surface=None) -> int:
    """The coarse generator count whose ``levels`` refinements give about ``n``.

    On the sphere (the default) ``max(12, round((n - 2) / 4^levels) + 2)``: exact for
    ``n = 4^levels (n0 - 2) + 2``, e.g. the icosahedral counts.  On other surfaces the count
    whose :meth:`~sphcvt.surfaces.Surface.refined_count` cascade ends nearest to n.
    """
    n = positive_int(n, name="n", minimum=1)
    levels = positive_int(levels, name="levels", minimum=0)
    if surface is None or isinstance(surface, Sphere):
        n = max(n, 4)
        # 4^levels > 2 (n - 2) rounds the quotient to 0: said without forming 4^levels (a
        # levels=10**9 had built a number of 2e9 bits, 52 s and 0.9 GB, before any refusal)
        if 2 * levels > (2 * n).bit_length():
            return 12
        return max(12, int(round((n - 2) / 4**levels)) + 2)
    # cascades followed only until they pass 3 n: beyond, the count is farther from n than
    # any count below n (the comparisons below come out as for the full cascades)
    limit = 3 * n
    lo, hi = surface.min_points, max(surface.min_points, n)
    while lo < hi:  # the smallest n0 whose cascade reaches n
        mid = (lo + hi) // 2
        if _refined(mid, levels, surface, limit=limit) >= n:
            hi = mid
        else:
            lo = mid + 1
    below = max(surface.min_points, lo - 1)
    if (abs(_refined(below, levels, surface, limit=limit) - n)
            < abs(_refined(lo, levels, surface, limit=limit) - n)):
        return below
    return lo


def auto_levels(n: int, *, constant: bool = True, surface=None) -> int:
    """The deepest cascade that starts from a small coarse grid and ends near ``n`` generators.

    The coarsest level has ``n0 = coarse_count(n, L)`` generators and the cascade ends with
    ``4^L (n0 - 2) + 2`` on the sphere (the surface's refined count elsewhere).  Chosen: the
    largest L with ``n0 >=`` :data:`AUTO_COARSE_MIN` and a final count within
    :data:`AUTO_COUNT_RTOL` (1 %) of ``n`` (L = 0, a single level, when none qualifies); the
    few generators too many or too few are then removed or added before the finest level
    (:func:`adjust_count`).  For constant density the floor is 12: a coarse CVT of a dozen or a
    few dozen Monte Carlo generators has few defects, midpoint refinement keeps them as
    isolated cells, and every finer level then starts nearly converged (for the icosahedral
    counts ``10 * 4^k + 2`` the coarse set converges to the icosahedron and the cascade is
    exact).  A variable density needs a coarse grid that resolves it, so its floor is 2000
    generators (a heuristic: under the 30/120 km density of ``validation/bench_ccvt.py``
    coarse levels of a few dozen cells could not reach their tolerance, and 400-650-cell starts
    were no cheaper than 2000+-cell ones: 564 vs 534 evaluations at 10,242, 888 vs 919 at
    100,000).

    Parameters
    ----------
    n : int
        Requested final generator count.
    constant : bool
        Whether the density is constant.
    surface : Surface, optional
        The surface (default the sphere).

    Returns
    -------
    int
        Number of refinements, >= 0.
    """
    sphere = surface is None or isinstance(surface, Sphere)
    n = positive_int(n, name="n", minimum=4 if sphere else 1)
    floor = AUTO_COARSE_MIN["constant" if constant else "variable"]
    best = 0
    levels = 1
    while (n - 2) / 4**levels + 2 >= floor - 0.5:
        n0 = coarse_count(n, levels, surface=surface)
        final = 4**levels * (n0 - 2) + 2 if sphere else _refined(n0, levels, surface)
        if n0 >= floor and abs(final - n) <= AUTO_COUNT_RTOL * n:
            best = levels
        levels += 1
    return best


def default_coarse_tol(tol: float, *, constant: bool = True) -> float:
    """The tolerance of a cascade's coarse levels for a final tolerance ``tol``.

    Constant density: ``100 tol`` within ``[tol, 3e-3]`` (``1e-4`` for the optimizers' default
    ``1e-6``, ``3e-3`` for ``1e-4``): a coarse level needs to be a good start, not a CVT.

    Variable density: ``100 tol`` within ``[tol, 1e-4]`` (``1e-4`` for the grid generator's
    ``1e-4``).  Under a refined width the fine level has to create the pentagon/heptagon pairs
    of the transition zone that a coarse level cannot hold (midpoint refinement keeps the coarse
    level's defects, the fine level needs 1.6-2x as many), and it starts that from where
    the coarse level put its own: a coarse level stopped at ``3e-3`` has not put them anywhere
    yet.  Measured (``validation/bench_cascade_tol.py``, fine-level evaluations and the
    cascade's wall time, 3e-3 -> 1e-4): the 60-15 km width (472,706 cells, seed 0) 682 -> 247
    and 584 -> 277 s; a 2x coarser copy (~121k cells, seeds 0-3) 381-462 -> 168-248 and 1.4-1.9x
    faster; a 4x coarser copy (~32k, seeds 0-5) 0.97-2.4x fewer fine-level evaluations and
    0.82-2.6x faster (slower for two seeds of six: the coarse levels cost relatively more
    there).
    """
    cap = 3e-3 if constant else 1e-4
    return float(min(max(100.0 * tol, tol), max(cap, tol)))


def _drop_duplicate_midpoints(z: np.ndarray, kept: int, surface) -> np.ndarray:
    """``z`` without the new points (index >= ``kept``) closer than ``tol.duplicate`` (relative
    to the surface's length scale) to another point."""
    from .._pairs import close_pairs
    from ..tolerances import tol

    pairs = close_pairs(z, tol.duplicate * surface.length_scale)
    drop = np.unique(pairs.max(axis=1)) if len(pairs) else np.zeros(0, np.int64)
    return np.delete(z, drop[drop >= kept], axis=0)


def refine(points, *, radius: float = 1.0, method: str = "delaunay", evaluation=None,
           surface=None) -> np.ndarray:
    """Refine a generator set about 4x: add one generator per pair of adjacent cells.

    Parameters
    ----------
    points : (n, dim) array_like of float
        Generators on the surface (typically a CVT).
    radius : float
        Sphere radius (shorthand for ``surface=Sphere(radius)``).
    method : {"delaunay", "voronoi"}
        New generators at the projected midpoints of the Delaunay edges or, on the sphere,
        of the Voronoi edges (the two Voronoi vertices' sum normalised).
    evaluation : Evaluation, optional
        An evaluation of exactly these points (reused for its adjacency).
    surface : Surface, optional
        The surface (default ``Sphere(radius)``).

    Returns
    -------
    (n + ne, dim) ndarray of float
        The old generators followed by the new ones (``ne = 3n - 6`` on the sphere).
    """
    if method not in REFINEMENTS:
        raise InputError(f"refine must be one of {REFINEMENTS}, got {method!r}")
    surface = resolve_surface(surface, radius)
    z = surface.validate_points(points, check_duplicates=False)
    if method == "voronoi" and not isinstance(surface, Sphere):
        raise InputError("refine='voronoi' is written for the sphere; use 'delaunay'")
    if evaluation is None:
        evaluation = surface.evaluator(None).evaluate(z)
    if isinstance(surface, Sphere):
        return surface.refine(z, evaluation, method=method)
    return surface.refine(z, evaluation)


def adjust_count(points: np.ndarray, n: int, *, keep: int, surface, density,
                 rng: np.random.Generator) -> np.ndarray:
    """Exactly ``n`` generators from a refined set: drop surplus points among the new ones
    (index >= ``keep``) at random, or add missing ones drawn by the density, each at least a
    quarter of the mean spacing away from every other generator.

    Parameters
    ----------
    points : (m, dim) float
        The refined set (the first ``keep`` rows are the previous level's generators).
    n : int
        The count wanted.
    keep : int
        Rows never dropped.
    surface, density, rng :
        Where and how to add points.
    """
    m = len(points)
    if m == n:
        return points
    if m > n:
        drop = rng.choice(np.arange(keep, m), size=m - n, replace=False)
        mask = np.ones(m, dtype=bool)
        mask[drop] = False
        return points[mask]
    from scipy.spatial import cKDTree

    need = n - m
    gap = 0.25 * surface.spacing(n)
    added = np.empty((0, points.shape[1]))
    for _ in range(100):
        cand = surface.sample(4 * need + 16, density, rng)
        d, _ = cKDTree(np.vstack([points, added])).query(cand)
        cand = cand[d >= gap]
        # drop the later candidate of every pair closer than the gap: the rest are apart
        pairs = cKDTree(cand).query_pairs(gap, output_type="ndarray")
        late = np.zeros(len(cand), dtype=bool)
        if len(pairs):
            late[pairs.max(axis=1)] = True
        added = np.vstack([added, cand[~late][:need - len(added)]])
        if len(added) >= need:
            break
    if len(added) < need:  # pragma: no cover - only for densities vanishing almost everywhere
        added = np.vstack([added, surface.sample(need - len(added), density, rng)])
    return np.concatenate([points, added[:need]])


def multilevel(points, density=None, *, surface=None, radius: float = 1.0,
               stop: StopRule | None = None, rng=0, degree: int | None = None, progress=None,
               callback: Callable | None = None, checkpoint=None, checkpoint_every: int = 10,
               checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS,
               resume: bool = False, levels: int | None = None, optimizer: str | None = None,
               coarse_optimizer: str | None = None, coarse_tol: float | None = None,
               refine_method: str = "delaunay", optimizer_options: dict | None = None,
               coarse_budget: float = 0.5, coarse_max_evals: int = 2000,
               method: str | None = None, n: int | None = None) -> CCVTResult:
    """Grid-cascading CCVT: optimise, refine about 4x, optimise again, ``levels`` times.

    Parameters
    ----------
    points : int or (n, dim) array_like of float
        An int is the *final* generator count n, reached exactly: the coarse grid has
        :func:`coarse_count` ``(n, levels)`` Monte Carlo generators drawn by ``density``, and
        the finest level starts from the refined set with the count adjusted to n
        (:func:`adjust_count`; nothing to adjust for the icosahedral counts
        ``10 * 4^k + 2``).  An array is the coarse starting set (the final count is then what
        ``levels`` refinements give, or ``n``).
    density, surface, radius, stop, rng, degree, progress, callback :
        As for the other optimizers.  ``stop`` applies to the finest level (its
        ``max_evals`` and ``max_iter`` cap the evaluations and iterations of all levels
        together; every level costs at least one evaluation, its start's, so at least
        ``levels + 1`` are made); coarse levels stop at ``coarse_tol`` on the same criterion.
    checkpoint, checkpoint_every, checkpoint_seconds, resume :
        Checkpointing of the level in progress, whatever its optimizer (the file also records
        the level); resuming skips finished levels and continues the level in progress
        exactly.
    levels : int, optional
        Number of refinements (0: a single-level run of ``optimizer``).  Default: with an int
        ``points``, :func:`auto_levels` (the deepest cascade from a coarse level of at least
        12 generators for constant density, 2000 otherwise, that ends within 1 % of n); with
        an array, 2.
    optimizer : str, optional
        Optimizer of every level (a name of :data:`sphcvt.optimize.METHODS`, not
        ``"multilevel"`` or ``"auto"``); default ``"plbfgs"``.
    coarse_optimizer : str, optional
        Optimizer of the coarse levels (default ``optimizer``).
    coarse_tol : float, optional
        Tolerance of the coarse levels (default :func:`default_coarse_tol` of ``stop.tol``,
        tighter for a variable density).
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
        Alias of ``optimizer`` (give one of the two).
    n : int, optional
        With an array ``points``: the final generator count, reached exactly as for an int
        ``points`` (the refined set is adjusted to it before the finest level); e.g. a grid
        whose cell count the user fixed, started from a density-adapted coarse set.  It must
        exceed the count before the last refinement and be at most twice what ``levels``
        refinements of ``points`` give.

    Returns
    -------
    CCVTResult
        The finest level's result (its energy, residual, iteration and time histories, and
        ``callback`` calls; times count from the start of the cascade); ``evaluations`` and
        ``iterations`` count all levels, ``info["levels"]`` has
        one summary per level (n, evaluations, seconds, energies after refinement and after
        optimisation) and ``info["fine_equivalent_evaluations"]`` weighs each level's
        evaluations by its size relative to the finest.
    """
    from . import METHODS, get_method

    stop, degree = check_common(stop, degree, progress, callback)
    every, seconds = check_checkpoint_args(checkpoint, checkpoint_every, resume,
                                           checkpoint_seconds)
    coarse_max_evals = positive_int(coarse_max_evals, name="coarse_max_evals")
    if coarse_tol is not None:
        if isinstance(coarse_tol, bool) or not isinstance(coarse_tol, numbers.Real):
            raise TypeError(f"coarse_tol must be a number, got {type(coarse_tol).__name__}")
        coarse_tol = float(coarse_tol)
        if not np.isfinite(coarse_tol) or coarse_tol < 0:
            raise InputError(f"coarse_tol must be a finite number >= 0, got {coarse_tol}")
    if method is not None and optimizer is not None:
        raise InputError(f"give the optimizer as method or as optimizer, not both (got "
                         f"method={method!r} and optimizer={optimizer!r})")
    if method is not None:
        optimizer = method
    if optimizer is None:
        optimizer = "plbfgs"
    coarse_budget = positive_float(coarse_budget, name="coarse_budget")
    if coarse_budget > 1:
        raise InputError(f"coarse_budget must be in (0, 1], got {coarse_budget}")
    method, coarse_method = optimizer, coarse_optimizer
    for label, name in (("optimizer", method), ("coarse_optimizer", coarse_method or method)):
        if name in ("multilevel", "auto") or name not in METHODS:
            raise InputError(f"{label} must be one of "
                             f"{sorted(k for k in METHODS if k not in ('multilevel', 'auto'))},"
                             f" got {name!r}")
    if refine_method not in REFINEMENTS:
        raise InputError(f"refine_method must be one of {REFINEMENTS}, got {refine_method!r}")
    if optimizer_options is not None and not isinstance(optimizer_options, Mapping):
        raise TypeError(f"optimizer_options must be a dict, got "
                        f"{type(optimizer_options).__name__}")
    options = dict(optimizer_options or {})
    if not all(isinstance(k, str) for k in options):
        raise TypeError("optimizer_options must be a dict with str keys")
    surface = resolve_surface(surface, radius)
    if refine_method == "voronoi" and not isinstance(surface, Sphere):
        raise InputError("refine_method='voronoi' is written for the sphere; use 'delaunay'")
    seed = seed_of(rng)
    rng = as_generator(rng)
    rho = as_density(density)
    if coarse_tol is None:
        coarse_tol = default_coarse_tol(stop.tol, constant=rho.is_constant)
    count = isinstance(points, numbers.Integral) and not isinstance(points, bool)
    if n is not None and count:
        raise InputError("give the final count as points or as n, not both")
    if count:
        target = positive_int(points, name="n", minimum=surface.min_points)
        check_generator_count(target, name="points")   # the finest level's
    else:
        target = None if n is None else positive_int(n, name="n", minimum=surface.min_points)
    exact = target is not None  # the finest level has exactly `target` generators
    if levels is None:
        levels = auto_levels(target, constant=rho.is_constant, surface=surface) if count else 2
    levels = positive_int(levels, name="levels", minimum=0)
    start = coarse_count(target, levels, surface=surface) if count else points
    if count and levels == 0:
        start = target
    if count and levels:
        # the cascade keeps its last coarse level whole: that level must hold fewer than n
        # (a deep cascade from the smallest coarse level would otherwise grow far past n)
        _check_depth(levels, surface, target=target)
    z = start_points(start, rho, surface, rng)
    if not count:   # the levels of the points given: n reachable, and every level fits
        _check_depth(levels, surface, target=target, given=len(z))
    coarse_method = coarse_method or method
    summaries: list[dict] = []
    first_level = 0
    ck_path = checkpoint
    # what a resume must match, said by name before the level count (which follows from it)
    problem = {"n": None if target is None else int(target), "density": rho.name,
               "surface": surface.name,
               "surface_signature": json.loads(json.dumps(surface.signature(), default=str)),
               "seed": seed}
    if resume:
        meta, arrays = load_checkpoint(ck_path)
        outer = meta.get("outer")
        if not isinstance(outer, dict) or outer.get("driver") != "multilevel":
            raise InputError(f"checkpoint {str(ck_path)!r} was not written by multilevel")
        saved = outer.get("problem")
        if isinstance(saved, dict):
            check_seed(ck_path, saved.get("seed"), seed)
            for key in ("n", "density", "surface", "surface_signature"):
                if saved.get(key) != problem[key]:
                    raise InputError(f"checkpoint {str(ck_path)!r} was written for {key} = "
                                     f"{saved.get(key)!r}, not {problem[key]!r}; resume with "
                                     "the same problem or start a new checkpoint")
        if outer.get("levels") != levels:
            raise InputError(f"checkpoint {str(ck_path)!r} is for a different number of levels "
                             f"({outer.get('levels')}, now {levels})")
        with restoring(ck_path):
            first_level = int(outer["level"])
            summaries = list(outer["summaries"])
            z = np.array(arrays["outer_level_start"], dtype=float)
            if not 0 <= first_level <= levels or z.ndim != 2:
                raise ValueError(f"level {first_level} of {levels}, points of shape {z.shape}")
    used = sum(s["evaluations"] for s in summaries)
    res = None
    short = kept = 0
    for level in range(first_level, levels + 1):
        fine = level == levels
        name = method if fine else coarse_method
        left = max(1, stop.max_evals - used)
        # max_iter caps the iterations of all levels together, as max_evals their evaluations
        # (max_iter=0: every level returns its start; each level costs one evaluation)
        iters_left = (None if stop.max_iter is None else
                      max(0, stop.max_iter - sum(s["iterations"] for s in summaries)))
        rule = StopRule(tol=stop.tol if fine else coarse_tol, criterion=stop.criterion,
                        max_evals=left if fine else max(1, min(coarse_max_evals,
                                                               int(coarse_budget * left))),
                        max_iter=iters_left)
        outer_state = {"driver": "multilevel", "levels": levels, "level": level,
                       "summaries": summaries, "problem": problem}
        def run_level(z):
            kwargs = dict(options)
            kwargs.update(surface=surface, stop=rule, rng=rng, degree=degree,
                          callback=callback if fine else None,
                          progress=progress if fine else None)
            if ck_path is not None:
                kwargs.update(checkpoint=CheckpointTarget(ck_path, extra_state=outer_state,
                                                          extra_arrays={"level_start": z}),
                              checkpoint_every=every, checkpoint_seconds=seconds,
                              resume=resume and level == first_level)
            return get_method(name)(z, rho, **kwargs)

        try:
            res = run_level(z)
        except DuplicatePointsError:
            # a degenerate (co-circular) coarse diagram can give two edges the same midpoint,
            # or a midpoint on an old generator: drop those midpoints and go on
            if level == first_level:
                raise
            z2 = _drop_duplicate_midpoints(z, kept, surface)
            if len(z2) == len(z):
                raise
            z = z2 if not (exact and fine) else adjust_count(
                z2, target, keep=kept, surface=surface, density=rho, rng=rng)
            res = run_level(z)
            short = max(short, surface.refined_count(kept) - len(z)) if not exact else short
        used += res.evaluations
        summaries.append({"level": level, "n": len(z), "method": name,
                          "short_of_refinement": int(short),
                          "evaluations": res.evaluations, "iterations": res.iterations,
                          "seconds": res.seconds, "energy": res.energy, "r_rms": res.r_rms,
                          "r_max": res.r_max, "converged": res.converged,
                          "degree": res.info.get("degree"),
                          "start_energy": float(res.energy_history[0])
                          if len(res.energy_history) else None})
        if fine:
            break
        t0 = time.perf_counter()
        ev = surface.evaluator(None).evaluate(res.points)
        z = refine(res.points, surface=surface, method=refine_method, evaluation=ev)
        del ev  # not held through the next level
        kept = len(res.points)
        # generators fewer than a full refinement (a degenerate diagram's missing edges)
        short = max(0, surface.refined_count(kept) - len(z)) if not exact else 0
        if exact and level + 1 == levels:
            z = adjust_count(z, target, keep=len(res.points), surface=surface, density=rho,
                             rng=rng)
        summaries[-1]["refine_seconds"] = time.perf_counter() - t0
    n_fine = len(res.points)
    # the fine level's histories, timed from the start of the cascade
    before_fine = float(sum(s["seconds"] + s.get("refine_seconds", 0.0) for s in summaries[:-1]))
    fine_equiv = sum(s["evaluations"] * s["n"] / n_fine for s in summaries)
    info = dict(res.info)
    info.update(levels=summaries, fine_method=method, coarse_method=coarse_method,
                refine=refine_method, fine_equivalent_evaluations=fine_equiv,
                time_history_from="cascade start", coarse_tol=coarse_tol)
    return CCVTResult(points=res.points, method="multilevel", energy=res.energy,
                      energy_history=res.energy_history,
                      iterations=sum(s["iterations"] for s in summaries),
                      evaluations=used, r_max=res.r_max, r_rms=res.r_rms,
                      grad_scaled=res.grad_scaled,
                      seconds=float(sum(s["seconds"] + s.get("refine_seconds", 0.0)
                                        for s in summaries)),
                      converged=bool(res.converged), message=res.message,
                      residual_history=res.residual_history,
                      time_history=np.asarray(res.time_history) + before_fine,
                      iteration_history=res.iteration_history, info=info,
                      grad_sqrt_scaled=res.grad_sqrt_scaled)
