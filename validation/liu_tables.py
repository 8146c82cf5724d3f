"""Liu, Wang, Lévy et al. (2009), Tables I and II: 2,000 sites in the regular octagon and
hexagon of circumradius 2, Lloyd vs L-BFGS(M) vs P-L-BFGS(M, T) vs Newton.

* Table I (Example 3): ρ = 1 in the octagon (bounding box [-2, 2]^2), uniform random start.
* Table II (Example 4): ρ = exp(-20 (x^2 + y^2)) + 0.05 sin^2(π x) sin^2(π y) in the hexagon
  (bounding box [-2, 2] x [-1.732, 1.732]), random start by the density.

Stopping rule as in the paper (§5.1): ``||∇F|| <= 1e-7`` (the plain Euclidean norm of the
gradient ``2 m_i (x_i - c_i)``, criterion ``grad_norm``), at most 1000 iterations, or no
sufficient decrease in a line search.  Methods as the paper names them: Lloyd; L-BFGS(M)
(``lbfgs``, ``H_0 = γ I``, ``h0="scalar"``, the paper's "typical choice"; the row
"L-BFGS(7) H0=(2D)^-1" is our default ``h0="mass"``, Lloyd's step as ``H_0``); P-L-BFGS(M, T)
(``plbfgs(preconditioner="hessian", update_every=T)``: the exact Hessian, made definite by a
modified Cholesky factorisation, as ``H_0`` rebuilt every T iterations); Newton (``newton``:
the exact Hessian every iteration, line search).  Energies are the unnormalised
``F = Σ ∫_{Ω_i} ρ |x - x_i|^2`` of the paper's eq. (1) (Liu's octagon value 1.037e-2 is that
of 2000 near-hexagonal cells of area 11.3/2000).

The paper reports one run from one random start per method; we run ``--runs`` random starts
(seeds 0, 1, ...) and report their means beside the published numbers (and every run in the
JSON), with the spread of the counts and the published count's percentile among ours.
Table II's energies depend on the start's allocation of sites, not on the method: see
``validation/liu_table_II_starts.py``.  Writes ``data_out/liu_tables.{csv,json,png}``.

Usage::

    nice python validation/liu_tables.py                 # 5 starts per row, 2 jobs
    nice python validation/liu_tables.py --runs 1 --tables I --methods lbfgs7 newton
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from _table_runs import OUT, default_jobs, run_cases, summary_row, write_outputs  # noqa: E402

#: published rows (Liu et al. 2009, Tables I and II): iterations, CVT function calls, final
#: energy F and gradient norm ||∇F||
PUBLISHED = {
    "I": {
        "L-BFGS(7)": {"iters": 304, "calls": 320, "F": 1.0369816e-2, "grad": 9.462e-8},
        "L-BFGS(20)": {"iters": 451, "calls": 490, "F": 1.0363602e-2, "grad": 8.405e-8},
        "Lloyd": {"iters": 1000, "calls": 1000, "F": 1.0379564e-2, "grad": 9.756e-6},
        "Newton": {"iters": 144, "calls": 263, "F": 1.0377779e-2, "grad": 9.705e-8},
        "P-L-BFGS(20,10)": {"iters": 182, "calls": 239, "F": 1.0366966e-2, "grad": 8.408e-8},
        "P-L-BFGS(20,20)": {"iters": 203, "calls": 264, "F": 1.0366771e-2, "grad": 8.916e-8},
    },
    "II": {
        "L-BFGS(7)": {"iters": 332, "calls": 338, "F": 1.4287259e-4, "grad": 4.406e-8},
        "L-BFGS(20)": {"iters": 270, "calls": 272, "F": 1.4314150e-4, "grad": 4.406e-8},
        "Lloyd": {"iters": 1000, "calls": 1000, "F": 1.4401771e-4, "grad": 4.778e-7},
        "Newton": {"iters": 177, "calls": 304, "F": 1.4192786e-4, "grad": 3.491e-8},
        "P-L-BFGS(20,10)": {"iters": 140, "calls": 168, "F": 1.4173879e-4, "grad": 3.489e-8},
        "P-L-BFGS(20,20)": {"iters": 154, "calls": 221, "F": 1.4175610e-4, "grad": 4.254e-8},
    },
}

#: the rows: label -> (method, options)
METHODS = {
    "lloyd": ("Lloyd", "lloyd", {}),
    "lbfgs7": ("L-BFGS(7)", "lbfgs", {"memory": 7, "h0": "scalar"}),
    "lbfgs7_mass": ("L-BFGS(7) H0=(2D)^-1", "lbfgs", {"memory": 7, "h0": "mass"}),
    "lbfgs20": ("L-BFGS(20)", "lbfgs", {"memory": 20, "h0": "scalar"}),
    "plbfgs20_10": ("P-L-BFGS(20,10)", "plbfgs", {"memory": 20, "update_every": 10,
                                                 "preconditioner": "hessian"}),
    "plbfgs20_20": ("P-L-BFGS(20,20)", "plbfgs", {"memory": 20, "update_every": 20,
                                                 "preconditioner": "hessian"}),
    "newton": ("Newton", "newton", {}),
}

PROBLEMS = {"I": {"surface": "octagon", "density": "const", "degree": None},
            "II": {"surface": "hexagon", "density": "liu_hexagon", "degree": 10}}

#: Liu et al. §5.1: ||∇F|| <= 1e-7, at most 1000 iterations
STOP = {"tol": 1e-7, "criterion": "grad_norm", "max_iter": 1000, "max_evals": 5000}


def cases(table: str, key: str, runs: int, n: int = 2000) -> list[dict]:
    label, method, options = METHODS[key]
    p = PROBLEMS[table]
    return [{"label": f"{table}:{label}", "surface": p["surface"], "density": p["density"],
             "degree": p["degree"], "start": {"kind": "random", "n": n}, "seed": seed,
             "method": method, "options": options, "stop": STOP} for seed in range(runs)]


def plot(tables: dict, records: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(tables), figsize=(6.5 * len(tables), 8.5), squeeze=False)
    for col, (t, tab) in enumerate(tables.items()):
        ax = axes[0, col]
        rows = tab["rows"]
        x = np.arange(len(rows))
        ax.bar(x - 0.2, [r["evaluations"] for r in rows], 0.4, label="sphcvt (mean)")
        ax.bar(x + 0.2, [r.get("published_calls", np.nan) for r in rows], 0.4,
               label="Liu et al. 2009")
        ax.set_xticks(x, [r["method"] for r in rows], rotation=20)
        ax.set_ylabel("CVT function calls")
        ax.set_title(f"Table {t}: {tab['problem']}")
        ax.legend()
        ax = axes[1, col]
        for label, recs in records[t].items():
            h = recs[0]["history"]
            ax.semilogy(h["iteration"], h["residual"], label=label)
        ax.axhline(STOP["tol"], color="k", lw=0.5)
        ax.set_xlabel("iteration")
        ax.set_ylabel("||∇F|| (first start)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    from sphcvt._io import atomic_path

    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tables", nargs="+", default=["I", "II"], choices=["I", "II"])
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    ap.add_argument("--runs", type=int, default=5, help="random starts per row")
    ap.add_argument("--lloyd-runs", type=int, default=None,
                    help="random starts for Lloyd (default --runs; 1000 evaluations each)")
    ap.add_argument("--n", type=int, default=2000, help="sites (the paper: 2000)")
    ap.add_argument("--jobs", type=int, default=default_jobs())
    ap.add_argument("--fresh", action="store_true", help="recompute finished runs")
    args = ap.parse_args(argv)
    tables, records = {}, {}
    for t in args.tables:
        allcases = []
        for key in args.methods:
            runs = args.lloyd_runs if key == "lloyd" and args.lloyd_runs else args.runs
            allcases += cases(t, key, runs, args.n)
        recs = run_cases(f"liu_{t}", allcases, jobs=args.jobs, fresh=args.fresh)
        by = {}
        for r in recs:
            by.setdefault(r["case"]["label"].split(":", 1)[1], []).append(r)
        rows = [summary_row(label, rs, PUBLISHED[t].get(label.split(" ")[0]))
                for label, rs in by.items()]
        p = PROBLEMS[t]
        tables[t] = {"problem": f"{p['surface']}, rho = {p['density']}, n = {args.n}",
                     "rows": rows}
        records[t] = by
        print(f"\nTable {t} ({tables[t]['problem']}; means of the runs, published beside)")
        print(f"{'method':17s} {'runs':>4s} {'iters':>7s} {'(pub)':>6s} {'calls':>7s} "
              f"{'(pub)':>6s} {'ratio':>6s} {'F':>12s} {'(pub)':>12s} {'dF %':>7s} "
              f"{'||grad F||':>10s} {'(pub)':>9s}")
        for r in rows:
            print(f"{r['method']:17s} {r['runs']:4d} {r['iterations']:7.1f} "
                  f"{r.get('published_iters', np.nan):6.0f} {r['evaluations']:7.1f} "
                  f"{r.get('published_calls', np.nan):6.0f} "
                  f"{r.get('evaluations_ratio', np.nan):6.2f} {r['energy']:12.7e} "
                  f"{r.get('published_F', np.nan):12.7e} "
                  f"{100 * r.get('energy_rel_diff', np.nan):7.3f} {r['grad_norm']:10.3e} "
                  f"{r.get('published_grad', np.nan):9.3e}")
    meta = {"paper": "Liu, Wang, Levy, Sun, Yan, Lu, Yang 2009, ACM TOG 28(4) 101",
            "stop": STOP, "runs": args.runs, "lloyd_runs": args.lloyd_runs or args.runs,
            "n": args.n}
    paths, _ = write_outputs("liu_tables", tables,
                          {**meta, "records": {t: {k: [{kk: vv for kk, vv in r.items()
                                                        if kk != "history"} for r in v]
                                                   for k, v in by.items()}
                                               for t, by in records.items()}})
    plot(tables, records, OUT / "liu_tables.png")
    print("\nwrote", *[str(p) for p in paths], OUT / "liu_tables.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
