"""Speed and memory of the restricted Voronoi diagram (issue 12's targets).

* RVD + moments of 10^4 sites on a 10^5-triangle mesh: <= 0.5 s per evaluation;
* 10^5 sites on a 10^6-triangle mesh: <= 5 s;
* memory linear in triangles + sites (peak RSS of each configuration in its own process);
* L-BFGS on the torus with 10^4 sites to gradient 1e-6: <= 60 s.

The targets are for the reference machine: pass this machine's factor
(``python3 ../shared/tools/speed_unit.py`` from the repository root prints it) as ``--factor``; targets are
multiplied by it.  Baseline in the same run: the sphere core's evaluation (convex hull, closed
forms) of the same number of generators.

The meshes are triangulated tori (``Torus.mesh_arrays`` at the resolution that gives the
triangle count) read as :class:`sphcvt.TriangleMesh` -- flat triangles, closed-form moments --
with generators drawn uniformly on them.  "Gradient 1e-6" is measured both as Liu et al.'s
``||∇F||`` (Euclidean norm of the whole tangent gradient; their Tables I-III) and as the
stricter ``grad_scaled = ||D^{-1} ∇F||`` of sphcvt's stopping rule.

Run: ``PYTHONPATH=. nice python3 validation/bench_rvd.py --factor 3.25 [--quick]``.
Writes ``data_out/bench_rvd.json`` and ``bench_rvd.csv``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent.parent / "data_out"


def torus_mesh(triangles: int):
    """A TriangleMesh of a torus (R = 1, r = 0.3) with about ``triangles`` triangles."""
    import sphcvt

    # 2 nu nv triangles with nu / nv = r / R
    nv = np.sqrt(triangles / 2 / 0.3)
    h = 2 * np.pi / nv
    res = h / 0.3
    T = sphcvt.Torus(resolution=res)
    V, tri = T.mesh_arrays()
    return sphcvt.TriangleMesh(V, tri, name=f"torus-mesh({len(tri)})")


def one(sites: int, triangles: int, repeats: int) -> dict:
    """Time evaluations in this process (run in a child for its peak RSS)."""
    import resource

    import sphcvt

    t0 = time.perf_counter()
    mesh = torus_mesh(triangles)
    build = time.perf_counter() - t0
    z = mesh.sample(sites, None, 1)
    ev = mesh.evaluator(None)
    t0 = time.perf_counter()
    first = ev.evaluate(z)  # compiles, builds the BVH for the tangent planes
    t_first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        e = ev.evaluate(z)
        times.append(time.perf_counter() - t0)
    # baseline: the sphere core on as many generators
    u = sphcvt.uniform_random(sites, 2)
    sph = sphcvt.Sphere().evaluator(None, repair=False)
    sph.evaluate(u)
    stimes = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sph.evaluate(u)
        stimes.append(time.perf_counter() - t0)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"sites": sites, "triangles": int(len(mesh.triangles)), "pieces": ev.stats["pieces"],
            "mesh_seconds": build, "first_evaluation_seconds": t_first,
            "evaluation_seconds_median": float(np.median(times)),
            "evaluation_seconds_min": float(np.min(times)),
            "sphere_core_seconds_median": float(np.median(stimes)),
            "ratio_to_sphere_core": float(np.median(times) / np.median(stimes)),
            "area_rel_error": abs(e.areas.sum() / mesh.area - 1), "peak_rss_mib": rss,
            "energy": first.energy}


def lbfgs_torus(sites: int, tol: float) -> dict:
    """L-BFGS on the torus from a uniform random start: to Liu et al.'s ``||∇F|| <= tol``
    (criterion ``grad_norm``; the default memory 7 and memory 20) and to the stricter
    ``||D^{-1} ∇F|| <= tol``.  Each run stops on its own criterion (no callback: one that
    watches every iteration costs ~20 % of the run in reordered evaluations)."""
    import sphcvt
    from sphcvt.optimize import StopRule

    T = sphcvt.Torus()
    z0 = T.sample(sites, None, 3)
    out = {"sites": sites}
    for key, criterion, memory in (("to_liu_grad_norm", "grad_norm", 7),
                                   ("to_liu_grad_norm_memory_20", "grad_norm", 20),
                                   ("to_grad_scaled", "grad_scaled", 7)):
        t0 = time.perf_counter()
        res = sphcvt.lbfgs(z0, None, surface=T, memory=memory, rng=3,
                           stop=StopRule(tol=tol, criterion=criterion, max_evals=6000))
        out[key] = {"memory": memory, "converged": res.converged,
                    "iterations": res.iterations, "evaluations": res.evaluations,
                    "seconds": time.perf_counter() - t0, "grad_scaled": res.grad_scaled,
                    "r_rms": res.r_rms, "energy": res.energy, "message": res.message}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--factor", type=float, default=1.0,
                    help="this machine's speed factor (targets are multiplied by it)")
    ap.add_argument("--quick", action="store_true", help="skip the 10^5 / 10^6 configuration")
    ap.add_argument("--child", nargs=3, type=int, help=argparse.SUPPRESS)
    ap.add_argument("--skip-lbfgs", action="store_true")
    ap.add_argument("--only-lbfgs", action="store_true",
                    help="rerun the L-BFGS part only (merged into an existing bench_rvd.json)")
    args = ap.parse_args()
    if args.only_lbfgs:
        from sphcvt._io import atomic_write_json

        path = OUT / "bench_rvd.json"
        result = json.loads(path.read_text()) if path.exists() else {"factor": args.factor}
        lb = lbfgs_torus(10000, 1e-6)
        lb["target_seconds"] = 60.0 * args.factor
        print(lb, flush=True)
        result["lbfgs_torus"] = lb
        atomic_write_json(path, result)
        return
    if args.child:
        print(json.dumps(one(*args.child)))
        return
    OUT.mkdir(exist_ok=True)
    configs = [(2500, 25000, 5), (10000, 100000, 5), (40000, 400000, 3)]
    if not args.quick:
        configs.append((100000, 1000000, 2))
    rows = []
    for sites, tris, rep in configs:
        proc = subprocess.run([sys.executable, __file__, "--child", str(sites), str(tris),
                               str(rep)], capture_output=True, text=True)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            raise SystemExit(proc.returncode)
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        rows.append(row)
        print(row, flush=True)
    targets = {(10000, 100000): 0.5, (100000, 1000000): 5.0}
    for row in rows:
        key = min(targets, key=lambda k: abs(np.log(k[1] / row["triangles"])))
        if abs(np.log(key[1] / row["triangles"])) < 0.2:
            row["target_seconds"] = targets[key] * args.factor
            row["meets_target"] = row["evaluation_seconds_median"] <= row["target_seconds"]
    # memory: peak RSS per (triangles + sites) should be about constant
    per = [r["peak_rss_mib"] / (r["triangles"] + r["sites"]) * 1e6 for r in rows]
    result = {"factor": args.factor, "rows": rows,
              "peak_rss_mib_per_million_items": per}
    if not args.skip_lbfgs:
        lb = lbfgs_torus(10000, 1e-6)
        lb["target_seconds"] = 60.0 * args.factor
        print(lb, flush=True)
        result["lbfgs_torus"] = lb
    from sphcvt._io import atomic_write_json

    atomic_write_json(OUT / "bench_rvd.json", result)
    import csv

    with open(OUT / "bench_rvd.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=sorted({k for r in rows for k in r}))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
