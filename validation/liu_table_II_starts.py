"""Why Liu et al.'s Table II energies are not a property of the method: the start decides them.

Example 4's density ``exp(-20 (x^2 + y^2)) + 0.05 sin^2(π x) sin^2(π y)`` all but vanishes
on the lines ``x = ±1`` and ``y = ±1`` (``ρ ≤ e^{-20} ≈ 2e-9`` there): the gradient does not
move a site across them, so every optimizer keeps the number of sites that the random start
put in the central square ``|x|, |y| < 1`` (the Gaussian's), and the final energy is a
function of that number.  A start drawn by the density puts a binomial number there, mean
``N p = 1402.5`` and standard deviation 20.5 for ``N = 2000`` (``p = 0.70126``, the central
square's share of the mass), and one site more in the centre raises the final energy by
about 0.1 %: random starts differ by several per cent, whatever the method.

This script measures it with P-L-BFGS(20,10) (Liu's best row) to ``||∇F|| ≤ 1e-7``:

* starts with a fixed central count ``--inner`` (each part drawn by the density restricted to
  it), ``--seeds`` each: the final energy against the count, and whether the count survives;
* ``--random`` starts drawn by the density as in the paper: their central counts and energies;
* the fit's inverse at each published energy: the central count the published run's start must
  have had, and how many standard deviations of the binomial that is from its mean.

Writes ``data_out/liu_table_II_starts.{csv,json,png}``; runs are cached in
``data_out/table_runs/`` like the tables'.

Usage::

    nice python validation/liu_table_II_starts.py
    nice python validation/liu_table_II_starts.py --seeds 1 --random 5 --inner 1340 1400 1460
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from _table_runs import OUT, default_jobs, rho_liu_hexagon, run_cases  # noqa: E402
from liu_tables import PUBLISHED, STOP  # noqa: E402

BOX = 1.0
METHOD = ("plbfgs", {"memory": 20, "update_every": 10, "preconditioner": "hessian"})


def central_share() -> float:
    """The central square's share of Example 4's mass in the hexagon (adaptive quadrature)."""
    from scipy.integrate import dblquad

    def f(y, x):
        return float(rho_liu_hexagon(np.array([[x, y]]))[0])

    s3 = np.sqrt(3.0)
    centre = dblquad(f, -BOX, BOX, -BOX, BOX, epsabs=1e-13)[0]
    total = (dblquad(f, -1.0, 1.0, -s3, s3, epsabs=1e-13)[0]
             + 2.0 * dblquad(f, 1.0, 2.0, lambda x: -s3 * (2.0 - x),
                             lambda x: s3 * (2.0 - x), epsabs=1e-13)[0])
    return centre / total


def case(start: dict, seed: int) -> dict:
    label = "split" if start["kind"] == "split" else "random"
    return {"label": f"II-starts:{label}", "surface": "hexagon", "density": "liu_hexagon",
            "degree": 10, "start": start, "seed": seed, "method": METHOD[0],
            "options": METHOD[1], "stop": STOP, "count_box": BOX}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--inner", type=int, nargs="+",
                    default=[1300, 1340, 1360, 1380, 1400, 1420, 1440, 1480])
    ap.add_argument("--seeds", type=int, default=3, help="starts per central count")
    ap.add_argument("--random", type=int, default=20, help="starts drawn by the density")
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--jobs", type=int, default=default_jobs())
    ap.add_argument("--fresh", action="store_true")
    args = ap.parse_args(argv)
    split = [case({"kind": "split", "n": args.n, "inner": k, "box": BOX}, s)
             for k in args.inner for s in range(args.seeds)]
    rand = [case({"kind": "random", "n": args.n}, s) for s in range(args.random)]
    recs = run_cases("liu_II_starts", split + rand, jobs=args.jobs, fresh=args.fresh)
    rs, rr = recs[:len(split)], recs[len(split):]
    p = central_share()
    mean, sd = args.n * p, np.sqrt(args.n * p * (1 - p))
    moved = {"split": max(abs(r["inner_end"] - r["inner_start"]) for r in rs),
             "random": max((abs(r["inner_end"] - r["inner_start"]) for r in rr), default=0)}
    x = np.array([r["inner_start"] for r in rs], float)
    y = np.array([r["energy"] for r in rs])
    slope, icept = np.polyfit(x, y, 1)
    resid = y - (slope * x + icept)
    implied = {}
    for label, row in PUBLISHED["II"].items():
        k = (row["F"] - icept) / slope
        implied[label] = {"F": row["F"], "inner": float(k), "z": float((k - mean) / sd)}
    print(f"central share p = {p:.6f}: a start by the density has {mean:.1f} +- {sd:.1f} "
          f"central sites")
    print(f"largest change of the central count during a run: {moved['split']} sites "
          f"(fixed-count starts), {moved['random']} (random starts)")
    print(f"fit over the fixed-count starts: F = {icept:.4e} + {slope:.4e} * inner "
          f"({100 * slope / (slope * mean + icept):.3f} % per site at the mean); "
          f"residual sd {100 * np.std(resid) / np.mean(y):.2f} %")
    print(f"{'inner':>6s} {'F (mean of seeds)':>18s}")
    for k in args.inner:
        sel = x == k
        print(f"{k:6d} {np.mean(y[sel]):18.6e}")
    er = np.array([r["energy"] for r in rr])
    kr = np.array([r["inner_start"] for r in rr])
    if len(rr):
        print(f"random starts by the density ({len(rr)}): inner {kr.min()}-{kr.max()} "
              f"(mean {kr.mean():.1f}), F {er.min():.4e}-{er.max():.4e} (mean {er.mean():.4e}); "
              f"fit residual sd {100 * np.std(er - (slope * kr + icept)) / er.mean():.2f} %")
    print("published row: F, the central count its start must have had, z-score")
    for label, v in implied.items():
        print(f"  {label:17s} {v['F']:.5e} {v['inner']:7.1f} {v['z']:+5.2f}")
    table = {"share": p, "mean_inner": mean, "sd_inner": sd, "largest_count_change": moved,
             "fit": {"slope": slope, "intercept": icept,
                     "residual_rel_sd": float(np.std(resid) / np.mean(y))},
             "split": [{"inner": r["inner_start"], "seed": r["case"]["seed"],
                        "energy": r["energy"], "inner_end": r["inner_end"],
                        "evaluations": r["evaluations"]} for r in rs],
             "random": [{"inner": r["inner_start"], "seed": r["case"]["seed"],
                         "energy": r["energy"], "inner_end": r["inner_end"],
                         "evaluations": r["evaluations"]} for r in rr],
             "published_implied": implied}
    from sphcvt._io import atomic_path, atomic_write_bytes, atomic_write_json

    OUT.mkdir(exist_ok=True)
    atomic_write_json(OUT / "liu_table_II_starts.json", table)
    lines = ["kind,seed,inner_start,inner_end,energy,evaluations"]
    for kind, rows in (("split", table["split"]), ("random", table["random"])):
        lines += [f"{kind},{r['seed']},{r['inner']},{r['inner_end']},{r['energy']:.9e},"
                  f"{r['evaluations']}" for r in rows]
    atomic_write_bytes(OUT / "liu_table_II_starts.csv", ("\n".join(lines) + "\n").encode())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(x, y, "o", label="fixed central count (P-L-BFGS(20,10))")
    ax.plot(kr, er, "x", label="random starts by the density")
    t = np.linspace(min(x.min(), kr.min() if len(kr) else x.min()) - 10, x.max() + 10, 2)
    ax.plot(t, slope * t + icept, "k-", lw=0.7, label="fit")
    for label, v in implied.items():
        ax.axhline(v["F"], color="C3", lw=0.4)
    ax.axvspan(mean - sd, mean + sd, color="0.9", label="by-density start: mean ± 1 sd")
    ax.set_xlabel("sites in |x|, |y| < 1 at the start")
    ax.set_ylabel("final F")
    ax.set_title("Liu et al. Example 4: the start sets the energy (red: published rows)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(OUT / "liu_table_II_starts.png", suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    print("wrote", OUT / "liu_table_II_starts.json", OUT / "liu_table_II_starts.csv",
          OUT / "liu_table_II_starts.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
