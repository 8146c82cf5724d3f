"""The commands that read MPAS files (check, cull, region) against files that are wrong in
ways the auditor found: lat/lon in degrees or not the x/y/z's directions, regions cut from a
culled mesh, broken bdyMask layers, a periodic plane without its periods, a stale
sphere_radius, a folder for GRID, NaN in cullCell, SCRIP corners in radians without units,
UGRID files that are 1-based without start_index."""

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.errors import InputError
from sphcvt.grids import write_mpas
from sphcvt.grids.check import check_mesh, latlon_problems
from sphcvt.grids.check_cells import check_grid_file
from sphcvt.grids.cull import cull_mask, cull_mesh
from sphcvt.grids.mpas import read_mpas
from sphcvt.grids.region import boundary_mask_problems, regional_mesh
from sphcvt.grids.regions import Circle
from sphcvt.grids.subset import require_subset_fields

from _grids_helpers import small_mesh

netCDF4 = pytest.importorskip("netCDF4")

DATA = Path(__file__).parent / "data"
LATLON = [f"{c}{el}" for el in ("Cell", "Edge", "Vertex") for c in ("lat", "lon")]


@pytest.fixture(scope="module")
def mesh():
    return small_mesh(3)   # 642 cells on the Earth's sphere


@pytest.fixture(scope="module")
def base_file(mesh, tmp_path_factory):
    path = tmp_path_factory.mktemp("audit") / "base.nc"
    write_mpas(mesh, path)
    return path


def _edit(src, dst, fn):
    shutil.copy(src, dst)
    with netCDF4.Dataset(dst, "a") as ds:
        fn(ds)
    return dst


def _to_degrees(ds):
    for name in LATLON:
        ds[name][:] = np.rad2deg(ds[name][:])
        ds[name].units = "degrees"


# ------------------------------------------------------------------ 1. lat/lon against x/y/z
def test_the_written_mesh_and_ncar_grids_have_consistent_latlon(mesh):
    ranges, mismatch, worst, tol = latlon_problems(mesh)
    assert ranges == [] and mismatch == [] and worst < 1e-12 and tol == 1e-9
    rep = check_mesh(mesh)
    assert rep["ok"] and rep["checks"]["latlon_vs_coordinates"]["ok"]
    x1 = check_mesh(DATA / "x1.2562.grid.nc")   # lonVertex in [-pi, pi): in range
    assert "latlon_range" not in x1["errors"] and "latlon_vs_coordinates" not in x1["errors"]


def test_check_refuses_latlon_in_degrees(base_file, tmp_path, capsys):
    deg = _edit(base_file, tmp_path / "deg.nc", _to_degrees)
    rep = check_mesh(deg)
    assert not rep["ok"] and "latlon_range" in rep["errors"]
    assert "look like degrees" in rep["checks"]["latlon_range"]["detail"]
    assert main(["check", str(deg)]) == 1
    assert "latlon_range" in capsys.readouterr().out


@pytest.mark.parametrize("name, shift", [("lonCell", 1.0), ("lonEdge", 1.0),
                                         ("latVertex", 1e-3)])
def test_check_refuses_latlon_off_the_coordinates(mesh, name, shift):
    m = mesh.copy()
    lat_field = name.startswith("lat")
    v = m.fields[name] + shift
    m.fields[name] = np.clip(v, -np.pi / 2, np.pi / 2) if lat_field else v % (2 * np.pi)
    rep = check_mesh(m)
    assert rep["errors"] == ["latlon_vs_coordinates"]
    assert name in rep["checks"]["latlon_vs_coordinates"]["detail"]


def test_float32_latlon_pass_but_a_shift_beyond_their_rounding_does_not(mesh):
    m = mesh.copy()
    for name in LATLON:   # as a file that stores them in single precision
        m.fields[name] = m.fields[name].astype(np.float32).astype(np.float64)
    ranges, mismatch, worst, tol = latlon_problems(m)
    assert not ranges and not mismatch and tol == 1e-4 and 1e-9 < worst < 1e-6
    assert check_mesh(m)["ok"]
    m.fields["lonCell"] = (m.fields["lonCell"] + 1e-3) % (2 * np.pi)
    assert "latlon_vs_coordinates" in check_mesh(m)["errors"]


@pytest.mark.parametrize("cmd", [["cull", "--mask", "land"],
                                 ["region", "--circle", "40,-105,1500", "--layers", "2"]])
def test_cull_and_region_refuse_wrong_latlon_before_cutting(base_file, tmp_path, capsys, cmd):
    deg = _edit(base_file, tmp_path / "deg.nc", _to_degrees)
    out = tmp_path / "out.nc"
    assert main([cmd[0], str(deg), *cmd[1:], "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"GRID {str(deg)!r} has wrong latitudes/longitudes" in err
    assert "look like degrees" in err and "Traceback" not in err
    assert not out.exists()
    shifted = _edit(base_file, tmp_path / "shift.nc",
                    lambda ds: ds["lonCell"].__setitem__(slice(None),
                                                         (ds["lonCell"][:] + 1) % (2 * np.pi)))
    assert main([cmd[0], str(shifted), *cmd[1:], "--out", str(out), "--quiet"]) == 2
    assert "not the direction of their xCell/yCell/zCell" in capsys.readouterr().err
    with pytest.raises(InputError, match="lonCell"):
        require_subset_fields(read_mpas(shifted))


# ------------------------------------------------------------ 2. region from a culled mesh
def test_region_refuses_to_reach_the_boundary_of_a_culled_mesh(mesh):
    ocean, _ = cull_mesh(mesh, cull_mask(mesh, "land"))
    with pytest.raises(InputError, match="GRID 'ocean.nc' is not a global mesh") as err:
        regional_mesh(ocean, Circle(30.0, -125.0, 2000.0), layers=2, name="GRID 'ocean.nc'")
    assert "stays clear of the mesh's boundary" in str(err.value)
    # a region that stays clear of the coast (the middle of the Pacific) is cut, and checks
    sub, info = regional_mesh(ocean, Circle(-5.0, -140.0, 800.0), layers=2)
    assert check_mesh(sub)["ok"], check_mesh(sub)["errors"]
    assert sub.n_cells < ocean.n_cells and info["bdyMaskCell_counts"]["2"] > 0


def test_region_cli_names_grid_for_a_culled_mesh(base_file, tmp_path, capsys):
    ocean = tmp_path / "ocean.nc"
    assert main(["cull", str(base_file), "--mask", "land", "--out", str(ocean),
                 "--quiet"]) == 0
    out = tmp_path / "lam.nc"
    assert main(["region", str(ocean), "--circle", "30,-125,2000", "--layers", "2",
                 "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"GRID {str(ocean)!r} is not a global mesh" in err and not out.exists()


# ------------------------------------------------------------------ 3. bdyMask layering
@pytest.fixture(scope="module")
def lam(mesh):
    return regional_mesh(mesh, Circle(40.0, -105.0, 2500.0), layers=3)[0]


def test_a_regional_mesh_has_consistent_layers(lam):
    assert boundary_mask_problems(lam) == []
    rep = check_mesh(lam)
    assert rep["ok"] and rep["checks"]["bdyMask_layers"]["ok"]


def _broken(lam, how):
    m = lam.copy()
    f = m.fields
    b = f["bdyMaskCell"]
    if how == "zeros":
        for k in ("bdyMaskCell", "bdyMaskEdge", "bdyMaskVertex"):
            f[k] = np.zeros_like(f[k])
    elif how == "boundary_cell_inner":   # a boundary cell in layer 2 of 3
        i = int(np.flatnonzero(f["boundaryCell"] == 1)[0])
        b[i] = 2
    elif how == "jump":                  # an inside cell next to the outer rows
        i = int(np.flatnonzero(b == 1)[0])
        b[i] = 3
    elif how == "edge":
        f["bdyMaskEdge"][np.flatnonzero(f["bdyMaskEdge"] == 1)[0]] = 0
    elif how == "vertex":
        f["bdyMaskVertex"][np.flatnonzero(f["bdyMaskVertex"] == 2)[0]] = 3
    elif how == "range":
        b[0] = 9
    return m


@pytest.mark.parametrize("how, words", [
    ("zeros", "0 everywhere"), ("boundary_cell_inner", "not the outermost layer 3"),
    ("jump", "differ by more than one layer"), ("edge", "bdyMaskEdge is not the least"),
    ("vertex", "bdyMaskVertex is not the least"), ("range", "outside 0..7")])
def test_check_reports_broken_layers(lam, how, words):
    rep = check_mesh(_broken(lam, how))
    assert rep["errors"] == ["bdyMask_layers"]
    assert words in rep["checks"]["bdyMask_layers"]["detail"]


def test_check_reports_zeroed_masks_in_a_written_regional_file(lam, tmp_path):
    path = tmp_path / "lam.nc"
    write_mpas(lam, path)
    assert check_mesh(path)["ok"]

    def zero(ds):
        for k in ("bdyMaskCell", "bdyMaskEdge", "bdyMaskVertex"):
            ds[k][:] = 0

    bad = _edit(path, tmp_path / "zero.nc", zero)
    assert main(["check", str(bad)]) == 1


# ------------------------------------------------------------------ 4. periodic plane
def test_periodic_plane_without_periods_is_one_clear_error(tmp_path):
    path = tmp_path / "planar.nc"
    assert main(["grid", "--planar-hex", "8,8,10000", "--out", str(path), "--quiet"]) == 0
    assert check_mesh(path)["ok"]
    m = read_mpas(path)
    for a in ("x_period", "y_period"):
        del m.attrs[a]
    rep = check_mesh(m)
    assert rep["errors"] == ["periodic_attributes"]
    assert "is_periodic is YES but x_period/y_period are missing" in \
        rep["checks"]["periodic_attributes"]["detail"]


# ------------------------------------------------------------------ 5. sphere_radius
def test_a_slightly_stale_sphere_radius_is_a_warning(mesh, base_file, tmp_path):
    m = mesh.copy()
    m.radius = 6371000.0
    m.attrs["sphere_radius"] = 6371000.0
    rep = check_mesh(m)
    assert "sphere_radius_vs_coordinates" in rep["warnings"]
    assert "sphere_radius_vs_coordinates" not in rep["errors"]
    assert "3.6e-05 relative" in rep["checks"]["sphere_radius_vs_coordinates"]["detail"]
    assert "sphere_radius_vs_coordinates" not in check_mesh(mesh)["warnings"]
    stale = _edit(base_file, tmp_path / "r.nc",
                  lambda ds: setattr(ds, "sphere_radius", 6371000.0))
    out = tmp_path / "culled.nc"
    with pytest.warns(UserWarning, match="sphere_radius 6371000 differs"):
        assert main(["cull", str(stale), "--mask", "land", "--out", str(out),
                     "--quiet"]) == 0
    assert "sphere_radius_vs_coordinates" in check_mesh(out)["warnings"]


# ------------------------------------------------------------------ 6. a folder for GRID
@pytest.mark.parametrize("cmd", [["cull", "--mask", "land"],
                                 ["region", "--circle", "40,-105,1500"], ["check"]])
def test_a_folder_for_grid_is_named_alike(tmp_path, capsys, cmd):
    folder = tmp_path / "dir.nc"
    folder.mkdir()
    argv = [cmd[0], str(folder), *cmd[1:]]
    if cmd[0] != "check":
        argv += ["--out", str(tmp_path / "o.nc")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    what = "FILE" if cmd[0] == "check" else "GRID"
    assert f"{what} {str(folder)!r} is a folder, not a mesh file" in err
    assert "Errno" not in err


# ------------------------------------------------------------------ 7. NaN in cullCell
def test_nan_in_a_float_cullcell_is_counted(mesh):
    m = mesh.copy()
    cull = np.zeros(m.n_cells)
    cull[:4] = np.nan
    cull[10:20] = 1.0
    m.fields["cullCell"] = cull
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        out = cull_mask(m, "cullCell")
    texts = [str(w.message) for w in said]
    assert any("cullCell has 4 NaN" in t for t in texts), texts
    assert not any(issubclass(w.category, RuntimeWarning) for w in said)
    np.testing.assert_array_equal(np.flatnonzero(out), np.arange(10, 20))


# ------------------------------------------------------------ 8. SCRIP and UGRID hints
def test_scrip_corners_in_radians_without_units_get_a_hint(tmp_path):
    def to_radians(ds):
        for v in ("grid_corner_lat", "grid_corner_lon", "grid_center_lat", "grid_center_lon"):
            ds[v][:] = np.deg2rad(ds[v][:])
            ds[v].delncattr("units")

    assert check_grid_file(DATA / "outCSne8.scrip.nc")["ok"]
    rep = check_grid_file(_edit(DATA / "outCSne8.scrip.nc", tmp_path / "rad.nc", to_radians))
    assert not rep["ok"]
    hinted = [k for k in rep["errors"] if "radians?" in rep["checks"][k].get("detail", "")]
    assert hinted


def test_a_one_based_ugrid_without_start_index_gets_a_hint(tmp_path):
    def one_based(ds):
        v = ds["face_node_connectivity"]
        a = np.ma.filled(v[:], -1)
        v[:] = np.where(a >= 0, a + 1, a)
        v.delncattr("start_index")

    assert "node_indices_in_range" not in check_grid_file(
        DATA / "quad-hexagon.ugrid.nc")["errors"]
    rep = check_grid_file(_edit(DATA / "quad-hexagon.ugrid.nc", tmp_path / "u.nc", one_based))
    assert "node_indices_in_range" in rep["errors"]
    assert "1-based? set start_index" in rep["checks"]["node_indices_in_range"]["detail"]


def test_cull_refuses_a_limited_area_mesh_before_the_work(tmp_path):
    # its new boundary would have no boundary layers; the check before writing had refused
    # the output with "bdyMask_layers" after the cut
    import subprocess
    import sys

    base = tmp_path / "base.nc"
    run = lambda *a: subprocess.run([sys.executable, "-m", "sphcvt", *a], capture_output=True,  # noqa: E731
                                    text=True, timeout=300, cwd=tmp_path)
    assert run("grid", "--resolution", "960km", "--out", str(base), "--quiet").returncode == 0
    assert run("region", str(base), "--circle", "10,-30,4000", "--layers", "2", "--out",
               "lam.nc").returncode == 0
    r = run("cull", "lam.nc", "--mask", "land", "--out", "lamc.nc")
    assert r.returncode == 2 and "limited-area mesh" in r.stderr, r.stderr
    assert not (tmp_path / "lamc.nc").exists()
