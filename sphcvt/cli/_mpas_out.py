"""Output options shared by the subcommands that write MPAS meshes (``grid``, ``region``,
``cull``): ``--target``, ``--partitions``, ``--netcdf-format``, and the writer that applies
them (mesh file, ``graph.info``, ``graph.info.part.<N>``)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

__all__ = ["add_mpas_output_arguments", "check_mpas_output_arguments", "write_mpas_outputs",
           "graph_name"]

#: file name endings of the mesh files written (``--out``)
NETCDF_SUFFIXES = {".nc": "netcdf", ".nc4": "netcdf"}

_FORMATS = {"auto": "auto", "cdf2": "NETCDF3_64BIT_OFFSET", "cdf5": "NETCDF3_64BIT_DATA",
            "netcdf4": "NETCDF4"}


def add_mpas_output_arguments(p: argparse.ArgumentParser, *, out_required: bool = False,
                              names: bool = True) -> None:
    """Add ``--target``, ``--partitions`` and ``--netcdf-format`` to a parser (``names``:
    whether ``--target`` picks the default file name there)."""
    g = p.add_argument_group("MPAS output")
    g.add_argument("--target", choices=("atmosphere", "ocean"), default=None,
                   help="model the file is for: atmosphere = unit sphere (sphere_radius 1, as "
                   "init_atmosphere expects), ocean = Earth radius in m"
                   + ("; also picks the default file name (x1.<nCells>.grid.nc; base_mesh.nc "
                      "/ culled_mesh.nc)" if names else ""))
    g.add_argument("--partitions", metavar="LIST", default=None,
                   help="comma-separated MPI task counts, e.g. 2,4,16: writes graph.info and "
                   "graph.info.part.<N> (METIS k-way, pymetis) next to the output file")
    g.add_argument("--netcdf-format", choices=sorted(_FORMATS), default="auto",
                   help="auto: NetCDF-4 for --out *.nc4, else CDF-2 (64-bit offset), "
                   "CDF-5 from 2M cells or variables past CDF-2's limits")


def netcdf_format_from_extension(args: argparse.Namespace) -> None:
    """``--netcdf-format auto`` with ``--out *.nc4``: NetCDF-4, as the name says (it had been
    written as CDF-2 under that name)."""
    out = getattr(args, "out", None)
    if getattr(args, "netcdf_format", None) == "auto" and out and str(out).lower().endswith(
            ".nc4"):
        args.netcdf_format = "netcdf4"


def check_mpas_output_arguments(args: argparse.Namespace, *, inputs=()) -> list[int] | None:
    """Validate the output arguments before any long work (``--out``, and ``--picture``
    where the command has it, writable, not one of the ``inputs`` ``(path, flag)``, not the
    same file); the partition counts."""
    from ..grids.partition import parse_partitions

    netcdf_format_from_extension(args)
    counts = None if args.partitions is None else parse_partitions(args.partitions)
    if counts:
        try:
            import pymetis  # noqa: F401
        except ImportError:
            raise ValueError("--partitions needs pymetis (pip install pymetis, or the "
                             "'mpas' extra)") from None
    out = getattr(args, "out", None)
    if out is not None and Path(out).is_dir():
        raise ValueError(f"--out {out!r} is a folder; give a file name")
    from ._common import check_output, check_outputs

    # a read-only or missing folder is found now, not after the work
    if out is None:
        check_output(".", "--out (default: the current folder)", folder=True)
    picture = getattr(args, "picture", None)
    check_outputs((out, "--out", {"formats": NETCDF_SUFFIXES}),
                  (picture, "--picture", {"formats": {".png": "png"}}), inputs=inputs)
    args.mpas_inputs = list(inputs)   # checked again against the default --out, once named
    return counts


def write_mpas_outputs(mesh, args: argparse.Namespace, *, counts=None, default_name=None,
                       progress=None, named_graph: bool = False) -> dict:
    """Write the mesh (for ``--target``), and ``graph.info`` (+ parts) beside it."""
    from ..grids.mpas import default_filename, for_target, write_mpas
    from ..grids.partition import (check_partition_counts, stale_part_files, write_graph_info,
                                   write_partitions)

    if counts:
        check_partition_counts(counts, mesh.n_cells)   # before the mesh file is written
    out_mesh = for_target(mesh, args.target)
    out = getattr(args, "out", None)
    if out is None:
        out = default_name or default_filename(out_mesh, args.target)
        from ._common import refuse_overwriting_inputs

        refuse_overwriting_inputs([(out, "--out (default)")], getattr(args, "mpas_inputs", ()))
    report = write_mpas(out_mesh, out, format=_FORMATS[args.netcdf_format])
    folder = os.path.dirname(os.path.abspath(out))
    name = graph_name(out, args.target, named=named_graph)
    result = {"out": str(out), "target": args.target, "nCells": out_mesh.n_cells,
              "sphere_radius": out_mesh.radius, "checks_ok": bool(report.get("all_ok", True))}
    if counts:
        result["partitions"] = write_partitions(out_mesh, folder, counts, graph_name=name,
                                                progress=progress, name="--partitions")
        result["graph"] = result["partitions"]["graph"]
    elif getattr(args, "graph_info", False):
        result["graph"] = write_graph_info(out_mesh, os.path.join(folder, name))
        result["stale_partitions"] = stale_part_files(folder, name, out_mesh.n_cells)
    warn_partitions(getattr(args, "command", "grid"), result)
    return result


def warn_partitions(cmd: str, result: dict) -> None:
    """Warn on stderr of partitions with empty parts and of stale part files beside the
    graph just written (``result`` as :func:`write_mpas_outputs` returns it)."""
    from ._common import warn

    parts = result.get("partitions") or {}
    for n, rep in (parts.get("parts") or {}).items():
        if rep.get("empty_parts"):
            warn(cmd, f"--partitions {n}: METIS gave {rep['empty_parts']} of the {n} tasks no "
                 f"cell ({result.get('nCells', '?')} cells); MPAS needs cells on every task: "
                 "ask for fewer tasks")
    stale = list(parts.get("stale") or []) + list(result.get("stale_partitions") or [])
    if stale:
        shown = ", ".join(os.path.basename(p) for p in stale[:4])
        warn(cmd, f"{len(stale)} partition file(s) beside {os.path.basename(str(result.get('graph', '')))} "
             f"are another mesh's (their line counts are not {result.get('nCells', '?')}): "
             f"{shown}{', ...' if len(stale) > 4 else ''}; remove them or write into another "
             "folder")


def graph_name(out, target=None, *, named: bool = False) -> str:
    """``graph.info`` (what MPAS-Tools' converter writes and MPAS-O reads by default), or
    ``<stem>.graph.info`` for regions (MPAS-Limited-Area's ``<region>.graph.info``), the stem
    being the file name without ``.grid.nc`` / ``.nc``.  (MPAS-A runs name the parts with
    ``config_block_decomp_file_prefix``, e.g. ``'graph.info.part.'``.)"""
    if not named:
        return "graph.info"
    base = os.path.basename(str(out))
    for suffix in (".grid.nc", ".static.nc", ".nc"):
        if base.endswith(suffix):
            base = base[: -len(suffix)]
            break
    return f"{base}.graph.info"


def warn_not_carried(cmd: str, mesh) -> None:
    """Name the file's variables on cells, edges or vertices that a cut does not keep."""
    gone = getattr(mesh, "not_carried", ())
    if gone:
        from ._common import warn

        warn(cmd, f"{len(gone)} variable(s) of the input on cells, edges or vertices are not "
             f"kept (per-slot values or indices a cut would have to renumber): "
             f"{', '.join(gone[:8])}{', ...' if len(gone) > 8 else ''}")
