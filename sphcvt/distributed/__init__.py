"""Past one machine: distributed CVT evaluation and ensembles on Dask (``sphcvt[dask]``).

* :class:`DistributedSphere` -- the sphere whose evaluations run block by block on the workers
  of a ``distributed.Client`` (spatially compact blocks with exact halos, per-block compiled
  evaluation in Dask actors that keep their triangulation); every optimizer drives it
  unchanged, with the same numbers on any number of workers.
* :func:`connect` -- a client from ``local:N`` or ``tcp://HOST:PORT`` (the command line's
  ``--dask``); :func:`dask_map` -- an ordered map over a client with a progress bar (the
  ensembles of ``sphcvt grid``, ``sphcvt section5`` and ``sphcvt.interp``).

Nothing here imports Dask until a client is used; ``import sphcvt`` never imports this package.
"""

from __future__ import annotations

import importlib

__all__ = ["DistributedSphere", "DistributedEvaluator", "Partition", "partition_points",
           "Block", "Session", "BlockPreconditioner", "connect", "parse_dask_spec",
           "dask_map", "client_mapper", "exact_sum"]

_WHERE = {
    "DistributedSphere": "surface",
    "DistributedEvaluator": "evaluator",
    "Partition": "partition",
    "partition_points": "partition",
    "Block": "block",
    "Session": "session",
    "BlockPreconditioner": "preconditioner",
    "connect": "cluster",
    "parse_dask_spec": "cluster",
    "dask_map": "cluster",
    "client_mapper": "cluster",
    "exact_sum": "exact",
}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
