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

from ._common import add_force_argument, add_parser, check_int, check_output
from ._dask import add_dask_arguments, check_dask_arguments, dask_client

#: largest degree of the sweep (k = 10,201 nodes; the paper goes to 30)
MAX_NMAX = 100
#: largest number of sample points accepted by --samples
MAX_SAMPLES = 10_000_000

#: the families of :data:`sphcvt.interp.analysis.SWEEP_FAMILIES`, in that order (registration
#: must not import the analysis module; a test checks that the two agree)
FAMILIES = ("ccvt", "ccvt_selected", "ccvt_maxdet", "ccvt_lebesgue", "maxdet_file", "maxdet",
            "coulomb", "fibonacci", "random", "icosahedral")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_parser(
        sub, "section5", help="reproduce Section 5 of Du-Gunzburger-Ju 2003 (Figs. 5.1-5.3)",
        description="Mesh norms, Lebesgue constants, cond(G) and quadrature weights of CCVT "
        "points and comparison families for degrees nmin..nmax; section5.csv, section5.json "
        "and the figures fig5_1.png, fig5_2.png, fig5_3.png in --out.  The CCVT-only sweep to "
        "n = 30 takes about 12 s on 2 cores, all families about 10 minutes.",
        example=["sphcvt section5 --nmax 30 --families ccvt,fibonacci --out data_out/",
                 "sphcvt section5 --nmax 12"])
    p.add_argument("--nmax", type=int, default=30, help=f"largest degree n (<= {MAX_NMAX})")
    p.add_argument("--nmin", type=int, default=1, help="smallest degree n (>= 1)")
    p.add_argument("--out", default="data_out/", metavar="FOLDER", help="output folder")
    p.add_argument("--families", default=",".join(FAMILIES), metavar="F1,F2,...",
                   help="comma-separated families (default: all: %(default)s)")
    p.add_argument("--samples", type=int, default=40_000,
                   help="sample points of the sampled mesh norm and Lebesgue constant")
    p.add_argument("--no-refine", action="store_true", help="skip the refined Lebesgue constants")
    p.add_argument("--seed", type=int, default=0, help="base random seed")
    p.add_argument("--method", default="auto",
                   help="CVT optimizer of the CCVT families (auto: lbfgs if available, else "
                   "lloyd)")
    p.add_argument("--no-plots", action="store_true", help="write CSV and JSON only")
    p.add_argument("--save-points", action="store_true",
                   help="also save every point set as points/<family>_nNN.npy")
    add_force_argument(p)
    p.add_argument("--quiet", action="store_true",
                   help="no per-row log and no size estimate on stderr")
    add_dask_arguments(p, blocks=False)  # --dask: one task per degree (sphcvt.cli._dask)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..errors import InputError
    from ._budget import check_budget, section5_estimate
    from ._common import atomic_save_npy, print_json, progress_bar

    fams = tuple(f.strip() for f in args.families.split(",") if f.strip())
    bad = [f for f in fams if f not in FAMILIES]
    if bad or not fams:
        raise InputError(f"--families must be among {', '.join(FAMILIES)}, got "
                         f"{', '.join(bad or fams) or repr(args.families)}")
    check_int(args.nmin, "--nmin", minimum=1)
    check_int(args.nmax, "--nmax", minimum=args.nmin, maximum=MAX_NMAX,
              why=" (the paper's figures go to 30)")
    check_int(args.samples, "--samples", minimum=1, maximum=MAX_SAMPLES)
    check_int(args.seed, "--seed", minimum=0)
    check_output(args.out, "--out", folder=True)
    check_dask_arguments(args)
    from ..optimize import METHODS

    if args.method != "auto" and args.method not in METHODS:   # before the estimate's line
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got "
                         f"{args.method!r}")
    check_budget(section5_estimate(args.nmin, args.nmax, fams, samples=args.samples,
                                   flag=f"--nmax {args.nmax}"),
                 cmd="section5", force=args.force, quiet=args.quiet)

    from ..interp.analysis import paper_claims, section5_sweep, write_section5

    out = Path(args.out)
    n_rows = (args.nmax - args.nmin + 1) * len([f for f in fams if f != "icosahedral"])
    t0 = time.perf_counter()
    log = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    with progress_bar(n_rows, desc="section5") as bar, dask_client(args, "section5") as client:
        mapper = None
        if client is not None:  # one task per degree; the bar moves by the degree's rows
            from ..distributed.cluster import client_mapper

            mapper = client_mapper(client, progress=_Rows(bar, len([f for f in fams
                                                                     if f != "icosahedral"])))
        rows = section5_sweep(args.nmax, nmin=args.nmin, families=fams, samples=args.samples,
                              refine=not args.no_refine, seed=args.seed,
                              ccvt_method=args.method, keep_points=args.save_points,
                              progress=bar, log=log, mapper=mapper)
    seconds = time.perf_counter() - t0
    meta = {"nmin": args.nmin, "nmax": args.nmax, "families": list(fams),
            "samples": args.samples, "refine": not args.no_refine, "seed": args.seed,
            "method": args.method, "seconds": seconds}
    paths = write_section5(rows, out, meta=meta)
    stale = []
    if not args.no_plots:
        from ..plot.section5 import plot_section5

        paths += plot_section5(rows, out)
    else:   # figures of an earlier run are the user's files: left, but named
        stale = sorted(str(p) for p in out.glob("fig5_*.png"))
        if stale:
            from ._common import warn

            warn("section5", f"--no-plots: {', '.join(Path(p).name for p in stale)} in "
                 f"{str(out)!r} are from an earlier run (left as they were)")
    if args.save_points:
        for r in rows:
            if "points" in r:
                p = out / "points" / f"{r['family']}_n{int(r['degree']):02d}.npy"
                atomic_save_npy(p, r["points"])
    print_json({"seconds": seconds, "rows": len(rows), "files": [str(p) for p in paths],
                **({"earlier_figures": stale} if stale else {}),
                "claims": paper_claims(rows)})
    return 0


class _Rows:
    """Advance a bar by ``per`` for every finished degree."""

    def __init__(self, bar, per: int) -> None:
        self.bar, self.per = bar, per

    def update(self, k: int = 1) -> None:
        self.bar.update(k * self.per)
