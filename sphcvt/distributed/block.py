"""One block of the distributed evaluation: owned cells, their halo, and a local triangulation.

A :class:`Block` lives on a Dask worker (as an actor, or in the client's process for small
meshes) and keeps, between evaluations, the Delaunay triangulation of its *local set*

    L = owned generators  ∪  halo  ∪  ghosts,

repairing it by the sphere's edge flips (:mod:`sphcvt.sphere.repair`) when the points move.
The ghosts are a few dozen generators spread over the whole sphere: with them the local set is
in no hemisphere, so its convex hull is a closed, positively oriented spherical triangulation
and the repair's kernels apply unchanged.

Exactness (the security radius)
-------------------------------
A Delaunay triangle ``t`` incident to an owned generator ``z_i`` is a triangle of the *global*
Delaunay triangulation when its circumcap (centre ``v_t``, chord radius ``ρ_t = |v_t - z_i|``)
holds no generator.  Every point of that cap lies within ``2 ρ_t`` of ``z_i``.  The halo is
built so that L contains every generator within ``h_i`` of ``z_i`` (at the positions of the
halo's construction; points have moved by at most ``δ`` since, so within ``h_i - 2 δ`` now).
Hence if the owned cell's Voronoi radius ``r_i = max_t ρ_t`` satisfies

    2 r_i <= h_i - 2 δ,

its whole star -- the Voronoi cell, its moments and the kites of its edges -- is exactly the
global one.  Every evaluation checks this for every owned cell; a block whose check fails
reports the cells and grows their halo radii (the client rebuilds the halo and the block tries
again), up to the whole sphere.  A wrong cell is never returned.

Same answers, whatever the partition
-------------------------------------
The local generators are numbered in ascending global order and the triangulation is put in a
canonical order (each triangle rotated to start at its smallest vertex, triangles sorted by
their first two vertices) before the moments are computed.  The edges of an owned cell, and the
order in which the engine (:func:`sphcvt.tessellation.engine.sphere_moments`) adds their fan
triangles, are then those of the global canonical order restricted to the block: every per-cell
number is bitwise the same for any partition, any number of workers, a repaired or a fresh
triangulation, and a block rebuilt after its worker died.  The engine's per-cell sums do not
depend on that order either (compensated sums, each edge's arc moment from a fixed side, each
circumcentre from its triangle's largest angle): the serial evaluator, whose repaired
triangulation is in another order, gives the same bits too.  The canonical order is kept
because it pays for itself in memory locality: a repaired evaluation of 655,362 cells in 4
blocks took 0.27-0.30 s with it and 0.33-0.38 s without (same bits).
"""

from __future__ import annotations

import time
from collections import OrderedDict

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from ..density import as_density
from ..errors import ZeroDensityError
from ..tessellation.engine import sphere_constant_moments, sphere_moments, triangle_edges
from ..tessellation.kernels import circumcentres
from ..tolerances import tol
from ..tessellation.exact import exact_partial

__all__ = ["Block", "canonical_triangles", "star_radii", "SAFETY", "HALO_GROWTH"]

#: halo radius h_i = 2 r_i + (SAFETY - 1) 2 max(r_i, median r) when a halo is (re)built from
#: known Voronoi radii: the slack lets points move by about (SAFETY - 1) r before a rebuild
SAFETY = 1.5
#: growth of a failing cell's halo radius per retry (at least, and at most 4x)
HALO_GROWTH = 1.5
#: relative margin of the exactness test against rounding of the distances
_MARGIN = 1e-9
#: evaluations whose kites a block keeps (the preconditioner asks for the accepted iterate's)
_KITE_MEMORY = 4


@njit(cache=True)
def canonical_triangles(tri, nbr):  # pragma: no cover - compiled
    """The triangulation in canonical order: each triangle rotated so that its smallest vertex
    comes first (orientation kept), triangles sorted by their first, then second vertex (a
    counting sort; an oriented edge belongs to one triangle, so the order is total).

    Returns new ``(tri, nbr)`` arrays.
    """
    nt = tri.shape[0]
    rt = np.empty_like(tri)
    rn = np.empty_like(nbr)
    m = 0
    for t in range(nt):
        k = 0
        if tri[t, 1] < tri[t, k]:
            k = 1
        if tri[t, 2] < tri[t, k]:
            k = 2
        for j in range(3):
            rt[t, j] = tri[t, (k + j) % 3]
            rn[t, j] = nbr[t, (k + j) % 3]
        if rt[t, 0] + 1 > m:
            m = rt[t, 0] + 1
    start = np.zeros(m + 1, np.int64)
    for t in range(nt):
        start[rt[t, 0] + 1] += 1
    for i in range(m):
        start[i + 1] += start[i]
    fill = start[:m].copy()
    order = np.empty(nt, np.int64)
    for t in range(nt):
        a = rt[t, 0]
        p = fill[a]
        fill[a] += 1
        # insertion into the bucket of a, by second vertex (buckets hold a few triangles)
        while p > start[a] and rt[order[p - 1], 1] > rt[t, 1]:
            order[p] = order[p - 1]
            p -= 1
        order[p] = t
    inv = np.empty(nt, np.int64)
    for p in range(nt):
        inv[order[p]] = p
    out_t = np.empty_like(tri)
    out_n = np.empty_like(nbr)
    for p in range(nt):
        t = order[p]
        for j in range(3):
            out_t[p, j] = rt[t, j]
            out_n[p, j] = inv[rn[t, j]]
    return out_t, out_n


@njit(cache=True)
def star_radii(u, v, tri, mask):  # pragma: no cover - compiled
    """Per generator with ``mask`` set, the largest chord ``|v_t - u_i|`` over its triangles
    (the Voronoi radius on the unit sphere); 0 elsewhere."""
    r = np.zeros(u.shape[0])
    for t in range(tri.shape[0]):
        for k in range(3):
            a = tri[t, k]
            if mask[a]:
                d0 = v[t, 0] - u[a, 0]
                d1 = v[t, 1] - u[a, 1]
                d2 = v[t, 2] - u[a, 2]
                d = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                if d > r[a]:
                    r[a] = d
    return r


class _Config:
    """What one evaluator asks of a block: the density, its quadrature rule and ``smooth``."""

    def __init__(self, density, degree: int, smooth: float) -> None:
        from ..tessellation.triangle_rules import triangle_rule
        from ..tessellation.engine import DensityValues

        self.density = as_density(density)
        bary, w = triangle_rule(degree)
        self.rule = (np.ascontiguousarray(bary), w)
        self.values = DensityValues(self.density)
        self.smooth = float(smooth)


class Block:
    """The state and the evaluation of one block (see the module notes).

    Parameters
    ----------
    index : int
        The block's number.
    radius : float
        Sphere radius R.
    owned : (m,) int64
        Global indices of the owned generators (ascending).
    n_total : int
        Number of generators of the whole problem.
    """

    def __init__(self, index: int, radius: float, owned, n_total: int) -> None:
        from ..sphere.repair import Evaluator
        from ..surfaces import Sphere

        self.index = int(index)
        self.radius = float(radius)
        self.surface = Sphere(self.radius)
        self.owned = np.ascontiguousarray(owned, dtype=np.int64)
        self.n_total = int(n_total)
        self._configs: dict = {}
        # the sphere's own triangulation logic (flip repair, else a fresh hull), reused as is
        self._tri_helper = Evaluator(None, surface=self.surface)
        self.h = None  # (m,) halo radii of the owned cells (length units)
        self.r = None  # (m,) Voronoi radii of the owned cells from the last triangulation
        self.grow = None  # (m,) bool: cells whose check failed last time
        self.local = None  # (|L|,) global ids of the local set, ascending
        self.mask = None  # (|L|,) bool: owned
        self.where = None  # (m,) positions of the owned cells in the local set
        self.complete = False
        self.tri = None
        self._kites: OrderedDict = OrderedDict()
        self._pre = None
        self.stats = {"evaluations": 0, "repairs": 0, "hulls": 0, "flips": 0,
                      "failed_repairs": 0, "checks_failed": 0, "halo_builds": 0,
                      "seconds_evaluate": 0.0}

    # ------------------------------------------------------------------ set-up
    def configure(self, key, density, degree: int, smooth: float) -> None:
        """Register an evaluator's density, degree and ``smooth`` under ``key``."""
        if key not in self._configs:
            self._configs[key] = _Config(density, degree, smooth)

    def has_config(self, key) -> bool:
        return key in self._configs

    def plan_halo(self, owned_coords: np.ndarray, h_initial: float | None = None,
                  h_given=None):
        """The halo radii for a (re)build and the cap that holds the halo.

        The radius of a cell whose Voronoi radius is known is ``2 r_i + (SAFETY - 1) 2
        max(r_i, median r)`` (room for the points to move before the halo must be rebuilt); a cell whose
        last check failed grows by :data:`HALO_GROWTH` (at least) up to 4x per retry; without
        any knowledge (the first build) every cell gets ``h_initial``, or ``h_given`` (per
        owned cell: a resumed checkpoint's radii).

        Returns
        -------
        centre : (3,) float
            Unit vector of the block's mean direction.
        cap : float
            A chord radius around ``centre * R`` holding every point within ``h_i`` of an
            owned generator.
        """
        z = np.ascontiguousarray(owned_coords, dtype=np.float64)
        if h_given is not None:
            self.h = np.array(h_given, dtype=np.float64)
            self.r = self.grow = None
        elif self.r is None:
            if self.h is None:
                self.h = np.full(len(z), float(h_initial))
        else:
            # 2 r_i, plus room to move: (SAFETY - 1) 2 r_i, and at least that of a typical cell
            # of the block (small cells would otherwise force rebuilds after tiny moves)
            h = 2.0 * self.r + (SAFETY - 1.0) * 2.0 * np.maximum(self.r, np.median(self.r))
            if self.grow is not None and self.grow.any():
                old = self.h[self.grow]
                h[self.grow] = np.minimum(np.maximum(h[self.grow], HALO_GROWTH * old), 4.0 * old)
            if self.h is not None:
                h = np.maximum(h, 0.5 * self.h)  # do not shrink a halo too fast
            self.h = h
        c = z.sum(axis=0)
        norm = np.linalg.norm(c)
        centre = c / norm if norm > 0 else np.array([0.0, 0.0, 1.0])
        spread = np.sqrt(np.einsum("ij,ij->i", z - centre * self.radius,
                                   z - centre * self.radius))
        return centre, float(np.max(spread + self.h))

    def set_halo(self, owned_coords, cand_ids, cand_coords, ghost_ids, *,
                 complete: bool = False):
        """Build the local set from candidates (every generator of the cap of
        :meth:`plan_halo`, owned ones excluded, at current positions) and ghosts.

        Returns
        -------
        local : (|L|,) int64
            Global ids of the local set (ascending).
        h : (m,) float
            The halo radii used.
        """
        z = np.ascontiguousarray(owned_coords, dtype=np.float64)
        cand_ids = np.asarray(cand_ids, dtype=np.int64)
        if complete:
            keep = cand_ids
        elif len(cand_ids):
            keep = cand_ids[_within(z, self.h, np.ascontiguousarray(cand_coords, dtype=float))]
        else:
            keep = cand_ids
        local = np.union1d(np.union1d(self.owned, keep), np.asarray(ghost_ids, np.int64))
        self._set_local(local, complete=complete or len(local) == self.n_total)
        self.stats["halo_builds"] += 1
        return self.local, self.h

    def restore_halo(self, local, h, *, complete: bool) -> None:
        """Re-create a block (e.g. on a new worker) from its local set and halo radii."""
        self.h = np.array(h, dtype=np.float64)
        self._set_local(np.asarray(local, dtype=np.int64), complete=complete)

    def _set_local(self, local: np.ndarray, *, complete: bool) -> None:
        same = self.local is not None and np.array_equal(local, self.local)
        self.complete = bool(complete)
        self.grow = None
        if same:  # the same local set: keep the triangulation (and the kites)
            return
        self.local = np.ascontiguousarray(local)
        self.where = np.searchsorted(self.local, self.owned)
        self.mask = np.zeros(len(self.local), dtype=np.bool_)
        self.mask[self.where] = True
        self.tri = None
        self._kites.clear()

    # ------------------------------------------------------------------ evaluation
    def _triangulate(self, u: np.ndarray, repair: bool, max_flip_fraction: float):
        helper = self._tri_helper
        helper.repair = bool(repair)
        helper.max_flip_fraction = float(max_flip_fraction)
        before = helper.stats["failed_repairs"]
        triang, flips = helper._triangulate(u, self.tri)
        self.stats["failed_repairs"] += helper.stats["failed_repairs"] - before
        if triang is None:
            return None, flips
        tri, nbr = canonical_triangles(triang.triangles, triang.neighbors)
        from ..sphere.repair import Triangulation

        return Triangulation(tri, nbr), flips

    def evaluate(self, key, eval_id: int, coords, delta: float, *, repair: bool = True,
                 max_flip_fraction: float = 0.25) -> dict:
        """Evaluate the owned cells at the local coordinates ``coords`` (``(|L|, 3)``, in the
        order of :attr:`local`); ``delta`` bounds how far any generator has moved since the
        halo was built.

        Returns
        -------
        dict
            ``status`` "ok" with the owned cells' ``mass, first_moment, energy, areas,
            gradient`` (in the order of :attr:`owned`), exact partial sums ``energy_sum,
            area_sum``, the repair's ``flips`` (-1: a fresh hull) and ``slack`` (how far the
            points may move from the halo's positions before this check must fail: the
            client rebuilds the halo before that); or "halo" (some owned
            cells cannot be proven exact: rebuild the halo) with their count; or "degenerate"
            (no valid triangulation: the client evaluates these points itself).
        """
        t0 = time.perf_counter()
        try:
            return self._evaluate(key, eval_id, coords, delta, repair, max_flip_fraction)
        finally:
            self.stats["seconds_evaluate"] += time.perf_counter() - t0

    def _evaluate(self, key, eval_id, coords, delta, repair, max_flip_fraction) -> dict:
        cfg = self._configs[key]
        pts = np.ascontiguousarray(coords, dtype=np.float64)
        R = self.radius
        u = pts / R
        self.stats["evaluations"] += 1
        triang, flips = self._triangulate(u, repair, max_flip_fraction)
        if triang is None:
            self.tri = None
            return {"status": "degenerate"}
        v, ok = circumcentres(u, triang.triangles, tol.zero)
        if not ok:
            self.tri = None
            return {"status": "degenerate"}
        self.tri = triang
        if flips >= 0:
            self.stats["repairs"] += 1
            self.stats["flips"] += flips
        else:
            self.stats["hulls"] += 1
        r = star_radii(u, v, triang.triangles, self.mask)[self.where] * R
        self.r = r
        if not self.complete:
            bad = 2.0 * r > (self.h - 2.0 * float(delta)) * (1.0 - _MARGIN)
            if bad.any():
                # cells too big for their halo grow; the others failed only because the
                # points moved, and a rebuild at the current positions is enough for them
                self.grow = 2.0 * r > self.h * (1.0 - _MARGIN)
                self.stats["checks_failed"] += 1
                return {"status": "halo", "cells": int(bad.sum())}
        self.grow = None
        e4 = triangle_edges(triang.triangles, triang.neighbors)
        keep = self.mask[e4[:, 2]] | self.mask[e4[:, 3]]
        e4 = np.ascontiguousarray(e4[keep])
        try:
            areas, mass, M, E, kite = sphere_moments(pts, u, v, e4, radius=R,
                                                     density=cfg.density, rule=cfg.rule,
                                                     values=cfg.values, smooth=cfg.smooth,
                                                     stats=self.stats)
        except ZeroDensityError:
            # ρ vanishes on this whole neighbourhood (the whole sphere is checked by the
            # client): every moment is zero, the areas are those of the closed forms
            unit, _ = sphere_constant_moments(u, v, e4, np.empty(len(e4)))
            areas = unit * (R * R)
            mass = np.zeros(len(u))
            M = np.zeros((len(u), 3))
            E = np.zeros(len(u))
            kite = np.zeros(len(e4))
        w = self.where
        z = pts[w]
        grad = self.surface.tangent(z, 2.0 * (mass[w][:, None] * z - M[w]))
        # kites of the edges whose lower endpoint is owned here (each edge reported once)
        lo = np.minimum(e4[:, 2], e4[:, 3])
        hi = np.maximum(e4[:, 2], e4[:, 3])
        mine = self.mask[lo]
        self._kites[eval_id] = (np.stack([self.local[lo[mine]], self.local[hi[mine]]], axis=1),
                                np.ascontiguousarray(kite[mine]))
        while len(self._kites) > _KITE_MEMORY:
            self._kites.popitem(last=False)
        slack = np.inf if self.complete else float(np.min(self.h * (1.0 - _MARGIN) - 2.0 * r))
        return {"status": "ok", "mass": mass[w], "first_moment": M[w], "energy": E[w],
                "areas": areas[w], "gradient": grad, "energy_sum": exact_partial(E[w]),
                "area_sum": exact_partial(areas[w]), "flips": int(flips),
                "slack": 0.5 * slack}

    def kites(self, eval_id: int):
        """``(edges (k, 2) global ids, kite masses (k,))`` of a recent evaluation, or None."""
        return self._kites.get(eval_id)

    # ------------------------------------------------------------------ preconditioner
    def build_preconditioner(self, edges, kite, *, areas_mean: float, shift: float,
                             solver, cycles: int, mass, cross) -> float:
        """The graph-Laplacian preconditioner of the owned cells (the principal block of the
        global shifted Laplacian: ``cross`` carries half the kite mass of the edges to other
        blocks, which :class:`~sphcvt.optimize.preconditioners.LaplacianPreconditioner` adds
        twice to the diagonal).  Returns its set-up time (s)."""
        from ..optimize.preconditioners import LaplacianPreconditioner

        self._pre = None  # the old block solver goes before the new one is built
        self._pre = LaplacianPreconditioner(edges, kite, len(self.owned), areas_mean=areas_mean,
                                            radius=self.radius, shift=shift, solver=solver,
                                            cycles=cycles, surface=self.surface, mass=mass,
                                            boundary_mass=cross)
        return self._pre.setup_seconds

    def apply_preconditioner(self, points, g):
        """``P A_b^{-1} P g`` on the owned cells."""
        return self._pre.apply(np.ascontiguousarray(points), np.ascontiguousarray(g))

    # ------------------------------------------------------------------ bookkeeping
    def memory(self) -> dict:
        """Sizes (bytes) of what the block keeps between evaluations, and its counts."""
        tri = 0 if self.tri is None else self.tri.triangles.nbytes + self.tri.neighbors.nbytes
        kites = sum(e.nbytes + k.nbytes for e, k in self._kites.values())
        local = 0 if self.local is None else len(self.local)
        return {"block": self.index, "owned": len(self.owned), "local": local,
                "triangulation_bytes": tri, "kite_bytes": kites, **self.stats}

    def worker_rss(self) -> dict:
        """This process's resident and peak resident memory (bytes)."""
        return process_memory()


def process_memory() -> dict:
    """The current and peak resident set size of this process (bytes).

    On Linux from ``/proc/self/status`` (``VmRSS``, ``VmHWM``: this process's own memory map);
    ``getrusage``'s ``ru_maxrss`` is the fallback, but it is not used where ``/proc`` exists:
    a worker process spawned by a large client inherits the client's resident size in it.
    """
    rss = peak = None
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    peak = int(line.split()[1]) * 1024
                elif line.startswith("VmRSS:"):
                    rss = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if peak is None or rss is None:
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        try:
            import psutil

            rss = psutil.Process().memory_info().rss
        except ImportError:  # pragma: no cover - psutil comes with distributed
            rss = peak
    return {"rss": int(rss), "peak_rss": int(peak)}


def _within(z: np.ndarray, h: np.ndarray, cand: np.ndarray, k: int = 16) -> np.ndarray:
    """Mask of the candidates within ``h_i`` of some owned generator ``z_i``.

    Each candidate looks at its ``k`` nearest owned generators within ``max h``; one that has
    ``k`` of them there (so maybe more beyond) is kept too -- keeping too many is safe, too few
    is not.
    """
    tree = cKDTree(z)
    hmax = float(h.max())
    k = min(k, len(z))
    d, j = tree.query(cand, k=k, distance_upper_bound=hmax)
    if k == 1:
        d, j = d[:, None], j[:, None]
    found = np.isfinite(d)
    jj = np.where(found, j, 0)
    near = found & (d <= h[jj])
    return near.any(axis=1) | found[:, -1]
