"""``sphcvt analyze POINTS --degree N [--samples M] --json``: Section 5 measures of a point set.

Prints the mesh norm (exact from the Voronoi vertices, and sampled), the Lebesgue constant
(refined, and sampled over M points), cond(G), and the interpolatory quadrature weights' min/max
scaled by k/(4π) and their sum.  POINTS is a ``.npy`` (k, 3) array or a text table with 3 or 4
columns (x y z [w]); with a fourth column the largest difference between the given weights and
the computed ones is reported too (``w_file_max_diff``).  ``--family F --degree N`` generates
the points of a family of :mod:`sphcvt.interp.pointsets` instead (``--save`` keeps them).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

from ._common import (POINT_FORMATS, LazyChoices, add_force_argument, add_parser, check_int,
                      check_outputs, load_points, print_json, save_points, sphere_points)

#: largest polynomial degree accepted (k = (N+1)^2 = 40,401 nodes: a 13 GB Gram matrix)
MAX_DEGREE = 200
#: largest number of sample points accepted by --samples
MAX_SAMPLES = 100_000_000


def _families():
    from ..interp.pointsets import FAMILIES

    return list(FAMILIES)


def register(sub: argparse._SubParsersAction) -> None:
    p = add_parser(
        sub, "analyze", help="mesh norm, Lebesgue constant, cond(G) and quadrature weights of "
        "points",
        description="Section 5 measures of a point set on the unit sphere for polynomial "
        "degree N: k, degree, mesh_norm, mesh_norm_sampled, h_np1, lebesgue, lebesgue_sampled, "
        "cond, w_min, w_max (scaled by k/(4 pi)), w_sum, weights_positive, seconds.  POINTS "
        "off the unit sphere by at most 1e-6 (relative) are projected onto it with a warning; "
        "--normalize projects any points.",
        example=["sphcvt analyze points.npy --degree 15 --json",
                 "sphcvt analyze --family fibonacci --degree 10 --save fib10.npy"])
    p.add_argument("points", metavar="POINTS", nargs="?", default=None,
                   help=".npy/.npz (k, 3) array or text with 3 or 4 columns (x y z [w])")
    p.add_argument("--family", default=None, metavar="NAME", choices=LazyChoices(_families),
                   help="instead of POINTS, generate the (N+1)^2 points of a family: "
                   "%(choices)s")
    p.add_argument("--seed", type=int, default=0, help="seed of a random --family")
    p.add_argument("--save", metavar="PATH", default=None,
                   help="save the --family points (.npy, or text .txt/.csv)")
    p.add_argument("--degree", type=int, default=None, metavar="N",
                   help=f"polynomial degree N, 0..{MAX_DEGREE} (default: sqrt(k) - 1 when k is "
                   "a square)")
    # the old spelling of --degree (the point count is -n in ccvt and grid)
    p.add_argument("-n", dest="degree", type=int, help=argparse.SUPPRESS)
    p.add_argument("--samples", type=int, default=40_000,
                   help="sample points for the sampled mesh norm and Lebesgue constant")
    p.add_argument("--no-refine", action="store_true",
                   help="skip the local maximisation of the Lebesgue function")
    p.add_argument("--normalize", action="store_true", help="project the points to the sphere")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_force_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import IllConditionedWarning, InputError
    from ._budget import analyze_estimate, check_budget

    check_int(args.samples, "--samples", minimum=1, maximum=MAX_SAMPLES)  # cheap checks first
    check_int(args.degree, "--degree", minimum=0, maximum=MAX_DEGREE)
    check_int(args.seed, "--seed", minimum=0)
    if args.points is None and args.family is None:
        raise InputError("give POINTS (a point file) or --family NAME")
    if args.points is not None and args.family is not None:
        raise InputError("give either POINTS or --family, not both")
    if args.save is not None and args.family is None:
        raise InputError("--save keeps the points of --family; POINTS are already in a file")
    check_outputs((args.save, "--save", {"formats": POINT_FORMATS}))
    if args.family is not None:
        if args.degree is None:
            raise InputError("--family needs --degree")
        if args.degree < 1:
            raise InputError(f"--degree must be >= 1 with --family (its sets have (N+1)^2 >= 4 "
                             f"points), got {args.degree}")
        check_budget(analyze_estimate((args.degree + 1) ** 2, args.degree,
                                      samples=args.samples, flag=f"--degree {args.degree}"),
                     cmd="analyze", force=args.force)

    import numpy as np

    from ..interp.analysis import analyze_points
    from ..interp.gram import unit_points
    if args.family is not None:
        from ..interp.pointsets import family_points

        t_gen = time.perf_counter()
        pts = family_points(args.family, args.degree, rng=args.seed)
        t_gen = time.perf_counter() - t_gen
        if pts is None:
            raise InputError(f"family {args.family!r} has no set of {(args.degree + 1) ** 2} "
                             "points")
        wfile = None
        if args.save:
            save_points(args.save, pts)
    else:
        pts, wfile = load_points(args.points)
        pts, _ = sphere_points(pts, cmd="analyze", radius=1.0, normalize=args.normalize)
    pts = unit_points(pts, name="POINTS", normalize=True)  # on the sphere to rounding here
    k = len(pts)
    degree = args.degree
    if degree is None:
        r = math.isqrt(k)
        if r * r != k:
            raise InputError(f"POINTS has k = {k} rows, not a square: pass --degree")
        degree = r - 1
        check_int(degree, "--degree (sqrt(k) - 1)", maximum=MAX_DEGREE)
    dim = (degree + 1) ** 2
    if k > dim:
        r = math.isqrt(k)
        hint = f"--degree {r - 1} (or leave it out)" if r * r == k else "fewer points"
        raise InputError(f"--degree {degree} has (N+1)^2 = {dim} polynomials and POINTS has "
                         f"k = {k} rows: with more nodes than that the Gram matrix is singular; "
                         f"give {hint}")
    if k < dim:
        # the Lagrange functions of k < (N+1)^2 points do not span the degree-N space: the
        # measures (a "Lebesgue constant" below 1, weights summing to less than 4 pi) mean nothing
        r = math.isqrt(k)
        hint = (f"--degree {r - 1} (or leave it out)" if r * r == k
                else "a set of (N+1)^2 points")
        raise InputError(f"--degree {degree} needs (N+1)^2 = {dim} points to interpolate, and "
                         f"POINTS has k = {k}: the measures of fewer points mean nothing (a "
                         f"Lebesgue constant below 1, weights not summing to 4 pi); give {hint}")
    if args.family is None:
        check_budget(analyze_estimate(k, degree, samples=args.samples,
                                      flag=f"POINTS {args.points} (k = {k})"), cmd="analyze",
                     force=args.force)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IllConditionedWarning)
        out = analyze_points(pts, degree, samples=args.samples, refine=not args.no_refine)
    out["seconds"] = time.perf_counter() - t0
    msgs = [str(w.message) for w in caught if issubclass(w.category, IllConditionedWarning)]
    for m in msgs:
        print(f"sphcvt analyze: warning: {m}", file=sys.stderr)
    out["warnings"] = msgs
    if args.family is not None:
        out["family"] = args.family
        out["gen_seconds"] = t_gen
    if wfile is not None:
        from ..interp.gram import Interpolator

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            w = Interpolator(pts, degree).solve(np.ones(k))
        out["w_file_max_diff"] = float(np.abs(w - wfile).max())
    if args.json:
        print_json(out)
    else:
        for key, v in out.items():
            if key != "warnings":
                print(f"{key:>20}: {v}")
    return 0
