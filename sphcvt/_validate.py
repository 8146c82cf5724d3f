"""Small argument validators shared by the package; every message names the argument."""

from __future__ import annotations

import numbers

import numpy as np

from .errors import InputError

__all__ = ["as_points", "real_array", "positive_float", "positive_int", "sphere_radius",
           "surface_length", "as_generator", "RADIUS_RANGE"]


def real_array(values, *, name: str) -> np.ndarray:
    """``values`` as a numpy array of real numbers (any shape, its own dtype), or a
    ``TypeError`` naming ``name``: object, string and complex arrays are refused (numpy would
    drop an imaginary part with only a warning)."""
    try:
        arr = np.asarray(values)
    except Exception as exc:  # pragma: no cover - exotic objects
        raise TypeError(f"{name} must be array-like, got {type(values).__name__}") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise TypeError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        raise TypeError(f"{name} must be real, got dtype {arr.dtype}")
    return arr


def as_points(points, *, name: str = "points", dim: int | tuple[int, ...] = 3,
              min_count: int = 1) -> np.ndarray:
    """Return ``points`` as a C-contiguous ``(n, dim)`` float64 array, or raise.

    ``dim`` may be a tuple of accepted column counts (e.g. ``(2, 3)`` for densities, which are
    evaluated on planar ``(m, 2)`` and embedded ``(m, 3)`` points alike).

    Raises
    ------
    TypeError
        If ``points`` is not numeric.
    ValueError
        If the shape is wrong, there are fewer than ``min_count`` rows, or values are not finite.
    """
    arr = real_array(points, name=name)
    dims = (dim,) if isinstance(dim, numbers.Integral) else tuple(dim)
    if arr.ndim != 2 or arr.shape[1] not in dims:
        want = " or ".join(f"(n, {d})" for d in dims)
        raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    if arr.shape[0] < min_count:
        raise InputError(f"{name} needs at least {min_count} points, got {arr.shape[0]}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        idx = np.flatnonzero(bad)[:5].tolist()
        raise InputError(f"{name} contains NaN or inf (rows {idx})")
    return arr


def positive_float(value, *, name: str) -> float:
    """Return ``value`` as a finite float > 0, or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"{name} must be a finite number > 0, got {value}")
    return value


#: the radii a sphere may have: its energies (R^4 times a density) and their reciprocals stay
#: well inside double precision (at 1e50 the optimizer's residuals already differ from those
#: at radius 1; at 1e-60 the energy underflows to 0 and a run "converges" at once)
RADIUS_RANGE = (1e-30, 1e30)


def sphere_radius(value, *, name: str = "radius") -> float:
    """``value`` as a sphere radius: a finite float > 0 within :data:`RADIUS_RANGE` (beyond
    it powers of R over- or underflow: a point on a sphere of radius 1e300 has norm inf)."""
    return surface_length(value, name=name)


def surface_length(value, *, name: str) -> float:
    """``value`` as a length of a surface (a radius, a side, a mesh's extent): a finite
    float > 0 within :data:`RADIUS_RANGE`, where the CVT energy (length^4 times a density)
    and its gradients stay finite, normal doubles; the error names ``name``."""
    r = positive_float(value, name=name)
    lo, hi = RADIUS_RANGE
    if not lo <= r <= hi:
        raise InputError(f"{name} must lie in [{lo:g}, {hi:g}] (the energies' powers of lengths "
                         f"must stay finite doubles), got {r:g}")
    return r


def positive_int(value, *, name: str, minimum: int = 1) -> int:
    """Return ``value`` as an int >= ``minimum``, or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    value = int(value)
    if value < minimum:
        raise InputError(f"{name} must be >= {minimum}, got {value}")
    return value


def as_flag(value, *, name: str) -> bool:
    """``value`` as a bool; anything but ``True``/``False`` (a numpy bool included) is refused
    naming ``name`` (the string ``"no"`` would otherwise count as true)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise InputError(f"{name} must be True or False, got {value!r}")


def as_generator(rng, *, name: str = "rng") -> np.random.Generator:
    """Return a ``numpy.random.Generator`` from a Generator, an integer seed or None.

    ``None`` means fresh entropy from the operating system, as ``numpy.random.default_rng()``;
    pass a seed or a Generator for a reproducible run.
    """
    if rng is None:
        return np.random.default_rng()
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, numbers.Integral) and not isinstance(rng, bool):
        if rng < 0:
            raise InputError(f"{name} seed must be >= 0, got {rng}")
        return np.random.default_rng(int(rng))
    raise TypeError(
        f"{name} must be a numpy.random.Generator, an integer seed or None, "
        f"got {type(rng).__name__}"
    )
