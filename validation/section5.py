"""Reproduce Section 5 of Du, Gunzburger & Ju (2003): Figs. 5.1-5.3 and the comparison families.

For n = 1..30 (``--nmax``): CCVT points (uniform density, L-BFGS or Lloyd from a random start)
and the comparison families -- the best of 4 CCVT starts, CCVTs polished by log det G and then by
the Lebesgue constant, Womersley's maximum-determinant sets (files), our own maximum-determinant
optimisation, minimum Coulomb energy, Fibonacci, uniform random, icosahedral (mesh norm only).
For each: h and h(n+1) (exact from the Voronoi vertices, and the paper's 40,000-sample estimate),
Λ (refined, and sampled), cond(G), the scaled weights' extremes.  Writes into
``data_out/section5/``: ``section5.csv``, ``section5.json``, ``fig5_1.png``, ``fig5_2.png``,
``fig5_3.png``, ``report.txt``, and the polished point sets ``points/<family>_nNN.npy``.

The report checks the paper's claims (published.json ``du_gunzburger_ju_2003.section_5``) and
the issue's goal (a CCVT-based family with Λ no worse than the max-det sets' at every n <= 30
and all weights positive), and explains where our numbers differ from the paper's figures.

Usage: ``python validation/section5.py [--nmax 30] [--families ccvt,maxdet_file,...] [--out DIR]``
(all families to n = 30: about 10 minutes on 2 shared cores (574 s measured), dominated by
the Λ polishing (~40% of it) and the other optimised families; ``--families ccvt,maxdet_file``
takes ~15 s).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


from sphcvt._io import atomic_save_npy, atomic_write_bytes
from sphcvt.interp.analysis import (DIFFERENCES_FROM_PAPER, SWEEP_FAMILIES, paper_claims,
                                    section5_sweep, write_section5)

PUBLISHED = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "published.json"


def _table(rows, key, fams, fmt="{:9.3f}"):
    ns = sorted({r["degree"] for r in rows if r["family"] != "icosahedral"})
    by = {(r["family"], r["degree"]): r for r in rows}
    head = "   n " + "".join(f"{f[:13]:>14}" for f in fams)
    lines = [head]
    for n in ns:
        cells = []
        for f in fams:
            r = by.get((f, n))
            cells.append(f"{fmt.format(r[key]):>14}" if r is not None else f"{'-':>14}")
        lines.append(f"{n:4d} " + "".join(cells))
    return "\n".join(lines)


def start_statistics(ns=(10, 16, 18), starts: int = 16, seed: int = 0) -> list[dict]:
    """How often a single CCVT (random start) satisfies the paper's weight claim, per n."""
    import warnings

    import numpy as np

    from sphcvt.errors import IllConditionedWarning
    from sphcvt.interp.gram import Interpolator
    from sphcvt.interp.lebesgue import lebesgue_constant
    from sphcvt.interp.pointsets import ccvt_points

    out = []
    for n in ns:
        k = (n + 1) ** 2
        conds, wmin, wmax, lam = [], [], [], []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            for child in np.random.default_rng([seed, n]).spawn(starts):
                pts = ccvt_points(k, child, tol=1e-5).points
                ip = Interpolator(pts, n)
                w = ip.solve(np.ones(k)) * k / (4 * np.pi)
                conds.append(ip.cond)
                wmin.append(w.min())
                wmax.append(w.max())
                lam.append(lebesgue_constant(pts, n, samples=10_000, refine=False,
                                             interpolator=ip).sampled)
        conds, wmin, wmax, lam = map(np.array, (conds, wmin, wmax, lam))
        band = (wmin >= 0.6) & (wmax <= 1.4)
        out.append({"degree": n, "starts": starts, "in_band": int(band.sum()),
                    "positive": int((wmin > 0).sum()),
                    "cond_median": float(np.median(conds)),
                    "cond_max_in_band": float(conds[band].max()) if band.any() else None,
                    "cond_min_out_of_band": float(conds[~band].min()) if (~band).any() else None,
                    "lebesgue_min": float(lam.min()), "lebesgue_median": float(np.median(lam)),
                    "lebesgue_max": float(lam.max()),
                    "corr_log_cond_log_lebesgue": float(np.corrcoef(np.log(conds),
                                                                    np.log(lam))[0, 1])})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nmax", type=int, default=30)
    ap.add_argument("--nmin", type=int, default=1)
    ap.add_argument("--families", default=",".join(SWEEP_FAMILIES))
    ap.add_argument("--samples", type=int, default=40_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "data_out"
                                         / "section5"))
    ap.add_argument("--report-only", action="store_true",
                    help="rebuild figures and report from an existing section5.json")
    ap.add_argument("--no-start-stats", action="store_true",
                    help="skip the statistics over 16 CCVT starts at n = 10, 16, 18")
    args = ap.parse_args(argv)
    fams = tuple(f for f in args.families.split(",") if f)
    out = Path(args.out)
    if args.report_only:
        doc = json.loads((out / "section5.json").read_text())
        rows, seconds = doc["rows"], doc["meta"].get("seconds", float("nan"))
        fams = tuple(doc["meta"].get("families", fams))
        args.nmax = doc["meta"].get("nmax", args.nmax)
        args.samples = doc["meta"].get("samples", args.samples)
    else:
        t0 = time.perf_counter()
        rows = section5_sweep(args.nmax, nmin=args.nmin, families=fams, samples=args.samples,
                              seed=args.seed, keep_points=True,
                              log=lambda s: print(s, file=sys.stderr, flush=True))
        seconds = time.perf_counter() - t0
        write_section5(rows, out, meta={"nmax": args.nmax, "families": list(fams),
                                        "samples": args.samples, "seed": args.seed,
                                        "seconds": seconds})
    try:
        from sphcvt.plot.section5 import plot_section5

        plot_section5(rows, out)
    except ImportError as exc:  # pragma: no cover
        print(f"no plots ({exc})", file=sys.stderr)
    for r in rows:
        if "points" in r and r["family"] in ("ccvt", "ccvt_selected", "ccvt_maxdet",
                                             "ccvt_lebesgue"):
            atomic_save_npy(out / "points" / f"{r['family']}_n{int(r['degree']):02d}.npy",
                            r["points"])

    claims = paper_claims(rows)
    by = {(r["family"], r["degree"]): r for r in rows}
    shown = [f for f in ("ccvt", "ccvt_selected", "ccvt_maxdet", "ccvt_lebesgue", "maxdet_file",
                         "maxdet", "coulomb", "fibonacci", "random") if f in fams]
    rep = []
    rep.append("Section 5 of Du, Gunzburger & Ju (2003) -- reproduction "
               f"(n = {args.nmin}..{args.nmax}, M = {args.samples} samples, seed {args.seed})")
    rep.append(f"total {seconds:.1f} s\n")
    if PUBLISHED.exists():
        pub = json.loads(PUBLISHED.read_text())["du_gunzburger_ju_2003"]["section_5"]
        rep.append("Paper's claims (published.json):")
        rep += [f"  - {c}" for c in pub["claims"]]
        rep.append("")
    rep.append("h (n+1), exact (Voronoi vertices):")
    rep.append(_table(rows, "h_np1", shown))
    rep.append("\nh (n+1), sampled (the paper's estimate):")
    rep.append(_table(rows, "h_np1_sampled", shown[:1] + [f for f in shown if f == "maxdet_file"]))
    rep.append("\nLebesgue constant, refined (local maximisation from the 40,000-sample peaks):")
    rep.append(_table(rows, "lebesgue", shown, "{:12.4g}"))
    rep.append("\nLebesgue constant, sampled (the paper's estimate):")
    rep.append(_table(rows, "lebesgue_sampled", shown, "{:12.4g}"))
    rep.append("\ncond(G):")
    rep.append(_table(rows, "cond", shown, "{:12.3g}"))
    rep.append("\nmin scaled weight w k/(4π):")
    rep.append(_table(rows, "w_min", shown, "{:10.3f}"))
    rep.append("\nmax scaled weight w k/(4π):")
    rep.append(_table(rows, "w_max", shown, "{:10.3f}"))
    rep.append("\nGeneration seconds (CCVT-based families include the CCVT they start from):")
    rep.append(_table(rows, "gen_seconds", shown, "{:9.2f}"))
    ico = [r for r in rows if r["family"] == "icosahedral"]
    if ico:
        rep.append("\nIcosahedral sets (k = 10*4^L + 2 is never (n+1)^2; mesh norm only):")
        rep += [f"  k = {r['k']:5d}: h sqrt(k) = {r['h_sqrtk']:.4f}" for r in ico]
    if "maxdet" in fams and "maxdet_file" in fams:
        rep.append("\nlog det G: ours (L-BFGS from a random start, a local maximum) "
                   "vs Womersley's:")
        for n in sorted({r["degree"] for r in rows if r["family"] == "maxdet"}):
            a, b = by.get(("maxdet", n)), by.get(("maxdet_file", n))
            if a and b:
                rep.append(f"  n = {n:2d}: {a['log_det']:12.4f} vs {b['log_det']:12.4f} "
                           f"(diff {a['log_det'] - b['log_det']:+.2e})")
    if not args.no_start_stats:
        stats = start_statistics()
        rep.append("\nSingle CCVTs (16 random starts each): the paper's weight claim is typical, "
                   "not universal; Λ follows cond(G):")
        for st in stats:
            rep.append(f"  n = {st['degree']}: {st['in_band']}/{st['starts']} in [0.6, 1.4], "
                       f"{st['positive']}/{st['starts']} all positive; median cond "
                       f"{st['cond_median']:.2g}; sampled Λ {st['lebesgue_min']:.3g} .. "
                       f"{st['lebesgue_max']:.3g} (median {st['lebesgue_median']:.3g}); "
                       f"corr(log cond, log Λ) = {st['corr_log_cond_log_lebesgue']:.2f}")
        atomic_write_bytes(out / "ccvt_start_statistics.json",
                           (json.dumps(stats, indent=1) + "\n").encode())
    rep.append("\nClaims checked:")
    rep.append(json.dumps(claims, indent=1))
    rep.append("\nWhere our numbers differ from the paper's figures, and why:")
    rep += [f"  - {d}" for d in DIFFERENCES_FROM_PAPER]
    cc = [r for r in rows if r["family"] == "ccvt"]
    if cc:
        bad = [r["degree"] for r in cc if r["cond"] > 1e4]
        rep.append(f"  - In this run the plain CCVT has cond(G) > 1e4 at n = {bad}; "
                   "Lebesgue constants there are large and weights can leave [0.6, 1.4].")
    if "coulomb" in fams:
        cr = [r for r in rows if r["family"] == "coulomb"]
        worst = max(cr, key=lambda r: r["lebesgue"])
        neg = [r["degree"] for r in cr if not r["weights_positive"]]
        rep.append(f"  - Minimum Coulomb energy points: worst Λ = {worst['lebesgue']:.3g} at "
                   f"n = {worst['degree']} (cond {worst['cond']:.2g}); negative weights at "
                   f"n = {neg}.")
        if worst["cond"] > 1e6:
            rep.append("    They are nearly singular for interpolation at some degrees (Λ "
                       "explodes there), which is why the paper, after Sloan & Womersley, "
                       "dismisses them.")
        else:
            rep.append("    No near-singularity was seen in this range.")
    def points_of(family, n):
        r = by.get((family, n))
        if r is not None and "points" in r:
            return np.asarray(r["points"])
        f = out / "points" / f"{family}_n{n:02d}.npy"
        return np.load(f) if f.exists() else None

    if "ccvt" in fams and "ccvt_lebesgue" in fams:
        moves = []
        for n in sorted({r["degree"] for r in rows if r["family"] == "ccvt_lebesgue"}):
            a, b = points_of("ccvt", n), points_of("ccvt_lebesgue", n)
            if a is None or b is None:
                continue
            d = np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1, 1))
            moves.append(d / np.sqrt(4 * np.pi / len(d)))
        if moves:
            mx = max(float(m.max()) for m in moves)
            mean = float(np.mean([m.mean() for m in moves]))
            rep.append(f"  - Polishing moves the CCVT points by {100 * mean:.0f}% of the mean "
                       f"spacing sqrt(4π/k) on average (at most {100 * mx:.0f}%).")
    if ("ccvt_lebesgue", args.nmax) in by and ("maxdet_file", args.nmax) in by:
        a, b = by[("ccvt_lebesgue", args.nmax)], by[("maxdet_file", args.nmax)]
        rep.append(f"  - Goal: at n = {args.nmax} the Λ-polished CCVT has Λ = {a['lebesgue']:.2f} "
                   f"vs {b['lebesgue']:.2f} for the max-det set (0.7 n + 1.8 = "
                   f"{0.7 * args.nmax + 1.8:.1f}).")
    text = "\n".join(rep) + "\n"
    atomic_write_bytes(out / "report.txt", text.encode())
    print(text)
    ok = all(claims.get(f, {}).get("lebesgue_no_worse_than_maxdet_all_n", True) is not False
             and claims.get(f, {}).get("all_weights_positive", True)
             for f in ("ccvt_lebesgue",) if f in fams)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
