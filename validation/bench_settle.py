"""Settling a variable-resolution grid's finest level locally (``generate_grid(settle=True)``,
:func:`sphcvt.grids.relax.settle_residuals`) against letting the optimizer reach the tolerance
(``settle=False``), in the same process: evaluations, seconds, their ratio, and the MPAS quality
of each result after the relaxation of its spots.

The 60-15 km width (``--refine 40,-100,4500,15,60``) with every length times ``--scale``
(1: the real 472,706-cell grid, ~5 minutes per run here; 2: 121,826 cells; 4: 32,114 cells),
seeds ``--seeds``, tolerance ``--tol``.  One JSON row per (scale, seed) into
``data_out/bench_settle.json``.

Measured (2026-12-24, the cases of ``python3 validation/bench_settle.py --scale 2 --seeds 0 1``
run by a scratch script before the callback read the internal evaluation, and with the density
interpolated on more fans, ``smooth = 100 tol``, a variant not kept; full scale by
``/usr/bin/time -v sphcvt grid --refine 40,-100,4500,15,60`` with and without ``--no-settle``,
see README.md):

=====  ====  ===============  ===========  ==============================================
scale  seed  evaluations      seconds      settling
=====  ====  ===============  ===========  ==============================================
2      0     688 -> 617       71.2 -> 68.0  1 round from the finest level's iteration 170
2      1     696 -> 615       61.8 -> 59.4  1 round from iteration 117
=====  ====  ===============  ===========  ==============================================

At x2 the finest level is a smaller share of the run and its residual leaves the spots later
(41 % of the cells above 1e-4 at iteration 100, against 9.6 % at full scale), so the gain is
small; at full scale the finest level is most of the run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data_out"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_relax import quality  # noqa: E402  (the same headline numbers)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, nargs="+", default=[2.0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--tol", type=float, default=1e-4)
    args = ap.parse_args(argv)
    if any(not s >= 1 for s in args.scale):
        raise SystemExit("--scale: every scale must be >= 1")
    if not args.tol > 0:
        raise SystemExit("--tol: must be > 0")
    from sphcvt.grids import generate_grid, refined_circle
    from sphcvt.optimize import StopRule

    rows = []
    for s in args.scale:
        width = refined_circle(40, -100, 4500, 15 * s, 60 * s)
        for seed in args.seeds:
            row = {"scale": s, "seed": seed, "tol": args.tol}
            for settle in (False, True):
                t0 = time.perf_counter()
                g = generate_grid(width, rng=seed, settle=settle,
                                  stop=StopRule(tol=args.tol, max_evals=4000))
                key = "settle" if settle else "optimizer"
                row[key] = {"seconds": round(time.perf_counter() - t0, 1),
                            "evaluations": g.report["evaluations"],
                            "r_rms": g.report["r_rms"], "converged": g.report["converged"],
                            "settle": g.report.get("settle"),
                            "quality": quality(g.points, g.radius, width)}
            row["time_ratio"] = round(row["settle"]["seconds"] / row["optimizer"]["seconds"], 3)
            rows.append(row)
            print(json.dumps(row), flush=True)
    OUT.mkdir(exist_ok=True)
    from sphcvt._io import atomic_write_json

    atomic_write_json(OUT / "bench_settle.json", {"rows": rows})
    print("wrote", OUT / "bench_settle.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
