"""Where the blocks live: in this process, or as Dask actors on the workers of a cluster.

Both backends hold one :class:`~sphcvt.distributed.block.Block` per block and run method calls
on them: :meth:`call` starts calls (on Dask: all blocks at once, each on its worker) and
:meth:`results` waits for them.  A Dask actor lives in its worker's memory, so the block's
triangulation stays there between iterations; when the worker is lost (killed, crashed, its
nanny restarted it), :class:`DaskBackend` re-creates the block on a live worker from what the
client keeps (its owned generators, local set and halo radii; see
:class:`~sphcvt.distributed.session.Session`) and repeats the call.  Results do not depend on a
block's history, so the run goes on with the same numbers.
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

from .block import Block, process_memory

__all__ = ["LocalBackend", "DaskBackend", "make_backend"]


class LocalBackend:
    """Blocks in this process, called one after another."""

    kind = "local"

    def __init__(self, factories: Sequence[Callable[[], Block]]) -> None:
        self.blocks = [f() for f in factories]
        self.recreated = 0

    def call(self, b: int, method: str, *args, **kwargs):
        return getattr(self.blocks[b], method)(*args, **kwargs)

    def results(self, handles: dict, replay: Callable | None = None) -> dict:
        return handles

    def workers(self) -> int:
        return 1

    def memory(self) -> dict:
        return {"client": process_memory()}

    def placement(self) -> list[str]:
        return ["local"] * len(self.blocks)

    def close(self) -> None:
        self.blocks = []


def _lost(exc: BaseException) -> bool:
    """Whether an exception from an actor call means its worker is gone."""
    from distributed.comm.core import CommClosedError

    if isinstance(exc, (CommClosedError, OSError, EOFError)):
        return True
    text = str(exc).lower()
    return isinstance(exc, (RuntimeError, KeyError)) and ("lost" in text or "actor" in text)


class DaskBackend:
    """Blocks as Dask actors, spread round-robin over the cluster's workers.

    Parameters
    ----------
    client : distributed.Client
        The cluster.
    factories : sequence of (callable, args)
        ``(Block, args)`` per block: how to create (and re-create) each block.
    """

    kind = "dask"

    def __init__(self, client, specs: Sequence[tuple]) -> None:
        self.client = client
        self.specs = list(specs)
        self.recreated = 0
        addrs = self._alive(wait=True)
        futures = [client.submit(Block, *args, actor=True, workers=[addrs[b % len(addrs)]],
                                 pure=False)
                   for b, args in enumerate(self.specs)]
        self.actors = client.gather(futures)
        self._futures = futures  # keep the actors' keys alive
        self._where = [addrs[b % len(addrs)] for b in range(len(self.specs))]

    def _alive(self, *, wait: bool = False, timeout: float = 120.0) -> list[str]:
        t0 = time.monotonic()
        while True:
            addrs = sorted(self.client.scheduler_info(n_workers=-1)["workers"])
            if addrs or not wait:
                return addrs
            if time.monotonic() - t0 > timeout:
                raise RuntimeError("no Dask worker is alive")
            time.sleep(0.2)

    def workers(self) -> int:
        return len(self._alive())

    def placement(self) -> list[str]:
        return list(self._where)

    def call(self, b: int, method: str, *args, **kwargs):
        return (b, method, args, kwargs, getattr(self.actors[b], method)(*args, **kwargs))

    def _recreate(self, b: int, replay: Callable | None) -> None:
        addrs = self._alive(wait=True)
        load = {a: self._where.count(a) for a in addrs}
        target = min(addrs, key=lambda a: (load[a], a))
        fut = self.client.submit(Block, *self.specs[b], actor=True, workers=[target], pure=False)
        self.actors[b] = fut.result()
        self._futures[b] = fut
        self._where[b] = target
        self.recreated += 1
        if replay is not None:
            replay(b)

    def results(self, handles: dict, replay: Callable | None = None) -> dict:
        """Wait for the calls; a block whose worker was lost is re-created (``replay(b)``
        restores its state) and its call repeated."""
        out = {}
        for key, (b, method, args, kwargs, fut) in handles.items():
            for attempt in range(5):
                try:
                    out[key] = fut.result()
                    break
                except Exception as exc:  # noqa: BLE001 - classified below
                    if not (_lost(exc) or self._where[b] not in self._alive()):
                        raise
                    self._recreate(b, replay)
                    fut = getattr(self.actors[b], method)(*args, **kwargs)
            else:  # pragma: no cover - five lost workers in a row
                raise RuntimeError(f"block {b} could not be evaluated: its workers keep failing")
        return out

    def memory(self) -> dict:
        """Per worker: resident and peak resident memory (bytes); and the client's."""
        out = self.client.run(process_memory)
        out["client"] = process_memory()
        return out

    def close(self) -> None:
        self.actors = []
        self._futures = []


def make_backend(client, specs: Sequence[tuple]):
    """A :class:`DaskBackend` for a client, else a :class:`LocalBackend`."""
    if client is None:
        return LocalBackend([lambda a=args: Block(*a) for args in specs])
    return DaskBackend(client, specs)
