"""``--dask local:N | tcp://SCHEDULER:8786`` for the commands that optimize or sweep.

``sphcvt ccvt`` and ``sphcvt grid`` evaluate large meshes block by block on the cluster
(:class:`sphcvt.distributed.DistributedSphere`; meshes below ``--dask-min-cells`` stay in this
process, with exactly the serial numbers); ``sphcvt grid`` ensembles (several presets or
seeds) and ``sphcvt section5`` map their members over the cluster instead.  Nothing here
imports Dask before the arguments are checked.
"""

from __future__ import annotations

import argparse
import contextlib
import sys

from ..errors import InputError
from ._common import check_int

__all__ = ["add_dask_arguments", "check_dask_arguments", "dask_client", "dask_surface",
           "dask_report", "DEFAULT_MIN_CELLS"]

#: meshes with fewer generators are evaluated in the client's process (serial numbers)
DEFAULT_MIN_CELLS = 100_000


def add_dask_arguments(p: argparse.ArgumentParser, *, blocks: bool = True) -> None:
    """Add ``--dask`` (and ``--dask-blocks``, ``--dask-min-cells`` with ``blocks``)."""
    g = p.add_argument_group("Dask (needs sphcvt[dask])")
    g.add_argument("--dask", metavar="local:N|tcp://HOST:PORT", default=None,
                   help="run on a Dask cluster: local:N starts N worker processes on this "
                   "machine, tcp://SCHEDULER:8786 connects to a running scheduler")
    if blocks:
        g.add_argument("--dask-blocks", type=int, default=None, metavar="B",
                       help="number of blocks of the distributed evaluation (default: one per "
                       "worker and per million cells); results are the same on any number of "
                       "workers for the same B")
        g.add_argument("--dask-min-cells", type=int, default=None, metavar="N",
                       help=f"meshes of fewer cells are evaluated here, with the serial numbers "
                       f"(default: {DEFAULT_MIN_CELLS})")


def check_dask_arguments(args: argparse.Namespace) -> None:
    """Check ``--dask`` and its options before any work (exit 2 naming the flag)."""
    spec = getattr(args, "dask", None)
    blocks = getattr(args, "dask_blocks", None)
    min_cells = getattr(args, "dask_min_cells", None)
    if spec is None:
        if blocks is not None or min_cells is not None:
            raise InputError("--dask-blocks and --dask-min-cells need --dask")
        return
    from ..distributed.cluster import parse_dask_spec, require_dask

    parse_dask_spec(spec, flag="--dask")
    check_int(blocks, "--dask-blocks", minimum=1)
    check_int(min_cells, "--dask-min-cells", minimum=0)
    require_dask("--dask")


@contextlib.contextmanager
def dask_client(args: argparse.Namespace, cmd: str):
    """The client named by ``--dask`` (None without it), closed on exit; says on stderr
    where it runs unless ``--quiet``."""
    spec = getattr(args, "dask", None)
    if spec is None:
        yield None
        return
    from ..distributed.cluster import connect

    quiet = getattr(args, "quiet", False)
    with connect(spec, flag="--dask", dashboard=not quiet) as client:
        if not quiet:
            n = len(client.nthreads())  # every worker (scheduler_info lists a few)
            link = _dashboard(client)
            where = f"; dashboard {link}" if link else ""
            print(f"sphcvt {cmd}: dask: {n} worker{'s' if n != 1 else ''} ({spec}){where}",
                  file=sys.stderr, flush=True)
        yield client


def _dashboard(client) -> str | None:
    """The dashboard's address, where the scheduler serves one."""
    try:
        services = client.scheduler_info(n_workers=0).get("services", {})
    except Exception:  # noqa: BLE001
        return None
    return client.dashboard_link if "dashboard" in services else None


def dask_surface(client, radius: float, args: argparse.Namespace):
    """A :class:`~sphcvt.distributed.DistributedSphere` on ``client`` with the ``--dask-*``
    options."""
    from ..distributed import DistributedSphere

    min_cells = getattr(args, "dask_min_cells", None)
    return DistributedSphere(radius, client=client, blocks=getattr(args, "dask_blocks", None),
                             min_cells=DEFAULT_MIN_CELLS if min_cells is None else min_cells)


def dask_report(surface) -> dict:
    """What the distributed evaluation did (for the JSON reports)."""
    if surface is None:
        return {}
    info = surface.info()
    out = {"workers": surface.workers(), "min_cells": surface.min_cells,
           "distributed": bool(info)}
    if info:
        out.update({k: info[k] for k in ("blocks", "halo_fraction", "halo_builds",
                                         "halo_retries", "blocks_recreated", "bytes_sent",
                                         "bytes_received", "evaluations") if k in info})
        try:
            mem = surface.memory()
            out["worker_peak_rss"] = {k: v["peak_rss"] for k, v in mem["processes"].items()}
        except Exception:  # noqa: BLE001 - a report must not fail on a lost worker
            pass
    return out
