"""Local Lloyd relaxation of the spots where a spherical CVT still has obtuse Delaunay
triangles or nearly degenerate Voronoi vertices.

An optimizer stopped at ``r_rms <= 1e-4`` on a variable-resolution width leaves a few dozen
places in the transition zone that are still rearranging (``r_max`` ~ 1e-2 there): their
Delaunay triangles can be obtuse, which MPAS does not accept (TRiSK and the vertex operators
take each Voronoi vertex to lie inside its triangle), and Voronoi edges can be nearly zero
(cellQuality ~ 1e-2).  Converging the whole mesh further costs ~3x the run (``--tol 1e-5``);
these spots only need their own neighbourhood relaxed -- the converged CVT has neither
(``validation/cvt_defect_quality.py``: no obtuse triangle, cellQuality >= 0.17 at 60-15 km x4).

:func:`relax_spots` takes the generators around every spot (the corners of an obtuse triangle,
the two cells of a Voronoi edge shorter than :data:`SHORT_EDGE` times its Delaunay edge) and
``rings`` rings of Delaunay neighbours (the *free* cells), with ``halo`` further rings held
fixed, and moves the free generators to their cells' constrained centroids ``iterations``
times (Lloyd's map, evaluated on that patch alone -- the free cells' Voronoi cells are the
global ones while the halo holds all their neighbours), then fewer times on two wider rings (so
that the mismatch at the fixed halo spreads out instead of staying as residual), pass after
pass while the spots decrease.  The best pass is kept, and only if no kind of spot increased,
the global energy did not rise (Lloyd's map with the other generators fixed lowers it, but for
its quadrature's error) and r_rms stays within the optimizer's tolerance.  A
triangle still obtuse by at most :data:`NUDGE_MAX_DEGREES` then has its obtuse corner moved
outward to :data:`NUDGE_TARGET_DEGREES` by at most :data:`NUDGE_MAX_MOVE` of its cell's size
(reported: how many, and the largest move).  Meshes whose spots' neighbourhoods hold more than
``max_share`` of the cells are left alone: they are unconverged, not spotted.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import InputError
from .._threads import run_ranges
from .._validate import positive_int
from .._vectors import unit_rows

__all__ = ["relax_spots", "settle_residuals", "settle_share", "has_spots", "obtuse_triangles",
           "closing_points", "SHORT_EDGE"]

#: rows per piece of the mesh-wide tests
CHUNK = 1 << 20

#: the largest share of the mesh :func:`settle_residuals` frees in a round: beyond it the
#: residual is not in spots, and local rounds would be global Lloyd steps (60-15 km: 24 % at
#: the finest level's 100th iteration)
SETTLE_MAX_SHARE = 0.6




def obtuse_triangles(points: np.ndarray, triangles: np.ndarray, *,
                     max_angle: float = 90.0) -> np.ndarray:
    """Which Delaunay triangles have a spherical angle above ``max_angle``.

    At 90 degrees (the default) the test is the sign of the tangents' dot product at each
    corner, compiled (the angle exceeds 90 degrees where it is negative).  That dot product
    is the one :func:`~sphcvt.sphere.voronoi.triangle_angles` takes the arctangent of, with
    the same arithmetic in the same order, so the two tests differ only for an angle whose
    arctangent rounds to exactly pi/2 (200,000 triangles within 1e-11 rad of a right angle
    per edge length 0.1, 2.4e-3 and 1.6e-4: 0, 1 and 0 such); other limits compare the
    angles.  It is stricter than :func:`~sphcvt.grids.quality.is_obtuse` (the reports'
    test), which lets a right angle's rounding pass: what relaxation leaves, no report calls
    obtuse.

    Parameters
    ----------
    points : (n, 3) float
        Generators (any radius).
    triangles : (nt, 3) int
        Their Delaunay triangles.
    max_angle : float, optional
        Degrees.

    Returns
    -------
    (nt,) bool
    """
    from ..sphere._kernels import obtuse_rows
    from ..sphere.voronoi import triangle_angles

    u = np.ascontiguousarray(unit_rows(points))
    t = np.asarray(triangles)
    if t.size == 0 and (t.ndim == 1 or len(t) == 0):   # no triangles, e.g. []
        t = np.empty((0, 3), dtype=np.int64)
    if t.ndim != 2 or t.shape[1] != 3 or t.dtype.kind not in "iu":
        raise InputError(f"triangles must be an (nt, 3) integer array, got shape {t.shape} "
                         f"of {t.dtype}")
    if len(t) and not (int(t.min()) >= 0 and int(t.max()) < len(u)):
        raise InputError(f"triangles index {len(u)} points: entries must be in [0, {len(u)})")
    out = np.empty(len(t), dtype=bool)
    if float(max_angle) == 90.0:
        t = np.ascontiguousarray(t, dtype=np.int64 if t.dtype.itemsize > 4 else np.int32)
        run_ranges(lambda lo, hi: obtuse_rows(u, t, out, lo, hi), len(t))
        return out
    for a in range(0, len(t), CHUNK):   # in pieces: a 2.6M-cell mesh's temporaries stay small
        s = t[a:a + CHUNK]
        out[a:a + CHUNK] = triangle_angles(u[s[:, 0]], u[s[:, 1]], u[s[:, 2]]).max(axis=1) \
            > np.radians(max_angle)
    return out


#: a Voronoi edge shorter than this fraction of its Delaunay edge marks a spot too (a nearly
#: degenerate Voronoi vertex: cellQuality and dvEdge / dcEdge near 0)
SHORT_EDGE = 0.1


def _spots(points: np.ndarray, evaluation) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(triangles, seed cells, obtuse triangles, short Voronoi edges) of an evaluation (or a
    SphereVoronoi): the seeds are the corners of obtuse triangles and the two cells of each
    Voronoi edge below SHORT_EDGE times its Delaunay edge."""
    from ..sphere.moments import voronoi_edges

    u = np.ascontiguousarray(unit_rows(points))
    tri = _triangles_of(evaluation)
    cells, ev_, v = voronoi_edges(evaluation)
    obtuse = obtuse_triangles(u, tri)
    short = np.empty(len(cells), dtype=bool)
    for a in range(0, len(cells), CHUNK):
        c = np.asarray(cells[a:a + CHUNK])
        e = np.asarray(ev_[a:a + CHUNK])   # the Voronoi edge's two vertices
        short[a:a + CHUNK] = (np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
                              < SHORT_EDGE * np.linalg.norm(u[c[:, 0]] - u[c[:, 1]], axis=1))
    seeds = np.zeros(len(u), dtype=bool)
    seeds[tri[obtuse].ravel()] = True
    seeds[np.asarray(cells)[short].ravel()] = True
    return tri, seeds, int(obtuse.sum()), int(short.sum())


def has_spots(points: np.ndarray, diagram) -> bool:
    """Whether the diagram of ``points`` (a :class:`SphereVoronoi`) has an obtuse Delaunay
    triangle or a Voronoi edge below :data:`SHORT_EDGE` of its Delaunay edge."""
    return bool(_spots(np.asarray(points, dtype=float), diagram)[1].any())


def _grow(adj, mask: np.ndarray, rings: int) -> np.ndarray:
    for _ in range(rings):
        mask = mask | (adj @ mask.astype(np.int8) > 0)
    return mask


#: closing points lie at least this many local spacings (nearest-neighbour distances) from
#: every patch point, on a Fibonacci set this many largest spacings apart or coarser (at most
#: as many points as the patch, at least :data:`CLOSING_MIN`)
CLOSING_GAP = 3.0
#: the fewest points of the Fibonacci set closing a patch
CLOSING_MIN = 32


def closing_points(u: np.ndarray) -> np.ndarray:
    """Unit points that close a patch ``u (m, 3)`` (unit vectors) to a set covering the sphere.

    A patch of cells (spots with their rings and halo) is a set within parts of the sphere:
    its convex hull is no spherical Delaunay triangulation, so every evaluation of it took the
    general diagram path (a fresh Voronoi diagram each Lloyd step).  Points of a Fibonacci set
    ``CLOSING_GAP`` times the patch's largest spacing apart, kept where they lie more than
    ``CLOSING_GAP`` local spacings from every patch point, fill the rest of the sphere; the
    set has no more points than the patch (at least :data:`CLOSING_MIN`), as far from a
    small patch they only close the hull (the 60-15 km relaxation's last pass: 300 patch
    points of 15 km would have taken 65,525, 99.5 % of each step's work).  The
    hull is then a Delaunay triangulation that later steps repair by flips.  On a mesh near
    a CVT they are no Delaunay neighbours of a free cell (they lie beyond three spacings of
    every patch point), so the free cells' Voronoi cells -- and their centroids, bitwise: a
    cell's moments do not depend on its edges' order -- are those without them (measured on
    the 60-15 km mesh: 22,375 free cells of a 42,596-cell patch, 40 steps, 2.3 s against
    3.7 s CPU); :func:`_patch_lloyd` checks that at every step and goes on without them
    where it fails (uneven or unconverged sets: a review found 8-22 such free cells on
    random points).

    Returns
    -------
    (k, 3) float
        The closing points (unit vectors; possibly none).
    """
    from scipy.spatial import cKDTree

    from ..sphere.pointsets import fibonacci

    if len(u) < 2:
        return np.empty((0, 3))
    tree = cKDTree(u)
    spacing = tree.query(u, k=2)[0][:, 1]
    big = float(spacing.max())
    if not big > 0.0:
        return np.empty((0, 3))
    k = int(min(1 << 16, len(u), np.ceil(4.0 / (CLOSING_GAP * big) ** 2)))
    k = max(k, CLOSING_MIN)
    g = fibonacci(k)
    d, j = tree.query(g)
    return g[d > CLOSING_GAP * spacing[j]]


def _patch_lloyd(z: np.ndarray, adj, free: np.ndarray, halo: int, steps: int, surface, rho,
                 options: dict) -> int:
    """Lloyd's map ``steps`` times on the ``free`` generators of ``z`` (in place), evaluated
    on the free cells and ``halo`` rings of fixed neighbours alone: while the halo holds all
    their neighbours the free cells' Voronoi cells are the global ones.  On the sphere the
    patch is closed by :func:`closing_points` (the repair path instead of a new diagram each
    step).  Returns the cells evaluated per step."""
    from ..surfaces import Sphere

    patch = np.flatnonzero(_grow(adj, free, halo))
    mine = np.flatnonzero(free[patch])
    p = z[patch].copy()
    closed = type(surface) is Sphere
    if closed:
        R = surface.radius
        p = np.concatenate([p, closing_points(p / R) * R])
        closed = len(p) > len(patch)
        is_mine = np.zeros(len(p), dtype=bool)
        is_mine[mine] = True
    local = surface.evaluator(rho, **options)
    for _ in range(steps):
        ev = local.evaluate(p)
        if closed and not _closing_points_apart(ev, is_mine, len(patch)):
            # a closing point became a Delaunay neighbour of a free cell (a mesh far from
            # centroidal, uneven spacing): the rest of the steps on the open patch
            p = p[:len(patch)]
            closed = False
            local = surface.evaluator(rho, **options)
            ev = local.evaluate(p)
        p[mine] = ev.constrained_centroids[mine]
    z[patch[mine]] = p[mine]
    return len(patch)


def _closing_points_apart(evaluation, is_mine: np.ndarray, n_patch: int) -> bool:
    """Whether no Delaunay triangle of ``evaluation`` joins a free cell (``is_mine``) and a
    closing point (index ``>= n_patch``); False when the evaluation has no triangulation."""
    tr = getattr(evaluation, "triangulation", None)
    if tr is None:
        return False
    t = np.asarray(tr.triangles)
    closing = (t >= n_patch).any(axis=1)
    return not bool(is_mine[t[closing]].any())


def _adjacency(triangles: np.ndarray, n: int):
    from scipy.sparse import coo_matrix

    t = np.asarray(triangles, dtype=np.int64)
    a = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    b = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    adj = coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(n, n)).tocsr()
    return ((adj + adj.T) > 0).astype(np.int8)


#: optimizer evaluations :func:`relax_spots` may spend to bring a relaxed mesh's r_rms back
#: within the tolerance (the 60-15 km mesh at --tol 1e-5: 5, from 1.04e-5 to 9.4e-6, its 4
#: obtuse triangles and 4 short edges staying 0)
POLISH_EVALUATIONS = 50


def _polish(points, rho, surface, tol: float, max_evals: int, options: dict):
    """P-L-BFGS from ``points`` to ``r_rms <= tol`` within ``max_evals`` evaluations; the
    points, their evaluation (with ``options``) and the evaluations used."""
    from ..optimize import StopRule, get_method

    res = get_method("plbfgs")(points, rho, surface=surface,
                               stop=StopRule(tol=tol, max_evals=int(max_evals)),
                               degree=options.get("degree"))
    ev = surface.evaluator(rho, **options).evaluate(res.points)
    used = int(res.evaluations) + int(res.info.get("degree_probe_evaluations", 0)) + 1
    return np.asarray(res.points), ev, used


def relax_spots(points, density=None, *, surface, rings: int = 6, halo: int = 3,
                iterations: int = 100, passes: int = 6, tol: float = 1e-4,
                diagram=None, evaluation=None, nudge: bool = True,
                max_share: float = 0.5, polish: int = POLISH_EVALUATIONS,
                degree: int | None = None) -> tuple[np.ndarray, object, dict]:
    """Relax the neighbourhoods of obtuse Delaunay triangles and short Voronoi edges by local
    Lloyd iterations (see the module docstring).

    Parameters
    ----------
    points : (n, 3) float
        Generators on ``surface``: a converged optimizer's result.
    density : Density or callable, optional
        The density the generators were optimised for (default ρ = 1).
    surface : Sphere
        The sphere (the evaluator settings follow :meth:`Sphere.evaluator_defaults`).
    rings, halo : int, optional
        Rings of Delaunay neighbours that move with a spot's cells, and rings held fixed
        around them.
    iterations, passes : int, optional
        Lloyd steps per pass; passes over the spots left.
    tol : float, optional
        The optimizer's tolerance on r_rms: the result is kept only if its r_rms stays at or
        below ``max(tol, r_rms of points)`` (and the evaluator interpolates the density as the
        optimizer's did).
    diagram : SphereVoronoi, optional
        The diagram of ``points``: when it has no spot nothing is evaluated.
    evaluation : Evaluation, optional
        The optimizer's last evaluation of ``points`` (saves one).
    nudge : bool, optional
        Afterwards, move the obtuse corner of each triangle still obtuse by at most
        :data:`NUDGE_MAX_DEGREES` outward until its angle is :data:`NUDGE_TARGET_DEGREES`, by
        at most :data:`NUDGE_MAX_MOVE` of its cell's size (kept when the obtuse triangles fall,
        none grows more obtuse, the short edges do not grow and r_rms stays within ``tol``).
    max_share : float, optional
        Spots whose free cells exceed this share of the mesh are left (not a converged mesh
        with a few unconverged spots, but an unconverged one).
    polish : int, optional
        When the relaxed mesh has fewer spots but its r_rms exceeds the limit, up to this many
        P-L-BFGS evaluations from it toward the limit; kept when r_rms is then within it and
        no kind of spot increased (0: never).
    degree : int, optional
        The quadrature degree (the optimizer's); default the evaluator's.

    Returns
    -------
    points : (n, 3) float
        The relaxed generators (``points`` itself when nothing improved).
    evaluation : Evaluation or None
        The global evaluation of the returned points (None when nothing was evaluated).
    report : dict
        ``obtuse_before``, ``obtuse_after``, ``short_edges_before``, ``short_edges_after``
        (Voronoi edges below :data:`SHORT_EDGE`), ``moved`` (free cells of the kept passes),
        ``passes``, ``nudged`` (generators), ``nudge_max`` (the largest nudge over the cell's
        size sqrt(area)), ``r_rms_before``, ``energy_change`` (relative), ``evaluations``
        (global ones, the polish's included) and ``patch_evaluations``,
        ``polish_evaluations`` and ``polished`` (when it tried), ``kept``, ``reason`` (why
        not, if not), ``seconds``.
    """
    from ..density import as_density
    from ..surfaces import Sphere

    if not isinstance(surface, Sphere):
        raise InputError(f"surface must be a Sphere, got {surface!r}")
    rings = positive_int(rings, name="rings")
    halo = positive_int(halo, name="halo", minimum=2)
    iterations = positive_int(iterations, name="iterations")
    passes = positive_int(passes, name="passes")
    polish = positive_int(polish, name="polish", minimum=0)
    max_share = SETTLE_MAX_SHARE if max_share is None else max_share
    if not (0 < float(max_share) <= 1):
        raise InputError(f"max_share must be in (0, 1], got {max_share!r}")
    t0 = time.perf_counter()
    z = np.array(points, dtype=float)
    n = len(z)
    report = {"obtuse_before": 0, "obtuse_after": 0, "short_edges_before": 0,
              "short_edges_after": 0, "moved": 0, "passes": 0, "nudged": 0,
              "nudge_max": 0.0, "energy_change": 0.0, "evaluations": 0,
              "patch_evaluations": 0, "kept": False, "reason": "no spots"}

    def done(p, e):
        report["seconds"] = time.perf_counter() - t0
        return p, e, report

    if diagram is not None:
        _, seeds, n_obtuse, n_short = _spots(z, diagram)
        report.update(obtuse_before=n_obtuse, obtuse_after=n_obtuse,
                      short_edges_before=n_short, short_edges_after=n_short)
        if not seeds.any():
            return done(np.asarray(points), evaluation)
    rho = as_density(density)
    options = dict(surface.evaluator_defaults(rho, tol))
    if degree is not None:
        options["degree"] = positive_int(degree, name="degree")

    def evaluate(x):
        report["evaluations"] += 1
        return surface.evaluator(rho, **options).evaluate(x)

    ev0 = evaluation if evaluation is not None else evaluate(z)
    tri, seeds, n_obtuse, n_short = _spots(z, ev0)
    r0 = float(ev0.r_rms)
    report.update(obtuse_before=n_obtuse, obtuse_after=n_obtuse, short_edges_before=n_short,
                  short_edges_after=n_short, r_rms_before=r0)
    if not seeds.any():
        return done(np.asarray(points), ev0)
    r_limit = max(float(tol), r0)
    best = (z, ev0, tri, seeds, (n_obtuse, n_short))   # the best state so far: fewest spots
    moved = np.zeros(n, dtype=bool)
    report["reason"] = ""
    for _ in range(passes):
        cur, _, tri_c, seeds_c, spots_c = best
        adj = _adjacency(tri_c, n)
        free = _grow(adj, seeds_c, rings)
        if free.sum() > max_share * n:
            report["reason"] = (f"the spots' neighbourhoods hold {int(free.sum())} of {n} "
                                "cells: not a converged mesh")
            break
        new = cur.copy()
        wide = free
        # Lloyd on the free cells, then on two wider rings with fewer steps: the mismatch the
        # fixed halo leaves at the free cells' edge spreads out instead of staying as residual
        for grow_by, steps in ((0, iterations), (3, iterations // 3), (6, iterations // 6)):
            wide = _grow(adj, free, grow_by) if grow_by else free
            _patch_lloyd(new, adj, wide, halo, max(steps, 1), surface, rho, options)
            report["patch_evaluations"] += max(steps, 1)
        report["passes"] += 1
        ev = evaluate(new)
        tri, seeds, n_obtuse, n_short = _spots(new, ev)
        if not (n_obtuse <= spots_c[0] and n_short <= spots_c[1]
                and (n_obtuse, n_short) != spots_c):
            break                                # keep the best pass, not the last
        moved |= wide
        best = (new, ev, tri, seeds, (n_obtuse, n_short))
        if not seeds.any():
            break
    new, ev, tri, seeds, (n_obtuse, n_short) = best
    unrelaxed = new is z   # no pass reduced the spots: the nudge may still mend a triangle
    if unrelaxed:
        report["reason"] = report["reason"] or "no pass reduced the spots"
        if not nudge:
            return done(np.asarray(points), ev0)
    change = (ev.energy - ev0.energy) / abs(ev0.energy)
    if (not unrelaxed and change <= ENERGY_SLACK and float(ev.r_rms) > r_limit
            and polish > 0):
        # fewer spots, but the fixed halos' mismatch left r_rms above the tolerance (a tight
        # one: --tol 1e-5 had 9.4e-6 -> 1.04e-5): a few optimizer steps from the relaxed mesh
        polished, ev_p, used = _polish(new, rho, surface, r_limit, polish, options)
        report["evaluations"] += used
        report["polish_evaluations"] = used
        report["polished"] = False
        tri_p, seeds_p, o_p, s_p = _spots(polished, ev_p)
        if (o_p <= n_obtuse and s_p <= n_short and float(ev_p.r_rms) <= r_limit
                and float(ev_p.energy) <= float(ev.energy) * (1.0 + ENERGY_SLACK)):
            new, ev, tri, seeds, n_obtuse, n_short = polished, ev_p, tri_p, seeds_p, o_p, s_p
            change = (ev.energy - ev0.energy) / abs(ev0.energy)
            report["polished"] = True
            moved |= np.any(polished != best[0], axis=1)
    # Lloyd's map with the other generators fixed lowers the energy but for the quadrature's
    # error; a larger rise means the patch missed a neighbour of a free cell
    if not unrelaxed and (change > ENERGY_SLACK or float(ev.r_rms) > r_limit):
        report.update(energy_change=float(change),
                      reason=("the relaxed mesh's energy rose" if change > ENERGY_SLACK else
                              f"its r_rms {float(ev.r_rms):.3g} exceeded {r_limit:.3g}"))
        return done(np.asarray(points), ev0)
    if nudge:
        bad = obtuse_triangles(new, tri)
        if bad.any():
            pushed, k, frac = _nudge(new, np.asarray(tri)[bad], ev.cell_areas)
            if k:
                ev2 = evaluate(pushed)
                tri2, _, o2, s2 = _spots(pushed, ev2)
                if (o2 < n_obtuse and s2 <= n_short
                        and _largest_angle(pushed, tri2) <= _largest_angle(new, tri)
                        and float(ev2.r_rms) <= r_limit):
                    new, ev, n_obtuse, n_short = pushed, ev2, o2, s2
                    change = (ev.energy - ev0.energy) / abs(ev0.energy)
                    report.update(nudged=k, nudge_max=frac)
                    unrelaxed = False
    if unrelaxed:
        return done(np.asarray(points), ev0)
    report.update(obtuse_after=n_obtuse, short_edges_after=n_short, moved=int(moved.sum()),
                  energy_change=float(change), kept=True, reason="")
    return done(new, ev)


def settle_residuals(points, density=None, *, surface, tol: float, rings: int = 3,
                     halo: int = 3, steps: int = 40, max_rounds: int = 16,
                     patience: int = 3, max_share: float | None = None,
                     degree: int | None = None, evaluation=None,
                     progress=None) -> tuple[np.ndarray, object, dict]:
    """Local Lloyd rounds on the cells whose centroidal residual exceeds ``tol``.

    On the finest level of a variable-resolution cascade the residual soon sits in a few per
    cent of the cells -- the transition zone's defects settling (60-15 km, 472,706 cells: the
    1 % largest residuals hold 80-94 % of ``r_rms^2`` from the 30th iteration on) -- while the
    optimizer takes 200-250 more global evaluations to bring ``r_rms`` from ~3e-4 to 1e-4.
    Each round here takes the cells with ``r_i > tol``, ``rings`` rings of Delaunay
    neighbours around them (the free cells) and ``halo`` rings held fixed, moves the free
    generators ``steps`` times to their cells' constrained centroids (evaluated on the patch
    alone, as :func:`relax_spots` does), and evaluates the whole mesh once.  Rounds go on
    from each other while the energy does not rise (Lloyd's map with the rest fixed lowers
    it) -- ``r_rms`` itself may rise for a round, as the fixed halo's mismatch moves outward --
    until ``r_rms <= tol``, ``patience`` rounds in a row without a new lowest ``r_rms``,
    ``max_rounds``, or a round whose free cells would exceed ``max_share`` of the mesh (the
    residual is then not in spots: local rounds would be global Lloyd steps); the state of the
    lowest ``r_rms`` is returned.

    Parameters
    ----------
    points : (n, 3) float
        Generators on ``surface``.
    density : Density or callable, optional
        The density (default ρ = 1).
    surface : Sphere
        The sphere.
    tol : float
        The target ``r_rms`` (and the residual above which a cell is a seed).
    rings, halo, steps, max_rounds : int, optional
        Free rings, fixed rings, Lloyd steps per round, rounds at most.
    patience : int, optional
        Rounds in a row without a new lowest ``r_rms`` after which the rounds stop.
    max_share : float, optional
        The largest share of free cells a round may have (default
        :data:`SETTLE_MAX_SHARE`).
    degree : int, optional
        The quadrature degree (the optimizer's); default the evaluator's.
    evaluation : Evaluation, optional
        An evaluation of ``points`` with the optimizer's settings (saves one).
    progress : tqdm-like, optional
        Told each round's r_rms (``set_postfix_str``); nothing is printed otherwise.

    Returns
    -------
    points : (n, 3) float
        The settled generators: those of the lowest ``r_rms`` (``points`` itself when no
        round lowered it).
    evaluation : Evaluation
        The global evaluation of the returned points.
    report : dict
        ``rounds`` (made), ``best_round`` (0: the input), ``r_rms_before``, ``r_rms_after``,
        ``energy_change`` (relative),
        ``evaluations`` (global), ``patch_evaluations``, ``reason`` (why the rounds stopped
        short, if a share limit stopped them), ``cell_evaluations`` (free and halo
        cells evaluated, summed over the Lloyd steps, over n: the work in global
        evaluations), ``moved`` (cells freed at least once), ``converged`` (``r_rms <= tol``),
        ``seconds``.
    """
    from ..density import as_density
    from ..surfaces import Sphere

    if not isinstance(surface, Sphere):
        raise InputError(f"surface must be a Sphere, got {surface!r}")
    tol = float(tol)
    if not (np.isfinite(tol) and tol > 0):
        raise InputError(f"tol must be a finite number > 0, got {tol!r}")
    rings = positive_int(rings, name="rings")
    halo = positive_int(halo, name="halo", minimum=2)
    steps = positive_int(steps, name="steps")
    max_rounds = positive_int(max_rounds, name="max_rounds", minimum=0)
    patience = positive_int(patience, name="patience")
    max_share = SETTLE_MAX_SHARE if max_share is None else max_share
    if not (0 < float(max_share) <= 1):
        raise InputError(f"max_share must be in (0, 1], got {max_share!r}")
    t0 = time.perf_counter()
    rho = as_density(density)
    options = dict(surface.evaluator_defaults(rho, tol))
    if degree is not None:
        options["degree"] = positive_int(degree, name="degree")
    z = np.array(points, dtype=float)
    n = len(z)
    report = {"rounds": 0, "best_round": 0, "evaluations": 0, "patch_evaluations": 0,
              "cell_evaluations": 0.0, "moved": 0, "reason": ""}
    if evaluation is None:
        evaluation = surface.evaluator(rho, **options).evaluate(z)
        report["evaluations"] += 1
    ev = evaluation
    r0, e0 = float(ev.r_rms), float(ev.energy)
    report["r_rms_before"] = r0
    moved = np.zeros(n, dtype=bool)
    cells = 0
    best = (z, r0)   # the points of the lowest r_rms (their evaluation is kept only if current)
    since = 0
    while (report["rounds"] < max_rounds and best[1] > tol and since < patience):
        adj, free = _settle_free(ev, tol, rings)
        if free.sum() > max_share * n:
            report["reason"] = (f"{int(free.sum())} of {n} cells would be free: the residual is "
                                "not in spots")
            break
        new = z.copy()
        cells += steps * _patch_lloyd(new, adj, free, halo, steps, surface, rho, options)
        report["patch_evaluations"] += steps
        ev_new = surface.evaluator(rho, **options).evaluate(new)
        report["evaluations"] += 1
        report["rounds"] += 1
        if not float(ev_new.energy) <= float(ev.energy) * (1.0 + ENERGY_SLACK):
            break                     # the patch missed a neighbour: keep what came before
        z, ev = new, ev_new
        del ev_new
        if progress is not None and hasattr(progress, "set_postfix_str"):
            progress.set_postfix_str(f"settling: round {report['rounds']}, "
                                     f"r_rms {float(ev.r_rms):.2e} (tol {tol:.0e})")
        moved |= free
        since += 1
        if float(ev.r_rms) < best[1]:
            best, since = (z, float(ev.r_rms)), 0
            report["best_round"] = report["rounds"]
    if best[0] is not z:       # a later round was not better: the best points, evaluated
        z = best[0]
        del ev
        ev = surface.evaluator(rho, **options).evaluate(z)
        report["evaluations"] += 1
    report.update(r_rms_after=float(ev.r_rms), converged=bool(float(ev.r_rms) <= tol),
                  energy_change=(float(ev.energy) - e0) / abs(e0) if e0 else 0.0,
                  cell_evaluations=cells / max(n, 1), moved=int(moved.sum()),
                  seconds=time.perf_counter() - t0)
    return (z if report["best_round"] else np.asarray(points)), ev, report


def _triangles_of(evaluation) -> np.ndarray:
    """The Delaunay triangles of a sphere evaluation (repair path or diagram path) or of a
    :class:`~sphcvt.sphere.voronoi.SphereVoronoi`."""
    tr = getattr(evaluation, "triangulation", None)
    if tr is not None:
        return np.asarray(tr.triangles)
    vor = evaluation if hasattr(evaluation, "edge_cells") else evaluation.diagram
    return np.asarray(vor.triangles)


def settle_share(evaluation, tol: float, *, rings: int = 3) -> tuple[float, float]:
    """(share of cells with a residual above ``tol``, share that :func:`settle_residuals`
    would free around them with ``rings`` rings) of a sphere evaluation."""
    above = evaluation.residuals > tol
    share = float(above.mean()) if len(above) else 0.0
    if not above.any():
        return share, 0.0
    return share, float(_settle_free(evaluation, tol, rings)[1].mean())


def _settle_free(evaluation, tol: float, rings: int):
    """(Delaunay adjacency, the cells with a residual above ``tol`` grown by ``rings`` rings):
    the free cells of a settling round."""
    adj = _adjacency(_triangles_of(evaluation), len(evaluation.residuals))
    return adj, _grow(adj, evaluation.residuals > tol, rings)


def _largest_angle(points: np.ndarray, triangles: np.ndarray) -> float:
    """The largest spherical angle (degrees) of the obtuse triangles (90 if none)."""
    from ..sphere.voronoi import triangle_angles

    bad = obtuse_triangles(points, triangles)
    if not bad.any():
        return 90.0
    u = unit_rows(points)
    t = np.asarray(triangles)[bad]
    return float(np.degrees(triangle_angles(u[t[:, 0]], u[t[:, 1]], u[t[:, 2]]).max()))


#: the energy the relaxation may add (relative): the quadrature's error in the Lloyd map's
#: centroids (a nearly vanishing density raised it by up to 1e-4 in a review's case; on the
#: grids' widths it falls every step)
ENERGY_SLACK = 1e-9
#: triangles still obtuse after the passes are nudged when their largest angle is at most this
#: (92 before: the settled 60-15 km mesh kept one 92.9 deg triangle, mended by a 4.5 % move)
NUDGE_MAX_DEGREES = 94.0
#: ... to this angle at the obtuse corner
NUDGE_TARGET_DEGREES = 89.5
#: ... by at most this share of the cell's size sqrt(area)
NUDGE_MAX_MOVE = 0.05


def _nudge(points: np.ndarray, tris: np.ndarray, areas: np.ndarray):
    """Move the obtuse corner C of each triangle (A, B, C) away from the midpoint of AB along
    the sphere until its angle is NUDGE_TARGET_DEGREES (bisection on the step); triangles
    beyond NUDGE_MAX_DEGREES, or whose corner would move by more than NUDGE_MAX_MOVE of its
    cell's size, are left.  Returns (points, generators moved, largest move over
    sqrt(cell area))."""
    from ..sphere.voronoi import triangle_angles
    from ..surfaces import Sphere

    R = float(np.linalg.norm(points[0]))
    u = unit_rows(points)
    ang = np.degrees(triangle_angles(u[tris[:, 0]], u[tris[:, 1]], u[tris[:, 2]]))
    k = ang.argmax(axis=1)
    ok = ang.max(axis=1) <= NUDGE_MAX_DEGREES
    rows = np.flatnonzero(ok)
    if not len(rows):
        return points, 0, 0.0
    c = tris[rows, k[rows]]
    a = tris[rows, (k[rows] + 1) % 3]
    b = tris[rows, (k[rows] + 2) % 3]
    C, A, B = u[c], u[a], u[b]
    m = A + B
    unit_rows(m, out=m)
    d = Sphere(1.0).tangent(C, C - m)                      # tangent at C, away from AB
    unit_rows(d, out=d)
    lo = np.zeros(len(rows))
    hi = np.linalg.norm(A - B, axis=1) * 0.25
    for _ in range(40):
        s = 0.5 * (lo + hi)
        Cs = C + s[:, None] * d
        unit_rows(Cs, out=Cs)
        g = np.degrees(triangle_angles(Cs, A, B)[:, 0])
        big = g > NUDGE_TARGET_DEGREES
        lo, hi = np.where(big, s, lo), np.where(big, hi, s)
    Cs = C + hi[:, None] * d
    unit_rows(Cs, out=Cs)
    move = np.linalg.norm(Cs * R - points[c], axis=1) / np.sqrt(areas[c])
    small = move <= NUDGE_MAX_MOVE            # a larger move would leave the CVT: not nudged
    if not small.any():
        return points, 0, 0.0
    out = points.copy()
    out[c[small]] = Cs[small] * R
    return out, int(len(np.unique(c[small]))), float(move[small].max())
