"""``sphcvt section5 [--nmax 30] [--out data_out/]``: reproduce Section 5 (Figs. 5.1-5.3).

For n = nmin..nmax and each family, computes h and h(n+1) (exact and sampled), Λ (refined and
sampled), cond(G) and the scaled quadrature weights' extremes; writes ``section5.csv``,
``section5.json`` (rows, the paper's claims checked, the differences from the paper explained)
and ``fig5_1.png``, ``fig5_2.png``, ``fig5_3.png`` into ``--out``.

The CCVT-only sweep to n = 30 takes about 12 s on 2 cores; all families about 10 minutes (the
Λ-polished CCVTs and the other optimised families dominate).
"""

from __future__ import annotations

import argparse
import sys
import time


def register(sub: argparse._SubParsersAction) -> None:
    from ..interp.analysis import SWEEP_FAMILIES

    p = sub.add_parser(
        "section5", help="reproduce Section 5 of Du-Gunzburger-Ju 2003 (Figs. 5.1-5.3)",
        description="Mesh norms, Lebesgue constants, cond(G) and quadrature weights of CCVT "
        "points and comparison families for degrees nmin..nmax; CSV, JSON and PNG figures in "
        f"--out.  Families: {', '.join(SWEEP_FAMILIES)}.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--nmax", type=int, default=30, help="largest degree n")
    p.add_argument("--nmin", type=int, default=1, help="smallest degree n (>= 1)")
    p.add_argument("--out", default="data_out/", help="output folder")
    p.add_argument("--families", default=",".join(SWEEP_FAMILIES),
                   help="comma-separated families")
    p.add_argument("--samples", type=int, default=40_000,
                   help="sample points of the sampled mesh norm and Lebesgue constant")
    p.add_argument("--no-refine", action="store_true", help="skip the refined Lebesgue constants")
    p.add_argument("--seed", type=int, default=0, help="base random seed")
    p.add_argument("--method", default="auto",
                   help="CVT optimizer of the CCVT families (auto: lbfgs if available, else lloyd)")
    p.add_argument("--no-plots", action="store_true", help="write CSV and JSON only")
    p.add_argument("--save-points", action="store_true",
                   help="also save every point set as points/<family>_nNN.npy")
    p.add_argument("--quiet", action="store_true", help="no per-row log on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..errors import InputError
    from ..interp.analysis import SWEEP_FAMILIES, paper_claims, section5_sweep, write_section5
    from ._common import atomic_save_npy, print_json, progress_bar

    fams = tuple(f.strip() for f in args.families.split(",") if f.strip())
    bad = [f for f in fams if f not in SWEEP_FAMILIES]
    if bad or not fams:
        raise InputError(f"--families must be among {SWEEP_FAMILIES}, got {bad or fams}")
    if args.nmin < 1 or args.nmax < args.nmin:
        raise InputError(f"need 1 <= --nmin <= --nmax, got {args.nmin}, {args.nmax}")
    if args.samples < 1:
        raise InputError(f"--samples must be >= 1, got {args.samples}")
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    out = Path(args.out)
    n_rows = (args.nmax - args.nmin + 1) * len([f for f in fams if f != "icosahedral"])
    t0 = time.perf_counter()
    log = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    with progress_bar(n_rows, desc="section5") as bar:
        rows = section5_sweep(args.nmax, nmin=args.nmin, families=fams, samples=args.samples,
                              refine=not args.no_refine, seed=args.seed,
                              ccvt_method=args.method, keep_points=args.save_points,
                              progress=bar, log=log)
    seconds = time.perf_counter() - t0
    meta = {"nmin": args.nmin, "nmax": args.nmax, "families": list(fams),
            "samples": args.samples, "refine": not args.no_refine, "seed": args.seed,
            "method": args.method, "seconds": seconds}
    paths = write_section5(rows, out, meta=meta)
    if not args.no_plots:
        from ..plot.section5 import plot_section5

        paths += plot_section5(rows, out)
    if args.save_points:
        for r in rows:
            if "points" in r:
                p = out / "points" / f"{r['family']}_n{int(r['degree']):02d}.npy"
                atomic_save_npy(p, r["points"])
    print_json({"seconds": seconds, "rows": len(rows), "files": [str(p) for p in paths],
                "claims": paper_claims(rows)})
    return 0
