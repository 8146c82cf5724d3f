"""Reproduce Table 4.1 of Du, Gunzburger & Ju (2003): energies of 256-point Monte Carlo sets
and CCVTs of the unit sphere for rho = 1, exp(-6 z^2), exp(-3 (1 - z)^2).

For every density and seed: a Monte Carlo start drawn by rho (Procedure 1 with an exact uniform
proposal), then from that same start

* probabilistic Lloyd (Algorithm 3, alpha1 = beta1 = 0: the paper's method), ``q`` samples per
  iteration, a fixed number of iterations;
* Lloyd (Algorithm 2, exact diagram and moments) to ``r_rms <= 1e-5``;
* MacQueen (Algorithm 1 as published) and MacQueen with counters capped at 50 (not in the
  paper), each with a fixed sample budget.

All energies are exact evaluations of the final points.  Writes
``data_out/table_4_1.csv`` (one row per density and seed) and prints the table beside the
published numbers (``../shared/reference/published.json`` beside the checkout if present, else the values
copied below).

Usage: ``python validation/table_4_1.py [--seeds 0 1 2] [--q-per-cell 400] [--iterations 300]
[--macqueen-samples 10000]``
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphcvt.optimize import StopRule  # noqa: E402
from sphcvt.optimize.lloyd import lloyd  # noqa: E402
from sphcvt.optimize.macqueen import macqueen  # noqa: E402
from sphcvt.optimize.plloyd import probabilistic_lloyd  # noqa: E402
from sphcvt.sphere.energy import evaluate  # noqa: E402
from sphcvt.sphere.sampling import monte_carlo_points  # noqa: E402

DENSITIES = ["const", "exp6z2", "exp3pole"]
LABELS = {"const": "1", "exp6z2": "exp(-6 z^2)", "exp3pole": "exp(-3 (1-z)^2)"}
# Table 4.1 of the paper (the same numbers as published.json: table_4_1_sphere_256)
PUBLISHED = {"energy_monte_carlo": [0.19382, 0.05670, 0.03081],
             "energy_ccvt": [0.09995, 0.02533, 0.01293]}


def published() -> dict:
    for path in (ROOT.parent / "shared" / "reference" / "published.json",):
        if path.exists():
            table = json.loads(path.read_text())["du_gunzburger_ju_2003"]["table_4_1_sphere_256"]
            return {"energy_monte_carlo": table["energy_monte_carlo"],
                    "energy_ccvt": table["energy_ccvt"], "source": str(path)}
    return {**PUBLISHED, "source": "copied into validation/table_4_1.py"}


def run_one(density: str, seed: int, args) -> dict:
    n = 256
    start = monte_carlo_points(n, density, np.random.default_rng(seed))
    e_mc = evaluate(start, density).energy
    row = {"density": density, "rho": LABELS[density], "seed": seed, "n": n, "energy_mc": e_mc}

    t = time.perf_counter()
    pl = probabilistic_lloyd(start, density, rng=np.random.default_rng(1000 + seed),
                             q=args.q_per_cell * n, eval_every=max(args.iterations // 10, 1),
                             stop=StopRule(tol=0.0, max_iter=args.iterations))
    row.update(energy_plloyd=pl.energy, r_rms_plloyd=pl.r_rms, seconds_plloyd=time.perf_counter() - t)

    t = time.perf_counter()
    ll = lloyd(start, density, stop=StopRule(tol=1e-5, max_evals=20000))
    row.update(energy_lloyd=ll.energy, r_rms_lloyd=ll.r_rms, iterations_lloyd=ll.iterations,
               seconds_lloyd=time.perf_counter() - t)

    per_iter = 100 * n
    iters = max(args.macqueen_samples * n // per_iter, 1)
    for name, cap in (("macqueen", None), ("macqueen_capped", 50)):
        t = time.perf_counter()
        mq = macqueen(start, density, rng=np.random.default_rng(2000 + seed),
                      samples_per_iteration=per_iter, max_count=cap, eval_every=iters,
                      stop=StopRule(tol=0.0, max_iter=iters))
        row.update({f"energy_{name}": mq.energy, f"seconds_{name}": time.perf_counter() - t})
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--q-per-cell", type=int, default=400,
                   help="probabilistic Lloyd samples per generator and iteration")
    p.add_argument("--iterations", type=int, default=300, help="probabilistic Lloyd iterations")
    p.add_argument("--macqueen-samples", type=int, default=10000,
                   help="MacQueen samples per generator")
    p.add_argument("--out", default=str(ROOT / "data_out" / "table_4_1.csv"))
    args = p.parse_args(argv)

    ref = published()
    rows = []
    t0 = time.perf_counter()
    for k, density in enumerate(DENSITIES):
        for seed in args.seeds:
            row = run_one(density, seed, args)
            row["energy_mc_published"] = ref["energy_monte_carlo"][k]
            row["energy_ccvt_published"] = ref["energy_ccvt"][k]
            for m in ("plloyd", "lloyd", "macqueen", "macqueen_capped"):
                row[f"rel_diff_{m}"] = row[f"energy_{m}"] / row["energy_ccvt_published"] - 1
            row["ratio_ccvt_mc"] = row["energy_plloyd"] / row["energy_mc"]
            rows.append(row)
            print(f"  {density:9s} seed {seed}: done ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr)

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    tmp.replace(out)

    print(f"Table 4.1 (256 generators, unit sphere); published values from {ref['source']}")
    head = (f"{'rho':>16} {'seed':>4} {'MC':>8} {'MC pub':>8} {'pLloyd':>8} {'Lloyd':>8} "
            f"{'MacQ':>8} {'MacQ50':>8} {'CCVT pub':>8} {'pL/pub-1':>8} {'L/pub-1':>8} "
            f"{'pL/MC':>6}")
    print(head)
    for r in rows:
        print(f"{r['rho']:>16} {r['seed']:>4} {r['energy_mc']:8.5f} {r['energy_mc_published']:8.5f} "
              f"{r['energy_plloyd']:8.5f} {r['energy_lloyd']:8.5f} {r['energy_macqueen']:8.5f} "
              f"{r['energy_macqueen_capped']:8.5f} {r['energy_ccvt_published']:8.5f} "
              f"{r['rel_diff_plloyd']:+8.2%} {r['rel_diff_lloyd']:+8.2%} {r['ratio_ccvt_mc']:6.3f}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"wrote {out}; {time.perf_counter() - t0:.1f} s, peak RSS {peak:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
