"""Speed benchmark of Section 5 (issue 5's targets), with a same-process baseline and peak RSS.

Targets: (1) the whole n = 1..30 sweep for CCVT points, generation included (CCVT, exact and
sampled mesh norm, sampled + refined Lebesgue constant with M = 40,000, cond(G), weights) in
<= 60 s on 2 cores; (2) the Lebesgue constant at n = 50 (k = 2,601, sampled + refined) in
<= 60 s; memory bounded by chunking.

Each part runs in its own subprocess so that its peak resident memory (``ru_maxrss``) is its
own.  The baseline, run in the same subprocess as part (2)'s measurement but after it, is the
direct way: the numpy kernel on all 40,000 samples at once and ``numpy.linalg.solve(G, g(X))``
(no chunking, no compiled kernel) -- at n = 30, because at n = 50 it would need ~2.5 GB.
Ratios baseline / ours are reported.  The machine is shared, so timings are noisy: the script
repeats part (2) and reports the best and the median.

Writes ``data_out/bench_section5.json``.  Usage: ``python validation/bench_section5.py``.
"""

from __future__ import annotations

import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "data_out" / "bench_section5.json"


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def part_sweep() -> dict:
    import warnings

    from sphcvt.interp.analysis import section5_sweep
    from sphcvt.interp.kernel import jacobi_kernel
    import numpy as np

    jacobi_kernel(np.zeros(10_000), 3)  # JIT warm-up (cached on disk after the first run)
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    rows = section5_sweep(30, families=("ccvt",))
    total = time.perf_counter() - t0
    return {"part": "sweep_ccvt_n1_30", "seconds": total,
            "gen_seconds": sum(r["gen_seconds"] for r in rows),
            "analysis_seconds": sum(r["seconds"] for r in rows),
            "methods": sorted({r.get("method", "") for r in rows}),
            "target_seconds": 60.0, "peak_rss_mb": _rss_mb()}


def part_n50(repeats: int = 3) -> dict:
    import warnings

    import numpy as np

    from sphcvt.interp.gram import Interpolator
    from sphcvt.interp.kernel import jacobi_kernel
    from sphcvt.interp.lebesgue import lebesgue_constant
    from sphcvt.interp.pointsets import ccvt_points

    warnings.simplefilter("ignore")
    jacobi_kernel(np.zeros(10_000), 3)
    t0 = time.perf_counter()
    pts = ccvt_points(2601, 50, tol=1e-5).points
    gen = time.perf_counter() - t0
    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = lebesgue_constant(pts, 50)
        times.append(time.perf_counter() - t0)
    rss_ours = _rss_mb()
    # split of one run: factorisation + cond, sampling, refinement
    t0 = time.perf_counter()
    ip = Interpolator(pts, 50)
    _ = ip.cond
    t_fact = time.perf_counter() - t0
    t0 = time.perf_counter()
    lebesgue_constant(pts, 50, refine=False, interpolator=ip)
    t_sampled = time.perf_counter() - t0
    out = {"part": "lebesgue_n50", "k": 2601, "ccvt_seconds": gen, "seconds_best": min(times),
           "seconds_median": statistics.median(times), "seconds_all": times,
           "factorization_and_cond_seconds": t_fact, "sampled_only_seconds": t_sampled,
           "lebesgue_sampled": res.sampled, "lebesgue_refined": res.refined, "cond": res.cond,
           "target_seconds": 60.0, "peak_rss_mb": rss_ours}
    # ---- baseline at n = 30, same process, after ours
    from sphcvt.sphere.pointsets import fibonacci

    p30 = ccvt_points(961, 30, tol=1e-5).points
    y = fibonacci(40_000)
    t0 = time.perf_counter()
    ours = lebesgue_constant(p30, 30, refine=False).sampled
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    g = jacobi_kernel(p30 @ p30.T, 30, backend="numpy")
    kx = jacobi_kernel(p30 @ y.T, 30, backend="numpy")
    base = float(np.abs(np.linalg.solve(g, kx)).sum(axis=0).max())
    t_base = time.perf_counter() - t0
    out["baseline_n30"] = {"ours_sampled_seconds": t_ours, "baseline_seconds": t_base,
                           "ratio_baseline_over_ours": t_base / t_ours,
                           "relative_difference": abs(base - ours) / ours,
                           "peak_rss_mb_after_baseline": _rss_mb()}
    return out


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        res = part_sweep() if sys.argv[2] == "sweep" else part_n50()
        print(json.dumps(res))
        return 0
    results = []
    for name in ("sweep", "n50"):
        proc = subprocess.run([sys.executable, __file__, "--worker", name],
                              capture_output=True, text=True, check=True)
        res = json.loads(proc.stdout.strip().splitlines()[-1])
        results.append(res)
        print(json.dumps(res, indent=1), flush=True)
    import os

    doc = {"cpu_count": os.cpu_count(), "load_average": os.getloadavg(),
           "note": "shared 2-core machine: timings are noisy; ratios are within one process",
           "results": results}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    from sphcvt._io import atomic_write_json

    atomic_write_json(OUT, doc)
    ok = results[0]["seconds"] <= 60 and results[1]["seconds_median"] <= 60
    print(f"targets met: {ok}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
