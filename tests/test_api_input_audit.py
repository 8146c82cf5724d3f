"""The input-validation audit of the public API: point-set ranges, flags, lon/lat conversions,
sizes that cannot fit in memory (refused before any allocation or long work), conflicting
arguments and values that were accepted at construction and refused (or not) much later.

Every test names the error type and checks that the message names the argument.  The sizes
asked for are astronomical (a broken guard would meet numpy's own MemoryError at once, never a
real allocation), and :func:`sphcvt._validate.available_memory` is pinned to 2 GiB where the
result would otherwise depend on the machine.
"""

import numbers

import numpy as np
import pytest

import sphcvt
import sphcvt.grids as G
from sphcvt import _threads, _validate
from sphcvt.density import (CellWidthDensity, FunctionDensity, LonLatGridDensity, lonlat_to_xyz,
                            xyz_to_lonlat)
from sphcvt.errors import DensityError, InputError
from sphcvt.optimize import StopRule

HUGE = 10**13           # points: 218 TiB as (n, 3) float64
PINNED = 2 * 2**30      # the memory the size tests pretend to have


@pytest.fixture
def small_memory(monkeypatch):
    """available_memory() -> 2 GiB wherever it is looked up."""
    import sphcvt.optimize.multilevel as ml

    monkeypatch.setattr(_validate, "available_memory", lambda: PINNED)
    monkeypatch.setattr(ml, "available_memory", lambda: PINNED)


def _refused(func, *names, error=InputError, memory=False):
    """``func()`` raises ``error`` whose message names every one of ``names``; returns it."""
    import tracemalloc

    tracemalloc.start()
    try:
        with pytest.raises(error) as info:
            func()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    msg = str(info.value)
    for name in names:
        assert name in msg, (name, msg)
    if memory:
        assert "memory" in msg and "available" in msg, msg
        assert peak < 64 << 20, f"refused only after allocating {peak / 2**20:.0f} MiB"
    return info.value


def _forbidden(*_, **__):
    raise AssertionError("long work began before the argument was checked")


# ------------------------------------------------------------------------ 3: fibonacci
def test_fibonacci_start_stop_must_be_integers_in_range():
    _refused(lambda: sphcvt.fibonacci(10, start=-1), "start")
    _refused(lambda: sphcvt.fibonacci(10, stop=-3), "stop")
    _refused(lambda: sphcvt.fibonacci(10, start=5, stop=2), "start", "stop")
    _refused(lambda: sphcvt.fibonacci(10, stop=11), "stop", "n = 10")
    _refused(lambda: sphcvt.fibonacci(10, start=1.7), "start", error=TypeError)
    _refused(lambda: sphcvt.fibonacci(10, stop=2.0), "stop", error=TypeError)
    _refused(lambda: sphcvt.fibonacci(10.0), "n", error=TypeError)
    _refused(lambda: sphcvt.fibonacci(0), "n")


def test_fibonacci_pieces_are_rows_of_the_whole_spiral():
    whole = sphcvt.fibonacci(10, radius=2.0)
    assert whole.shape == (10, 3)
    np.testing.assert_allclose(np.linalg.norm(whole, axis=1), 2.0, rtol=1e-15)
    pieces = [sphcvt.fibonacci(10, radius=2.0, start=a, stop=b)
              for a, b in ((0, 3), (3, 3), (3, 7), (7, 10))]
    assert pieces[1].shape == (0, 3)
    assert np.array_equal(np.concatenate(pieces), whole)
    assert np.array_equal(sphcvt.fibonacci(10, start=np.int64(4)), whole[4:] / 2.0)


def test_fibonacci_refuses_counts_beyond_memory():
    _refused(lambda: sphcvt.fibonacci(HUGE), "n", memory=True)
    err = _refused(lambda: sphcvt.fibonacci(2**63), "n", memory=True)
    assert "9,223,372,036,854,775,808" in str(err)        # was an empty (0, 3) array
    _refused(lambda: sphcvt.fibonacci(HUGE, start=1), "start and stop", memory=True)


# ------------------------------------------------------------------------ 4: flags
@pytest.mark.parametrize("flag", ["periodic_x", "periodic_y"])
def test_planar_hex_mesh_flags_are_bools(flag):
    _refused(lambda: G.planar_hex_mesh(4, 4, 1.0, **{flag: "no"}), flag)
    _refused(lambda: G.planar_hex_mesh(4, 4, 1.0, **{flag: 1}), flag)
    m = G.planar_hex_mesh(4, 4, 1.0, **{flag: np.False_})   # numpy bools are bools
    assert m.attrs["x_period" if flag == "periodic_x" else "y_period"] == 0.0


def test_grid_generation_flags_are_bools(monkeypatch):
    w = G.quasi_uniform(2000)
    _refused(lambda: G.starting_points(w, 100, exact="no"), "exact")
    assert len(G.starting_points(w, 100, exact=True)[0]) == 100
    import sphcvt.grids.generate as gen

    monkeypatch.setattr(gen, "estimate_cell_count", _forbidden)
    for flag in ("relax", "settle", "resume"):
        _refused(lambda: G.generate_grid(w, **{flag: "no"}), flag)


def test_mesh_norm_return_point_is_a_bool():
    from sphcvt.meshnorm import mesh_norm, mesh_norm_sampled

    p = sphcvt.fibonacci(16)
    _refused(lambda: mesh_norm(p, return_point="no"), "return_point")
    _refused(lambda: mesh_norm_sampled(p, samples=100, return_point="x"), "return_point")
    assert isinstance(mesh_norm(p, return_point=False), float)
    h, x = mesh_norm(p, return_point=np.True_)
    assert x.shape == (3,) and h == mesh_norm(p)


# ------------------------------------------------------------------------ 6: lon/lat
def test_lonlat_to_xyz_checks_radius_values_and_shapes():
    _refused(lambda: lonlat_to_xyz([0], [0], radius=-1), "radius")
    _refused(lambda: lonlat_to_xyz([0], [0], radius=np.nan), "radius")
    _refused(lambda: lonlat_to_xyz([0], [0], radius="2"), "radius", error=TypeError)
    _refused(lambda: lonlat_to_xyz([0], [100]), "lat", "[-90, 90]")
    _refused(lambda: lonlat_to_xyz([0], [-90.01]), "lat")
    _refused(lambda: lonlat_to_xyz([np.nan], [0]), "lon", "NaN")
    _refused(lambda: lonlat_to_xyz([0, 1], [0, np.inf]), "lat", "NaN or inf")
    _refused(lambda: lonlat_to_xyz([0, 1, 2], [0, 1]), "lon and lat", "(3,)", "(2,)")
    _refused(lambda: lonlat_to_xyz([0j], [0]), "lon", error=TypeError)
    _refused(lambda: lonlat_to_xyz(["a"], [0]), "lon", error=TypeError)


def test_lonlat_to_xyz_results_and_broadcasting():
    lon = np.array([0.0, 90.0, -45.0, 180.0])
    lat = np.array([0.0, 45.0, -90.0, 90.0])
    lo, la = np.radians(lon), np.radians(lat)
    want = 3.0 * np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], -1)
    assert np.array_equal(lonlat_to_xyz(lon, lat, radius=3.0), want)
    # one latitude for many longitudes, a grid by broadcasting
    assert np.array_equal(lonlat_to_xyz(lon, 45.0), lonlat_to_xyz(lon, np.full(4, 45.0)))
    assert lonlat_to_xyz(lon[None, :], lat[:, None]).shape == (4, 4, 3)
    assert lonlat_to_xyz(10.0, 20.0).shape == (3,)
    # a float32 pi/2 in degrees (90.0000025) is a pole, not an error
    assert abs(lonlat_to_xyz([0.0], [np.degrees(np.float32(np.pi / 2))])[0, 2] - 1) < 1e-12


def test_xyz_to_lonlat_needs_finite_rows_of_three():
    _refused(lambda: xyz_to_lonlat(np.ones((2, 4))), "x", "(n, 3)", "(2, 4)")
    _refused(lambda: xyz_to_lonlat(np.array([1.0, 0, 0])), "x", "(n, 3)")
    _refused(lambda: xyz_to_lonlat([[1.0, np.nan, 0.0]]), "x", "NaN")
    _refused(lambda: xyz_to_lonlat([[1j, 0, 0]]), "x", error=TypeError)
    lon, lat = xyz_to_lonlat(np.zeros((0, 3)))
    assert lon.shape == lat.shape == (0,)
    lon, lat = xyz_to_lonlat([[0.0, 2.0, 0.0], [0.0, 0.0, -5.0]])
    np.testing.assert_allclose(lon[:1], [90.0])
    np.testing.assert_allclose(lat, [0.0, -90.0])


def test_lonlat_densities_refuse_planar_points():
    d = LonLatGridDensity([0, 180], [-90, 90], np.ones((2, 2)))
    _refused(lambda: d(np.zeros((3, 2))), "lonlat-grid", "(m, 3)", "(3, 2)")
    c = CellWidthDensity(100.0)
    _refused(lambda: c(np.zeros((3, 2))), "cell-width", "(m, 3)")
    np.testing.assert_allclose(d(sphcvt.fibonacci(5)), 1.0)


# ------------------------------------------------------------------------ 7: sizes
def test_check_memory_message_and_memory_sources(monkeypatch):
    _validate.check_memory(10 * 2**20, name="n", what="small")           # never read
    err = _refused(lambda: _validate.check_memory(24 * HUGE, name="n", what="HUGE points"),
                   "n: HUGE points", "240 TB", memory=True)
    assert isinstance(err, ValueError)
    assert isinstance(_validate.available_memory(), int) and _validate.available_memory() > 0
    # no /proc/meminfo: the sysconf pages; none either: the fallback; limits cap it
    monkeypatch.setattr(_validate, "_meminfo_available", lambda: None)
    monkeypatch.setattr(_validate, "_cgroup_headroom", lambda: None)
    monkeypatch.setattr(_validate, "_address_space_headroom", lambda: None)
    assert _validate.available_memory() > 0

    def no_sysconf(name):
        raise ValueError(name)

    monkeypatch.setattr(_validate.os, "sysconf", no_sysconf)
    assert _validate.available_memory() == _validate.FALLBACK_MEMORY
    monkeypatch.setattr(_validate, "_address_space_headroom", lambda: 3 * 10**9)
    assert _validate.available_memory() == 3 * 10**9
    assert _validate.memory_limit() == (3e9, "left under the address-space limit")
    _refused(lambda: _validate.check_memory(4 * 10**9, name="q", what="it"), "q", "3 GB",
             memory=True)
    monkeypatch.setenv("SPHCVT_MEMORY_LIMIT", "2G")   # the command line's override, one probe
    assert _validate.memory_limit() == (2.0 * 2**30, "SPHCVT_MEMORY_LIMIT")
    from sphcvt.cli import _budget

    assert _budget.available_memory is _validate.memory_limit
    assert _validate.format_bytes(4**40 * 72).endswith("EB")
    assert _validate.format_bytes(10**400).startswith("more than 10^400")


@pytest.mark.usefixtures("small_memory")
def test_point_sets_refuse_sizes_beyond_memory():
    _refused(lambda: sphcvt.uniform_random(HUGE, 0), "n", memory=True)
    _refused(lambda: sphcvt.icosahedral(30), "level", memory=True)
    _refused(lambda: G.polar_icosahedral(40), "level", memory=True)
    from sphcvt.sphere.pointsets import geodesic_icosahedral, icosphere

    _refused(lambda: icosphere(25), "level", memory=True)
    _refused(lambda: geodesic_icosahedral(10**7), "frequency", memory=True)
    assert len(sphcvt.icosahedral(2)) == 162


@pytest.mark.usefixtures("small_memory")
def test_sampling_refuses_sizes_beyond_memory():
    _refused(lambda: sphcvt.sample(HUGE, "exp6z2", 0), "n", memory=True)
    _refused(lambda: sphcvt.monte_carlo_points(HUGE, None, 0), "n", memory=True)
    _refused(lambda: sphcvt.DensitySampler("exp6z2", probe=HUGE), "probe", memory=True)
    assert sphcvt.sample(5, "exp6z2", 0).shape == (5, 3)


@pytest.mark.usefixtures("small_memory")
def test_optimizers_refuse_generator_counts_beyond_memory(monkeypatch):
    import sphcvt.optimize._run as run

    monkeypatch.setattr(run.Sphere, "sample", _forbidden, raising=False)
    for method in ("lloyd", "plbfgs", "macqueen"):
        _refused(lambda: sphcvt.optimize.get_method(method)(10**9), "points",
                 "1,000,000,000 generators", memory=True)
    _refused(lambda: sphcvt.lloyd(HUGE), "points", memory=True)
    _refused(lambda: sphcvt.probabilistic_lloyd(10**9), "points", memory=True)
    _refused(lambda: sphcvt.multilevel(10**10, stop=StopRule(max_evals=10)), "points",
             memory=True)


@pytest.mark.usefixtures("small_memory")
def test_sampled_optimizers_refuse_batches_before_running(monkeypatch):
    import sphcvt.optimize.macqueen as mq
    import sphcvt.optimize.plloyd as pl

    monkeypatch.setattr(mq, "Run", _forbidden)
    monkeypatch.setattr(pl, "Run", _forbidden)
    p = sphcvt.fibonacci(30)
    _refused(lambda: sphcvt.macqueen(p, samples_per_iteration=HUGE), "samples_per_iteration",
             memory=True)
    _refused(lambda: sphcvt.probabilistic_lloyd(p, q=HUGE), "q", memory=True)
    # the default q = 100 n of a large set given as points
    big = np.zeros((10**6, 3))   # 24 MB; its default q is 10^8 samples, 3.2 GB
    _refused(lambda: sphcvt.probabilistic_lloyd(big), "points", "default q", memory=True)


@pytest.mark.usefixtures("small_memory")
def test_multilevel_depth_is_checked_for_counts_and_points():
    p = sphcvt.fibonacci(30)
    stop = StopRule(max_evals=10)
    for levels in (12, 10**6):   # the deep cascade was counted out (or run) before
        err = _refused(lambda: sphcvt.multilevel(p, levels=levels, stop=stop),
                       f"levels={levels}", "too deep", "30 points", "use levels <=")
        assert "memory" in str(err)
    _refused(lambda: sphcvt.multilevel(p, levels=10**6, n=1000, stop=stop), "n=1000",
             "cannot come from")
    _refused(lambda: sphcvt.multilevel(p, levels=12, n=10**9, stop=stop), "n", memory=True)
    _refused(lambda: sphcvt.multilevel(1000, levels=5000, stop=stop), "levels=5000",
             "too deep", "use levels <= 4")
    _refused(lambda: sphcvt.multilevel(p, levels=1, n=1000, stop=stop), "n=1000",
             "(30, 228]")


@pytest.mark.usefixtures("small_memory")
def test_interpolation_and_mesh_norm_refuse_sizes_beyond_memory(monkeypatch):
    import sphcvt.interp.lebesgue as leb
    from sphcvt.interp import gram_matrix, kernel_matrix, lebesgue_constant
    from sphcvt.meshnorm import mesh_norm_sampled

    p = sphcvt.fibonacci(16)
    monkeypatch.setattr(leb, "Interpolator", _forbidden)   # refused before the factorisation
    _refused(lambda: lebesgue_constant(p, 3, samples=HUGE), "samples", memory=True)
    _refused(lambda: mesh_norm_sampled(p, samples=HUGE), "samples", memory=True)
    big = sphcvt.fibonacci(200_000)   # its Gram matrix: 298 GiB a copy
    _refused(lambda: gram_matrix(big, 3), "points", "(200,000, 200,000)", memory=True)
    _refused(lambda: kernel_matrix(big, big, 3), "nodes and targets", memory=True)
    assert gram_matrix(p, 3).shape == (16, 16)


@pytest.mark.usefixtures("small_memory")
def test_surfaces_refuse_sizes_before_allocating():
    _refused(lambda: sphcvt.DevelopableSurface(resolution=1e-7), "resolution", memory=True)
    from sphcvt.surfaces.polygon import MAX_VERTICES

    _refused(lambda: sphcvt.Polygon.regular(10**15), "10,000 allowed")
    _refused(lambda: sphcvt.Polygon.regular(MAX_VERTICES + 1), f"{MAX_VERTICES:,}")
    assert len(sphcvt.Polygon.regular(MAX_VERTICES).vertices) == MAX_VERTICES
    d = sphcvt.DevelopableSurface(resolution=0.2)
    V, T = d.mesh_arrays()
    assert len(V) == (d._grid_size()[0] + 1) * (d._grid_size()[1] + 1)


@pytest.mark.usefixtures("small_memory")
def test_grids_refuse_sizes_beyond_memory(monkeypatch):
    import sphcvt.grids.generate as gen

    w = G.quasi_uniform(2000)
    _refused(lambda: G.generate_grid(G.quasi_uniform(0.01)), "width", "QU0.01km", "n_cells",
             memory=True)
    _refused(lambda: G.generate_grid(w, n_cells=10**12), "n_cells", memory=True)
    _refused(lambda: G.starting_points(w, 10**12), "n", memory=True)
    _refused(lambda: G.planar_hex_mesh(10**6, 10**6, 1.0), "nx and ny", memory=True)
    _refused(lambda: G.planar_scvt(10**12, 1, 1), "n", memory=True)
    _refused(lambda: G.estimate_cell_count(G.refined_circle(40, -100, 2000, 240, 480),
                                           samples=HUGE), "samples", memory=True)
    monkeypatch.setattr(gen, "starting_points", _forbidden)
    _refused(lambda: G.generate_grid(w, n_cells=10**9), "n_cells", memory=True)


def test_density_adapted_start_in_pieces_is_unchanged():
    # its last piece asks for rows up to m exactly (a stop past m is refused now)
    w = G.refined_circle(40, -100, 2000, 240, 480)
    pts, kind = G.starting_points(w, 300, rng=1)
    assert kind == "density" and pts.shape == (300, 3)
    again, _ = G.starting_points(w, 300, rng=1)
    assert np.array_equal(pts, again)


# ------------------------------------------------------------------------ 9: conflicts
def test_multilevel_method_and_optimizer_together_are_refused():
    stop = StopRule(tol=1e-3, max_evals=20)
    _refused(lambda: sphcvt.multilevel(200, method="lloyd", optimizer="lbfgs", stop=stop),
             "method='lloyd'", "optimizer='lbfgs'")
    _refused(lambda: sphcvt.multilevel(200, method="lloyd", optimizer="lloyd", stop=stop),
             "method", "optimizer")
    res = sphcvt.multilevel(162, stop=stop, levels=1, optimizer="lloyd")
    assert res.info["fine_method"] == "lloyd"
    assert sphcvt.multilevel(42, stop=stop, levels=1).info["fine_method"] == "plbfgs"


# ------------------------------------------------------------------------ 11 and 5: deferred
def test_function_density_maximum_is_checked_at_construction():
    f = lambda x: np.ones(len(x))  # noqa: E731
    for bad in (-1.0, 0.0, np.nan, np.inf):
        _refused(lambda: FunctionDensity(f, maximum=bad), "maximum")
    _refused(lambda: FunctionDensity(f, maximum="1"), "maximum", error=TypeError)
    assert FunctionDensity(f, maximum=2).maximum == 2.0
    assert isinstance(FunctionDensity(f, maximum=np.float32(2)).maximum, float)
    assert FunctionDensity(f).maximum is None


def test_cell_width_h_min_above_the_smallest_width_is_refused():
    width = lambda lo, la: np.where(np.asarray(la) > 0, 150.0, 100.0)  # noqa: E731
    _refused(lambda: CellWidthDensity(width, h_min=200.0), "h_min", "200", "100")
    _refused(lambda: CellWidthDensity(width, h_min="100"), "h_min", error=TypeError)
    _refused(lambda: CellWidthDensity(100.0, h_min=120.0), "h_min")
    d = CellWidthDensity(width, h_min=100.0)
    rho = d(sphcvt.fibonacci(500))
    assert rho.max() <= d.maximum == 1.0
    assert CellWidthDensity(width, h_min=50.0).h_min == 50.0          # below: a loose bound
    sphcvt.sample(20, d, 0)   # the declared maximum holds
    # the grid builders' own h_min pass (exact minima, or the 0.25-degree estimate)
    for cw in (G.refined_circle(40, -100, 2000, 240, 480),
               G.refined_box(10, 30, 0, 40, 60, 240), G.quasi_uniform(120)):
        assert cw.density().h_min == cw.h_min


def test_lonlat_grids_must_cover_the_sphere():
    lon, lat = np.linspace(0, 10, 5), np.linspace(0, 10, 5)
    _refused(lambda: LonLatGridDensity(lon, lat, np.ones((5, 5))), "lon/lat density grid",
             "whole sphere")
    rl = np.linspace(-np.pi, np.pi, 20, endpoint=False)
    rb = np.linspace(-np.pi / 2, np.pi / 2, 10)
    _refused(lambda: LonLatGridDensity(rl, rb, np.ones((10, 20))), "radians", "whole sphere")
    _refused(lambda: CellWidthDensity.from_grid(lon, lat, np.full((5, 5), 50.0)),
             "cell-width grid", "whole sphere")
    # the same check as grids.from_lonlat_grid's
    _refused(lambda: G.from_lonlat_grid(lon, lat, np.full((5, 5), 50.0)), "cell-width grid",
             "whole sphere")
    glon, glat = np.arange(-180.0, 180.0, 30.0), np.arange(-90.0, 91.0, 30.0)
    d = LonLatGridDensity(glon, glat, np.ones((len(glat), len(glon))))
    np.testing.assert_allclose(d(sphcvt.fibonacci(7)), 1.0)


def test_set_num_threads_refuses_strings():
    before = _threads._setting
    for bad in ("2", " 3 ", "two"):
        _refused(lambda: sphcvt.set_num_threads(bad), "n", repr(bad))
        assert _threads._setting == before
    with pytest.raises(InputError, match="string"):
        with _threads.num_threads("2"):
            pass
    assert sphcvt.set_num_threads(2) == before
    assert sphcvt.set_num_threads(before) == 2


def test_threads_environment_variable_is_still_text(monkeypatch):
    monkeypatch.setattr(_threads, "_setting", None)
    monkeypatch.setenv(_threads.ENV, " 2 ")
    assert sphcvt.get_num_threads() == 2


def test_cell_width_function_values_and_errors():
    _refused(lambda: CellWidthDensity(lambda lo, la: np.full(np.shape(lo), 100 + 1j)),
             "width function", "real", error=TypeError)
    _refused(lambda: CellWidthDensity(lambda lo, la: np.full(np.shape(lo), "x")),
             "width function", error=TypeError)

    def broken(lon, lat):
        raise ZeroDivisionError("no width here")

    err = _refused(lambda: CellWidthDensity(broken), "'broken'", "ZeroDivisionError",
                   "no width here", error=DensityError)
    assert isinstance(err.__cause__, ZeroDivisionError)
    calls = []

    def later(lon, lat):
        calls.append(1)
        if len(calls) > 1:
            raise KeyError("later")
        return np.full(np.shape(lon), 50.0)

    d = CellWidthDensity(later, h_min=50.0, name="w")
    _refused(lambda: d(sphcvt.fibonacci(4)), "'later'", "'w'", error=DensityError)
    # a grids.CellWidth's values: complex refused too
    cw = G.CellWidth(lambda lo, la: np.full(np.shape(lo), 50.0), name="c", h_min=50.0,
                     h_max=50.0)
    cw.func = lambda lo, la: np.full(np.shape(lo), 50 + 0j)
    _refused(lambda: cw(np.zeros(2), np.zeros(2)), "width function 'c'", error=TypeError)


def test_flags_and_counts_stay_numbers_friendly():
    # numpy integers are counts, numpy bools are flags
    assert sphcvt.fibonacci(np.int32(5), stop=np.int64(3)).shape == (3, 3)
    assert isinstance(np.int64(3), numbers.Integral)
    assert len(G.starting_points(G.quasi_uniform(2000), np.int64(100), exact=np.True_)[0]) == 100
