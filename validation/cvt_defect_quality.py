"""How good can a centroidal Voronoi mesh with pentagon-heptagon defects be?  The smallest
Delaunay angle and cellQuality at the defects of fully converged CVTs.

A variable-resolution mesh needs defects: where the width changes, the number of cells around a
ring changes, and each 5-7 pair (a dislocation) adds or removes a row (an estimate for the
60-15 km width: 2 pi 4500 km (1/15 - 1/60) / km ~ 1.4 10^3 rows end around its circle; the
default mesh has 1,914 non-hexagonal cells, measured).  This script measures what a *converged*
CVT (r_rms <= ``--tol``, default 1e-7) has at its defects, independent of how it was reached:

* ``uniform`` rows: ρ = 1 on the unit sphere from random starts (``--n`` generators, seeds
  ``--seeds``): every defect there is the CVT's own, no width gradient distorts it;
* ``refined`` row (``--refined-scale S``, default 4; 0 skips it): the 60-15 km width with every
  length times S, the cascade ``sphcvt grid`` runs, then P-L-BFGS on to ``--tol``.

For each: the smallest angle of the Delaunay triangles at hexagons only, at an *isolated*
dislocation (a 5 or 7 whose only non-hexagon within two rings is its partner) and overall;
the cellQuality (shortest over longest Voronoi edge of a cell) at the same cells; obtuse
triangles.  JSON into ``data_out/cvt_defect_quality.json``.

Measured (2026-12-24, ``python3 validation/cvt_defect_quality.py``): 10,000 generators, seed
1, r_rms 9.7e-8 after 733 evaluations, 1,188 defects: the 88 isolated dislocations' smallest
angles span 43.4-48.0° (10th percentile 44.6°, median 45.9°; 24 % of them below 45°), their
cells' cellQuality 0.23 at the least (10th percentile 0.36), hexagon-only triangles >= 47.2°,
the mesh's smallest angle 41.4° (at clustered defects), cellQuality min 0.21, no obtuse
triangle.  The refined width at scale 4 (32,562 cells, r_rms 8.5e-8, 390 defects): smallest
angle 39.9° (46 % of its isolated dislocations below 45°), cellQuality min 0.17, no obtuse
triangle.  So a smallest angle >= 45° or a cellQuality >= 0.3 over a mesh with thousands of
dislocations is beyond a CVT -- a quarter of the isolated dislocations of an undistorted CVT
are below 45° -- while obtuse triangles go once the mesh is converged (or its unconverged
spots relaxed: :mod:`sphcvt.grids.relax`).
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


def defect_quality(points: np.ndarray) -> dict:
    """Angles and cellQuality of the converged generators ``points (n, 3)`` by defect kind."""
    from scipy.sparse import coo_matrix
    from scipy.spatial import ConvexHull

    from sphcvt.grids.mpas import build_mesh
    from sphcvt.sphere.voronoi import SphereVoronoi

    u = points / np.linalg.norm(points, axis=1)[:, None]
    n = len(u)
    tri = ConvexHull(u).simplices
    deg = np.bincount(tri.ravel(), minlength=n)
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj = ((adj + adj.T) > 0).astype(np.int64)
    two = ((adj @ adj + adj) > 0).astype(np.int64)
    bad = (deg != 6).astype(np.int64)
    near = two @ bad - bad           # other defects within two rings
    iso = (deg != 6) & (near == 1)   # one half of an isolated 5-7 pair

    def angles(p, q, s):
        v1, v2 = q - p, s - p
        c = np.einsum("ij,ij->i", v1, v2) / np.linalg.norm(v1, axis=1) / np.linalg.norm(v2, axis=1)
        return np.degrees(np.arccos(np.clip(c, -1, 1)))

    a, b, c = u[tri[:, 0]], u[tri[:, 1]], u[tri[:, 2]]
    ang = np.stack([angles(a, b, c), angles(b, c, a), angles(c, a, b)], axis=1)
    mn, mx = ang.min(axis=1), ang.max(axis=1)
    hexes = (deg[tri] == 6).all(axis=1)
    at_iso = iso[tri].any(axis=1)
    per_iso = np.array([mn[(tri == v).any(axis=1)].min() for v in np.flatnonzero(iso & (deg == 7))])

    mesh = build_mesh(SphereVoronoi(u, check_duplicates=False))
    f = mesh.fields
    eoc, k = f["edgesOnCell"], f["nEdgesOnCell"]
    dv = f["dvEdge"][np.maximum(eoc, 0)]
    used = np.arange(eoc.shape[1])[None, :] < k[:, None]
    cq = np.where(used, dv, np.inf).min(axis=1) / np.where(used, dv, -np.inf).max(axis=1)
    q = lambda x: np.quantile(x, [0.0, 0.1, 0.5]).round(3).tolist() if len(x) else None  # noqa
    return {"cells": n, "defects": int(bad.sum()), "isolated_dislocations": int((iso & (deg == 7)).sum()),
            "min_angle": float(mn.min()), "obtuse": int((mx > 90).sum()),
            "min_angle_hexagons_only": float(mn[hexes].min()),
            "min_angle_at_isolated_dislocations": float(mn[at_iso].min()) if at_iso.any() else None,
            "isolated_dislocation_min_angle_q0_q10_q50": q(per_iso),
            "share_isolated_dislocations_below_45": float(np.mean(per_iso < 45)) if len(per_iso) else None,
            "cell_quality_min": float(cq.min()),
            "cell_quality_at_isolated_dislocations_q0_q10_q50": q(cq[iso]),
            "cell_quality_hexagons_q0": float(cq[(deg == 6) & (near == 0)].min())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--tol", type=float, default=1e-7)
    ap.add_argument("--refined-scale", type=float, default=4.0)
    args = ap.parse_args(argv)
    if args.n < 100 or not (0 < args.tol < 1) or args.refined_scale < 0:
        raise SystemExit("--n must be >= 100, --tol in (0, 1), --refined-scale >= 0")
    from sphcvt import Sphere
    from sphcvt.optimize import StopRule, get_method

    rows = []
    for seed in args.seeds:
        rng = np.random.default_rng(seed)
        x = rng.standard_normal((args.n, 3))
        t0 = time.perf_counter()
        r = get_method("plbfgs")(x / np.linalg.norm(x, axis=1)[:, None], None,
                                 surface=Sphere(1.0),
                                 stop=StopRule(tol=args.tol, max_evals=20_000))
        row = {"case": "uniform", "seed": seed, "evaluations": int(r.evaluations),
               "r_rms": float(r.r_rms), "seconds": round(time.perf_counter() - t0, 1),
               **defect_quality(r.points)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.refined_scale > 0:
        from sphcvt.grids.generate import starting_points
        from sphcvt.grids.resolution import (MPAS_EARTH_RADIUS, estimate_cell_count,
                                             refined_circle)
        from sphcvt.optimize.multilevel import auto_levels, coarse_count, multilevel

        s, R = args.refined_scale, MPAS_EARTH_RADIUS
        width = refined_circle(40, -100, 4500, 15 * s, 60 * s)
        rho = width.density()
        n = estimate_cell_count(width)
        levels = auto_levels(n, constant=False)
        t0 = time.perf_counter()
        pts, _ = starting_points(width, coarse_count(n, levels), kind="auto",
                                 rng=np.random.default_rng(1))
        res = multilevel(pts, rho, radius=R, levels=levels, stop=StopRule(tol=1e-4))
        r = get_method("plbfgs")(res.points, rho, surface=Sphere(R),
                                 stop=StopRule(tol=args.tol, max_evals=20_000))
        row = {"case": f"refined 60-15 km x{s:g}", "seed": 1,
               "evaluations": int(res.evaluations + r.evaluations), "r_rms": float(r.r_rms),
               "seconds": round(time.perf_counter() - t0, 1), **defect_quality(r.points)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    OUT.mkdir(exist_ok=True)
    from sphcvt._io import atomic_write_json

    atomic_write_json(OUT / "cvt_defect_quality.json", {"tol": args.tol, "rows": rows})
    print("wrote", OUT / "cvt_defect_quality.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
