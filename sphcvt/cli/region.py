"""``sphcvt region``: regional (limited-area) MPAS meshes, as MPAS-Limited-Area's
``create_region`` makes them, from any global grid -- or generated directly.

Examples::

    sphcvt region x1.40962.grid.nc --circle 40,-105,1500 --out colorado.grid.nc
    sphcvt region x1.40962.grid.nc --ellipse 38,138,1580,1000,45 --out japan.grid.nc
    sphcvt region x1.40962.grid.nc --polygon conus.custom.pts --out conus.grid.nc
    sphcvt region x1.40962.grid.nc --polygon arctic.geojson --layers 7 --partitions 4,16
    sphcvt region --scvt 60,240 --circle 40,-105,1500 --out lam.grid.nc

The cut keeps the cells whose centre lies in the region and 7 (``--layers``) rows around it,
with ``bdyMaskCell/Edge/Vertex`` (0 inside, 1-5 relaxation, 6-7 specified), reindexed
connectivity and ``graph.info``.  ``--scvt FINE_KM,COARSE_KM`` generates the global SCVT
(refined in the region, coarsening outward) instead of reading GRID, then cuts it.
"""

from __future__ import annotations

import argparse
import re
import time

from ._common import (EXIT_INPUT, EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, EXIT_OK,
                      add_force_argument, add_parser, add_progress_arguments, print_json,
                      progress_bar, warn)
from ._mpas_out import (add_mpas_output_arguments, check_mpas_output_arguments, warn_not_carried,
                        write_mpas_outputs)


REGION_STATUS = f"""exit status:
  {EXIT_OK}    success
  {EXIT_INPUT}    bad arguments or input; nothing was computed
  {EXIT_NOT_CONVERGED}    --scvt: the optimizer stopped at --max-evals before r_rms 1e-4; the mesh is
       written and the summary says converged: false
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C)"""


def register(sub: argparse._SubParsersAction) -> None:
    p = add_parser(sub, "region", help="regional (limited-area) mesh with boundary layers",
                   description="Cut a regional MPAS mesh with MPAS-Limited-Area's "
                   "bdyMask layers from a global mesh, or generate one directly.",
                   example=["sphcvt region x1.40962.grid.nc --circle 40,-105,1500 "
                            "--out conus.grid.nc",
                            "sphcvt region --scvt 60,240 --circle 40,-105,1500 "
                            "--out lam.grid.nc"],
                   status=REGION_STATUS)
    p.add_argument("grid", metavar="GRID", nargs="?", default=None,
                   help="global MPAS mesh file (omit with --scvt); a culled or regional "
                   "one only where the region and its layers stay clear of its boundary")
    shape = p.add_mutually_exclusive_group(required=True)
    shape.add_argument("--circle", metavar="LAT,LON,RADIUS_KM", help="circle")
    shape.add_argument("--ellipse", metavar="LAT,LON,SEMIMAJOR_KM,SEMIMINOR_KM[,ORIENT_DEG]",
                       help="ellipse, major axis ORIENT_DEG clockwise from north")
    shape.add_argument("--polygon", metavar="FILE.pts|FILE.geojson",
                       help="MPAS-Limited-Area points file (custom/circle/ellipse/channel) "
                       "or GeoJSON (Multi)Polygon")
    p.add_argument("--layers", type=int, default=7,
                   help="boundary rows (1-7; MPAS-A needs 7: 5 relaxation + 2 specified)")
    p.add_argument("--name", default=None, help="region name (default: from the shape)")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="output mesh (default <name>.grid.nc, whatever --target)")
    p.add_argument("--scvt", metavar="FINE_KM,COARSE_KM", default=None,
                   help="generate the global SCVT refined in the region instead of reading "
                   "GRID")
    p.add_argument("--transition-km", type=float, default=None,
                   help="--scvt: width of the fine-to-coarse transition (km)")
    p.add_argument("--cells", type=int, default=None, help="--scvt: number of cells")
    p.add_argument("--max-evals", type=int, default=4000,
                   help="--scvt: cap on Voronoi evaluations (as sphcvt grid; exit 3 when it "
                   "stops the run before r_rms 1e-4)")
    p.add_argument("--seed", type=int, default=0, help="--scvt: random seed")
    p.add_argument("--no-relax", dest="relax", action="store_false",
                   help="--scvt: keep the optimizer's generators (default: relax the spots a "
                   "converged run leaves with obtuse triangles, as sphcvt grid)")
    p.add_argument("--no-settle", dest="settle", action="store_false",
                   help="--scvt: no local settling of the finest level's residual (as "
                   "sphcvt grid --no-settle)")
    p.add_argument("--picture", metavar="FILE.png", default=None,
                   help="also draw the region on a map, boundary layers coloured")
    add_mpas_output_arguments(p, names=False)
    add_progress_arguments(p)
    p.add_argument("--quiet", action="store_true", help="do not print the summary")
    add_force_argument(p)
    p.set_defaults(func=run, graph_info=True)


def _floats(text, lo, hi, flag):
    parts = [t.strip() for t in str(text).split(",")]
    if not lo <= len(parts) <= hi:
        raise ValueError(f"{flag} needs {lo if lo == hi else f'{lo} to {hi}'} comma-separated "
                         f"numbers, got {text!r}")
    try:
        return [float(t) for t in parts]
    except ValueError:
        raise ValueError(f"{flag} needs numbers, got {text!r}") from None


def region_from_args(args):
    """The :class:`~sphcvt.grids.regions.Region` named by ``--circle/--ellipse/--polygon``."""
    import os

    from ..grids import regions as R

    if args.circle is not None:
        lat, lon, r = _floats(args.circle, 3, 3, "--circle")
        try:
            return R.Circle(lat, lon, r, name=args.name or "circle")
        except ValueError as exc:
            raise ValueError(f"--circle: {exc}") from None
    if args.ellipse is not None:
        v = _floats(args.ellipse, 4, 5, "--ellipse")
        try:
            return R.Ellipse(v[0], v[1], v[2], v[3], v[4] if len(v) > 4 else 0.0,
                             name=args.name or "ellipse")
        except ValueError as exc:
            raise ValueError(f"--ellipse: {exc}") from None
    if not os.path.exists(args.polygon):
        raise FileNotFoundError(f"--polygon file {args.polygon!r} does not exist")
    try:
        reg = R.read_region(args.polygon)
    except ValueError as exc:
        raise ValueError(f"--polygon: {exc}") from None
    if args.name:
        reg.name = args.name
    return reg


def run(args: argparse.Namespace) -> int:
    import os

    from ..grids.region import MAX_LAYERS, regional_mesh, regional_scvt

    t0 = time.perf_counter()
    if not 1 <= args.layers <= MAX_LAYERS:
        raise ValueError(f"--layers must be in [1, {MAX_LAYERS}], got {args.layers}")
    if args.scvt is None and args.grid is None:
        raise ValueError("give GRID (a global MPAS mesh) or --scvt FINE_KM,COARSE_KM")
    if args.scvt is not None and args.grid is not None:
        raise ValueError("give either GRID or --scvt, not both")
    if args.grid is not None:
        unused = [flag for flag, value in (("--cells", args.cells),
                                           ("--transition-km", args.transition_km))
                  if value is not None]
        if unused:
            verb = "applies" if len(unused) == 1 else "apply"
            raise ValueError(f"{', '.join(unused)} {verb} to --scvt only (a cut of GRID keeps "
                             "its cells)")
    if args.grid is not None:
        from ..grids.check import require_mesh_file

        require_mesh_file(args.grid, "GRID")   # a folder: as sphcvt check says it
    counts = check_mpas_output_arguments(args, inputs=[(args.grid, "GRID")])
    region = region_from_args(args)
    if args.out is None:
        # the default name, MPAS-Limited-Area's <name>.grid.nc, checked against the inputs now
        # (a GRID called so had been overwritten by its own cut)
        from ._common import refuse_overwriting_inputs

        # a region's name may hold path separators or other characters files cannot have
        safe = re.sub(r"[^A-Za-z0-9._+-]+", "_", str(region.name)).strip("._") or "region"
        args.out = f"{safe}.grid.nc"
        refuse_overwriting_inputs([(args.out, "--out (default)")], [(args.grid, "GRID")])
    timings = {}
    if args.scvt is not None:
        from ..optimize import StopRule

        fine, coarse = _floats(args.scvt, 2, 2, "--scvt")
        if not (fine > 0 and coarse >= fine):
            raise ValueError(f"--scvt needs 0 < FINE_KM <= COARSE_KM, got {args.scvt!r}")
        from ._common import check_float, check_int

        check_int(args.cells, "--cells", minimum=4)
        check_int(args.max_evals, "--max-evals", minimum=1)
        check_int(args.seed, "--seed", minimum=0)
        check_float(args.transition_km, "--transition-km", positive=True)
        from ..grids.presets import region_width
        from ..grids.resolution import estimate_cell_count
        from ._budget import check_budget, grid_estimate

        width = region_width(region, fine, coarse, transition_km=args.transition_km)
        n_est = args.cells if args.cells is not None else estimate_cell_count(width)
        check_budget(grid_estimate(n_est, max_evals=args.max_evals, flag=f"--scvt {args.scvt}",
                                   hint="ask for coarser widths"),
                     cmd="region", force=args.force, quiet=args.quiet)
        bar = progress_bar(args.max_evals, desc="SCVT", enabled=args.progress)
        try:
            mesh, info, _ = regional_scvt(region, fine, coarse, width=width,
                                          layers=args.layers, n_cells=args.cells,
                                          stop=StopRule(tol=1e-4, criterion="r_rms",
                                                        max_evals=args.max_evals),
                                          rng=args.seed, progress=bar, relax=args.relax,
                                          settle=args.settle)
        finally:
            bar.close()
    else:
        from ..grids.mpas import read_mpas
        from ._budget import check_budget, mesh_file_estimate

        est = mesh_file_estimate(args.grid, cmd="region", flag=f"GRID {args.grid!r}")
        if est is not None:
            check_budget(est, cmd="region", force=args.force, quiet=args.quiet)
        t = time.perf_counter()
        glob = read_mpas(args.grid, carry=True)  # a static file's fields are kept
        warn_not_carried("region", glob)
        from ..grids.check import without_padding
        from ..grids.subset import require_subset_fields

        glob = without_padding(glob)   # older MPAS padding (nCells + 1), as check reads it
        require_subset_fields(glob, name=f"GRID {args.grid!r}")
        timings["read"] = time.perf_counter() - t
        t = time.perf_counter()
        mesh, info = regional_mesh(glob, region, layers=args.layers,
                                   name=f"GRID {args.grid!r}")
        timings["cut"] = time.perf_counter() - t
        if info.get("inside_cells", 0) > 0.5 * glob.n_cells:
            warn("region", f"the region holds {info['inside_cells']} of the {glob.n_cells} "
                 "cell centres, more than half the mesh: if its points run clockwise, reverse "
                 "them (the interior is on the left of a counter-clockwise ring) or give an "
                 "inside point (Point: in a .pts file)")
        del glob  # the input mesh is not needed any more (large meshes)
    info.pop("maps", None)
    t = time.perf_counter()
    # MPAS-Limited-Area names the graph file after the region: <name>.graph.info
    written = write_mpas_outputs(mesh, args, counts=counts, named_graph=True)
    timings["write"] = time.perf_counter() - t
    if args.picture:
        from ..plot.grid_pictures import region_map

        region_map(mesh, args.picture, title=f"{region.name}: {mesh.n_cells} cells, "
                   f"{args.layers} boundary layers")
    timings["total"] = time.perf_counter() - t0
    if not args.quiet:
        print_json({**written, **info, "seconds": timings})
    gen = info.get("generation") or {}
    if args.scvt is not None and gen.get("converged") is False:   # as sphcvt grid: exit 3
        from ._common import not_converged

        return not_converged("region", f"r_rms = {gen.get('r_rms', float('nan')):.3e} "
                             f"(tol 1.0e-04)", evaluations=gen.get("evaluations"),
                             hint="raise --max-evals")
    return 0
