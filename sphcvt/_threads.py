"""Worker threads for the compiled kernels (``sphcvt.set_num_threads``).

The hot kernels of an evaluation (the moments of a spherical Voronoi diagram, the tabulated
densities) are compiled without the GIL and split into ``parts``: part ``k`` owns the cells
``p`` with ``(p >> OWNER_SHIFT) % parts == k`` and adds each of its cells' terms in the same
order as a single thread would, so **the results are bitwise the same for any number of
threads**.  The parts run on a pool of Python threads (not numba's threading layer: its
OpenMP pool spins after each parallel region, which slows the BLAS and sparse calls that
follow every evaluation, see :data:`sphcvt.interp.kernel.PARALLEL_WORK`).

The count is, in this order: the calling thread's :func:`num_threads` block, the process's
:func:`set_num_threads`, the environment variable ``SPHCVT_NUM_THREADS``, or the cores this
process may run on (at most :data:`MAX_DEFAULT`).  Within a part, nested kernels run in that
part's thread (:func:`parts_here` is 1 there).
"""

from __future__ import annotations

import contextlib
import os
import threading
from typing import Callable, Iterator

__all__ = ["get_num_threads", "set_num_threads", "num_threads", "parts_here", "owners",
           "run_parts", "run_ranges", "PARALLEL_MIN_ITEMS", "MAX_THREADS", "OWNER_SHIFT",
           "MAX_DEFAULT", "ENV"]

#: cells are dealt to the parts in blocks of ``2**OWNER_SHIFT`` consecutive indices
OWNER_SHIFT = 10

#: the default thread count is the usable cores, at most this many
MAX_DEFAULT = 8

#: the largest count :func:`set_num_threads` takes
MAX_THREADS = 256

#: :func:`run_ranges` splits at least this many items per part
PARALLEL_MIN_ITEMS = 50000

#: the environment variable read when no count was set in the program
ENV = "SPHCVT_NUM_THREADS"

_lock = threading.Lock()
_local = threading.local()  # .inside: running a part; .setting: a num_threads block's count
_setting: int | None = None
_owners: dict = {}
_pool = None
_pool_workers = 0


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _check(n, name: str, *, text: bool = False) -> int:
    """``n`` as a thread count from 1 to :data:`MAX_THREADS`, naming ``name``; a string
    (``"2"``) only where ``text`` (the environment variable)."""
    from .errors import InputError

    if isinstance(n, str) and not text:
        raise InputError(f"{name} must be a whole number from 1 to {MAX_THREADS}, got the "
                         f"string {n!r} (pass the number)")
    try:
        value = int(n)
        ok = value == n if not isinstance(n, str) else str(value) == n.strip()
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok or isinstance(n, bool) or not 1 <= value <= MAX_THREADS:
        raise InputError(f"{name} must be a whole number from 1 to {MAX_THREADS}, got {n!r}")
    return value


def get_num_threads() -> int:
    """The number of threads the compiled kernels use.

    Returns
    -------
    int
        This thread's :func:`num_threads` block's value, else :func:`set_num_threads`'
        (process-wide), else ``$SPHCVT_NUM_THREADS``, else ``min(usable cores, MAX_DEFAULT)``.
    """
    mine = getattr(_local, "setting", None)
    if mine is not None:
        return mine
    if _setting is not None:
        return _setting
    env = os.environ.get(ENV, "").strip()
    if env:
        return _check(env, ENV, text=True)
    return min(_cores(), MAX_DEFAULT)


def owners(n: int, parts: int):
    """``(n,) int32``: the part of each cell, ``(p >> OWNER_SHIFT) % parts`` (cached)."""
    import numpy as np

    key = (int(n), int(parts), OWNER_SHIFT)
    with _lock:
        hit = _owners.get(key)
    if hit is None:
        hit = ((np.arange(n) >> OWNER_SHIFT) % parts).astype(np.int32)
        hit.flags.writeable = False
        with _lock:
            if len(_owners) >= 4:
                _owners.clear()
            _owners[key] = hit
    return hit


def parts_here() -> int:
    """The parts a kernel should split into when called from this thread: 1 within a part
    (parts run their nested kernels in their own thread), else :func:`get_num_threads`."""
    return 1 if getattr(_local, "inside", False) else get_num_threads()


def set_num_threads(n: int | None) -> int | None:
    """Set the number of threads of the compiled kernels, for the whole process (``None``:
    back to the default).

    Results do not depend on it (bitwise); only the wall time does.

    Parameters
    ----------
    n : int or None
        Threads, from 1 to :data:`MAX_THREADS`.

    Returns
    -------
    int or None
        The previous setting (``None`` if there was none).

    Raises
    ------
    InputError
        A count that is not a whole number from 1 to :data:`MAX_THREADS`, a string (``"2"``)
        or a bool included.
    """
    global _setting
    value = None if n is None else _check(n, "n")
    with _lock:
        previous, _setting = _setting, value
    return previous


@contextlib.contextmanager
def num_threads(n: int | None) -> Iterator[None]:
    """``with num_threads(2): ...`` -- the kernels' thread count for a block, in this thread
    only (other threads keep theirs; ``None``: the process-wide count)."""
    value = None if n is None else _check(n, "n")
    previous = getattr(_local, "setting", None)
    _local.setting = value
    try:
        yield
    finally:
        _local.setting = previous


def _submit(workers: int, jobs: list) -> list:
    """Submit ``jobs`` (``(fn, args)``) to a pool of at least ``workers`` threads, under the
    lock, so that no other thread replaces the pool in between (a replaced pool finishes
    what it was given).  Returns the futures of the jobs submitted: all of them, or fewer
    when the pool takes no more (the interpreter shutting down) or cannot start a thread; a
    job queued whose thread did not start may still run later (the callers' claims keep
    each part to one run)."""
    global _pool, _pool_workers
    futures: list = []
    with _lock:
        try:
            if _pool is None or _pool_workers < workers:
                from concurrent.futures import ThreadPoolExecutor

                old = _pool
                _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sphcvt")
                _pool_workers = workers
                if old is not None:
                    old.shutdown(wait=False)
            for fn, args in jobs:
                futures.append(_pool.submit(fn, *args))
        except RuntimeError:  # "cannot schedule new futures after (interpreter) shutdown",
            pass              # "can't start new thread"
    return futures


def _forget_pool() -> None:  # pragma: no cover - runs in a forked child
    """A forked child has none of the parent's threads: start a new pool when needed."""
    global _pool, _pool_workers, _lock
    _pool, _pool_workers, _lock = None, 0, threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def _as_part(job, k: int, parts: int):
    before = getattr(_local, "inside", False)
    _local.inside = True
    try:
        return job(k, parts)
    finally:
        _local.inside = before


def run_parts(job: Callable[[int, int], object], parts: int | None = None) -> list:
    """``[job(k, parts) for k in range(parts)]``, the parts on the thread pool.

    Every part runs exactly once: a worker or the calling thread claims it first (the caller
    runs part 0 and then any part no worker has started, so a busy or missing pool costs
    time, never a part).  The parts' exceptions are raised here after every part has
    finished, the lowest part's first; a ``KeyboardInterrupt`` while waiting is raised once
    the running parts end (they write into the caller's arrays).  Called from within a part,
    the parts run one after the other in that thread (no nested pool work, no deadlock).

    Parameters
    ----------
    job : callable ``(k, parts) -> object``
        One part's work; it must release the GIL to run concurrently (compiled ``nogil``).
    parts : int, optional
        Default :func:`get_num_threads`.
    """
    parts = get_num_threads() if parts is None else _check(parts, "parts")
    if parts == 1 or getattr(_local, "inside", False):
        return [job(k, parts) for k in range(parts)]
    claim = threading.Lock()
    claimed = [False] * parts
    results: list = [None] * parts
    errors: list = [None] * parts

    def attempt(k: int) -> None:
        with claim:
            if claimed[k]:
                return
            claimed[k] = True
        try:
            results[k] = _as_part(job, k, parts)
        except BaseException as exc:  # raised by the caller, in part order
            errors[k] = exc

    futures = _submit(parts - 1, [(attempt, (k,)) for k in range(1, parts)])
    interrupted = None
    for k in range(parts):
        try:
            attempt(k)
        except KeyboardInterrupt as exc:  # pragma: no cover - timing
            interrupted = interrupted or exc
    for f in futures:
        while True:
            try:
                f.result()
                break
            except KeyboardInterrupt as exc:  # pragma: no cover - timing
                interrupted = interrupted or exc
    if interrupted is not None:  # pragma: no cover - timing
        raise interrupted
    for exc in errors:
        if exc is not None:
            raise exc
    return results


def run_ranges(job: Callable[[int, int], object], n: int, *,
               min_items: int | None = None) -> list:
    """``job(lo, hi)`` on consecutive ranges covering ``range(n)``, one per part (at most
    ``n // min_items`` parts, at least one), in order of the ranges.

    Parameters
    ----------
    job : callable ``(lo, hi) -> object``
        Works on the items ``lo <= i < hi`` (compiled ``nogil`` to run concurrently).
    n : int
        Items.
    min_items : int, optional
        Smallest range worth a thread (default :data:`PARALLEL_MIN_ITEMS`).
    """
    least = PARALLEL_MIN_ITEMS if min_items is None else int(min_items)
    parts = max(1, min(parts_here(), int(n) // max(1, least)))
    if parts == 1:
        return [job(0, int(n))]
    bounds = [int(n) * k // parts for k in range(parts + 1)]
    return run_parts(lambda k, _: job(bounds[k], bounds[k + 1]), parts)
