"""Serial vs distributed evaluation: are the numbers the same? (issue 16, "same answers").

For icosahedral meshes (as made, jittered, and near a minimum after a short P-L-BFGS run)
and random points, constant and variable density, compares ``Sphere().evaluator`` with
``DistributedSphere(blocks=4)`` (blocks in this process: no cluster is needed for the
numbers, which do not depend on where a block runs -- see ``tests/test_distributed_dask.py``)
and prints the relative energy and gradient differences, whether the gradients are equal
bitwise, and how many cells differ.  Then L-BFGS and P-L-BFGS runs, serial and distributed,
and whether they end on the same points.

Usage::

    python validation/bench_serial_agreement.py [--levels 4,5,6] [--random 1500,20000]

Writes ``data_out/serial_agreement.json``.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

import sphcvt
from sphcvt.distributed import DistributedSphere
from sphcvt.grids.generate import polar_icosahedral
from sphcvt.optimize import StopRule, run


def compare(p, density, tag):
    s = sphcvt.Sphere().evaluator(density, smooth=1e-3).evaluate(p)
    d = DistributedSphere(1.0, blocks=4, min_cells=0).evaluator(density,
                                                                 smooth=1e-3).evaluate(p)
    row = {"case": tag, "n": len(p), "density": str(density),
           "dE_rel": abs(d.energy - s.energy) / s.energy,
           "dg_rel": float(np.linalg.norm(d.gradient - s.gradient)
                           / np.linalg.norm(s.gradient)),
           "gradient_bitwise": bool(np.array_equal(d.gradient, s.gradient)),
           "cells_differ": int((np.abs(d.gradient - s.gradient).max(axis=1) > 0).sum()),
           "r_rms": float(s.r_rms)}
    print(f"{tag:22s} n={row['n']:8d} {row['density']:7s} dE={row['dE_rel']:.2e} "
          f"dg={row['dg_rel']:.2e} bitwise={row['gradient_bitwise']} "
          f"cells_differ={row['cells_differ']} r_rms={row['r_rms']:.1e}", flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default="4,5,6")
    ap.add_argument("--random", default="1500,20000")
    args = ap.parse_args()
    rng = np.random.default_rng(3)
    rows = []
    for lev in [int(a) for a in args.levels.split(",") if a]:
        p = polar_icosahedral(lev)
        q = sphcvt.Sphere().project(p + 1e-2 * rng.standard_normal(p.shape) / 2**lev)
        for dens in (None, "exp6z2"):
            near = run("plbfgs", p, dens, stop=StopRule(tol=1e-6, criterion="r_rms",
                                                        max_evals=60)).points
            for pts, tag in ((p, "icosahedral"), (q, "jittered"), (near, "near minimum")):
                rows.append(compare(pts, dens, f"{tag} L{lev}"))
    for n in [int(a) for a in args.random.split(",") if a]:
        p = sphcvt.uniform_random(n, np.random.default_rng(n))
        for dens in (None, "exp6z2"):
            rows.append(compare(p, dens, "random"))
    runs = []
    z = sphcvt.uniform_random(400, np.random.default_rng(8))
    for method in ("lbfgs", "plbfgs"):
        for dens in (None, "exp6z2"):
            stop = StopRule(tol=1e-6, max_evals=400)
            s = run(method, z, dens, stop=stop)
            a = run(method, z, dens, stop=stop,
                    surface=DistributedSphere(1.0, blocks=3, min_cells=0))
            runs.append({"method": method, "density": str(dens),
                         "evaluations": [s.evaluations, a.evaluations],
                         "same_points": bool(np.array_equal(s.points, a.points)),
                         "same_energy": bool(s.energy == a.energy)})
            print(runs[-1], flush=True)
    os.makedirs("data_out", exist_ok=True)
    with open(os.path.join("data_out", "serial_agreement.json"), "w") as f:
        json.dump({"evaluations": rows, "runs": runs}, f, indent=1)


if __name__ == "__main__":
    main()
