"""`sphcvt check` on cell-polygon grid files (sphcvt.grids.cell_files, sphcvt.grids.check_cells):
our UGRID and SCRIP files and uxarray's UGRID / SCRIP / ESMF exports of an MPAS mesh pass; a
regular latitude-longitude SCRIP grid (CDO's layout: corners at the poles, grid_rank 2,
latitude-band areas) passes with the area difference its latitude-circle edges make; every
kind of damage is named by its check, and the CLI exits 0 / 1 / 2."""

import subprocess
import sys

import numpy as np
import pytest

from sphcvt.grids.cell_files import CellPolygons, read_cell_polygons
from sphcvt.grids.check_cells import cell_areas, check_cell_polygons, check_grid_file

from _grids_helpers import R, mesh_files

netCDF4 = pytest.importorskip("netCDF4")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return mesh_files(tmp_path_factory.mktemp("cells"))


def _errors(rep):
    return set(rep["errors"])


@pytest.mark.parametrize("kind", ["scrip", "ugrid"])
def test_our_files_pass_and_areas_are_the_mesh_areas(files, kind):
    m, paths = files
    rep = check_grid_file(paths[kind])
    assert rep["ok"], rep["errors"]
    assert rep["format"] == kind.upper() and rep["mesh"]["kind"] == "global sphere"
    assert rep["mesh"]["nCells"] == m.n_cells and rep["mesh"]["nEdges"] == m.n_edges
    assert rep["checks"]["euler_characteristic"]["value"] == 2
    assert rep["checks"]["stored_areas"]["value"] < 1e-9   # both exact spherical polygons
    cp = read_cell_polygons(paths[kind])
    np.testing.assert_allclose(cell_areas(cp), m["areaCell"] / R**2, rtol=1e-9)
    if kind == "ugrid":
        assert {"edge_node_connectivity", "face_edge_connectivity", "face_face_connectivity",
                "edge_face_connectivity"} <= set(rep["checks"])


def test_mpas_files_go_to_the_mpas_check(files):
    rep = check_grid_file(files[1]["mpas"])
    assert rep["format"] == "MPAS" and rep["ok"] and "kites_cell" in rep["checks"]


@pytest.mark.parametrize("fmt", ["UGRID", "SCRIP", "ESMF"])
def test_uxarray_exports_pass(files, tmp_path, fmt):
    """Files another tool wrote: uxarray's exports of our MPAS mesh (its own fill values,
    int64 indices, NaN-padded SCRIP corners, 1-based ESMF elementConn without start_index)."""
    ux = pytest.importorskip("uxarray")
    m, paths = files
    g = ux.open_grid(paths["mpas"])
    out = tmp_path / f"ux_{fmt}.nc"
    g.to_xarray(fmt).to_netcdf(out)
    rep = check_grid_file(out)
    assert rep["ok"], rep["errors"]
    assert rep["format"] == fmt and rep["mesh"]["nCells"] == m.n_cells
    assert rep["mesh"]["kind"] == "global sphere"
    # every node a corner of a cell: a NaN padding corner once became a node at (0, 0)
    assert rep["mesh"]["nVertices"] == m.n_vertices


def _latlon_scrip(path, d, *, clockwise=False, area_scale=1.0, dtype="f8", units="degrees",
                  rank=2, dims=None, jitter=0.0):
    """A regular d-degree latitude-longitude SCRIP grid as CDO writes one (grid_rank 2, each
    cell's corners counter-clockwise from its south-west corner, areas of latitude bands)."""
    lon, lat = np.arange(0, 360, d), np.arange(-90, 90, d)
    LO, LA = np.meshgrid(lon, lat)
    lo0, la0 = LO.ravel(), LA.ravel()
    lo1, la1 = lo0 + d, la0 + d
    clon = np.stack([lo0, lo1, lo1, lo0], 1)
    clat = np.stack([la0, la0, la1, la1], 1)
    if clockwise:
        clon, clat = clon[:, ::-1], clat[:, ::-1]
    area = np.radians(d) * (np.sin(np.radians(la1)) - np.sin(np.radians(la0))) * area_scale
    if jitter:   # each cell's copy of a shared corner computed apart (a global grid unjoined)
        clon = clon + jitter * np.random.default_rng(0).standard_normal(clon.shape)
    f = np.radians if units == "radians" else (lambda a: a)
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("grid_size", len(lo0))
        ds.createDimension("grid_corners", 4)
        ds.createDimension("grid_rank", rank)
        ds.createVariable("grid_dims", "i4", ("grid_rank",))[:] = (
            dims if dims is not None else [len(lon), len(lat)])
        for name, val, dims_ in (("grid_center_lat", la0 + d / 2, ("grid_size",)),
                                 ("grid_center_lon", lo0 + d / 2, ("grid_size",)),
                                 ("grid_corner_lat", clat, ("grid_size", "grid_corners")),
                                 ("grid_corner_lon", clon, ("grid_size", "grid_corners"))):
            v = ds.createVariable(name, dtype, dims_)
            v[:] = f(val)
            v.units = units
        ds.createVariable("grid_imask", "i4", ("grid_size",))[:] = 1
        v = ds.createVariable("grid_area", "f8", ("grid_size",))
        v[:] = area
        v.units = "radians^2"
    return path


def test_latlon_scrip_passes_with_its_latitude_circle_areas(tmp_path):
    rep = check_grid_file(_latlon_scrip(tmp_path / "ll.nc", 5.0))
    assert rep["ok"], rep["errors"]
    assert rep["mesh"]["kind"] == "global sphere"
    # the polar row's cells keep three distinct corners: 2 * 72 triangles, the rest quads
    assert rep["quality"]["polygons"] == {"3": 144, "4": 72 * 36 - 144}
    # great-circle cells differ from latitude bands by a few 1e-4 at 5 degrees: a warning
    # (independent check: the 5-degree cell at the equator, great-circle top edge bulging
    # poleward by ~ (d/2)^2 tan(lat) / 2 radians)
    area = rep["checks"]["stored_areas"]
    assert area["severity"] == "warning" and not area["ok"] and 1e-4 < area["value"] < 0.01


def test_latlon_scrip_clockwise_and_wrong_areas_are_errors(tmp_path):
    rep = check_grid_file(_latlon_scrip(tmp_path / "cw.nc", 10.0, clockwise=True))
    assert "cells_counterclockwise" in _errors(rep)
    assert "every cell is clockwise" in rep["checks"]["cells_counterclockwise"]["detail"]
    rep = check_grid_file(_latlon_scrip(tmp_path / "x2.nc", 10.0, area_scale=2.0))
    assert _errors(rep) == {"stored_areas"}
    assert rep["checks"]["stored_areas"]["value"] == pytest.approx(1.0, rel=0.05)


def test_conventions_other_tools_write(tmp_path):
    """From a cold review: float32 radians reach a float32 pi/2 just above 90 degrees at the
    poles (clamped); TempestRemap's older SCRIP has grid_rank 1 with grid_dims [1] (a
    warning); a global grid whose cells keep their own copies of shared corners is named."""
    rep = check_grid_file(_latlon_scrip(tmp_path / "f4.nc", 3.0, dtype="f4", units="radians"))
    assert rep["ok"], rep["errors"]
    assert rep["mesh"]["kind"] == "global sphere" and rep["precision"] == "float32"
    rep = check_grid_file(_latlon_scrip(tmp_path / "tr.nc", 10.0, rank=1, dims=[1]))
    assert rep["ok"] and "grid_dims" in rep["warnings"]
    rep = check_grid_file(_latlon_scrip(tmp_path / "j.nc", 10.0, jitter=1e-9))
    assert rep["mesh"]["kind"].startswith("sphere with boundaries")
    assert "boundary_on_a_closed_sphere" in rep["warnings"]


def test_ugrid_data_variables_are_not_cell_areas(files, tmp_path):
    import shutil

    m, paths = files
    p = tmp_path / "data.nc"
    shutil.copy(paths["ugrid"], p)
    with netCDF4.Dataset(p, "a") as ds:
        v = ds.createVariable("sea_ice_area", "f8", ("n_face",))
        v.mesh, v.location, v.units = "mesh", "face", "1"
        v.standard_name = "sea_ice_area_fraction"
        v[:] = np.random.default_rng(0).uniform(0, 1, m.n_cells)
    rep = check_grid_file(p)
    assert rep["ok"], rep["errors"]
    assert rep["checks"]["stored_areas"]["value"] < 1e-9   # mesh_face_area (cell_area) it is


def _cells(files):
    m, paths = files
    return read_cell_polygons(paths["ugrid"])


def _copy(cp, **kw):
    d = dict(format=cp.format, nodes=cp.nodes.copy(), faces=cp.faces.copy(),
             on_sphere=cp.on_sphere, centers=None if cp.centers is None else cp.centers.copy(),
             area=None if cp.area is None else cp.area.copy(), area_units=cp.area_units,
             radius=cp.radius, connectivity={k: v.copy() for k, v in cp.connectivity.items()})
    d.update(kw)
    return CellPolygons(**d)


def test_damage_is_named(files):
    cp = _cells(files)
    assert check_cell_polygons(cp)["ok"]
    # one cell reversed: clockwise, and its edges run the same way as its neighbours'
    f = cp.faces.copy()
    k = int((f[7] >= 0).sum())
    f[7, :k] = f[7, :k][::-1]
    errs = _errors(check_cell_polygons(_copy(cp, faces=f, connectivity={})))
    assert {"cells_counterclockwise", "edges_oriented_oppositely"} <= errs
    # an index beyond the nodes
    f = cp.faces.copy()
    f[3, 0] = -2
    assert "node_indices_in_range" in _errors(check_cell_polygons(_copy(cp, faces=f,
                                                                         connectivity={})))
    # padding between nodes
    f = cp.faces.copy()
    f[11, 1] = -1
    assert "padding_at_end" in _errors(check_cell_polygons(_copy(cp, faces=f, connectivity={})))
    # a cell listed twice: its edges belong to three cells
    f = np.vstack([cp.faces, cp.faces[:1]])
    errs = _errors(check_cell_polygons(_copy(cp, faces=f, connectivity={}, area=None,
                                             centers=None)))
    assert "edges_of_at_most_two_cells" in errs
    # a cell's node moved across its neighbour: areas no longer tile the sphere, stored ones off
    nodes = cp.nodes.copy()
    j = cp.faces[5, 0]
    nodes[j] = nodes[cp.faces[100, 0]]
    rep = check_cell_polygons(_copy(cp, nodes=nodes, connectivity={}))
    assert "stored_areas" in _errors(rep)
    # the other connectivities checked against the faces
    conn = {k: v.copy() for k, v in cp.connectivity.items()}
    conn["edge_face"][0] = conn["edge_face"][1]
    conn["face_face"][2, 0] = 9
    errs = _errors(check_cell_polygons(_copy(cp, connectivity=conn)))
    assert {"edge_face_connectivity", "face_face_connectivity"} <= errs


def test_a_region_is_a_sphere_with_boundaries(files):
    cp = _cells(files)
    keep = np.arange(len(cp.faces)) < 60
    rep = check_cell_polygons(_copy(cp, faces=cp.faces[keep], area=cp.area[keep],
                                    centers=cp.centers[keep], connectivity={}))
    assert rep["ok"], rep["errors"]
    assert rep["mesh"]["kind"].startswith("sphere with boundaries")
    assert rep["mesh"]["boundary_edges"] > 0 and "total_area" not in rep["checks"]
    assert rep["warnings"] == ["nodes_used"]   # the nodes of the cells left out


def test_pieces_give_the_same_report(files, monkeypatch):
    import sphcvt.grids.check_cells as cc

    cp = _cells(files)
    whole = cc.check_cell_polygons(cp)
    monkeypatch.setattr(cc, "ROWS", 7)
    pieces = cc.check_cell_polygons(cp)
    assert pieces["checks"] == whole["checks"] and pieces["quality"] == whole["quality"]


def test_areas_invariant_under_rotation(files):
    cp = _cells(files)
    q, _ = np.linalg.qr(np.random.default_rng(2).standard_normal((3, 3)))
    q *= np.sign(np.linalg.det(q))
    a = cell_areas(cp)
    b = cell_areas(_copy(cp, nodes=cp.nodes @ q.T))
    np.testing.assert_allclose(a, b, rtol=1e-11)
    assert a.sum() == pytest.approx(4 * np.pi, rel=1e-12)


def test_esmf_start_index_and_planar_ugrid(tmp_path):
    # two unit squares of a planar ESMF mesh, 0-based by start_index
    path = tmp_path / "esmf.nc"
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("nodeCount", 6)
        ds.createDimension("elementCount", 2)
        ds.createDimension("maxNodePElement", 4)
        ds.createDimension("coordDim", 2)
        v = ds.createVariable("nodeCoords", "f8", ("nodeCount", "coordDim"))
        v[:] = [[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]]
        v.units = "km"
        c = ds.createVariable("elementConn", "i4", ("elementCount", "maxNodePElement"),
                              fill_value=-1)
        c[:] = [[0, 1, 4, 3], [1, 2, 5, 4]]
        c.start_index = 0
        ds.createVariable("numElementConn", "i4", ("elementCount",))[:] = [4, 4]
        a = ds.createVariable("elementArea", "f8", ("elementCount",))
        a[:] = [1.0, 1.0]
        a.units = "km2"
    rep = check_grid_file(path)
    assert rep["ok"], rep["errors"]
    assert rep["mesh"]["kind"] == "planar"
    assert rep["checks"]["stored_areas"]["value"] < 1e-12
    assert rep["mesh"]["boundary_edges"] == 6


def test_cli_exit_codes(files, tmp_path):
    m, paths = files
    cmd = [sys.executable, "-m", "sphcvt", "check"]
    ok = subprocess.run(cmd + [str(paths["scrip"])], capture_output=True, text=True)
    assert ok.returncode == 0 and "SCRIP global sphere" in ok.stdout and "PASS" in ok.stdout
    bad = subprocess.run(cmd + [str(_latlon_scrip(tmp_path / "cw.nc", 30.0, clockwise=True))],
                         capture_output=True, text=True)
    assert bad.returncode == 1 and "cells_counterclockwise" in bad.stdout
    other = tmp_path / "other.nc"
    with netCDF4.Dataset(other, "w") as ds:
        ds.createDimension("x", 2)
        ds.createVariable("t", "f8", ("x",))[:] = 0
    none = subprocess.run(cmd + [str(other)], capture_output=True, text=True)
    assert none.returncode == 2 and "none of MPAS mesh, UGRID, SCRIP or ESMF" in none.stderr
    assert "Traceback" not in none.stderr
