"""MPAS pipelines at scale: regional cuts and culling of a 2.6M-cell mesh, and byte-identical
files across thread counts.

1. Builds (once; cached in ``data_out/mpas_pipeline/``) a 2,621,442-cell global MPAS mesh: the
   level-9 bisected icosahedron with a vertex on each pole (the ``x1.2621442`` layout, ~15 km),
   its Voronoi diagram and every MPAS field, written by ``write_mpas`` (CDF-5: > 2M cells).
2. Times ``sphcvt region`` on it (read, cut, write the regional mesh and its graph.info) for
   a circle, an ellipse, a non-convex ``.pts`` polygon over the north pole and a GeoJSON
   polygon across the dateline, and ``sphcvt cull --mask land``, each in a fresh process with
   its peak RSS (``/usr/bin/time -v``); the target is <= 60 s per cut on the reference
   machine (``shared/tools/speed_unit.py`` factor printed with the results).
3. Runs ``sphcvt check`` on one regional result.
4. Runs the same ``sphcvt grid`` command with ``NUMBA_NUM_THREADS=1`` and ``2`` in fresh
   processes and compares the files byte by byte.

Writes ``data_out/mpas_pipeline/bench_mpas_pipeline.json``.  Usage::

    nice python3 validation/bench_mpas_pipeline.py [--level 9] [--skip-build]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "data_out", "mpas_pipeline")


def _env(**extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


def _timed(cmd, **env):
    t = time.perf_counter()
    p = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True,
                       env=_env(**env), cwd=OUT)
    wall = time.perf_counter() - t
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr)
    if p.returncode not in (0, 3):  # 3: sphcvt grid not converged, files written
        raise RuntimeError(f"{cmd} failed: {p.stderr[-2000:]}")
    return {"seconds": wall, "peak_rss_mb": int(m.group(1)) / 1024 if m else None,
            "stdout_tail": p.stdout[-400:]}


def build(level: int) -> tuple[str, dict]:
    from sphcvt.grids import build_mesh, polar_icosahedral, write_mpas
    from sphcvt.grids.resolution import MPAS_EARTH_RADIUS
    from sphcvt.sphere.voronoi import SphereVoronoi

    n = 10 * 4**level + 2
    path = os.path.join(OUT, f"x1.{n}.grid.nc")
    if os.path.exists(path):
        return path, {"cached": True, "nCells": n}
    t0 = time.perf_counter()
    pts = polar_icosahedral(level, radius=MPAS_EARTH_RADIUS)
    d = SphereVoronoi(pts, radius=MPAS_EARTH_RADIUS, check_duplicates=False)
    t1 = time.perf_counter()
    mesh = build_mesh(d, history=f"bench_mpas_pipeline level {level}")
    t2 = time.perf_counter()
    del d
    write_mpas(mesh, path, check=False)
    t3 = time.perf_counter()
    return path, {"cached": False, "nCells": n, "voronoi_s": t1 - t0, "fields_s": t2 - t1,
                  "write_s": t3 - t2, "bytes": os.path.getsize(path)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", type=int, default=9)
    args = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    res = {"machine_load": os.getloadavg()}
    try:
        unit = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared",
                            "tools", "speed_unit.py")  # ../shared/ beside the repository
        f = subprocess.run([sys.executable, unit],
                           capture_output=True, text=True, timeout=300)
        res["speed_unit"] = f.stdout.strip()[-200:]
    except Exception as exc:  # noqa: BLE001
        res["speed_unit"] = f"not run ({exc})"
    t = time.perf_counter()
    grid, info = build(args.level)
    info["seconds"] = time.perf_counter() - t
    res["build"] = info
    print("mesh", grid, info, flush=True)
    with open(os.path.join(OUT, "arctic.custom.pts"), "w") as fh:
        # a non-convex star over the north pole
        fh.write("Name: arctic_star\nType: custom\nPoint: 89.0, 0.0\n")
        for k in range(10):
            lat = 62.0 if k % 2 == 0 else 75.0
            fh.write(f"{lat}, {k * 36.0}\n")
    with open(os.path.join(OUT, "dateline.geojson"), "w") as fh:
        json.dump({"type": "Polygon", "coordinates": [[[160, -30], [-150, -30], [-150, 10],
                                                       [-170, 10], [-170, 30], [160, 30],
                                                       [160, -30]]]}, fh)
    sp = [sys.executable, "-m", "sphcvt"]
    cuts = {
        "circle_2000km": sp + ["region", grid, "--circle", "40,-100,2000", "--out",
                               "circle.grid.nc", "--quiet"],
        "ellipse_japan": sp + ["region", grid, "--ellipse", "38,138,1580,1000,45", "--out",
                               "japan.grid.nc", "--quiet"],
        "pts_polar_star": sp + ["region", grid, "--polygon", "arctic.custom.pts", "--out",
                                "arctic.grid.nc", "--quiet"],
        "geojson_dateline": sp + ["region", grid, "--polygon", "dateline.geojson", "--out",
                                  "dateline.grid.nc", "--quiet"],
        "cull_land": sp + ["cull", grid, "--mask", "land", "--out", "culled_mesh.nc",
                           "--quiet"],
    }
    res["cuts"] = {}
    for name, cmd in cuts.items():
        r = _timed(cmd)
        res["cuts"][name] = r
        print(name, round(r["seconds"], 1), "s", round(r["peak_rss_mb"] or 0), "MB", flush=True)
    r = subprocess.run(sp + ["check", "circle.grid.nc", "--json"], capture_output=True,
                       text=True, cwd=OUT, env=_env())
    rep = json.loads(r.stdout)
    res["check_circle"] = {"rc": r.returncode, "ok": rep["ok"], "nCells": rep["mesh"]["nCells"],
                           "bdyMaskCell_counts": rep["mesh"].get("bdyMaskCell_counts")}
    files = {}
    for threads in ("1", "2"):
        out = f"repro{threads}.nc"
        _timed(sp + ["grid", "--refine", "40,-100,1500,120,480", "--max-evals", "30", "--out",
                     out, "--quiet", "--partitions", "4"], NUMBA_NUM_THREADS=threads)
        with open(os.path.join(OUT, out), "rb") as fh:
            files[threads] = fh.read()
    res["reproducible_numba_threads_1_vs_2"] = files["1"] == files["2"]
    res["repro_file_bytes"] = len(files["1"])
    with open(os.path.join(OUT, "bench_mpas_pipeline.json"), "w") as fh:
        json.dump(res, fh, indent=2)
    print(json.dumps({k: v for k, v in res.items() if k != "cuts"}, indent=1))


if __name__ == "__main__":
    main()
