"""`sphcvt grid` options that other tools' users combine (helper-61's audit): --ellipsoid with
--target atmosphere refused (the unit-sphere rescale had dropped the ellipsoid fields in
silence), errors naming the width flag, a cell-width function's grid named, .nc4 written as
NetCDF-4, a radians hint for a lon/lat width grid without units."""

from __future__ import annotations

import subprocess
import sys

import netCDF4
import numpy as np
import pytest

from sphcvt.errors import InputError


def _grid(*args, cwd):
    return subprocess.run([sys.executable, "-m", "sphcvt", "grid", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_ellipsoid_with_the_atmosphere_target_is_refused(tmp_path):
    r = _grid("--resolution", "480km", "--ellipsoid", "--target", "atmosphere", "--out",
              "e.nc", cwd=tmp_path)
    assert r.returncode == 2 and "--ellipsoid with --target atmosphere" in r.stderr
    assert not (tmp_path / "e.nc").exists()


@pytest.mark.parametrize("flag", [["--resolution", "30000km"], ["--preset", "QU30000"]])
def test_too_coarse_a_width_names_its_flag(tmp_path, flag):
    r = _grid(*flag, "--out", "r.nc", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.split("error: ")[1].startswith(flag[0]), r.stderr


def test_nc4_output_is_netcdf4(tmp_path):
    r = _grid("--resolution", "960km", "--out", "q.nc4", "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    with netCDF4.Dataset(tmp_path / "q.nc4") as d:
        assert d.data_model == "NETCDF4"
    r = _grid("--resolution", "960km", "--out", "c.nc4", "--netcdf-format", "cdf2", "--quiet",
              cwd=tmp_path)
    with netCDF4.Dataset(tmp_path / "c.nc4") as d:   # an explicit format wins
        assert d.data_model == "NETCDF3_64BIT_OFFSET"


def test_a_cell_width_function_grid_error_names_the_flag(tmp_path, monkeypatch):
    mod = tmp_path / "badwidth.py"
    mod.write_text("import numpy as np\n"
                   "def cellWidthVsLatLon():\n"
                   "    lat = np.linspace(-90, 90, 19); lon = np.linspace(-180, 180, 37)\n"
                   "    return np.full((37, 19), 240.0), lon, lat\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    from sphcvt.grids.presets import from_function

    with pytest.raises(InputError, match=r"--cell-width 'badwidth:cellWidthVsLatLon'.*shape"):
        from_function("badwidth:cellWidthVsLatLon")


def test_a_lonlat_width_grid_in_radians_gets_a_hint():
    from sphcvt.density import require_whole_sphere

    lon = np.linspace(-np.pi, np.pi, 37)
    lat = np.linspace(-np.pi / 2, np.pi / 2, 19)
    with pytest.raises(InputError, match="look like radians"):
        require_whole_sphere(lon, lat, what="cell-width file 'w.nc'")
    require_whole_sphere(np.degrees(lon), np.degrees(lat), what="w")   # degrees: whole sphere


def test_cell_width_grid_messages_give_the_file_as_it_is():
    from sphcvt.grids.resolution import from_lonlat_grid

    lon = np.linspace(-180, 180, 37)          # the MPAS-Tools layout, periodic column kept
    with pytest.raises(InputError, match=r"covers longitudes -180\.\.180 and latitudes -40"):
        from_lonlat_grid(lon, np.linspace(-40, 40, 9), np.full((9, 37), 100.0))
    with pytest.raises(InputError, match="lat must be strictly monotonic"):
        from_lonlat_grid(lon, np.array([0, 10, 5, 20.0]), np.full((4, 37), 100.0))
    # descending latitudes are accepted, as before
    cw = from_lonlat_grid(lon, np.linspace(90, -90, 19), np.full((19, 37), 100.0))
    assert cw.h_min == pytest.approx(100.0)
