"""Exact, order-independent sums: the serial evaluators' totals and the reductions of the
distributed evaluator.

A floating-point sum depends on the order of its terms, so a total reduced over blocks would
change in its last bits with the partition (the number of blocks, which worker answered first).
Here every block turns its terms into one exact integer (each float64 is ``mantissa * 2^e``, and
the mantissas are summed exactly per exponent), integers are added in a tree (associative and
exact), and the total is rounded once.  The result is the correctly rounded sum of all terms,
whatever the partition or the shape of the tree -- and the serial evaluator's total energy is
the same correctly rounded sum of the same per-cell terms (issue 16: same answers).
"""

from __future__ import annotations

from typing import Callable, Iterable

import math

import numpy as np
from numba import njit

__all__ = ["exact_partial", "exact_value", "exact_sum", "tree_reduce"]

#: the integer partials count units of 2^-OFFSET (below the smallest subnormal's 2^-1074 times
#: its 53-bit mantissa scaling)
OFFSET = 1127
_HALF = 26  # mantissas are split in two halves so that per-exponent sums cannot overflow
_BINS = OFFSET + 1024 - 53 + 1  # one bin per binary exponent of a finite float64


def exact_partial(values) -> int:
    """The exact sum of ``values`` (finite float64s) as an integer number of ``2^-OFFSET``.

    Parameters
    ----------
    values : array_like of float
        Terms; NaN or inf raise ``ValueError``.

    Returns
    -------
    int
        ``Σ values * 2^OFFSET`` exactly.
    """
    x = np.ascontiguousarray(values, dtype=np.float64).ravel()
    if x.size == 0:
        return 0
    hi, lo, ok = _exponent_bins(x)
    if not ok:
        raise ValueError("exact_partial needs finite values")
    total = 0
    for k in np.flatnonzero((hi != 0) | (lo != 0)):
        total += ((int(hi[k]) << _HALF) + int(lo[k])) << int(k)
    return total


@njit(cache=True)
def _exponent_bins(x):  # pragma: no cover - compiled
    """Per binary exponent, the sums of the high and low halves of the 53-bit mantissas
    (exact in int64: each half is below 2^27, so 2^36 terms cannot overflow)."""
    hi = np.zeros(_BINS, np.int64)
    lo = np.zeros(_BINS, np.int64)
    for i in range(x.shape[0]):
        v = x[i]
        if not np.isfinite(v):
            return hi, lo, False
        m, e = math.frexp(v)
        mant = np.int64(math.ldexp(m, 53))  # exact: |mant| < 2^53, v = mant 2^(e - 53)
        s = e + (OFFSET - 53)  # >= 0 for every float64, subnormals included
        h = mant >> _HALF
        hi[s] += h
        lo[s] += mant - (h << _HALF)
    return hi, lo, True


def exact_value(partial: int) -> float:
    """The float nearest to ``partial * 2^-OFFSET`` (correctly rounded)."""
    return float(int(partial) / (1 << OFFSET))


def exact_sum(values) -> float:
    """The correctly rounded sum of ``values`` (independent of their order)."""
    return exact_value(exact_partial(values))


def tree_reduce(items: Iterable, combine: Callable, *, fanin: int = 8):
    """Reduce ``items`` with ``combine(list) -> item`` in a tree of fan-in ``fanin``.

    ``combine`` gets at most ``fanin`` items at a time; for exact integer partials
    (``combine=sum``) the result does not depend on the tree.
    """
    level = list(items)
    if not level:
        raise ValueError("tree_reduce needs at least one item")
    fanin = max(2, int(fanin))
    while len(level) > 1:
        level = [combine(level[i:i + fanin]) for i in range(0, len(level), fanin)]
    return level[0]
