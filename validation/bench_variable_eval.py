"""One energy + gradient evaluation with a variable density vs a constant one (issue 14).

The 60-15 km width (``--refine 40,-100,4500,15,60``: 15 km in a 4,500 km cap, 60 km elsewhere,
tanh transition) on its density-adapted start, evaluated by the repair path after small moves,
with ρ = 1 and with ρ = (h_min / h)^4 at the tolerances the grid generator uses: the per-generator
cost ratio is the issue's target (≤ 2).  Also the same density evaluated at every quadrature
node (``smooth = 0``, the exact path), through numpy instead of the compiled width kernel, and
(at the grid default) by the compiled formula instead of its table
(:mod:`sphcvt.grids.width_kernels`).  ``--preset EC60to30`` (or another EC/RRS preset) times
that preset's width instead, on its own density-adapted start, its zonal table against numpy.

Usage::

    nice python validation/bench_variable_eval.py [--fine 15 --coarse 60] [--repeat 5]
    nice python validation/bench_variable_eval.py --preset EC60to30

Writes ``data_out/bench_variable_eval.json``.  Times are CPU seconds (``time.process_time``:
the machine is shared; wall times are reported too).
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
from sphcvt.grids.generate import starting_points  # noqa: E402
from sphcvt.grids.presets import preset  # noqa: E402
from sphcvt.grids.resolution import (MPAS_EARTH_RADIUS, estimate_cell_count,  # noqa: E402
                                     refined_circle)
from sphcvt.grids.width_kernels import circle_density  # noqa: E402
from sphcvt.sphere.repair import smooth_for  # noqa: E402
from sphcvt.surfaces import Sphere  # noqa: E402


def timed(evaluator, q, base, repeat):
    cpu, wall = [], []
    for _ in range(repeat):
        t, w = time.process_time(), time.perf_counter()
        e = evaluator.evaluate(q, base=base)
        _ = e.gradient, e.r_rms
        cpu.append(time.process_time() - t)
        wall.append(time.perf_counter() - w)
    return float(np.median(cpu)), float(np.median(wall))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fine", type=float, default=15.0)
    ap.add_argument("--coarse", type=float, default=60.0)
    ap.add_argument("--preset", default=None, help="an EC or RRS preset instead of the circle")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if args.out is None:
        tag = f"_{args.preset}" if args.preset else ""
        args.out = str(ROOT / "data_out" / f"bench_variable_eval{tag}.json")
    w = (preset(args.preset) if args.preset
         else refined_circle(40.0, -100.0, 4500.0, args.fine, args.coarse))
    n = estimate_cell_count(w)
    pts, _ = starting_points(w, n, rng=0)
    S = Sphere(MPAS_EARTH_RADIUS)
    rng = np.random.default_rng(0)
    q = S.project(pts + 1e-3 * S.spacing(n) * rng.standard_normal(pts.shape))
    rows = {}
    const = S.evaluator(None)
    base = const.evaluate(pts)
    rows["constant"] = timed(const, q, base, args.repeat)
    rho = w.density()
    numpy_rho = CellWidthDensity(w.func, h_min=w.h_min, name="numpy")  # no compiled kernel
    cases = [("variable, tol 1e-4 (grid default)", rho, smooth_for(1e-4)),
             ("variable, tol 1e-5", rho, smooth_for(1e-5)),
             ("variable, exact nodes", rho, 0.0),
             ("variable, exact nodes, numpy density", numpy_rho, 0.0),
             ("variable, tol 1e-4, numpy density", numpy_rho, smooth_for(1e-4))]
    if w.kernel[0] == "circle":  # the compiled formula at every point instead of its table
        formula = CellWidthDensity(w.func, h_min=w.h_min, name="formula")
        c0 = np.ascontiguousarray(w.kernel[1], dtype=np.float64)
        formula.fast = lambda x: circle_density(np.ascontiguousarray(x, dtype=np.float64), c0,
                                                *w.kernel[2:], float(w.h_min))
        cases.append(("variable, tol 1e-4, compiled formula (no table)", formula,
                      smooth_for(1e-4)))
    for label, dens, smooth in cases:
        ev = S.evaluator(dens, degree=4, smooth=smooth)
        b = ev.evaluate(pts)
        rows[label] = timed(ev, q, b, args.repeat)
        rows[label] += (ev.stats.get("rough_fans", 0) / max(ev.stats.get("fans", 1), 1),)
    c = rows["constant"][0]
    out = {"n": n, "width": w.describe(), "repeat": args.repeat,
           "rows": {k: {"cpu_s": v[0], "wall_s": v[1], "ratio_to_constant_cpu": v[0] / c,
                        **({"fans_at_nodes": v[2]} if len(v) > 2 else {})}
                    for k, v in rows.items()}}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    for k, v in out["rows"].items():
        print(f"{k:50s} {v['cpu_s']:7.3f} s CPU  x{v['ratio_to_constant_cpu']:5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
