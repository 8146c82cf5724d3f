"""``sphcvt voronoi POINTS --json``: build a spherical Voronoi diagram and summarise it."""

from __future__ import annotations

import argparse
import time

from ._common import (add_force_argument, add_parser, check_float, load_points, print_json,
                      sphere_points)


def register(sub: argparse._SubParsersAction) -> None:
    p = add_parser(
        sub, "voronoi", help="Voronoi diagram of points on a surface; print a summary",
        description="Build the Voronoi diagram of POINTS on the sphere (default) or, with "
        "--surface, the restricted Voronoi diagram on a torus, the developable surface or a "
        "triangle mesh, and print a summary (sphere: n_cells, n_vertices, n_edges, "
        "area_total, area_min, area_max, seconds; other surfaces: cells, pieces, cells of "
        "several components, areas).  Points off the sphere by at most 1e-6 (relative; e.g. "
        "rounded coordinates) are projected onto it with a warning, as scipy's "
        "SphericalVoronoi accepts them.",
        example="sphcvt voronoi points.npy --json")
    p.add_argument("points", metavar="POINTS",
                   help=".npy/.npz (n, 3) array or text with 3-4 columns (x y z [w]; a fourth column, "
                        "e.g. quadrature weights, is read and ignored here)")
    p.add_argument("--radius", type=float, default=None,
                   help="sphere radius (default: 1 with --normalize or where every point is "
                   "within 1e-6 of it, else the median norm of the points, or their mid-range "
                   "where only that holds them all within 1e-6)")
    p.add_argument("--normalize", action="store_true", help="project the points to the sphere")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--surface", default="sphere", metavar="SURFACE",
                   help="sphere (default), torus[:R,r], developable or mesh:FILE: on the "
                   "others the restricted Voronoi diagram is summarised (cells, pieces, "
                   "cells of several components, areas)")
    add_force_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ._budget import check_budget, voronoi_estimate

    check_float(args.radius, "--radius", positive=True)
    if args.radius is not None:
        from .._validate import sphere_radius

        sphere_radius(args.radius, name="--radius")
    if str(getattr(args, "surface", "sphere")).strip().lower() != "sphere":
        return _run_restricted(args)
    pts, _ = load_points(args.points)
    check_budget(voronoi_estimate(len(pts), flag=f"POINTS {args.points}"), cmd="voronoi",
                 force=args.force)
    pts, radius = sphere_points(pts, cmd="voronoi", radius=args.radius,
                                normalize=args.normalize)

    from ..sphere.voronoi import SphereVoronoi
    t0 = time.perf_counter()
    vor = SphereVoronoi(pts, radius=radius)
    summary = vor.summary()
    summary["seconds"] = time.perf_counter() - t0
    if args.json:
        print_json(summary)
    else:
        for k, v in summary.items():
            print(f"{k:>12}: {v}")
    return 0


def _run_restricted(args: argparse.Namespace) -> int:
    """The summary of a restricted Voronoi diagram on ``--surface``."""
    from ..errors import InputError
    from ..surfaces import parse_surface

    surface = parse_surface(args.surface, name="--surface")
    if surface.dim != 3:
        raise InputError(f"--surface {args.surface!r}: sphcvt voronoi summarises diagrams on "
                         "surfaces in R^3 (sphere, torus, developable, mesh)")
    if args.radius is not None:
        raise InputError("--radius applies to the sphere only")
    pts, _ = load_points(args.points)
    from ._budget import check_budget, voronoi_estimate
    from ._common import surface_points

    check_budget(voronoi_estimate(len(pts), flag=f"POINTS {args.points}"), cmd="voronoi",
                 force=args.force)
    pts = surface_points(surface, pts, normalize=args.normalize, name="POINTS")
    t0 = time.perf_counter()
    summary = surface.tessellate(pts).summary()
    summary["surface"] = args.surface
    summary["seconds"] = time.perf_counter() - t0
    if args.json:
        print_json(summary)
    else:
        for k, v in summary.items():
            print(f"{k:>22}: {v}")
    return 0
