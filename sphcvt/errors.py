"""Exception and warning types raised by sphcvt.

Every error is a subclass of a built-in type (``ValueError``, ``TypeError``, ``UserWarning``)
so that callers can catch either the specific or the generic type.
"""

from __future__ import annotations

__all__ = [
    "MeshFileWarning",
    "SphcvtError",
    "InputError",
    "DegenerateInputError",
    "DuplicatePointsError",
    "DensityError",
    "ZeroDensityError",
    "ClusterError",
    "ConvergenceWarning",
    "IllConditionedWarning",
    "ProjectionWarning",
    "Interrupted",
    "caused_by_interrupt",
]


class SphcvtError(Exception):
    """Base class of all sphcvt exceptions."""


class InputError(SphcvtError, ValueError):
    """An argument has a wrong value (shape, range, NaN, ...)."""


class DegenerateInputError(InputError):
    """The input is geometrically degenerate (duplicates, coplanar, one great circle)."""


class DuplicatePointsError(DegenerateInputError):
    """Two or more generators closer than ``sphcvt.tol.duplicate`` (made by
    :func:`duplicate_pairs_error`)."""


def duplicate_pairs_error(name: str, pairs, scale: str) -> DuplicatePointsError:
    """The one message for duplicate generators: ``pairs`` of indices, ``scale`` how the
    threshold is written (``"1e-10 * radius"``)."""
    pairs = [(int(a), int(b)) for a, b in pairs]
    shown = ", ".join(f"({a}, {b})" for a, b in pairs[:5])
    return DuplicatePointsError(f"{name} contains {len(pairs)} duplicate or near-duplicate pairs "
                                f"(closer than {scale}): indices {shown}")


class DensityError(InputError):
    """A density function returned values that cannot be a density."""


class ZeroDensityError(DensityError):
    """A density is zero at every sample point of a diagram (its CVT is undefined)."""


class ClusterError(SphcvtError, ConnectionError):
    """A Dask cluster lost the work it was given (a worker killed too often, a task
    cancelled) -- the run's inputs were fine."""


class ConvergenceWarning(UserWarning):
    """An iterative method stopped before reaching its tolerance."""


class IllConditionedWarning(UserWarning):
    """A linear system is close to singular; results may be inaccurate."""


class ProjectionWarning(UserWarning):
    """Input points slightly off the surface were projected onto it."""


class MeshFileWarning(UserWarning):
    """A mesh file read is usable but not as its conventions say (a stale ``sphere_radius``,
    NaN in a mask, a header's count that its size contradicts)."""


class Interrupted(KeyboardInterrupt):
    """An optimizer was interrupted (Ctrl-C) after saving what it could.

    Attributes
    ----------
    method : str
        The optimizer.
    checkpoint : str or None
        The checkpoint file written just before stopping (None when none was asked for).
    iterations, evaluations : int
        Work done before the interruption (in the interrupted level, for a cascade).
    """

    def __init__(self, method: str, *, checkpoint=None, iterations: int = 0,
                 evaluations: int = 0) -> None:
        self.method = method
        self.checkpoint = None if checkpoint is None else str(checkpoint)
        self.iterations = int(iterations)
        self.evaluations = int(evaluations)
        where = (f"; state saved to {self.checkpoint} (resume with the same arguments and "
                 "resume=True)" if self.checkpoint else "; no checkpoint was asked for")
        super().__init__(f"{method} interrupted after {self.iterations} iterations{where}")


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is, or was caused by, a Ctrl-C.

    A SIGINT that arrives while numba converts a compiled function's arguments or result is
    reported as a ``SystemError`` ("returned a result with an exception set") chained to the
    ``KeyboardInterrupt``; such errors are interruptions, not bugs.
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False
