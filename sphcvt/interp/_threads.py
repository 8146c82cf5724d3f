"""Thread control for the dense linear algebra of Section 5 (private).

On the project's shared 2-core machine a multi-threaded BLAS is *slower* and very erratic for
these sizes whenever another process holds a core: a thread that is descheduled stalls its
partner at every barrier.  Measured for k = 2601: eigvalsh 1.2 s on one thread every time,
0.7 s to 18 s on two; Cholesky 0.13 s vs 0.1-1.9 s; the k x 3000 products 0.40 s vs 0.46-0.50 s.
Small Gram solves (k of a few hundred) repeated thousands of times, as in the polishing loops,
ran up to 10x faster on one thread.  :func:`blas_threads` therefore limits BLAS to one thread
for Gram sizes below :data:`SMALL_K` when ``threadpoolctl`` is installed (it does nothing
otherwise).  Set ``SMALL_K = 0`` on a dedicated many-core machine.
"""

from __future__ import annotations

import contextlib

__all__ = ["blas_threads", "SMALL_K"]

#: Gram sizes below which BLAS runs on one thread (see the module notes).
SMALL_K = 4000


@contextlib.contextmanager
def blas_threads(k: int):
    """Limit BLAS to one thread inside the block when ``k < SMALL_K``."""
    if k >= SMALL_K:
        yield
        return
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield
