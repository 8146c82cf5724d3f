"""Named resolution presets (QU, EC, RRS) against MPAS-Tools' published formulas, coastal
refinement, region widths, module:function widths, and the achieved widths of SCVTs built
for the presets."""

import numpy as np
import pytest

from sphcvt.errors import InputError
from sphcvt.grids import generate_grid
from sphcvt.grids.land import distance_to_coast_km
from sphcvt.grids.presets import (coast_refined, ec_width_km, from_function, preset,
                                  region_width, rrs_width_km, width_from_spec)
from sphcvt.grids.regions import SphericalPolygon
from sphcvt.grids.resolution import achieved_width_km, quasi_uniform
from sphcvt.density import xyz_to_lonlat
from sphcvt.optimize import StopRule


def test_ec60to30_formula_values():
    # E3SM's EC60to30 (mesh_definition_tools.EC_CellWidthVsLat defaults): 30 km at the
    # equator, 60 km at mid-latitudes, 35 km at the poles
    h = ec_width_km(np.array([0.0, 35.0, 90.0, -90.0]))
    np.testing.assert_allclose(h, [30.0, 60.0, 35.0, 35.0], rtol=0.01)
    w = preset("EC60to30")
    assert w.h_min == 30.0 and 59.0 < w.h_max <= 60.0
    np.testing.assert_allclose(w(np.array([10.0, 10.0]), np.array([0.0, 90.0])), [30.0, 35.0],
                               rtol=0.01)
    w2 = preset("EC120to60")
    np.testing.assert_allclose(w2(np.zeros(2), np.array([0.0, 90.0])), [60.0, 70.0], rtol=0.01)


def test_rrs_formula_values():
    # RRS18to6: 18 km at the equator, 6 km at the poles, h ~ 1/sin|lat| in between
    h = rrs_width_km(np.array([0.0, 90.0, 30.0]), eq=18.0, pole=6.0)
    np.testing.assert_allclose(h[:2], [18.0, 6.0])
    gamma = (6.0 / 18.0) ** 4
    assert h[2] == pytest.approx(6.0 / ((1 - gamma) * 0.5**4 + gamma) ** 0.25)
    w = preset("RRS18to6")
    assert (w.h_min, w.h_max) == (6.0, 18.0)
    np.testing.assert_allclose(w(np.zeros(1), np.array([45.0])),
                               rrs_width_km(np.array([45.0]), eq=18.0, pole=6.0))


def test_preset_names():
    assert preset("QU120").constant and preset("qu240km").h_min == 240.0
    assert preset("EC30to60").name == "EC30to60" and preset("EC30to60").h_min == 30.0
    for bad in ("QU", "EC60", "XX60to30", "QU60to30", "RRS0to5"):
        with pytest.raises(InputError):
            preset(bad)


def _away_from_transitions(w, points, *, slope=0.05):
    lon, lat = xyz_to_lonlat(points)
    d = 0.5
    grad = np.abs(w(lon, np.clip(lat + d, -90, 90)) - w(lon, np.clip(lat - d, -90, 90)))
    return grad / (2 * d * 111.2) < slope


@pytest.mark.parametrize("name", ["QU600", "EC1000to500", "RRS1000to400"])
def test_achieved_widths_follow_each_preset(name):
    # the presets scaled to ~1500 cells so that they run in a test; the 10 % criterion is
    # applied where the width changes by < 5 % per width (away from the transition zones)
    w = preset(name)
    g = generate_grid(w, stop=StopRule(tol=1e-5, criterion="r_rms", max_evals=80))
    ratio = achieved_width_km(g.diagram) / w.at_points(g.points)
    away = _away_from_transitions(w, g.points)
    assert away.mean() > 0.3
    q05, q50, q95 = np.quantile(ratio[away], [0.05, 0.5, 0.95])
    assert 0.9 <= q05 and q95 <= 1.1
    assert abs(q50 - 1.0) < 0.03


def test_coast_refinement():
    base = quasi_uniform(600.0)
    w = coast_refined(base, 200.0, 1500.0)
    lon = np.array([-3.0, -30.0, 100.0, -120.0])
    lat = np.array([56.0, -5.0, 60.0, -50.0])
    h = w(lon, lat)
    d = distance_to_coast_km(lon, lat)
    assert h[0] < 260.0 and d[0] < 100  # Scotland's coast
    assert (h <= 600.0 + 1e-9).all()
    far = d > 1600
    assert far.any() and np.allclose(h[far], 600.0, rtol=0.02)
    with pytest.raises(InputError, match="FINE_KM"):
        coast_refined(base, 800.0, 100.0)


def test_region_width_is_fine_inside_and_coarse_far():
    poly = SphericalPolygon([0, 0, 20, 20], [0, 30, 30, 0], name="box")
    w = region_width(poly, 300.0, 1200.0, transition_km=2000.0)
    h = w(np.array([15.0, 15.0, 150.0]), np.array([10.0, 23.0, -40.0]))
    assert h[0] == pytest.approx(300.0, rel=0.05)
    assert 300.0 < h[1] < 1200.0
    assert h[2] == pytest.approx(1200.0, rel=0.02)


def test_module_function_widths(tmp_path, monkeypatch):
    mod = tmp_path / "mywidths.py"
    mod.write_text(
        "import numpy as np\n"
        "def width(lon, lat):\n    return 200.0 + 100.0 * np.abs(lat) / 90.0\n"
        "def cellWidthVsLatLon():\n"
        "    lon = np.linspace(-180.0, 180.0, 37)\n    lat = np.linspace(-90.0, 90.0, 19)\n"
        "    return 300.0 * np.ones((19, 37)), lon, lat\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    w = width_from_spec("mywidths:width")
    assert w(np.zeros(1), np.array([90.0]))[0] == pytest.approx(300.0)
    assert w.h_min == pytest.approx(200.0)
    w2 = from_function("mywidths:cellWidthVsLatLon")  # MPAS-Tools' signature
    assert w2.h_min == pytest.approx(300.0) and w2.h_max == pytest.approx(300.0)
    w3 = width_from_spec(f"{mod}:width")  # a file path works too
    assert w3(np.zeros(1), np.zeros(1))[0] == pytest.approx(200.0)
    for bad in ("mywidths:nothere", "no_such_module_xyz:f", "plain"):
        with pytest.raises(InputError):
            width_from_spec(bad)


def test_module_function_widths_that_fail_name_the_flag(tmp_path, monkeypatch, capsys):
    # a width function that raises, or is not vectorised, is an error naming --cell-width
    # with exit 2 (it was a traceback), and a module in the current folder is found by the
    # installed command as --density's is
    from sphcvt.cli import main

    (tmp_path / "badwidths.py").write_text(
        "import math\n"
        "def boom(lon, lat):\n    raise RuntimeError('user bug')\n"
        "def scalar(lon, lat):\n    return 400.0 + 100 * math.cos(math.radians(lat))\n")
    monkeypatch.chdir(tmp_path)
    for fn, needle in (("boom", "raised RuntimeError: user bug"), ("scalar", "raised TypeError")):
        with pytest.raises(InputError, match=needle):
            width_from_spec(f"badwidths:{fn}")
        assert main(["grid", "--cell-width", f"badwidths:{fn}", "--out",
                     str(tmp_path / "x.nc")]) == 2
        assert "--cell-width" in capsys.readouterr().err
