"""``sphcvt grid``: a climate-model SCVT grid from a target resolution, written as MPAS/SCRIP/UGRID.

Examples::

    sphcvt grid --resolution 120km --format mpas --out x1.40962.grid.nc
    sphcvt grid --refine 40,-100,1500,30,120 --format mpas --out rrm.nc --checkpoint rrm.npz
    sphcvt grid --cell-width cellWidthVsLatLon.nc --format scrip --out grid.scrip.nc
    sphcvt grid --preset EC60to30 --target ocean --partitions 16,64
    sphcvt grid --resolution 240km --target atmosphere --partitions 4   # x1.10242.grid.nc
    sphcvt grid --planar-hex 40,40,10000 --periodic x --out planar.nc

The width field is one of ``--resolution`` (quasi-uniform, e.g. ``120km``; the unit is
required), ``--cell-width`` (a NetCDF lon/lat tensor grid ``cellWidth(lat, lon)`` in km,
MPAS-Tools' layout) or ``--refine lat,lon,radius_km,fine_km,coarse_km`` (a refined circle with a
tanh transition).  Before any work the arguments and output paths are checked and the size
(cells, memory, a time range) is estimated; a grid that cannot fit in memory is refused unless
``--force``.  Every file is checked against the mesh invariants before it is written; the
summary printed on stdout (JSON) holds the generation report, the invariants and the quality
report.  A run that stops before reaching ``--tol`` writes its files and exits with status 3.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

from ..errors import DegenerateInputError, InputError
from ._common import (CHECKPOINT_FORMATS, add_force_argument, add_parser,
                      add_progress_arguments, check_float, check_int, check_outputs,
                      not_converged, print_json, progress_bar, refuse_foreign_checkpoint,
                      report_quality)
from ._dask import (add_dask_arguments, check_dask_arguments, dask_client, dask_report,
                    dask_surface)
from ._ensemble import add_ensemble_arguments, grid_members, run_grid_ensemble
from ._grid_mpas import (add_grid_mpas_arguments, add_grid_sources, apply_width_options,
                         check_grid_mpas_arguments, preset_width, run_planar, write_grid_outputs)
from ._mpas_out import NETCDF_SUFFIXES  # accepted extensions of --out (every format is NetCDF)

__all__ = ["register", "width_from_args", "run", "FORMATS", "NETCDF_SUFFIXES"]

FORMATS = ("mpas", "scrip", "ugrid")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_parser(
        sub, "grid", help="resolution-driven SCVT grid -> MPAS / SCRIP / UGRID file",
        description="Generate a spherical centroidal Voronoi grid for a target cell width on "
        "the Earth's sphere and write it as an MPAS mesh, SCRIP or UGRID NetCDF file, after "
        "checking the mesh invariants.  The size (cells, memory, time) is estimated first; a "
        "grid that cannot fit in this machine's memory is refused (--force runs it anyway).",
        example=["sphcvt grid --resolution 120km --out x1.40962.grid.nc",
                 "sphcvt grid --refine 40,-100,1500,30,120 --out rrm.nc --checkpoint rrm.npz"],
        status=True)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--resolution", metavar="WIDTH",
                     help="quasi-uniform cell width with its unit, e.g. 240km, 120km, 60000m")
    src.add_argument("--cell-width", metavar="FILE.nc|MODULE:FUNCTION",
                     help="NetCDF file with cellWidth(lat, lon) in km (or m, by its units) and "
                     "lon, lat in degrees; or Python code: function(lon, lat) -> km "
                     "(degrees, vectorised), or MPAS-Tools' cellWidthVsLatLon() returning "
                     "(cellWidth, lon, lat)")
    src.add_argument("--refine", metavar="LAT,LON,RADIUS_KM,FINE_KM,COARSE_KM",
                     help="refined circle: centre, radius (km), fine and coarse widths (km)")
    add_grid_sources(src)  # --preset, --planar-hex (sphcvt.cli._grid_mpas)
    p.add_argument("--transition-km", type=float, default=None, metavar="KM",
                   help="tanh transition width for --refine (default: max(10 (coarse - fine), "
                   "coarse), which keeps the width gradient below 0.2)")
    p.add_argument("--format", default="mpas", choices=FORMATS, help="output format")
    p.add_argument("--out", default=None, metavar="FILE.nc",
                   help="output NetCDF file (.nc); required unless --target or --planar-hex "
                   "gives the MPAS default name")
    p.add_argument("--quality", metavar="FILE.json", help="also write the quality report here")
    p.add_argument("--radius", type=float, default=None,
                   help="sphere radius in m (default: 6371229, as MPAS)")
    p.add_argument("-n", "--n", "--cells", dest="cells", type=int, default=None, metavar="N",
                   help="number of cells (default: estimated from the width)")
    p.add_argument("--method", default="auto",
                   help="CVT optimizer; auto picks the best available")
    p.add_argument("--tol", type=float, default=1e-4, help="tolerance on r_rms")
    # = sphcvt.grids.generate.GRID_MAX_EVALS (not imported here: the parser stays light;
    # tests/test_grids_cli.py checks they agree)
    p.add_argument("--max-evals", type=int, default=4000, metavar="K",
                   help="cap on Voronoi evaluations")
    p.add_argument("--seed", type=int, default=0, help="random seed (>= 0)")
    p.add_argument("--no-relax", dest="relax", action="store_false",
                   help="keep the optimizer's generators as they are (default: relax the "
                   "spots it left with obtuse triangles or nearly degenerate Voronoi vertices "
                   "by local Lloyd iterations)")
    p.add_argument("--no-settle", dest="settle", action="store_false",
                   help="a variable width: let the optimizer reach --tol by itself (default: "
                   "from the 100th iteration of its finest level, once few cells are above "
                   "--tol, settle them by local Lloyd rounds, then optimise on if needed; "
                   "for --tol 1e-4 and above)")
    p.add_argument("--checkpoint", metavar="FILE.npz", help="checkpoint file")
    p.add_argument("--checkpoint-every", type=int, default=10, metavar="K",
                   help="iterations between checkpoints")
    p.add_argument("--checkpoint-seconds", type=float, default=60.0, metavar="S",
                   help="also checkpoint when S seconds have passed since the last one "
                   "(and always on Ctrl-C)")
    p.add_argument("--resume", action="store_true", help="resume from --checkpoint if present")
    p.add_argument("--ellipsoid", action="store_true",
                   help="add WGS84 cell areas and edge lengths (MPAS format; slow, geographiclib)")
    add_grid_mpas_arguments(p)  # --coast-refine, --periodic, --target, --partitions
    add_progress_arguments(p)
    add_force_argument(p)
    p.add_argument("--quiet", action="store_true",
                   help="do not print the summary (nor the size estimate)")
    add_ensemble_arguments(p)  # --seeds, --preset lists (sphcvt.cli._ensemble)
    add_dask_arguments(p)  # --dask local:N | tcp://SCHEDULER:8786 (sphcvt.cli._dask)
    p.set_defaults(func=run)


def _floats(text: str, count: int, name: str) -> list[float]:
    parts = [t.strip() for t in text.split(",")]
    if len(parts) != count:
        raise InputError(f"{name} needs {count} comma-separated numbers, got {text!r}")
    try:
        return [float(t) for t in parts]
    except ValueError:
        raise InputError(f"{name} needs {count} comma-separated numbers, got {text!r}") from None


def _flag_error(exc: Exception, flag: str) -> InputError:
    """``exc`` re-worded to name ``flag`` (the library names its Python argument)."""
    text, name = str(exc), flag.lstrip("-")
    return InputError(f"--{text}" if text.startswith(name) else f"{flag}: {text}")


def _read_cell_width(path: str):
    """:func:`~sphcvt.grids.resolution.from_netcdf` with the file checked first."""
    import os

    from ..grids import resolution as res
    from ._common import _NETCDF_MAGICS

    label = f"--cell-width file {path!r}"
    if not os.path.exists(path):
        raise FileNotFoundError(f"{label} does not exist")
    if os.path.isdir(path):
        raise InputError(f"{label} is a folder, not a file")
    with open(path, "rb") as fh:
        head = fh.read(8)
    if not any(head.startswith(m) for m in _NETCDF_MAGICS):
        what = "empty" if not head else "not a NetCDF file (no NetCDF or HDF5 header)"
        raise InputError(f"{label} is {what}; it must hold cellWidth(lat, lon) in km and lon, "
                         "lat in degrees")
    try:
        return res.from_netcdf(path)
    except InputError as exc:
        raise InputError(f"--cell-width: {exc}") from None
    except (OSError, KeyError, IndexError) as exc:
        raise InputError(f"{label} cannot be read as a NetCDF cell-width grid: {exc}") from None


def width_from_args(args: argparse.Namespace, radius: float):
    """The :class:`~sphcvt.grids.resolution.CellWidth` named by the arguments."""
    from ..grids import resolution as res

    if args.resolution is not None:
        try:
            return res.quasi_uniform(res.parse_length_km(args.resolution))
        except InputError as exc:
            raise _flag_error(exc, "--resolution") from None
    if args.cell_width is not None:
        import os

        if ":" in args.cell_width and not os.path.exists(args.cell_width):
            from ..grids.presets import from_function

            return from_function(args.cell_width)  # module:function; errors name the flag
        return _read_cell_width(args.cell_width)
    if getattr(args, "preset", None) is not None:
        try:
            return preset_width(args)
        except InputError as exc:
            raise InputError(f"--preset: {exc}") from None
    lat, lon, r, fine, coarse = _floats(args.refine, 5, "--refine")
    if not all(map(math.isfinite, (lat, lon, r, fine, coarse))):
        raise InputError(f"--refine needs finite numbers, got {args.refine!r}")
    if not -90.0 <= lat <= 90.0:
        raise InputError(f"--refine: LAT must lie in [-90, 90] degrees, got {lat:g}")
    if not -360.0 <= lon <= 360.0:   # east or west, in either convention: beyond is a typo
        raise InputError(f"--refine: LON must lie in [-360, 360] degrees, got {lon:g}")
    for name, value in (("RADIUS_KM", r), ("FINE_KM", fine), ("COARSE_KM", coarse)):
        if value <= 0:
            raise InputError(f"--refine: {name} must be > 0, got {value:g}")
    if fine > coarse:
        raise InputError(f"--refine: FINE_KM ({fine:g}) must not exceed COARSE_KM ({coarse:g})")
    try:
        width = res.refined_circle(lat, lon, r, fine, coarse, transition_km=args.transition_km,
                                   earth_radius_m=radius)
    except InputError as exc:
        raise InputError(f"--refine: {exc}") from None
    if width.h_min > 1.05 * fine and not getattr(args, "quiet", False):
        from ._common import warn

        w_km = width.spec["transition_km"]
        warn("grid", f"--refine: the width at the circle's centre is {width.h_min:.4g} km, not "
             f"FINE_KM {fine:g}: its transition ({w_km:g} km"
             + (", the default max(10 (COARSE - FINE), COARSE)" if args.transition_km is None
                else "") + f") is too wide for a radius of {r:g} km; give a larger RADIUS_KM "
             "or a smaller --transition-km")
    return width


def _size_hint(args: argparse.Namespace) -> str:
    """What to change when the grid is too large (a km/m mix-up first)."""
    if args.cells is not None:
        return "ask for fewer --cells"
    if args.resolution is not None:
        text = args.resolution.strip().lower()
        if text.endswith("m") and not text.endswith("km"):
            return (f"did you mean {text[:-1].strip()}km? Use a coarser --resolution")
        return "use a coarser --resolution"
    if args.refine is not None:
        return "use a coarser fine width or a smaller radius in --refine"
    if getattr(args, "preset", None) is not None:
        return "use a coarser --preset"
    return "use a coarser --cell-width field"


def check_arguments(args: argparse.Namespace) -> None:
    """Range checks of the numeric options and the output paths (before any work)."""
    if args.resume and not args.checkpoint:
        raise InputError("--resume needs --checkpoint FILE")
    if args.ellipsoid and args.format != "mpas":
        raise InputError("--ellipsoid is written to MPAS files only (use --format mpas)")
    if args.ellipsoid and getattr(args, "target", None) == "atmosphere":
        # the unit-sphere rescale would drop them in silence (helper-61)
        raise InputError("--ellipsoid with --target atmosphere: MPAS-Atmosphere's grid is on "
                         "the unit sphere, where areas and lengths on the WGS84 ellipsoid (m) "
                         "do not belong; leave out one of the two (--target ocean keeps "
                         "metres)")
    if getattr(args, "target", None) == "atmosphere" and args.radius is not None:
        # the unit-sphere rescale would replace it in silence (fuzz audit, stop 36)
        raise InputError(f"--radius {args.radius:g} with --target atmosphere: MPAS-Atmosphere's "
                         "grid is on the unit sphere (sphere_radius 1); leave out one of the "
                         "two (--target ocean keeps --radius)")
    if args.transition_km is not None and args.refine is None:
        raise InputError("--transition-km applies to --refine only")
    check_float(args.transition_km, "--transition-km", positive=True)
    check_float(args.radius, "--radius", positive=True)
    if args.radius is not None:
        from .._validate import sphere_radius

        sphere_radius(args.radius, name="--radius")
    check_int(args.cells, "--cells", minimum=12)
    check_float(args.tol, "--tol", minimum=0.0)
    check_int(args.max_evals, "--max-evals", minimum=1)
    check_int(args.seed, "--seed", minimum=0)
    check_int(args.checkpoint_every, "--checkpoint-every", minimum=1)
    check_float(args.checkpoint_seconds, "--checkpoint-seconds", positive=True)
    from ._mpas_out import netcdf_format_from_extension

    netcdf_format_from_extension(args)
    check_outputs((args.out, "--out", {"formats": NETCDF_SUFFIXES}),
                  (args.quality, "--quality", {"formats": {".json": "json"}}),
                  (args.checkpoint, "--checkpoint", {"formats": CHECKPOINT_FORMATS}),
                  inputs=[(getattr(args, "cell_width", None), "--cell-width")])
    refuse_foreign_checkpoint(args.checkpoint, resume=bool(args.resume), cmd="grid")
    check_dask_arguments(args)


def _export(args: argparse.Namespace, grid, width, counts) -> tuple[dict, dict]:
    """Write the grid's file(s); the invariant report and the quality report.

    Every file comes from the diagram piece by piece, checked against the mesh invariants on
    the way (before the file is renamed into place): MPAS files are written as the pieces are
    computed (:func:`sphcvt.grids.mpas.export_mpas`, ~0.3 kB per cell beyond the diagram; the
    partitions from the cell graph alone), SCRIP and UGRID files from the few variables they
    hold (:func:`sphcvt.grids.mpas.collect_mesh`).  Only ``--ellipsoid`` (geographiclib on the
    whole mesh) builds the mesh in memory.
    """
    from ..grids import build_mesh, quality_report, write_scrip, write_ugrid
    from ..grids.mpas import cell_graph_mesh, collect_mesh, export_mpas, release_memory
    from ..grids.scrip import SCRIP_FIELDS
    from ..grids.ugrid import UGRID_FIELDS
    from ._mpas_out import _FORMATS, graph_name, warn_partitions

    history = f"sphcvt grid ({width.name}, {grid.report['method']})"
    big = [c for c in (counts or ()) if c > grid.diagram.n_cells]
    if big:   # the estimate let them pass: the run is not lost for them, the mesh is written
        from ._common import warn

        warn("grid", f"--partitions {','.join(map(str, big))}: more MPI tasks than the mesh's "
             f"{grid.diagram.n_cells:,} cells; those partitions are not written")
        counts = [c for c in counts if c <= grid.diagram.n_cells]
    if args.format == "mpas" and not args.ellipsoid:
        n = grid.diagram.n_cells
        out = args.out if args.out is not None else _default_out(args, n)
        if args.out is None:
            from ._common import refuse_overwriting_inputs

            refuse_overwriting_inputs([(out, "--out (default)")],
                                      [(getattr(args, "cell_width", None), "--cell-width")])
        res = export_mpas(grid.diagram, out, width=width, history=history,
                          format=_FORMATS[args.netcdf_format], target=args.target)
        release_memory()
        invariants, quality = res["invariants"], res["quality"]
        if args.target or counts or args.netcdf_format != "auto":
            mpas_out = {"out": str(out), "target": args.target, "nCells": n,
                        "sphere_radius": res["sphere_radius"],
                        "checks_ok": bool(invariants.get("all_ok", True))}
            if counts:
                from ..grids.partition import write_partitions

                folder = os.path.dirname(os.path.abspath(out))
                mpas_out["partitions"] = write_partitions(
                    cell_graph_mesh(grid.diagram), folder, counts,
                    graph_name=graph_name(out, args.target), name="--partitions")
                mpas_out["graph"] = mpas_out["partitions"]["graph"]
                warn_partitions("grid", mpas_out)
            invariants = {"all_ok": mpas_out["checks_ok"], "mpas_outputs": mpas_out}
        return invariants, quality
    if args.format in ("scrip", "ugrid"):
        writer, names = {"scrip": (write_scrip, SCRIP_FIELDS),
                         "ugrid": (write_ugrid, UGRID_FIELDS)}[args.format]
        res = collect_mesh(grid.diagram, names=names, width=width, history=history)
        release_memory()
        fmt = {} if args.netcdf_format == "auto" else {"format": _FORMATS[args.netcdf_format]}
        writer(res["mesh"], args.out, check=False, **fmt)  # checked on the way (raises)
        return res["invariants"], res["quality"]
    # --ellipsoid: the WGS84 metrics need the whole mesh
    mesh = build_mesh(grid.diagram, width=width, ellipsoid=True, history=history)
    # the quality report before any file is in place: an interrupt after it leaves no
    # --out without its --quality (helper-61)
    quality = quality_report(mesh, width=width, diagram=grid.diagram)
    if args.target or counts or args.netcdf_format != "auto":
        mpas_out = write_grid_outputs(mesh, args, counts)  # --target, --partitions
        invariants = {"all_ok": mpas_out["checks_ok"], "mpas_outputs": mpas_out}
    else:
        from ..grids import write_mpas

        invariants = write_mpas(mesh, args.out)
    return invariants, quality


def _default_out(args: argparse.Namespace, n: int) -> str:
    """The MPAS file name when ``--out`` is not given (``--target`` picks MPAS-Tools' names)."""
    return (f"x1.{n}.grid.nc" if args.target == "atmosphere" else "base_mesh.nc"
            if args.target == "ocean" else "mesh.nc")


def _keep_generators(args: argparse.Namespace, grid) -> str:
    """Save the optimized generators of a grid whose export failed next to the output file;
    returns the sentence that says where (and what ``--resume`` would do)."""
    from .._io import atomic_save_npy

    out = args.out if args.out is not None else _default_out(args, len(grid.points))
    path = f"{out}.generators.npy"
    try:
        atomic_save_npy(path, grid.points)
    except OSError as err:
        kept = f"the optimized generators could not be saved ({err})"
    else:
        kept = (f"the optimized generators (metres, (n, 3)) are saved in {path}: "
                "sphcvt.grids.generate_grid(width, start=numpy.load(path), method='plbfgs') "
                "starts from them")
    if args.checkpoint is not None and os.path.exists(args.checkpoint):
        kept += (f"; or rerun with --resume: it continues from the checkpoint "
                 f"{args.checkpoint} (the iterations since its last write are redone)")
    return kept


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    members = grid_members(args)  # several presets or seeds: an ensemble
    if members is not None:
        check_dask_arguments(args)
        return run_grid_ensemble(args, members, run)
    check_arguments(args)  # cheap checks first: a typo costs no imports

    from ..grids import generate_grid
    from ..grids.mpas import release_memory
    from .._io import atomic_write_json
    from ..grids.resolution import MPAS_EARTH_RADIUS, estimate_cell_count
    from ..optimize import METHODS, StopRule
    from ._budget import check_budget, grid_estimate

    if args.method != "auto" and args.method not in METHODS:
        raise InputError(f"--method must be auto or one of {', '.join(METHODS)}, got "
                         f"{args.method!r}")
    radius = MPAS_EARTH_RADIUS if args.radius is None else args.radius
    counts = check_grid_mpas_arguments(args)  # --target, --partitions, --planar-hex ...
    if args.planar_hex is not None:
        return run_planar(args, counts)
    width = apply_width_options(args, width_from_args(args, radius))
    n_cells = args.cells if args.cells is not None else estimate_cell_count(width, radius=radius)
    if counts:
        from ..grids.partition import check_partition_counts

        # --cells is reached exactly; the estimate is a request (a constant width snaps to the
        # icosahedral count near it, a variable one to the cascade's)
        check_partition_counts(counts, n_cells, about=args.cells is None)
    source = (f"--cells {args.cells}" if args.cells is not None
              else f"--resolution {args.resolution}" if args.resolution is not None
              else f"--refine {args.refine}" if args.refine is not None
              else f"--preset {args.preset}" if args.preset is not None
              else f"--cell-width {args.cell_width}")
    if args.cells is None and n_cells < 12:
        if args.radius is not None:   # e.g. --resolution 480km --radius 1: metres
            raise InputError(f"--radius {radius:g} (metres) with a cell width of "
                             f"{width.h_min:g} km or more gives about {n_cells} cells, fewer "
                             "than an icosahedron's 12; --radius is in metres (a unit-sphere "
                             "MPAS mesh for MPAS-A: --target atmosphere)")
        raise InputError(f"{source}: a cell width of {width.h_min:g} km or more gives about "
                         f"{n_cells} cells on the Earth, fewer than an icosahedron's 12; ask "
                         "for a finer width")
    mpas_out = getattr(args, "format", "mpas") == "mpas"
    if getattr(args, "netcdf_format", "auto") == "cdf2" and mpas_out:
        from ..grids.mpas import cdf2_fits

        n = int(n_cells)  # about 3n edges and 2n vertices; at most 10 edges a cell (estimate)
        dims = {"nCells": n, "nEdges": 3 * n, "nVertices": 2 * n, "maxEdges": 10,
                "maxEdges2": 20, "TWO": 2, "vertexDegree": 3}
        if not cdf2_fits(dims):
            raise InputError(f"--netcdf-format cdf2 cannot hold a mesh of about {n:,} cells "
                             "(a variable of 4 GiB or more); use cdf5 or auto")
    estimate = check_budget(grid_estimate(n_cells, max_evals=args.max_evals, flag=source,
                                          hint=_size_hint(args)),
                            cmd="grid", force=args.force, quiet=args.quiet)
    if getattr(args, "check_only", False):  # an ensemble checks every member first
        args.constant_width = bool(width.constant)
        return 0
    stop = StopRule(tol=args.tol, criterion="r_rms", max_evals=args.max_evals)
    bar = progress_bar(None, desc="SCVT", enabled=args.progress)  # the postfix has the rate
    dask_info = {}
    try:
        with dask_client(args, "grid") as client:
            surface = None if client is None else dask_surface(client, radius, args)
            grid = generate_grid(width, radius=radius, n_cells=args.cells, method=args.method,
                                 stop=stop, rng=args.seed, progress=bar,
                                 checkpoint=args.checkpoint, resume=args.resume,
                                 checkpoint_every=args.checkpoint_every,
                                 checkpoint_seconds=args.checkpoint_seconds, surface=surface,
                                 relax=args.relax, settle=args.settle)
            dask_info = dask_report(surface)
    finally:
        bar.close()
    t1 = time.perf_counter()
    release_memory()  # the heap the optimizer freed goes back before the export
    from ..grids.invariants import MeshInvariantError

    try:
        invariants, quality = _export(args, grid, width, counts)
    except (MeshInvariantError, DegenerateInputError) as exc:
        # the optimisation may have taken an hour: keep its result before reporting
        raise type(exc)(f"{exc}; {_keep_generators(args, grid)}") from exc
    if args.quality:
        atomic_write_json(args.quality, quality)
    summary = {
        "out": str(Path(args.out)) if args.out is not None else invariants["mpas_outputs"]["out"],
        "format": args.format,
        "generation": grid.report,
        "invariants_ok": bool(invariants.get("all_ok", False)),
        "invariants": invariants,
        "quality": quality,
        "estimate": estimate,
        "seconds": {"generate": t1 - t0, "export": time.perf_counter() - t1,
                    "total": time.perf_counter() - t0},
    }
    if dask_info:
        summary["dask"] = dask_info
    if not args.quiet:
        print_json(summary)
    report_quality("grid", quality.get("verdict"))
    if not grid.report.get("converged", True):
        return not_converged("grid", grid.report.get("message", "not converged"),
                             evaluations=grid.report.get("evaluations"),
                             hint="raise --max-evals or --tol, or resume with --checkpoint")
    return 0
