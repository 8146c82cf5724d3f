"""``sphcvt grid``: a climate-model SCVT grid from a target resolution, written as MPAS/SCRIP/UGRID.

Examples::

    sphcvt grid --resolution 120km --format mpas --out x1.40962.grid.nc
    sphcvt grid --refine 40,-100,1500,30,120 --format mpas --out rrm.nc --checkpoint rrm.npz
    sphcvt grid --cell-width cellWidthVsLatLon.nc --format scrip --out grid.scrip.nc
    sphcvt grid --preset EC60to30 --target ocean --partitions 16,64
    sphcvt grid --resolution 240km --target atmosphere --partitions 4   # x1.10242.grid.nc
    sphcvt grid --planar-hex 40,40,10000 --periodic x --out planar.nc

The width field is one of ``--resolution`` (quasi-uniform, e.g. ``120km``), ``--cell-width``
(a NetCDF lon/lat tensor grid ``cellWidth(lat, lon)`` in km, MPAS-Tools' layout) or
``--refine lat,lon,radius_km,fine_km,coarse_km`` (a refined circle with a tanh transition).
Every file is checked against the mesh invariants before it is written; the summary printed
on stdout (JSON) holds the generation report, the invariants and the quality report.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..errors import InputError
from ._common import add_progress_arguments, print_json, progress_bar
from ._grid_mpas import (add_grid_mpas_arguments, add_grid_sources, apply_width_options,
                         check_grid_mpas_arguments, preset_width, run_planar, write_grid_outputs)

__all__ = ["register", "width_from_args", "run"]

FORMATS = ("mpas", "scrip", "ugrid")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "grid", help="resolution-driven SCVT grid -> MPAS / SCRIP / UGRID file",
        description="Generate a spherical centroidal Voronoi grid for a target cell width on "
        "the Earth's sphere and write it as an MPAS mesh, SCRIP or UGRID file, after checking "
        "the mesh invariants.", formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--resolution", metavar="WIDTH",
                     help="quasi-uniform cell width, e.g. 240km, 120km, 60km, 30km")
    src.add_argument("--cell-width", metavar="FILE.nc",
                     help="NetCDF file with cellWidth(lat, lon) in km and lon, lat in degrees")
    src.add_argument("--refine", metavar="LAT,LON,RADIUS_KM,FINE_KM,COARSE_KM",
                     help="refined circle: centre, radius (km), fine and coarse widths (km)")
    add_grid_sources(src)  # --preset, --planar-hex (sphcvt.cli._grid_mpas)
    p.add_argument("--transition-km", type=float, default=None,
                   help="tanh transition width for --refine (default 5 (coarse - fine))")
    p.add_argument("--format", default="mpas", choices=FORMATS, help="output format")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="output NetCDF file (MPAS: default from --target)")
    p.add_argument("--quality", metavar="FILE.json", help="also write the quality report here")
    p.add_argument("--radius", type=float, default=None,
                   help="sphere radius in m (default 6371229, as MPAS)")
    p.add_argument("--cells", type=int, default=None,
                   help="number of cells (default: estimated from the width)")
    p.add_argument("--method", default="auto", help="CVT optimizer (auto: best available)")
    p.add_argument("--tol", type=float, default=1e-4, help="tolerance on r_rms")
    p.add_argument("--max-evals", type=int, default=200, help="cap on Voronoi evaluations")
    p.add_argument("--seed", type=int, default=0, help="random seed (>= 0)")
    p.add_argument("--checkpoint", metavar="FILE.npz", help="checkpoint file")
    p.add_argument("--checkpoint-every", type=int, default=10,
                   help="iterations between checkpoints")
    p.add_argument("--resume", action="store_true", help="resume from --checkpoint if present")
    p.add_argument("--ellipsoid", action="store_true",
                   help="add WGS84 cell areas and edge lengths (MPAS format; slow, geographiclib)")
    add_grid_mpas_arguments(p)  # --coast-refine, --periodic, --target, --partitions
    add_progress_arguments(p)
    p.add_argument("--quiet", action="store_true", help="do not print the summary")
    p.set_defaults(func=run)


def _floats(text: str, count: int, name: str) -> list[float]:
    parts = [t.strip() for t in text.split(",")]
    if len(parts) != count:
        raise InputError(f"{name} needs {count} comma-separated numbers, got {text!r}")
    try:
        return [float(t) for t in parts]
    except ValueError:
        raise InputError(f"{name} needs {count} comma-separated numbers, got {text!r}") from None


def width_from_args(args: argparse.Namespace, radius: float):
    """The :class:`~sphcvt.grids.resolution.CellWidth` named by the arguments."""
    from ..grids import resolution as res

    if args.resolution is not None:
        return res.quasi_uniform(res.parse_length_km(args.resolution))
    if args.cell_width is not None:
        from ..grids.presets import width_from_spec

        return width_from_spec(args.cell_width)  # NetCDF cellWidth(lat, lon) or module:function
    if getattr(args, "preset", None) is not None:
        return preset_width(args)
    lat, lon, r, fine, coarse = _floats(args.refine, 5, "--refine")
    return res.refined_circle(lat, lon, r, fine, coarse, transition_km=args.transition_km,
                              earth_radius_m=radius)


def run(args: argparse.Namespace) -> int:
    from ..grids import (build_mesh, generate_grid, quality_report, write_mpas, write_scrip,
                         write_ugrid)
    from .._io import atomic_write_json
    from ..grids.resolution import MPAS_EARTH_RADIUS
    from ..optimize import StopRule

    t0 = time.perf_counter()
    radius = MPAS_EARTH_RADIUS if args.radius is None else args.radius
    if args.resume and not args.checkpoint:
        raise InputError("--resume needs --checkpoint FILE")
    if args.ellipsoid and args.format != "mpas":
        raise InputError("--ellipsoid is written to MPAS files only (use --format mpas)")
    counts = check_grid_mpas_arguments(args)
    if args.planar_hex is not None:
        return run_planar(args, counts)
    width = apply_width_options(args, width_from_args(args, radius))
    stop = StopRule(tol=args.tol, criterion="r_rms", max_evals=args.max_evals)
    bar = progress_bar(args.max_evals, desc="SCVT", enabled=args.progress)
    try:
        grid = generate_grid(width, radius=radius, n_cells=args.cells, method=args.method,
                             stop=stop, rng=args.seed, progress=bar,
                             checkpoint=args.checkpoint, resume=args.resume,
                             checkpoint_every=args.checkpoint_every)
    finally:
        bar.close()
    t1 = time.perf_counter()
    mesh = build_mesh(grid.diagram, width=width, ellipsoid=args.ellipsoid,
                      history=f"sphcvt grid ({width.name}, {grid.report['method']})")
    writer = {"mpas": write_mpas, "scrip": write_scrip, "ugrid": write_ugrid}[args.format]
    if args.format == "mpas" and (args.target or counts or args.netcdf_format != "auto"):
        mpas_out = write_grid_outputs(mesh, args, counts)  # --target, --partitions
        invariants = {"all_ok": mpas_out["checks_ok"], "mpas_outputs": mpas_out}
    else:
        invariants = writer(mesh, args.out)
    quality = quality_report(mesh, width=width, diagram=grid.diagram)
    if args.quality:
        atomic_write_json(args.quality, quality)
    summary = {
        "out": str(Path(args.out)),
        "format": args.format,
        "generation": grid.report,
        "invariants_ok": bool(invariants.get("all_ok", False)),
        "invariants": invariants,
        "quality": quality,
        "seconds": {"generate": t1 - t0, "export": time.perf_counter() - t1,
                    "total": time.perf_counter() - t0},
    }
    if not args.quiet:
        print_json(summary)
    return 0
