"""Clients and maps: ``--dask local:N | tcp://HOST:PORT``, ordered maps with a progress bar.

:func:`parse_dask_spec` checks a ``--dask`` value without importing Dask (so a typo is an exit 2
before any work); :func:`connect` makes the client -- a ``LocalCluster`` of N single-threaded
worker processes on this machine, or a connection to a running scheduler -- and is a context
manager that closes what it made.  :func:`dask_map` maps a function over items on a client and
returns the results in the items' order (the ensembles: one task per member, each running the
same serial code as a single run, so the outputs are those of the serial runs).
"""

from __future__ import annotations

import contextlib
import re
from typing import Callable, Iterable

from ..errors import ClusterError, InputError

__all__ = ["parse_dask_spec", "connect", "dask_map", "client_mapper", "require_dask"]

_ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc|ws|wss)://[^\s/:]+(:\d{1,5})?/?$")
#: most local workers accepted (this is a single machine)
MAX_LOCAL_WORKERS = 256
#: seconds to wait for a scheduler address to answer
CONNECT_TIMEOUT = 10.0


def require_dask(flag: str = "--dask") -> None:
    """Raise :class:`~sphcvt.errors.InputError` naming ``flag`` when dask.distributed is
    missing."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise InputError(f"{flag} needs dask.distributed: pip install 'sphcvt[dask]'") from None


def parse_dask_spec(spec: str, *, flag: str = "--dask") -> tuple[str, object]:
    """``("local", N)`` for ``local:N`` (or ``local``: one worker per core), ``("address",
    ADDRESS)`` for a scheduler address such as ``tcp://SCHEDULER:8786``.

    Raises
    ------
    InputError
        Naming ``flag``, for anything else.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise InputError(f"{flag} must be local:N or a scheduler address such as "
                         f"tcp://SCHEDULER:8786, got {spec!r}")
    text = spec.strip()
    if text == "local" or text.startswith("local:"):
        _, _, count = text.partition(":")
        if not count:
            import os

            return "local", max(1, os.cpu_count() or 1)
        try:
            n = int(count)
        except ValueError:
            raise InputError(f"{flag} local:N needs an integer N, got {spec!r}") from None
        if not 1 <= n <= MAX_LOCAL_WORKERS:
            raise InputError(f"{flag} local:N needs 1 <= N <= {MAX_LOCAL_WORKERS}, got {n}")
        return "local", n
    if _ADDRESS.match(text):
        port = text.rstrip("/").rsplit(":", 1)[-1]
        if port.isdigit() and not 0 < int(port) < 65536:
            raise InputError(f"{flag}: port {port} is out of range in {spec!r}")
        return "address", text
    raise InputError(f"{flag} must be local:N or a scheduler address such as "
                     f"tcp://SCHEDULER:8786, got {spec!r}")


@contextlib.contextmanager
def connect(spec, *, flag: str = "--dask", memory_limit="auto", quiet: bool = True,
            dashboard: bool = False, timeout: float | None = None):
    """A ``distributed.Client`` for ``spec`` (``local:N`` or an address), closed on exit.

    ``local:N`` starts a ``LocalCluster`` of N worker processes with one thread each (the
    evaluation kernels are single-threaded; one process per core) and closes it on exit; an
    address connects to a running scheduler and leaves it running.  A scheduler that does not
    answer within ``timeout`` seconds (default :data:`CONNECT_TIMEOUT`) is an
    :class:`~sphcvt.errors.InputError` naming ``flag``.
    """
    kind, value = parse_dask_spec(spec, flag=flag)
    require_dask(flag)
    import logging

    from distributed import Client, LocalCluster

    if quiet:  # the workers' start/stop chatter (and a lost worker's) is not the user's business
        for name in ("distributed", "distributed.nanny", "distributed.scheduler",
                     "distributed.worker", "distributed.core", "distributed.http.proxy",
                     "distributed.comm"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
    if kind == "local":
        if dashboard:
            try:
                import bokeh  # noqa: F401  (Dask's dashboard needs it)
            except ImportError:
                dashboard = False
        # the scheduler's HTTP server (the dashboard, when asked for) on a free port: the
        # default 8787 may belong to another cluster on this machine
        import dask

        # Dask's nanny sets MALLOC_TRIM_THRESHOLD_ for its workers, which turns off glibc's
        # adaptive mmap threshold: every array over 128 KiB is then a fresh mmap, and the
        # block evaluation (many such arrays) ran 1.6x slower
        with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_":
                              None}):
            cluster = LocalCluster(n_workers=int(value), threads_per_worker=1, processes=True,
                                   memory_limit=memory_limit, dashboard_address=":0",
                                   scheduler_kwargs={"dashboard": bool(dashboard)},
                                   silence_logs=logging.CRITICAL if quiet else logging.WARNING)
        client = Client(cluster)
        from ._plugin import OneKernelThread

        # one kernel thread a worker (the workers share the cores already), also in workers
        # that replace lost ones; this process keeps its own count
        client.register_plugin(OneKernelThread(), name="sphcvt-one-kernel-thread")
        try:
            yield client
        finally:
            client.close()
            cluster.close()
    else:
        wait = CONNECT_TIMEOUT if timeout is None else float(timeout)
        client = _client_within(Client, value, wait, flag)
        try:  # a scheduler without workers would leave every task waiting
            client.wait_for_workers(1, timeout=wait)
        except (OSError, TimeoutError) as exc:
            client.close()
            raise InputError(f"{flag} {value}: the scheduler has no workers (none joined "
                             f"within {wait:g} s)") from exc
        try:
            yield client
        finally:
            client.close()


def _client_within(Client, address: str, wait: float, flag: str):
    """``Client(address)`` once a bounded probe found a Dask scheduler there, or an
    InputError naming ``flag``.

    ``Client(timeout=)`` bounds the TCP connection but not Dask's handshake: a port that
    accepts connections and never answers (another server) blocked for good, and one that
    sends other bytes was read as a frame of exabytes (a MemoryError).  The probe asks for
    the scheduler's identity on its own event loop under ``asyncio.wait_for``, so a silent
    server is given up on after ``wait`` seconds and leaves no thread behind (a client left
    waiting in a thread had kept the next LocalCluster's loop from starting).
    """
    import threading

    box: dict = {}

    def probe() -> None:
        import asyncio

        from distributed.comm import connect as comm_connect

        async def identity():
            comm = await comm_connect(address, timeout=wait)
            try:
                await comm.write({"op": "identity"})
                return await comm.read()
            finally:
                await comm.close()

        try:
            box["reply"] = asyncio.run(asyncio.wait_for(identity(), wait + 1.0))
        except BaseException as exc:  # noqa: BLE001  (handed to the caller below)
            box["error"] = exc

    thread = threading.Thread(target=probe, name="sphcvt-dask-probe", daemon=True)
    thread.start()
    thread.join(wait + 5.0)
    exc = box.get("error")
    # asyncio.wait_for's own timeout is a bare TimeoutError; distributed's connect says
    # "handshake" when the TCP connection was made and nothing answered
    if thread.is_alive() or type(exc) is TimeoutError or "handshake" in str(exc):
        raise InputError(f"{flag} {address}: something answers there, but no Dask scheduler "
                         f"did within {wait:g} s (another kind of server?)")
    if isinstance(exc, (OSError, ValueError)):
        raise InputError(f"{flag} {address}: cannot reach the scheduler within {wait:g} s "
                         f"({exc})") from None
    if isinstance(exc, KeyboardInterrupt):
        raise exc
    reply = box.get("reply")
    if exc is not None or not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        what = type(exc).__name__ if exc is not None else f"a reply of {type(reply).__name__}"
        raise InputError(f"{flag} {address}: not a Dask scheduler (its reply could not be "
                         f"read: {what})") from None
    try:
        return Client(address, timeout=wait)
    except (OSError, TimeoutError, ValueError) as exc2:
        raise InputError(f"{flag} {address}: cannot reach the scheduler within {wait:g} s "
                         f"({exc2})") from None


def dask_map(client, func: Callable, items: Iterable, *, progress=None,
             pure: bool = False) -> list:
    """``[func(x) for x in items]`` as Dask tasks, in the items' order.

    Parameters
    ----------
    client : distributed.Client
    func : callable
        Must be importable or picklable by cloudpickle.
    items : iterable
        Arguments, one per task.
    progress : tqdm-like, optional
        Advanced by one as each task finishes.
    pure : bool
        Let Dask share the results of identical calls (off: every item runs).
    """
    from concurrent.futures import CancelledError

    from distributed import KilledWorker, as_completed

    items = list(items)
    futures = client.map(func, items, pure=pure)
    index = {f.key: i for i, f in enumerate(futures)}
    out: list = [None] * len(items)
    for fut in as_completed(futures):
        i = index[fut.key]
        try:
            out[i] = fut.result()
        except (KilledWorker, CancelledError) as exc:  # the cluster's failure, not the task's
            client.cancel(futures)
            raise ClusterError(
                f"task {i + 1} of {len(items)} ({getattr(func, '__name__', 'task')}) was lost "
                f"by the Dask cluster: {type(exc).__name__}: {exc}".rstrip(": ")) from exc
        if progress is not None:
            progress.update(1)
    return out


def client_mapper(client, *, progress=None) -> Callable:
    """A ``mapper(func, items) -> list`` running on ``client`` (the ensembles' hook)."""

    def mapper(func, items):
        return dask_map(client, func, items, progress=progress)

    return mapper
