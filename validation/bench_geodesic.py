"""Speed of the geodesic solver: one multi-source solve vs nodes and vs K, against the paper's
K separate solves, and Test 1's whole CVT run at dx = 0.004 (about 2e5 nodes).

    nice python3 validation/bench_geodesic.py [--quick]

Writes ``data_out/bench_geodesic.json`` and ``data_out/bench_geodesic.png``.  Times are medians
of ``--repeat`` runs after a warm-up (numba compiled and cached), on this machine's cores.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np

from sphcvt._io import atomic_write_json
from sphcvt.geodesic.algorithms import gcvt
from sphcvt.geodesic.cells import partition
from sphcvt.geodesic.domains import named_domain
from sphcvt.geodesic.eikonal import EikonalSolver
from sphcvt.geodesic.meshing import disk_mesh

OUT = Path("data_out")


def timed(f, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    rng = np.random.default_rng(0)
    res = {"nodes_scaling": [], "K_scaling": []}
    # warm-up (compilation is cached on disk, this only loads it)
    m = disk_mesh(0.1)
    s = EikonalSolver(m)
    partition(s, s.solve(rng.uniform(-0.5, 0.5, (3, 2))), np.ones(m.n_nodes), 3)

    dxs = [0.02, 0.01, 0.005] if args.quick else [0.02, 0.01, 0.005, 0.0028, 0.0019]
    for dx in dxs:
        t0 = time.perf_counter()
        m = disk_mesh(dx)
        t_mesh = time.perf_counter() - t0
        s = EikonalSolver(m)
        y = rng.uniform(-0.6, 0.6, (6, 2))
        t_solve, sol = timed(lambda: s.solve(y), args.repeat)
        t_part, _ = timed(lambda: partition(s, sol, np.ones(m.n_nodes), 6), args.repeat)
        row = {"dx": dx, "nodes": m.n_nodes, "mesh_s": t_mesh, "solve_K6_s": t_solve,
               "partition_s": t_part, "us_per_node": 1e6 * t_solve / m.n_nodes}
        res["nodes_scaling"].append(row)
        print(row, flush=True)

    dx = 0.01 if args.quick else 0.004
    m = disk_mesh(dx)
    s = EikonalSolver(m)
    for K in [1, 6, 30, 100, 1000]:
        y = rng.uniform(-0.65, 0.65, (K, 2))
        t_multi, _ = timed(lambda: s.solve(y), args.repeat)
        row = {"K": K, "nodes": m.n_nodes, "multi_source_s": t_multi}
        if K <= 30:   # the paper's way: K single-source solves, then the minimum
            def separate():
                u = np.stack([s.solve(y[k][None]).values for k in range(K)])
                return u.argmin(axis=0)
            t_sep, _ = timed(separate, 1)
            row["K_separate_solves_s"] = t_sep
            row["ratio_separate_over_multi"] = t_sep / t_multi
        res["K_scaling"].append(row)
        print(row, flush=True)

    # Test 1, whole run (mesh + CVT) at dx = 0.004, the three starts of Fig. 2
    inits = [
        [[0.4, 0.6], [0.6, 0.4], [0.6, -0.4], [-0.4, -0.6], [-0.6, -0.4], [-0.6, 0.4]],
        [[0.4, 0.6], [0.6, 0.4], [0.6, -0.4], [-0.6, -0.4], [-0.4, 0.6], [0.1, 0.1]],
        [[0.4, 0.6], [0.6, 0.4], [-0.4, -0.6], [-0.6, -0.4], [-0.4, 0.6], [0.1, 0.1]]]
    dx = 0.01 if args.quick else 0.004
    res["test1"] = []
    for i, init in enumerate(inits):
        t0 = time.perf_counter()
        d = named_domain("disk", dx)
        t_mesh = time.perf_counter() - t0
        r = gcvt(d, np.array(init))
        total = time.perf_counter() - t0
        row = {"start": i + 1, "dx": dx, "nodes": d.mesh.n_nodes, "iterations": r.iterations,
               "mesh_s": t_mesh, "cvt_s": r.seconds, "total_s": total,
               "s_per_iteration": r.seconds / max(r.iterations, 1)}
        res["test1"].append(row)
        print(row, flush=True)
    res["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    atomic_write_json(OUT / "bench_geodesic.json", res)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    n = [r["nodes"] for r in res["nodes_scaling"]]
    ax[0].loglog(n, [r["solve_K6_s"] for r in res["nodes_scaling"]], "o-", label="solve (K=6)")
    ax[0].loglog(n, [r["partition_s"] for r in res["nodes_scaling"]], "s-", label="partition")
    nn = np.array(n, float)
    ax[0].loglog(nn, res["nodes_scaling"][-1]["solve_K6_s"] * nn * np.log(nn)
                 / (nn[-1] * np.log(nn[-1])), "k--", label="n log n")
    ax[0].set_xlabel("nodes")
    ax[0].set_ylabel("seconds")
    ax[0].legend()
    K = [r["K"] for r in res["K_scaling"]]
    ax[1].semilogx(K, [r["multi_source_s"] for r in res["K_scaling"]], "o-",
                   label="one multi-source solve")
    ks = [r for r in res["K_scaling"] if "K_separate_solves_s" in r]
    ax[1].semilogx([r["K"] for r in ks], [r["K_separate_solves_s"] for r in ks], "s-",
                   label="K separate solves (paper)")
    ax[1].set_yscale("log")
    ax[1].set_xlabel("K")
    ax[1].set_ylabel("seconds")
    ax[1].set_title(f"{res['K_scaling'][0]['nodes']} nodes", fontsize=9)
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(OUT / "bench_geodesic.png", dpi=90)
    print(json.dumps({"peak_rss_mib": res["peak_rss_mib"]}))


if __name__ == "__main__":
    main()
