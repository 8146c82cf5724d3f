"""Cell-width fields, densities, cell-count estimates and achieved-vs-target reports."""

import numpy as np
import pytest
from scipy.integrate import quad

from sphcvt.density import CellWidthDensity
from sphcvt.grids import resolution as res
from sphcvt.sphere.pointsets import fibonacci

from _grids_helpers import small_grid

RKM = res.MPAS_EARTH_RADIUS / 1000.0


@pytest.mark.parametrize("text, km", [("120km", 120.0), ("120 km", 120.0), ("60000m", 60.0),
                                      (" 30km ", 30.0), (240, 240.0), ("1.5e2km", 150.0)])
def test_parse_length(text, km):
    assert res.parse_length_km(text) == pytest.approx(km)


@pytest.mark.parametrize("bad", ["abc", "-5km", "0km", "12 miles", ""])
def test_parse_length_rejects(bad):
    with pytest.raises(ValueError):
        res.parse_length_km(bad)


def test_parse_length_type():
    with pytest.raises(TypeError):
        res.parse_length_km([120])


@pytest.mark.parametrize("km, n_mpas", [(240.0, 10242), (120.0, 40962), (60.0, 163842)])
def test_quasi_uniform_count_matches_mpas_sizes(km, n_mpas):
    # MPAS's quasi-uniform x1 meshes: 240 km ~ 10242, 120 km ~ 40962, 60 km ~ 163842 cells
    n = res.estimate_cell_count(res.quasi_uniform(km))
    assert abs(n / n_mpas - 1) < 0.01


def test_density_is_cell_width_density():
    w = res.refined_circle(20.0, 30.0, 800.0, 30.0, 120.0)
    rho = w.density()
    assert isinstance(rho, CellWidthDensity)
    x = fibonacci(500, radius=res.MPAS_EARTH_RADIUS)
    h = w.at_points(x)
    np.testing.assert_allclose(rho(x), (w.h_min / h) ** 4, rtol=1e-12)
    assert rho(x).max() <= 1.0 + 1e-12


def test_refined_circle_profile():
    w = res.refined_circle(45.0, -100.0, 1000.0, 30.0, 120.0, transition_km=900.0)
    # fine at the centre and within 1.8 % of the jump on the circle, coarse at 900 km beyond
    assert w(np.array([-100.0]), np.array([45.0]))[0] == pytest.approx(30.0, abs=1e-3)
    d = np.linspace(0.0, 5000.0, 400)
    lat = 45.0 - np.degrees(d / RKM)  # walk south along the meridian
    h = w(np.full_like(d, -100.0), lat)
    assert np.all(np.diff(h) >= -1e-12)
    jump = 90.0
    edge = w(np.array([-100.0]), np.array([45.0 - np.degrees(1000.0 / RKM)]))[0]
    assert 30.0 < edge <= 30.0 + 0.018 * jump + 1e-9
    out = w(np.array([-100.0]), np.array([45.0 - np.degrees(1900.0 / RKM)]))[0]
    assert 120.0 - 0.018 * jump - 1e-9 <= out < 120.0
    assert w.h_min == pytest.approx(30.0, abs=1e-3) and w.h_max == pytest.approx(120.0, abs=1e-6)
    assert w.spec["kind"] == "refined-circle"


def test_refined_box_inside_and_far():
    w = res.refined_box(-10.0, 10.0, 170.0, 200.0, 25.0, 100.0, transition_km=600.0)
    # inside the box, across the antimeridian
    inside = w(np.array([179.0, -170.0, 175.0]), np.array([0.0, 5.0, -8.0]))
    assert np.all(inside < 25.0 + 0.02 * 75.0)
    far = w(np.array([0.0, 60.0]), np.array([0.0, 60.0]))
    np.testing.assert_allclose(far, 100.0, atol=0.02 * 75.0)
    # continuous across the box boundary
    lat = np.linspace(9.0, 11.0, 201)
    h = w(np.full_like(lat, 185.0), lat)
    assert np.max(np.abs(np.diff(h))) < 1.0


@pytest.mark.parametrize("kwargs", [dict(fine_km=150.0, coarse_km=120.0),
                                    dict(fine_km=-1.0, coarse_km=120.0),
                                    dict(fine_km=30.0, coarse_km=120.0, transition_km=0.0)])
def test_refined_circle_rejects(kwargs):
    with pytest.raises(ValueError):
        res.refined_circle(0.0, 0.0, 500.0, **kwargs)


def test_refined_circle_rejects_latitude():
    with pytest.raises(ValueError, match="lat"):
        res.refined_circle(95.0, 0.0, 500.0, 30.0, 60.0)


def test_width_function_must_be_positive():
    w = res.CellWidth(lambda lon, lat: 100.0 + lat, name="bad", h_min=1.0, h_max=190.0)
    with pytest.raises(ValueError, match="> 0"):
        w(np.array([0.0]), np.array([-100.0 + -1.0]))


def test_count_for_refined_circle_matches_radial_integral():
    # radially symmetric width: N = ∫_0^π 2π R² sin θ / ((√3/2) h(Rθ)²) dθ
    w = res.refined_circle(0.0, 0.0, 1500.0, 60.0, 240.0)
    fine, coarse, tw = 60.0, 240.0, w.spec["transition_km"]

    def h(theta):
        s = RKM * theta - 1500.0
        return fine + (coarse - fine) * 0.5 * (1 + np.tanh(4 * s / tw - 2))

    exact, _ = quad(lambda t: 2 * np.pi * RKM**2 * np.sin(t) / (np.sqrt(3) / 2 * h(t) ** 2),
                    0.0, np.pi, limit=200, points=[1500.0 / RKM])
    est = res.estimate_cell_count(w)
    assert abs(est / exact - 1) < 2e-3


def test_lonlat_grid_mpas_tools_layout():
    lon = np.linspace(-180.0, 180.0, 37)  # both ends, as MPAS-Tools writes it
    lat = np.linspace(90.0, -90.0, 19)  # decreasing
    w2d = 100.0 + 50.0 * np.cos(np.radians(lat))[:, None] * np.ones(37)[None, :]
    w = res.from_lonlat_grid(lon, lat, w2d)
    assert w.h_min == pytest.approx(100.0) and w.h_max == pytest.approx(150.0)
    q = w(np.array([0.0, 179.9, -179.9, 33.0]), np.array([0.0, 0.0, 0.0, 90.0]))
    np.testing.assert_allclose(q, [150.0, 150.0, 150.0, 100.0], rtol=1e-9)


def test_lonlat_grid_rejects_inconsistent_seam():
    lon = np.linspace(-180.0, 180.0, 5)
    w2d = np.full((3, 5), 100.0)
    w2d[:, -1] = 50.0
    with pytest.raises(ValueError, match="repeats"):
        res.from_lonlat_grid(lon, [-90.0, 0.0, 90.0], w2d)


def test_from_netcdf_roundtrip(tmp_path):
    netCDF4 = pytest.importorskip("netCDF4")
    path = tmp_path / "cw.nc"
    lon = np.linspace(-180.0, 180.0, 73)
    lat = np.linspace(-90.0, 90.0, 37)
    cw = 60.0 + 60.0 * (np.abs(lat)[:, None] / 90.0) * np.ones((1, 73))
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("lat", 37)
        ds.createDimension("lon", 73)
        ds.createVariable("lat", "f8", ("lat",))[:] = lat
        ds.createVariable("lon", "f8", ("lon",))[:] = lon
        v = ds.createVariable("cellWidth", "f8", ("lat", "lon"))
        v[:] = cw
        v.units = "km"
    w = res.from_netcdf(path)
    np.testing.assert_allclose(w(np.array([10.0, -50.0]), np.array([0.0, 45.0])), [60.0, 90.0])
    assert w.h_min == pytest.approx(60.0) and w.h_max == pytest.approx(120.0)
    with pytest.raises(ValueError, match="no variable"):
        res.from_netcdf(path, variable="missing")
    with pytest.raises(FileNotFoundError):
        res.from_netcdf(tmp_path / "nope.nc")


def test_resolution_report_on_quasi_uniform_grid():
    g = small_grid(2)
    rep = res.resolution_report(g.diagram, res.quasi_uniform(2000.0))
    assert rep["n_cells"] == 162
    # the mean centre spacing of the 162-cell SCVT: 4πR² ≈ N (√3/2) h²  ->  h ≈ 1908 km
    h = np.sqrt(4 * np.pi * RKM**2 / 162 / (np.sqrt(3) / 2))
    assert rep["achieved_km"]["mean"] == pytest.approx(h, rel=0.03)
    assert rep["ratio_achieved_to_target"]["mean"] == pytest.approx(h / 2000.0, rel=0.03)


def _write_cell_width(path, data, *, dims=("lat", "lon"), units=None, coord_units=None,
                      masked=None, names=("lon", "lat"), scale=1.0):
    import netCDF4

    lon = np.linspace(-180, 180, 73) * scale
    lat = np.linspace(-90, 90, 37) * scale
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension(names[1], len(lat))
        ds.createDimension(names[0], len(lon))
        if "Time" in dims:
            ds.createDimension("Time", 1)
        a = ds.createVariable(names[0], "f8", (names[0],))
        a[:] = lon
        b = ds.createVariable(names[1], "f8", (names[1],))
        b[:] = lat
        if coord_units:
            a.units = b.units = coord_units
        v = ds.createVariable("cellWidth", "f8",
                              tuple({"lat": names[1], "lon": names[0]}.get(d, d) for d in dims))
        if units:
            v.units = units
        v[:] = data if masked is None else np.ma.masked_array(data, mask=masked)


def test_cell_width_files_as_other_tools_write_them(tmp_path):
    # a size-1 time axis (CDO, xarray), CF coordinate names, radians with their units,
    # UDUNITS spellings of the units: the same width as the plain file
    from sphcvt.grids.resolution import from_netcdf

    lat = np.linspace(-90, 90, 37)
    cw = np.repeat(np.where(np.abs(lat) < 30, 240.0, 480.0)[:, None], 73, axis=1)
    _write_cell_width(tmp_path / "plain.nc", cw)
    ref = from_netcdf(tmp_path / "plain.nc")
    probe = np.array([[1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [0.0, 0.0, 1.0], [0.5, 0.5, 0.7071]])
    want = ref.at_points(probe)
    cases = {"time.nc": dict(data=cw[None], dims=("Time", "lat", "lon")),
             "cf.nc": dict(data=cw, names=("longitude", "latitude")),
             "radians.nc": dict(data=cw, coord_units="radians", scale=np.pi / 180),
             "meter.nc": dict(data=cw * 1000, units="meter"),
             "kilometer.nc": dict(data=cw, units="kilometer")}
    for name, kw in cases.items():
        _write_cell_width(tmp_path / name, **kw)
        np.testing.assert_allclose(from_netcdf(tmp_path / name).at_points(probe), want,
                                   rtol=1e-12, err_msg=name)


def test_cell_width_files_that_would_give_a_wrong_grid_are_refused(tmp_path):
    from sphcvt.errors import InputError
    from sphcvt.grids.resolution import from_netcdf

    lat = np.linspace(-90, 90, 37)
    cw = np.repeat(np.where(np.abs(lat) < 30, 240.0, 480.0)[:, None], 73, axis=1)
    LA = np.repeat(lat[:, None], 73, axis=1)
    _write_cell_width(tmp_path / "masked.nc", cw, masked=LA < -60)   # netCDF's default fill
    with pytest.raises(InputError, match="missing values"):
        from_netcdf(tmp_path / "masked.nc")
    _write_cell_width(tmp_path / "metres.nc", cw * 1000)              # JIGSAW's metres, no units
    with pytest.raises(InputError, match="no units .* metres"):
        from_netcdf(tmp_path / "metres.nc")
    _write_cell_width(tmp_path / "feet.nc", cw, coord_units="feet")
    with pytest.raises(InputError, match="degrees or radians"):
        from_netcdf(tmp_path / "feet.nc")


def test_a_square_cell_width_grid_stored_lon_first_is_read_by_its_dimensions(tmp_path):
    # nlon == nlat, so only the dimensions say the field is (lon, lat); the coordinate
    # variables' dimensions are named apart from them (nx, ny), as some writers do
    import netCDF4

    from sphcvt.grids.resolution import from_lonlat_grid, from_netcdf

    lon = np.linspace(-180.0, 180.0, 19)
    lat = np.linspace(-90.0, 90.0, 19)
    w = 200.0 + 100.0 * np.sin(np.radians(lat))[:, None] + 0.5 * lon[None, :] ** 2 / 180.0
    with netCDF4.Dataset(tmp_path / "sq.nc", "w") as ds:
        ds.createDimension("nx", len(lon))
        ds.createDimension("ny", len(lat))
        ds.createVariable("lon", "f8", ("nx",))[:] = lon
        ds.createVariable("lat", "f8", ("ny",))[:] = lat
        ds.createVariable("cellWidth", "f8", ("nx", "ny"))[:] = w.T
    probe = np.array([[1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [-0.3, -0.4, -0.866], [0.5, 0.5, 0.7071]])
    probe /= np.linalg.norm(probe, axis=1)[:, None]
    np.testing.assert_allclose(from_netcdf(tmp_path / "sq.nc").at_points(probe),
                               from_lonlat_grid(lon, lat, w).at_points(probe), rtol=1e-12)


def test_a_regional_width_grid_or_mask_is_refused_not_stretched(tmp_path):
    # the audit of stop 32: a cell-width grid over lon -10..40, lat 30..70 was interpolated
    # linearly across the 310-degree gap and held to the poles (464 km at 180 E, 80 S), and a
    # regional cull mask was extended by nearest neighbour over the globe
    from sphcvt.errors import InputError
    from sphcvt.grids.resolution import from_lonlat_grid

    lon, lat = np.arange(-10.0, 41.0, 1.0), np.arange(30.0, 71.0, 1.0)
    with pytest.raises(InputError, match="whole sphere"):
        from_lonlat_grid(lon, lat, np.full((len(lat), len(lon)), 100.0))
    glon, glat = np.arange(-180.0, 180.0, 2.0), np.arange(-89.0, 90.0, 2.0)
    w = from_lonlat_grid(glon, glat, np.full((len(glat), len(glon)), 100.0))
    assert w.h_min == 100.0
    # the lat axis must reach within a step of each pole, lon close within two steps
    with pytest.raises(InputError, match="whole sphere"):
        from_lonlat_grid(glon, glat[5:], np.full((len(glat) - 5, len(glon)), 100.0))
    with pytest.raises(InputError, match="whole sphere"):
        from_lonlat_grid(glon[:-5], glat, np.full((len(glat), len(glon) - 5), 100.0))
    import netCDF4

    from sphcvt.grids.cull import lonlat_mask_from_netcdf

    path = tmp_path / "regmask.nc"
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("lon", len(lon))
        ds.createDimension("lat", len(lat))
        ds.createVariable("lon", "f8", ("lon",))[:] = lon
        ds.createVariable("lat", "f8", ("lat",))[:] = lat
        ds.createVariable("mask", "i4", ("lat", "lon"))[:] = 1
    with pytest.raises(InputError, match="whole sphere"):
        lonlat_mask_from_netcdf(str(path), np.array([0.0]), np.array([0.0]))


def test_a_constant_lonlat_grid_is_a_constant_width():
    # a cellWidth file of one value everywhere: the interpolated density came out as
    # 1 - 1e-15 here and there and the grid had 131 pentagons and 119 heptagons for 12 / 0
    from sphcvt.grids.resolution import from_lonlat_grid, quasi_uniform
    from sphcvt.grids.generate import generate_grid
    from sphcvt.optimize import StopRule

    lon, lat = np.linspace(-180, 180, 73), np.linspace(-90, 90, 37)
    w = from_lonlat_grid(lon, lat, np.full((37, 73), 1500.0))
    assert w.constant and w.h_min == w.h_max == 1500.0
    assert w.density().is_constant
    stop = StopRule(tol=1e-4, max_evals=200)
    a = generate_grid(w, stop=stop)
    b = generate_grid(quasi_uniform(1500.0), stop=stop)
    assert len(a.points) == len(b.points)
    np.testing.assert_allclose(a.points, b.points, atol=1e-9 * 6.371e6)
    # a grid that varies is not constant
    v = np.full((37, 73), 1500.0)
    v[0, 0] = 1500.0 * (1 + 1e-9)
    assert not from_lonlat_grid(lon, lat, v).constant
    # a refinement whose fine and coarse widths agree is constant too
    from sphcvt.grids.resolution import refined_circle

    assert refined_circle(40.0, -100.0, 2000.0, 240.0, 240.0).constant
    assert not refined_circle(40.0, -100.0, 2000.0, 240.0, 241.0).constant


def test_a_width_whose_estimate_looks_flat_is_not_made_constant():
    # a 10 km spot between the 0.25-degree estimate's nodes: h_min = h_max = 120 by the
    # estimate, but the width varies, and its density must keep the spot
    from sphcvt.grids.resolution import CellWidth

    def spot(lon, lat):
        d = np.hypot(np.asarray(lon) - 0.125, np.asarray(lat) - 0.125)
        return np.where(d < 0.05, 20.0, 120.0)

    w = CellWidth(spot, name="spot")
    assert w.h_min == w.h_max == 120.0 and not w.constant
