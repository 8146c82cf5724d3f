"""Fast repeated CVT evaluations on the sphere: repair the previous Delaunay triangulation.

An optimizer evaluates the energy and gradient of generator sets that differ little from the
previous one.  Instead of a fresh convex hull every time (qhull is most of the cost of
:func:`sphcvt.sphere.energy.evaluate` at a million generators) an :class:`Evaluator` keeps the
Delaunay triangulation of the last evaluated set and repairs it for the new points:

1. every triangle must still be counter-clockwise seen from outside (``det(a, b, c) > 0``);
   otherwise a point has jumped over a neighbour and the repair falls back to the hull;
2. Lawson edge flips: an edge ``bc`` shared by triangles ``abc`` and ``dcb`` is flipped to
   ``ad`` while ``d`` lies strictly outside the plane of ``abc`` (the hull is locally
   non-convex there; on the sphere this is the empty-circumcircle test).  Each flip adds the
   tetrahedron ``abcd`` to the enclosed volume, so the process terminates, and a closed,
   positively oriented, locally convex triangulation of points on the sphere is their convex
   hull, i.e. the spherical Delaunay triangulation;
3. the total cell area must equal ``4 pi R^2`` (the triangulation covers the sphere once).

The moments are then computed by compiled loops over the Delaunay edges, each edge giving the
two fan triangles ``(z_i, v, v')`` and ``(z_j, v', v)`` of its Voronoi edge ``v v'`` -- the same
fan triangles, closed forms and quadrature rules as :mod:`sphcvt.sphere.moments`, so the results
agree with :func:`sphcvt.sphere.energy.evaluate` to rounding.  The CSR cell topology of
:class:`~sphcvt.sphere.voronoi.SphereVoronoi` is never built on this path (it is built on
demand by :attr:`FastEvaluation.diagram`).

Point sets the fast path cannot handle (all points in one hemisphere, points that qhull
drops as coplanar, zero-area hull facets) are evaluated by the core
:func:`~sphcvt.sphere.energy.evaluate`, so results are always those of the exact diagram.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .._threads import run_ranges
from .._validate import positive_float, positive_int
from ..density import Density, as_density
from ..errors import InputError
from ..tessellation.engine import (DensityValues, constant_energy, sphere_constant_moments,
                                   sphere_constant_moments_tri, sphere_moments, triangle_edges)
from ..tessellation.evaluation import CellMoments, Evaluation
from ..tessellation.exact import exact_sum
from ..tessellation.kernels import circumcentres, det3
from ..tessellation.ordering import spatial_order
from ..tolerances import tol
from ..tessellation.triangle_rules import DEFAULT_DEGREE, triangle_rule

__all__ = ["Evaluator", "FastEvaluation", "Triangulation", "lawson_flip", "spatial_order",
           "voronoi_edge_midpoints", "FLIP_TOL", "SMOOTH", "smooth_for"]

#: relative threshold of the flip test (``sphcvt.tol.flip``):
#: ``orient3d > FLIP_TOL * |b-a| |c-a| |d-a|``
FLIP_TOL = tol.flip

#: the evaluations of this module are the package's one evaluation type
FastEvaluation = Evaluation

#: default relative variation of ρ over a fan triangle below which it is interpolated
#: linearly from the corners instead of evaluated at the quadrature nodes: 0, exact node
#: evaluation (the optimizers choose a positive value from their tolerance, see
#: :func:`smooth_for`)
SMOOTH = 0.0


def smooth_for(tol: float) -> float:
    """The ``smooth`` threshold for a run to the residual ``tol``: ``min(1e-2, 10 tol)``, and 0
    (ρ at every node) for ``tol <= 1e-6``.

    Measured on the 60-15 km density (472k cells): the centroids with ρ interpolated differ
    from those with ρ at the nodes by about ``1.7e-4 smooth`` (rms; 1.7e-7 at 1e-3), far below
    ``tol``; at tight tolerances the interpolation's small kinks would disturb the line
    searches, so it is off.  ``100 tol`` was tried (2026-12-24: an evaluation 8 % cheaper at
    60-15 km, centroid error 1.7 % of the tolerance there) and dropped: on coarse cells
    against a steep density the error is larger (6-8 % of tol on 6,000 random points of a
    100/400 km width), and a run converged on the interpolated residual then reported, with
    ρ at every node, r_rms 1.07e-4 against its tolerance 1e-4 (650 generators, ``exp6z2``).
    """
    return 0.0 if tol <= 1e-6 else min(1e-2, 10.0 * float(tol))


# --------------------------------------------------------------------------- compiled kernels
def _orientation_ok(u, tri) -> bool:
    """True when every triangle is counter-clockwise seen from outside (det(a, b, c) > 0)."""
    return all(run_ranges(lambda lo, hi: _orientation_ok_range(u, tri, lo, hi), len(tri)))


@njit(cache=True, nogil=True)
def _orientation_ok_range(u, tri, lo, hi):  # pragma: no cover - compiled
    for t in range(lo, hi):
        a = tri[t, 0]
        b = tri[t, 1]
        c = tri[t, 2]
        d = det3(u[a, 0], u[a, 1], u[a, 2],
                  u[b, 0] - u[a, 0], u[b, 1] - u[a, 1], u[b, 2] - u[a, 2],
                  u[c, 0] - u[a, 0], u[c, 1] - u[a, 1], u[c, 2] - u[a, 2])
        if not d > 0.0:
            return False
    return True


@njit(cache=True)
def _slot(nbr, t, value):  # pragma: no cover - compiled
    if nbr[t, 0] == value:
        return 0
    if nbr[t, 1] == value:
        return 1
    if nbr[t, 2] == value:
        return 2
    return -1


@njit(cache=True, inline="always")
def _from_a(u, a, b, c, d):  # pragma: no cover - compiled
    """``b - a``, ``c - a``, ``d - a`` (nine components) of the rows of ``u``: the vectors of
    the flip test and of the flipped triangles' orientation."""
    return (u[b, 0] - u[a, 0], u[b, 1] - u[a, 1], u[b, 2] - u[a, 2],
            u[c, 0] - u[a, 0], u[c, 1] - u[a, 1], u[c, 2] - u[a, 2],
            u[d, 0] - u[a, 0], u[d, 1] - u[a, 1], u[d, 2] - u[a, 2])


@njit(cache=True, inline="always")
def _flip_excess(u, a, b, c, d, rel_tol):  # pragma: no cover - compiled
    """Lawson's test of the edge ``bc`` of the triangles ``abc`` and ``dcb``: flip it while
    ``orient3d(a, b, c, d) = det(d-a, b-a, c-a) > rel_tol |b-a| |c-a| |d-a|`` (``d`` strictly
    outside the plane of ``abc``).  The one arithmetic of the test, for the first pass and
    the flips alike."""
    ba0, ba1, ba2, ca0, ca1, ca2, da0, da1, da2 = _from_a(u, a, b, c, d)
    det = det3(da0, da1, da2, ba0, ba1, ba2, ca0, ca1, ca2)
    if det <= 0.0:
        return False
    scale = np.sqrt((ba0 * ba0 + ba1 * ba1 + ba2 * ba2) * (ca0 * ca0 + ca1 * ca1 + ca2 * ca2)
                    * (da0 * da0 + da1 * da1 + da2 * da2))
    return det > rel_tol * scale


#: :func:`_flip_marks` codes of an edge slot ``3 t + k``
_NOT_LISTED, _KEEP, _TEST = 0, 1, 2


@njit(cache=True, nogil=True)
def _flip_marks(u, tri, nbr, rel_tol, mark, lo, hi):  # pragma: no cover - compiled
    """``mark[3 t + k]`` for triangles ``lo <= t < hi`` before any flip: ``_NOT_LISTED``
    where Lawson's first pass does not list the slot (``t > nbr[t, k]``), ``_KEEP`` where its
    test keeps the edge, ``_TEST`` where it flips it or finds the adjacency inconsistent.
    Returns whether any slot of the range is ``_TEST``.  (The adjacency checks are those of
    :func:`_lawson_marked`, written flat here: behind a helper's several returns the loop ran
    2.5x slower.)"""
    any_test = False
    for t in range(lo, hi):
        for k in range(3):
            t2 = nbr[t, k]
            m = _NOT_LISTED
            if t < t2:
                m = _KEEP
                k2 = _slot(nbr, t2, t)
                if k2 < 0:
                    m = _TEST
                else:
                    b = tri[t, (k + 1) % 3]
                    c = tri[t, (k + 2) % 3]
                    if tri[t2, (k2 + 1) % 3] != c or tri[t2, (k2 + 2) % 3] != b:
                        m = _TEST
                    elif _flip_excess(u, tri[t, k], b, c, tri[t2, k2], rel_tol):
                        m = _TEST
                if m == _TEST:
                    any_test = True
            mark[3 * t + k] = m
    return any_test


@njit(cache=True, inline="always")
def _mark_rewritten(nbr, mark, y):  # pragma: no cover - compiled
    """Triangle ``y``'s corners or neighbours were rewritten by a flip: every listed slot whose
    edge borders ``y`` -- ``y``'s own three and its neighbours' slots towards it -- is to be
    tested again (``_KEEP`` -> ``_TEST``).  A slot whose neighbour changes later belongs to a
    triangle rewritten then, so this covers every test whose inputs changed."""
    for k in range(3):
        if mark[3 * y + k] == _KEEP:
            mark[3 * y + k] = _TEST
        x = nbr[y, k]
        s = _slot(nbr, x, y)
        if s >= 0 and mark[3 * x + s] == _KEEP:
            mark[3 * x + s] = _TEST


@njit(cache=True)
def _lawson_marked(u, tri, nbr, max_flips, rel_tol, mark):  # pragma: no cover - compiled
    """Lawson's flips from the first pass's marks (:func:`_flip_marks`), in place.

    The flips and their order are those of the plain algorithm -- every listed slot
    ``3 t + k`` pushed in ascending order, then popped and tested, the four outer edges of
    each flip pushed on top -- but a listed slot whose test kept its edge before any flip is
    tested again only once one of the edge's two triangles has been rewritten (its corners
    or neighbours; :func:`_mark_rewritten`): until then its test gives the same answer."""
    nt = tri.shape[0]
    stack = np.empty(4 * max_flips + 8, np.int64)
    top = 0
    pos = 3 * nt  # the listed slots, popped from the highest down
    flips = 0
    while True:
        if top > 0:
            top -= 1
            e = stack[top]
        else:
            e = -1
            while pos > 0:
                pos -= 1
                if mark[pos] == _TEST:
                    e = pos
                    break
            if e < 0:
                return flips
        t = e // 3
        k = e % 3
        t2 = nbr[t, k]
        k2 = _slot(nbr, t2, t)
        if k2 < 0:
            return -1
        a = tri[t, k]
        b = tri[t, (k + 1) % 3]
        c = tri[t, (k + 2) % 3]
        d = tri[t2, k2]
        if tri[t2, (k2 + 1) % 3] != c or tri[t2, (k2 + 2) % 3] != b:
            return -1
        if not _flip_excess(u, a, b, c, d, rel_tol):
            continue
        if flips >= max_flips:
            return -1
        n_ab = nbr[t, (k + 2) % 3]
        n_ca = nbr[t, (k + 1) % 3]
        n_dc = nbr[t2, (k2 + 2) % 3]
        n_bd = nbr[t2, (k2 + 1) % 3]
        if n_ab == n_bd or n_ca == n_dc or a == d:
            return -1  # a vertex of degree 3 would drop to 2: not a hull configuration
        # new triangles (a, b, d) and (a, d, c) must be counter-clockwise
        ba0, ba1, ba2, ca0, ca1, ca2, da0, da1, da2 = _from_a(u, a, b, c, d)
        o1 = det3(u[a, 0], u[a, 1], u[a, 2], ba0, ba1, ba2, da0, da1, da2)
        o2 = det3(u[a, 0], u[a, 1], u[a, 2], da0, da1, da2, ca0, ca1, ca2)
        if not (o1 > 0.0 and o2 > 0.0):
            return -1
        tri[t, 0] = a
        tri[t, 1] = b
        tri[t, 2] = d
        nbr[t, 0] = n_bd
        nbr[t, 1] = t2
        nbr[t, 2] = n_ab
        tri[t2, 0] = a
        tri[t2, 1] = d
        tri[t2, 2] = c
        nbr[t2, 0] = n_dc
        nbr[t2, 1] = n_ca
        nbr[t2, 2] = t
        s = _slot(nbr, n_bd, t2)
        if s < 0:
            return -1
        nbr[n_bd, s] = t
        s = _slot(nbr, n_ca, t)
        if s < 0:
            return -1
        nbr[n_ca, s] = t2
        _mark_rewritten(nbr, mark, t)
        _mark_rewritten(nbr, mark, t2)
        _mark_rewritten(nbr, mark, n_bd)
        _mark_rewritten(nbr, mark, n_ca)
        stack[top] = 3 * t
        stack[top + 1] = 3 * t + 2
        stack[top + 2] = 3 * t2
        stack[top + 3] = 3 * t2 + 1
        top += 4
        flips += 1


def lawson_flip(u: np.ndarray, tri: np.ndarray, nbr: np.ndarray, max_flips: int,
                rel_tol: float) -> int:
    """Flip locally non-convex edges of a closed triangulation of unit vectors, in place.

    The first pass over every edge -- most of the work when few edges flip, as between an
    optimizer's iterations -- runs on the kernels' threads (:func:`sphcvt.set_num_threads`);
    the flips follow in one thread, the same flips in the same order for any thread count.

    Parameters
    ----------
    u : (n, 3) float64
        Unit vectors.
    tri : (nt, 3) int32 or int64
        Counter-clockwise triangles; modified in place.
    nbr : (nt, 3) int32 or int64
        ``nbr[t, k]`` is the triangle across the edge opposite ``tri[t, k]``; modified in place.
    max_flips : int
        Give up (return -1) after this many flips.
    rel_tol : float
        Flip only when ``orient3d(a, b, c, d) > rel_tol * |b-a| |c-a| |d-a|``.

    Returns
    -------
    int
        The number of flips, or -1 when the triangulation is inconsistent, a flip would create
        a degenerate or inverted triangle, or ``max_flips`` is exceeded.
    """
    nt = len(tri)
    mark = np.empty(3 * nt, np.uint8)
    rt = float(rel_tol)
    hits = run_ranges(lambda lo, hi: _flip_marks(u, tri, nbr, rt, mark, lo, hi), nt)
    if not any(hits):
        return 0
    return int(_lawson_marked(u, tri, nbr, int(max_flips), rt, mark))


# --------------------------------------------------------------------------- Python layer
class Triangulation:
    """A spherical Delaunay triangulation: oriented triangles and their adjacency.

    Attributes
    ----------
    triangles : (nt, 3) ndarray of int32 (int64 from 2^31 points on)
        Counter-clockwise seen from outside.
    neighbors : (nt, 3) ndarray of int32 (int64 from 2^31 points on)
        ``neighbors[t, k]`` is the triangle across the edge opposite ``triangles[t, k]``.
    """

    __slots__ = ("triangles", "neighbors")

    def __init__(self, triangles: np.ndarray, neighbors: np.ndarray) -> None:
        self.triangles = triangles
        self.neighbors = neighbors

    def copy(self) -> "Triangulation":
        return Triangulation(self.triangles.copy(), self.neighbors.copy())


def _saved_triangulation(tri, nbr, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A triangulation of ``n`` points read from a file, checked before compiled code walks
    it: ``2n - 4`` triangles of distinct indices in ``[0, n)``, each neighbour across an edge
    a triangle that has this one across the same edge.  A ValueError otherwise (a corrupt or
    hand-edited checkpoint; out-of-range indices crashed the process)."""
    tri = np.asarray(tri)
    nbr = np.asarray(nbr)
    m = 2 * n - 4
    if tri.shape != (m, 3) or nbr.shape != (m, 3):
        raise ValueError(f"a triangulation of {n} points has {m} triangles; the saved one has "
                         f"triangles of shape {tri.shape} and neighbours of shape {nbr.shape}")
    if not (np.issubdtype(tri.dtype, np.integer) and np.issubdtype(nbr.dtype, np.integer)):
        raise ValueError("the saved triangles and neighbours are not integers")
    tri = tri.astype(np.int64)
    nbr = nbr.astype(np.int64)
    if m and not (tri.min() >= 0 and tri.max() < n and nbr.min() >= 0 and nbr.max() < m):
        raise ValueError("the saved triangulation has indices out of range")
    if ((tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 0] == tri[:, 2])).any():
        raise ValueError("a saved triangle repeats a point")
    # the edge opposite corner k of t is (tri[t, k+1], tri[t, k+2]); its neighbour u holds the
    # same two points and has t across from its third one (in pieces: ~100 B per triangle)
    for lo in range(0, m, 1 << 18):
        hi = min(m, lo + (1 << 18))
        t = np.repeat(np.arange(lo, hi), 3)
        k = np.tile(np.arange(3), hi - lo)
        u = nbr[lo:hi].reshape(-1)
        a, b = tri[t, (k + 1) % 3], tri[t, (k + 2) % 3]
        tu = tri[u]
        back = (nbr[u] == t[:, None]) & (tu != a[:, None]) & (tu != b[:, None])
        if not (back.sum(axis=1) == 1).all() or not ((tu == a[:, None]).any(axis=1)
                                                       & (tu == b[:, None]).any(axis=1)).all():
            raise ValueError("the saved neighbours do not match the saved triangles")
    return tri, nbr


def _index_dtype(n: int):
    """int32 for triangulations of fewer than 2^30 points (2n triangles), else int64."""
    return np.int32 if 2 * n < 2**31 - 1 else np.int64


def voronoi_edge_midpoints(evaluation, surface) -> np.ndarray:
    """The projected midpoints of the Voronoi edges of an evaluation on the sphere, ``(ne, 3)``
    (the midpoint of the Delaunay edge where a Voronoi edge has zero length)."""
    z = evaluation.points
    R = surface.radius
    from .moments import voronoi_edges

    cells, ends, v = voronoi_edges(evaluation)
    mid = v[ends[:, 0]] + v[ends[:, 1]]
    degenerate = np.einsum("ij,ij->i", mid, mid) < tol.zero
    mid[degenerate] = (z[cells[degenerate, 0]] + z[cells[degenerate, 1]]) / R
    return surface.project(mid)


class Evaluator:
    """Evaluate the CVT energy of successive generator sets on the sphere, reusing the last
    triangulation.

    Parameters
    ----------
    density : optional
        ρ (see :func:`sphcvt.density.as_density`); constant densities use closed forms.
    radius : float
        Sphere radius R (when ``surface`` is not given).
    degree : int, optional
        Quadrature degree for non-constant densities (default 4).
    repair : bool
        Repair the previous triangulation by edge flips (default); False recomputes the hull
        every time.
    max_flip_fraction : float
        Give up the repair (and compute the hull) after ``max_flip_fraction * n`` flips.
    surface : Sphere, optional
        The sphere (default ``Sphere(radius)``).
    smooth : float
        With ``smooth > 0`` a non-constant density is evaluated at the generators and Voronoi
        vertices first: cells over which it is constant (to 1e-12) take the closed forms, fan
        triangles over whose corners it varies by at most ``smooth`` (relative) are integrated
        with it interpolated linearly, the others at the quadrature rule's nodes (default
        :data:`SMOOTH` = 0: always at the nodes; the optimizers use :func:`smooth_for`).

    Notes
    -----
    ``evaluate(points)`` uses the triangulation of the last evaluated set as the starting point
    of the repair; pass ``base=`` to repair from another evaluation's triangulation.  Counts of
    repairs, hulls and flips are in :attr:`stats`.  Point sets the triangulation path cannot
    handle (all points in one hemisphere, points qhull drops as coplanar, zero-area facets) are
    evaluated from the full :class:`~sphcvt.sphere.voronoi.SphereVoronoi` diagram with the same
    moment engine, so results are always those of the exact diagram.
    """

    def __init__(self, density=None, *, radius: float = 1.0, degree: int | None = None,
                 repair: bool = True, max_flip_fraction: float = 0.25, surface=None,
                 smooth: float = None) -> None:
        from ..surfaces import Sphere, resolve_surface

        self.surface = resolve_surface(surface, radius)
        if not isinstance(self.surface, Sphere):
            raise TypeError(f"surface must be a Sphere, got {type(self.surface).__name__}")
        self.density: Density = as_density(density)
        self.radius = self.surface.radius
        self.degree = DEFAULT_DEGREE if degree is None else positive_int(degree, name="degree")
        self.repair = bool(repair)
        self.max_flip_fraction = positive_float(max_flip_fraction, name="max_flip_fraction")
        self._last: Triangulation | None = None
        bary, w = triangle_rule(self.degree)
        self._rule = (np.ascontiguousarray(bary), w)
        self._values = DensityValues(self.density)
        self.smooth = SMOOTH if smooth is None else float(smooth)
        if not (np.isfinite(self.smooth) and 0.0 <= self.smooth < 1.0):
            raise InputError(f"smooth must be in [0, 1), got {smooth}")
        self.stats = {"evaluations": 0, "repairs": 0, "hulls": 0, "core": 0, "flips": 0,
                      "failed_repairs": 0}
        if self.density.is_constant:
            self._value = self.density.constant_value([0.0, 0.0, self.radius])

    # ----------------------------------------------------------------- triangulations
    def _hull(self, u: np.ndarray) -> Triangulation | None:
        """A fresh Delaunay triangulation (:func:`sphcvt.sphere.delaunay.spherical_delaunay`,
        the compiled hull; None where it or the triangulation path cannot handle the set)."""
        from ..errors import DegenerateInputError
        from .delaunay import spherical_delaunay

        try:
            tri, nbr = spherical_delaunay(u, check_duplicates=False)
        except DegenerateInputError:
            return None
        if len(tri) != 2 * len(u) - 4 or not _orientation_ok(u, tri):
            return None  # e.g. points within one hemisphere: the diagram path handles those
        dtype = _index_dtype(len(u))  # 32-bit indices halve the triangulation's memory
        return Triangulation(np.ascontiguousarray(tri, dtype=dtype),
                             np.ascontiguousarray(nbr, dtype=dtype))

    def _triangulate(self, u: np.ndarray, base: Triangulation | None):
        if self.repair and base is not None and len(base.triangles) == 2 * len(u) - 4:
            if _orientation_ok(u, base.triangles):
                tri = base.copy()
                flips = lawson_flip(u, tri.triangles, tri.neighbors,
                                    int(self.max_flip_fraction * len(u)) + 16, tol.flip)
                if flips >= 0:
                    return tri, flips
            self.stats["failed_repairs"] += 1
        return self._hull(u), -1

    # ----------------------------------------------------------------- evaluation
    def evaluate(self, points: np.ndarray, *, base=None) -> Evaluation:
        """Energy, gradient and moments of ``points`` ((n, 3) on the sphere of ``radius``).

        Parameters
        ----------
        points : (n, 3) ndarray of float
            Generators, already on the sphere (not re-validated: this is the optimizer's
            inner loop).
        base : Evaluation or Triangulation, optional
            Repair this triangulation (or this evaluation's) instead of the last one.
        """
        pts = np.ascontiguousarray(points, dtype=np.float64)
        R = self.radius
        u = pts / R
        if isinstance(base, Triangulation):
            start = base
        elif base is not None:
            start = base.triangulation
        else:
            start = self._last
        if start is not None and len(start.triangles) != 2 * len(u) - 4:
            start = None
        self.stats["evaluations"] += 1
        for attempt in range(2):
            triang, flips = self._triangulate(u, start)
            if triang is None:
                break
            out = self._moments(pts, u, triang, flips)
            if out is not None:
                self._last = triang
                if flips >= 0:
                    self.stats["repairs"] += 1
                    self.stats["flips"] += flips
                else:
                    self.stats["hulls"] += 1
                return out
            if flips < 0:
                break
            start = None  # a repaired triangulation that does not cover the sphere once
            self.stats["failed_repairs"] += 1
        return self._core(pts)

    __call__ = evaluate

    def checkpoint_arrays(self, evaluation) -> dict[str, np.ndarray]:
        """The state to save with ``evaluation`` (its triangulation, if any)."""
        tr = evaluation.triangulation
        if tr is None:
            return {}
        return {"tri": tr.triangles, "nbr": tr.neighbors}

    def restore(self, points: np.ndarray, arrays: dict) -> Evaluation:
        """Re-evaluate ``points`` from a saved triangulation (exactly as before)."""
        if "tri" in arrays:
            dtype = _index_dtype(len(points))
            tri, nbr = _saved_triangulation(arrays["tri"], arrays["nbr"], len(points))
            return self.evaluate(points, base=Triangulation(tri.astype(dtype),
                                                            nbr.astype(dtype)))
        return self.evaluate(points)

    def _core(self, pts: np.ndarray) -> Evaluation:
        from .energy import evaluate_diagram
        from .voronoi import SphereVoronoi

        self.stats["core"] += 1
        self._last = None
        vor = SphereVoronoi(pts, radius=self.radius, check_duplicates=False)
        return evaluate_diagram(vor, self.density, surface=self.surface, rule=self._rule,
                                values=self._values, noise=self._noise, smooth=self.smooth)

    def _noise(self, mass: np.ndarray, energy: float) -> float:
        """An estimate of the rounding error of the energy (absolute)."""
        from .energy import sphere_energy_noise

        return sphere_energy_noise(mass, energy, radius=self.radius,
                                   constant=self.density.is_constant)

    def _moments(self, pts, u, triang: Triangulation, flips: int) -> Evaluation | None:
        R = self.radius
        v, ok = circumcentres(u, triang.triangles, tol.zero)
        if not ok:
            return None
        if self.density.is_constant:
            area, fm = sphere_constant_moments_tri(u, v, triang.triangles, triang.neighbors)
            if abs(area.sum() - 4.0 * np.pi) > tol.cover * 4.0 * np.pi:
                return None
            value = self._value
            mass = value * R * R * area
            M = fm * (value * R**3)
            E = constant_energy(R, mass, pts, M)
            areas = area * (R * R)
            edges = kite = None

            def kites():  # recomputed on demand: keeping v alive would cost 48 bytes a cell
                uu = pts / R
                vv, _ = circumcentres(uu, triang.triangles, tol.zero)
                e4 = triangle_edges(triang.triangles, triang.neighbors)
                k = np.empty(len(e4))
                sphere_constant_moments(uu, vv, e4, k)
                return (np.ascontiguousarray(e4[:, 2:4], dtype=_index_dtype(len(uu))),
                        k * (value * R * R))
        else:
            e4 = triangle_edges(triang.triangles, triang.neighbors)
            areas, mass, M, E, kite = sphere_moments(pts, u, v, e4, radius=R,
                                                     density=self.density, rule=self._rule,
                                                     values=self._values, smooth=self.smooth,
                                                     stats=self.stats)
            if abs(areas.sum() - 4.0 * np.pi * R * R) > tol.cover * 4.0 * np.pi * R * R:
                return None
            edges = np.ascontiguousarray(e4[:, 2:4], dtype=_index_dtype(len(u)))
            del e4
            kites = None
        mom = CellMoments(mass=mass, first_moment=M, energy=E, points=pts, surface=self.surface)
        grad = self.surface.tangent(pts, mom.ambient_gradient)
        energy = exact_sum(E)  # correctly rounded: the same total in any order (issue 16)
        return Evaluation(pts, energy, grad, mom, areas, surface=self.surface, edges=edges,
                          kite_mass=kite, kites=kites, noise=self._noise(mass, energy),
                          state=triang, flips=flips, density=self.density)
