"""The finest level of a variable-resolution cascade from one refined start, run several ways:
which choices change its evaluation count or its mesh quality.

The 60-15 km width (``--refine 40,-100,4500,15,60``) with every length multiplied by
``--scale`` (4: 32,562 cells, seconds to two minutes per variant; 2: 121,362 cells). The
coarse levels run once as ``sphcvt grid`` runs them (``auto_levels``, the default start,
P-L-BFGS to r_rms 1e-4, coarse tolerance 1e-4); the last coarse level is refined by midpoints,
and that start is optimised to r_rms 1e-4 by each variant:

* ``baseline`` -- P-L-BFGS(7, 20) with the graph Laplacian (AMG), the cascade's choice;
* ``jitter:A`` -- the start moved by a random tangent step of A times each cell's size;
* ``lloyd:K`` -- K Lloyd steps first;
* ``lbfgs``, ``pnlcg``, ``anderson`` -- other optimizers with their defaults;
* ``hessian`` -- P-L-BFGS with the exact Hessian (modified Cholesky) as the preconditioner;
* ``ic0`` -- the Laplacian solved by IC(0) instead of one AMG V-cycle;
* ``coarse_tol:T`` -- the last coarse level stopped at T instead of 1e-4.

Each row: evaluations, seconds, r_rms, energy relative to the first variant run, and the
quality report ``sphcvt grid`` writes (smallest Delaunay angle, obtuse triangles, cellQuality
min, short edges, non-hexagonal cells).  The baseline row also says how global the late motion
is: the share of cells that move by more than 1 % of their size (sqrt of the cell area) from
iteration 30 to the end.

Measured (2026-12-24, ``--scale 4``, seed 1; this script's output): baseline 149 evaluations
(39.1°, 2 obtuse, cellQuality 0.020); jitter 0.05 / 0.15 / 0.3: 145 / 146 / 158
(``--jitter-seed 7``: 146 / 188 / 224; the 0.3 start ends 0.07 % lower in energy); 20 Lloyd
steps first 198; L-BFGS 163; PNLCG 193; Anderson 959; the exact-Hessian preconditioner 172 (10x
the time); IC(0) 194; the last coarse level stopped at 3e-4 / 1e-3 instead of 1e-4: 165 / 116.
At ``--scale 2`` (121,362 cells): baseline 233, last coarse level at 3e-4 / 1e-3: 282 / 199; at
``--scale 1`` (the real 471,298-cell finest level): baseline 249 (37.9°, 18 obtuse, cellQuality
0.0024), last coarse level at 1e-3: 315. The smallest angle stayed 37.8-40.4° and cellQuality
min 0.002-0.19 in every run. The looser last coarse level shortened the finest level at the two
smaller scales (by 15-22 %, into higher minima) and lengthened it by 27 % at full scale: no
variant helps. The evaluations are spent rearranging defects (``validation/defect_growth.py``),
and from iteration 30 on 97 % (``--scale 4``), 99 % (``--scale 2``) and 99.7 % (``--scale 1``)
of the cells still move by more than 1 % of their size (the baseline row's
``share_moving_after_30``): the motion is global (elastic), not confined to the transition
zone.

Usage::

    python validation/fine_level_variants.py                       # every variant, --scale 4
    python validation/fine_level_variants.py --variants baseline ic0 jitter:0.1
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data_out"
sys.path.insert(0, str(ROOT))

DEFAULT = ["baseline", "jitter:0.05", "jitter:0.15", "jitter:0.3", "lloyd:20", "lbfgs",
           "pnlcg", "anderson", "hessian", "ic0", "coarse_tol:3e-4", "coarse_tol:1e-3"]


def mesh_quality(points: np.ndarray, radius: float, width) -> dict:
    """The MPAS quality report's headline numbers for a generator set (the report ``sphcvt
    grid`` writes: :func:`sphcvt.grids.quality.quality_report`)."""
    from sphcvt.grids.mpas import build_mesh
    from sphcvt.grids.quality import quality_report
    from sphcvt.sphere.voronoi import SphereVoronoi

    vor = SphereVoronoi(points, radius=radius, check_duplicates=False)
    rep = quality_report(build_mesh(vor, width=width), diagram=vor, residuals=False)
    return {"min_angle": rep["min_triangle_angle_deg"], "obtuse": rep["obtuse_triangles"],
            "cell_quality_min": rep["cellQuality"]["min"], "short_edges": rep["short_edges"],
            "defects": rep["defects"]}


#: the variants and whether each takes a number after ':'
VARIANTS = {"baseline": False, "jitter": True, "lloyd": True, "lbfgs": False, "pnlcg": False,
            "anderson": False, "hessian": False, "ic0": False, "coarse_tol": True}


def _parse_variant(variant: str) -> tuple[str, float | None]:
    """``name[:number]`` checked (a bad one ends the script before any long work)."""
    name, _, arg = variant.partition(":")
    if name not in VARIANTS:
        raise SystemExit(f"--variants: unknown variant {variant!r} (one of {sorted(VARIANTS)})")
    if not VARIANTS[name]:
        return name, None
    try:
        value = float(arg)
    except ValueError:
        raise SystemExit(f"--variants: {variant!r} needs a number after ':'") from None
    if not (np.isfinite(value) and value > 0):
        raise SystemExit(f"--variants: {variant!r} needs a number > 0")
    return name, value


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, default=4.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--variants", nargs="+", default=DEFAULT)
    ap.add_argument("--jitter-seed", type=int, default=1001,
                    help="seed of the jitter variants' random steps")
    args = ap.parse_args(argv)
    for v in args.variants:   # checked before the cascade runs
        _parse_variant(v)
    from sphcvt import Sphere
    from sphcvt.grids.generate import starting_points
    from sphcvt.grids.resolution import MPAS_EARTH_RADIUS, estimate_cell_count, refined_circle
    from sphcvt.optimize import StopRule, get_method
    from sphcvt.optimize.multilevel import auto_levels, coarse_count, multilevel, refine

    R = MPAS_EARTH_RADIUS
    width = refined_circle(40, -100, 4500, 15 * args.scale, 60 * args.scale)
    rho = width.density()
    sphere = Sphere(R)
    n = estimate_cell_count(width)
    levels = auto_levels(n, constant=False)
    if levels < 2:
        raise SystemExit("--scale gives a cascade of fewer than two refinements")
    pts, _ = starting_points(width, coarse_count(n, levels), kind="auto",
                             rng=np.random.default_rng(args.seed))
    below = multilevel(pts, rho, radius=R, levels=levels - 2, stop=StopRule(tol=1e-4),
                       coarse_tol=1e-4).points
    below = refine(below, surface=sphere, evaluation=sphere.evaluator(None).evaluate(below))
    coarse = {}

    def refined_start(tol: float) -> np.ndarray:
        """The last coarse level stopped at ``tol``, refined (computed once per tol)."""
        if tol not in coarse:
            c = get_method("plbfgs")(below, rho, surface=sphere, stop=StopRule(tol=tol)).points
            coarse[tol] = refine(c, surface=sphere,
                                 evaluation=sphere.evaluator(None).evaluate(c))
        return coarse[tol].copy()

    rows = []
    base_energy = None
    for variant in args.variants:
        name, value = _parse_variant(variant)
        tol = value if name == "coarse_tol" else 1e-4
        z = refined_start(tol)
        method, options, extra = "plbfgs", {}, 0
        t0 = time.perf_counter()
        if name == "jitter":
            ev = sphere.evaluator(None).evaluate(z)  # the cells' areas
            d = np.random.default_rng(args.jitter_seed).standard_normal(z.shape)
            d = sphere.tangent(z, d)
            z = z + value * np.sqrt(ev.cell_areas)[:, None] * d / np.sqrt(2.0)
            z = sphere.project(z)
        elif name == "lloyd":
            r = get_method("lloyd")(z, rho, surface=sphere,
                                    stop=StopRule(tol=1e-4, max_iter=int(value)))
            z, extra = r.points, r.evaluations
        elif name in ("lbfgs", "pnlcg", "anderson"):
            method = name
        elif name == "hessian":
            options = {"preconditioner": "hessian"}
        elif name == "ic0":
            options = {"solver": "ic0"}
        snap = {}

        def at_30(iteration, evaluation):
            if iteration == 30:
                snap["z"] = evaluation.points.copy()
                snap["h"] = np.sqrt(evaluation.cell_areas)
            return False

        res = get_method(method)(z, rho, surface=sphere, stop=StopRule(tol=1e-4, max_evals=3000),
                                 callback=at_30 if name == "baseline" else None, **options)
        seconds = time.perf_counter() - t0
        if base_energy is None:
            base_energy = res.energy
        row = {"variant": variant, "cells": len(res.points),
               "evaluations": int(res.evaluations + extra), "seconds": round(seconds, 1),
               "r_rms": res.r_rms, "converged": bool(res.converged),
               "energy_vs_first": res.energy / base_energy - 1.0,
               **mesh_quality(res.points, R, width)}
        if snap:
            moved = np.linalg.norm(res.points - snap["z"], axis=1) / snap["h"]
            row["share_moving_after_30"] = float(np.mean(moved > 0.01))
        rows.append(row)
        print(json.dumps(row), flush=True)
    OUT.mkdir(exist_ok=True)
    from sphcvt._io import atomic_write_json

    atomic_write_json(OUT / "fine_level_variants.json",
                      {"scale": args.scale, "seed": args.seed, "levels": levels, "rows": rows})
    print("wrote", OUT / "fine_level_variants.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
