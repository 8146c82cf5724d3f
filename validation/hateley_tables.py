"""Hateley, Wei & Chen (2015), Tables 1-6: the graph-Laplacian preconditioner and the two-grid
method, in one dimension (Tables 1-2) and in planar polygons (Tables 3-6).

Stopping rule of the paper: ``||D^{-1} ∇E|| < 1e-6`` with D = diag(cell masses) (criterion
``grad_scaled``; Lloyd capped at 1000 iterations).  In the 2-D tables their quasi-Newton
rows' ``||F|| / ||D^{-1} F||`` columns are in the ratio ``sqrt(m)``, not ``m``: the quantity
tabulated and stopped on there is ``||D^{-1/2} ∇E||`` (criterion ``grad_sqrt_scaled``, the
default of Tables 3-6 here; ``--criterion grad_scaled`` runs the rule as labelled).  Energies
are the unnormalised ``E = Σ ∫_{V_i} ρ |x - z_i|^2`` of their eq. (2).

Tables 1-2 (``sphcvt.Interval``): ρ = exp(-10 x^2) on (-1, 1) and 6 x^2 exp(-2 x^3) on (0, 2);
the paper's two-grid start (§4.1): Lloyd from 32 equally spaced generators until
``||D^{-1} ∇E|| < 1e-4``, then successive uniform refinements (``Interval.refine``: n -> 2n)
to 2^L generators, L = 7..16, then the quasi-Newton iteration with the graph Laplacian of
eq. (10) on the fine grid.  Rows: ``P-L-BFGS(7,1)`` (``plbfgs(memory=7, update_every=1)``,
the Laplacian rebuilt every iteration and solved exactly), ``qN(A)`` (the paper's plain
quasi-Newton step ``A δz = -F`` with a line search: ``plbfgs(memory=0, update_every=1)``) and
``Newton`` (the exact tridiagonal Hessian, eq. 9).  Deterministic: one run per level.

Tables 3-5 (2,000 generators, random by the density, ``--runs`` starts, the paper 20): the
octagon of circumradius 2 with ρ = 1, the hexagon of circumradius 2 with Liu et al.'s density,
the square (-1, 1)^2 with ρ = exp(-10 |x^2 + y^2 - 1|).  Rows: Lloyd, LBFGS(7) (``lbfgs``,
``H_0 = γ I``), PLBFGS(7) (``plbfgs(memory=7, update_every=1)``: eq. (8)'s Laplacian ``A_k``
at every iteration), NLCG (``pnlcg(preconditioner="none")``), PNLCG (``pnlcg`` with ``A_k``);
both start every line search from the paper's ``α⁰ = F^T A^{-1} F / |p^T H p|`` with the exact
Hessian (§2.4; ``initial_step="hessian"``, strong Wolfe with ``c2 = 0.9``).  The Laplacian
is solved by IC(0), the paper's incomplete Cholesky (§3), in the PLBFGS and PNLCG rows
(``--solver amg`` for sphcvt's default).

Table 6 (the two-grid method, §6): Liu's density in the hexagon; 2,000 random generators
optimised to 1e-4 under the 2-D rule (``--criterion``, default ``||D^{-1/2} ∇E||``), refined
(``Polygon.refine``: about 4x, boundary-aware) and optimised to 1e-6 on the fine grid, with the
same method on both (``multilevel`` with ``levels=1``); "single": a random start with the fine
grid's count, optimised directly.

Writes ``data_out/hateley_tables.{csv,json,png}``; finished runs are cached in
``data_out/table_runs/`` (re-running resumes).

Usage::

    nice python validation/hateley_tables.py                       # every table, 20 runs
    nice python validation/hateley_tables.py --tables 1 2          # the 1-D tables only
    nice python validation/hateley_tables.py --tables 3 --runs 5 --lloyd-runs 2
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from _table_runs import OUT, default_jobs, run_cases, summary_row, write_outputs  # noqa: E402

from sphcvt.optimize._descent import check_wolfe  # noqa: E402
from sphcvt.optimize.nlcg import BETAS  # noqa: E402
from sphcvt.optimize.preconditioners import SOLVERS  # noqa: E402

LEVELS = list(range(7, 17))

#: published numbers (Hateley, Wei & Chen 2015): iterations and energies of Tables 1-2 per
#: level L; Tables 3-5 averages of 20 runs (Iter, nFeval, E, ||D^-1 F||); Table 6 averages
PUBLISHED = {
    "1": {"iters": [10, 10, 11, 12, 13, 14, 15, 15, 16, 17],
          "E": [1.3264e-04, 3.3677e-05, 8.4849e-06, 2.1295e-06, 5.3341e-07, 1.3348e-07,
                3.3387e-08, 8.3489e-09, 2.0875e-09, 5.2190e-10],
          "grad_scaled": [1.3307e-07, 2.2935e-07, 7.3432e-08, 3.2315e-08, 1.5651e-08,
                          7.7409e-09, 3.8520e-09, 6.6885e-07, 3.3436e-07, 1.6716e-07]},
    "2": {"iters": [12, 12, 13, 14, 15, 16, 17, 17, 18, 19],
          "E": [1.0288e-05, 2.5822e-06, 6.4680e-07, 1.6186e-07, 4.0484e-08, 1.0124e-08,
                2.5312e-09, 6.3284e-10, 1.5821e-10, 3.9554e-11],
          "grad_scaled": [4.9381e-08, 7.5461e-07, 3.7076e-07, 1.8329e-07, 9.1485e-08,
                          4.5549e-08, 2.2802e-08, 7.1679e-07, 3.5830e-07, 1.7918e-07]},
    "3": {"Lloyd": {"iters": 1000, "nfeval": 1000, "E": 1.0378e-2, "grad_scaled": 1.6852e-3},
          "LBFGS(7)": {"iters": 373.60, "nfeval": 395.45, "E": 1.0362e-2,
                       "grad_scaled": 9.1543e-7},
          "PLBFGS(7)": {"iters": 286.75, "nfeval": 315.10, "E": 1.0366e-2,
                        "grad_scaled": 9.2603e-7},
          "NLCG": {"iters": 363.10, "nfeval": 374.70, "E": 1.0365e-2, "grad_scaled": 9.6693e-7},
          "PNLCG": {"iters": 219.85, "nfeval": 240.70, "E": 1.0366e-2,
                    "grad_scaled": 9.2846e-7}},
    "4": {"Lloyd": {"iters": 1000, "nfeval": 1000, "E": 1.7066e-4, "grad_scaled": 3.3112e-3},
          "LBFGS(7)": {"iters": 530.80, "nfeval": 554.15, "E": 1.7024e-4,
                       "grad_scaled": 9.4883e-7},
          "PLBFGS(7)": {"iters": 230.90, "nfeval": 252.95, "E": 1.6423e-4,
                        "grad_scaled": 8.9680e-7},
          "NLCG": {"iters": 442.25, "nfeval": 443.85, "E": 1.7027e-4, "grad_scaled": 9.8116e-7},
          "PNLCG": {"iters": 170.90, "nfeval": 176.60, "E": 1.6939e-4,
                    "grad_scaled": 9.2365e-7}},
    "5": {"Lloyd": {"iters": 1000, "nfeval": 1000, "E": 7.4696e-5, "grad_scaled": 9.6136e-4},
          "LBFGS(7)": {"iters": 579.45, "nfeval": 614.15, "E": 7.4559e-5,
                       "grad_scaled": 9.7465e-7},
          "PLBFGS(7)": {"iters": 245.75, "nfeval": 291.80, "E": 7.4572e-5,
                        "grad_scaled": 9.1869e-7},
          "NLCG": {"iters": 504.70, "nfeval": 508.45, "E": 7.4565e-5, "grad_scaled": 9.7608e-7},
          "PNLCG": {"iters": 178.35, "nfeval": 192.90, "E": 7.4548e-5,
                    "grad_scaled": 9.1381e-7}},
    "6": {"Lloyd two-grid coarse": {"nfeval": 1000, "E": 9.9331e-5},
          "Lloyd two-grid fine": {"nfeval": 1000, "E": 3.8728e-5},
          "Lloyd single": {"nfeval": 1000, "E": 3.9421e-5},
          "PLBFGS(7) two-grid coarse": {"nfeval": 46.55, "E": 1.4347e-4},
          "PLBFGS(7) two-grid fine": {"nfeval": 213.45, "E": 3.4767e-5},
          "PLBFGS(7) single": {"nfeval": 285.65, "E": 3.6781e-5},
          "PNLCG two-grid coarse": {"nfeval": 68.85, "E": 4.2861e-5},
          "PNLCG two-grid fine": {"nfeval": 168.60, "E": 3.6463e-5},
          "PNLCG single": {"nfeval": 252.25, "E": 3.7439e-5}},
}

STOP = {"tol": 1e-6, "criterion": "grad_scaled", "max_evals": 5000}
#: the 2-D tables (3-6): the quantity their quasi-Newton rows stop on (and tabulate as
#: ||D^-1 F||) is ||D^-1/2 F||: their ||F|| / ||D^-1 F|| columns are in the ratio sqrt(m)
#: (0.0752 in Table 3, where every m ~ 5.65e-3), their Lloyd rows' in the ratio m (see
#: sphcvt.optimize.result.grad_sqrt_scaled); --criterion grad_scaled runs the rule as labelled
STOP_2D = {"tol": 1e-6, "criterion": "grad_sqrt_scaled", "max_evals": 5000}
LLOYD_STOP = {"tol": 1e-6, "criterion": "grad_scaled", "max_iter": 1000, "max_evals": 5000}

ONE_D = {"1": ("interval(-1,1)", "gauss_1d"), "2": ("interval(0,2)", "weibull_1d")}
ONE_D_METHODS = {"P-L-BFGS(7,1)": ("plbfgs", {"memory": 7, "update_every": 1,
                                             "solver": "splu"}),
                 "qN(A)": ("plbfgs", {"memory": 0, "update_every": 1, "solver": "splu"}),
                 "Newton": ("newton", {})}
#: Gauss-Legendre degree of the 1-D moments: 7 points (the paper's 3 points, degree 5, leave
#: the tail cells' centroids off by more than the tolerance: our line searches then stall)
ONE_D_DEGREE = 12

TWO_D = {"3": ("octagon", "const", None), "4": ("hexagon", "liu_hexagon", 10),
         "5": ("square", "ring", 12)}
TWO_D_METHODS = {"Lloyd": ("lloyd", {}),
                 "LBFGS(7)": ("lbfgs", {"memory": 7, "h0": "scalar"}),
                 "PLBFGS(7)": ("plbfgs", {"memory": 7, "update_every": 1}),
                 "NLCG": ("pnlcg", {"preconditioner": "none", "initial_step": "hessian"}),
                 "PNLCG": ("pnlcg", {"preconditioner": "laplacian", "update_every": 1,
                                     "initial_step": "hessian"})}


def one_d_cases(table: str, methods) -> list[dict]:
    surf, dens = ONE_D[table]
    return [{"label": f"{table}:{label}:L{L}", "surface": surf, "density": dens,
             "degree": ONE_D_DEGREE, "seed": 0,
             "start": {"kind": "two_grid_1d", "coarse": 32, "coarse_tol": 1e-4, "n": 2**L},
             "method": ONE_D_METHODS[label][0], "options": ONE_D_METHODS[label][1],
             "stop": STOP} for label in methods for L in LEVELS]


#: Table 5's density has a kink along the unit circle: triangle rules on the cells it crosses
#: converge slowly, the quadrature's energy and gradient disagree near 1e-6 and strict Wolfe
#: line searches stall (LBFGS(7) used its 5000 evaluations at ||D^-1 F|| = 2e-4); Hager &
#: Zhang's approximate Wolfe conditions with ε = 1e-6 (``energy_tol``) tolerate it
EXTRA_OPTIONS = {"5": {"energy_tol": 1e-6}}


#: conjugacy rule and Wolfe c2 of the NLCG and PNLCG rows (``--nlcg-beta``, ``--nlcg-c2``):
#: sphcvt's defaults, PR+ and c2 = 0.9 with the Hessian's initial step.  The paper ran
#: Overton's NLCG package (§5); read as defaulting to PR bounded by FR ("prfr") with
#: c2 = 0.49, those settings gave (seeds 0-7, mean evaluations, prfr/0.49 vs the defaults)
#: NLCG 463 vs 367 in Table 3 (published 374.7) and 493 vs 536 in Table 4 (443.9) -- better in
#: one table, worse in the other --, PNLCG with IC(0) 324 vs 288 in Table 3 (240.7) and 214 vs
#: 212 in Table 4 (176.6) -- no better in either: not the default.  PR+ with c2 = 0.49 and IC(0):
#: PNLCG 347 / 255 / 280 in Tables 3 / 4 / 5 (against 288 / 212 / 257 with c2 = 0.9)
NLCG_BETA = {"beta": "pr+", "c2": None, "initial_step": "hessian"}

#: inner solve of the graph Laplacian in the PLBFGS and PNLCG rows (``--solver``): the paper
#: "report[s] results using an incomplete Cholesky factorization" (§3), i.e. MATLAB's ichol,
#: zero fill in natural order (``solver="ic0"``, the default here); "amg" is sphcvt's default.
#: Measured (seeds 0-7, mean evaluations, IC(0) vs one AMG V-cycle; published): PNLCG Table 3
#: 288 vs 260 (240.7), Table 4 212 vs 300 (176.6), Table 5 257 vs 306 (192.9); PLBFGS(7)
#: Table 3 361 (seeds 0-19) vs 317 (seeds 0-7; 315.1)
LAPLACIAN_SOLVER = {"solver": "ic0"}


def _row_options(method: str, options: dict) -> tuple[dict, str]:
    """A 2-D row's options with the Laplacian solver and the NLCG settings chosen, and the
    suffix of its label naming those that differ from this script's defaults (rows of other
    settings are kept apart in the merged outputs)."""
    out = dict(options)
    tags = []
    if method in ("plbfgs", "pnlcg") and out.get("preconditioner", "laplacian") == "laplacian":
        out["solver"] = LAPLACIAN_SOLVER["solver"]
        if out["solver"] != "ic0":
            tags.append(out["solver"])
    if method == "pnlcg":
        if NLCG_BETA["beta"] != "pr+":
            out["beta"] = NLCG_BETA["beta"]
            tags.append(out["beta"])
        if NLCG_BETA["initial_step"] != "hessian":   # --nlcg-initial-step
            out["initial_step"] = NLCG_BETA["initial_step"]
            tags.append(out["initial_step"])
        if NLCG_BETA["c2"] is not None:
            out["c2"] = NLCG_BETA["c2"]
            tags.append(f"c2={out['c2']:g}")
    return out, (f" [{', '.join(tags)}]" if tags else "")


def two_d_cases(table: str, methods, runs: int, lloyd_runs: int, n: int) -> list[dict]:
    surf, dens, degree = TWO_D[table]
    out = []
    for label in methods:
        method, options = TWO_D_METHODS[label]
        if label != "Lloyd":
            options = {**options, **EXTRA_OPTIONS.get(table, {})}
        options, tag = _row_options(method, options)
        row = label + tag
        k = lloyd_runs if label == "Lloyd" else runs
        out += [{"label": f"{table}:{row}", "surface": surf, "density": dens,
                 "degree": degree, "start": {"kind": "random", "n": n}, "seed": seed,
                 "method": method, "options": options,
                 "stop": LLOYD_STOP if label == "Lloyd" else STOP_2D} for seed in range(k)]
    return out


def table6_cases(runs: int, lloyd_runs: int, n: int) -> list[dict]:
    out = []
    for label, method, options in (("PLBFGS(7)", "plbfgs", {"memory": 7, "update_every": 1}),
                                   ("PNLCG", "pnlcg", {"update_every": 1, "initial_step": "hessian"}),
                                   ("Lloyd", "lloyd", {})):
        k = lloyd_runs if label == "Lloyd" else runs
        stop = dict(STOP_2D)
        options, tag = _row_options(method, options)
        mo = {"levels": 1, "optimizer": method, "coarse_tol": 1e-4,
              "optimizer_options": options}
        if label == "Lloyd":
            stop.update(max_iter=1000, max_evals=2001)
            mo.update(coarse_max_evals=1001)
        out += [{"label": f"6:{label}{tag}:two-grid", "surface": "hexagon", "density": "liu_hexagon",
                 "degree": 10, "start": {"kind": "random", "n": n}, "seed": seed,
                 "method": "multilevel", "options": mo, "stop": stop} for seed in range(k)]
    return out


def table6_single(two_grid: list[dict]) -> list[dict]:
    """For every two-grid run a single-grid run of the same method with its fine count
    (another random start, seed + 1000)."""
    out = []
    for rec in two_grid:
        c = rec["case"]
        label = c["label"].split(":")[1]
        o = c["options"]
        stop = dict(STOP_2D)
        if label == "Lloyd":
            stop.update(max_iter=1000)
        out.append({"label": f"6:{label}:single", "surface": c["surface"],
                    "density": c["density"], "degree": c["degree"],
                    "start": {"kind": "random", "n": rec["n"]}, "seed": c["seed"] + 1000,
                    "method": o["optimizer"], "options": o["optimizer_options"],
                    "stop": stop})
    return out


def summarize_1d(table: str, recs: list[dict]) -> dict:
    pub = PUBLISHED[table]
    rows = []
    by = {}
    for r in recs:
        _, label, lev = r["case"]["label"].split(":")
        by.setdefault(int(lev[1:]), {})[label] = r
    for L in sorted(by):
        k = LEVELS.index(L)
        row = {"L": L, "n": 2**L, "published_iters": pub["iters"][k],
               "published_E": pub["E"][k], "published_grad_scaled": pub["grad_scaled"][k]}
        for label, r in by[L].items():
            row[f"{label} iterations"] = r["iterations"]
            row[f"{label} evaluations"] = r["evaluations"]
            row[f"{label} energy"] = r["energy"]
            row[f"{label} grad_scaled"] = r["grad_scaled"]
            row[f"{label} converged"] = r["converged"]
        e = next(iter(by[L].values()))["energy"]
        row["energy_ratio_published_over_ours"] = pub["E"][k] / e
        row["panter_dite"] = panter_dite(table, 2**L)
        rows.append(row)
    return {"problem": "{} with rho = {}".format(*ONE_D[table]), "rows": rows}


def panter_dite(table: str, n: int) -> float:
    """The asymptotic 1-D optimal quantiser energy ``(∫ ρ^{1/3})^3 / (12 n^2)`` (Panter &
    Dite 1951; an independent check of our energies' normalisation)."""
    from scipy.integrate import quad

    from _table_runs import DENSITIES, surface

    s = surface(ONE_D[table][0])
    rho = DENSITIES[ONE_D[table][1]]
    c = quad(lambda x: rho(np.array([[x]]))[0] ** (1.0 / 3.0), s.a, s.b, limit=200)[0]
    return c**3 / (12.0 * n * n)


def summarize_2d(table: str, recs: list[dict]) -> dict:
    by = {}
    for r in recs:
        by.setdefault(r["case"]["label"].split(":", 1)[1], []).append(r)
    rows = [summary_row(label, rs, PUBLISHED[table].get(label.split(" [")[0]))
            for label, rs in by.items()]
    surf, dens, _ = TWO_D.get(table, ("hexagon", "liu_hexagon", 10))
    return {"problem": f"{surf}, rho = {dens}", "rows": rows}


def summarize_6(two: list[dict], single: list[dict]) -> dict:
    rows = []
    by = {}
    for r in two:
        by.setdefault(r["case"]["label"].split(":")[1], []).append(r)
    sby = {}
    for r in single:
        sby.setdefault(r["case"]["label"].split(":")[1], []).append(r)
    for label, rs in by.items():
        base = label.split(" [")[0]  # the published row of a run with other settings
        coarse = [{"evaluations": r["levels"][0]["evaluations"],
                   "iterations": r["levels"][0]["iterations"],
                   "energy": r["levels"][0]["energy"], "n": r["levels"][0]["n"]} for r in rs]
        fine = [{"evaluations": r["levels"][1]["evaluations"],
                 "iterations": r["levels"][1]["iterations"],
                 "energy": r["levels"][1]["energy"], "n": r["n"],
                 "start_energy": r["levels"][1]["start_energy"]} for r in rs]
        for name, part in (("two-grid coarse", coarse), ("two-grid fine", fine)):
            pub = PUBLISHED["6"].get(f"{base} {name}", {})
            row = {"method": f"{label} {name}", "runs": len(part),
                   "n": float(np.mean([p["n"] for p in part])),
                   "iterations": float(np.mean([p["iterations"] for p in part])),
                   "evaluations": float(np.mean([p["evaluations"] for p in part])),
                   "energy": float(np.mean([p["energy"] for p in part])),
                   "published_nfeval": pub.get("nfeval"), "published_E": pub.get("E")}
            if name == "two-grid fine":
                row["energy_after_refinement"] = float(np.mean([p["start_energy"]
                                                                for p in part]))
            _compare_6(row, pub)
            rows.append(row)
        srs = sby.get(label, [])
        if srs:
            row = summary_row(f"{label} single", srs, None)
            pub = PUBLISHED["6"].get(f"{base} single", {})
            row.update(n=float(np.mean([r["n"] for r in srs])),
                       published_nfeval=pub.get("nfeval"), published_E=pub.get("E"))
            _compare_6(row, pub)
            rows.append(row)
    return {"problem": "hexagon, rho = liu_hexagon, coarse 2000 -> fine", "rows": rows}


#: Table 6's mean fine-grid count (their refinement; ours gives 4n + 3 = 8003 from 2000)
TABLE_6_FINE_N = 7895


def _compare_6(row: dict, pub: dict) -> None:
    """Ratios of a Table 6 row to the published one.  Their "nFeval" column adds up to the
    iteration counts of their text (§6: PLBFGS(7) 260 = 46.55 + 213.45, PNLCG 238 = 68.85 +
    168.60), so ``iterations_ratio`` is against it too.  The fine energies scale as 1/n:
    ``energy_at_published_n`` is ours times ``n / 7895`` (coarse rows: n = 2000 on both)."""
    if not pub:
        return
    row["evaluations_ratio"] = row["evaluations"] / pub["nfeval"]
    row["iterations_ratio"] = row["iterations"] / pub["nfeval"]
    row["energy_rel_diff"] = row["energy"] / pub["E"] - 1.0
    n_pub = 2000 if row["method"].endswith("coarse") else TABLE_6_FINE_N
    row["energy_at_published_n"] = row["energy"] * row["n"] / n_pub
    row["energy_at_published_n_rel_diff"] = row["energy_at_published_n"] / pub["E"] - 1.0


def print_table(t: str, tab: dict) -> None:
    print(f"\nTable {t} ({tab['problem']})")
    rows = tab["rows"]
    if t in ("1", "2"):
        labels = [k[:-len(" iterations")] for k in rows[0] if k.endswith(" iterations")]
        print(f"{'L':>3s} {'pub it':>6s} " + " ".join(f"{lab[:13]:>13s}" for lab in labels)
              + f" {'E (ours)':>11s} {'E (pub)':>11s} {'pub/ours':>8s} {'Panter-Dite':>11s}")
        for r in rows:
            e = r[f"{labels[0]} energy"]
            print(f"{r['L']:3d} {r['published_iters']:6d} "
                  + " ".join(f"{r[f'{lab} iterations']:6d}/{r[f'{lab} evaluations']:<6d}"
                             for lab in labels)
                  + f" {e:11.5e} {r['published_E']:11.5e} "
                  f"{r['energy_ratio_published_over_ours']:8.3f} {r['panter_dite']:11.5e}")
        return
    print(f"{'method':26s} {'runs':>4s} {'iters':>7s} {'(pub)':>7s} {'nFeval':>7s} "
          f"{'(pub)':>7s} {'ratio':>6s} {'E':>11s} {'(pub)':>11s} {'dE %':>7s} "
          f"{'||D^-1 F||':>10s} {'||D^-½ F||':>10s}")
    if t == "6":
        print(f"(Table 6: the published column is nFeval = their iterations; "
              f"E at n = {TABLE_6_FINE_N}: ours times n / {TABLE_6_FINE_N})")
    for r in rows:
        pit = r.get("published_iters") or np.nan
        pnf = r.get("published_nfeval") or np.nan
        pe = r.get("published_E") or np.nan
        print(f"{r['method']:26s} {r['runs']:4d} {r['iterations']:7.1f} {pit:7.1f} "
              f"{r['evaluations']:7.1f} {pnf:7.1f} {r.get('evaluations_ratio', np.nan):6.2f} "
              f"{r['energy']:11.5e} {pe:11.5e} {100 * r.get('energy_rel_diff', np.nan):7.2f} "
              f"{r.get('grad_scaled', np.nan):10.3e} "
              f"{r.get('grad_sqrt_scaled') or np.nan:10.3e}"
              + (f"  n {r['n']:.0f}, it/pub {r.get('iterations_ratio', np.nan):.2f}, "
                 f"E at n_pub {100 * r.get('energy_at_published_n_rel_diff', np.nan):+.2f} %"
                 if t == "6" else ""))


def plot(tables: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(tables)
    fig, axes = plt.subplots(1, len(keys), figsize=(4.6 * len(keys), 4.2), squeeze=False)
    for ax, t in zip(axes[0], keys):
        rows = tables[t]["rows"]
        if t in ("1", "2"):
            L = [r["L"] for r in rows]
            ax.plot(L, [r["published_iters"] for r in rows], "ko-", label="published")
            for lab in [k[:-len(" iterations")] for k in rows[0] if k.endswith(" iterations")]:
                ax.plot(L, [r[f"{lab} iterations"] for r in rows], "s-", label=lab)
            ax.set_xlabel("level L (2^L generators)")
            ax.set_ylabel("iterations on the fine grid")
            ax.set_yscale("log")
        else:
            x = np.arange(len(rows))
            ax.bar(x - 0.2, [r["evaluations"] for r in rows], 0.4, label="sphcvt (mean)")
            ax.bar(x + 0.2, [r.get("published_nfeval") or np.nan for r in rows], 0.4,
                   label="published")
            ax.set_xticks(x, [r["method"] for r in rows], rotation=60, fontsize=7)
            ax.set_ylabel("nFeval")
        ax.set_title(f"Table {t}", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    from sphcvt._io import atomic_path

    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tables", nargs="+", default=["1", "2", "3", "4", "5", "6"],
                    choices=["1", "2", "3", "4", "5", "6"])
    ap.add_argument("--runs", type=int, default=20, help="random starts per 2-D row")
    ap.add_argument("--lloyd-runs", type=int, default=None, help="starts for Lloyd rows")
    ap.add_argument("--levels", type=int, nargs="+", default=LEVELS, help="1-D levels L")
    ap.add_argument("--n", type=int, default=2000, help="2-D generators (the paper: 2000)")
    ap.add_argument("--methods", nargs="+", default=None,
                    help="restrict the rows (labels as printed)")
    ap.add_argument("--jobs", type=int, default=default_jobs())
    ap.add_argument("--fresh", action="store_true")
    ap.add_argument("--criterion", default=STOP_2D["criterion"],
                    choices=["grad_sqrt_scaled", "grad_scaled"],
                    help="stopping rule of the 2-D tables (default: the one their columns "
                         "imply, ||D^-1/2 F|| < 1e-6; grad_scaled: ||D^-1 F|| as labelled)")
    ap.add_argument("--nlcg-beta", default=NLCG_BETA["beta"],
                    choices=list(BETAS),
                    help="conjugacy rule of the NLCG and PNLCG rows of Tables 3-6 (prfr: PR "
                         "bounded by FR)")
    ap.add_argument("--nlcg-initial-step", choices=("hessian", "quadratic"),
                    default=NLCG_BETA["initial_step"],
                    help="first trial step of the NLCG and PNLCG rows: the paper's "
                    "F'A^-1 F / |p'Hp| (default) or the quadratic model's -g'p / p'Hp")
    ap.add_argument("--nlcg-c2", type=float, default=NLCG_BETA["c2"],
                    help="strong-Wolfe c2 of the NLCG and PNLCG rows (default: pnlcg's)")
    ap.add_argument("--solver", default=LAPLACIAN_SOLVER["solver"],
                    choices=list(SOLVERS),
                    help="inner solve of the graph Laplacian in the PLBFGS and PNLCG rows "
                         "(default: the paper's incomplete Cholesky, IC(0))")
    args = ap.parse_args(argv)
    if args.nlcg_c2 is not None:   # before any table runs (pnlcg's own c1 = 1e-4)
        try:
            check_wolfe(1e-4, args.nlcg_c2)
        except ValueError as exc:
            ap.error(f"--nlcg-c2: {exc}")
    STOP_2D["criterion"] = args.criterion
    NLCG_BETA.update(beta=args.nlcg_beta, c2=args.nlcg_c2,
                     initial_step=args.nlcg_initial_step)
    LAPLACIAN_SOLVER["solver"] = args.solver
    LEVELS[:] = [L for L in LEVELS if L in args.levels]
    lloyd_runs = args.lloyd_runs or args.runs
    tables = {}
    for t in args.tables:
        if t in ("1", "2"):
            methods = [m for m in ONE_D_METHODS if args.methods is None or m in args.methods]
            recs = run_cases(f"hateley_{t}", one_d_cases(t, methods), jobs=args.jobs,
                             fresh=args.fresh)
            tables[t] = summarize_1d(t, recs)
        elif t in ("3", "4", "5"):
            methods = [m for m in TWO_D_METHODS if args.methods is None or m in args.methods]
            recs = run_cases(f"hateley_{t}", two_d_cases(t, methods, args.runs, lloyd_runs,
                                                         args.n),
                             jobs=args.jobs, fresh=args.fresh)
            tables[t] = summarize_2d(t, recs)
        else:
            cs = [c for c in table6_cases(args.runs, lloyd_runs, args.n)
                  if args.methods is None
                  or c["label"].split(":")[1].split(" [")[0] in args.methods]
            two = run_cases("hateley_6", cs, jobs=args.jobs, fresh=args.fresh)
            single = run_cases("hateley_6_single", table6_single(two), jobs=args.jobs,
                               fresh=args.fresh)
            tables[t] = summarize_6(two, single)
        if t not in ("1", "2"):  # kept with the table: merged outputs may mix runs
            tables[t]["settings"] = {"criterion": STOP_2D["criterion"], **NLCG_BETA,
                                     "laplacian_solver": LAPLACIAN_SOLVER["solver"]}
        print_table(t, tables[t])
    meta = {"paper": "Hateley, Wei & Chen 2015, J. Sci. Comput. 63, 185-212",
            "stop": STOP, "stop_2d": STOP_2D, "nlcg": dict(NLCG_BETA),
            "laplacian_solver": LAPLACIAN_SOLVER["solver"], "runs": args.runs,
            "lloyd_runs": lloyd_runs, "n": args.n,
            "one_d_degree": ONE_D_DEGREE}
    paths, merged = write_outputs("hateley_tables", tables, meta)
    plot(dict(sorted(merged.items())), OUT / "hateley_tables.png")
    print("\nwrote", *[str(p) for p in paths], OUT / "hateley_tables.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
