"""Benchmark of the CCVT optimizers: Lloyd vs L-BFGS vs P-L-BFGS vs PNLCG vs multilevel.

For every generator count (icosahedral counts by default: 10,242, 40,962, 163,842, 655,362 --
the usual MPAS sizes) and density (``const``: ρ = 1; ``refined``: a regionally refined mesh,
30 km inside a spherical cap of radius 25° around (lon, lat) = (-100°, 40°), 120 km elsewhere,
tanh transition of half-width 6°, ρ = (h_min / h)^4) each method starts from the same Monte
Carlo set (drawn by the density, seed 0; multilevel draws its own coarse set) and runs, in a
fresh subprocess (so that peak memory is per run), until ``r_rms <= tol``, the evaluation
budget, or the wall-clock limit.  Recorded: iterations, evaluations (Voronoi diagrams),
seconds, final energy, r_rms, r_max, peak RSS, and the residual history.

Lloyd (``sphcvt.optimize.lloyd``, the baseline) rarely reaches 1e-6 at these sizes; its
asymptotic rate is measured on the last half of its run (geometric fit of r_rms per
evaluation) and the evaluations it would need are extrapolated (column ``lloyd_evals_to_tol``,
``ratio_vs_lloyd`` = that number / the method's evaluations).  ``lloyd-fast`` is the same
iteration (Anderson with memory 0) on the fast evaluator, to separate per-evaluation cost
from iteration count.

Writes ``data_out/bench_ccvt.csv``, ``data_out/bench_ccvt.json`` (with histories) and
``data_out/bench_ccvt_convergence.png`` (r_rms vs seconds).  Each run of a method reports a
ratio against the Lloyd run of the same size and density made in the same invocation.

Usage::

    nice python validation/bench_ccvt.py --sizes 10242 40962 --densities const refined
    nice python validation/bench_ccvt.py --sizes 163842 --methods plbfgs multilevel \\
        --time-limit 600
    nice python validation/bench_ccvt.py --eval-only 1000000   # per-evaluation timing

Be considerate on shared machines: run with ``nice`` and a ``--time-limit``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import multiprocessing as mp
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data_out"

METHODS = ("lloyd", "lloyd-fast", "anderson", "lbfgs", "plbfgs", "pnlcg", "multilevel")


def refined_density():
    """30 km in a cap of 25° around (-100°, 40°), 120 km elsewhere, tanh transition (6°)."""
    from sphcvt.density import CellWidthDensity, lonlat_to_xyz

    c = lonlat_to_xyz(-100.0, 40.0)

    def width(lon, lat):
        x = lonlat_to_xyz(lon, lat)
        d = np.degrees(np.arccos(np.clip(x @ c, -1.0, 1.0)))
        return 30.0 + 90.0 * 0.5 * (1.0 + np.tanh((d - 25.0) / 6.0))

    return CellWidthDensity(width, h_min=30.0, name="refined-30-120km")


def density_of(name: str):
    return None if name == "const" else refined_density()


def levels_for(n: int) -> int:
    """Multilevel depth: coarse grid of about 2,500 generators."""
    levels = 0
    while (n - 2) / 4 ** (levels + 1) >= 2000:
        levels += 1
    return levels


def _run(method: str, n: int, dname: str, tol: float, max_evals: int, time_limit: float,
         queue) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from sphcvt.optimize import StopRule, run
    from sphcvt.sphere.sampling import monte_carlo_points

    rho = density_of(dname)
    t_start = time.perf_counter()

    def callback(iteration, evaluation):
        return time.perf_counter() - t_start > time_limit

    stop = StopRule(tol=tol, max_evals=max_evals)
    kw: dict = {}
    if method == "multilevel":
        start = n
        kw.update(levels=levels_for(n), coarse_tol=1e-4)
    else:
        from sphcvt.density import as_density

        start = monte_carlo_points(n, as_density(rho), np.random.default_rng(0))
    name = method
    if method == "lloyd-fast":
        name, kw = "anderson", {"memory": 0}
    t0 = time.perf_counter()
    res = run(name, start, rho, stop=stop, rng=0, callback=callback, **kw)
    seconds = time.perf_counter() - t0
    out = {
        "method": method, "n": int(len(res.points)), "density": dname,
        "iterations": int(res.iterations), "evaluations": int(res.evaluations),
        "seconds": seconds, "energy": float(res.energy), "r_rms": float(res.r_rms),
        "r_max": float(res.r_max), "converged": bool(res.converged), "message": res.message,
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "residual_history": [float(x) for x in res.residual_history],
        "time_history": [float(x) for x in res.time_history],
    }
    info = res.info
    if "fine_equivalent_evaluations" in info:
        out["fine_equivalent_evaluations"] = float(info["fine_equivalent_evaluations"])
        out["levels"] = [{k: v for k, v in s.items()} for s in info["levels"]]
    for key in ("line_search", "evaluator", "preconditioner", "laplacian"):
        if key in info:
            out[key] = info[key]
    queue.put(out)


def run_one(method, n, dname, tol, max_evals, time_limit) -> dict:
    ctx = mp.get_context("spawn")  # a fresh interpreter: per-run peak memory
    q = ctx.Queue()
    p = ctx.Process(target=_run, args=(method, n, dname, tol, max_evals, time_limit, q))
    p.start()
    try:
        out = q.get(timeout=time_limit * 3 + 600)
    finally:
        p.join(timeout=60)
    return out


def lloyd_extrapolation(hist: list[float], tol: float) -> tuple[float, float]:
    """Rate per evaluation on the last half of a Lloyd run, evaluations to reach ``tol``."""
    r = np.asarray(hist, dtype=float)
    if len(r) < 20 or r[-1] <= tol:
        return float("nan"), float(len(r))
    k = np.arange(len(r))
    half = len(r) // 2
    slope = np.polyfit(k[half:], np.log(r[half:]), 1)[0]
    rate = math.exp(slope)
    if rate >= 1:
        return rate, float("inf")
    return rate, len(r) + math.log(tol / r[-1]) / slope


def eval_only(n: int) -> dict:
    """Time one energy+gradient evaluation at n (fast path: hull once, then repairs)."""
    from sphcvt.sphere.energy import evaluate
    from sphcvt.sphere.pointsets import fibonacci
    from sphcvt.sphere.repair import Evaluator, spatial_order

    p = fibonacci(n)
    p = p[spatial_order(p)]
    ev = Evaluator(None)
    t = time.perf_counter()
    first = ev(p)
    hull_s = time.perf_counter() - t
    rng = np.random.default_rng(0)
    h = math.sqrt(4 * math.pi / n)
    times = []
    flips = []
    for _ in range(5):
        q = p + 0.02 * h * rng.standard_normal(p.shape)
        q /= np.linalg.norm(q, axis=1)[:, None]
        t = time.perf_counter()
        e = ev(q, base=first)
        _ = e.r_rms, e.gradient
        times.append(time.perf_counter() - t)
        flips.append(e.flips)
    t = time.perf_counter()
    core = evaluate(q)
    core_s = time.perf_counter() - t
    return {"n": n, "hull_path_s": hull_s, "repair_path_s_min": min(times),
            "repair_path_s_median": float(np.median(times)), "flips": flips,
            "core_evaluate_s": core_s, "core_over_repair": core_s / float(np.median(times)),
            "energy_rel_diff_vs_core": abs(e.energy - core.energy) / core.energy,
            "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def plot(rows: list[dict], path: Path, tol: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = sorted({(r["n"] if r["method"] != "multilevel" else r["n"], r["density"])
                   for r in rows})
    fig, axes = plt.subplots(1, len(keys), figsize=(5 * len(keys), 4), squeeze=False)
    for ax, (n, d) in zip(axes[0], keys):
        for r in rows:
            if r["n"] == n and r["density"] == d and r["time_history"]:
                ax.semilogy(r["time_history"], r["residual_history"], label=r["method"])
        ax.axhline(tol, color="k", lw=0.5, ls=":")
        ax.set_title(f"N = {n}, {d}")
        ax.set_xlabel("seconds")
        ax.set_ylabel("r_rms")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10242, 40962, 163842, 655362])
    ap.add_argument("--densities", nargs="+", default=["const", "refined"],
                    choices=["const", "refined"])
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--max-evals", type=int, default=5000)
    ap.add_argument("--lloyd-evals", type=int, default=400,
                    help="evaluation cap of the Lloyd runs (their rate is extrapolated)")
    ap.add_argument("--time-limit", type=float, default=900.0, help="seconds per run")
    ap.add_argument("--out", default=str(OUT / "bench_ccvt"))
    ap.add_argument("--eval-only", type=int, nargs="*", default=None,
                    help="only time single evaluations at these sizes")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(ROOT))
    from sphcvt._io import atomic_write_bytes, atomic_write_json

    if args.eval_only is not None:
        rows = [eval_only(n) for n in (args.eval_only or [1000000])]
        for r in rows:
            print(json.dumps(r))
        atomic_write_json(str(out) + "_eval.json", rows)
        return 0
    rows = []
    for n in args.sizes:
        for d in args.densities:
            lloyd = None
            for m in args.methods:
                cap = args.lloyd_evals if m in ("lloyd", "lloyd-fast") else args.max_evals
                r = run_one(m, n, d, args.tol, cap, args.time_limit)
                if m == "lloyd":
                    rate, need = lloyd_extrapolation(r["residual_history"], args.tol)
                    r["lloyd_rate"] = rate
                    r["lloyd_evals_to_tol"] = need
                    lloyd = r
                if lloyd is not None and m != "lloyd":
                    r["ratio_vs_lloyd"] = lloyd["lloyd_evals_to_tol"] / r["evaluations"]
                    r["lloyd_seconds_per_eval"] = lloyd["seconds"] / lloyd["evaluations"]
                rows.append(r)
                print(f"{m:11s} n={r['n']:8d} {d:8s} it={r['iterations']:6d} "
                      f"ev={r['evaluations']:6d} t={r['seconds']:8.1f}s "
                      f"r_rms={r['r_rms']:.2e} r_max={r['r_max']:.2e} E={r['energy']:.10e} "
                      f"rss={r['peak_rss_MB']:.0f}MB"
                      + (f" x{r['ratio_vs_lloyd']:.1f} vs Lloyd" if "ratio_vs_lloyd" in r
                         else "")
                      + (f" Lloyd needs ~{r['lloyd_evals_to_tol']:.3g} evals"
                         if "lloyd_evals_to_tol" in r else ""), flush=True)
                atomic_write_json(str(out) + ".json", rows)
    cols = ["method", "n", "density", "iterations", "evaluations", "seconds", "energy",
            "r_rms", "r_max", "converged", "peak_rss_MB", "ratio_vs_lloyd",
            "lloyd_evals_to_tol", "lloyd_rate", "fine_equivalent_evaluations"]
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    atomic_write_bytes(str(out) + ".csv", buf.getvalue().encode())
    try:
        plot(rows, Path(str(out) + "_convergence.png"), args.tol)
    except ImportError:  # pragma: no cover - matplotlib is optional
        print("matplotlib missing: no plot", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
