"""``sphcvt check FILE.nc [--json]``: validate any MPAS mesh file.

Reads ours, MPAS-Tools' (float32-limited metrics), NCAR's older ``x1.*.grid.nc`` grids,
culled, regional and planar meshes, and reports the mesh-spec invariants (errors for broken
topology or geometry, warnings for conventions), orientation, kite sums, TRiSK antisymmetry,
obtuse triangles, quality and resolution statistics (:func:`sphcvt.grids.check.check_mesh`).
Exit status: 0 when no error, 1 when a check fails, 2 when the file cannot be read as an MPAS
mesh.
"""

from __future__ import annotations

import argparse

from ._common import print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="validate an MPAS mesh file (any generator)",
                       description="Check an MPAS mesh file against the mesh specification "
                       "with tolerances chosen for the file's precision; exit 0 (pass), 1 "
                       "(fail) or 2 (not an MPAS mesh).")
    p.add_argument("file", metavar="FILE.nc", help="MPAS mesh file")
    p.add_argument("--json", action="store_true", help="print the full report as JSON")
    p.add_argument("--rtol", type=float, default=None,
                   help="tolerance of the metric checks (default: from the file's precision)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os

    from ..grids.check import check_mesh, format_report

    if not os.path.exists(args.file):
        raise FileNotFoundError(f"FILE {args.file!r} does not exist")
    if os.path.isdir(args.file):
        raise ValueError(f"FILE {args.file!r} is a folder, not an MPAS mesh file")
    if args.rtol is not None and not (args.rtol > 0):
        raise ValueError(f"--rtol must be > 0, got {args.rtol}")
    rep = check_mesh(args.file, rtol=args.rtol)
    if args.json:
        print_json(rep)
    else:
        print(format_report(rep))
    return 0 if rep["ok"] else 1
