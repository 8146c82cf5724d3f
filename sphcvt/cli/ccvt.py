"""``sphcvt ccvt``: compute a constrained CVT on any surface (``--surface``; the sphere by
default) with any registered optimizer.

Example::

    sphcvt ccvt -n 256 --density exp6z2 --method lloyd --seed 0 \\
        --out points.npy --report report.json

Extending this command (e.g. checkpoint/resume options of a new method): add the argument in
:func:`add_arguments` and put its value into the dict returned by :func:`method_options`; that
dict is passed to the optimizer as keyword arguments, and :func:`check_options` verifies that the
method accepts every key.

Before it starts, the command checks every argument and output path and estimates the run's
size (:mod:`sphcvt.cli._budget`); a run that stops before reaching ``--tol`` writes its results,
says so on stderr and exits with status 3.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import numbers
import os
import time

from ..errors import DensityError, InputError
from ._dask import (add_dask_arguments, check_dask_arguments, dask_client, dask_report,
                    dask_surface)
from ._common import (CHECKPOINT_FORMATS, POINT_FORMATS, LazyChoices, add_force_argument,
                      add_parser, add_progress_arguments, atomic_write_json, check_float,
                      check_int, check_outputs, lazy_help, load_points, not_converged,
                      print_json, progress_bar, refuse_foreign_checkpoint, save_points,
                      sphere_points)

__all__ = ["register", "add_arguments", "method_options", "check_options", "run",
           "MAX_DEGREE"]

#: keyword arguments every optimizer takes from the common options, not from --option
COMMON_KEYWORDS = ("points", "density", "surface", "radius", "stop", "rng", "degree", "progress",
                   "callback")

#: largest quadrature degree of the cell moments accepted by ``--degree`` (a degree-d conical
#: product rule has ((d + 2) // 2)^2 nodes per triangle: 121 at d = 20)
MAX_DEGREE = 20


def _methods():
    from ..optimize import METHODS

    return list(METHODS)


def _densities():
    from ..density import BUILTIN_DENSITIES

    return sorted(BUILTIN_DENSITIES)


class _DensityChoices(LazyChoices):
    """The built-in density names, and any ``module:function`` (user code)."""

    def __contains__(self, value) -> bool:
        return (isinstance(value, str) and ":" in value) or super().__contains__(value)


def _criteria():
    from ..optimize import CRITERIA

    return list(CRITERIA)


def _stop_default(name: str):
    def load():
        from ..optimize import StopRule

        return getattr(StopRule(), name)

    return load


def register(sub: argparse._SubParsersAction) -> None:
    p = add_parser(
        sub, "ccvt", help="constrained CVT on the sphere or another surface (Lloyd, L-BFGS, "
        "...)",
        description="Compute a constrained centroidal Voronoi tessellation of a surface "
        "(--surface: the sphere by default, a planar polygon, an interval, the torus, the "
        "developable patch or a triangle mesh) for a density, starting from a Monte Carlo set "
        "drawn by the density (-n) or from given points (--init).  Writes the generators "
        "(--out: .npy, or text .txt/.csv) and a JSON report (--report); the report is also "
        "printed on stdout.",
        example=["sphcvt ccvt -n 256 --out points.npy",
                 "sphcvt ccvt -n 2000 --density exp6z2 --method plbfgs --report report.json"],
        status=True)
    add_arguments(p)
    p.set_defaults(func=run)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``ccvt`` arguments to ``p``."""
    start = p.add_mutually_exclusive_group(required=True)
    start.add_argument("-n", "--n", dest="n", type=int, metavar="N",
                       help="number of generators (Monte Carlo start by the density, seeded by "
                       "--seed)")
    start.add_argument("--init", metavar="POINTS",
                       help="starting generators: .npy/.npz or text; (n, 3) points, (n, 2) on "
                       "planar surfaces, (n, 1) on an interval (--method multilevel: the "
                       "coarsest level, refined -O levels=K times, 2 by default, so the result "
                       "has about 16 n generators)")
    p.add_argument("--density", default="const", metavar="NAME",
                   choices=_DensityChoices(_densities),
                   help="density rho: const (1), exp6z2 (exp(-6 z^2)), exp3pole "
                   "(exp(-3 (1 - z)^2)) -- z of the direction x/|x| on any surface --, "
                   "exp20x2 (exp(-20 x^2)), exp5y (exp(-5 |y|)), or user "
                   "code as module:function or file.py:function (never evaluated as text)")
    p.add_argument("--method", default="auto", metavar="METHOD",
                   choices=LazyChoices(_methods),
                   help="optimizer: %(choices)s (default: auto, the fastest robust one: the "
                   "multilevel cascade with P-L-BFGS, or P-L-BFGS from --init points)")
    p.add_argument("--seed", type=int, default=0, help="random seed (>= 0)")
    p.add_argument("--surface", default="sphere", metavar="SURFACE",
                   help="where the generators live: sphere, square ([0,1]^2), rect:W,H, "
                   "polygon:x1,y1;x2,y2;... (convex), ngon:K,R, interval:A,B, torus[:R,r], "
                   "developable or mesh:FILE (OBJ, PLY, STL, VTK, OFF); planar surfaces take and "
                   "write (n, 2) points, an interval (n, 1)")
    p.add_argument("--radius", type=float, default=None, help="sphere radius (default: 1)")
    p.add_argument("--normalize", action="store_true",
                   help="move --init points that lie off the surface onto it (radially on the "
                   "sphere; without it they are refused)")
    lazy_help(p.add_argument("--tol", type=float, default=None,
                             help="tolerance on --criterion (default: %(stop)s)"),
              stop=_stop_default("tol"))
    lazy_help(p.add_argument("--criterion", default=None, metavar="NAME",
                             choices=LazyChoices(_criteria),
                             help="stopping criterion: %(choices)s (default: %(stop)s)"),
              stop=_stop_default("criterion"))
    lazy_help(p.add_argument("--max-evals", type=int, default=None, metavar="K",
                             help="cap on Voronoi evaluations (default: %(stop)s)"),
              stop=_stop_default("max_evals"))
    p.add_argument("--max-iter", type=int, default=None, metavar="K",
                   help="cap on iterations (default: none)")
    p.add_argument("--degree", type=int, default=None, metavar="D",
                   help=f"quadrature degree of the moments for a non-constant density, 1.."
                   f"{MAX_DEGREE} (default: chosen from the density and --tol)")
    p.add_argument("--option", "-O", action="append", default=[], metavar="KEY=VALUE",
                   help="method option, repeatable, e.g. -O q=25600 -O alpha1=0.5 for plloyd; "
                   "VALUE is a Python literal (number, True/False/None) or a string")
    p.add_argument("--checkpoint", metavar="FILE.npz", default=None,
                   help="write the optimizer's state to FILE atomically every "
                   "--checkpoint-every iterations, every --checkpoint-seconds and on Ctrl-C "
                   "(every method)")
    p.add_argument("--checkpoint-every", type=int, default=None, metavar="K",
                   help="iterations between checkpoints (default: 10)")
    p.add_argument("--checkpoint-seconds", type=float, default=None, metavar="S",
                   help="also checkpoint when S seconds of wall-clock time have passed since "
                   "the last one (default: 60)")
    p.add_argument("--resume", action="store_true",
                   help="continue from --checkpoint (same problem and options); the result "
                   "equals that of an uninterrupted run")
    p.add_argument("--out", metavar="POINTS.npy",
                   help="write the final generators here: .npy, or text .txt (spaces) / .csv "
                   "(commas) with 17 digits")
    p.add_argument("--report", metavar="REPORT.json", help="write the JSON report here")
    add_progress_arguments(p)
    add_force_argument(p)
    p.add_argument("--quiet", action="store_true",
                   help="do not print the report on stdout (nor the size estimate)")
    add_dask_arguments(p)  # --dask local:N | tcp://SCHEDULER:8786 (sphcvt.cli._dask)


def parse_option(text: str) -> tuple[str, object]:
    """``"KEY=VALUE"`` -> ``(key, value)``; VALUE a Python literal, else the string itself."""
    key, sep, raw = text.partition("=")
    key = key.strip().replace("-", "_")
    if not sep or not key.isidentifier():
        raise InputError(f"--option must look like KEY=VALUE with KEY a name, got {text!r}")
    if key in COMMON_KEYWORDS:
        raise InputError(f"--option {key}=... is not allowed: {key} has its own option "
                         "or is set by the command")
    raw = raw.strip()
    try:
        value = ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        value = raw
    return key, value


def method_options(args: argparse.Namespace) -> dict:
    """The keyword arguments for the optimizer beyond the common ones (from ``--option``)."""
    options: dict = {}
    for text in args.option:
        key, value = parse_option(text)
        if key in options:
            raise InputError(f"--option {key} given twice")
        options[key] = value
    for key in ("checkpoint", "checkpoint_every", "checkpoint_seconds", "resume"):
        if key in options:
            raise InputError(f"use --{key.replace('_', '-')} instead of --option {key}=...")
    seconds = getattr(args, "checkpoint_seconds", None)
    if getattr(args, "checkpoint", None) is not None:
        options["checkpoint"] = args.checkpoint
        if args.checkpoint_every is not None:
            options["checkpoint_every"] = args.checkpoint_every
        if seconds is not None:
            if not (seconds > 0 and seconds < float("inf")):
                raise InputError(f"--checkpoint-seconds must be a number > 0, got {seconds}")
            options["checkpoint_seconds"] = seconds
        options["resume"] = bool(args.resume)
        if args.resume and not os.path.exists(args.checkpoint):
            # killed before its first checkpoint: nothing to resume (as `sphcvt grid`)
            from ._common import warn

            warn("ccvt", f"--resume: no checkpoint {str(args.checkpoint)!r} yet (the run was "
                 "stopped before its first one); starting from the beginning")
            options["resume"] = False
        elif args.resume and getattr(args, "init", None):
            from ._common import warn

            warn("ccvt", f"--init {args.init!r} is not used: the run goes on from the "
                 f"checkpoint {str(args.checkpoint)!r} (drop --resume to start from --init)")
    elif (getattr(args, "resume", False) or getattr(args, "checkpoint_every", None) is not None
          or seconds is not None):
        raise InputError("--resume, --checkpoint-every and --checkpoint-seconds need "
                         "--checkpoint FILE")
    return options


def check_options(method: str, func, options: dict) -> None:
    """Raise ``ValueError`` naming the accepted options if ``func`` does not take them all."""
    from ..optimize import METHODS, accepted_options

    if method in METHODS:
        accepted = [k for k in accepted_options(method) if k not in COMMON_KEYWORDS]
    else:
        params = inspect.signature(func).parameters
        if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
            return
        accepted = [name for name, p in params.items()
                    if p.kind is inspect.Parameter.KEYWORD_ONLY and name not in COMMON_KEYWORDS]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise InputError(f"method {method!r} does not take option(s) {', '.join(unknown)}; "
                         f"its options are: {', '.join(accepted) or '(none)'}")


def _scalars(d: dict) -> dict:
    """The JSON-friendly scalar entries of ``d`` (arrays and nested objects left out)."""
    import numpy as np

    out = {}
    for k, v in d.items():
        if v is None or isinstance(v, (str, bool)):
            out[k] = v
        elif isinstance(v, numbers.Number) or isinstance(v, np.generic):
            out[k] = v.item() if isinstance(v, np.generic) else v
    return out


def check_arguments(args: argparse.Namespace) -> None:
    """The range checks of the numeric options, with messages naming the flag."""
    check_int(args.seed, "--seed", minimum=0)
    # the sphere's minimum here (one message for -n 0 and -n 3); another surface's in run
    check_int(args.n, "--n", minimum=4 if getattr(args, "surface", "sphere") == "sphere" else 1)
    check_float(args.tol, "--tol", minimum=0.0)
    check_int(args.max_evals, "--max-evals", minimum=1)
    check_int(args.max_iter, "--max-iter", minimum=0)
    check_float(args.radius, "--radius", positive=True)
    if args.radius is not None:
        from .._validate import sphere_radius

        sphere_radius(args.radius, name="--radius")
    check_int(args.degree, "--degree", minimum=1, maximum=MAX_DEGREE,
              why=" (higher degrees cost more than they gain)")
    check_int(args.checkpoint_every, "--checkpoint-every", minimum=1)
    check_dask_arguments(args)


def _density_argument(spec: str, surface):
    """``--density`` as a Density, refused (naming the flag) when unknown or zero on the whole
    surface."""
    from ..density import as_density
    # the sampler's own probe: its verdict up front, named by the flag (the sampler
    # evaluates the same points again when it draws the start: 4096 density calls)
    from ..sampling import PROBE_POINTS

    try:
        density = as_density(spec)
        if not density.is_constant:
            values = density(surface.probe_points(PROBE_POINTS))
            if not (values > 0).any():
                raise InputError(f"{spec!r} is zero at all {len(values)} probe points spread "
                                 "over the surface: it must be positive on a region the "
                                 "cells can resolve")
    except InputError as exc:
        raise InputError(f"--density: {exc}") from None
    return density


def _mesh_file(surface) -> str | None:
    """The file of ``--surface mesh:FILE`` (None for the other surfaces)."""
    if isinstance(surface, str) and surface.strip().lower().startswith("mesh:"):
        return os.path.expanduser(surface.strip()[5:])   # the shell leaves mesh:~/x
    return None


def run(args: argparse.Namespace) -> int:
    check_arguments(args)  # cheap checks first: a typo costs no imports
    check_outputs((args.out, "--out", {"formats": POINT_FORMATS}),
                  (args.report, "--report", {"formats": {".json": "json"}}),
                  (args.checkpoint, "--checkpoint", {"formats": CHECKPOINT_FORMATS}),
                  inputs=[(getattr(args, "init", None), "--init"),
                          (_mesh_file(getattr(args, "surface", None)), "--surface mesh:")])
    refuse_foreign_checkpoint(args.checkpoint, resume=bool(args.resume), cmd="ccvt")
    options = method_options(args)

    import numpy as np

    from ..density import as_density
    from ..optimize import StopRule, get_method
    from ..surfaces import Sphere, parse_surface
    from ._budget import ccvt_estimate, check_budget

    func = get_method(args.method)
    surface = parse_surface(args.surface, radius=args.radius, name="--surface")
    if args.dask is not None and not isinstance(surface, Sphere):
        raise InputError(f"--dask distributes the sphere only, not --surface {args.surface}")
    default = StopRule()
    stop = StopRule(tol=default.tol if args.tol is None else args.tol,
                    criterion=args.criterion or default.criterion,
                    max_evals=default.max_evals if args.max_evals is None else args.max_evals,
                    max_iter=args.max_iter)
    check_options(args.method, func, options)
    density = _density_argument(args.density, surface)
    if args.init is not None:
        pts, _ = load_points(args.init, columns=(surface.dim, 3, 4), flag="--init")
        if surface.dim == 2 and pts.shape[1] != 2:
            raise InputError(f"--init points for --surface {args.surface} must have 2 "
                             f"columns (x, y), got {pts.shape[1]}")
        if getattr(surface, "radius", None) is not None:  # the sphere: NaN, zero rows, ...
            pts, _ = sphere_points(pts, cmd="ccvt", flag="--init", radius=surface.radius,
                                   normalize=args.normalize)
        from ._common import surface_points

        points = surface_points(surface, pts, normalize=args.normalize, name="--init points")
        n, flag = len(points), f"--init {args.init}"
        levels = options.get("levels", 2)
        if args.method == "multilevel" and not args.quiet and isinstance(levels, int) \
                and levels >= 0:
            from ._common import warn

            k = levels
            warn("ccvt", f"--method multilevel refines the {n:,} --init points {k} time(s): the "
                 f"result has about {n * 4 ** k:,} generators (-O levels=0 keeps {n:,})")
    else:
        if args.n < surface.min_points:
            raise InputError(f"--n must be >= {surface.min_points}, got {args.n}")
        points = n = args.n
        flag = f"-n {args.n}"
    estimate = check_budget(ccvt_estimate(n, max_evals=stop.max_evals, flag=flag,
                                          degree=args.degree),
                            cmd="ccvt", force=args.force, quiet=args.quiet)
    t0 = time.perf_counter()
    # no total: a bar sized by --max-evals would show a made-up ETA; the postfix carries the
    # residual, its observed rate and the iterations that rate predicts
    bar = progress_bar(None, desc=f"ccvt {args.method}", enabled=args.progress)
    dask_info = {}
    try:
        with dask_client(args, "ccvt") as client:
            if client is not None:
                surface = dask_surface(client, surface.radius, args)
            try:
                result = func(points, density, surface=surface, stop=stop,
                              rng=args.seed, degree=args.degree,
                              progress=bar, callback=None, **options)
            except (InputError, TypeError) as exc:   # an -O value the method refused: the flag
                if isinstance(exc, DensityError) and not str(exc).startswith("--density"):
                    # the density failed during the run (after the probe points): the flag
                    raise type(exc)(f"--density {args.density}: {exc}") from None
                if isinstance(exc, InputError) and str(exc).startswith("rng: "):
                    raise InputError("--seed: " + str(exc)[5:]) from None   # another seed
                word = str(exc).split(" ", 1)[0]
                if word in options and word not in ("checkpoint", "resume"):
                    raise InputError(f"-O {exc} ({word}={options[word]!r})") from None
                raise
            dask_info = dask_report(surface if client is not None else None)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    report = {
        "n": int(len(result.points)),
        "method": args.method,
        "density": args.density,
        "seed": args.seed,
        "surface": args.surface,
        "radius": getattr(surface, "radius", None),
        "start": "monte_carlo" if args.init is None else str(args.init),
        "iterations": result.iterations,
        "evaluations": result.evaluations,
        "energy": result.energy,
        "energy_start": float(result.energy_history[0]) if len(result.energy_history) else None,
        "r_max": result.r_max,
        "r_rms": result.r_rms,
        "grad_scaled": result.grad_scaled,
        "grad_sqrt_scaled": result.grad_sqrt_scaled,
        "seconds": result.seconds,
        "seconds_total": wall,
        "converged": result.converged,
        "message": result.message,
        "criterion": stop.criterion,
        "tol": stop.tol,
        "max_evals": stop.max_evals,
        "max_iter": stop.max_iter,
        "degree": result.info.get("degree"),
        "degree_auto": bool(result.info.get("degree_auto", False)),
        "options": options,
        "info": _scalars(result.info),
        "out": args.out,
        "estimate": estimate,
    }
    if dask_info:
        report["dask"] = dask_info
    if args.out:
        save_points(args.out, result.points)
    if args.report:
        atomic_write_json(args.report, report)
    if not args.quiet:
        print_json(report)
    if not result.converged:
        cap = "--max-iter" if (stop.max_iter is not None
                               and result.iterations >= stop.max_iter) else "--max-evals"
        return not_converged("ccvt", result.message, evaluations=result.evaluations,
                             hint=f"raise {cap} or --tol")
    return 0
