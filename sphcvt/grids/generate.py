"""Resolution-driven SCVT generation on the sphere of the Earth's radius.

:func:`generate_grid` turns a target cell width (:mod:`sphcvt.grids.resolution`) into a
spherical centroidal Voronoi tessellation:

1. the number of cells is estimated from the width (or given);
2. a starting set is built: for a constant width the bisected icosahedron rotated so that a
   vertex sits on each pole (the MPAS ``x1`` layout) when the count is within 15 % of an
   icosahedral one, else the class-I geodesic grid of the nearest frequency (``10 ν^2 + 2``),
   the same way up (a count the user fixed: exactly it, the Fibonacci spiral where it is
   neither); for a variable width a density-adapted set, Fibonacci points thinned with
   acceptance ``(h_min / h)^2`` (an SCVT has ``∝ h^-2`` generators per unit area);
3. the generators are optimised by preconditioned L-BFGS, inside the multilevel cascade for
   large density-adapted starts (the optimizers' one cascade policy:
   :func:`sphcvt.optimize.multilevel.auto_levels`), with the optimizers' checkpoints, which a
   later run resumes from exactly;
4. for a variable width, the finest level stops after :data:`SETTLE_AFTER` iterations (once
   few cells are above the tolerance) and those cells are settled by local Lloyd rounds
   (:func:`sphcvt.grids.relax.settle_residuals`; the optimizer goes on only if they did not
   reach it), and the spots a converged run leaves with obtuse triangles or nearly degenerate
   Voronoi vertices are relaxed (:func:`sphcvt.grids.relax.relax_spots`).
"""

from __future__ import annotations

import json
import numbers
import os
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .._validate import as_flag, as_generator, check_memory, positive_int, sphere_radius
from .._vectors import unit_rows
from ..errors import InputError
from ..optimize import METHODS, StopRule, get_method
from ..optimize._run import check_generator_count
from ..sphere.pointsets import fibonacci, geodesic_icosahedral, icosahedral
from ..sphere.voronoi import SphereVoronoi, validate_sphere_points
from .resolution import MPAS_EARTH_RADIUS, CellWidth, estimate_cell_count

__all__ = ["Grid", "generate_grid", "starting_points", "pick_method", "MULTILEVEL_MIN_CELLS",
           "polar_icosahedral", "GRID_METHOD"]

#: the optimizer of every grid (inside the cascade for large density-adapted starts)
GRID_METHOD = "plbfgs"

_START_CHUNK = 1 << 18  # candidate points per piece of the density-adapted start

#: with ``method="auto"``, density-adapted starts of at least this many cells are optimised by
#: the multilevel cascade (coarse CVT, refine 4x, optimise), which is several times cheaper
MULTILEVEL_MIN_CELLS = 8000

#: default cap on Voronoi evaluations, all cascade levels together: a cap, not a stopping rule --
#: quasi-uniform grids reach the default tolerance in about 100 evaluations; the 60-15 km grid
#: (472,706 cells) needed 1,256 (247 of them on the finest level, the rest on levels 4-64x
#: cheaper), and 1,914 at tol 1e-5
GRID_MAX_EVALS = 4000

#: the finest level's iterations after which :func:`generate_grid` may settle a variable-width
#: grid's remaining residual locally (``settle=True``), once at most :data:`SETTLE_SHARE` of
#: the cells are above the tolerance.  Measured on the 60-15 km default (472,706 cells, seed 0,
#: one session, with the density interpolated on more fans -- ``smooth = 100 tol``, a variant
#: since reverted): without settling 1,079 evaluations and 296 s; settling after 15 / 30 / 60 /
#: 100 iterations 803 / 819 / 844 / 878 evaluations and 159 / 172 / 155 / 136 s (12 / 13 / 8 /
#: 2 rounds: the later, the fewer).  With the code as it is: 982 evaluations, 146 s against
#: 1,102 and 201 s (README.md)
SETTLE_AFTER = 100

#: the largest share of cells above the tolerance at which the finest level is stopped for
#: settling (60-15 km: 9.6 % at iteration 100; its x2 copy 41 %): beyond it the residual is not
#: in spots and local rounds would be global Lloyd steps
SETTLE_SHARE = 0.25

#: the tightest tolerance settled: at 1e-5 the 60-15 km grid's finest level had its residual in
#: spots only from iteration 181, 16 rounds did not reach the tolerance, and the optimizer's
#: continuation made the run as long as without settling (1,329 evaluations, 428 s, against
#: 1,357 and 458 s at stop 26) and left one obtuse triangle the relaxation could not mend
SETTLE_MIN_TOL = 1e-4


@dataclass
class Grid:
    """A generated grid.

    Attributes
    ----------
    points : (n, 3) ndarray of float
        Generators on the sphere of ``radius`` (m).
    radius : float
        Sphere radius (m).
    width : CellWidth
        The target width.
    diagram : SphereVoronoi
        The Voronoi diagram of ``points``.
    report : dict
        How it was made: counts, start, method, iterations, residuals, seconds.
    """

    points: np.ndarray
    radius: float
    width: CellWidth
    diagram: SphereVoronoi
    report: dict = field(default_factory=dict)

    @property
    def density(self):
        """The SCVT density ``(h_min / h)^4`` of the target width."""
        return self.width.density()


def _rotation_to_north(v: np.ndarray) -> np.ndarray:
    """Rotation matrix taking unit vector ``v`` to (0, 0, 1) (Rodrigues)."""
    k = np.array([0.0, 0.0, 1.0])
    axis = np.cross(v, k)
    s = np.linalg.norm(axis)
    c = float(v @ k)
    if s < 1e-15:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    axis /= s
    kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def polar_icosahedral(level: int, *, radius: float = 1.0) -> np.ndarray:
    """Bisected icosahedron (``10·4^level + 2`` points) with a vertex on each pole, ``(n, 3)``.

    The first icosahedron vertex is rotated to the north pole (its antipode, also a vertex,
    lands on the south pole), as in the MPAS quasi-uniform ``x1`` meshes.
    """
    level = positive_int(level, name="level", minimum=0)
    return _polar(icosahedral(level), sphere_radius(radius))


def _polar(pts: np.ndarray, radius: float) -> np.ndarray:
    """Unit points of an icosahedral family turned so that their first vertex (an icosahedron
    vertex) is the north pole, on the sphere of ``radius``."""
    rot = _rotation_to_north(pts[0] / np.linalg.norm(pts[0]))
    out = pts @ rot.T
    unit_rows(out, out=out)
    return radius * out


def _frequency_near(n: int) -> int:
    """The geodesic frequency ν whose ``10 ν^2 + 2`` is nearest to ``n``."""
    nu = max(1, int(np.floor(np.sqrt(max(n - 2, 10) / 10.0))))
    return min((nu, nu + 1), key=lambda k: abs(10 * k * k + 2 - n))


def starting_points(width: CellWidth, n: int, *, radius: float = MPAS_EARTH_RADIUS,
                    kind: str = "auto", rng=0, exact: bool = False) -> tuple[np.ndarray, str]:
    """A starting generator set for ``n`` cells of the target ``width``.

    Parameters
    ----------
    width : CellWidth
        Target width (km).
    n : int
        Number of generators wanted (the icosahedral start uses the nearest icosahedral count;
        the Fibonacci and density-adapted starts have exactly ``n``).
    radius : float, optional
        Sphere radius (m).
    kind : {"auto", "icosahedral", "geodesic", "fibonacci", "density"}, optional
        ``"geodesic"``: the geodesic grid of the frequency nearest to ``n``.
        ``"auto"``: for a constant width the bisected icosahedron (``10·4^L + 2``, the MPAS
        sizes) within 15 % of ``n``, else the geodesic grid of the frequency ν nearest to
        ``n`` (``10 ν^2 + 2``, within a few per cent: 12 pentagons and hexagons, where a
        Fibonacci start left hundreds of defects); density-adapted for other widths.
    rng : numpy.random.Generator or int, optional
        Used by the density-adapted start's thinning only.
    exact : bool, optional
        ``n`` is a count the user fixed: an icosahedral start only when ``n`` is one of its
        counts, else Fibonacci (exactly ``n``).

    Returns
    -------
    points : (m, 3) ndarray of float
        On the sphere of ``radius``.
    kind : str
        The start actually used (``"icosahedral-L6"``, ``"fibonacci"``, ``"density"``).
    """
    if not isinstance(width, CellWidth):
        raise TypeError(f"width must be a CellWidth, got {type(width).__name__}")
    n = positive_int(n, name="n", minimum=4)
    radius = sphere_radius(radius)
    if kind not in ("auto", "icosahedral", "geodesic", "fibonacci", "density"):
        raise InputError(f"kind must be 'auto', 'icosahedral', 'geodesic', 'fibonacci' or "
                         f"'density', got {kind!r}")
    exact = as_flag(exact, name="exact")
    # the start itself (the icosahedral and geodesic counts are within 15 % of n)
    check_memory(48 * n, name="n", what=f"a start of {n:,} points (two (n, 3) float64 arrays)")
    level = max(0, int(round(np.log((max(n, 12) - 2) / 10.0) / np.log(4.0))))
    n_ico = 10 * 4**level + 2
    nu = _frequency_near(n)
    if kind == "auto":
        if not width.constant:
            kind = "density"
        elif exact:
            kind = ("icosahedral" if n == n_ico else
                    "geodesic" if n == 10 * nu * nu + 2 else "fibonacci")
        else:
            kind = "icosahedral" if abs(n_ico / n - 1.0) <= 0.15 else "geodesic"
    if kind == "icosahedral":
        return polar_icosahedral(level, radius=radius), f"icosahedral-L{level}"
    if kind == "geodesic":
        return _polar(geodesic_icosahedral(nu), radius), f"icosahedral-nu{nu}"
    if kind == "fibonacci" or width.constant:
        return fibonacci(n, radius=radius), "fibonacci"
    rng = as_generator(rng)
    # Thin a Fibonacci set with acceptance p = (h_min/h)^2 and keep exactly n: with keys u / p
    # (u uniform) the n smallest keys are the thinning with acceptance min(1, t p) for the
    # threshold t that keeps n.  5 % more candidates than the expected need (and 10) make t
    # ~0.95, so that n keys exist even where p ~ 1 almost everywhere or the probe's mean is a
    # little high (a review found 19,998 kept for 20,000 asked); keys above a slack are
    # dropped chunk by chunk (memory: m can be ~16 n for a 4x refinement).
    probe = fibonacci(200_000)
    mean_accept = float(np.mean((width.h_min / width.at_points(probe)) ** 2))
    m = int(np.ceil(1.05 * n / mean_accept)) + 10
    slack = 1.25 + 5.0 / np.sqrt(n)
    pieces, keys = [], []
    for lo in range(0, m, _START_CHUNK):  # in pieces
        cand = fibonacci(m, radius=radius, start=lo, stop=min(lo + _START_CHUNK, m))
        key = rng.random(len(cand)) / (width.h_min / width.at_points(cand)) ** 2
        sel = key < slack
        pieces.append(cand[sel])
        keys.append(key[sel])
    pts = np.concatenate(pieces)
    key = np.concatenate(keys)
    if len(pts) > n:
        pts = pts[np.sort(np.argpartition(key, n - 1)[:n])]
    if len(pts) < 4:
        raise InputError(f"the density-adapted start kept only {len(pts)} points; ask for more cells")
    return pts, "density"


def pick_method(method: str = "auto") -> tuple[str, Callable]:
    """The CVT optimizer to use: ``method`` itself, or :data:`GRID_METHOD` for ``"auto"``.

    Returns
    -------
    name : str
    function : callable
        ``function(points, density, *, radius, stop, rng, progress, callback) -> CCVTResult``.
    """
    if not isinstance(method, str):
        raise TypeError(f"method must be a string, got {type(method).__name__}")
    if method == "auto":
        method = GRID_METHOD
    if method not in METHODS:
        raise InputError(f"method must be 'auto' or one of {sorted(METHODS)}, got {method!r}")
    return method, get_method(method)


#: iterations between two tests of the cells a settling would free (each builds the mesh's
#: adjacency: 0.08-0.23 s against 0.48-0.66 s an evaluation at 472,706 cells), once few cells
#: are above the tolerance but their rings hold too many
_SETTLE_RETEST = 10


def _stop_to_settle(iterations: int, tol: float, share: float) -> Callable:
    """An optimizer callback that stops the run (its finest level) from ``iterations`` on, at
    the first iteration not yet converged with at most ``share`` of the cells' residuals above
    ``tol`` and few enough cells around them for :func:`~sphcvt.grids.relax.settle_residuals`
    to take (its ``max_share``).  It reads only order-free quantities, so it takes the
    optimizer's internal evaluation (``internal_order``)."""
    from .relax import SETTLE_MAX_SHARE, settle_share

    last = [-(1 << 30)]   # the iteration of the last grown-share test (a mesh-wide adjacency)

    def stop(it, ev) -> bool:
        if it < iterations or not float(ev.r_rms) > tol:
            return False
        if float(np.mean(ev.residuals > tol)) > share:
            return False
        if it - last[0] < _SETTLE_RETEST:
            return False
        last[0] = it
        return settle_share(ev, tol)[1] <= SETTLE_MAX_SHARE

    stop.internal_order = True
    return stop


def _exact_evaluation(points, density, *, radius: float, degree, base):
    """``points`` evaluated with ρ at every quadrature node (``smooth=0``) at the optimizer's
    ``degree``, from ``base``'s triangulation: the residuals and energy a report gives, as the
    optimizers report theirs (:meth:`sphcvt.optimize._run.Run.result`)."""
    from ..surfaces import Sphere

    return Sphere(radius).evaluator(density, **({"degree": degree} if degree else {}),
                                    smooth=0.0).evaluate(points, base=base)


def _settled_paths(checkpoint) -> tuple[str, str]:
    """The later optimisation's checkpoint and the settling's record beside ``checkpoint``."""
    base = os.fspath(checkpoint)
    return base + ".settled.npz", base + ".settled.json"


def _continue(points, density, *, n: int, stop: StopRule, rng, progress, where: dict,
              method: str, checkpoint, resume: bool, extra: dict, base: dict, report: dict):
    """Optimise on from the settled ``points`` (or resume that optimisation) and combine the
    result with the run before it (``base``: evaluations, iterations, seconds, info, at)."""
    import dataclasses

    left_evals = stop.max_evals - base["evaluations"]
    left_iter = None if stop.max_iter is None else stop.max_iter - base["at"]
    rule = StopRule(tol=stop.tol, criterion=stop.criterion, max_evals=max(1, left_evals),
                    max_iter=None if left_iter is None else max(1, left_iter))
    ck = {}
    if checkpoint is not None:
        later, record = _settled_paths(checkpoint)
        ck = {"checkpoint": later, "checkpoint_every": extra["checkpoint_every"],
              "checkpoint_seconds": extra["checkpoint_seconds"],
              "resume": resume and os.path.exists(later)}
        if not ck["resume"]:
            from .._io import atomic_write_json

            atomic_write_json(record, {"base": base, "settle": report})
    cont = get_method(method)(points if points is not None else n, density, stop=rule,
                              rng=rng, progress=progress, **where, **ck)
    message = (f"{cont.message} (after {report['rounds']} local rounds from iteration "
               f"{base['at']} of the finest level)")
    return dataclasses.replace(
        cont, evaluations=base["evaluations"] + int(cont.evaluations),
        iterations=base["iterations"] + int(cont.iterations),
        seconds=base["seconds"] + float(cont.seconds), message=message,
        info={**base.get("info", {}), "continued": cont.info})


def _settle(result, density, *, radius: float, stop: StopRule, rng, progress, where: dict,
            method: str, checkpoint, resume: bool, extra: dict):
    """Settle ``result``'s residual locally, then optimise on with ``method`` if needed.

    Returns the combined result (the later optimisation's, or the settled points evaluated
    with ρ at every node) and the settling's report."""
    import dataclasses

    from ..surfaces import Sphere
    from .relax import settle_residuals

    degree = result.info.get("degree")
    levels = result.info.get("levels")
    at = int(levels[-1]["iterations"]) if levels else int(result.iterations)
    sphere = Sphere(radius)
    left = stop.max_evals - int(result.evaluations)
    points, ev, report = settle_residuals(result.points, density, surface=sphere,
                                          tol=stop.tol, degree=degree,
                                          max_rounds=max(0, min(16, left - 2)),
                                          progress=progress)
    used = int(result.evaluations) + report["evaluations"]
    report = {k: (round(v, 3) if k == "seconds" else v) for k, v in report.items()}
    seconds = float(result.seconds) + report["seconds"]
    if report["converged"] or used >= stop.max_evals:
        exact = _exact_evaluation(points, density, radius=radius, degree=degree, base=ev)
        del ev
        done = bool(report["converged"])
        message = ((f"converged: r_rms = {float(exact.r_rms):.3e} (tol {stop.tol:.1e}) after "
                    if done else
                    f"not converged: r_rms = {float(exact.r_rms):.3e} (tol {stop.tol:.1e}), "
                    f"max_evals reached, after ")
                   + f"{report['rounds']} local rounds from iteration {at} of the finest level")
        return dataclasses.replace(
            result, points=points, energy=float(exact.energy), r_max=float(exact.r_max),
            r_rms=float(exact.r_rms), grad_scaled=float(exact.grad_scaled),
            grad_sqrt_scaled=float(exact.grad_sqrt_scaled), evaluations=used + 1,
            converged=done, message=message, seconds=seconds), report
    del ev
    base = {"evaluations": used, "iterations": int(result.iterations), "seconds": seconds,
            "at": at, "info": {"levels": result.info.get("levels")} if levels else {}}
    cont = _continue(points, density, n=len(points), stop=stop, rng=rng, progress=progress,
                     where=where, method=method, checkpoint=checkpoint, resume=resume,
                     extra=extra, base=_json_safe(base), report=report)
    return cont, report


def _json_safe(obj):
    """``obj`` through JSON (numpy scalars become numbers)."""
    return json.loads(json.dumps(obj, default=lambda o: o.item() if hasattr(o, "item")
                                 else str(o)))


def _signature(width: CellWidth, radius: float) -> str:
    return json.dumps({"width": width.describe(), "radius": radius}, sort_keys=True)


def _read_sidecar(path: str) -> dict:
    """A grid checkpoint's sidecar: a JSON object, or an InputError naming the file."""
    try:
        with open(path, encoding="utf-8") as fh:
            stored = json.load(fh)
    except (OSError, ValueError) as exc:   # unreadable, truncated, not JSON or not UTF-8
        raise InputError(f"{path!r} cannot be read ({type(exc).__name__}: {exc}); remove it "
                         "and the checkpoint, or change --checkpoint") from None
    if not isinstance(stored, dict):
        raise InputError(f"{path!r} is corrupt: {json.dumps(stored)[:40]} is not a JSON "
                         "object; remove it and the checkpoint, or change --checkpoint")
    return stored


def _sidecar_differences(stored: dict, *, sig: str, method: str, options: dict,
                         seed: int | None, n_cells: int | None = None) -> list[str]:
    """What a checkpoint's sidecar says that this run does not: ``"width fine_km 15, not
    20"`` and the like (empty when the run may resume)."""
    out = []
    try:
        old = json.loads(stored.get("signature") or "{}")
    except (TypeError, ValueError):
        old = {}
    if not isinstance(old, dict):
        old = {}
    new = json.loads(sig)
    if old.get("radius") != new.get("radius"):
        out.append(f"radius {old.get('radius')} m, not {new.get('radius')} m")
    ow, nw = old.get("width") or {}, new.get("width") or {}
    if not isinstance(ow, dict):
        ow = {"width": ow}
    if ow != nw:
        keys = sorted(set(ow) | set(nw), key=str)
        changed = [f"{k} {ow.get(k)!r}, not {nw.get(k)!r}" for k in keys
                   if ow.get(k) != nw.get(k)]
        out.append("width " + ", ".join(changed[:4]) + (", ..." if len(changed) > 4 else ""))
    if stored.get("method") != method:
        out.append(f"method {stored.get('method')!r}, not {method!r}")
    if stored.get("options", {}) != json.loads(json.dumps(options)):
        out.append(f"options {stored.get('options', {})}, not {options}")
    if seed is not None and stored.get("seed") is not None and stored["seed"] != seed:
        out.append(f"seed {stored['seed']}, not {seed}")
    if n_cells is not None:
        # a first run without -n stored its resolution-driven count as n (its n_cells None):
        # an -n that differs from it had been ignored on resume
        before = stored.get("n_cells")
        before = stored.get("n") if before is None else before
        if before is not None and int(before) != int(n_cells):
            out.append(f"cells {before}, not {n_cells} (-n)")
    return out


def generate_grid(width: CellWidth, *, radius: float = MPAS_EARTH_RADIUS,
                  n_cells: int | None = None, start="auto", method: str = "auto",
                  stop: StopRule | None = None, rng=0, progress=None,
                  checkpoint: str | os.PathLike | None = None, resume: bool = False,
                  checkpoint_every: int = 10, checkpoint_seconds: float | None = 60.0,
                  surface=None, relax: bool = True, settle: bool = True) -> Grid:
    """Generate an SCVT grid for a target cell width.

    Parameters
    ----------
    width : CellWidth
        Target cell width (km).
    radius : float, optional
        Sphere radius (m); MPAS's 6,371,229 m by default.
    n_cells : int, optional
        Number of cells, reached exactly (also through the multilevel cascade); default
        :func:`estimate_cell_count` (then the cascade's own count, within 1 % of it).
    start : str or (n, 3) array_like, optional
        ``"auto"``, ``"icosahedral"``, ``"geodesic"``, ``"fibonacci"``, ``"density"`` (see
        :func:`starting_points`) or explicit generators on the sphere of ``radius``.
    method : str, optional
        A key of :data:`sphcvt.optimize.METHODS`, or ``"auto"``: :data:`GRID_METHOD`, inside
        the multilevel cascade (depth from :func:`sphcvt.optimize.multilevel.auto_levels`)
        for density-adapted starts of at least :data:`MULTILEVEL_MIN_CELLS` cells.
        ``"multilevel"`` forces the cascade (at least one refinement).
    stop : StopRule, optional
        Default ``StopRule(tol=1e-4, criterion="r_rms", max_evals=GRID_MAX_EVALS)``.
    rng : numpy.random.Generator or int, optional
        Seed for the density-adapted start and the optimizer.
    progress : tqdm-like, optional
        Advanced once per optimizer iteration.
    checkpoint : path, optional
        The optimizer's checkpoint (``.npz``, written atomically every ``checkpoint_every``
        iterations, every minute and on Ctrl-C), with a sidecar ``<checkpoint>.grid.json``
        describing the grid.
    resume : bool, optional
        Start from ``checkpoint`` if it exists (it must have been made for the same width and
        radius).
    checkpoint_every : int, optional
        Iterations between checkpoints.
    checkpoint_seconds : float or None, optional
        Also checkpoint after this many seconds of wall-clock time (None: by count only).
    surface : Sphere, optional
        The sphere of ``radius`` the optimizer works on (e.g. a
        :class:`sphcvt.distributed.DistributedSphere`, to generate on a Dask cluster);
        default ``Sphere(radius)``.
    relax : bool, optional
        Afterwards, relax the spots a converged optimizer left with obtuse Delaunay triangles
        or nearly degenerate Voronoi vertices by local Lloyd iterations
        (:func:`sphcvt.grids.relax.relax_spots`, kept only if r_rms stays within ``stop``'s
        tolerance; reported under ``relax``, and the report's r_rms, r_max, energy and
        message are then the relaxed mesh's); a mesh without such spots, and an unconverged
        run, are left as they are.
    settle : bool, optional
        For a variable width (the ``r_rms`` criterion, a tolerance of at least
        :data:`SETTLE_MIN_TOL`): stop the optimizer's
        finest level after :data:`SETTLE_AFTER` iterations, once at most :data:`SETTLE_SHARE`
        of its cells are above the tolerance, settle those cells by local Lloyd rounds
        (:func:`sphcvt.grids.relax.settle_residuals`), and optimise on from there when that did
        not reach the tolerance (reported under ``settle``).  With a checkpoint, the later
        optimisation writes ``<checkpoint>.settled.npz``; a resume redoes the settling
        (deterministic) and resumes that file.

    Returns
    -------
    Grid
    """
    if not isinstance(width, CellWidth):
        raise TypeError(f"width must be a CellWidth, got {type(width).__name__}")
    radius = sphere_radius(radius)
    seed = int(rng) if isinstance(rng, numbers.Integral) and not isinstance(rng, bool) else None
    rng = as_generator(rng)
    if stop is None:
        stop = StopRule(tol=1e-4, criterion="r_rms", max_evals=GRID_MAX_EVALS)
    if not isinstance(stop, StopRule):
        raise TypeError(f"stop must be a StopRule, got {type(stop).__name__}")
    checkpoint_every = positive_int(checkpoint_every, name="checkpoint_every")
    if surface is not None:
        from ..surfaces import Sphere

        if not isinstance(surface, Sphere) or surface.radius != radius:
            raise InputError(f"surface must be a Sphere of radius {radius:g}, got {surface!r}")
    resume = as_flag(resume, name="resume")
    relax = as_flag(relax, name="relax")
    settle = as_flag(settle, name="settle")
    if resume and checkpoint is None:
        raise InputError("resume=True needs a checkpoint path")
    t0 = time.perf_counter()
    if n_cells is not None:
        n_cells = positive_int(n_cells, name="n_cells", minimum=4)
        check_generator_count(n_cells, name="n_cells")
    estimate = estimate_cell_count(width, radius=radius)
    if n_cells is None:
        check_generator_count(estimate, name="width",
                              what=f"the {estimate:,} cells of {width.name} (its "
                                   "estimate_cell_count; give n_cells or a coarser width)")
    n = estimate if n_cells is None else n_cells

    name, func = pick_method("auto" if method in ("multilevel", "auto") else method)
    kind = start if isinstance(start, str) else "given"
    if kind == "auto":
        kind = "density" if not width.constant else "auto"
    levels = 0
    options: dict = {}
    if method == "multilevel" or (method == "auto" and kind == "density"
                                  and n >= MULTILEVEL_MIN_CELLS):
        from ..optimize.multilevel import auto_levels, coarse_count

        levels = auto_levels(n, constant=width.constant)
        if method == "multilevel":
            levels = max(1, levels)
        if levels:
            options = {"levels": levels, "optimizer": name}
            if n_cells is not None:  # a count the user fixed is reached exactly
                options["n"] = int(n)
            name, func = "multilevel", get_method("multilevel")
            n = coarse_count(n, levels)  # the cascade starts from the coarse set
    density = width.density()
    sig = _signature(width, radius)
    sidecar = None if checkpoint is None else os.fspath(checkpoint) + ".grid.json"
    extra = {}
    if checkpoint is not None:
        # the optimizer checkpoints its full state (exact resume); the grid's own description
        # lives in a sidecar file, checked before resuming
        resuming = bool(resume) and os.path.exists(os.fspath(checkpoint))
        if resuming:
            if not os.path.exists(sidecar):
                raise InputError(f"checkpoint {os.fspath(checkpoint)!r} has no {sidecar!r}; it "
                                 "was not written by generate_grid")
            stored = _read_sidecar(sidecar)
            differs = _sidecar_differences(stored, sig=sig, method=name, options=options,
                                           seed=seed, n_cells=n_cells)
            if differs:
                raise InputError(f"checkpoint {os.fspath(checkpoint)!r} was written for another "
                                 f"grid or method: {'; '.join(differs)}; resume with the same options, or "
                                 "remove it or change --checkpoint")
            stored_start = stored.get("start", "auto")
            counts = [stored.get(k, n) for k in ("n", "n_started")]
            if not isinstance(stored_start, str) or any(
                    isinstance(c, bool) or not isinstance(c, int) or c < 4 for c in counts):
                raise InputError(f"{sidecar!r} is corrupt: start {stored_start!r} and n "
                                 f"{counts[0]!r}, {counts[1]!r} (a word and counts >= 4); "
                                 "remove it and the checkpoint, or change --checkpoint")
            n = counts[1] if "n_started" in stored else counts[0]
            if stored_start != "given":
                start = stored_start
            elif isinstance(start, str):   # the checkpoint holds the points: a start of n
                start = "fibonacci"
            if "n_started" not in stored and name != "multilevel":
                # a sidecar written before it recorded the start's own count has the
                # estimate (727 for the icosahedral 642): the optimizer checkpoint's count
                from ..optimize.checkpoint import checkpoint_header

                saved_n = checkpoint_header(checkpoint).get("signature", {}).get("n")
                if isinstance(saved_n, int) and not isinstance(saved_n, bool) and saved_n >= 4:
                    n = saved_n
        extra = {"checkpoint": checkpoint, "checkpoint_every": checkpoint_every,
                 "checkpoint_seconds": checkpoint_seconds, "resume": resuming}
    if isinstance(start, str):
        pts, start_kind = starting_points(width, n, radius=radius, kind=start,
                                          rng=np.random.default_rng(rng.integers(2**63)),
                                          # a resume restarts from the stored count exactly
                                          # (what "auto" picks may change between versions)
                                          exact=(n_cells is not None or bool(extra.get("resume")))
                                          and name != "multilevel")
    else:
        pts = validate_sphere_points(start, radius=radius, name="start")
        start_kind = "given"
    if extra.get("resume"):
        start_kind += " (resumed)"
    elif checkpoint is not None:
        from .._io import atomic_write_json

        atomic_write_json(sidecar, {"signature": sig, "method": name, "options": options,
                                    "start": start if isinstance(start, str) else "given",
                                    "n": int(n), "n_started": int(len(pts)),
                                    "n_cells": None if n_cells is None else int(n_cells),
                                    "seed": seed})
        for stale in _settled_paths(checkpoint):  # an earlier run's settling is not this one's
            if os.path.exists(stale):
                os.remove(stale)
    from ..surfaces import Sphere

    target = options.get("n", 4**levels * (len(pts) - 2) + 2) if levels else len(pts)
    where = {"radius": radius} if surface is None else {"surface": surface}
    # the settling's local rounds run on the plain sphere in this process (a distributed
    # sphere's grids optimise as they did)
    settling = (bool(settle) and not width.constant and stop.criterion == "r_rms"
                and stop.tol >= SETTLE_MIN_TOL and (surface is None or type(surface) is Sphere))
    later_method = options.get("optimizer", name)
    settled = None
    record = _settled_paths(checkpoint)[1] if checkpoint is not None else None
    if settling and extra.get("resume") and all(os.path.exists(p) for p in
                                                 _settled_paths(checkpoint)):
        # the run was settled and then optimised on: resume that optimisation
        try:
            with open(record) as fh:
                saved = json.load(fh)
            settled = saved["settle"]
            _ = (int(saved["base"]["evaluations"]), int(saved["base"]["at"]))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(f"checkpoint record {record!r} is unreadable ({exc}); remove it "
                             f"and {_settled_paths(checkpoint)[0]!r} to redo the settling"
                             ) from None
        result = _continue(None, density, n=int(target),
                           stop=stop, rng=rng, progress=progress, where=where,
                           method=later_method, checkpoint=checkpoint, resume=True,
                           extra=extra, base=saved["base"], report=settled)
    else:
        result = func(pts, density, stop=stop, rng=rng, progress=progress, **where, **extra,
                      **options, **({"callback": _stop_to_settle(SETTLE_AFTER, stop.tol,
                                                                 SETTLE_SHARE)}
                                   if settling else {}))
        if settling and result.message == "stopped by callback":
            result, settled = _settle(result, density, radius=radius, stop=stop, rng=rng,
                                      progress=progress, where=where, method=later_method,
                                      checkpoint=checkpoint, resume=bool(extra.get("resume")),
                                      extra=extra)
    if len(result.points) != target:  # the multilevel cascade always ends on the finest level
        raise RuntimeError(f"optimizer returned {len(result.points)} points, expected {target}")
    diagram = SphereVoronoi(result.points, radius=radius, check_duplicates=False)
    r_max, r_rms, energy = float(result.r_max), float(result.r_rms), float(result.energy)
    message = result.message
    relaxed = None
    if relax and not result.converged:
        relaxed = {"kept": False, "reason": "the optimizer did not converge: an unconverged "
                   "mesh is resumed or optimised further, not relaxed in spots"}
    elif relax:
        from ..surfaces import Sphere
        from .relax import has_spots, relax_spots

        spotted = has_spots(result.points, diagram)
        if spotted:
            del diagram   # its memory is the relaxation's: rebuilt below
        points, ev, relaxed = relax_spots(result.points, density, surface=Sphere(radius),
                                          tol=stop.tol if stop.criterion == "r_rms" else
                                          float(result.r_rms),
                                          diagram=None if spotted else diagram,
                                          degree=result.info.get("degree"))
        if spotted:
            diagram = SphereVoronoi(points, radius=radius, check_duplicates=False)
        if relaxed["kept"]:
            ev = _exact_evaluation(points, density, radius=radius,
                                   degree=result.info.get("degree"), base=ev)
            r_max, r_rms, energy = float(ev.r_max), float(ev.r_rms), float(ev.energy)
            message += (f"; then {relaxed['obtuse_before']} obtuse triangles and "
                        f"{relaxed['short_edges_before']} short Voronoi edges relaxed to "
                        f"{relaxed['obtuse_after']} and {relaxed['short_edges_after']}: "
                        f"r_rms = {r_rms:.3e}")
        relaxed = {k: (round(v, 3) if k == "seconds" else v) for k, v in relaxed.items()}
    report = {
        "width": width.describe(),
        "radius_m": radius,
        "n_cells": int(diagram.n_cells),
        "n_cells_estimated": int(estimate),
        "start": start_kind,
        "method": name if not levels else f"multilevel({levels} levels, {options['optimizer']})",
        "iterations": int(result.iterations),
        "evaluations": int(result.evaluations),
        "converged": bool(result.converged),
        "message": message,
        "r_max": r_max,
        "r_rms": r_rms,
        "energy": energy,
        "optimizer_seconds": float(result.seconds),
        "seconds": time.perf_counter() - t0,
    }
    if settled is not None:
        report["settle"] = settled
    if relaxed is not None:
        report["relax"] = relaxed
    return Grid(points=diagram.points, radius=radius, width=width, diagram=diagram,
                report=report)
