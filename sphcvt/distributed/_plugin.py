"""A Dask worker plugin: one sphcvt kernel thread per worker of a local cluster.

Imported only where a cluster is started (it imports ``distributed``)."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["OneKernelThread"]


class OneKernelThread(WorkerPlugin):
    """Sets :func:`sphcvt.set_num_threads` to 1 in every worker process (the workers of a
    :func:`sphcvt.distributed.connect` ``"local:N"`` cluster share the machine's cores
    already); new workers that replace lost ones get it too."""

    def setup(self, worker) -> None:
        from .._threads import set_num_threads

        set_num_threads(1)
