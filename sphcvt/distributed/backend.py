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


#: what :meth:`DaskBackend._wait` returns for a call whose worker is gone
_LOST = object()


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
    specs : sequence of tuple
        The :class:`Block` arguments of every block: how to create (and re-create) it.
    """

    kind = "dask"
    #: seconds between checks that a block's worker is alive while its call runs
    poll = 0.5
    #: seconds to wait for a live worker when a block must be re-created
    recreate_timeout = 120.0

    def __init__(self, client, specs: Sequence[tuple]) -> None:
        self.client = client
        self.specs = list(specs)
        self.recreated = 0
        self._dead: set[str] = set()  # workers a block was lost on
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
        try:
            fut = getattr(self.actors[b], method)(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - the actor's worker is gone: see results()
            if not _lost(exc):
                raise
            fut = None
        return (b, method, args, kwargs, fut)

    def _recreate(self, b: int, replay: Callable | None) -> None:
        """Create block ``b`` again on a live worker (not the one it was lost on: the
        scheduler may list a dead worker for a while) and restore its state."""
        self._dead.add(self._where[b])
        old = self._futures[b]
        t0 = time.monotonic()
        while True:
            addrs = [a for a in self._alive() if a not in self._dead]
            if not addrs:
                if time.monotonic() - t0 > self.recreate_timeout:
                    raise RuntimeError(f"block {b}: no live Dask worker to re-create it on "
                                       f"within {self.recreate_timeout:g} s")
                time.sleep(0.2)
                continue
            load = {a: self._where.count(a) for a in addrs}
            target = min(addrs, key=lambda a: (load[a], a))
            fut = self.client.submit(Block, *self.specs[b], actor=True, workers=[target],
                                     pure=False)
            actor = self._wait_task(fut, target)
            if actor is not _LOST:
                break
            self._dead.add(target)
            self.client.cancel([fut])
        self.actors[b] = actor
        self._futures[b] = fut
        self._where[b] = target
        self.recreated += 1
        try:  # the scheduler may try to re-run the lost actor's task: it is not wanted
            self.client.cancel([old])
        except Exception:  # noqa: BLE001 - nothing left to cancel
            pass
        if replay is not None:
            replay(b)

    def _wait_task(self, fut, where: str):
        """The result of a task pinned to worker ``where``, or :data:`_LOST` if it dies."""
        while True:
            try:
                return fut.result(timeout=self.poll)
            except TimeoutError:
                if where not in self._alive():
                    return _LOST
            except Exception as exc:  # noqa: BLE001 - classified here
                if _lost(exc) or where not in self._alive():
                    return _LOST
                raise

    def _wait(self, b: int, fut):
        """The result of an actor call, or :data:`_LOST` when block ``b``'s worker is gone.

        An actor call to a worker that dies does not always fail (the actor waits for its
        task to be recomputed, which a task pinned to a dead worker never is): the call is
        waited for in slices of :attr:`poll` seconds, and between them the worker's presence
        in the scheduler is checked."""
        if fut is None:
            return _LOST
        return self._wait_task(fut, self._where[b])

    def results(self, handles: dict, replay: Callable | None = None) -> dict:
        """Wait for the calls; a block whose worker was lost is re-created (``replay(b)``
        restores its state) and its call repeated."""
        out = {}
        for key, (b, method, args, kwargs, fut) in handles.items():
            for _ in range(5):
                got = self._wait(b, fut)
                if got is not _LOST:
                    out[key] = got
                    break
                self._recreate(b, replay)
                fut = self.call(b, method, *args, **kwargs)[4]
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
