"""``sphcvt cull``: remove cells from an MPAS mesh (MPAS-Tools' culled-mesh conventions).

Examples::

    sphcvt cull base_mesh.nc --mask land --out culled_mesh.nc            # an ocean mesh
    sphcvt cull base_mesh.nc --mask ocean --out land_mesh.nc             # a land mesh
    sphcvt cull base_mesh.nc --mask cullCell --out culled_mesh.nc        # the file's cullCell
    sphcvt cull base_mesh.nc --mask land_mask.nc --mask-var landmask --out culled.nc
    sphcvt cull base_mesh.nc --mask arctic.geojson --invert --out arctic.nc

``--mask`` marks the cells to remove (``land`` removes land cells); ``--invert`` keeps the
marked ones instead.  The result passes ``sphcvt check`` and comes with ``graph.info``.
"""

from __future__ import annotations

import argparse
import time

from ._common import add_force_argument, add_parser, print_json
from ._mpas_out import (add_mpas_output_arguments, check_mpas_output_arguments, warn_not_carried,
                        write_mpas_outputs)


def register(sub: argparse._SubParsersAction) -> None:
    p = add_parser(sub, "cull", help="remove cells by a mask (land/ocean/cullCell/NetCDF/GeoJSON)",
                   description="Cull an MPAS mesh: remove the cells a mask marks (the "
                   "built-in land or ocean mask, the file's cullCell, a lon/lat NetCDF mask or "
                   "GeoJSON polygons) and renumber what is left, as MPAS-Tools' "
                   "MpasCellCuller does.",
                   example=["sphcvt cull base_mesh.nc --mask land --out culled_mesh.nc",
                            "sphcvt cull x1.40962.grid.nc --mask region.geojson --invert "
                            "--target atmosphere"])
    p.add_argument("grid", metavar="GRID", help="MPAS mesh file")
    p.add_argument("--mask", required=True,
                   help="land | ocean (built-in land mask) | cullCell (the file's field) | "
                   "FILE.nc (lon/lat mask, nonzero = remove) | FILE.geojson (cells inside "
                   "are removed)")
    p.add_argument("--mask-var", default=None, help="variable of a FILE.nc mask")
    p.add_argument("--invert", action="store_true",
                   help="keep the marked cells and remove the others")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="output mesh (default culled_mesh.nc)")
    p.add_argument("--picture", metavar="FILE.png", default=None,
                   help="also draw the culled mesh on a map with its boundary cells coloured")
    add_mpas_output_arguments(p)
    p.add_argument("--quiet", action="store_true", help="do not print the summary")
    add_force_argument(p)
    p.set_defaults(func=run, graph_info=True)


def run(args: argparse.Namespace) -> int:
    import os

    from ..grids.cull import cull_mask, cull_mesh
    from ..grids.mpas import read_mpas

    t0 = time.perf_counter()
    from ..grids.check import require_mesh_file

    require_mesh_file(args.grid, "GRID")   # a folder: as sphcvt check says it
    m = args.mask
    if args.mask_var is not None and not m.lower().endswith((".nc", ".nc4", ".cdf")):
        raise ValueError(f"--mask-var applies to a NetCDF --mask FILE.nc, not to --mask {m}")
    if m not in ("land", "ocean", "cullCell"):
        if not m.lower().endswith((".nc", ".nc4", ".cdf", ".geojson", ".json")):
            raise ValueError(f"--mask must be land, ocean, cullCell, a .nc or a .geojson file, "
                             f"got {m!r}")
        if not os.path.exists(m):
            raise FileNotFoundError(f"--mask file {m!r} does not exist")
    counts = check_mpas_output_arguments(args, inputs=[(args.grid, "GRID"), (m, "--mask")])
    from ._budget import check_budget, mesh_file_estimate

    est = mesh_file_estimate(args.grid, cmd="cull", flag=f"GRID {args.grid!r}")
    if est is not None:
        check_budget(est, cmd="cull", force=args.force, quiet=args.quiet)
    mesh = read_mpas(args.grid, extra=("cullCell",), carry=True)  # static fields kept
    warn_not_carried("cull", mesh)
    from ..grids.check import without_padding
    from ..grids.subset import require_subset_fields

    mesh = without_padding(mesh)   # older MPAS padding (nCells + 1): as sphcvt check reads it
    require_subset_fields(mesh, name=f"GRID {args.grid!r}")
    try:
        cull = cull_mask(mesh, m, mask_var=args.mask_var, invert=args.invert)
        sub, info = cull_mesh(mesh, cull, history=f"sphcvt cull --mask {m}"
                              + (" --invert" if args.invert else ""))
    except ValueError as exc:
        raise ValueError(f"--mask {m}: {exc}") from None
    info.pop("maps", None)
    del mesh, cull  # the input mesh is not needed any more (large meshes)
    written = write_mpas_outputs(sub, args, counts=counts,
                                 default_name=None if args.target else "culled_mesh.nc")
    if args.picture:
        from ..plot.grid_pictures import region_map

        region_map(sub, args.picture, title=f"culled mesh: {sub.n_cells} cells")
    if not args.quiet:
        print_json({**written, **info, "seconds": time.perf_counter() - t0})
    return 0
