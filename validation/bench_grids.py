"""Benchmark of the climate-grid products: MPAS fields, invariants, writers, quality report.

For each icosahedral level (a vertex on each pole, as MPAS's x1 meshes) one fresh subprocess
times, on the same points: the Voronoi diagram (the baseline, ``SphereVoronoi``), the MPAS mesh
fields (``build_mesh``, TRiSK weights and quality fields included), the invariant checks, the
MPAS / SCRIP / UGRID writers and the quality report, and records its peak resident memory.
Times are also given as ratios to the Voronoi time of the same run.  Optionally (``--demo``)
times ``sphcvt demo`` end to end in a subprocess.  Writes ``data_out/bench_grids.json``.

Usage: ``python validation/bench_grids.py [--levels 5 6 7] [--demo]``
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def worker(level: int) -> None:

    from sphcvt.grids import (build_mesh, check_invariants, quality_report, write_mpas,
                              write_scrip, write_ugrid)
    from sphcvt.grids.generate import polar_icosahedral
    from sphcvt.grids.resolution import MPAS_EARTH_RADIUS as R
    from sphcvt.sphere.voronoi import SphereVoronoi

    SphereVoronoi(polar_icosahedral(1, radius=R), radius=R)  # JIT warm-up
    pts = polar_icosahedral(level, radius=R)
    out = {"level": level, "n_cells": len(pts)}
    t = time.perf_counter()
    vor = SphereVoronoi(pts, radius=R)
    out["voronoi_s"] = time.perf_counter() - t
    t = time.perf_counter()
    mesh = build_mesh(vor)
    out["build_mesh_s"] = time.perf_counter() - t
    t = time.perf_counter()
    rep = check_invariants(mesh)
    out["invariants_s"] = time.perf_counter() - t
    out["invariants_ok"] = rep["all_ok"]
    with tempfile.TemporaryDirectory() as d:
        for name, writer in (("mpas", write_mpas), ("scrip", write_scrip),
                             ("ugrid", write_ugrid)):
            t = time.perf_counter()
            writer(mesh, Path(d) / f"{name}.nc", check=False)
            out[f"write_{name}_s"] = time.perf_counter() - t
            out[f"write_{name}_MB"] = (Path(d) / f"{name}.nc").stat().st_size / 2**20
    t = time.perf_counter()
    quality_report(mesh, diagram=vor)
    out["quality_s"] = time.perf_counter() - t
    for key in [k for k in out if k.endswith("_s") and k != "voronoi_s"]:
        out[key.replace("_s", "_over_voronoi")] = out[key] / out["voronoi_s"]
    out["peak_rss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[5, 6, 7])
    ap.add_argument("--demo", action="store_true", help="also time `sphcvt demo`")
    ap.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        worker(args.worker)
        return
    rows = []
    for level in args.levels:
        res = subprocess.run([sys.executable, __file__, "--worker", str(level)],
                             capture_output=True, text=True, check=True)
        row = json.loads(res.stdout.strip().splitlines()[-1])
        rows.append(row)
        print(f"L{level} n={row['n_cells']:>8}  voronoi {row['voronoi_s']:6.2f}s  "
              f"mesh {row['build_mesh_s']:6.2f}s ({row['build_mesh_over_voronoi']:.1f}x)  "
              f"invariants {row['invariants_s']:5.2f}s  mpas {row['write_mpas_s']:5.2f}s  "
              f"quality {row['quality_s']:5.2f}s  peak {row['peak_rss_MB']:.0f} MB", flush=True)
    result = {"levels": rows}
    if args.demo:
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "sphcvt", "demo", "--out", d, "--quiet",
                            "--no-progress"], check=True)
            wall = time.perf_counter() - t
            summary = json.loads((Path(d) / "demo_summary.json").read_text())
        result["demo"] = {"wall_s": wall, "steps_s": summary["seconds"],
                          "nCells": summary["nCells"], "r_rms": summary["r_rms"]}
        print(f"sphcvt demo: {wall:.1f} s wall ({summary['nCells']} cells)")
    out = Path(__file__).resolve().parents[1] / "data_out" / "bench_grids.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
