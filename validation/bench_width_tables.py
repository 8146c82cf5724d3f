"""The tabulated width densities against their untabulated evaluation, alternated (issue 14).

One energy + gradient evaluation (the repair path after small moves, the grid generator's
tiers at tol 1e-4), the density from its table (:mod:`sphcvt.grids.width_kernels`) and,
alternately in the same process, from the compiled formula (the refined circle) or numpy (the
EC / RRS presets): this machine's speed drifts by 2x within minutes, so the two are timed in
turn, ``--pairs`` times, and the minimum and median CPU times reported.

Usage::

    nice python validation/bench_width_tables.py [--mesh x.nc] [--preset EC60to30] [--pairs 4]

``--mesh`` takes a mesh ``sphcvt grid`` wrote (its cell centres are the generators; a converged
mesh is the state most evaluations see); by default the width's density-adapted start.
Writes ``data_out/bench_width_tables[_PRESET].json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphcvt.density import CellWidthDensity  # noqa: E402
from sphcvt.grids import read_mpas  # noqa: E402
from sphcvt.grids.generate import starting_points  # noqa: E402
from sphcvt.grids.presets import preset  # noqa: E402
from sphcvt.grids.resolution import (MPAS_EARTH_RADIUS, estimate_cell_count,  # noqa: E402
                                     refined_circle)
from sphcvt.grids.width_kernels import circle_density  # noqa: E402
from sphcvt.sphere.repair import smooth_for  # noqa: E402
from sphcvt.surfaces import Sphere  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default=None, help="an EC or RRS preset instead of 60-15 km")
    ap.add_argument("--mesh", default=None, help="generators from this MPAS mesh")
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    w = (preset(args.preset) if args.preset
         else refined_circle(40.0, -100.0, 4500.0, 15.0, 60.0))
    if args.mesh:
        X = read_mpas(args.mesh).cell_xyz
    else:
        X, _ = starting_points(w, estimate_cell_count(w), rng=0)
    X = X / np.linalg.norm(X, axis=1)[:, None] * MPAS_EARTH_RADIUS
    S = Sphere(MPAS_EARTH_RADIUS)
    q = S.project(X + 1e-3 * S.spacing(len(X)) * np.random.default_rng(0).standard_normal(X.shape))
    other = CellWidthDensity(w.func, h_min=w.h_min, name="untabulated")
    if w.kernel[0] == "circle":
        c0 = np.ascontiguousarray(w.kernel[1], dtype=np.float64)
        other.fast = lambda x: circle_density(np.ascontiguousarray(x, dtype=np.float64), c0,
                                              *w.kernel[2:], float(w.h_min))
        label = "compiled formula"
    else:
        label = "numpy"
    evs = {}
    for name, d in (("table", w.density()), (label, other)):
        ev = S.evaluator(d, degree=4, smooth=smooth_for(1e-4))
        base = ev.evaluate(X)
        ev.evaluate(q, base=base)  # compile and warm
        evs[name] = (ev, base)
    times: dict[str, list[float]] = {k: [] for k in evs}
    names = list(evs)
    for r in range(2 * args.pairs):
        for name in (names if r % 2 == 0 else names[::-1]):
            ev, base = evs[name]
            t = time.process_time()
            e = ev.evaluate(q, base=base)
            _ = e.gradient, e.r_rms
            times[name].append(time.process_time() - t)
    out = {"n": len(X), "width": w.describe(), "mesh": args.mesh, "pairs": args.pairs,
           "rows": {k: {"cpu_min_s": min(v), "cpu_median_s": float(np.median(v))}
                    for k, v in times.items()}}
    out["table_over_untabulated_min"] = (out["rows"]["table"]["cpu_min_s"]
                                         / out["rows"][label]["cpu_min_s"])
    tag = f"_{args.preset}" if args.preset else ""
    path = Path(args.out or ROOT / "data_out" / f"bench_width_tables{tag}.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    for k, v in out["rows"].items():
        print(f"{k:18s} min {v['cpu_min_s']:.3f} s  median {v['cpu_median_s']:.3f} s CPU")
    print(f"table / {label}: {out['table_over_untabulated_min']:.2f} (minima)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
