"""``sphcvt gcvt``: geodesic CVT or capacity-constrained power diagram (Camilli & Festa 2023).

Example::

    sphcvt gcvt --domain lshape --metric chebyshev --K 3 --init "-0.6,-0.6;-0.4,-0.6;-0.4,0" \\
        --dx 0.02 --out cells.npz --report report.json

Every argument is checked before the run starts; a bad one exits with code 2 and a message
naming the flag.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import math
import os
import time
from pathlib import Path

from ..errors import InputError
from ._common import (add_force_argument, add_parser, add_progress_arguments, not_converged,
                      print_json, progress_bar)

__all__ = ["register", "run", "parse_init", "parse_capacities", "parse_metric", "parse_density"]

DOMAINS = ("disk", "lshape", "hole", "square", "cylinder", "torus", "paraboloid", "developable")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_parser(
        sub, "gcvt", help="geodesic CVT / power diagram on planar domains and surfaces (eikonal)",
        description="Geodesic centroidal Voronoi tessellation (Algorithms 2-3) or, with "
        "--capacities, a geodesic centroidal power diagram (Algorithm 4) of Camilli & Festa "
        "(2023), with distances from the eikonal equation H(x, Du) = 1 solved by fast "
        "marching on a mesh of the domain (dx = target edge length).  Writes the cells "
        "(.npz) and a JSON report.",
        example=['sphcvt gcvt --domain lshape --metric chebyshev --K 3 '
                 '--init "-0.6,-0.6;-0.4,-0.6;-0.4,0" --dx 0.02 --report report.json',
                 "sphcvt gcvt --domain square --K 6 --capacities 0.3,0.25,0.18,0.12,0.1,0.05 "
                 "--dx 0.01 --out cells.npz"],
        status=True)
    p.add_argument("--domain", required=True,
                   help="disk | lshape | hole | square | cylinder | torus[:R,r] | paraboloid | "
                   "developable | mesh:FILE (.npz with points, triangles; or a meshio file); "
                   "on the surfaces --dx is a spacing of their parameters (the torus: "
                   "[-pi, pi]^2)")
    p.add_argument("--metric", default=None,
                   help="euclid | chebyshev | manhattan | minkowski:S | riemann:MODULE:FUNC "
                   "(FUNC(points (m, 2)) -> (m, 2, 2) metric tensors; MODULE a module name or "
                   "a .py path); default euclid, or the surface's induced metric")
    p.add_argument("--K", type=int, required=True, help="number of generators")
    p.add_argument("--capacities", default=None, metavar="C1,C2,...",
                   help="cell masses (power diagram): masses summing to the domain's mass "
                   "(the integral of the density over the mesh), or shares of it summing to 1, "
                   "within 0.1 %%; rescaled to the mesh's mass exactly")
    p.add_argument("--init", default=None, metavar="X1,Y1;X2,Y2;...",
                   help="starting generators (default: K points drawn by the density, --seed)")
    p.add_argument("--density", default="const",
                   help="const | gauss | gauss:X0,Y0[,SIGMA] (Gaussian, covariance SIGMA² I, "
                   "default centre 0,0 and SIGMA 1) | a sphcvt built-in (exp6z2, exp3pole)")
    p.add_argument("--dx", type=float, default=0.02,
                   help="target mesh edge length (on the parametric surfaces: in their "
                   "parameters)")
    p.add_argument("--centroid", default="auto", choices=("auto", "mean", "geodesic"),
                   help="centroid step: mean (Algorithm 2), geodesic descent (Algorithm 3); "
                   "auto = mean for the Euclidean metric on a planar domain")
    p.add_argument("--tol", type=float, default=None,
                   help="stop when no generator moves more than this (default dx/10)")
    p.add_argument("--max-iter", type=int, default=200, help="cap on iterations (exit 3 when "
                   "it stops the run before --tol)")
    p.add_argument("--seed", type=int, default=0,
                   help="random seed of the points drawn when --init is not given")
    p.add_argument("--checkpoint", metavar="FILE.npz", default=None,
                   help="save the iteration's state here (every --checkpoint-every iterations, "
                   "every 60 s and on Ctrl-C)")
    p.add_argument("--checkpoint-every", type=int, default=10, metavar="K",
                   help="iterations between checkpoints")
    p.add_argument("--resume", action="store_true",
                   help="continue from --checkpoint (same problem; the result equals that of "
                   "an uninterrupted run)")
    p.add_argument("--out", metavar="OUT.npz", default=None,
                   help="write generators, labels, values (the distance to the node's "
                   "generator; with --capacities the weighted min_k d_k - w_k, so values + "
                   "weights[labels] is the distance), masses, weights, mesh and trajectory "
                   "here")
    p.add_argument("--report", metavar="REPORT.json", default=None, help="write the report")
    add_force_argument(p)
    add_progress_arguments(p)
    p.add_argument("--quiet", action="store_true", help="do not print the report on stdout")
    p.set_defaults(func=run)


def _floats(text: str, flag: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip() != ""]
    except ValueError:
        raise InputError(f"{flag}: expected comma-separated numbers, got {text!r}") from None
    if not vals or not all(math.isfinite(v) for v in vals):
        raise InputError(f"{flag}: expected finite numbers, got {text!r}")
    return vals


def parse_init(text: str, K: int, dim: int = 2):
    """``"x1,y1;x2,y2;..."`` -> (K, dim) array, or InputError naming --init."""
    import numpy as np

    rows = [r for r in text.replace(" ", "").split(";") if r]
    pts = [_floats(r, "--init") for r in rows]
    if any(len(p) != dim for p in pts):
        raise InputError(f"--init: every point needs {dim} coordinates, got {text!r}")
    if len(pts) != K:
        raise InputError(f"--init: gives {len(pts)} points but --K is {K}")
    return np.array(pts)


def parse_capacities(text: str, K: int):
    """``"c1,c2,..."`` -> (K,) positive array, or InputError naming --capacities."""
    import numpy as np

    c = np.array(_floats(text, "--capacities"))
    if len(c) != K:
        raise InputError(f"--capacities: gives {len(c)} values but --K is {K}")
    if (c <= 0).any():
        raise InputError("--capacities: every capacity must be > 0")
    return c


def _load_callable(spec: str, flag: str):
    mod, sep, func = spec.rpartition(":")
    if not sep or not mod or not func:
        raise InputError(f"{flag}: expected riemann:MODULE:FUNC, got {spec!r}")
    try:
        if mod.endswith(".py"):
            path = Path(mod)
            if not path.exists():
                raise InputError(f"{flag}: module file {mod!r} does not exist")
            sp = importlib.util.spec_from_file_location(path.stem, path)
            module = importlib.util.module_from_spec(sp)
            sp.loader.exec_module(module)
        else:
            module = importlib.import_module(mod)
    except InputError:
        raise
    except Exception as exc:  # any import failure is the user's module
        raise InputError(f"{flag}: cannot import {mod!r}: {exc}") from None
    f = getattr(module, func, None)
    if not callable(f):
        raise InputError(f"{flag}: {mod!r} has no callable {func!r}")
    return f


def parse_metric(text: str | None):
    """The Hamiltonian named by --metric (None: the default)."""
    from ..geodesic.hamiltonians import Riemannian, as_hamiltonian

    if text is None:
        return None
    if text.startswith("riemann:"):
        f = _load_callable(text[len("riemann:"):], "--metric")
        return Riemannian(f, name=text)
    try:
        return as_hamiltonian(text)
    except (InputError, TypeError) as exc:
        raise InputError(f"--metric: {exc}") from None


def parse_density(text: str):
    """const | gauss | gauss:X0,Y0[,SIGMA] -> a density callable (or None)."""
    import numpy as np

    from ..density import BUILTIN_DENSITIES, FunctionDensity, as_density

    if text in ("const", "uniform"):
        return None
    if text in BUILTIN_DENSITIES:      # e.g. exp6z2 on a 3-d sphere mesh
        return as_density(text)
    if text == "gauss" or text.startswith("gauss:"):
        x0, y0, sig = 0.0, 0.0, 1.0
        if ":" in text:
            v = _floats(text.split(":", 1)[1], "--density")
            if len(v) not in (2, 3):
                raise InputError(f"--density: gauss:X0,Y0[,SIGMA], got {text!r}")
            x0, y0 = v[:2]
            sig = v[2] if len(v) == 3 else 1.0
            if sig <= 0:
                raise InputError("--density: SIGMA must be > 0")

        def gauss(p, x0=x0, y0=y0, sig=sig):
            r2 = (p[:, 0] - x0) ** 2 + (p[:, 1] - y0) ** 2
            return np.exp(-r2 / (2 * sig * sig)) / (2 * np.pi * sig * sig)

        return FunctionDensity(gauss, name=text)
    raise InputError(f"--density: unknown density {text!r}; use const, gauss, "
                     f"gauss:X0,Y0[,SIGMA] or one of {', '.join(sorted(BUILTIN_DENSITIES))}")


def _domain(text: str, dx: float):
    from ..geodesic.domains import Domain, named_domain
    from ..geodesic.meshing import load_mesh

    if text.startswith("mesh:"):
        try:
            return Domain(load_mesh(os.path.expanduser(text[5:])), name=text)
        except (InputError, FileNotFoundError) as exc:
            raise InputError(f"--domain: {exc}") from None
    name, params = parse_domain(text)
    try:
        return named_domain(name, dx, **params)
    except InputError as exc:   # the domain's sizes or the spacing: both named
        raise InputError(f"--domain {text} with --dx {dx:g}: {exc}") from None


def parse_domain(text: str) -> tuple[str, dict]:
    """``name`` or ``torus:R,r`` -> (name, the surface's parameters), checked (--domain)."""
    name, sep, rest = text.partition(":")
    if name not in DOMAINS or (sep and name != "torus"):
        raise InputError(f"--domain: unknown domain {text!r}; choose from "
                         f"{', '.join(DOMAINS)}, torus:R,r or mesh:FILE")
    if not sep:
        return name, {}
    from ..geodesic.manifolds import torus
    from ..surfaces import _numbers

    vals = _numbers(rest, ",", "--domain", text)
    if len(vals) != 2:
        raise InputError(f"--domain {text!r}: torus:R,r needs two numbers R > r > 0")
    try:
        torus(R=vals[0], r=vals[1])   # the maker's own check (R > r > 0, finite)
    except (InputError, TypeError) as exc:
        raise InputError(f"--domain {text!r}: {exc}") from None
    return name, {"R": vals[0], "r": vals[1]}


def estimate(nodes: int, *, flag: str, max_iter: int, geodesic: bool):
    """Size of a run on ``nodes`` nodes: about 1 kB a node at peak (measured 842 MiB at 10^6
    nodes, mesh generation included); 2-4 µs a node a march, one march an iteration for
    Algorithm 2 and about ten for the geodesic centroids."""
    from ._budget import Estimate

    per_it = nodes * (2e-6 if not geodesic else 3e-5)
    return Estimate(flag=flag, what=f"about {nodes:,} nodes", memory=1.0e3 * nodes + 2.0e8,
                    seconds=(5 * per_it, 2 * max(1, max_iter) * per_it),
                    hint="use a larger --dx")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from .._io import atomic_savez, atomic_write_json
    from ..geodesic.algorithms import check_capacities, gcvt, initial_generators, power_diagram
    from ._budget import check_budget

    if args.K < 1:
        raise InputError(f"--K must be >= 1, got {args.K}")
    if not (np.isfinite(args.dx) and args.dx > 0):
        raise InputError(f"--dx must be > 0, got {args.dx}")
    if args.tol is not None and not (np.isfinite(args.tol) and args.tol > 0):
        raise InputError(f"--tol must be > 0, got {args.tol}")
    if args.max_iter < 0:
        raise InputError(f"--max-iter must be >= 0, got {args.max_iter}")
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    if args.checkpoint_every < 1:
        raise InputError(f"--checkpoint-every must be >= 1, got {args.checkpoint_every}")
    if args.resume and args.checkpoint is None:
        raise InputError("--resume needs --checkpoint FILE")
    from ._common import CHECKPOINT_FORMATS, check_outputs, refuse_foreign_checkpoint

    # ~ expanded: the shell leaves it after 'mesh:'
    mesh_file = (os.path.expanduser(args.domain[5:]) if args.domain.startswith("mesh:")
                 else None)
    check_outputs((args.out, "--out", {"formats": {".npz": "npz"}}),
                  (args.report, "--report", {"formats": {".json": "json"}}),
                  (args.checkpoint, "--checkpoint", {"formats": CHECKPOINT_FORMATS}),
                  inputs=[(mesh_file, "--domain mesh:")])
    refuse_foreign_checkpoint(args.checkpoint, resume=bool(args.resume), cmd="gcvt")
    if mesh_file is not None and not Path(mesh_file).exists():
        raise InputError(f"--domain mesh:{mesh_file}: no such file")
    if args.resume and not Path(args.checkpoint).exists():
        # killed before its first checkpoint: nothing to resume (as ccvt and grid)
        from ._common import warn

        warn("gcvt", f"--resume: no checkpoint {args.checkpoint!r} yet (the run was stopped "
             "before its first one); starting from the beginning")
        args.resume = False
    caps = parse_capacities(args.capacities, args.K) if args.capacities else None
    density = parse_density(args.density)
    metric = parse_metric(args.metric)
    name, params = (args.domain, {}) if args.domain.startswith("mesh:") else \
        parse_domain(args.domain)
    geodesic = args.centroid == "geodesic" or (args.centroid == "auto" and (
        name in ("cylinder", "torus", "paraboloid", "developable")
        or (metric is not None and metric.name != "euclid")))
    budget = None
    if not args.domain.startswith("mesh:"):
        from ..geodesic.domains import parameter_area
        from ..geodesic.meshing import check_dx, estimate_nodes

        # a surface's mesh lives on its parameter domain (the torus: [-pi, pi]^2 whatever
        # R and r), so --dx is a parameter spacing there
        area = parameter_area(name, **params)
        try:   # the mesher's own limit (MAX_NODES, --force or not), before the budget's
            check_dx(args.dx, area)
        except InputError as exc:
            raise InputError(f"--dx: {exc}") from None
        budget = check_budget(estimate(estimate_nodes(area, args.dx),
                                       flag=f"--dx {args.dx:g}", max_iter=args.max_iter,
                                       geodesic=geodesic), cmd="gcvt", force=args.force)
    domain = _domain(args.domain, args.dx)
    mesh = domain.mesh
    if budget is None:
        budget = check_budget(estimate(mesh.n_nodes, flag=f"--domain {args.domain}",
                                       max_iter=args.max_iter, geodesic=geodesic),
                              cmd="gcvt", force=args.force)
    if metric is not None and domain.metric is not None:
        raise InputError(f"--metric: domain {args.domain!r} is a surface with its own induced "
                         f"metric; leave --metric out")
    if metric is not None and mesh.dim == 3 and not metric.isotropic:
        raise InputError("--metric: a 3-d surface mesh takes the Euclidean metric only")
    if metric is not None and hasattr(metric, "tensors"):
        try:
            metric.tensors(mesh.points)
        except (InputError, ValueError, TypeError) as exc:
            raise InputError(f"--metric: {exc}") from None
    try:
        mass = domain.mass(density)
    except (InputError, ValueError, TypeError) as exc:
        raise InputError(f"--density: {exc}") from None
    if caps is not None:
        try:
            check_capacities(caps, args.K, mass)
        except InputError as exc:
            raise InputError(f"--capacities: {exc}") from None
    if args.init is not None:
        y0 = parse_init(args.init, args.K, mesh.dim)
        try:
            initial_generators(domain, y0)
        except InputError as exc:
            raise InputError(f"--init: {exc}") from None
        start = y0
    else:
        from ..geodesic.algorithms import check_generator_count

        try:   # before the run (the library checks it too, without the flag's name)
            check_generator_count(mesh, args.K)
        except InputError as exc:
            raise InputError(f"--K {args.K}: {exc}") from None
        start = args.K
    bar = progress_bar(args.max_iter, desc="gcvt", enabled=args.progress)
    t0 = time.perf_counter()
    import warnings

    from ..errors import ConvergenceWarning

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            common = dict(metric=metric, density=density, centroid=args.centroid, tol=args.tol,
                          max_iter=args.max_iter, rng=args.seed, progress=bar,
                          checkpoint=args.checkpoint, checkpoint_every=args.checkpoint_every,
                          resume=args.resume)
            if caps is not None:
                res = power_diagram(domain, start, caps, **common)
            else:
                res = gcvt(domain, start, **common)
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    h = res.solution
    report = {
        "domain": args.domain,
        "metric": (metric.name if metric is not None else
                   (domain.metric.name if domain.metric is not None else "euclid")),
        "K": args.K,
        "dx": None if args.domain.startswith("mesh:") else args.dx,  # a mesh is as given
        "density": args.density,
        "algorithm": res.algorithm,
        "centroids": res.generators.tolist(),
        "centroids_xyz": None if res.embedded is None else res.embedded.tolist(),
        "masses": res.masses.tolist(),
        "empty_cells": int((res.masses <= 0).sum()),
        "capacities": None if caps is None else caps.tolist(),
        "weights": None if res.weights is None else res.weights.tolist(),
        "iterations": res.iterations,
        "converged": res.converged,
        "movement": res.movement,
        "tol": args.tol if args.tol is not None else mesh.dx / 10,
        "energy": res.energy,
        "energy_history": res.history.get("energy", []),
        "nodes": mesh.n_nodes,
        "triangles": mesh.n_triangles,
        "marches": res.marches,
        "seconds": seconds,
        "estimate": budget,
        "out": args.out,
    }
    if args.out:
        atomic_savez(args.out, generators=res.generators, labels=h.labels, values=h.values,
                     points=mesh.points, triangles=mesh.triangles, masses=res.masses,
                     weights=np.zeros(0) if res.weights is None else res.weights,
                     trajectory=res.trajectory)
    if args.report:
        atomic_write_json(args.report, report)
    if not args.quiet:
        print_json(report)
    empty = int((res.masses <= 0).sum())
    if empty:   # a generator no node is nearest to: the mesh cannot resolve K cells
        from ._common import warn

        warn("gcvt", f"{empty} of the {args.K} cells hold no mesh node (zero mass): the mesh "
                     f"of {mesh.n_nodes} nodes is too coarse for --K {args.K}; lower --dx or "
                     "--K")
    if not res.converged:   # --max-iter 0 included, as ccvt
        return not_converged("gcvt", res.message, hint="raise --max-iter or --tol")
    return 0
