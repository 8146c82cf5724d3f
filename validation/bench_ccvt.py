"""Benchmark of the CCVT optimizers: Lloyd vs L-BFGS vs P-L-BFGS vs PNLCG vs multilevel.

For every generator count (icosahedral counts by default: 10,242, 40,962, 163,842, 655,362 --
the usual MPAS sizes) and density (``const``: ρ = 1; ``refined``: a regionally refined mesh,
30 km inside a spherical cap of radius 25° around (lon, lat) = (-100°, 40°), 120 km elsewhere,
tanh transition of half-width 6°, ρ = (h_min / h)^4) each method starts from the same Monte
Carlo set (drawn by the density, seed 0; multilevel draws its own coarse set) and runs, in a
fresh subprocess (so that peak memory is per run), until ``r_rms <= tol``, the evaluation
budget, or the wall-clock limit.  Recorded: iterations, evaluations (Voronoi diagrams),
seconds, final energy, r_rms, r_max, peak RSS, and the residual history.

Lloyd (``sphcvt.optimize.lloyd``, the baseline) rarely reaches 1e-6 at these sizes.
``lloyd-fast`` is the same iteration (``anderson`` with memory 0: identical iterates, checked
in the tests) on the fast evaluator; it runs long (``--lloyd-fast-evals``), its asymptotic rate
is measured on the last third of its run (geometric fit of r_rms per evaluation) and the
evaluations Lloyd would need are extrapolated (column ``lloyd_evals_to_tol``;
``ratio_vs_lloyd`` = that number / the method's evaluations).  ``lloyd`` itself (core
evaluator) runs ``--lloyd-evals`` evaluations for its cost per evaluation.  Since Lloyd's
rate keeps slowing down, the run extrapolation is optimistic for Lloyd; the asymptotic rate
``1 - λ_min((2D)^{-1} H)`` is also computed (LOBPCG with Hessian-vector products at the
P-L-BFGS result; columns ``*_hessian``): Lloyd from where its run stopped down to ``tol`` at
that rate.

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


def refined_width_km(d_deg):
    """Cell width (km) at angular distance ``d_deg`` (degrees) from the refinement centre."""
    return 30.0 + 90.0 * 0.5 * (1.0 + np.tanh((d_deg - 25.0) / 6.0))


def refined_density():
    """30 km in a cap of 25° around (-100°, 40°), 120 km elsewhere, tanh transition (6°).

    ρ = (h_min / h)^4 with h_min = 30 km, as :class:`sphcvt.density.CellWidthDensity` defines
    it, but evaluated directly in Cartesian coordinates (the lon/lat round trip of
    ``CellWidthDensity`` costs 5x more, and the quadrature calls the density at 54 points per
    cell per evaluation); ``tests``-style agreement with ``CellWidthDensity`` is checked once
    below at import (to 1e-12).
    """
    from sphcvt.density import FunctionDensity, lonlat_to_xyz

    c = lonlat_to_xyz(-100.0, 40.0)

    def rho(x):
        u = x / np.sqrt(np.einsum("ij,ij->i", x, x))[:, None]
        d = np.degrees(np.arccos(np.clip(u @ c, -1.0, 1.0)))
        return (30.0 / refined_width_km(d)) ** 4

    return FunctionDensity(rho, name="refined-30-120km", maximum=1.0)


def _check_refined_density() -> float:
    from sphcvt.density import CellWidthDensity, lonlat_to_xyz

    c = lonlat_to_xyz(-100.0, 40.0)

    def width(lon, lat):
        x = lonlat_to_xyz(lon, lat)
        return refined_width_km(np.degrees(np.arccos(np.clip(x @ c, -1.0, 1.0))))

    ref = CellWidthDensity(width, h_min=30.0)
    x = np.random.default_rng(1).standard_normal((2000, 3))
    return float(np.abs(ref(x) - refined_density()(x)).max())


def density_of(name: str):
    return None if name == "const" else refined_density()


def levels_for(n: int, dname: str = "const") -> int:
    """Multilevel depth: the library's default (:func:`sphcvt.optimize.multilevel.auto_levels`:
    a coarsest level of at least 12 generators for ρ = 1, 2000 for the refined density)."""
    from sphcvt.optimize.multilevel import auto_levels

    return auto_levels(n, constant=dname == "const")


def lloyd_asymptotic_rate(points, density=None, *, k: int = 4, maxiter: int = 40,
                          seed: int = 0) -> tuple[float, int]:
    """Lloyd's asymptotic linear rate at a CVT: ``1 - λ_min((2D)^{-1} H)``.

    Near a fixed point Lloyd's map is ``z -> z - (2D)^{-1} g(z)`` (D = diag(m_i)), so its
    rate is set by the smallest eigenvalue of ``(2D)^{-1} H`` on the tangent space without
    the three rotations (H: the Hessian).  LOBPCG with the graph-Laplacian preconditioner,
    Hessian-vector products by central differences of the tangent gradient.

    Returns
    -------
    (lambda_min, gradient evaluations used)
    """
    from scipy.sparse.linalg import LinearOperator, lobpcg

    from sphcvt.optimize.linesearch import transport
    from sphcvt.optimize.preconditioners import LaplacianPreconditioner
    from sphcvt.sphere.repair import Evaluator, spatial_order

    z = np.ascontiguousarray(points)
    z = z[spatial_order(z)]
    radius = float(np.linalg.norm(z[0]))
    ev = Evaluator(density, radius=radius)
    e0 = ev(z)
    n = len(z)
    m = e0.moments.mass
    pre = LaplacianPreconditioner.from_evaluation(e0, solver="amg", cycles=2)
    h = 1e-6 * radius * math.sqrt(4 * math.pi / n)
    calls = [0]

    def hv(V):
        out = np.empty_like(V)
        for c in range(V.shape[1]):
            v = transport(z, V[:, c].reshape(n, 3))
            nv = np.linalg.norm(v)
            if nv == 0:
                out[:, c] = 0
                continue
            v /= nv
            zp = z + h * v
            zp *= (radius / np.linalg.norm(zp, axis=1))[:, None]
            zm = z - h * v
            zm *= (radius / np.linalg.norm(zm, axis=1))[:, None]
            gp, gm = ev(zp, base=e0).gradient, ev(zm, base=e0).gradient
            calls[0] += 2
            out[:, c] = transport(z, (gp - gm) / (2 * h)).ravel() * nv
        return out

    def bm(V):
        V = V if V.ndim > 1 else V[:, None]
        return np.stack([transport(z, 2 * m[:, None] * V[:, c].reshape(n, 3)).ravel()
                         for c in range(V.shape[1])], 1)

    def tm(V):
        V = V if V.ndim > 1 else V[:, None]
        return np.stack([pre.apply(z, V[:, c].reshape(n, 3)).ravel()
                         for c in range(V.shape[1])], 1)

    shape = (3 * n, 3 * n)
    def col(f):
        return lambda v: f(np.reshape(v, (-1, 1)))[:, 0]

    H = LinearOperator(shape, matvec=col(hv), matmat=hv, dtype=float)
    B = LinearOperator(shape, matvec=col(bm), matmat=bm, dtype=float)
    T = LinearOperator(shape, matvec=col(tm), matmat=tm, dtype=float)
    rot = []
    for a in range(3):
        om = np.zeros(3)
        om[a] = 1.0
        rot.append(np.cross(om, z).ravel())
    rng = np.random.default_rng(seed)
    X = np.stack([transport(z, rng.standard_normal((n, 3))).ravel() for _ in range(k)], 1)
    w, _ = lobpcg(H, X, B=B, M=T, Y=np.stack(rot, 1), tol=1e-4, maxiter=maxiter,
                  largest=False)
    return float(np.min(w)), calls[0]


def _run(method: str, n: int, dname: str, tol: float, max_evals: int, time_limit: float,
         queue, hessian: bool = False) -> None:
    try:
        _run_inner(method, n, dname, tol, max_evals, time_limit, queue, hessian)
    except BaseException as exc:  # report instead of leaving the parent waiting
        import traceback

        queue.put({"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()})
        raise


def _run_inner(method, n, dname, tol, max_evals, time_limit, queue, hessian) -> None:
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
        kw.update(levels=levels_for(n, dname), coarse_tol=1e-4)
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
        out["time_history_from"] = info.get("time_history_from", "fine level start")
    for key in ("line_search", "evaluator", "preconditioner", "laplacian"):
        if key in info:
            out[key] = info[key]
    if hessian and res.r_rms <= 10 * tol:
        t = time.perf_counter()
        lam, calls = lloyd_asymptotic_rate(res.points, rho)
        out.update(lloyd_lambda_min=lam, lloyd_lambda_gradient_calls=calls,
                   lloyd_lambda_seconds=time.perf_counter() - t)
    queue.put(out)


def run_one(method, n, dname, tol, max_evals, time_limit, hessian=False) -> dict:
    ctx = mp.get_context("spawn")  # a fresh interpreter: per-run peak memory
    q = ctx.Queue()
    p = ctx.Process(target=_run, args=(method, n, dname, tol, max_evals, time_limit, q,
                                       hessian))
    p.start()
    try:
        out = q.get(timeout=time_limit * 3 + 600)
    finally:
        p.join(timeout=60)
    if "error" in out:
        raise RuntimeError(f"{method} n={n} {dname} failed: {out['error']}\n{out['traceback']}")
    return out


def lloyd_extrapolation(hist: list[float], tol: float) -> tuple[float, float]:
    """Rate per evaluation on the last third of a Lloyd run, evaluations to reach ``tol``."""
    r = np.asarray(hist, dtype=float)
    if len(r) < 20 or r[-1] <= tol:
        return float("nan"), float(len(r))
    k = np.arange(len(r))
    start = (2 * len(r)) // 3  # the last third: past the fast initial phase
    slope = np.polyfit(k[start:], np.log(r[start:]), 1)[0]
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
    for _ in range(8):  # the first few also pay the heap's growth (page faults)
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
    """r_rms against seconds (log-log), one panel per size (columns) and density (rows)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = sorted({r["n"] for r in rows})
    dens = [d for d in ("const", "refined") if any(r["density"] == d for r in rows)]
    colours = {m: f"C{k}" for k, m in enumerate(METHODS)}
    fig, axes = plt.subplots(len(dens), len(sizes), figsize=(4.2 * len(sizes), 3.6 * len(dens)),
                             squeeze=False)
    for a, d in enumerate(dens):
        for b, n in enumerate(sizes):
            ax = axes[a, b]
            for r in rows:
                if r["n"] == n and r["density"] == d and r["time_history"]:
                    t = np.maximum(np.asarray(r["time_history"], dtype=float), 1e-2)
                    ax.loglog(t, r["residual_history"], color=colours[r["method"]], lw=1,
                              label=r["method"])
            ax.axhline(tol, color="k", lw=0.5, ls=":")
            ax.set_title(f"N = {n:,}, {'ρ = 1' if d == 'const' else '30/120 km'}", fontsize=9)
            ax.set_xlabel("seconds")
            ax.set_ylabel("r_rms")
            if ax.has_data():
                ax.legend(fontsize=6)
            else:  # a size run for one density only
                ax.set_visible(False)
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
    ap.add_argument("--lloyd-evals", type=int, default=100,
                    help="evaluation cap of the (slow, core-evaluator) Lloyd runs: their cost "
                    "per evaluation")
    ap.add_argument("--lloyd-fast-evals", type=int, default=3000,
                    help="evaluation cap of the lloyd-fast runs (same iterates as Lloyd, fast "
                    "evaluator), whose rate is extrapolated to the tolerance")
    ap.add_argument("--time-limit", type=float, default=900.0, help="seconds per run")
    ap.add_argument("--lloyd-time-limit", type=float, default=None,
                    help="seconds per Lloyd / Lloyd-fast / Anderson run (default --time-limit)")
    ap.add_argument("--no-hessian", action="store_true",
                    help="skip Lloyd's asymptotic rate from the Hessian (LOBPCG at the "
                    "plbfgs result)")
    ap.add_argument("--out", default=str(OUT / "bench_ccvt"))
    ap.add_argument("--eval-only", type=int, nargs="*", default=None,
                    help="only time single evaluations at these sizes")
    ap.add_argument("--from-json", metavar="FILE", nargs="+",
                    help="only rebuild the CSV, ratios and plot from previous JSON files "
                    "(merged in order: a later row replaces an earlier one of the same "
                    "method, size and density)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(ROOT))
    from sphcvt._io import atomic_write_json

    if args.from_json:
        merged: dict = {}
        for name in args.from_json:
            with open(name) as fh:
                for r in json.load(fh):
                    merged[(r["method"], r["n"], r["density"])] = r
        rows = sorted(merged.values(), key=lambda r: (r["n"], r["density"] != "const",
                                                      METHODS.index(r["method"])))
        write_outputs(rows, out, args.tol)
        return 0

    if args.eval_only is not None:
        rows = [eval_only(n) for n in (args.eval_only or [1000000])]
        for r in rows:
            print(json.dumps(r))
        atomic_write_json(str(out) + "_eval.json", rows)
        return 0
    if "refined" in args.densities:
        err = _check_refined_density()
        assert err < 1e-12, err
    # Lloyd's asymptotic rate is measured at the P-L-BFGS result (or at the multilevel one
    # when plbfgs is not run)
    hess_method = "plbfgs" if "plbfgs" in args.methods else "multilevel"
    rows = []
    for n in args.sizes:
        for d in args.densities:
            lloyd = None
            # the Lloyd reference first: its extrapolated evaluation count is the baseline
            order = sorted(args.methods, key=lambda m: (m != "lloyd-fast", m != "lloyd"))
            for m in order:
                cap = {"lloyd": args.lloyd_evals,
                       "lloyd-fast": args.lloyd_fast_evals}.get(m, args.max_evals)
                limit = args.time_limit
                if m in ("lloyd", "lloyd-fast", "anderson") and args.lloyd_time_limit:
                    limit = args.lloyd_time_limit
                r = run_one(m, n, d, args.tol, cap, limit,
                            hessian=(m == hess_method and not args.no_hessian))
                r["seconds_per_evaluation"] = r["seconds"] / max(1, r["evaluations"])
                if m == "lloyd-fast" or (m == "lloyd" and lloyd is None):
                    rate, need = lloyd_extrapolation(r["residual_history"], args.tol)
                    r["lloyd_rate"] = rate
                    r["lloyd_evals_to_tol"] = need
                    lloyd = r
                if lloyd is not None and r is not lloyd:
                    r["ratio_vs_lloyd"] = lloyd["lloyd_evals_to_tol"] / r["evaluations"]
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
    write_outputs(rows, out, args.tol)
    return 0


def hessian_ratios(rows: list[dict], tol: float) -> None:
    """Lloyd's evaluations to ``tol`` at its asymptotic rate (λ_min from the plbfgs row of the
    same size and density, else the multilevel row), from where the lloyd-fast run stopped;
    ratios for every row."""
    refs = sorted((r for r in rows if "lloyd_lambda_min" in r),
                  key=lambda r: r["method"] == "plbfgs")  # plbfgs last: it wins
    for ref in refs:
        key = (ref["n"], ref["density"])
        lloyd = next((r for r in rows if (r["n"], r["density"]) == key
                      and r["method"] == "lloyd-fast"), None)
        if lloyd is None:
            continue
        lam = ref["lloyd_lambda_min"]
        r0 = lloyd["residual_history"][-1]
        extra = max(0.0, math.log(r0 / tol)) / -math.log1p(-lam)
        lloyd["lloyd_rate_hessian"] = 1 - lam
        lloyd["lloyd_evals_to_tol_hessian"] = lloyd["evaluations"] + extra
        for other in rows:
            if (other["n"], other["density"]) == key and other is not lloyd:
                other.pop("ratio_vs_lloyd_hessian", None)
                if other["converged"]:
                    other["ratio_vs_lloyd_hessian"] = (lloyd["lloyd_evals_to_tol_hessian"]
                                                       / other["evaluations"])


def run_ratios(rows: list[dict]) -> None:
    """``ratio_vs_lloyd`` of every converged row: the lloyd-fast run's extrapolated
    evaluations to the tolerance over the row's evaluations (same size and density); rows that
    did not reach the tolerance get none."""
    for lloyd in rows:
        if lloyd["method"] != "lloyd-fast" or "lloyd_evals_to_tol" not in lloyd:
            continue
        key = (lloyd["n"], lloyd["density"])
        for r in rows:
            if (r["n"], r["density"]) == key and r is not lloyd:
                r.pop("ratio_vs_lloyd", None)
                if r["converged"]:
                    r["ratio_vs_lloyd"] = lloyd["lloyd_evals_to_tol"] / max(1, r["evaluations"])
                if r["method"] == "lloyd":  # its own short-run extrapolation is superseded
                    r.pop("lloyd_rate", None)
                    r.pop("lloyd_evals_to_tol", None)


def write_outputs(rows: list[dict], out: Path, tol: float) -> None:
    """CSV, JSON and the convergence plot."""
    from sphcvt._io import atomic_write_bytes, atomic_write_json

    run_ratios(rows)
    hessian_ratios(rows, tol)
    atomic_write_json(str(out) + ".json", rows)
    cols = ["method", "n", "density", "iterations", "evaluations", "seconds",
            "seconds_per_evaluation", "energy", "r_rms", "r_max", "converged", "peak_rss_MB",
            "ratio_vs_lloyd", "ratio_vs_lloyd_hessian", "lloyd_evals_to_tol",
            "lloyd_evals_to_tol_hessian", "lloyd_rate", "lloyd_rate_hessian",
            "lloyd_lambda_min", "fine_equivalent_evaluations"]
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    atomic_write_bytes(str(out) + ".csv", buf.getvalue().encode())
    try:
        plot(rows, Path(str(out) + "_convergence.png"), tol)
    except ImportError:  # pragma: no cover - matplotlib is optional
        print("matplotlib missing: no plot", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
