"""A large quasi-uniform SCVT optimised on a Dask ``LocalCluster`` (issue 16): time, memory.

P-L-BFGS from the icosahedral start of ``--level`` (10: 10,485,762 cells) on a
:class:`sphcvt.distributed.DistributedSphere` over ``local:W`` workers, to r_rms ``--tol``, with
``--preconditioner`` (``auto``: global up to ``GLOBAL_PRECONDITIONER_MAX`` cells).  Prints one
line per evaluation (r_rms, seconds, the client's peak RSS) and a summary with the session's
counters (bytes moved, halo builds).  No mesh file is written.  Workers' peak RSS: sample them
from outside (e.g. ``psutil``), as the closing notes of issue 16 did.

Usage::

    nice python validation/bench_dask_large.py --level 10 --workers 2     # ~14 min, ~20 GB here
    nice python validation/bench_dask_large.py --level 9 --preconditioner blockwise

Writes ``data_out/bench_dask_large_L<level>.json``.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphcvt.distributed import DistributedSphere  # noqa: E402
from sphcvt.distributed.cluster import connect  # noqa: E402
from sphcvt.grids.generate import polar_icosahedral  # noqa: E402
from sphcvt.grids.resolution import MPAS_EARTH_RADIUS  # noqa: E402
from sphcvt.optimize import StopRule, run  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tol", type=float, default=1e-4)
    ap.add_argument("--max-evals", type=int, default=60)
    ap.add_argument("--preconditioner", default="auto", choices=["auto", "global", "blockwise"])
    args = ap.parse_args(argv)
    if not 0 <= args.level <= 11 or args.workers < 1 or not args.tol > 0:
        ap.error("--level must be in 0..11, --workers >= 1, --tol > 0")
    R = MPAS_EARTH_RADIUS
    rows = []
    with connect(f"local:{args.workers}") as client:
        t0 = time.perf_counter()
        z = polar_icosahedral(args.level, radius=R)
        surface = DistributedSphere(R, client=client, preconditioner=args.preconditioner)

        def callback(iteration, evaluation):
            row = {"iteration": iteration, "r_rms": float(evaluation.r_rms),
                   "seconds": time.perf_counter() - t0,
                   "client_peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6}
            rows.append(row)
            print(row, flush=True)

        res = run("plbfgs", z, None, surface=surface, rng=0, callback=callback,
                  stop=StopRule(tol=args.tol, criterion="r_rms", max_evals=args.max_evals))
        out = {"level": args.level, "n": len(z), "workers": args.workers,
               "preconditioner": args.preconditioner, "evaluations": int(res.evaluations),
               "converged": bool(res.converged), "r_rms": float(res.r_rms),
               "seconds": time.perf_counter() - t0,
               "client_peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
               "session": surface.info(), "history": rows}
    print({k: v for k, v in out.items() if k != "history"})
    path = ROOT / "data_out" / f"bench_dask_large_L{args.level}.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=str))
    print("wrote", path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
