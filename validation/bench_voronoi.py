"""Benchmark: sphcvt.SphereVoronoi vs scipy.spatial.SphericalVoronoi, in one run.

For each N the two are timed in fresh subprocesses on the same points (seeded), so the peak
resident memory of each is measured on its own.  scipy's time is construct +
``sort_vertices_of_regions`` + ``calculate_areas``; ours is the constructor, which validates the
input (including the duplicate check scipy also does) and gives sorted cells, adjacency, edges
and exact areas.  Writes ``data_out/bench_voronoi.csv`` and prints a table.

Usage: ``python validation/bench_voronoi.py [--sizes 1000 10000 100000 1000000] [--repeat 1]``
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path


def worker(kind: str, n: int, seed: int) -> None:
    import numpy as np

    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    if kind == "ours":
        from sphcvt import SphereVoronoi

        SphereVoronoi(np.random.default_rng(1).standard_normal((8, 3)), normalize=True)  # JIT warm-up
    else:
        from scipy.spatial import SphericalVoronoi
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    if kind == "ours":
        vor = SphereVoronoi(x)
        total = float(vor.areas.sum())
    else:
        sv = SphericalVoronoi(x)
        sv.sort_vertices_of_regions()
        total = float(sv.calculate_areas().sum())
    sec = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"seconds": sec, "peak_rss_mib": peak, "baseline_rss_mib": base,
                      "area_error": abs(total / (4 * np.pi) - 1)}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000, 1000000])
    ap.add_argument("--repeat", type=int, default=1, help="runs per size (best time is kept)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="data_out/bench_voronoi.csv")
    ap.add_argument("--worker", nargs=2, metavar=("KIND", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.worker[0], int(args.worker[1]), args.seed)
        return
    rows = []
    print(f"{'N':>9} {'scipy s':>9} {'ours s':>9} {'ratio':>7} {'scipy MiB':>10} {'ours MiB':>9}")
    for n in args.sizes:
        res = {}
        for kind in ("scipy", "ours"):
            best = None
            for _ in range(args.repeat):
                out = subprocess.run([sys.executable, __file__, "--worker", kind, str(n),
                                      "--seed", str(args.seed)], capture_output=True, text=True,
                                     check=True, env=os.environ)
                r = json.loads(out.stdout.strip().splitlines()[-1])
                if best is None or r["seconds"] < best["seconds"]:
                    best = r
            res[kind] = best
        ratio = res["ours"]["seconds"] / res["scipy"]["seconds"]
        rows.append({"N": n, "scipy_seconds": res["scipy"]["seconds"],
                     "ours_seconds": res["ours"]["seconds"], "ratio_ours_over_scipy": ratio,
                     "scipy_peak_rss_mib": res["scipy"]["peak_rss_mib"],
                     "ours_peak_rss_mib": res["ours"]["peak_rss_mib"],
                     "ours_area_error": res["ours"]["area_error"],
                     "scipy_area_error": res["scipy"]["area_error"]})
        print(f"{n:>9} {res['scipy']['seconds']:>9.3f} {res['ours']['seconds']:>9.3f} "
              f"{ratio:>7.3f} {res['scipy']['peak_rss_mib']:>10.0f} "
              f"{res['ours']['peak_rss_mib']:>9.0f}", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
