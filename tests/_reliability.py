"""Shared machinery of the reliability suite (issue 17): hostile inputs, invariants, counters,
per-case time limits.

* **Profiles** (registered in ``tests/conftest.py``): ``ci`` (the default: 200 cases per
  routine, derandomised so CI runs the same cases every time), ``quick`` (10^3, where
  :func:`budget` lets slow routines take a fraction) and ``long`` (10^4 cases per routine,
  random; ``validation/reliability.py`` runs it).  One parametrized instance of a test is one
  routine, so each gets the profile's full count.
* **Hostile inputs**: :func:`sphere_case` draws a point set of one of the issue's families
  (co-circular / co-spherical sets, hemispheres, tiny caps, near-duplicates down to 1e-9,
  antipodal pairs, poles and dateline, integer lattice points, n = 4, n at the size limit) on
  a sphere of a hostile radius, in a hostile array layout (float32, integers, non-contiguous,
  read-only, Python lists).  The numbers come from a seed that hypothesis draws, so failures
  shrink to a (family, seed, ...) tuple that :func:`make_sphere_case` rebuilds exactly.
* **Invariants**: :func:`check_voronoi` (areas sum to 4πR², each cell contains its generator
  and only points nearest to it, Euler's formula), :func:`check_polygon_voronoi`.
* **Counters**: :func:`record` counts the inputs tried per routine and their outcomes; with
  ``SPHCVT_RELIABILITY_COUNTS=DIR`` each process writes ``DIR/counts-<pid>.json`` at exit
  (the validation script adds them up).
* **Time limit**: :func:`time_limit` fails a case that runs longer than its limit (SIGALRM,
  then a hard ``faulthandler`` exit if the case is stuck in compiled code).
"""

from __future__ import annotations

import atexit
import contextlib
import faulthandler
import json
import math
import os
import signal
import sys
import threading
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

try:  # the helpers are also used by validation/reliability.py, where hypothesis may be absent
    from hypothesis import HealthCheck, settings
    from hypothesis import strategies as st
except ImportError:  # pragma: no cover
    settings = st = HealthCheck = None

# ============================================================================ profiles, counters
#: cases per routine of each profile (the hypothesis ``max_examples``)
PROFILE_EXAMPLES = {"ci": 200, "long": 10_000, "quick": 1_000}
#: per-case time limit (s) of each profile: generous, the machine is shared
CASE_SECONDS = {"ci": 30.0, "long": 60.0, "quick": 60.0}


def register_profiles() -> None:
    """Register the hypothesis profiles and load ``$HYPOTHESIS_PROFILE`` (default ``ci``)."""
    common = dict(deadline=None, database=None, print_blob=True,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                         HealthCheck.filter_too_much])
    settings.register_profile("ci", max_examples=PROFILE_EXAMPLES["ci"], derandomize=True,
                              **common)
    settings.register_profile("quick", max_examples=PROFILE_EXAMPLES["quick"], **common)
    settings.register_profile("long", max_examples=PROFILE_EXAMPLES["long"], **common)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def profile() -> str:
    name = os.environ.get("HYPOTHESIS_PROFILE", "ci")
    return name if name in PROFILE_EXAMPLES else "ci"


def budget(fraction: float = 1.0, *, minimum: int = 10):
    """Hypothesis settings: the profile's cases for each routine, ``fraction`` of them (at least
    ``minimum``) in the quick profile.

    Every routine gets the profile's full count in CI (200: "a few hundred per routine") and in
    the long profile (10^4, the issue's figure); only the quick profile (``reliability.py
    --quick``, a few minutes) lets slow routines take a share.
    """
    n = PROFILE_EXAMPLES[profile()]
    if profile() == "quick":
        n = max(minimum, int(round(n * fraction)))
    return settings(max_examples=n)


_COUNTS: dict = defaultdict(lambda: defaultdict(int))


_RECORDED = [0]


def record(routine: str, outcome: str) -> None:
    """Count one input tried on ``routine`` with ``outcome`` (``"ok"``, ``"refused:Type"``);
    the counts are also written every 250 inputs (a long run stopped by a time limit keeps
    what it counted)."""
    _COUNTS[routine][outcome] += 1
    _RECORDED[0] += 1
    if _RECORDED[0] % 250 == 0:
        _dump_counts()


def counts() -> dict:
    return {k: dict(v) for k, v in _COUNTS.items()}


def _dump_counts() -> None:
    where = os.environ.get("SPHCVT_RELIABILITY_COUNTS")
    if not where or not _COUNTS:
        return
    os.makedirs(where, exist_ok=True)
    path = os.path.join(where, f"counts-{os.getpid()}.json")
    with open(path + ".tmp", "w") as fh:
        json.dump(counts(), fh)
    os.replace(path + ".tmp", path)  # a run killed mid-write keeps the previous counts


atexit.register(_dump_counts)


class CaseTimeout(AssertionError):
    """A case ran past its time limit (a hang, as far as the suite is concerned)."""


_TIMED: set = set()


@contextlib.contextmanager
def time_limit(seconds: float | None = None, *, first: str | None = None):
    """Fail the enclosed case if it runs longer than ``seconds`` (default: the profile's).

    The first case of each test (``first``: any key; default the calling test's name) in a
    process gets 10 minutes: it compiles the numba kernels it needs (a cold cache, a loaded
    machine), which is no hang.

    SIGALRM raises :class:`CaseTimeout` in Python code; a case stuck in compiled code is
    ended by ``faulthandler`` (tracebacks of every thread, then exit) after twice the limit,
    so a hang can never stall the suite.  Only in the main thread (elsewhere: no limit).
    """
    seconds = CASE_SECONDS[profile()] if seconds is None else float(seconds)
    key = first if first is not None else os.environ.get("PYTEST_CURRENT_TEST", "").split(" ")[0]
    if key not in _TIMED:
        _TIMED.add(key)
        seconds = max(seconds, 600.0)
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def alarm(signum, frame):
        raise CaseTimeout(f"case ran longer than {seconds:g} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    faulthandler.dump_traceback_later(2 * seconds + 5, exit=True)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        faulthandler.cancel_dump_traceback_later()


def sphcvt_error_types():
    """What a routine may raise on bad or degenerate input: sphcvt's errors (which subclass
    ValueError) and TypeError for a non-numeric argument."""
    from sphcvt.errors import SphcvtError

    return (SphcvtError,)


# ============================================================================ hostile point sets
#: the radii the issue names, the Earth's (MPAS), and the unit sphere
RADII = (1.0, 1e-6, 6.4e6, 1e9, 6371229.0)
#: array layouts and dtypes of the input
LAYOUTS = ("c", "fortran", "strided", "reversed", "readonly", "float32", "list")
FAMILIES = ("random", "n4", "platonic", "latlon", "hemisphere", "cap", "cluster",
            "duplicates", "antipodal", "poles_dateline", "integer", "great_circle", "size_limit")

#: n at the size limit of a property case (the long profile goes further)
SIZE_LIMIT = {"ci": 2000, "quick": 5000, "long": 20000}


@dataclass
class SphereCase:
    """A hostile point set: ``points`` as handed to the routine (any layout/dtype), the
    ``radius`` to pass, what it is, and what the routine must do with it."""

    family: str
    points: object
    radius: float
    layout: str
    params: dict = field(default_factory=dict)
    #: the routine must succeed (a well-posed input whose numbers survive the layout)
    must_succeed: bool = True
    #: the routine must refuse it (duplicates below sphcvt.tol.duplicate, one circle)
    must_fail: bool = False

    def label(self) -> str:
        return f"{self.family}(r={self.radius:g}, {self.layout}, {self.params})"

    def array(self) -> np.ndarray:
        """The points as float64 (n, 3)."""
        return np.asarray(self.points, dtype=float)


def _hull_resolution() -> float:
    from sphcvt.tolerances import tol

    return tol.hull_resolution


def _unit(x):
    x = np.asarray(x, dtype=float)
    return x / np.linalg.norm(x, axis=1)[:, None]


def _rotation(rng):
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def platonic(name: str) -> np.ndarray:
    """The vertices of a Platonic solid on the unit sphere (axis-aligned where possible, so
    vertices sit exactly at the poles)."""
    phi = (1 + 5**0.5) / 2
    if name == "tetrahedron":
        v = [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]
    elif name == "octahedron":
        v = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    elif name == "cube":
        v = [[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]
    elif name == "icosahedron":
        v = []
        for a in (-1, 1):
            for b in (-phi, phi):
                v += [[0, a, b], [a, b, 0], [b, 0, a]]
    elif name == "dodecahedron":
        v = [[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]
        for a in (-1, 1):
            for b in (-1, 1):
                v += [[0, a / phi, b * phi], [a / phi, b * phi, 0], [b * phi, 0, a / phi]]
    else:
        raise ValueError(name)
    return _unit(v)


def lattice_sphere(m: int) -> np.ndarray:
    """Integer points with ``x² + y² + z² = m`` (co-spherical, many co-circular), int64."""
    r = int(math.isqrt(m))
    g = np.arange(-r, r + 1)
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    sel = x * x + y * y + z * z == m
    return np.stack([x[sel], y[sel], z[sel]], axis=1).astype(np.int64)


#: m with at least 6 lattice points not all on one circle (their sqrt is the radius)
LATTICE_M = (1, 2, 3, 5, 6, 9, 11, 14, 25, 27, 50, 81, 98, 125, 289)


def _latlon(rng, nlat, nlon, poles, dateline):
    lats = np.linspace(-90, 90, nlat + 2)[1:-1]
    lons = np.linspace(-180, 180, nlon, endpoint=False)
    if not dateline:
        lons = lons + 180.0 / nlon
    la, lo = np.meshgrid(np.radians(lats), np.radians(lons), indexing="ij")
    la, lo = la.ravel(), lo.ravel()
    pts = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=1)
    if poles:
        pts = np.vstack([pts, [[0, 0, 1.0], [0, 0, -1.0]]])
    return pts


def make_sphere_case(family: str, seed: int, *, radius: float = 1.0, layout: str = "c",
                     size: int = 50, scale: float = 1e-3) -> SphereCase:
    """Rebuild a hostile case exactly from its parameters (what a failure prints).

    ``size`` sets n where the family has a free count; ``scale`` is the family's length
    parameter (cap angle, cluster spacing, relative to the radius).
    """
    rng = np.random.default_rng(seed)
    params = {"seed": seed, "size": size}
    must_succeed, must_fail = True, False
    int_points = None
    if family == "random":
        pts = _unit(rng.standard_normal((max(size, 4), 3)))
    elif family == "size_limit":
        n = SIZE_LIMIT[profile()]
        pts = _unit(rng.standard_normal((n, 3)))
        params["n"] = n
    elif family == "n4":
        # four points, from a regular tetrahedron to nearly one great circle
        lift = 10.0 ** rng.uniform(-6, 0)
        ang = rng.uniform(0, 2 * np.pi, 4)
        sign = np.array([1.0, -1.0, *rng.choice([-1.0, 1.0], 2)])  # not all on one side
        pts = np.stack([np.cos(ang), np.sin(ang), lift * sign], axis=1)
        pts = _unit(pts) @ _rotation(rng) if rng.random() < 0.5 else _unit(pts)
        params["lift"] = lift
        # (two of the four close together make the set flat whatever the lift: see _flat)
        must_succeed = lift > 1e-4
    elif family == "platonic":
        names = ("tetrahedron", "octahedron", "cube", "icosahedron", "dodecahedron")
        name = names[seed % len(names)]
        pts = platonic(name)
        if rng.random() < 0.5:
            pts = pts @ _rotation(rng)
        params["solid"] = name
    elif family == "latlon":
        nlat, nlon = int(rng.integers(1, 12)), int(rng.integers(3, 24))
        poles, dateline = bool(rng.random() < 0.7), bool(rng.random() < 0.5)
        pts = _latlon(rng, nlat, nlon, poles, dateline)
        params.update(nlat=nlat, nlon=nlon, poles=poles, dateline=dateline)
        must_fail = nlat == 1 and not poles  # one ring: the equator, a great circle
        must_succeed = not must_fail
    elif family == "hemisphere":
        n = max(size, 4)
        pts = _unit(rng.standard_normal((n, 3)))
        pts[:, 2] = np.abs(pts[:, 2])
        k = int(rng.integers(0, n // 2 + 1))  # some exactly on the boundary great circle
        ang = rng.uniform(0, 2 * np.pi, k)
        pts[:k] = np.stack([np.cos(ang), np.sin(ang), np.zeros(k)], axis=1)
        params["on_equator"] = k
    elif family == "cap":
        n = max(size, 4)
        theta = scale  # angular radius of the cap
        c = np.arccos(1 - rng.random(n) * (1 - np.cos(theta)))
        a = rng.uniform(0, 2 * np.pi, n)
        pts = np.stack([np.sin(c) * np.cos(a), np.sin(c) * np.sin(a), np.cos(c)], axis=1)
        if rng.random() < 0.5:
            pts = pts @ _rotation(rng)
        params["theta"] = theta
        # the sagitta theta^2/2 must stand above rounding for the hull to see a 2-sphere
        must_succeed = theta >= 1e-3
    elif family in ("cluster", "duplicates"):
        m = max(size // 5, 4)
        base = _unit(rng.standard_normal((m, 3)))
        k = int(rng.integers(1, 5))
        d = scale if family == "cluster" else float(rng.choice([0.0, 1e-13, 1e-12]))
        # the copies sit d from their base point in directions 2 pi j / k apart (so copies
        # are at least d sqrt(2) apart from each other too)
        t1 = rng.standard_normal((m, 3))
        t1 -= np.einsum("ij,ij->i", t1, base)[:, None] * base
        t1 /= np.linalg.norm(t1, axis=1)[:, None]
        t2 = np.cross(base, t1)
        phase = rng.uniform(0, 2 * np.pi)
        offs = []
        for j in range(k):
            a = phase + 2 * np.pi * j / k
            offs.append(_unit(base + d * (np.cos(a) * t1 + np.sin(a) * t2)))
        pts = np.vstack([base, *offs])
        params.update(spacing=d, copies=k)
        # near-duplicates are resolved down to sphcvt.tol.hull_resolution (1e-7) and
        # refused below it: a clear error, never a wrong diagram
        must_succeed = family == "cluster" and d >= 10 * _hull_resolution()
        must_fail = family == "duplicates" or d < _hull_resolution()
    elif family == "antipodal":
        m = max(size // 2, 3)
        half = _unit(rng.standard_normal((m, 3)))
        pts = np.vstack([half, -half])
    elif family == "poles_dateline":
        n = max(size, 4)
        pts = _unit(rng.standard_normal((n, 3)))
        pts[0] = [0, 0, 1.0]
        pts[1] = [0, 0, -1.0]
        k = min(n - 3, int(rng.integers(1, 8)))  # not all on the plane y = 0
        lat = rng.uniform(-np.pi / 2, np.pi / 2, k)
        sign = rng.choice([-0.0, 0.0], k)  # lon = +180 and -180 (y = +0 and -0)
        pts[2:2 + k] = np.stack([-np.cos(lat), sign, np.sin(lat)], axis=1)
    elif family == "integer":
        msq = LATTICE_M[seed % len(LATTICE_M)]
        int_points = lattice_sphere(msq)
        if msq in (1, 2, 3):  # the octahedron, cuboctahedron, cube
            pass
        pts = int_points / np.sqrt(msq)
        radius = float(np.sqrt(msq))
        params["m"] = msq
        layout = "int64" if seed % 2 else "int32"
    elif family == "great_circle":
        n = max(size, 4)
        a = rng.uniform(0, 2 * np.pi, n)
        pts = np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=1) @ _rotation(rng)
        # float32 rounds them off the circle by ~6e-8: a thin band the hull resolves (thicker
        # than sphcvt.sphere.voronoi.THIN_RELATIVE), which may or may not be refused
        must_succeed, must_fail = False, layout != "float32"
    else:
        raise ValueError(f"unknown family {family!r}")
    pts = np.asarray(pts, dtype=float) * radius
    if int_points is not None:
        arr = int_points.astype(np.int32 if layout == "int32" else np.int64)
    else:
        arr = _layout(pts, layout)
    if layout == "float32":
        # float32 rounds to ~6e-8 relative: spacings below 1e-6 merge or blur
        sep = scale if family in ("cluster", "cap") else 1.0
        if sep < 1e-5:
            must_succeed = False
    if must_succeed and _flat(pts / radius):
        # as flat as the library's documented coplanarity tolerance (a few points of a tiny
        # cap, two of them close together): "all on one circle" may be the answer (found by
        # the long profile: 4 points in a 1e-3 cap)
        must_succeed = False
    return SphereCase(family, arr, float(radius), layout, params, must_succeed, must_fail)


def _flat(unit: np.ndarray) -> bool:
    """Whether the cloud is within 100x of the library's flatness (its thickness along the
    smallest principal axis against the radius, sphcvt.tol.coplanar, or against its extent,
    THIN_RELATIVE)."""
    import sphcvt

    from sphcvt.sphere.voronoi import THIN_RELATIVE

    cen = unit - unit.mean(axis=0)
    ev, vec = np.linalg.eigh(cen.T @ cen / len(unit))
    thickness = float(np.abs(cen @ vec[:, 0]).max())
    return bool(thickness <= 100 * sphcvt.tol.coplanar
                or thickness <= 100 * THIN_RELATIVE * np.sqrt(max(ev[2], 0.0)))


def _layout(pts: np.ndarray, layout: str):
    if layout == "c":
        return np.ascontiguousarray(pts)
    if layout == "fortran":
        return np.asfortranarray(pts)
    if layout == "strided":  # every other column of a wider array: non-contiguous rows
        wide = np.empty((len(pts), 6))
        wide[:, ::2] = pts
        wide[:, 1::2] = np.nan
        return wide[:, ::2]
    if layout == "reversed":
        return pts[::-1]
    if layout == "readonly":
        a = pts.copy()
        a.setflags(write=False)
        return a
    if layout == "float32":
        return pts.astype(np.float32)
    if layout == "list":
        return pts.tolist()
    raise ValueError(layout)


if st is not None:
    @st.composite
    def sphere_case(draw, families=FAMILIES, *, max_size: int = 300, radii=RADII,
                    layouts=LAYOUTS) -> SphereCase:
        """A hypothesis strategy of :class:`SphereCase` (see :func:`make_sphere_case`)."""
        family = draw(st.sampled_from(families))
        seed = draw(st.integers(0, 2**32 - 1))
        radius = draw(st.sampled_from(radii) | st.floats(1e-8, 1e12).filter(
            lambda r: r > 0)) if family != "integer" else 1.0
        layout = draw(st.sampled_from(layouts))
        size = draw(st.integers(4, max_size))
        scale = draw(st.sampled_from((1e-9, 1e-8, 3e-8, 1e-7, 2e-7, 5e-7, 1e-6, 3e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.1,
                                      0.5, 1.0)))
        return make_sphere_case(family, seed, radius=radius, layout=layout, size=size,
                                scale=scale)


# ============================================================================ invariants
def _cell_contains(vor, unit_pts_of_cells: np.ndarray, cells: np.ndarray,
                   vertex_err: np.ndarray, tol_: float = 1e-12) -> np.ndarray:
    """Whether each point (unit) lies in the cell given: on the inner side of all its edges,
    to the rounding of the edge's two Voronoi vertices (``vertex_err``, per vertex)."""
    V = vor.unit_vertices
    ok = np.ones(len(cells), dtype=bool)
    ptr = vor.cell_ptr
    for k, (x, c) in enumerate(zip(unit_pts_of_cells, cells)):
        cv = vor.cell_vertices[ptr[c]:ptr[c + 1]]
        nx = np.roll(cv, -1)
        a, b = V[cv], V[nx]
        det = np.einsum("ij,ij->i", np.cross(a, b - a), np.broadcast_to(x, a.shape))
        ok[k] = bool((det >= -(tol_ + vertex_err[cv] + vertex_err[nx])).all())
    return ok


def check_voronoi(vor, *, samples: int = 64, rng=0) -> None:
    """Assert the invariants of a :class:`sphcvt.SphereVoronoi` (all relative to its radius).

    * finite areas >= 0 summing to 4πR² (relative 1e-9);
    * a triangulation of the sphere: 2n - 4 Voronoi vertices, 3n - 6 edges;
    * every Voronoi vertex is equidistant from its three generators and no generator is closer
      (the empty circle: cells hold only points nearest to their generator);
    * every generator lies in its own cell, and random points lie in the cell of their
      nearest generator.

    Tolerances follow the conditioning: a circumcentre of a triangle with sides s is known to
    about eps / s (near-duplicates 1e-9 apart: 1e-7), so the distance tests allow
    ``1e-12 + 16 eps / s_min`` per vertex.
    """
    from scipy.spatial import cKDTree

    R = vor.radius
    n = vor.n_cells
    u = vor.points / R
    assert np.isfinite(vor.points).all() and np.isfinite(vor.vertices).all()
    assert np.isfinite(vor.areas).all(), "NaN or inf cell areas"
    total = 4 * np.pi * R * R
    assert abs(vor.areas.sum() / total - 1) <= 1e-9, (
        f"areas sum to {vor.areas.sum() / total!r} x 4 pi R^2")
    assert (vor.areas >= -1e-12 * total).all(), f"negative area {vor.areas.min()}"
    assert vor.n_vertices == 2 * n - 4 and vor.n_edges == 3 * n - 6, (
        vor.n_vertices, vor.n_edges, n)
    assert (vor.cell_sizes >= 3).all()
    # empty circles
    tri = vor.triangles
    V = vor.unit_vertices
    assert np.allclose(np.linalg.norm(V, axis=1), 1.0, atol=1e-12)
    d3 = np.linalg.norm(V[:, None, :] - u[tri], axis=2)  # chords to the 3 generators
    s = np.linalg.norm(u[tri] - u[np.roll(tri, 1, axis=1)], axis=2).min(axis=1)
    eps = np.finfo(float).eps
    tol_v = 1e-12 + 16 * eps / np.maximum(s, 1e-300)
    assert (d3.max(axis=1) - d3.min(axis=1) <= tol_v).all(), "vertex not equidistant"
    near, _ = cKDTree(u).query(V, k=1)
    gap = d3.min(axis=1) - near
    bad = gap > tol_v
    assert not bad.any(), (f"{int(bad.sum())} Voronoi vertices have a generator closer than "
                           f"their own three (gap {gap.max():.3g})")
    # each generator in its own cell, and random points in the cell of their nearest
    # generator (a vertex is placed to ~16 eps / its triangle's shortest side)
    vertex_err = 16 * eps / np.maximum(s, 1e-300)
    step = max(1, n // 200)
    idx = np.arange(0, n, step)
    ok = _cell_contains(vor, u[idx], idx, vertex_err)
    assert ok.all(), f"generators {idx[~ok][:5].tolist()} outside their own cell"
    g = np.random.default_rng(rng)
    x = g.standard_normal((samples, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    dist, nearest = cKDTree(u).query(x, k=2)
    clear = dist[:, 1] - dist[:, 0] > 1e-9  # not on a bisector
    x, nearest = x[clear], nearest[clear, 0]
    ok = _cell_contains(vor, x, nearest, vertex_err, 1e-9)
    assert ok.all(), f"sample points outside the cell of their nearest generator"


def check_polygon_voronoi(vor, surface, pts) -> None:
    """Invariants of a clipped planar diagram: areas >= 0 summing to the polygon's area,
    every generator in its cell, random points in the cell of their nearest generator."""
    from scipy.spatial import cKDTree

    A = surface.area
    L = surface.length_scale
    assert np.isfinite(vor.areas).all()
    # the bisector of two generators d apart, at distance M from the origin, is placed to
    # ~eps M / d of the polygon's width: the area sum's rounding (found by the long profile:
    # 1.2e-9 for a cluster 1e-9 apart in a 1e-6-wide polygon 1e-3 from the origin)
    if len(pts) > 1:
        dmin = cKDTree(pts).query(pts, k=2)[0][:, 1].min()
        cond = float(np.abs(pts).max()) / max(dmin, 1e-300)
    else:
        cond = 1.0
    area_tol = max(1e-9, 16 * np.finfo(float).eps * cond)
    assert abs(vor.areas.sum() / A - 1) <= area_tol, (vor.areas.sum() / A, area_tol)
    assert (vor.areas >= -1e-12 * A).all()

    def inside(c, x, t):
        v = vor.cell(c)
        if len(v) < 3:
            return False
        w = np.roll(v, -1, axis=0)
        cr = (w[:, 0] - v[:, 0]) * (x[1] - v[:, 1]) - (w[:, 1] - v[:, 1]) * (x[0] - v[:, 0])
        ln = np.linalg.norm(w - v, axis=1)
        # an edge of rounding length (two clipped vertices 1e-17 L apart, found by the long
        # profile in a 1e-6-wide polygon) has no direction to test against
        real = ln > 1e-12 * L
        return bool((cr[real] >= -t * ln[real]).all())

    n = len(pts)
    for i in range(0, n, max(1, n // 100)):
        if vor.areas[i] > 1e-14 * A:
            assert inside(i, pts[i], 1e-9 * L), f"generator {i} outside its cell"
    g = np.random.default_rng(0)
    lo, hi = surface.bounding_box()
    x = lo + (hi - lo) * g.random((400, 2))
    x = x[surface.outside_distance(x) <= 0]
    dist, nearest = cKDTree(pts).query(x, k=min(2, n))
    if n > 1:
        clear = dist[:, 1] - dist[:, 0] > 1e-9 * L
        x, nearest = x[clear], nearest[clear, 0]
    for xi, c in zip(x[:100], np.atleast_1d(nearest)[:100]):
        assert inside(int(c), xi, 1e-9 * L), f"point {xi} outside the cell of generator {c}"


def refused(exc: BaseException) -> str:
    """The outcome label of a clear refusal."""
    return f"refused:{type(exc).__name__}"


def print_case(case) -> str:  # pragma: no cover - diagnostics
    return case.label()


__all__ = [name for name in dir(sys.modules[__name__]) if not name.startswith("_")]
