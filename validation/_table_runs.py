"""Shared machinery of validation/liu_tables.py and validation/hateley_tables.py.

One *case* is one optimizer run (a table row, one random start): a JSON-able dict naming the
surface, the density, the start, the method with its options and the stopping rule.  Each
finished case is written to ``data_out/table_runs/<table>/<key>.json`` (atomically), so an
interrupted reproduction resumes where it stopped (``--fresh`` recomputes).  Cases run in
``--jobs`` worker processes.
"""

from __future__ import annotations

import functools
import hashlib
import json
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data_out"
sys.path.insert(0, str(ROOT))


# --------------------------------------------------------------------------- the problems
def rho_liu_hexagon(x):
    """Liu et al. Example 4 / Hateley et al. Examples 4 and 6:
    ``exp(-20 (x^2 + y^2)) + 0.05 sin^2(π x) sin^2(π y)``."""
    return (np.exp(-20.0 * (x[:, 0] ** 2 + x[:, 1] ** 2))
            + 0.05 * np.sin(np.pi * x[:, 0]) ** 2 * np.sin(np.pi * x[:, 1]) ** 2)


def rho_ring(x):
    """Hateley et al. Example 5: ``exp(-10 |x^2 + y^2 - 1|)`` on (-1, 1)^2."""
    return np.exp(-10.0 * np.abs(x[:, 0] ** 2 + x[:, 1] ** 2 - 1.0))


def rho_gauss_1d(x):
    """Hateley et al. Example 1: ``exp(-10 x^2)`` on (-1, 1)."""
    return np.exp(-10.0 * x[:, 0] ** 2)


def rho_weibull_1d(x):
    """Hateley et al. Example 2: ``6 x^2 exp(-2 x^3)`` on (0, 2)."""
    return 6.0 * x[:, 0] ** 2 * np.exp(-2.0 * x[:, 0] ** 3)


DENSITIES = {"const": None, "liu_hexagon": rho_liu_hexagon, "ring": rho_ring,
             "gauss_1d": rho_gauss_1d, "weibull_1d": rho_weibull_1d}


def surface(name: str):
    """The tables' domains by name."""
    import sphcvt

    if name == "octagon":
        return sphcvt.Polygon.regular(8, 2.0)   # bounding box [-2, 2]^2
    if name == "hexagon":
        return sphcvt.Polygon.regular(6, 2.0)   # bounding box [-2, 2] x [-1.732, 1.732]
    if name == "square":
        return sphcvt.Polygon([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    if name == "interval(-1,1)":
        return sphcvt.Interval(-1.0, 1.0)
    if name == "interval(0,2)":
        return sphcvt.Interval(0.0, 2.0)
    raise ValueError(name)


# --------------------------------------------------------------------------- one case
def case_key(case: dict) -> str:
    text = json.dumps({k: v for k, v in case.items() if k != "label"}, sort_keys=True)
    return f"{case['label']}_{case.get('seed', 0)}_" + hashlib.sha1(text.encode()).hexdigest()[:10]


def _history(res, keep: int = 400) -> dict:
    k = len(res.energy_history)
    idx = np.unique(np.linspace(0, k - 1, min(k, keep)).astype(int)) if k else np.zeros(0, int)
    return {"iteration": res.iteration_history[idx].tolist(),
            "energy": res.energy_history[idx].tolist(),
            "residual": res.residual_history[idx].tolist()}


def start_points(case: dict, surf, rho):
    """The case's starting generators."""
    from sphcvt.optimize import StopRule, run

    start = case["start"]
    if start["kind"] == "random":                 # Monte Carlo by the density
        return surf.sample(int(start["n"]), rho, np.random.default_rng(case["seed"]))
    if start["kind"] == "split":                  # by the density, a fixed count inside a box
        g = np.random.default_rng(case["seed"])
        box = float(start["box"])

        def inside(x):
            return (np.abs(x[:, 0]) < box) & (np.abs(x[:, 1]) < box)

        n_in = int(start["inner"])
        return np.vstack([surf.sample(n_in, lambda x: rho(x) * inside(x), g),
                          surf.sample(int(start["n"]) - n_in, lambda x: rho(x) * ~inside(x),
                                      g)])
    if start["kind"] == "two_grid_1d":            # Hateley et al. §4.1
        coarse = run("lloyd", surf.grid(int(start["coarse"])), rho, surface=surf,
                     degree=case.get("degree"),
                     stop=StopRule(tol=start["coarse_tol"], criterion="grad_scaled",
                                   max_evals=100000))
        z = coarse.points
        while len(z) < int(start["n"]):
            z = surf.refine(z)
        return z
    raise ValueError(start)


@functools.lru_cache(maxsize=1)
def _code_version() -> str:
    """The git commit of this checkout (``+dirty`` when the package has uncommitted
    changes), or "unknown".  The cache keys ignore it (a record
    stays valid across commits that do not touch its method); :func:`run_cases` says how many
    loaded records other commits made, and ``--fresh`` recomputes them."""
    import subprocess

    try:
        out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--",
                                "sphcvt"], capture_output=True, text=True, timeout=10)
        head = out.stdout.strip() or "unknown"
        return head + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run_case(case: dict) -> dict:
    """Run one case (see the module notes) and return its record."""
    from sphcvt.optimize import StopRule, run
    from sphcvt.optimize.result import grad_norm, grad_sqrt_scaled

    surf = surface(case["surface"])
    rho = DENSITIES[case["density"]]
    t0 = time.perf_counter()
    z0 = start_points(case, surf, rho)
    setup = time.perf_counter() - t0
    s = case["stop"]
    stop = StopRule(tol=s["tol"], criterion=s["criterion"], max_evals=s.get("max_evals", 5000),
                    max_iter=s.get("max_iter"))
    res = run(case["method"], z0, rho, surface=surf, stop=stop, degree=case.get("degree"),
              rng=case.get("seed", 0), **case.get("options", {}))
    ev = surf.evaluator(rho, degree=res.info.get("degree") or case.get("degree")).evaluate(
        res.points)
    rec = {"case": case, "n": int(len(res.points)), "iterations": int(res.iterations),
           "evaluations": int(res.evaluations), "energy": float(res.energy),
           "grad_norm": grad_norm(ev), "grad_scaled": float(ev.grad_scaled),
           "grad_sqrt_scaled": grad_sqrt_scaled(ev),
           "r_rms": float(res.r_rms), "converged": bool(res.converged),
           "message": res.message, "seconds": float(res.seconds), "setup_seconds": setup,
           "degree": res.info.get("degree"), "start_energy": float(res.energy_history[0]),
           "history": _history(res)}
    rec["code"] = _code_version()
    if "count_box" in case:    # sites inside |x|, |y| < box at the start and at the end
        box = float(case["count_box"])
        rec["inner_start"], rec["inner_end"] = (
            int(np.sum((np.abs(z[:, 0]) < box) & (np.abs(z[:, 1]) < box)))
            for z in (z0, res.points))
    if "levels" in res.info:
        rec["levels"] = [{k: v for k, v in lev.items()} for lev in res.info["levels"]]
    pre = res.info.get("preconditioner")
    if isinstance(pre, dict):
        rec["preconditioner"] = {k: v for k, v in pre.items()
                                 if isinstance(v, (int, float, str, type(None)))}
    return rec


def _worker(args):
    case, path = args
    from sphcvt._io import atomic_write_json

    rec = run_case(case)
    atomic_write_json(path, rec)
    return rec


def run_cases(table: str, cases: list[dict], *, jobs: int = 1, fresh: bool = False,
              log=print) -> list[dict]:
    """Run (or load the finished) ``cases`` of ``table``; records in the order of ``cases``."""
    folder = OUT / "table_runs" / table
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"{case_key(c)}.json" for c in cases]
    todo = [(c, p) for c, p in zip(cases, paths) if fresh or not p.exists()]
    log(f"{table}: {len(cases) - len(todo)} of {len(cases)} runs done before, "
        f"{len(todo)} to run with {jobs} job(s)")
    t0 = time.perf_counter()
    if todo:
        if jobs > 1:
            with mp.get_context("spawn").Pool(jobs) as pool:
                for k, rec in enumerate(pool.imap_unordered(_worker, todo), 1):
                    _log_run(log, table, k, len(todo), rec, t0)
        else:
            for k, item in enumerate(todo, 1):
                _log_run(log, table, k, len(todo), _worker(item), t0)
    records = [json.loads(p.read_text()) for p in paths]
    here = _code_version()
    other = sorted({str(r.get("code", "unknown")) for r in records} - {here})
    if other:
        stale = sum(str(r.get("code", "unknown")) != here for r in records)
        log(f"{table}: {stale} of {len(records)} records were made by other code "
            f"({', '.join(other)}; this checkout {here}): --fresh recomputes them")
    return records


def _log_run(log, table, k, total, rec, t0):
    c = rec["case"]
    log(f"  [{table} {k}/{total}, {time.perf_counter() - t0:.0f} s] {c['label']} seed "
        f"{c.get('seed', 0)}: {rec['iterations']} it, {rec['evaluations']} evals, "
        f"E = {rec['energy']:.8g}, {c['stop']['criterion']} = "
        f"{rec.get(c['stop']['criterion'], float('nan')):.3g}, "
        f"{rec['seconds']:.0f} s")


# --------------------------------------------------------------------------- summaries
def mean_of(records: list[dict], key: str) -> float:
    return float(np.mean([r[key] for r in records])) if records else float("nan")


def summary_row(label: str, records: list[dict], published: dict | None) -> dict:
    """Mean iterations, evaluations, energy, gradients of ``records`` beside ``published``."""
    row = {"method": label, "runs": len(records),
           "iterations": mean_of(records, "iterations"),
           "evaluations": mean_of(records, "evaluations"),
           "energy": mean_of(records, "energy"),
           "energy_min": float(min(r["energy"] for r in records)) if records else None,
           "energy_max": float(max(r["energy"] for r in records)) if records else None,
           "evaluations_min": int(min(r["evaluations"] for r in records)) if records else None,
           "evaluations_median": (float(np.median([r["evaluations"] for r in records]))
                                  if records else None),
           "evaluations_max": int(max(r["evaluations"] for r in records)) if records else None,
           "grad_norm": mean_of(records, "grad_norm"),
           "grad_scaled": mean_of(records, "grad_scaled"),
           "grad_sqrt_scaled": (mean_of(records, "grad_sqrt_scaled")
                                if all("grad_sqrt_scaled" in r for r in records) else None),
           "converged": int(sum(r["converged"] for r in records)),
           "seconds": mean_of(records, "seconds"),
           # the commits whose code made these records (cached records may be older)
           "code": ",".join(sorted({str(r.get("code", "unknown")) for r in records}))}
    pub = published or {}
    for k in ("iters", "calls", "F", "E", "grad", "grad_scaled", "nfeval"):
        if k in pub:
            row[f"published_{k}"] = pub[k]
    e_pub = pub.get("F", pub.get("E"))
    if e_pub:
        row["energy_rel_diff"] = row["energy"] / e_pub - 1.0
    calls = pub.get("calls", pub.get("nfeval"))
    if calls:
        row["evaluations_ratio"] = row["evaluations"] / calls
        # where one published run (from a start we do not have) falls among our starts
        row["published_calls_percentile"] = (
            100.0 * float(np.mean([r["evaluations"] <= calls for r in records]))
            if records else None)
    if pub.get("iters"):
        row["iterations_ratio"] = row["iterations"] / pub["iters"]
    return row


def write_outputs(name: str, tables: dict, meta: dict) -> tuple[list[Path], dict]:
    """``data_out/<name>.json`` (everything; tables of earlier invocations that this one did
    not recompute are kept) and ``data_out/<name>.csv`` (one row per table row),
    atomically."""
    import csv
    import io

    from sphcvt._io import atomic_write_bytes, atomic_write_json

    OUT.mkdir(exist_ok=True)
    previous = OUT / f"{name}.json"
    if previous.exists():  # keep the tables this invocation did not recompute
        try:
            old = json.loads(previous.read_text())
            tables = {**old.get("tables", {}), **tables}
        except (ValueError, OSError):
            pass
    atomic_write_json(OUT / f"{name}.json", {"meta": meta, "tables": tables})
    rows = [{"table": t, **{k: v for k, v in r.items() if not isinstance(v, (list, dict))}}
            for t, tab in tables.items() for r in tab["rows"]]
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(OUT / f"{name}.csv", buf.getvalue().encode())
    return [OUT / f"{name}.json", OUT / f"{name}.csv"], tables


def default_jobs() -> int:
    return max(1, min(2, (os.cpu_count() or 1)))
