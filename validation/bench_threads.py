"""The compiled kernels on one thread and on all of them, alternated in one run (issue 14).

Two modes:

* default: one energy + gradient evaluation of a variable-width mesh (the repair path at the
  grid generator's tiers, tol 1e-4) and one AMG V-cycle of its graph Laplacian, with 1 and
  with ``--threads`` kernel threads, alternated in this process, ``2 * --pairs`` times each
  (this machine's speed drifts by 2x within minutes); minimum and median wall times, and a
  check that both give bitwise the same values.
* ``--grid``: the whole ``sphcvt grid --refine 40,-100,4500,15,60`` command (or ``--args``), a
  fresh process each, ``SPHCVT_NUM_THREADS=--threads`` and ``=1`` alternated, ``--pairs``
  times each: wall time, peak RSS and whether every run's MPAS file is byte-identical to the
  first's (a failed run, one without a file, is reported and makes it false).

Usage::

    python validation/bench_threads.py [--mesh M.nc] [--threads 2] [--pairs 4]
    python validation/bench_threads.py --grid [--args "--refine 40,-100,4500,15,60"] [--pairs 1]

``--mesh`` takes a mesh ``sphcvt grid`` wrote (its cell centres are the generators); by default
the 60-15 km width's density-adapted start.  Writes ``data_out/bench_threads[_grid].json``.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphcvt._threads import get_num_threads, num_threads  # noqa: E402

#: the child process of ``--grid``: runs the CLI and prints its own peak RSS (kB) last
_CHILD = ("import resource, runpy, sys\n"
          "sys.argv = ['sphcvt'] + sys.argv[1:]\n"
          "try:\n"
          "    runpy.run_module('sphcvt', run_name='__main__')\n"
          "except SystemExit as exc:\n"
          "    code = exc.code\n"
          "else:\n"
          "    code = 0\n"
          "print('PEAK_KB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, flush=True)\n"
          "sys.exit(code)\n")


def _speed() -> str:
    tool = ROOT.parent / "shared" / "tools" / "speed_unit.py"
    if not tool.exists():
        return "n/a"
    out = subprocess.run([sys.executable, str(tool)], capture_output=True, text=True)
    return out.stdout.strip()


def bench_kernels(args) -> dict:
    from sphcvt.grids import read_mpas
    from sphcvt.grids.generate import starting_points
    from sphcvt.grids.resolution import MPAS_EARTH_RADIUS, estimate_cell_count, refined_circle
    from sphcvt.optimize.preconditioners import LaplacianPreconditioner
    from sphcvt.sphere.repair import smooth_for
    from sphcvt.surfaces import Sphere

    w = refined_circle(40.0, -100.0, 4500.0, 15.0, 60.0)
    if args.mesh:
        X = read_mpas(args.mesh).cell_xyz
    else:
        X, _ = starting_points(w, estimate_cell_count(w), rng=0)
    S = Sphere(MPAS_EARTH_RADIUS)
    X = S.project(X / np.linalg.norm(X, axis=1)[:, None] * MPAS_EARTH_RADIUS)
    q = S.project(X + 1e-3 * S.spacing(len(X))
                  * np.random.default_rng(0).standard_normal(X.shape))
    ev = S.evaluator(w.density(), degree=4, smooth=smooth_for(1e-4))
    base = ev.evaluate(X)
    pre = LaplacianPreconditioner(base.edges, base.kite_mass, len(X),
                                  areas_mean=4 * np.pi * MPAS_EARTH_RADIUS**2 / len(X),
                                  radius=MPAS_EARTH_RADIUS, solver="amg")
    counts = (1, args.threads)
    times = {f"{k}_{t}": [] for k in ("evaluation", "vcycle") for t in counts}
    last = {}
    for r in range(2 * args.pairs):
        for t in (counts if r % 2 == 0 else counts[::-1]):
            with num_threads(t):
                t0 = time.perf_counter()
                e = ev.evaluate(q, base=base)
                _ = e.gradient
                t1 = time.perf_counter()
                y = pre.apply(X, e.gradient)
                t2 = time.perf_counter()
            times[f"evaluation_{t}"].append(t1 - t0)
            times[f"vcycle_{t}"].append(t2 - t1)
            last[t] = (e.energy, e.gradient, e.kite_mass, y)
    a, b = last[1], last[args.threads]
    same = bool(a[0] == b[0] and all(np.array_equal(x, z) for x, z in zip(a[1:], b[1:])))
    return {"cells": len(X), "threads": counts,
            "seconds": {k: {"min": min(v), "median": float(np.median(v))}
                        for k, v in times.items()},
            "bitwise_same": same}


def bench_grid(args) -> dict:
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        order = []
        for r in range(args.pairs):
            many = str(args.threads)
            order += [many, "1"] if r % 2 == 0 else ["1", many]
        for i, setting in enumerate(order):
            env = dict(os.environ, SPHCVT_NUM_THREADS=setting)
            out = os.path.join(tmp, f"run{i}.nc")
            cmd = [sys.executable, "-c", _CHILD, "grid", *shlex.split(args.args), "--out", out,
                   "--no-progress"]
            before = _speed()
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
            wall = time.perf_counter() - t0
            peak = [ln for ln in proc.stdout.splitlines() if ln.startswith("PEAK_KB")]
            run = {"threads": int(setting), "returncode": proc.returncode, "wall_s": wall,
                   # ru_maxrss is in KiB on Linux
                   "peak_rss_gb": int(peak[-1].split()[1]) * 1024 / 1e9 if peak else None,
                   "speed_before": before, "speed_after": _speed(),
                   "file": os.path.exists(out)}
            if proc.returncode not in (0, 3):  # 3: written, not converged
                run["stderr_tail"] = proc.stderr[-2000:]
            runs.append((run, out))
            print(json.dumps(run), flush=True)
        files = [out for run, out in runs if run["file"]]
        same = (len(files) == len(runs) and len(files) >= 2
                and all(filecmp.cmp(files[0], p, shallow=False) for p in files[1:]))
    return {"args": args.args, "runs": [run for run, _ in runs],
            "files_byte_identical": same,
            "failed_runs": sum(1 for run, _ in runs if not run["file"])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default=None, help="generators from this MPAS mesh")
    ap.add_argument("--threads", type=int, default=max(2, get_num_threads()),
                    help="the thread count compared with 1 (at least 2)")
    ap.add_argument("--pairs", type=int, default=None)
    ap.add_argument("--grid", action="store_true", help="time the whole sphcvt grid command")
    ap.add_argument("--args", default="--refine 40,-100,4500,15,60",
                    help="sphcvt grid's arguments for --grid")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if args.pairs is None:
        args.pairs = 1 if args.grid else 4
    if args.threads < 2 or args.pairs < 1:
        ap.error("--threads must be at least 2 and --pairs at least 1")
    print(_speed(), flush=True)
    result = bench_grid(args) if args.grid else bench_kernels(args)
    result["speed_unit"] = _speed()
    out = Path(args.out or ROOT / "data_out" / ("bench_threads_grid.json" if args.grid
                                                 else "bench_threads.json"))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2, default=str))
    print(json.dumps(result, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
