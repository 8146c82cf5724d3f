"""The client's side of a distributed evaluation: partition, halos, blocks, assembly.

A :class:`Session` serves every evaluator of a :class:`~sphcvt.distributed.DistributedSphere`
for one generator count: it partitions the generators into blocks
(:func:`~sphcvt.distributed.partition.partition_points`), creates the blocks (Dask actors or
local objects), builds each block's halo, and for each evaluation sends every block the current
coordinates of its local set, collects the owned cells' moments and assembles the global arrays.

Halos
-----
The client keeps reference positions (those of the last halo build of any block), the
largest displacement ``m`` of any generator from them, and per block a bound ``e_b`` on the
displacement from the positions its halo was built at to the reference; the points have moved
by at most ``δ_b = m + e_b`` since (the exactness test of :mod:`sphcvt.distributed.block`
needs it).  A halo is built from the cap a block asks for (:meth:`Block.plan_halo`): the points
of a KD-tree within the cap's radius plus the tree's own displacement bound are the
candidates, which the block filters by its per-cell radii at the current positions.  The tree
is rebuilt when that bound passes a quarter of the mean spacing.  Each block
says how much movement its halo still allows (``slack``); a block whose ``δ_b`` has used it up
gets a new halo before it is evaluated, so a retry (two evaluations of one block in one
iteration) happens only when cells grow.

Ghosts
------
Every local set also holds the generators nearest to 96 Fibonacci directions (spread over the
whole sphere), which close its convex hull; they are never owned by the block and never affect
an owned cell (see :mod:`sphcvt.distributed.block`).
"""

from __future__ import annotations

import itertools
import time

import numpy as np
from scipy.spatial import cKDTree

from .backend import make_backend
from ..tessellation.exact import exact_value, tree_reduce
from .partition import Partition, partition_points

__all__ = ["Session", "GHOSTS"]

#: generators spread over the sphere that close every block's local hull
GHOSTS = 96
#: a block whose local set outgrows this multiple of its owned cells triggers a new partition
#: (the points are not the ones the partition was made for)
_REPARTITION = 6.0
#: halo rebuilds of one block within one evaluation before it takes the whole sphere
_MAX_RETRIES = 12


class Session:
    """Partition, halos and blocks for one generator count (see the module notes).

    Parameters
    ----------
    radius : float
        Sphere radius R.
    points : (n, 3) float
        The generators the partition is made from.
    blocks : int
        Number of blocks B.
    client : distributed.Client or None
        Dask client (None: blocks in this process).
    partition : Partition, optional
        A given partition (a resumed checkpoint's).
    h : (n,) float, optional
        Initial halo radii per generator (a resumed checkpoint's).
    initial_halo : float
        Otherwise the first halo radius, in mean generator spacings.
    """

    _ids = itertools.count()

    def __init__(self, radius: float, points: np.ndarray, blocks: int, client=None, *,
                 partition: Partition | None = None, h: np.ndarray | None = None,
                 initial_halo: float = 5.0) -> None:
        self.radius = float(radius)
        z = np.ascontiguousarray(points, dtype=np.float64)
        self.n = len(z)
        self.client = client
        self.initial_halo = float(initial_halo)
        self.partition = partition if partition is not None else partition_points(z, blocks)
        self.owner = self.partition.owner()
        self.stats = {"evaluations": 0, "halo_builds": 0, "halo_retries": 0,
                      "halo_rebuilds_due": 0,
                      "repartitions": 0, "tree_builds": 0, "blocks_recreated": 0,
                      "bytes_sent": 0, "bytes_received": 0, "seconds_client": 0.0,
                      "seconds_blocks": 0.0, "serial_fallbacks": 0}
        self._configs: dict = {}
        self._eval_ids = itertools.count()
        self.closed = False
        self._start(z, h)

    # ------------------------------------------------------------------ set-up
    def _start(self, z: np.ndarray, h: np.ndarray | None) -> None:
        n, B = self.n, self.partition.blocks
        specs = [(b, self.radius, self.partition.owned(b), n) for b in range(B)]
        self.backend = make_backend(self.client, specs)
        self.local = [None] * B  # per block: global ids of its local set
        self.h = [None] * B  # per block: halo radii of its owned cells
        self.e = [0.0] * B  # per block: displacement from the reference when it was built
        self.slack = [None] * B  # per block: the movement its halo still allows
        self.complete = [False] * B
        self._pre_specs = None
        self.m = 0.0
        self._ref = np.array(z, copy=True)
        self._build_tree(z)
        # ghosts: the generators nearest to well-spread directions
        from ..sphere.pointsets import fibonacci

        k = min(GHOSTS, n)
        _, g = self._tree.query(fibonacci(k, radius=self.radius))
        self.ghosts = np.unique(np.asarray(g, dtype=np.int64))
        for key, cfg in self._configs.items():
            self._configure_all(key, *cfg)
        # first halos: a few mean spacings, or the checkpoint's radii
        spacing = np.sqrt(4.0 * np.pi * self.radius**2 / n)
        self._rebuild(z, list(range(B)),
                      h0=[None if h is None else h[self.partition.owned(b)] for b in range(B)],
                      initial=self.initial_halo * spacing)

    def _build_tree(self, z: np.ndarray) -> None:
        """A KD-tree of the generators at ``z`` (the reference positions)."""
        self._tree = cKDTree(z)
        self._tree_e = 0.0  # bound on the displacement from the tree's points to the reference
        self.stats["tree_builds"] += 1

    def _refresh(self, z: np.ndarray) -> None:
        """Make ``z`` the reference positions (every bound grows by the move ``m``)."""
        if self.m > 0.0:
            self.e = [e + self.m for e in self.e]
            self._tree_e += self.m
            self._ref = np.array(z, copy=True)
            self.m = 0.0

    def configure(self, key, density, degree: int, smooth: float) -> None:
        """Register an evaluator's density options on every block (once per key)."""
        if key in self._configs:
            return
        self._configs[key] = (density, degree, smooth)
        self._configure_all(key, density, degree, smooth)

    def _configure_all(self, key, density, degree, smooth) -> None:
        be = self.backend
        handles = {b: be.call(b, "configure", key, density, degree, smooth)
                   for b in range(self.partition.blocks)}
        be.results(handles, replay=self._replay)

    def _replay(self, b: int) -> None:
        """Restore block ``b`` after its worker was lost (configs, halo, preconditioner); a
        block lost again while it is restored is restored again from the start."""
        be = self.backend
        self.stats["blocks_recreated"] += 1
        again = self._replay
        for key, (density, degree, smooth) in self._configs.items():
            be.results({0: be.call(b, "configure", key, density, degree, smooth)}, replay=again)
        if self.local[b] is not None:
            be.results({0: be.call(b, "restore_halo", self.local[b], self.h[b],
                                   complete=self.complete[b])}, replay=again)
        if self._pre_specs is not None:
            args, kwargs = self._pre_specs[b]
            be.results({0: be.call(b, "build_preconditioner", *args, **kwargs)}, replay=again)

    # ------------------------------------------------------------------ halos
    def _rebuild(self, z: np.ndarray, blocks: list[int], *, h0=None, initial=None) -> None:
        """(Re)build the halos of ``blocks`` at the current positions ``z``."""
        be = self.backend
        self._refresh(z)
        if self._tree_e > 0.25 * np.sqrt(4.0 * np.pi * self.radius**2 / self.n):
            self._build_tree(z)
        move = self._tree_e  # the tree's points are at most this far from z
        owned = {b: z[self.partition.owned(b)] for b in blocks}
        given = {b: None if h0 is None else h0[b] for b in blocks}
        plans = be.results({b: be.call(b, "plan_halo", owned[b], initial, given[b])
                            for b in blocks}, replay=self._replay)
        handles = {}
        for b in blocks:
            centre, cap = plans[b]
            complete = cap + move >= 2.0 * self.radius
            if complete:
                cand = np.setdiff1d(np.arange(self.n), self.partition.owned(b),
                                    assume_unique=True)
            else:
                cand = np.asarray(self._tree.query_ball_point(centre * self.radius, cap + move),
                                  dtype=np.int64)
                cand = cand[self.owner[cand] != b]
            self.stats["bytes_sent"] += owned[b].nbytes + 24 * len(cand)
            handles[b] = be.call(b, "set_halo", owned[b], cand, z[cand], self.ghosts,
                                 complete=bool(complete))
            self.complete[b] = bool(complete)
        out = be.results(handles, replay=self._replay)
        for b in blocks:
            self.local[b], self.h[b] = out[b]
            self.e[b] = 0.0
            self.slack[b] = None
            self.stats["halo_builds"] += 1

    def halo_fraction(self) -> float:
        """(Σ |local set| - n) / n: the extra points all blocks triangulate."""
        return float(sum(len(loc) for loc in self.local) - self.n) / self.n

    # ------------------------------------------------------------------ evaluation
    def _moved(self, z: np.ndarray) -> None:
        d = z - self._ref
        self.m = float(np.sqrt(np.max(np.einsum("ij,ij->i", d, d))))

    def evaluate(self, key, z: np.ndarray, *, repair: bool, max_flip_fraction: float):
        """Evaluate every block at the generators ``z``; returns ``(eval_id, results)`` with
        one result dict per block, or None when a block found no valid triangulation."""
        t0 = time.perf_counter()
        z = np.ascontiguousarray(z, dtype=np.float64)
        self._moved(z)
        eval_id = next(self._eval_ids)
        self.stats["evaluations"] += 1
        be = self.backend
        todo = list(range(self.partition.blocks))
        results: dict = {}
        retries = {b: 0 for b in todo}
        wait = 0.0
        due = [b for b in todo if self.slack[b] is not None and self.m + self.e[b] >= self.slack[b]]
        if due:  # their halos allow no more movement: rebuild before evaluating
            self.stats["halo_rebuilds_due"] += len(due)
            self._rebuild(z, due)
        while todo:
            handles = {}
            for b in todo:
                coords = z[self.local[b]]
                self.stats["bytes_sent"] += coords.nbytes
                handles[b] = be.call(b, "evaluate", key, eval_id, coords,
                                     self.m + self.e[b], repair=repair,
                                     max_flip_fraction=max_flip_fraction)
            t1 = time.perf_counter()
            out = be.results(handles, replay=self._replay)
            wait += time.perf_counter() - t1
            todo = []
            for b, res in out.items():
                if res["status"] == "ok":
                    results[b] = res
                    self.slack[b] = res["slack"]
                    self.stats["bytes_received"] += sum(
                        res[k].nbytes for k in ("mass", "first_moment", "energy", "areas",
                                                "gradient"))
                elif res["status"] == "degenerate":
                    return None
                else:
                    retries[b] += 1
                    self.stats["halo_retries"] += 1
                    todo.append(b)
            if todo:
                self._rebuild(z, todo)
                big = [b for b in todo
                       if len(self.local[b]) > _REPARTITION * len(self.partition.owned(b))
                       and not self.complete[b]]
                if big and self.partition.blocks > 1 and self.stats["repartitions"] < 3:
                    # these generators are not the ones the blocks were cut for
                    self.repartition(z)
                    return self.evaluate(key, z, repair=repair,
                                         max_flip_fraction=max_flip_fraction)
                for b in todo:
                    if retries[b] >= _MAX_RETRIES and not self.complete[b]:
                        raise RuntimeError(f"block {b}: the halo did not become exact after "
                                           f"{retries[b]} retries")
        self.stats["seconds_blocks"] += wait
        self.stats["seconds_client"] += time.perf_counter() - t0 - wait
        self.stats["blocks_recreated"] = self.backend.recreated
        return eval_id, results

    def repartition(self, z: np.ndarray) -> None:
        """Cut new blocks for the generators ``z`` (same number of blocks)."""
        self.backend.close()
        self.partition = partition_points(z, self.partition.blocks)
        self.owner = self.partition.owner()
        self.stats["repartitions"] += 1
        self._start(z, None)

    def assemble(self, results: dict):
        """Global arrays from the blocks' owned rows: ``mass, first_moment, energy, areas,
        gradient``, the exact energy and area totals, and the repair's flips."""
        n = self.n
        mass = np.empty(n)
        M = np.empty((n, 3))
        E = np.empty(n)
        areas = np.empty(n)
        grad = np.empty((n, 3))
        flips = 0
        for b, res in results.items():
            o = self.partition.owned(b)
            mass[o] = res["mass"]
            M[o] = res["first_moment"]
            E[o] = res["energy"]
            areas[o] = res["areas"]
            grad[o] = res["gradient"]
            flips = -1 if res["flips"] < 0 or flips < 0 else flips + res["flips"]
        # exact integer partials added in a tree: the totals do not depend on the partition
        energy = exact_value(tree_reduce([r["energy_sum"] for r in results.values()], sum))
        area = exact_value(tree_reduce([r["area_sum"] for r in results.values()], sum))
        return mass, M, E, areas, grad, energy, area, flips

    def kites(self, eval_id: int, z: np.ndarray, key, *, repair: bool,
              max_flip_fraction: float):
        """Edges ``(ne, 2)`` (lower index first, sorted) and kite masses of an evaluation."""
        be = self.backend
        got = be.results({b: be.call(b, "kites", eval_id) for b in range(self.partition.blocks)},
                         replay=self._replay)
        if any(v is None for v in got.values()):
            # the blocks have moved on (or one was re-created): evaluate these points again
            again = self.evaluate(key, z, repair=repair, max_flip_fraction=max_flip_fraction)
            if again is None:
                return None
            got = be.results({b: be.call(b, "kites", again[0])
                              for b in range(self.partition.blocks)}, replay=self._replay)
        edges = np.concatenate([got[b][0] for b in range(self.partition.blocks)])
        kite = np.concatenate([got[b][1] for b in range(self.partition.blocks)])
        self.stats["bytes_received"] += edges.nbytes + kite.nbytes
        order = np.argsort(edges[:, 0] * np.int64(self.n) + edges[:, 1], kind="stable")
        return np.ascontiguousarray(edges[order]), np.ascontiguousarray(kite[order])

    # ------------------------------------------------------------------ preconditioner
    def build_preconditioner(self, specs: list) -> float:
        """Build one block preconditioner per block (``specs[b] = (args, kwargs)``); returns
        the longest set-up time (s)."""
        self._pre_specs = specs
        be = self.backend
        out = be.results({b: be.call(b, "build_preconditioner", *a, **k)
                          for b, (a, k) in enumerate(specs)}, replay=self._replay)
        return float(max(out.values()))

    def apply_preconditioner(self, z: np.ndarray, g: np.ndarray) -> np.ndarray:
        be = self.backend
        handles = {}
        for b in range(self.partition.blocks):
            o = self.partition.owned(b)
            handles[b] = be.call(b, "apply_preconditioner", z[o], g[o])
            self.stats["bytes_sent"] += 48 * len(o)
        out = be.results(handles, replay=self._replay)
        x = np.empty_like(g)
        for b, xb in out.items():
            x[self.partition.owned(b)] = xb
            self.stats["bytes_received"] += xb.nbytes
        return x

    # ------------------------------------------------------------------ bookkeeping
    def halo_radii(self) -> np.ndarray:
        """(n,) float: every generator's current halo radius (checkpoints)."""
        h = np.empty(self.n)
        for b in range(self.partition.blocks):
            h[self.partition.owned(b)] = self.h[b]
        return h

    def memory(self) -> dict:
        """Per block: sizes kept and counts; per worker: resident memory."""
        be = self.backend
        blocks = be.results({b: be.call(b, "memory") for b in range(self.partition.blocks)},
                            replay=self._replay)
        return {"blocks": [blocks[b] for b in range(self.partition.blocks)],
                "placement": be.placement(), "processes": be.memory()}

    def info(self) -> dict:
        sizes = self.partition.sizes()
        return {**self.stats, "backend": self.backend.kind, "blocks": self.partition.blocks,
                "workers": self.backend.workers(), "block_min": int(sizes.min()),
                "block_max": int(sizes.max()), "halo_fraction": self.halo_fraction(),
                "ghosts": int(len(self.ghosts))}

    def close(self) -> None:
        """Release the blocks."""
        self.backend.close()
        self.closed = True
