"""Small argument validators shared by the package; every message names the argument."""

from __future__ import annotations

import numbers
import os

import numpy as np

from .errors import InputError

__all__ = ["as_points", "real_array", "positive_float", "positive_int", "sphere_radius",
           "surface_length", "as_generator", "RADIUS_RANGE", "check_memory", "available_memory",
           "memory_limit", "format_bytes", "parse_bytes"]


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


#: allocations up to this size are never checked (reading the memory counters costs more
#: than they do, and every machine has that much)
ALWAYS_FITS = 1 << 26

#: what :func:`available_memory` assumes where the operating system says nothing
#: (no ``/proc/meminfo`` and no ``sysconf`` page counts)
FALLBACK_MEMORY = 1 << 40


def _read_text(path: str) -> str | None:
    try:
        with open(path, encoding="ascii") as fh:
            return fh.read().strip()
    except (OSError, ValueError):
        return None


def parse_bytes(text: str, *, name: str = "SPHCVT_MEMORY_LIMIT") -> float:
    """``"8G"``, ``"500M"``, ``"2.5e9"`` as bytes (binary prefixes), or an error naming
    ``name``."""
    import re

    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([kKmMgGtT]?)i?[bB]?\s*", text)
    if not m:
        raise InputError(f"{name} must be a number of bytes such as 8G or 500M, got {text!r}")
    scale = {"": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}[m.group(2).lower()]
    return float(m.group(1)) * scale


def _meminfo_available() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes (None where there is none)."""
    import re

    m = re.search(r"^MemAvailable:\s+(\d+)\s*kB", _read_text("/proc/meminfo") or "", re.M)
    return int(m.group(1)) * 1024 if m else None


def _cgroup_headroom() -> int | None:
    """The bytes left under this container's memory limit (cgroup v2 ``memory.max`` less
    ``memory.current``, or v1 ``memory.limit_in_bytes`` less ``memory.usage_in_bytes``);
    None without a limit."""
    for limit, usage in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                         ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                          "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        cap, used = _read_text(limit), _read_text(usage)
        if cap is None or not cap.isdigit():
            continue   # "max": no limit at this level
        if int(cap) >= 1 << 60:   # v1 writes "no limit" as a huge number
            return None
        return max(0, int(cap) - (int(used) if used and used.isdigit() else 0))
    return None


def _address_space_headroom() -> int | None:
    """The bytes left under this process's address-space limit (``RLIMIT_AS`` less the
    ``VmSize`` already mapped); None without a limit."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    except (ImportError, OSError, ValueError, AttributeError):
        return None
    if soft == resource.RLIM_INFINITY or soft < 0:
        return None
    used = 0
    status = _read_text("/proc/self/status") or ""
    for line in status.splitlines():
        if line.startswith("VmSize:"):
            try:
                used = int(line.split()[1]) * 1024
            except (ValueError, IndexError):
                pass
            break
    return max(0, int(soft) - used)


def memory_limit() -> tuple[float, str]:
    """The bytes this process may still allocate and where the number comes from: the one
    probe of the package (the library's size guard :func:`check_memory` and the command
    line's estimates both ask it).

    ``SPHCVT_MEMORY_LIMIT`` if set (e.g. ``8G``); else the least of the kernel's
    ``MemAvailable`` (``/proc/meminfo``), the room left under a container's memory limit
    (cgroup v2 or v1) and under an address-space limit (``ulimit -v``); else the free or
    installed pages of ``sysconf``; else :data:`FALLBACK_MEMORY`.
    """
    env = os.environ.get("SPHCVT_MEMORY_LIMIT")
    if env:
        return parse_bytes(env), "SPHCVT_MEMORY_LIMIT"
    found: list[tuple[float, str]] = []
    for room, source in ((_meminfo_available(), "available"),
                         (_cgroup_headroom(), "left under the container's limit"),
                         (_address_space_headroom(), "left under the address-space limit")):
        if room is not None:
            found.append((float(room), source))
    if found:
        return min(found)
    for pages, source in (("SC_AVPHYS_PAGES", "free"), ("SC_PHYS_PAGES", "installed")):
        try:
            avail = float(os.sysconf(pages) * os.sysconf("SC_PAGE_SIZE"))
        except (AttributeError, ValueError, OSError):
            continue
        if avail > 0:
            return avail, source
    return float(FALLBACK_MEMORY), "assumed"


def available_memory() -> int:
    """The bytes this process can still allocate (:func:`memory_limit`'s number)."""
    return int(memory_limit()[0])


def format_bytes(nbytes) -> str:
    """``1.5e9`` -> ``"1.5 GB"`` (decimal units; any size: a count of 4^40 points too)."""
    try:
        n = float(nbytes)
    except OverflowError:
        return f"more than 10^{len(str(int(nbytes))) - 1} bytes"
    for unit, size in (("EB", 1e18), ("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6),
                       ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.2g} {unit}" if n / size < 10 else f"{n / size:.0f} {unit}"
    return f"{n:.0f} B"


def check_memory(nbytes, *, name: str, what: str) -> None:
    """Refuse, before anything is allocated, work that needs about ``nbytes`` bytes when
    that is more than the memory this process can get (:func:`available_memory`).

    The one size guard of the package: each entry point estimates what it will allocate (at
    least the arrays it returns) and calls this before any long work.

    Parameters
    ----------
    nbytes : int or float
        The estimate (any size: an exact int of 4^40 points is fine).
    name : str
        The argument that asks for it (named in the message).
    what : str
        What would be made, e.g. ``"10,000,000,000,000 points (an (n, 3) float64 array)"``.

    Raises
    ------
    InputError
        ``"n: 10,000,000,000,000 points ... would need about 218 TiB of memory, more than
        the 22.6 GiB available"``.
    """
    if nbytes <= ALWAYS_FITS:
        return
    avail = available_memory()
    if nbytes > avail:
        raise InputError(f"{name}: {what} would need about {format_bytes(nbytes)} of memory, "
                         f"more than the {format_bytes(avail)} available")
