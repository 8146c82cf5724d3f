"""Culling: masks (built-in land/ocean, cullCell, lon/lat NetCDF, GeoJSON), MPAS-Tools'
culled-mesh conventions, ``sphcvt check`` on the result, the CLI."""

import json

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.errors import InputError
from sphcvt.grids import write_mpas
from sphcvt.grids.check import check_mesh
from sphcvt.grids.cull import cull_mask, cull_mesh
from sphcvt.grids.invariants import circulation, reconstruct_tangential
from sphcvt.grids.land import coastlines, distance_to_coast_km, is_land
from sphcvt.grids.mpas import read_mpas

from _grids_helpers import small_mesh, write_lonlat

netCDF4 = pytest.importorskip("netCDF4")


def test_builtin_land_mask_knows_the_continents():
    lon = np.array([2.35, -100.0, 135.0, 25.0, -60.0, 0.0, -150.0, 80.0, 0.0])
    lat = np.array([48.85, 40.0, -25.0, 0.0, -10.0, 0.0, 0.0, -10.0, -85.0])
    np.testing.assert_array_equal(is_land(lon, lat),
                                  [True, True, True, True, True, False, False, False, True])
    frac = is_land(*np.meshgrid(np.arange(-180, 180, 2.0), np.arange(-89, 90, 2.0))).mean()
    assert 0.25 < frac < 0.40  # area-unweighted; land incl. Antarctica and lakes
    d = distance_to_coast_km([-3.0, -30.0], [56.0, 0.0])
    assert d[0] < 150 and d[1] > 500
    c = coastlines()
    assert c.shape[1] == 2 and np.isnan(c[:, 0]).any() and np.nanmax(np.abs(c[:, 1])) <= 90


@pytest.fixture(scope="module")
def mesh():
    return small_mesh(4)


def test_land_and_ocean_masks_are_complementary(mesh):
    land = cull_mask(mesh, "land")
    ocean = cull_mask(mesh, "ocean")
    np.testing.assert_array_equal(land, ~ocean)
    np.testing.assert_array_equal(cull_mask(mesh, "land", invert=True), ocean)
    assert 0.2 < land.mean() < 0.45


@pytest.mark.parametrize("mask", ["land", "ocean"])
def test_culled_mesh_conventions(mesh, mask):
    sub, info = cull_mesh(mesh, cull_mask(mesh, mask))
    f = sub.fields
    keep = info["maps"]["cells"]
    assert sub.n_cells == mesh.n_cells - info["removed_cells"]
    # MPAS-Tools' culler: the kept cell of a boundary edge comes first, 0 (-1) second
    coe = f["cellsOnEdge"]
    assert (coe[:, 0] >= 0).all() and (coe[:, 1] < 0).any()
    # turned edges keep n x t . k > 0 and get angleEdge + pi
    flipped = info["maps"]["flipped"]
    assert len(flipped)
    emap = info["maps"]["edge"]
    d = (f["angleEdge"][emap[flipped]] - mesh["angleEdge"][flipped]) % (2 * np.pi)
    np.testing.assert_allclose(d, np.pi, atol=1e-12)
    # boundary fields
    bv = f["boundaryVertex"]
    np.testing.assert_array_equal(bv, (f["cellsOnVertex"] < 0).any(axis=1))
    assert bv.any() and not bv.all()
    np.testing.assert_array_equal(f["boundaryEdge"], coe[:, 1] < 0)
    # kites of removed cells are 0 and areaTriangle is what is left
    np.testing.assert_allclose(f["areaTriangle"], f["kiteAreasOnVertex"].sum(axis=1))
    assert (f["kiteAreasOnVertex"][f["cellsOnVertex"] < 0] == 0).all()
    np.testing.assert_array_equal(f["areaCell"], mesh["areaCell"][keep])
    rep = check_mesh(sub)
    assert rep["ok"], rep["errors"]
    assert rep["mesh"]["kind"].startswith("sphere with boundaries")


def test_trisk_stays_consistent_after_culling(mesh):
    """Interior edges keep the geostrophic identity; flipped edges change sign coherently."""
    sub, info = cull_mesh(mesh, cull_mask(mesh, "land"))
    f = sub.fields
    V = sub.vertex_xyz / sub.radius
    psi = V[:, 2] + 0.3 * V[:, 0] * V[:, 1]
    voe = f["verticesOnEdge"]
    u = (psi[voe[:, 1]] - psi[voe[:, 0]]) / f["dvEdge"]
    circ = circulation(sub, reconstruct_tangential(sub, u))
    # vertices none of whose edges' stencils were cut: all three edges interior with
    # interior neighbours
    interior_edge = f["cellsOnEdge"][:, 1] >= 0
    full = ~f["boundaryVertex"].astype(bool)
    eoe = f["edgesOnEdge"]
    stencil_ok = np.array([interior_edge[eoe[e][eoe[e] >= 0]].all() for e in range(sub.n_edges)])
    good = full & interior_edge[f["edgesOnVertex"]].all(axis=1) \
        & stencil_ok[f["edgesOnVertex"]].all(axis=1)
    scale = np.abs(u).max() * f["dcEdge"].mean() * 3
    assert good.sum() > 100
    assert np.abs(circ[good]).max() / scale < 1e-9


def test_cullcell_netcdf_and_geojson_masks(mesh, tmp_path):
    path = tmp_path / "base.nc"
    write_mpas(mesh, path)
    lat = np.degrees(mesh["latCell"])
    with netCDF4.Dataset(path, "a") as ds:
        v = ds.createVariable("cullCell", "i4", ("nCells",))
        v[:] = (lat > 30).astype(np.int32)
    back = read_mpas(path, extra=("cullCell",))
    np.testing.assert_array_equal(cull_mask(back, "cullCell"), lat > 30)
    # lon/lat mask on a 1-degree grid: remove the southern hemisphere
    mpath = tmp_path / "mask.nc"
    mlat = np.arange(-89.5, 90, 1.0)
    write_lonlat(mpath, mlat, np.arange(0.5, 360, 1.0), "landmask",
                 (mlat[:, None] < 0).astype(np.int8) * np.ones((1, 360), np.int8), dtype="i1")
    # cells within half a mask cell of the equator may go either way (the mask is sampled at
    # the nearest 1-degree point): compare the others
    clear = np.abs(lat) > 0.5
    np.testing.assert_array_equal(cull_mask(mesh, str(mpath))[clear], (lat < 0)[clear])
    g = tmp_path / "box.geojson"
    g.write_text(json.dumps({"type": "Polygon", "coordinates": [[[-30, -30], [30, -30],
                                                                 [30, 30], [-30, 30],
                                                                 [-30, -30]]]}))
    lon = (np.degrees(mesh["lonCell"]) + 180) % 360 - 180
    box = (np.abs(lon) < 30) & (np.abs(lat) < 30)
    np.testing.assert_array_equal(cull_mask(mesh, str(g)), box)
    sub, _ = cull_mesh(mesh, ~cull_mask(mesh, str(g)))  # keep the box only
    assert sub.n_cells == box.sum() and check_mesh(sub)["ok"]


def test_cull_refuses_empty_and_full_masks(mesh):
    with pytest.raises(InputError, match="no cell"):
        cull_mesh(mesh, np.zeros(mesh.n_cells, bool))
    with pytest.raises(InputError, match="every cell"):
        cull_mesh(mesh, np.ones(mesh.n_cells, bool))
    with pytest.raises(InputError, match="mask must be"):
        cull_mask(mesh, "swamp")


def test_cli_cull(mesh, tmp_path, capsys):
    base = tmp_path / "base_mesh.nc"
    write_mpas(mesh, base)
    out = tmp_path / "culled_mesh.nc"
    assert main(["cull", str(base), "--mask", "land", "--out", str(out), "--quiet"]) == 0
    assert (tmp_path / "graph.info").exists()
    assert main(["check", str(out)]) == 0
    culled = read_mpas(out)
    assert culled.n_cells == mesh.n_cells - int(cull_mask(mesh, "land").sum())
    capsys.readouterr()
    assert main(["cull", str(base), "--mask", "cullCell"]) == 2
    assert "cullCell" in capsys.readouterr().err
    assert main(["cull", str(base), "--mask", str(tmp_path / "none.geojson")]) == 2
    assert main(["cull", str(base), "--mask", "marsh"]) == 2
    assert "--mask" in capsys.readouterr().err


def _mask_file(path, *, extra_first=None, time=False, fill=None, xy_metres=False,
               radians=False, lon_first=False):
    import netCDF4

    lon = np.arange(-179.5, 180, 1.0)
    lat = np.arange(-89.5, 90, 1.0)
    mask = (np.abs(lat) < 30)[:, None] * np.ones(len(lon))       # remove the tropics
    with netCDF4.Dataset(path, "w") as ds:
        names = ("x", "y") if xy_metres else ("lon", "lat")
        ds.createDimension(names[0], len(lon))
        ds.createDimension(names[1], len(lat))
        if time:
            ds.createDimension("time", 1)
        a = ds.createVariable(names[0], "f8", (names[0],))
        b = ds.createVariable(names[1], "f8", (names[1],))
        a[:], b[:] = (lon * 1e5, lat * 1e5) if xy_metres else (
            (np.radians(lon), np.radians(lat)) if radians else (lon, lat))
        if xy_metres:
            a.units = b.units = "meters"
        if radians:
            a.units = b.units = "radians"
        dims = (("time",) if time else ()) + (
            (names[0], names[1]) if lon_first else (names[1], names[0]))
        if extra_first:
            ds.createVariable(extra_first, "f8", dims)[:] = 1.0
        v = ds.createVariable("landmask", "f8", dims, fill_value=fill)
        data = mask.copy()
        if fill is not None:
            data = np.ma.masked_array(data, mask=np.zeros_like(data, bool))
            data.mask[:, :10] = True                       # missing: kept
        if lon_first:
            data = data.T
        v[:] = data[None] if time else data


def test_mask_files_as_other_tools_write_them(tmp_path):
    from sphcvt.grids.cull import lonlat_mask_from_netcdf

    lon = np.array([0.0, 100.0, -175.0, 0.0])
    lat = np.array([0.0, 10.0, -20.0, 60.0])
    want = np.array([True, True, False, False])   # lon -175 lies in the missing columns
    # radian axes with their units are converted, as a cell-width file's are; a mask stored
    # (lon, lat) is transposed
    for kw in ({}, {"time": True}, {"extra_first": "area"}, {"fill": -9999.0},
               {"radians": True}, {"lon_first": True}):
        path = tmp_path / f"m{len(kw)}_{'_'.join(kw)}.nc"
        _mask_file(path, **kw)
        got = lonlat_mask_from_netcdf(path, lon, lat)
        expect = want.copy()
        if "fill" not in kw:
            expect[2] = True                          # no missing values: -175 is tropical
        np.testing.assert_array_equal(got, expect, err_msg=str(kw))


def test_never_written_parts_of_an_integer_mask_are_missing(tmp_path):
    """An int32 mask whose northern half was never written holds netCDF's default fill
    there (no _FillValue attribute): missing, so kept -- not 'remove' (nonzero)."""
    import netCDF4

    from sphcvt.grids.cull import lonlat_mask_from_netcdf

    path = tmp_path / "int.nc"
    lon, lat = np.arange(-179.5, 180, 1.0), np.arange(-89.5, 90, 1.0)
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("lon", len(lon))
        ds.createDimension("lat", len(lat))
        ds.createVariable("lon", "f8", ("lon",))[:] = lon
        ds.createVariable("lat", "f8", ("lat",))[:] = lat
        v = ds.createVariable("landmask", "i4", ("lat", "lon"))
        v[:90, :] = 1                                  # the south: remove; the north: unwritten
    got = lonlat_mask_from_netcdf(path, np.array([10.0, 10.0]), np.array([-45.0, 45.0]))
    np.testing.assert_array_equal(got, [True, False])


def test_float32_radian_axes_and_two_size_1_leading_axes_in_a_mask(tmp_path):
    # pi/2 stored in float32 is 90.0000025 degrees in float64 (converted in the stored
    # precision it is 90); a (1, 1, lat, lon) mask is found without --mask-var, as with one
    # size-1 axis; a missing value in an axis is refused as in a cell-width file
    import netCDF4

    from sphcvt.grids.cull import lonlat_mask_from_netcdf

    lon = np.radians(np.linspace(-180.0, 180.0, 73)).astype(np.float32)
    lat = np.radians(np.linspace(-90.0, 90.0, 37)).astype(np.float32)
    path = tmp_path / "r32.nc"
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("lon", len(lon))
        ds.createDimension("lat", len(lat))
        ds.createDimension("t", 1)
        ds.createDimension("z", 1)
        a = ds.createVariable("lon", "f4", ("lon",))
        b = ds.createVariable("lat", "f4", ("lat",))
        a[:], b[:] = lon, lat
        a.units = b.units = "radians"
        v = ds.createVariable("land", "f8", ("t", "z", "lat", "lon"))
        v[:] = (np.abs(np.degrees(lat)) < 30)[None, None, :, None] * np.ones((1, 1, 37, 73))
    got = lonlat_mask_from_netcdf(path, np.array([0.0, 10.0]), np.array([0.0, 60.0]))
    np.testing.assert_array_equal(got, [True, False])
    with netCDF4.Dataset(path, "a") as ds:
        ds.variables["lat"][3] = np.ma.masked    # netCDF's default fill: missing
    with pytest.raises(InputError, match="missing values"):
        lonlat_mask_from_netcdf(path, [0.0], [0.0])


def test_mask_files_that_would_cull_the_wrong_cells_are_refused(tmp_path):
    from sphcvt.grids.cull import lonlat_mask_from_netcdf

    _mask_file(tmp_path / "xy.nc", xy_metres=True)    # BedMachine-like x/y in metres
    with pytest.raises(InputError, match="degrees"):
        lonlat_mask_from_netcdf(tmp_path / "xy.nc", [0.0], [0.0])
    _mask_file(tmp_path / "two.nc", extra_first="area")
    import netCDF4

    with netCDF4.Dataset(tmp_path / "two.nc", "a") as ds:   # two candidates, none "mask"
        ds.renameVariable("landmask", "flag")
    with pytest.raises(InputError, match="several 2-d variables"):
        lonlat_mask_from_netcdf(tmp_path / "two.nc", [0.0], [0.0])
    assert lonlat_mask_from_netcdf(tmp_path / "two.nc", [0.0], [0.0], variable="flag")[0]


def test_a_mesh_without_the_trisk_edge_connectivity_is_refused_naming_grid(tmp_path, capsys):
    """cull and region name GRID (not --mask) before any mask is built."""
    import copy

    from sphcvt.grids import write_mpas

    m = copy.deepcopy(small_mesh(2))
    del m.fields["edgesOnEdge"], m.fields["nEdgesOnEdge"]
    path = tmp_path / "bare.nc"
    write_mpas(m, path, check=False)
    assert main(["cull", str(path), "--mask", "land", "--out", str(tmp_path / "c.nc")]) == 2
    err = capsys.readouterr().err
    assert "GRID" in err and "edgesOnEdge" in err and "--mask" not in err
    assert main(["region", str(path), "--circle", "0,0,2000", "--out",
                 str(tmp_path / "r.nc")]) == 2
    err = capsys.readouterr().err
    assert "GRID" in err and "edgesOnEdge" in err


def _as_other_tools_cut(glob, sub, info, *, style):
    """A regional mesh as another tool leaves it (from sphcvt's own cut ``sub`` of ``glob``,
    whose boundary edges hold their kept cell first and that cell's half of the stencil):

    * ``"mpas-tools"``: MPAS-Tools' culler turns an edge whose first cell is removed round but
      keeps its whole original row, in place: the removed cell's edges as 0, the weights as
      they were (signs of the original orientation);
    * ``"limited-area"``: MPAS-Limited-Area leaves an edge whose first cell is gone as
      ``(0, kept)`` with the vertices as they were (its row and its entries in other rows in
      that orientation).
    """
    import copy

    out = copy.deepcopy(sub)
    f = out.fields
    emap = info["maps"]["edge"]
    flipped = np.asarray(info["maps"]["flipped"])
    sel = emap[flipped]
    sel = sel[f["cellsOnEdge"][sel, 1] < 0]   # turned round and now on the boundary
    if style == "limited-area":
        f["cellsOnEdge"][sel] = f["cellsOnEdge"][sel][:, ::-1]
        f["verticesOnEdge"][sel] = f["verticesOnEdge"][sel][:, ::-1]
        if "angleEdge" in f:
            a = f["angleEdge"][sel] + np.pi
            f["angleEdge"][sel] = np.where(a > np.pi, a - 2 * np.pi, a)
        f["weightsOnEdge"][sel] *= -1.0     # the row of an edge turned round (W is odd in e)
        holds = np.isin(f["edgesOnEdge"], sel)
        f["weightsOnEdge"][holds] *= -1.0   # and its entries in other rows
    else:
        out.attrs["source"] = "MpasCellCuller.x"   # what the culler writes
        old = np.flatnonzero(np.isin(emap, sel))
        old = old[np.argsort(emap[old])]
        row = glob["edgesOnEdge"][old]
        f["edgesOnEdge"][sel] = np.where(row >= 0, emap[np.where(row >= 0, row, 0)], -1)
        f["weightsOnEdge"][sel] = glob["weightsOnEdge"][old]
        f["nEdgesOnEdge"][sel] = glob["nEdgesOnEdge"][old]
    assert len(sel) > 10
    return out


@pytest.mark.parametrize("style", ["mpas-tools", "limited-area"])
def test_cutting_a_mesh_another_tool_cut_gives_each_boundary_edge_its_cells_stencil(mesh, style):
    # the audit of stop 32: a boundary edge's stencil was taken by position from the given
    # row, so re-cutting another tool's regional mesh put edges of the removed cell (or of
    # an unrelated cell) in it, and the checks passed; now the kept cell's edges in order,
    # the weights from the TRiSK formula on the subset (the given mesh's boundary rows are
    # its tool's), antisymmetric, with the geostrophic identity at interior vertices
    lat = np.degrees(np.arcsin(mesh.cell_xyz[:, 2] / mesh.radius))
    first, info = cull_mesh(mesh, lat < -20.0)
    given = _as_other_tools_cut(mesh, first, info, style=style)
    sub, _ = cull_mesh(given, cull_mask(given, "land"))
    f = sub.fields
    coe, eoe, neoe = f["cellsOnEdge"], f["edgesOnEdge"], f["nEdgesOnEdge"]
    eoc, nec = f["edgesOnCell"], f["nEdgesOnCell"]
    bnd = np.flatnonzero(coe[:, 1] < 0)
    assert len(bnd) > 50
    for e in bnd:
        c = coe[e, 0]
        own = list(eoc[c, :nec[c]])
        k = own.index(e)
        want = [own[(k + 1 + j) % nec[c]] for j in range(nec[c] - 1)]
        assert list(eoe[e, :neoe[e]]) == want, e
    rep = check_mesh(sub)
    assert rep["ok"], rep["errors"]
    assert rep["checks"]["boundary_stencils"]["ok"]
    if style == "mpas-tools":   # the given mesh's whole rows: a warning of `sphcvt check`
        assert check_mesh(given)["checks"]["boundary_stencils"]["value"] > 10
    V = sub.vertex_xyz / sub.radius
    psi = V[:, 2] + 0.3 * V[:, 0] * V[:, 1]
    voe = f["verticesOnEdge"]
    u = (psi[voe[:, 1]] - psi[voe[:, 0]]) / f["dvEdge"]
    circ = circulation(sub, reconstruct_tangential(sub, u))
    inner = ~f["boundaryVertex"].astype(bool) & (coe[f["edgesOnVertex"], 1] >= 0).all(axis=1)
    stencil_ok = np.array([(coe[eoe[e][eoe[e] >= 0], 1] >= 0).all() for e in range(sub.n_edges)])
    good = inner & stencil_ok[f["edgesOnVertex"]].all(axis=1)
    assert good.sum() > 50
    assert np.abs(circ[good]).max() / (np.abs(u).max() * f["dcEdge"].mean() * 3) < 1e-9


def test_a_cut_keeps_the_other_variables_of_the_file(mesh, tmp_path):
    # a static or initial file (what MPAS-Limited-Area cuts): fields on cells, edges and
    # vertices, with Time and vertical levels, xtime, unsigned and 64-bit integers, are kept
    # on the kept rows by `sphcvt cull` and `sphcvt region`; variables on the slot dimensions
    # (indices a cut would renumber) are not carried
    import netCDF4

    src = tmp_path / "static.nc"
    write_mpas(mesh, src)
    rng = np.random.default_rng(0)
    nc, ne, nv = mesh.n_cells, mesh.n_edges, mesh.n_vertices
    ter = rng.random(nc)
    u = rng.random((2, ne, 3)).astype(np.float32)
    flag = rng.integers(0, 255, nv).astype(np.uint8)
    big = np.arange(nc, dtype=np.int64) * 3
    with netCDF4.Dataset(src, "a") as ds:
        ds.createDimension("nVertLevels", 3)
        ds.createDimension("StrLen", 64)
        v = ds.createVariable("ter", "f8", ("nCells",))
        v[:] = ter
        v.units = "m"
        ds.createVariable("u", "f4", ("Time", "nEdges", "nVertLevels"))[:] = u
        ds.createVariable("flag", "i2", ("nVertices",))[:] = flag   # CDF-2: no uint8
        ds.createVariable("big", "i4", ("nCells",))[:] = big
        x = ds.createVariable("xtime", "S1", ("Time", "StrLen"))
        x._Encoding = "utf-8"     # as xarray writes it: netCDF4 would decode it to strings
        x[:] = np.array(["2000-01-01_00:00:00", "2000-01-02_00:00:00"])
        ds.createVariable("myIndex", "i4", ("nCells", "maxEdges"))[:] = 1
        lm = ds.createVariable("landmask", "i4", ("nCells",))
        lm[:] = 1
        lm.flag_values = np.array([0, 1], np.int32)
        ds.createVariable("normalVelocity", "f8", ("Time", "nEdges"))[:] = np.tile(
            mesh.fields["angleEdge"], (2, 1))
    m = read_mpas(src, carry=True)
    assert set(m.carried) == {"ter", "u", "flag", "big", "xtime", "landmask", "normalVelocity"}
    m.carried["flag"].data = flag           # as another tool holds them: uint8, int64 with
    m.carried["big"].data = big             # netCDF's default int64 fill, uint8 attributes
    m.carried["big"].data[0] = netCDF4.default_fillvals["i8"]
    m.carried["big"].attrs["_FillValue"] = np.int64(netCDF4.default_fillvals["i8"])
    m.carried["landmask"].attrs["flag_values"] = np.array([0, 1], np.uint8)
    cull = cull_mask(m, "land")
    sub, info = cull_mesh(m, cull)
    keep_c = info["maps"]["cells"]
    out = tmp_path / "cut.nc"
    write_mpas(sub, out)
    with netCDF4.Dataset(out) as ds:
        ds.set_auto_mask(False)
        np.testing.assert_array_equal(ds["ter"][:], ter[keep_c])
        assert ds["ter"].units == "m"
        want = big[keep_c].astype(np.int64)
        want[keep_c == 0] = netCDF4.default_fillvals["i4"]   # the fill, in the new type
        np.testing.assert_array_equal(ds["big"][:], want)
        assert ds["big"]._FillValue == netCDF4.default_fillvals["i4"]
        assert ds["landmask"].flag_values.dtype.kind == "i"
        assert ds["u"].shape == (2, sub.n_edges, 3) and ds["flag"].dtype == np.int16
        ds["xtime"].set_auto_chartostring(False)
        assert netCDF4.chartostring(ds["xtime"][:])[1] == "2000-01-02_00:00:00"
        assert "myIndex" not in ds.variables
        emap = info["maps"]["edge"]
        kept_e = np.flatnonzero(emap >= 0)
        # normal components (MPAS's u, normalVelocity) are negated on the edges the cut
        # turned round
        flipped = np.zeros(sub.n_edges, bool)
        flipped[emap[np.asarray(info["maps"]["flipped"], dtype=np.int64)]] = True
        assert flipped.any()
        sign = np.where(flipped, -1.0, 1.0)
        np.testing.assert_array_equal(ds["u"][:][:, emap[kept_e]],
                                      u[:, kept_e] * sign[emap[kept_e]][None, :, None])
        old = mesh.fields["angleEdge"][kept_e][np.argsort(emap[kept_e])]
        np.testing.assert_array_equal(ds["normalVelocity"][:][1], sign * old)
    # the command lines keep them too
    assert main(["cull", str(src), "--mask", "land", "--out", str(tmp_path / "c.nc"),
                 "--quiet"]) == 0
    assert main(["region", str(src), "--circle", "40,-100,3000", "--out",
                 str(tmp_path / "r.nc"), "--quiet"]) == 0
    for p in ("c.nc", "r.nc"):
        with netCDF4.Dataset(tmp_path / p) as ds:
            assert {"ter", "u", "xtime"} <= set(ds.variables)
            assert len(ds["ter"]) == len(ds.dimensions["nCells"])
