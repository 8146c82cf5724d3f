"""The relaxation of a variable-resolution grid's spots (:mod:`sphcvt.grids.relax`): its time
against the optimizer's in the same run, and the MPAS quality before and after.

The 60-15 km width (``--refine 40,-100,4500,15,60``) with every length times ``--scale``
(1: the real 472,706-cell grid, minutes; 2: 121,362 cells; 4: 32,562 cells, seconds), generated
as ``sphcvt grid`` does but with ``relax=False``; then :func:`relax_spots` on its generators.
One JSON row per scale into ``data_out/bench_relax.json``: the optimizer's and the
relaxation's seconds and their ratio, evaluations, r_rms and the quality report's obtuse
triangles, smallest angle, cellQuality min and short edges before and after.

Measured (2026-12-24, ``python3 validation/bench_relax.py --scale 4 2``, factor 0.85):

=====  =======  =========  =======  ========  ==============  ==============
scale  cells    optimizer  relax    ratio     obtuse          cellQuality min
=====  =======  =========  =======  ========  ==============  ==============
4      32,114   12.0 s     2.0 s    0.17      6 -> 0          0.017 -> 0.208
2      121,826  73.5 s     3.2 s    0.044     9 -> 0 (1 nudge) 0.038 -> 0.164
1      472,706  251 s      11.7 s   0.047     29 -> 0 (1 nudge) 0.011 -> 0.154
=====  =======  =========  =======  ========  ==============  ==============

(the full-scale row from the ``sphcvt grid`` run's own report); r_rms fell in each (9.7e-5 ->
7.7e-5, 9.6e-5 -> 9.3e-5, 9.3e-5 -> 5.4e-5), the smallest angle stayed 39.4-40.1°.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data_out"
sys.path.insert(0, str(ROOT))


def quality(points, radius, width) -> dict:
    """The quality report's headline numbers (:func:`sphcvt.grids.quality.quality_report`)."""
    from sphcvt.grids.mpas import build_mesh
    from sphcvt.grids.quality import quality_report
    from sphcvt.sphere.voronoi import SphereVoronoi

    vor = SphereVoronoi(points, radius=radius, check_duplicates=False)
    rep = quality_report(build_mesh(vor, width=width), diagram=vor, residuals=False)
    return {"obtuse": rep["obtuse_triangles"], "min_angle": rep["min_triangle_angle_deg"],
            "cell_quality_min": rep["cellQuality"]["min"], "short_edges": rep["short_edges"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, nargs="+", default=[2.0, 4.0])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if any(not s >= 1 for s in args.scale):
        raise SystemExit("--scale: every scale must be >= 1")
    from sphcvt import Sphere
    from sphcvt.grids import generate_grid, refined_circle
    from sphcvt.grids.relax import relax_spots

    rows = []
    for s in args.scale:
        width = refined_circle(40, -100, 4500, 15 * s, 60 * s)
        t0 = time.perf_counter()
        grid = generate_grid(width, rng=args.seed, relax=False)
        t_opt = time.perf_counter() - t0
        before = quality(grid.points, grid.radius, width)
        t1 = time.perf_counter()
        pts, ev, rep = relax_spots(grid.points, width.density(), surface=Sphere(grid.radius),
                                   tol=1e-4, diagram=grid.diagram)
        t_relax = time.perf_counter() - t1
        after = quality(pts, grid.radius, width)
        row = {"scale": s, "cells": len(pts), "optimizer_seconds": round(t_opt, 1),
               "relax_seconds": round(t_relax, 2), "ratio": round(t_relax / t_opt, 4),
               "evaluations": grid.report["evaluations"], "r_rms_before": grid.report["r_rms"],
               "r_rms_after": None if ev is None else float(ev.r_rms), "kept": rep["kept"],
               "reason": rep["reason"], "passes": rep["passes"], "nudged": rep["nudged"],
               "before": before, "after": after}
        rows.append(row)
        print(json.dumps(row), flush=True)
    OUT.mkdir(exist_ok=True)
    from sphcvt._io import atomic_write_json

    atomic_write_json(OUT / "bench_relax.json", {"rows": rows})
    print("wrote", OUT / "bench_relax.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
