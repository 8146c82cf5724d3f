"""Density objects: built-ins, callables, lon/lat grids, cell widths, validation."""

import numpy as np
import pytest

from sphcvt import (CellWidthDensity, ConstantDensity, LonLatGridDensity, as_density,
                    lonlat_to_xyz, xyz_to_lonlat)
from sphcvt.errors import DensityError

from conftest import random_sphere


def test_builtins_values():
    x = random_sphere(100, seed=1)
    np.testing.assert_allclose(as_density("exp6z2")(x), np.exp(-6 * x[:, 2] ** 2))
    np.testing.assert_allclose(as_density("exp3pole")(x), np.exp(-3 * (1 - x[:, 2]) ** 2))
    assert as_density("const").is_constant
    assert as_density(None).is_constant
    # built-ins mean the same on every radius
    np.testing.assert_allclose(as_density("exp6z2")(7 * x), as_density("exp6z2")(x))


def test_coercion_errors():
    with pytest.raises(ValueError, match="unknown density 'foo'"):
        as_density("foo")
    with pytest.raises(TypeError, match="density must be None, a number"):
        as_density([1, 2])
    with pytest.raises(DensityError, match="constant density must be finite and > 0"):
        ConstantDensity(0.0)
    with pytest.raises(DensityError, match="constant density must be finite and > 0"):
        as_density(-1)


def test_callable_validation():
    d = as_density(lambda x: -np.ones(len(x)))
    with pytest.raises(DensityError, match="negative"):
        d(random_sphere(5))
    d = as_density(lambda x: np.ones(3))
    with pytest.raises(DensityError, match=r"shape \(5,\)"):
        d(random_sphere(5))
    d = as_density(lambda x: 2.0)  # a scalar is broadcast
    assert np.array_equal(d(random_sphere(4)), np.full(4, 2.0))


def test_lonlat_roundtrip():
    x = random_sphere(50, seed=2) * 3
    lon, lat = xyz_to_lonlat(x)
    np.testing.assert_allclose(lonlat_to_xyz(lon, lat, radius=3), x, atol=1e-12)


def test_lonlat_grid_density_interpolates_linear_functions_exactly():
    lon = np.arange(-180, 180, 10.0)
    lat = np.arange(-90, 90.1, 10.0)
    vals = 2.0 + np.outer(lat / 90.0, np.ones_like(lon))  # linear in latitude
    d = LonLatGridDensity(lon, lat, vals)
    x = random_sphere(200, seed=3)
    _, la = xyz_to_lonlat(x)
    np.testing.assert_allclose(d(x), 2.0 + la / 90.0, rtol=1e-12)
    # periodic in longitude: values across the seam interpolate between the last and first column
    vals2 = np.tile(np.where(lon == 170, 1.0, 3.0), (len(lat), 1))
    d2 = LonLatGridDensity(lon, lat, vals2)
    np.testing.assert_allclose(d2(lonlat_to_xyz([175.0], [0.0])), [2.0])


def test_lonlat_grid_errors():
    lon = np.arange(0, 360, 30.0)
    lat = np.arange(-90, 91, 30.0)
    with pytest.raises(ValueError, match=r"values must have shape \(nlat, nlon\)"):
        LonLatGridDensity(lon, lat, np.ones((len(lon), len(lat))))
    with pytest.raises(DensityError, match="must be >= 0"):
        LonLatGridDensity(lon, lat, -np.ones((len(lat), len(lon))))
    with pytest.raises(DensityError, match="all zero"):
        LonLatGridDensity(lon, lat, np.zeros((len(lat), len(lon))))
    with pytest.raises(ValueError, match="lon must be a strictly increasing"):
        LonLatGridDensity(lon[::-1], lat, np.ones((len(lat), len(lon))))
    with pytest.raises(ValueError, match="lat must lie within"):
        LonLatGridDensity(lon, lat * 2, np.ones((len(lat), len(lon))))


def test_cell_width_density():
    # 30 km within 20 degrees of (0, 0), 120 km elsewhere -> density 1 inside, (1/4)^4 outside
    def width(lon, lat):
        return np.where(np.hypot(lon, lat) < 20, 30.0, 120.0)

    d = CellWidthDensity(width)
    assert d.h_min == 30.0
    x = lonlat_to_xyz([0.0, 90.0], [0.0, 0.0])
    np.testing.assert_allclose(d(x), [1.0, 0.25**4])
    g = CellWidthDensity.from_grid(np.arange(-180, 180, 5.0), np.arange(-90, 90.1, 5.0),
                                   np.full((37, 72), 60.0))
    np.testing.assert_allclose(g(random_sphere(10)), 1.0)
    with pytest.raises(ValueError, match="width function must return finite widths > 0"):
        CellWidthDensity(lambda lon, lat: np.zeros_like(lon))
    with pytest.raises(ValueError, match="width must be > 0 km"):
        CellWidthDensity(-5.0)
    with pytest.raises(TypeError, match="width must be a callable or a number"):
        CellWidthDensity("30km")


def test_sphere_densities_are_finite_at_the_origin():
    # Found by the long property profile (issue 17): the developable patch z = -x^2 contains
    # the origin, where z / |x| was 0 / 0 and `exp6z2` NaN (a DensityError on a valid input).
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2.0]])
    for name in ("exp6z2", "exp3pole"):
        v = as_density(name)(x)
        assert np.isfinite(v).all(), name
    np.testing.assert_allclose(as_density("exp6z2")(x), [1.0, np.exp(-6.0)])


def test_a_ctrl_c_inside_a_density_is_not_a_density_error():
    """numba reports a SIGINT during argument conversion as a SystemError chained to the
    KeyboardInterrupt: that stays an interruption (exit 130), not 'density raised ...'."""
    from sphcvt.density import FunctionDensity
    from sphcvt.errors import DensityError

    def interrupted(x):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("returned a result with an exception set") from exc

    with pytest.raises(SystemError):
        FunctionDensity(interrupted).evaluate(np.zeros((2, 3)))

    def broken(x):
        raise ZeroDivisionError("1/0")

    with pytest.raises(DensityError, match="ZeroDivisionError"):
        FunctionDensity(broken).evaluate(np.zeros((2, 3)))
