"""The reproducing kernel ``G_n(t) = (n+1)/(4π) P_n^{(1,0)}(t)`` of polynomials of degree <= n.

For the space ``P_n`` of spherical polynomials of degree <= n on the unit sphere (dimension
``(n+1)^2``) with the L2 inner product, the reproducing kernel is zonal,
``K(x, y) = G_n(x . y)``, and by the addition theorem

    G_n(t) = Σ_{l=0}^{n} (2l+1)/(4π) P_l(t) = (n+1)/(4π) P_n^{(1,0)}(t),

where ``P_l`` are Legendre polynomials and ``P_n^{(1,0)}`` the Jacobi polynomial with
``α = 1, β = 0`` (the second equality is the Christoffel–Darboux sum).  ``G_n(1) = (n+1)^2/(4π)``
and ``∫_{S^2} G_n(x . y) dy = 1`` for every ``x``.

Evaluation uses the forward three-term recurrence of ``P_m^{(1,0)}`` (stable on [-1, 1]: the
polynomials are the dominant solution there), differentiated term by term for ``G_n'`` and
``G_n''``:

    (m+1)(2m-1) P_m = [(2m+1)(2m-1) t + 1] P_{m-1} - (m-1)(2m+1) P_{m-2},   P_{-1}=0, P_0=1.

The hot loop is compiled with numba when it is installed (extra ``fast``), blocked so that the
recurrence runs over short, cache-resident, SIMD-friendly vectors (threaded over blocks only
above :data:`PARALLEL_WORK`); without numba the same blocked recurrence runs in numpy, about
3x slower.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .._validate import real_array
from ..errors import InputError

__all__ = [
    "jacobi_kernel",
    "jacobi_kernel_derivatives",
    "legendre_sum_kernel",
    "kernel_at_one",
    "dimension",
    "HAVE_NUMBA",
]

_FOUR_PI = 4.0 * math.pi


#: the largest polynomial degree accepted (the kernel's cost grows with it; a Gram matrix of
#: degree 10,000 would have 10^8 rows)
MAX_DEGREE = 10_000


def _degree(degree, name: str = "degree") -> int:
    if isinstance(degree, bool) or not isinstance(degree, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(degree).__name__}")
    degree = int(degree)
    if degree < 0:
        raise InputError(f"{name} must be >= 0, got {degree}")
    if degree > MAX_DEGREE:
        raise InputError(f"{name} must be <= {MAX_DEGREE:,}, got {degree:,}")
    return degree


def dimension(degree: int) -> int:
    """Dimension ``(n+1)^2`` of the spherical polynomials of degree <= ``degree`` on S^2."""
    n = _degree(degree)
    return (n + 1) ** 2


def kernel_at_one(degree: int) -> float:
    """``G_n(1) = (n+1)^2 / (4π)``, the diagonal of every Gram matrix."""
    n = _degree(degree)
    return (n + 1) ** 2 / _FOUR_PI


def _coefficients(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``P_m = (a_m t + b_m) P_{m-1} - c_m P_{m-2}`` for m = 0..n (entries 0 unused)."""
    m = np.arange(n + 1, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        den = (m + 1.0) * (2.0 * m - 1.0)
        a = (2.0 * m + 1.0) * (2.0 * m - 1.0) / den
        b = 1.0 / den
        c = (m - 1.0) * (2.0 * m + 1.0) / den
    a[0] = b[0] = c[0] = 0.0
    return a, b, c


def _as_t(t, name: str = "t") -> np.ndarray:
    arr = real_array(t, name=name).astype(np.float64, copy=False)
    if not np.isfinite(arr).all():
        raise InputError(f"{name} contains NaN or inf")
    return arr


# --------------------------------------------------------------------------- numpy version
_BLOCK = 4096


def _recurrence_numpy(t: np.ndarray, n: int, nderiv: int) -> list[np.ndarray]:
    """P_n^{(1,0)}(t) and its first ``nderiv`` derivatives, flat float64 ``t``; blocked numpy."""
    a, b, c = _coefficients(n)
    outs = [np.empty_like(t) for _ in range(nderiv + 1)]
    for s in range(0, t.size, _BLOCK):
        x = t[s:s + _BLOCK]
        p_prev, p = np.zeros_like(x), np.ones_like(x)  # P_{-1}, P_0
        d_prev, d = np.zeros_like(x), np.zeros_like(x)
        e_prev, e = np.zeros_like(x), np.zeros_like(x)
        for m in range(1, n + 1):
            f = a[m] * x + b[m]
            if nderiv >= 2:
                e_prev, e = e, f * e + 2.0 * a[m] * d - c[m] * e_prev
            if nderiv >= 1:
                d_prev, d = d, f * d + a[m] * p - c[m] * d_prev
            p_prev, p = p, f * p - c[m] * p_prev
        outs[0][s:s + _BLOCK] = p
        if nderiv >= 1:
            outs[1][s:s + _BLOCK] = d
        if nderiv >= 2:
            outs[2][s:s + _BLOCK] = e
    return outs


# --------------------------------------------------------------------------- numba version
import importlib.util as _ilu

#: Whether numba is installed (it is imported on the first compiled evaluation, not here).
HAVE_NUMBA = _ilu.find_spec("numba") is not None

_NB_FUNCS: dict = {}


#: Work (values x degree) from which the compiled recurrence runs on all threads.  The default
#: never does: the OpenMP pool's spin-waiting after a parallel region slows the BLAS calls that
#: always follow a kernel evaluation here (measured: 6x on a Section 5 sweep on 2 shared cores,
#: Cholesky of a 676 x 676 matrix taking 1 s instead of 5 ms).  Lower it on a dedicated machine.
PARALLEL_WORK = 10**18


def _numba_funcs(parallel: bool):  # pragma: no cover - compiled code is not traced by coverage
    """Compile (once, cached on disk) the blocked recurrences, threaded or not."""
    if parallel in _NB_FUNCS:
        return _NB_FUNCS[parallel]
    import numba as nb

    blk = 256

    @nb.njit(parallel=parallel, cache=True, fastmath=True)
    def values(t, a, b, c, scale, out):
        # Two recurrence steps per sweep, alternating the two buffers (no copies), so the
        # inner loops are plain fused multiply-adds over a 256-vector that LLVM vectorises.
        size = t.size
        nblk = (size + blk - 1) // blk
        n = a.size - 1
        for ib in nb.prange(nblk):  # a plain range when not parallel
            s = ib * blk
            e = min(s + blk, size)
            w = e - s
            p0 = np.zeros(blk)
            p1 = np.ones(blk)
            x = np.zeros(blk)
            x[:w] = t[s:e]
            m = 1
            while m + 1 <= n:
                am = a[m]
                bm = b[m]
                cm = c[m]
                for j in range(blk):
                    p0[j] = (am * x[j] + bm) * p1[j] - cm * p0[j]
                am = a[m + 1]
                bm = b[m + 1]
                cm = c[m + 1]
                for j in range(blk):
                    p1[j] = (am * x[j] + bm) * p0[j] - cm * p1[j]
                m += 2
            if m == n:  # one step left: the result lands in p0
                am = a[m]
                bm = b[m]
                cm = c[m]
                for j in range(blk):
                    p0[j] = (am * x[j] + bm) * p1[j] - cm * p0[j]
                for j in range(w):
                    out[s + j] = scale * p0[j]
            else:
                for j in range(w):
                    out[s + j] = scale * p1[j]

    @nb.njit(parallel=parallel, cache=True, fastmath=True)
    def derivs(t, a, b, c, scale, out0, out1, out2, nderiv):
        size = t.size
        nblk = (size + blk - 1) // blk
        n = a.size - 1
        for ib in nb.prange(nblk):  # a plain range when not parallel
            s = ib * blk
            e = min(s + blk, size)
            w = e - s
            p0 = np.zeros(blk)
            p1 = np.ones(blk)
            d0 = np.zeros(blk)
            d1 = np.zeros(blk)
            e0 = np.zeros(blk)
            e1 = np.zeros(blk)
            x = t[s:e]
            for m in range(1, n + 1):
                am = a[m]
                bm = b[m]
                cm = c[m]
                for j in range(w):
                    f = am * x[j] + bm
                    if nderiv >= 2:
                        q2 = f * e1[j] + 2.0 * am * d1[j] - cm * e0[j]
                        e0[j] = e1[j]
                        e1[j] = q2
                    q1 = f * d1[j] + am * p1[j] - cm * d0[j]
                    q = f * p1[j] - cm * p0[j]
                    d0[j] = d1[j]
                    d1[j] = q1
                    p0[j] = p1[j]
                    p1[j] = q
            for j in range(w):
                out0[s + j] = scale * p1[j]
                out1[s + j] = scale * d1[j]
                if nderiv >= 2:
                    out2[s + j] = scale * e1[j]

    _NB_FUNCS[parallel] = {"values": values, "derivs": derivs}
    return _NB_FUNCS[parallel]


def _use_numba(size: int, backend: str) -> bool:
    if backend == "numpy":
        return False
    if backend == "numba":
        if not HAVE_NUMBA:
            raise InputError("backend='numba' requested but numba is not installed")
        return True
    if backend != "auto":
        raise InputError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
    return HAVE_NUMBA and size >= 2048


# --------------------------------------------------------------------------- public API
def jacobi_kernel(t, degree: int, *, out: np.ndarray | None = None,
                  backend: str = "auto") -> np.ndarray:
    """The reproducing kernel ``G_n(t) = (n+1)/(4π) P_n^{(1,0)}(t)``, elementwise.

    Parameters
    ----------
    t : array_like of float, any shape
        Cosines of angles between unit vectors, ``t = x . y`` (normally in [-1, 1]; values a few
        ulps outside are fine, the polynomial is evaluated as is).
    degree : int
        Polynomial degree n >= 0.
    out : ndarray of float64, optional
        Array of ``t``'s shape to write into (may be ``t`` itself when ``t`` is a C-contiguous
        float64 array: the evaluation is in place).
    backend : {"auto", "numba", "numpy"}
        "auto" uses numba for arrays of 2048 or more values when it is installed.

    Returns
    -------
    ndarray of float64, shape of ``t``
        ``G_n(t)`` (units: 1/steradian).
    """
    n = _degree(degree)
    arr = _as_t(t)
    shape = arr.shape
    flat = np.ascontiguousarray(arr).reshape(-1)
    if out is None:
        res = np.empty(flat.size)
    else:
        if not isinstance(out, np.ndarray) or out.shape != shape or out.dtype != np.float64 \
                or not out.flags.c_contiguous or not out.flags.writeable:
            raise InputError(f"out must be a writeable C-contiguous float64 array of shape "
                             f"{shape}")
        res = out.reshape(-1)
    scale = (n + 1) / _FOUR_PI
    if _use_numba(flat.size, backend):
        a, b, c = _coefficients(n)
        _numba_funcs(flat.size * n >= PARALLEL_WORK)["values"](flat, a, b, c, scale, res)
    else:
        res[...] = _recurrence_numpy(flat, n, 0)[0] * scale
    return res.reshape(shape)


def jacobi_kernel_derivatives(t, degree: int, *, order: int = 1,
                              backend: str = "auto") -> tuple[np.ndarray, ...]:
    """``G_n(t)`` with its derivatives ``G_n'(t)`` (and ``G_n''(t)`` for ``order=2``).

    Parameters
    ----------
    t : array_like of float, any shape
        Cosines ``x . y``.
    degree : int
        Polynomial degree n >= 0.
    order : {1, 2}
        Highest derivative returned.
    backend : {"auto", "numba", "numpy"}
        As for :func:`jacobi_kernel`.

    Returns
    -------
    tuple of ndarray of float64, each of ``t``'s shape
        ``(G, dG/dt)`` or ``(G, dG/dt, d2G/dt2)``.  Note ``G_n'(1) = (n+1)^2 n (n+2) / (16π)``.
    """
    n = _degree(degree)
    if order not in (1, 2):
        raise InputError(f"order must be 1 or 2, got {order!r}")
    arr = _as_t(t)
    shape = arr.shape
    flat = np.ascontiguousarray(arr).reshape(-1)
    scale = (n + 1) / _FOUR_PI
    if _use_numba(flat.size, backend):
        a, b, c = _coefficients(n)
        outs = [np.empty(flat.size) for _ in range(3)]
        _numba_funcs(flat.size * n >= PARALLEL_WORK)["derivs"](
            flat, a, b, c, scale, outs[0], outs[1], outs[2], order)
        outs = outs[:order + 1]
    else:
        outs = [o * scale for o in _recurrence_numpy(flat, n, order)]
    return tuple(o.reshape(shape) for o in outs)


def legendre_sum_kernel(t, degree: int) -> np.ndarray:
    """Reference form ``Σ_{l=0}^{n} (2l+1)/(4π) P_l(t)`` (Legendre recurrence; for checks).

    Parameters
    ----------
    t : array_like of float
        Cosines.
    degree : int
        n >= 0.

    Returns
    -------
    ndarray of float64, shape of ``t``
    """
    n = _degree(degree)
    x = _as_t(t)
    p_prev, p = np.zeros_like(x), np.ones_like(x)
    total = np.ones_like(x)  # l = 0 term (times 4π)
    for ell in range(1, n + 1):
        p_prev, p = p, ((2 * ell - 1) * x * p - (ell - 1) * p_prev) / ell
        total = total + (2 * ell + 1) * p
    return total / _FOUR_PI
