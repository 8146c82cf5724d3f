"""``sphcvt check FILE.nc [--json]``: validate any MPAS mesh file, or a UGRID, SCRIP or ESMF
mesh file.

MPAS meshes: reads ours, MPAS-Tools' (float32-limited metrics), NCAR's older ``x1.*.grid.nc`` grids,
culled, regional and planar meshes, and reports the mesh-spec invariants (errors for broken
topology or geometry, warnings for conventions), orientation, kite sums, TRiSK antisymmetry,
obtuse triangles, quality and resolution statistics (:func:`sphcvt.grids.check.check_mesh`).
UGRID, SCRIP and ESMF unstructured files (uxarray's, CDO's, ESMF's, ours): node indices,
padding, counter-clockwise cells, edges shared by two cells run oppositely, Euler
characteristic and total area of a closed sphere, stored areas, centres inside their cells and
UGRID's connectivities (:func:`sphcvt.grids.check_cells.check_cell_polygons`).
Exit status: 0 when no error, 1 when a check fails, 2 when the file cannot be read as any of
these.
"""

from __future__ import annotations

import argparse

from ._common import add_force_argument, add_parser, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = add_parser(sub, "check", help="validate an MPAS, UGRID, SCRIP or ESMF mesh file (any "
                   "generator)",
                   description="Check an MPAS mesh file against the mesh specification, "
                   "or a UGRID, SCRIP or ESMF unstructured mesh file against its "
                   "conventions (indices, orientation, shared edges, areas), with "
                   "tolerances chosen for the file's precision; exit 0 (pass), 1 (fail) "
                   "or 2 (none of these formats).",
                   example=["sphcvt check x1.40962.grid.nc",
                            "sphcvt check scrip.nc --json > report.json"])
    p.add_argument("file", metavar="FILE.nc", help="MPAS, UGRID, SCRIP or ESMF mesh file")
    p.add_argument("--json", action="store_true", help="print the full report as JSON")
    p.add_argument("--rtol", type=float, default=None,
                   help="tolerance of the metric checks (default: from the file's precision)")
    add_force_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os

    from ..grids.check import format_report
    from ..grids.check_cells import check_grid_file

    if not os.path.exists(args.file):
        raise FileNotFoundError(f"FILE {args.file!r} does not exist")
    if os.path.isdir(args.file):
        raise ValueError(f"FILE {args.file!r} is a folder, not a mesh file")
    if args.rtol is not None and not (args.rtol > 0):
        raise ValueError(f"--rtol must be > 0, got {args.rtol}")
    from ._budget import check_budget, mesh_file_estimate

    est = mesh_file_estimate(args.file, cmd="check", flag=f"FILE {args.file!r}")
    if est is not None:   # a file too large for this machine is refused before it is read
        check_budget(est, cmd="check", force=args.force, quiet=args.json)
    rep = check_grid_file(args.file, rtol=args.rtol)
    if args.json:
        print_json(rep)
    else:
        print(format_report(rep))
    return 0 if rep["ok"] else 1
