"""``sphcvt voronoi POINTS.npy --json``: build a spherical Voronoi diagram and summarise it."""

from __future__ import annotations

import argparse
import time

from ..sphere.voronoi import SphereVoronoi
from ._common import load_points, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("voronoi", help="Voronoi diagram of points on a sphere; print a summary",
                       description="Build the spherical Voronoi diagram of POINTS and print a "
                       "summary (n_cells, n_vertices, n_edges, area_total, area_min, area_max, "
                       "seconds).")
    p.add_argument("points", metavar="POINTS", help=".npy (n, 3) or text with 3-4 columns")
    p.add_argument("--radius", type=float, default=None,
                   help="sphere radius (default: 1 with --normalize, else the mean norm of the points)")
    p.add_argument("--normalize", action="store_true", help="project the points to the sphere")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--surface", default="sphere", metavar="SURFACE",
                   help="sphere (default), torus[:R,r], developable or mesh:FILE: on the "
                   "others the restricted Voronoi diagram is summarised (cells, pieces, "
                   "cells of several components, areas)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    if getattr(args, "surface", "sphere") != "sphere":
        return _run_restricted(args)
    pts, _ = load_points(args.points)
    radius = args.radius
    if radius is None:
        norms = np.linalg.norm(pts, axis=1) if pts.size else np.ones(1)
        radius = 1.0 if args.normalize else float(np.mean(norms))
    t0 = time.perf_counter()
    vor = SphereVoronoi(pts, radius=radius, normalize=args.normalize)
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
    pts = surface.validate_points(pts, normalize=args.normalize, name="POINTS")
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
