"""Thread control for small dense linear algebra (private).

Small Gram solves (k of a few hundred) repeated thousands of times run several times faster on
one BLAS thread than on a contended pool; :func:`blas_threads` limits the pool when
``threadpoolctl`` is installed and does nothing otherwise.
"""

from __future__ import annotations

import contextlib

__all__ = ["blas_threads", "SMALL_K"]

#: Gram sizes below which polishing loops run BLAS on one thread (measured on 2 shared cores:
#: one thread was faster at every k <= 961).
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
