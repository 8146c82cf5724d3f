"""``sphcvt demo``: the README's main job -- a 120 km quasi-uniform MPAS mesh with its quality
report and pictures, written into ``data_out/``.

Steps: the 40 962-cell icosahedral start (a vertex on each pole, as the MPAS ``x1.40962`` mesh),
a few iterations of the best available CVT optimizer, the MPAS mesh fields, the invariant
checks, the MPAS file, the quality report (JSON), a lon/lat map, an orthographic globe and
quality histograms.  Prints a JSON summary with the time of each step.
"""

from __future__ import annotations

import argparse
import time

from ._common import (add_force_argument, add_parser, add_progress_arguments, check_float,
                      check_int, check_output, not_converged, print_json, progress_bar,
                      report_quality, warn)

#: the MPAS variables the pictures draw (sphcvt.plot.grid_pictures)
PICTURE_FIELDS = ("xCell", "yCell", "zCell", "latCell", "lonCell", "latVertex", "lonVertex",
                  "nEdgesOnCell", "verticesOnCell", "cellsOnVertex", "dcEdge", "areaCell",
                  "cellQuality", "gridSpacing", "triangleAngleQuality")


def register(sub: argparse._SubParsersAction) -> None:
    p = add_parser(
        sub, "demo", help="the main job on defaults: a 120 km MPAS mesh, its quality report "
        "and pictures in data_out/",
        description="Generate a quasi-uniform SCVT mesh (120 km: the 40,962 cells of MPAS's "
        "x1.40962 mesh, from the icosahedral start), write it as an MPAS mesh file with its "
        "quality report (JSON), and draw a lon/lat map and an orthographic globe of the cell "
        "width and histograms of the quality measures, all into --out.  Prints a JSON summary "
        "with the time of each step.  About 10 s on 2 cores.",
        example=["sphcvt demo", "sphcvt demo --resolution 240km --out /tmp/qu240"],
        status=True)
    p.add_argument("--out", default="data_out", metavar="FOLDER", help="output folder")
    p.add_argument("--resolution", default="120km", metavar="WIDTH",
                   help="quasi-uniform cell width with its unit (km or m)")
    p.add_argument("--max-evals", type=int, default=40, metavar="K",
                   help="cap on Voronoi evaluations of the optimizer")
    p.add_argument("--tol", type=float, default=1e-6, help="tolerance on r_rms")
    p.add_argument("--no-pictures", action="store_true", help="skip the pictures")
    add_progress_arguments(p)
    add_force_argument(p)
    p.add_argument("--quiet", action="store_true",
                   help="do not print the summary (nor the size estimate)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    check_int(args.max_evals, "--max-evals", minimum=1)  # cheap checks first
    check_float(args.tol, "--tol", minimum=0.0)
    out = check_output(args.out, "--out", folder=True)

    from ..errors import InputError
    from ..grids import estimate_cell_count, generate_grid, parse_length_km, quasi_uniform
    from .._io import atomic_write_json
    from ..grids.mpas import export_mpas, release_memory
    from ..optimize import StopRule
    from ._budget import check_budget, grid_estimate
    try:
        width = quasi_uniform(parse_length_km(args.resolution))
    except InputError as exc:
        raise InputError(f"--{exc}" if str(exc).startswith("resolution") else
                         f"--resolution: {exc}") from None
    n_cells = estimate_cell_count(width)
    hint = "use a coarser --resolution"
    text = args.resolution.strip().lower()
    if text.endswith("m") and not text.endswith("km"):
        hint = f"did you mean {text[:-1].strip()}km? Use a coarser --resolution"
    estimate = check_budget(grid_estimate(n_cells, max_evals=args.max_evals,
                                          flag=f"--resolution {args.resolution}",
                                          pictures=not args.no_pictures, hint=hint),
                            cmd="demo", force=args.force, quiet=args.quiet)
    out.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    t = time.perf_counter()
    bar = progress_bar(None, desc=f"SCVT {width.name}", enabled=args.progress)
    try:
        grid = generate_grid(width, stop=StopRule(tol=args.tol, criterion="r_rms",
                                                  max_evals=args.max_evals), progress=bar)
    finally:
        bar.close()
    seconds["generate"] = time.perf_counter() - t
    release_memory()  # the heap the optimizer freed goes back before the export
    stem = f"demo_{width.name}_{grid.diagram.n_cells}"
    history = f"sphcvt demo ({width.name}, {grid.report['method']})"
    mesh_path = out / f"{stem}.mpas.nc"
    t = time.perf_counter()
    # the file, its checks and the quality report from pieces of the mesh, never held whole;
    # the pictures keep the few variables they draw, gathered from the same pieces
    res = export_mpas(grid.diagram, mesh_path, width=width, history=history,
                      keep=None if args.no_pictures else PICTURE_FIELDS)
    invariants, quality, mesh = res["invariants"], res["quality"], res.get("mesh")
    seconds["mesh_fields_invariants_write_quality"] = time.perf_counter() - t
    quality_path = out / f"{stem}.quality.json"
    atomic_write_json(quality_path, {"generation": grid.report, "invariants": invariants,
                                     "quality": quality})
    pictures: dict[str, str] = {}
    if not args.no_pictures:
        from ..plot.grid_pictures import globe_picture, lonlat_map, quality_histograms

        t = time.perf_counter()
        pictures["map"] = str(out / f"{stem}.map.png")
        lonlat_map(mesh, pictures["map"],
                   title=f"{width.name} SCVT, {mesh.n_cells} cells: achieved cell width")
        pictures["quality"] = str(out / f"{stem}.quality.png")
        quality_histograms(mesh, pictures["quality"], width=width)
        seconds["pictures_matplotlib"] = time.perf_counter() - t
        t = time.perf_counter()
        try:
            pictures["globe"] = str(out / f"{stem}.globe.png")
            globe_picture(mesh, pictures["globe"], diagram=grid.diagram,
                          title=f"{width.name} SCVT, {mesh.n_cells} cells: achieved cell width")
        except (ImportError, RuntimeError, OSError) as exc:  # no renderer / no EGL here
            pictures.pop("globe")
            pictures["globe_error"] = f"{type(exc).__name__}: {exc}"
            warn("demo", f"no globe picture (off-screen rendering failed: {exc}); on Debian: "
                 "apt-get install libegl1 libgl1-mesa-dri")
        seconds["picture_globe"] = time.perf_counter() - t
    seconds["total"] = time.perf_counter() - t_start
    summary = {
        "mesh": str(mesh_path),
        "quality_report": str(quality_path),
        "pictures": pictures,
        "nCells": quality["nCells"],
        "nEdges": quality["nEdges"],
        "nVertices": quality["nVertices"],
        "method": grid.report["method"],
        "iterations": grid.report["iterations"],
        "r_rms": quality.get("r_rms"),
        "r_max": quality.get("r_max"),
        "invariants_ok": bool(invariants.get("all_ok", False)),
        "obtuse_triangles": quality["obtuse_triangles"],
        "hexagon_share": quality["hexagon_share"],
        "cellQuality_min": quality["cellQuality"]["min"],
        "quality_acceptable": quality["verdict"]["acceptable"],
        "converged": bool(grid.report.get("converged", True)),
        "estimate": estimate,
        "seconds": seconds,
    }
    atomic_write_json(out / "demo_summary.json", summary)
    if not args.quiet:
        print_json(summary)
    report_quality("demo", quality.get("verdict"))
    if not summary["converged"]:
        return not_converged("demo", grid.report.get("message", "not converged"),
                             evaluations=grid.report.get("evaluations"),
                             hint="raise --max-evals or --tol")
    return 0
