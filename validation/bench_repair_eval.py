"""The sphere's repaired evaluation and its kernels, timed (best of k): circumcentres, the
constant-density moment kernel in both layouts (triangles+neighbours, edge list), one
repaired evaluation at ρ = 1, the graph Laplacian's assembly, and one repaired evaluation
with ρ = exp6z2.

It has no baseline of its own: to compare two versions run it from both in the same minutes,
e.g. ``git worktree add /tmp/base REV`` then ``PYTHONPATH=/tmp/base python3
validation/bench_repair_eval.py`` and ``python3 validation/bench_repair_eval.py`` (the line
``module`` says which package was timed).  Issue 16's compensated per-cell sums were measured
so.

Usage::

    python3 validation/bench_repair_eval.py [--level 9] [--density-level 8]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import sphcvt
from sphcvt.grids.generate import polar_icosahedral
from sphcvt.optimize.preconditioners import graph_laplacian
from sphcvt.sphere.repair import Evaluator
from sphcvt.tessellation.engine import (sphere_constant_moments, sphere_constant_moments_tri,
                                        triangle_edges)
from sphcvt.tessellation.kernels import circumcentres
from sphcvt.tolerances import tol


def best(f, k=5):
    times = []
    for _ in range(k):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", type=int, default=9, help="icosahedral level (9: 2,621,442)")
    ap.add_argument("--density-level", type=int, default=8)
    args = ap.parse_args()
    print("module", sphcvt.__file__)
    lev = args.level
    p = polar_icosahedral(lev)
    rng = np.random.default_rng(1)
    p = sphcvt.Sphere().project(p + 1e-3 * rng.standard_normal(p.shape) / 2**lev)
    ev = Evaluator(None)
    e = ev.evaluate(p)
    T = e.triangulation
    v, _ = circumcentres(p, T.triangles, tol.zero)
    e4 = triangle_edges(T.triangles, T.neighbors)
    print(f"n={len(p)}",
          "circumcentres %.3f s" % best(lambda: circumcentres(p, T.triangles, tol.zero)),
          "kernel(tri) %.3f s" % best(lambda: sphere_constant_moments_tri(p, v, T.triangles,
                                                                        T.neighbors)),
          "kernel(e4) %.3f s" % best(lambda: sphere_constant_moments(p, v, e4,
                                                                     np.empty(len(e4)))),
          "evaluation %.3f s" % best(lambda: ev.evaluate(p, base=e), 3), flush=True)
    ed, km = e.edges, e.kite_mass
    print("graph_laplacian %.3f s" % best(lambda: graph_laplacian(ed, km, len(p)), 3))
    q = polar_icosahedral(args.density_level)
    evd = Evaluator("exp6z2")
    e2 = evd.evaluate(q)
    print(f"n={len(q)}", "evaluation(exp6z2) %.3f s" % best(lambda: evd.evaluate(q, base=e2), 3))


if __name__ == "__main__":
    main()
