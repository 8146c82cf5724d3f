"""Size estimates before a command starts: cells, peak memory and a time range, and the refusal
of what cannot fit in this machine's memory.

Every command builds an :class:`Estimate` from its arguments before any long work and passes it
to :func:`check_budget`, which refuses (exit 2, naming the argument and the estimate) a run
whose peak memory would exceed the memory available, unless ``--force`` is given; a run
estimated to take more than :data:`ANNOUNCE_SECONDS` (or more than half the memory) is
announced on stderr.  ``SPHCVT_MEMORY_LIMIT`` (bytes, or with a unit: ``8G``, ``500M``)
replaces the memory found on the machine.

The models are linear fits of peak RSS and wall time measured on a 2-core machine (the
closing notes of the first-hour and memory work give the numbers); the time range spans a fast machine and an early convergence
(low end) to a slow one using every allowed evaluation (high end).  They are estimates: their
job is to tell 10^5 cells from 10^9, not 1.0 GB from 1.2 GB.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

from .._validate import format_bytes
from .._validate import memory_limit as available_memory
from ..errors import InputError

__all__ = ["Estimate", "available_memory", "check_budget", "format_bytes", "format_seconds",
           "ccvt_estimate", "grid_estimate", "voronoi_estimate", "analyze_estimate",
           "section5_estimate", "ANNOUNCE_SECONDS"]

#: runs estimated to take longer than this (upper end, s) are announced on stderr
ANNOUNCE_SECONDS = 30.0

#: resident memory of the interpreter with numpy, scipy and the numba kernels loaded (bytes)
BASE_BYTES = 250e6

# peak RSS per generator / cell (bytes), measured: ccvt (lloyd 1.4 KB, plbfgs 2.3 KB),
# grid (generation is the peak since the piecewise export, issue 14: 1.1 KB at 2.6M cells,
# 1.3 KB at 655k, 1.9 KB for the refined 60-15 km -- 0.90 GB, 1.4 KB above BASE_BYTES -- and
# 2.1-2.4 KB for 60-3 km at tol 1e-5 before the preconditioner's rebuilds were slimmed;
# validation/bench_grid_memory.py), demo (+ pictures), voronoi (0.74 KB): 2.5 KB keeps the
# tight-tolerance variable widths inside the estimate
CCVT_BYTES_PER_POINT = 2.5e3
GRID_BYTES_PER_CELL = 2.5e3
#: the demo's pictures (VTK, pyvista and matplotlib loaded, then per cell): measured peak RSS
#: 2026-12-25, sphcvt demo 240 km / 120 km: 657 / 880 MB against 253 / 322 MB with
#: --no-pictures, i.e. ~355 MB plus ~5 kB a cell (the per-cell figure alone had estimated
#: 618 MB for the 880 MB run)
PICTURE_BASE_BYTES = 360e6
PICTURE_BYTES_PER_CELL = 5.5e3
VORONOI_BYTES_PER_POINT = 1.0e3

# wall time per generator and evaluation (s): 0.4 us (flip repair, multilevel) to 12 us (a
# fresh hull every evaluation on a busy 2-core machine)
EVAL_SECONDS = (0.3e-6, 15e-6)
# per cell: MPAS fields, invariants, writing, quality report (grid); the pictures (demo)
MESH_SECONDS = (10e-6, 60e-6)
PICTURE_SECONDS = (30e-6, 200e-6)
# Voronoi diagram per point
VORONOI_SECONDS = (2e-6, 20e-6)
# interpolation analysis: O(k^3) factorisations and O(k^2 M) Lebesgue sampling
ANALYZE_K3_SECONDS = (0.7e-9, 6e-9)
ANALYZE_K2M_SECONDS = (2e-11, 1.2e-10)
#: per sample point, whatever k: the Fibonacci set, its copy beside the nodes, the Lebesgue
#: values and their sort, the sampled mesh norm's k-d tree queries (helper-60 measured 25 s and
#: 1.67 GB for 10^7 samples of 16 nodes, where the k^2 M term had said 3 s and 0.9 GB)
ANALYZE_SAMPLE_SECONDS = (1.5e-6, 4e-6)
ANALYZE_SAMPLE_BYTES = 170.0
#: the work arrays of the Gram matrix: G, its factor, a copy, the kernel matrix (k x k each)
ANALYZE_MATRICES = 4
#: bytes of the chunked (k, m) work arrays of :mod:`sphcvt.interp.gram`
ANALYZE_CHUNK_BYTES = 4 * 48 * 2**20


@dataclass
class Estimate:
    """What a run will need.

    Attributes
    ----------
    flag : str
        The argument(s) that set the size, as typed (``"--resolution 480m"``).
    what : str
        The size in words (``"about 2.5e+09 cells"``).
    memory : float
        Peak memory (bytes).
    seconds : (float, float)
        Wall-time range (s).
    hint : str
        What to change to make it smaller.
    """

    flag: str
    what: str
    memory: float
    seconds: tuple[float, float]
    hint: str = ""
    extra: dict = field(default_factory=dict)

    def describe(self) -> str:
        """``"about 40,962 cells, ~0.56 GB peak memory, 3 s - 40 s"``."""
        lo, hi = self.seconds
        return (f"{self.what}, ~{format_bytes(self.memory)} peak memory, "
                f"{format_seconds(lo)} - {format_seconds(hi)}")

    def as_dict(self) -> dict:
        """JSON-friendly form (for reports)."""
        return {"size": self.what, "memory_bytes": float(self.memory),
                "seconds_low": float(self.seconds[0]), "seconds_high": float(self.seconds[1]),
                **self.extra}


def format_seconds(s: float) -> str:
    """A duration in the largest sensible unit: ``"40 s"``, ``"3 min"``, ``"2.5 h"``, ``"4 days"``."""
    s = float(s)
    if not math.isfinite(s) or s >= 1000 * 3.156e7:
        return "forever"   # beyond a millennium the digits say nothing
    for unit, size in (("years", 3.156e7), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if s >= size:
            v = s / size
            return f"{v:.2g} {unit}" if v < 10 else f"{v:.0f} {unit}"
    return f"{s:.2g} s" if s < 10 else f"{s:.0f} s"


def check_budget(est: Estimate, *, cmd: str, force: bool = False, quiet: bool = False) -> dict:
    """Refuse ``est`` if it cannot fit in memory (unless ``force``); announce long runs.

    Returns the estimate as a dict (with the memory found) for the command's report.
    """
    limit, source = available_memory()
    if est.memory > limit:
        if not force:
            hint = f"{est.hint}, or " if est.hint else ""
            raise InputError(
                f"{est.flag} means {est.what}, which needs about {format_bytes(est.memory)} of "
                f"memory, more than the {format_bytes(limit)} {source} on this machine (and "
                f"{format_seconds(est.seconds[0])} - {format_seconds(est.seconds[1])}); "
                f"{hint}pass --force to try anyway")
        if not quiet:
            print(f"sphcvt {cmd}: warning: {est.describe()}: more than the "
                  f"{format_bytes(limit)} of memory {source}; running anyway (--force)",
                  file=sys.stderr, flush=True)
    elif not quiet and (est.seconds[1] >= ANNOUNCE_SECONDS or est.memory > 0.5 * limit):
        print(f"sphcvt {cmd}: estimate: {est.describe()}", file=sys.stderr, flush=True)
    return {**est.as_dict(), "memory_available_bytes": float(limit)}


# ------------------------------------------------------------------------------ models
def _count(n: float) -> str:
    return f"{n:,.0f}" if n < 1e7 else f"{n:.2g}"


def ccvt_estimate(n: int, *, max_evals: int, flag: str, degree: int | None = None) -> Estimate:
    """``sphcvt ccvt``: ``n`` generators, at most ``max_evals`` evaluations."""
    q = 1.0 if degree is None else max(1.0, ((degree + 2) // 2) ** 2 / 6.0)  # quadrature nodes
    mem = BASE_BYTES + n * CCVT_BYTES_PER_POINT * min(q, 8.0)
    evals_lo = min(max_evals, 10)
    secs = (1.0 + evals_lo * n * EVAL_SECONDS[0],
            3.0 + max_evals * n * EVAL_SECONDS[1] * q)
    return Estimate(flag, f"{_count(n)} generators", mem, secs,
                    hint="ask for fewer generators", extra={"n": int(n)})


def grid_estimate(n: int, *, max_evals: int, flag: str, pictures: bool = False,
                  hint: str = "") -> Estimate:
    """``sphcvt grid`` / ``sphcvt demo``: ``n`` cells, at most ``max_evals`` evaluations."""
    per_cell = GRID_BYTES_PER_CELL + (PICTURE_BYTES_PER_CELL if pictures else 0.0)
    mem = BASE_BYTES + (PICTURE_BASE_BYTES if pictures else 0.0) + n * per_cell
    pic = PICTURE_SECONDS if pictures else (0.0, 0.0)
    secs = (1.0 + n * (min(max_evals, 20) * EVAL_SECONDS[0] + MESH_SECONDS[0] + pic[0]),
            5.0 + n * (max_evals * EVAL_SECONDS[1] + MESH_SECONDS[1] + pic[1]))
    return Estimate(flag, f"about {_count(n)} cells", mem, secs, hint=hint,
                    extra={"cells": int(n)})


#: Peak memory and seconds per cell of the commands that read a whole mesh file (measured
#: 2026-12-25 on a 163,842-cell MPAS file: check 1.28 GB / 7.3 s, cull --mask land 1.0 GB /
#: 8.1 s, region --circle 0.43 GB / 3.7 s; 6.3 / 4.6 / 1.1 kB per cell beyond the base,
#: region's rounded up for a large region)
MESH_FILE_COST = {"check": (6.5e3, 45e-6), "cull": (5.0e3, 50e-6), "region": (3.0e3, 25e-6)}


def mesh_file_cells(path) -> int | None:
    """The cell count a mesh file declares (MPAS ``nCells``, SCRIP ``grid_size``, ESMF
    ``elementCount``, a UGRID face dimension, else its largest dimension), read from its
    header; None where the file cannot be read (the command then says why)."""
    from ..grids.netcdf_guard import classic_layout, probe_open

    try:
        # a classic header is parsed here (the netCDF library can crash the interpreter on a
        # corrupt one); a NETCDF4/HDF5 file is opened only after a child process survived it
        layout = classic_layout(path)
        if layout is not None:
            dims = {d: int(k) for _, ds_dims in layout.values() for d, k in ds_dims}
        else:
            probe_open(path, what="mesh file")
            import netCDF4

            with netCDF4.Dataset(path) as ds:
                dims = {k: len(v) for k, v in ds.dimensions.items()}
    except Exception:   # noqa: BLE001  (corrupt, not NetCDF: the command's reader says so)
        return None
    for name in ("nCells", "grid_size", "elementCount"):   # MPAS, SCRIP, ESMF
        if name in dims:
            return int(dims[name])
    faces = [k for k, v in dims.items() if "face" in k.lower() and "max" not in k.lower()
             and "edge" not in k.lower() and "node" not in k.lower()]   # UGRID's n_face
    if faces:
        return int(max(dims[k] for k in faces))
    return int(max(dims.values())) if dims else None


def mesh_file_estimate(path, *, cmd: str, flag: str) -> Estimate | None:
    """``sphcvt check`` / ``cull`` / ``region``: the whole mesh file read, worked on, written."""
    n = mesh_file_cells(path)
    if n is None:
        return None
    per_cell, secs = MESH_FILE_COST[cmd]
    return Estimate(flag, f"a mesh of {_count(n)} cells", BASE_BYTES + n * per_cell,
                    (0.5 + 0.5 * n * secs, 2.0 + 3.0 * n * secs), extra={"cells": int(n)})


def voronoi_estimate(n: int, *, flag: str) -> Estimate:
    """``sphcvt voronoi``: the diagram of ``n`` points."""
    return Estimate(flag, f"{_count(n)} points", BASE_BYTES + n * VORONOI_BYTES_PER_POINT,
                    (0.5 + n * VORONOI_SECONDS[0], 2.0 + n * VORONOI_SECONDS[1]),
                    extra={"n": int(n)})


def _analyze_cost(k: int, samples: int, fixed=(0.5, 3.0)) -> tuple[float, tuple[float, float]]:
    mem = (BASE_BYTES + ANALYZE_MATRICES * 8.0 * k * k + ANALYZE_CHUNK_BYTES
           + ANALYZE_SAMPLE_BYTES * samples)
    secs = tuple(fixed[i] + ANALYZE_K3_SECONDS[i] * k**3 + ANALYZE_K2M_SECONDS[i] * k * k * samples
                 + ANALYZE_SAMPLE_SECONDS[i] * samples for i in (0, 1))
    return mem, secs


def analyze_estimate(k: int, degree: int, *, samples: int, flag: str) -> Estimate:
    """``sphcvt analyze``: ``k`` nodes, polynomial degree ``degree``, ``samples`` samples."""
    mem, secs = _analyze_cost(max(k, (degree + 1) ** 2), samples)
    return Estimate(flag, f"{_count(k)} nodes at degree {degree} with {_count(samples)} samples",
                    mem, secs, hint="use a smaller --degree or fewer --samples",
                    extra={"k": int(k), "degree": int(degree)})


#: families of the Section 5 sweep whose points are optimised per degree (several CCVT runs,
#: polishing, energy minimisations): their rows cost this many analyses' time
SECTION5_OPTIMISED = {"ccvt": 2.0, "ccvt_selected": 8.0, "ccvt_maxdet": 30.0,
                      "ccvt_lebesgue": 80.0, "maxdet": 30.0, "coulomb": 10.0}


def section5_estimate(nmin: int, nmax: int, families, *, samples: int, flag: str) -> Estimate:
    """``sphcvt section5``: degrees ``nmin..nmax`` for each family."""
    kmax = (nmax + 1) ** 2
    mem, _ = _analyze_cost(kmax, samples)
    lo, hi = 0.5, 3.0
    rows = 0
    for fam in families:
        if fam == "icosahedral":
            continue
        factor = SECTION5_OPTIMISED.get(fam, 1.0)
        for n in range(nmin, nmax + 1):
            _, (a, b) = _analyze_cost((n + 1) ** 2, samples, fixed=(0.02, 0.3))
            lo += a * (1.0 if factor == 1.0 else 0.3 * factor)
            hi += b * factor
            rows += 1
    return Estimate(flag, f"{rows} rows up to degree {nmax} ({_count(kmax)} nodes)", mem,
                    (lo, hi), hint="use a smaller --nmax or fewer --families",
                    extra={"rows": rows})
