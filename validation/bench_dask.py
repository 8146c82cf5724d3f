"""Distributed evaluation on a Dask ``LocalCluster``: scaling, communication, memory (issue 16).

For every size n (quasi-uniform: the Fibonacci spiral, then moved a little before every
evaluation, as an optimizer moves it, so that each block repairs its triangulation):

* the serial evaluation (``Sphere().evaluator``) -- the baseline, in the same run;
* the distributed one (:class:`sphcvt.distributed.DistributedSphere`, ``--blocks`` blocks) on
  a fresh cluster of 1 and then 2 worker processes (the numbers are checked bitwise equal):
  wall time per evaluation, the client's share (assembly, halo bookkeeping) and the time
  waiting for the blocks, bytes sent and received per evaluation, the halo fraction;
* strong scaling (one n, 1 vs 2 workers) and weak scaling (n/W fixed) as ratios of times
  measured in this run;
* memory per worker: every case has a fresh cluster, so the workers' peak resident set
  (``ru_maxrss``) belongs to that case; it is set against the points each worker holds
  (owned + halo + ghosts of its blocks) and fitted as ``peak = a + b * points``;
* a short P-L-BFGS run (``--iters`` evaluations) on 2 workers vs serial, per iteration;
* a model from those fits for 1e7, 6.5e7 (3 km) and 6e8 cells on W workers (a projection).

Usage::

    nice python validation/bench_dask.py [--sizes 100000,200000,400000] [--blocks 4]

Writes ``data_out/bench_dask.json``.  The machine is shared: its load factor
(``speed_unit.py``-style: a fixed numpy workload timed here) is written with the numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import sphcvt  # noqa: E402
from sphcvt.distributed import DistributedSphere, connect  # noqa: E402
from sphcvt.distributed.block import process_memory  # noqa: E402
from sphcvt.optimize import StopRule, run  # noqa: E402


def load_factor() -> float:
    """Seconds of a fixed workload (sorting and a dense product) here: compare runs by it."""
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    for _ in range(3):
        np.sort(rng.random(2_000_000))
        a = rng.random((400, 400))
        a @ a
    return time.perf_counter() - t


def moves(n: int, k: int, seed: int = 0) -> list[np.ndarray]:
    """k generator sets: the Fibonacci spiral moved by ~1 % of a spacing, k times."""
    rng = np.random.default_rng(seed)
    z = sphcvt.fibonacci(n)
    h = math.sqrt(4 * math.pi / n)
    out = []
    for _ in range(k):
        z = sphcvt.Sphere().project(z + 0.01 * h * rng.standard_normal(z.shape))
        out.append(z)
    return out


def timed_evaluations(evaluator, sets) -> tuple[float, list]:
    """Median wall seconds per evaluation (after a first, untimed one) and the evaluations."""
    evs, times = [evaluator.evaluate(sets[0])], []
    for z in sets[1:]:
        t = time.perf_counter()
        ev = evaluator.evaluate(z, base=evs[-1])
        _ = ev.gradient
        times.append(time.perf_counter() - t)
        evs.append(ev)
    return float(np.median(times)), evs


def worker_points(surf) -> dict:
    """Per worker: the points its blocks hold (local sets), and its blocks' owned cells."""
    mem = surf.memory()
    out: dict = {}
    for where, blk in zip(mem["placement"], mem["blocks"]):
        d = out.setdefault(where, {"local": 0, "owned": 0, "blocks": 0})
        d["local"] += blk["local"]
        d["owned"] += blk["owned"]
        d["blocks"] += 1
    for where, d in out.items():
        d.update(mem["processes"][where])
    return out


def distributed_case(client, n, sets, blocks, serial_evs):
    surf = DistributedSphere(1.0, client=client, blocks=blocks, min_cells=0)
    ev = surf.evaluator(None)
    ev.evaluate(sets[0])  # the actors, the first halos
    s0 = dict(surf.info())
    t, evs = timed_evaluations(ev, sets)
    info = surf.info()
    k = info["evaluations"] - s0["evaluations"]
    per = {key: (info[key] - s0[key]) / k for key in ("bytes_sent", "bytes_received",
                                                      "seconds_client", "seconds_blocks")}
    rel = max(abs(a.energy - b.energy) / b.energy for a, b in zip(evs, serial_evs))
    grad = max(float(np.linalg.norm(a.gradient - b.gradient) / np.linalg.norm(b.gradient))
               for a, b in zip(evs, serial_evs))
    out = {"seconds": t, "per_evaluation": per, "halo_fraction": info["halo_fraction"],
           "halo_builds": info["halo_builds"], "halo_retries": info["halo_retries"],
           "energy_rel_diff_vs_serial": rel, "gradient_rel_diff_vs_serial": grad,
           "workers": worker_points(surf), "energies": [e.energy for e in evs]}
    surf.close()
    return out, evs


def fit_line(x, y):
    """Least-squares ``y = a + b x``."""
    A = np.vstack([np.ones(len(x)), np.asarray(x, float)]).T
    (a, b), *_ = np.linalg.lstsq(A, np.asarray(y, float), rcond=None)
    return float(a), float(b)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100000,200000,400000")
    ap.add_argument("--blocks", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=4, help="timed evaluations per case")
    ap.add_argument("--iters", type=int, default=12, help="P-L-BFGS evaluations")
    ap.add_argument("--out", default=str(ROOT / "data_out" / "bench_dask.json"))
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    B = args.blocks
    doc = {"sizes": sizes, "blocks": B, "cpu_count": os.cpu_count(),
           "loadavg_start": os.getloadavg(), "load_seconds_start": load_factor(), "cases": []}
    for n in sizes:
        sets = moves(n, args.repeat + 1, seed=n)
        t_serial, serial_evs = timed_evaluations(sphcvt.Sphere().evaluator(None), sets)
        case = {"n": n, "serial_seconds": t_serial,
                # the serial evaluation's own rounding estimate of its energy (relative)
                "serial_energy_noise_rel": max(e.energy_noise / e.energy for e in serial_evs)}
        for W in (1, 2):
            with connect(f"local:{W}") as client:  # a fresh cluster: peaks of this case only
                bare = client.run(process_memory)
                res, evs = distributed_case(client, n, sets, B, serial_evs)
            res["bare_worker_rss"] = bare
            case[f"w{W}"] = res
            print(f"n={n} W={W}: {res['seconds']:.3f} s/eval (serial {t_serial:.3f}), "
                  f"halo {res['halo_fraction']:.3f}, "
                  f"sent {res['per_evaluation']['bytes_sent'] / 1e6:.1f} MB, "
                  f"rel {res['energy_rel_diff_vs_serial']:.1e} (serial noise "
                  f"{case['serial_energy_noise_rel']:.1e})", flush=True)
        case["bitwise_1_vs_2_workers"] = case["w1"]["energies"] == case["w2"]["energies"]
        case["strong_speedup_1_to_2"] = case["w1"]["seconds"] / case["w2"]["seconds"]
        case["serial_over_2_workers"] = t_serial / case["w2"]["seconds"]
        case["client_rss"] = process_memory()
        doc["cases"].append(case)
    # weak scaling: n / W constant (the sizes' pairs n on 1 worker, 2n on 2)
    by_n = {c["n"]: c for c in doc["cases"]}
    doc["weak"] = [{"n1": n, "n2": 2 * n,
                    "efficiency": by_n[n]["w1"]["seconds"] / by_n[2 * n]["w2"]["seconds"]}
                   for n in sizes if 2 * n in by_n]
    # a short optimization: P-L-BFGS on 2 workers vs serial, middle size
    n = sizes[len(sizes) // 2]
    z0 = moves(n, 1, seed=1)[0]
    stop = StopRule(tol=1e-12, max_evals=args.iters)
    t = time.perf_counter()
    s = run("plbfgs", z0, None, stop=stop)
    t_s = time.perf_counter() - t
    with connect("local:2") as client:
        surf = DistributedSphere(1.0, client=client, blocks=B, min_cells=0)
        t = time.perf_counter()
        d = run("plbfgs", z0, None, stop=stop, surface=surf)
        t_d = time.perf_counter() - t
        doc["plbfgs"] = {"n": n, "evaluations": [s.evaluations, d.evaluations],
                         "seconds_serial": t_s, "seconds_dask_2w": t_d,
                         "energy_rel_diff": abs(d.energy - s.energy) / s.energy,
                         "dask_info": surf.info()}
        surf.close()
    doc["loadavg_end"] = os.getloadavg()
    doc["load_seconds_end"] = load_factor()
    # ---------------------------------------------------------------- models (projections)
    xs, ys = [], []
    for c in doc["cases"]:
        for W in (1, 2):
            for where, w in c[f"w{W}"]["workers"].items():
                xs.append(w["local"])
                ys.append(w["peak_rss"])
    a, b = fit_line(xs, ys)
    # halo per block ~ k sqrt(m) (its perimeter), plus the ghosts
    ks = []
    for c in doc["cases"]:
        m = c["n"] / B
        extra = c["w2"]["halo_fraction"] * c["n"] / B - 96
        ks.append(extra / math.sqrt(m))
    k = float(np.median(ks))
    # time: client share per cell, block share per local point and worker
    cc, cb = [], []
    for c in doc["cases"]:
        for W in (1, 2):
            p = c[f"w{W}"]["per_evaluation"]
            cc.append(p["seconds_client"] / c["n"])
            local = c["n"] * (1 + c[f"w{W}"]["halo_fraction"])
            cb.append(p["seconds_blocks"] * W / local)
    c_client, c_block = float(np.median(cc)), float(np.median(cb))
    bytes_cell = float(np.median([c["w2"]["per_evaluation"]["bytes_sent"]
                                  + c["w2"]["per_evaluation"]["bytes_received"]
                                  for c in doc["cases"]]) / np.median(sizes))
    model = {"worker_rss_bytes": {"a": a, "b_per_local_point": b},
             "halo_k": k, "client_seconds_per_cell": c_client,
             "block_seconds_per_local_point": c_block, "bytes_per_cell_per_evaluation": bytes_cell,
             "projection": []}
    for n in (10_000_000, 65_000_000, 600_000_000):
        for W in (8, 32, 128):
            Bp = max(W, math.ceil(n / 1_000_000))
            m = n / Bp
            local = m + k * math.sqrt(m) + 96
            per_worker = local * math.ceil(Bp / W)
            model["projection"].append({
                "n": n, "workers": W, "blocks": Bp, "halo_fraction": (local - m) / m,
                "worker_peak_gib": (a + b * per_worker) / 2**30,
                "seconds_per_evaluation": c_client * n + c_block * per_worker,
                "gb_moved_per_evaluation": bytes_cell * n / 1e9})
    doc["model"] = model
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1, default=float))
    os.replace(tmp, out)
    summary = {k2: v for k2, v in model.items() if k2 != "projection"}
    print(json.dumps({"strong": {c["n"]: c["strong_speedup_1_to_2"] for c in doc["cases"]},
                      "weak": doc["weak"], "plbfgs": {k2: v for k2, v in doc["plbfgs"].items()
                                                       if k2 != "dask_info"},
                      "model": summary}, indent=1, default=float))
    for p in model["projection"]:
        print(f"n={p['n']:.1e} W={p['workers']:4d} B={p['blocks']:4d}: halo "
              f"{p['halo_fraction']:.4f}, worker peak {p['worker_peak_gib']:.2f} GiB, "
              f"{p['seconds_per_evaluation']:.1f} s/eval, {p['gb_moved_per_evaluation']:.2f} GB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
