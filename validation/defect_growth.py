"""Where the finest level of a variable-resolution cascade spends its evaluations: the number
of non-hexagonal cells over its iterations, and what the defects are.

The 60-15 km width (``--refine 40,-100,4500,15,60``) with every length multiplied by
``--scale`` (4: 32,562 cells, seconds; 1: the real case, 471,298 cells, minutes). The cascade is
the one ``sphcvt grid`` runs (levels from ``auto_levels``, the default start, P-L-BFGS to r_rms
1e-4); a callback counts cells whose Voronoi degree is not 6 every ``--every`` iterations of
the finest level. The defects of the finest level's start (the refined coarse level) and of the
result are grouped into connected clusters of non-hexagonal cells (a lone ``5`` or ``7`` is a
disclination; ``57`` an adjacent pair, i.e. a dislocation; longer strings are scars).

Measured (2026-12-24, ``--scale 4``): the finest level starts with 258 defects and ends with
388 after 149 evaluations, the count rising steadily while r_rms stays at 2e-4 - 7e-4. The
refined start's defects are 129 lone 5s, 117 lone 7s and three 5-5-7-7 clusters: refinement
puts a hexagon between the two cells of every adjacent 5-7 pair of the coarse level (252
defects, 15 such pairs, measured separately). A one-off experiment (not kept as a script) split
the coarse dislocations that midpoint refinement doubles (a 5-6-7 string) by pushing two fine
points of each across the flip that separates it (28 splits): 149 -> 142 evaluations, the
splits' extra defects gone within ten iterations -- not the bottleneck. The finest level's time
is spent growing the defect structure (~1.5x as many defects at 4x the cells), not relaxing a
fixed one: the result has 101 lone 5s and 96 lone 7s, 29 adjacent 5-7 pairs, 17 5-5-7 and 10
5-7-7 clusters: dislocations re-form and attach to the disclinations -- the scars of curved
crystals, whose length grows with the resolution, here screening the effective curvature of the
width function's transition zone.

Usage::

    python validation/defect_growth.py                 # --scale 4
    python validation/defect_growth.py --scale 2 --every 10
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data_out"
sys.path.insert(0, str(ROOT))


def degrees(evaluation) -> np.ndarray:
    """Voronoi degree of every cell, from the evaluation's adjacent pairs."""
    return np.bincount(evaluation.edges.ravel(), minlength=len(evaluation.points))


def clusters(evaluation) -> dict:
    """Connected clusters of non-hexagonal cells, by their sorted degree string."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    deg = degrees(evaluation)
    bad = deg != 6
    e = evaluation.edges[bad[evaluation.edges[:, 0]] & bad[evaluation.edges[:, 1]]]
    n = len(deg)
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    kinds: dict[str, int] = {}
    cells = np.flatnonzero(bad)
    order = cells[np.argsort(label[cells], kind="stable")]  # defect cells grouped by cluster
    starts = np.flatnonzero(np.r_[True, np.diff(label[order]) != 0])
    for group in (np.split(order, starts[1:]) if len(cells) else []):
        key = "".join(sorted(str(int(d)) for d in deg[group]))
        kinds[key] = kinds.get(key, 0) + 1
    return {"defects": int(bad.sum()),
            "degrees": {str(int(k)): int(v) for k, v in zip(*np.unique(deg, return_counts=True))},
            "clusters": dict(sorted(kinds.items(), key=lambda kv: -kv[1]))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, default=4.0)
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    from sphcvt import Sphere
    from sphcvt.grids.generate import starting_points
    from sphcvt.grids.resolution import MPAS_EARTH_RADIUS, estimate_cell_count, refined_circle
    from sphcvt.optimize import StopRule
    from sphcvt.optimize.multilevel import auto_levels, coarse_count, multilevel

    width = refined_circle(40, -100, 4500, 15 * args.scale, 60 * args.scale)
    n = estimate_cell_count(width)
    levels = auto_levels(n, constant=False)
    pts, _ = starting_points(width, coarse_count(n, levels), kind="auto",
                             rng=np.random.default_rng(args.seed))
    history = []
    start = {}

    def count(iteration, evaluation):
        if iteration == 0:  # the refined last coarse level: its defects
            start.update(clusters(evaluation))
        if iteration % args.every == 0:
            history.append({"iteration": int(iteration),
                            "defects": int(np.sum(degrees(evaluation) != 6)),
                            "r_rms": float(evaluation.r_rms)})
        return False

    t0 = time.perf_counter()
    res = multilevel(pts, width.density(), radius=MPAS_EARTH_RADIUS, levels=levels,
                     stop=StopRule(tol=1e-4), callback=count)
    seconds = time.perf_counter() - t0
    sphere = Sphere(MPAS_EARTH_RADIUS)
    final = clusters(sphere.evaluator(None).evaluate(res.points))
    print(f"{len(res.points)} cells, {levels} refinements, {res.evaluations} evaluations, "
          f"{seconds:.1f} s")
    for lev in res.info["levels"]:
        print(f"  level n = {lev['n']}: {lev['evaluations']} evaluations")
    for h in history[:: max(1, len(history) // 20)]:
        print(f"  finest iteration {h['iteration']:4d}: {h['defects']:6d} defects, "
              f"r_rms {h['r_rms']:.2e}")
    if start:
        print(f"finest start (the refined coarse level): {start['defects']} defects, clusters "
              f"{dict(list(start['clusters'].items())[:8])}")
    print(f"result: {final['defects']} defects, degrees {final['degrees']}, clusters "
          f"{dict(list(final['clusters'].items())[:8])}")
    OUT.mkdir(exist_ok=True)
    from sphcvt._io import atomic_write_json

    atomic_write_json(OUT / "defect_growth.json",
                      {"scale": args.scale, "cells": len(res.points), "levels": levels,
                       "evaluations": int(res.evaluations), "seconds": seconds,
                       "level_summaries": res.info["levels"], "finest_history": history,
                       "finest_start": start, "result": final})
    print("wrote", OUT / "defect_growth.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
