"""Exception and warning types raised by sphcvt.

Every error is a subclass of a built-in type (``ValueError``, ``TypeError``, ``UserWarning``)
so that callers can catch either the specific or the generic type.
"""

from __future__ import annotations

__all__ = [
    "SphcvtError",
    "InputError",
    "DegenerateInputError",
    "DensityError",
    "ConvergenceWarning",
    "IllConditionedWarning",
]


class SphcvtError(Exception):
    """Base class of all sphcvt exceptions."""


class InputError(SphcvtError, ValueError):
    """An argument has a wrong value (shape, range, NaN, ...)."""


class DegenerateInputError(InputError):
    """The input is geometrically degenerate (duplicates, coplanar, one great circle)."""


class DensityError(InputError):
    """A density function returned values that cannot be a density."""


class ConvergenceWarning(UserWarning):
    """An iterative method stopped before reaching its tolerance."""


class IllConditionedWarning(UserWarning):
    """A linear system is close to singular; results may be inaccurate."""
