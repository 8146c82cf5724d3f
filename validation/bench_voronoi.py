"""Benchmark: sphcvt.SphereVoronoi vs scipy.spatial.SphericalVoronoi, and our Delaunay vs qhull.

Every measurement runs in a fresh subprocess on the same points (seeded), so the peak resident
memory of each is measured on its own; the kinds are interleaved within each repetition so that
a shared, noisy machine disturbs them alike, and the median over ``--repeat`` runs is reported.

Kinds (all on the same N random points on the unit sphere):

* ``scipy``: ``SphericalVoronoi(x)`` + ``sort_vertices_of_regions()`` + ``calculate_areas()``;
* ``ours``: ``SphereVoronoi(x)`` (validates the input, including the duplicate check scipy also
  does, and gives sorted CSR cells, adjacency, edges and exact areas);
* ``qhull``: ``scipy.spatial.ConvexHull(x)`` (the Delaunay triangulation SphereVoronoi used to
  build on);
* ``delaunay``: ``sphcvt.sphere.delaunay.spherical_delaunay(x)`` (triangles + neighbours).

Ratios ``ours / scipy`` and ``delaunay / qhull`` are of medians in the same run.  ``--breakdown``
adds the stages of ``ours`` (validation, Delaunay, cells) from one extra in-process run.  Writes
``data_out/bench_voronoi.csv`` (one row per N) and ``data_out/bench_voronoi.json`` (every sample)
and prints a table.

Usage: ``nice python validation/bench_voronoi.py [--sizes 1000 10000 100000 1000000]
[--repeat 5] [--kinds scipy ours qhull delaunay] [--breakdown]``
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

KINDS = ("scipy", "ours", "qhull", "delaunay")


def _points(n: int, seed: int):
    import numpy as np

    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    return x


def worker(kind: str, n: int, seed: int) -> None:
    import numpy as np

    x = _points(n, seed)
    warm = _points(64, seed + 1)
    if kind == "ours":
        from sphcvt import SphereVoronoi

        SphereVoronoi(warm)  # JIT warm-up (compiled kernels are cached on disk)
    elif kind == "delaunay":
        from sphcvt.sphere.delaunay import spherical_delaunay

        spherical_delaunay(warm)
    elif kind == "scipy":
        from scipy.spatial import SphericalVoronoi
    else:
        from scipy.spatial import ConvexHull
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    c0 = time.process_time()
    extra = {}
    if kind == "ours":
        vor = SphereVoronoi(x)
        extra["area_error"] = abs(float(vor.areas.sum()) / (4 * np.pi) - 1)
    elif kind == "scipy":
        sv = SphericalVoronoi(x)
        sv.sort_vertices_of_regions()
        extra["area_error"] = abs(float(sv.calculate_areas().sum()) / (4 * np.pi) - 1)
    elif kind == "qhull":
        hull = ConvexHull(x)
        extra["triangles"] = len(hull.simplices)
    else:
        tri, _ = spherical_delaunay(x)
        extra["triangles"] = len(tri)
    sec = time.perf_counter() - t0
    cpu = time.process_time() - c0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"seconds": sec, "cpu_seconds": cpu, "peak_rss_mib": peak,
                      "baseline_rss_mib": base, **extra}))


def breakdown(n: int, seed: int) -> dict:
    """Stages of SphereVoronoi in this process (after a warm-up), wall seconds."""
    import numpy as np

    from sphcvt import SphereVoronoi
    from sphcvt.sphere._kernels import voronoi_cells
    from sphcvt.sphere.delaunay import insertion_order, triangulate_unit
    from sphcvt.sphere.voronoi import validate_sphere_points

    x = _points(n, seed)
    SphereVoronoi(_points(64, seed + 1))
    out = {}
    t = time.perf_counter()
    pts = validate_sphere_points(x, check_duplicates=False)
    out["validate"] = time.perf_counter() - t
    t = time.perf_counter()
    insertion_order(pts)
    out["insertion_order"] = time.perf_counter() - t
    t = time.perf_counter()
    tri, nbr, order, upts = triangulate_unit(pts)
    out["delaunay (incl. order)"] = time.perf_counter() - t
    t = time.perf_counter()
    voronoi_cells(tri, nbr, order, upts, np.empty((0, 3)))
    out["cells"] = time.perf_counter() - t
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000, 1000000])
    ap.add_argument("--repeat", type=int, default=3, help="runs per size and kind (median)")
    ap.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--breakdown", action="store_true")
    ap.add_argument("--out", default="data_out/bench_voronoi.csv")
    ap.add_argument("--worker", nargs=2, metavar=("KIND", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.worker[0], int(args.worker[1]), args.seed)
        return
    rows, samples = [], []
    kinds = args.kinds
    head = " ".join(f"{k + ' s':>11} {k + ' MiB':>12}" for k in kinds)
    print(f"{'N':>9} {head} {'ours/scipy':>10} {'del/qhull':>10}", flush=True)
    for n in args.sizes:
        runs = {k: [] for k in kinds}
        for rep in range(args.repeat):
            for kind in kinds:
                out = subprocess.run([sys.executable, __file__, "--worker", kind, str(n),
                                      "--seed", str(args.seed)], capture_output=True, text=True,
                                     check=True, env=os.environ)
                r = json.loads(out.stdout.strip().splitlines()[-1])
                runs[kind].append(r)
                samples.append({"N": n, "kind": kind, "rep": rep, **r})
        row = {"N": n, "repeat": args.repeat}
        for kind in kinds:
            row[f"{kind}_seconds"] = statistics.median(r["seconds"] for r in runs[kind])
            row[f"{kind}_cpu_seconds"] = statistics.median(r["cpu_seconds"] for r in runs[kind])
            row[f"{kind}_peak_rss_mib"] = statistics.median(r["peak_rss_mib"]
                                                            for r in runs[kind])
            if "area_error" in runs[kind][0]:
                row[f"{kind}_area_error"] = max(r["area_error"] for r in runs[kind])
        if "ours" in kinds and "scipy" in kinds:
            row["ratio_ours_over_scipy"] = row["ours_seconds"] / row["scipy_seconds"]
            # per repetition too: the spread of the ratio on a shared machine
            per = [o["seconds"] / s["seconds"] for o, s in zip(runs["ours"], runs["scipy"])]
            row["ratio_min"], row["ratio_max"] = min(per), max(per)
        if "delaunay" in kinds and "qhull" in kinds:
            row["ratio_delaunay_over_qhull"] = row["delaunay_seconds"] / row["qhull_seconds"]
        if args.breakdown:
            for stage, sec in breakdown(n, args.seed).items():
                row[f"ours_stage_{stage}"] = sec
        rows.append(row)
        cells = " ".join(f"{row[k + '_seconds']:>11.3f} {row[k + '_peak_rss_mib']:>12.0f}"
                         for k in kinds)
        r1 = row.get("ratio_ours_over_scipy", float("nan"))
        r2 = row.get("ratio_delaunay_over_qhull", float("nan"))
        print(f"{n:>9} {cells} {r1:>10.3f} {r2:>10.3f}", flush=True)
        if args.breakdown:
            print("          stages of ours: " + ", ".join(
                f"{k[len('ours_stage_'):]} {v:.3f} s" for k, v in row.items()
                if k.startswith("ours_stage_")), flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fields = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    tmp = out.with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, out)
    js = out.with_suffix(".json")
    tmp = js.with_suffix(".tmp")
    tmp.write_text(json.dumps({"rows": rows, "samples": samples}, indent=1))
    os.replace(tmp, js)
    print(f"wrote {out} and {js}")


if __name__ == "__main__":
    main()
