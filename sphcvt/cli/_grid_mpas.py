"""The MPAS-pipeline options of ``sphcvt grid`` (kept apart from :mod:`sphcvt.cli.grid`):
``--preset``, ``--coast-refine``, ``--planar-hex`` / ``--periodic``, and the MPAS outputs of
:mod:`sphcvt.cli._mpas_out` (``--target``, ``--partitions``, ``--netcdf-format``)."""

from __future__ import annotations

import argparse

from ._common import print_json
from ._mpas_out import add_mpas_output_arguments, check_mpas_output_arguments, write_mpas_outputs

__all__ = ["add_grid_mpas_arguments", "add_grid_sources", "apply_width_options", "preset_width",
           "check_grid_mpas_arguments", "run_planar", "write_grid_outputs"]


def add_grid_sources(src) -> None:
    """More width sources in ``sphcvt grid``'s mutually exclusive source group."""
    src.add_argument("--preset", metavar="NAME",
                     help="named E3SM/MPAS resolution: QU<km> (QU120), EC<a>to<b> (EC60to30), "
                     "RRS<a>to<b> (RRS18to6)")
    src.add_argument("--planar-hex", metavar="NX,NY,DC",
                     help="planar hexagonal mesh (MPAS-Tools' make_planar_hex_mesh): NX by NY "
                     "cells DC metres apart (MPAS format only)")


def add_grid_mpas_arguments(p: argparse.ArgumentParser) -> None:
    """``--coast-refine``, ``--periodic`` and the MPAS output options."""
    g = p.add_argument_group("MPAS pipelines")
    g.add_argument("--coast-refine", metavar="FINE_KM,WIDTH_KM", default=None,
                   help="refine to FINE_KM at the built-in coastline, back to the base width "
                   "over WIDTH_KM")
    g.add_argument("--periodic", metavar="x,y", default=None,
                   help="--planar-hex: periodic directions (x, y, 'x,y' or 'none'; "
                   "default x,y)")
    add_mpas_output_arguments(p)


def _pair(text: str, flag: str) -> tuple[float, float]:
    parts = [t.strip() for t in str(text).split(",")]
    try:
        a, b = (float(t) for t in parts)
    except ValueError:
        raise ValueError(f"{flag} needs two comma-separated numbers, got {text!r}") from None
    return a, b


def _periodic(text: str) -> tuple[bool, bool]:
    items = {t.strip().lower() for t in str(text).split(",") if t.strip()}
    if items <= {"none"} and items:
        return False, False
    if not items or not items <= {"x", "y"}:
        raise ValueError(f"--periodic must be x, y, 'x,y' or none, got {text!r}")
    return "x" in items, "y" in items


def check_grid_mpas_arguments(args: argparse.Namespace):
    """Validate the MPAS-pipeline arguments before any long work; the partition counts."""
    if args.coast_refine is not None:
        fine, width = _pair(args.coast_refine, "--coast-refine")
        if not (fine > 0 and width > 0):
            raise ValueError(f"--coast-refine needs FINE_KM > 0 and WIDTH_KM > 0, got "
                             f"{args.coast_refine!r}")
    if args.planar_hex is not None and args.format != "mpas":
        raise ValueError("--planar-hex writes MPAS files only (use --format mpas)")
    if args.format != "mpas" and (args.target or args.partitions):
        raise ValueError("--target and --partitions apply to MPAS files (use --format mpas)")
    if args.out is None and not (args.format == "mpas" and (args.target or args.planar_hex)):
        raise ValueError("--out is required (it has a default only for --target or "
                         "--planar-hex MPAS files)")
    if args.periodic is not None and args.planar_hex is None:
        raise ValueError("--periodic applies to --planar-hex only")
    if args.planar_hex is not None:
        # the regular hexagons are written as they are: no sphere, no optimizer, no coast
        given = [flag for flag, on in (
            ("--radius", getattr(args, "radius", None) is not None),
            ("-n/--cells", getattr(args, "cells", None) is not None),
            ("--method", getattr(args, "method", "auto") != "auto"),
            ("--transition-km", getattr(args, "transition_km", None) is not None),
            ("--checkpoint", getattr(args, "checkpoint", None) is not None),
            ("--resume", bool(getattr(args, "resume", False))),
            ("--ellipsoid", bool(getattr(args, "ellipsoid", False))),
            ("--coast-refine", args.coast_refine is not None),
            ("--seeds", getattr(args, "seeds", None) is not None),
            ("--dask", getattr(args, "dask", None) is not None)) if on]
        if given:
            raise ValueError(f"{', '.join(given)} do{'es' if len(given) == 1 else ''} not "
                             "apply to --planar-hex (its regular hexagons are written as they "
                             "are: no sphere, no optimizer)")
    _periodic(args.periodic)
    return check_mpas_output_arguments(args)


def preset_width(args: argparse.Namespace):
    from ..grids.presets import preset

    return preset(args.preset)


def apply_width_options(args: argparse.Namespace, width):
    """``--coast-refine`` applied to a width."""
    if args.coast_refine is None:
        return width
    from ..grids.presets import coast_refined

    fine, w = _pair(args.coast_refine, "--coast-refine")
    return coast_refined(width, fine, w)


def run_planar(args: argparse.Namespace, counts) -> int:
    """``sphcvt grid --planar-hex NX,NY,DC [--periodic x,y]``."""
    from ..grids.planar import planar_hex_mesh

    parts = [t.strip() for t in args.planar_hex.split(",")]
    try:
        nx, ny, dc = int(parts[0]), int(parts[1]), float(parts[2])
        if len(parts) != 3:
            raise ValueError
    except (ValueError, IndexError):
        raise ValueError(f"--planar-hex needs NX,NY,DC (two integers and metres), got "
                         f"{args.planar_hex!r}") from None
    px, py = _periodic("x,y" if args.periodic is None else args.periodic)
    if nx > 0 and ny > 0:   # the size first: a mesh that cannot fit is refused, not attempted
        from ._budget import check_budget, grid_estimate

        check_budget(grid_estimate(nx * ny, max_evals=0, flag=f"--planar-hex {args.planar_hex}",
                                   hint="ask for a smaller NX,NY"),
                     cmd="grid", force=getattr(args, "force", False), quiet=args.quiet)
    try:
        mesh = planar_hex_mesh(nx, ny, dc, periodic_x=px, periodic_y=py)
    except ValueError as exc:
        raise ValueError(f"--planar-hex: {exc}") from None
    if args.target == "atmosphere":
        pass  # planar meshes have no sphere to scale
    out = write_mpas_outputs(mesh, args, counts=counts,
                             default_name=f"planar_hex_{nx}x{ny}.nc")
    if not args.quiet:
        print_json({**out, "planar": {"nx": nx, "ny": ny, "dc": dc, "periodic_x": px,
                                      "periodic_y": py,
                                      "x_period": mesh.attrs.get("x_period"),
                                      "y_period": mesh.attrs.get("y_period")}})
    return 0


def write_grid_outputs(mesh, args: argparse.Namespace, counts) -> dict:
    """Write the MPAS file for ``--target`` with ``graph.info`` parts; the check report."""
    out = write_mpas_outputs(mesh, args, counts=counts)
    args.out = out["out"]
    return out
