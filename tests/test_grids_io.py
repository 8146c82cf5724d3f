"""MPAS / SCRIP / UGRID files read back by real readers: uxarray.open_grid, netCDF4, xarray.

uxarray computes face areas itself (quadrature on the faces it reads), so comparing them with
our exact areas checks the coordinates and the connectivity of every face."""

import numpy as np
import pytest

from sphcvt.grids import check_invariants, read_mpas, write_mpas, write_scrip, write_ugrid
from sphcvt.grids.invariants import MeshInvariantError

from _grids_helpers import R, mesh_files, small_mesh

netCDF4 = pytest.importorskip("netCDF4")
xr = pytest.importorskip("xarray")
ux = pytest.importorskip("uxarray")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return mesh_files(tmp_path_factory.mktemp("grids"))


def _uxarray_areas(grid):
    # uxarray's own geometric areas (unit sphere), high-order quadrature
    return np.asarray(grid.compute_face_areas(quadrature_rule="triangular", order=10))


@pytest.mark.parametrize("kind", ["mpas", "scrip", "ugrid"])
def test_uxarray_face_areas_match(files, kind):
    m, paths = files
    g = ux.open_grid(paths[kind])
    assert g.n_face == m.n_cells and g.n_node == m.n_vertices
    areas = _uxarray_areas(g)
    np.testing.assert_allclose(areas, m["areaCell"] / R**2, rtol=1e-6)
    assert areas.sum() == pytest.approx(4 * np.pi, rel=1e-6)


@pytest.mark.parametrize("kind", ["mpas", "ugrid"])
def test_uxarray_connectivity_matches(files, kind):
    m, paths = files
    g = ux.open_grid(paths[kind])
    fnc = np.asarray(g.face_node_connectivity.values)
    voc = m["verticesOnCell"]
    used = np.arange(voc.shape[1])[None, :] < m["nEdgesOnCell"][:, None]
    np.testing.assert_array_equal(fnc[used], voc[used])
    assert (fnc[~used] < 0).all()  # uxarray's fill value
    efc = np.asarray(g.edge_face_connectivity.values)
    np.testing.assert_array_equal(np.sort(efc, axis=1), np.sort(m["cellsOnEdge"], axis=1))
    np.testing.assert_allclose(np.asarray(g.node_lat.values), np.degrees(m["latVertex"]),
                               atol=1e-10)


def test_uxarray_scrip_corners_are_our_vertices(files):
    m, paths = files
    g = ux.open_grid(paths["scrip"])
    fnc = np.asarray(g.face_node_connectivity.values)
    lat = np.asarray(g.node_lat.values)
    lon = np.asarray(g.node_lon.values)
    voc = m["verticesOnCell"]
    k = m["nEdgesOnCell"]
    for c in (0, 1, 50, 161):
        ours = np.stack([np.degrees(m["latVertex"][voc[c, :k[c]]]),
                         np.degrees(m["lonVertex"][voc[c, :k[c]]])], 1)
        theirs = np.stack([lat[fnc[c, :k[c]]], lon[fnc[c, :k[c]]] % 360.0], 1)
        np.testing.assert_allclose(theirs, ours, atol=1e-9)


def test_uxarray_dual_is_the_delaunay_triangulation(files):
    m, paths = files
    g = ux.open_grid(paths["mpas"], use_dual=True)
    assert g.n_face == m.n_vertices and g.n_node == m.n_cells
    np.testing.assert_allclose(_uxarray_areas(g), m["areaTriangle"] / R**2, rtol=1e-6)


def test_mpas_file_netcdf4_raw(files):
    m, paths = files
    with netCDF4.Dataset(paths["mpas"]) as ds:
        ds.set_auto_mask(False)
        assert ds.on_a_sphere == "YES" and ds.is_periodic == "NO"
        assert ds.mesh_spec == "1.0" and float(ds.sphere_radius) == R
        assert "sphcvt" in ds.history
        dims = {k: len(v) for k, v in ds.dimensions.items()}
        assert dims == {"nCells": 162, "nEdges": 480, "nVertices": 320, "maxEdges": 6,
                        "maxEdges2": 12, "TWO": 2, "vertexDegree": 3, "Time": 0}
        assert ds.dimensions["Time"].isunlimited()  # as MPAS-Tools' converter and NCAR
        for name, var in ds.variables.items():
            assert getattr(var, "units", None) is not None, name
        voc = ds.variables["verticesOnCell"][:]
        n = ds.variables["nEdgesOnCell"][:]
        used = np.arange(6)[None, :] < n[:, None]
        assert voc[used].min() == 1 and voc[used].max() == 320  # 1-based
        assert (voc[~used] == 0).all()  # MPAS padding
        np.testing.assert_array_equal(ds.variables["indexToCellID"][:], np.arange(1, 163))
        assert ds.variables["areaCell"].units == "m^2"
        assert ds.variables["latCell"].units == "radians"
        eoe = ds.variables["edgesOnEdge"][:]
        neoe = ds.variables["nEdgesOnEdge"][:]
        used2 = np.arange(12)[None, :] < neoe[:, None]
        assert eoe[used2].min() >= 1 and (eoe[~used2] == 0).all()


def test_mpas_file_roundtrip_invariants(files):
    m, paths = files
    back = read_mpas(paths["mpas"])
    assert check_invariants(back)["all_ok"]
    for name in ("cellsOnEdge", "edgesOnCell", "weightsOnEdge", "kiteAreasOnVertex",
                 "angleEdge", "meshDensity", "cellQuality"):
        np.testing.assert_array_equal(back[name], m[name])


def test_xarray_reads_all_three(files):
    m, paths = files
    with xr.open_dataset(paths["mpas"]) as ds:
        assert ds.sizes["nCells"] == 162
        np.testing.assert_allclose(ds["areaCell"].values, m["areaCell"])
    with xr.open_dataset(paths["scrip"]) as ds:
        assert ds["grid_area"].attrs["units"] == "radians^2"
        assert float(ds["grid_area"].sum()) == pytest.approx(4 * np.pi, rel=1e-12)
        assert int(ds["grid_dims"].values[0]) == 162 and (ds["grid_imask"].values == 1).all()
        corners = ds["grid_corner_lat"].values
        assert corners.shape == (162, 6)
        pent = np.flatnonzero(m["nEdgesOnCell"] == 5)[0]
        assert corners[pent, 5] == corners[pent, 4]  # SCRIP: repeat the last corner
    with xr.open_dataset(paths["ugrid"], mask_and_scale=False) as ds:
        topo = ds["mesh"].attrs
        assert topo["cf_role"] == "mesh_topology" and int(topo["topology_dimension"]) == 2
        fnc = ds["face_node_connectivity"]
        assert int(fnc.attrs["_FillValue"]) == -1 and int(fnc.attrs["start_index"]) == 0
        pent = np.flatnonzero(m["nEdgesOnCell"] == 5)[0]
        assert fnc.values[pent, 5] == -1
        for name in ds.variables:
            assert "units" in ds[name].attrs, name


def test_writers_refuse_broken_mesh(tmp_path):
    import copy

    m = copy.deepcopy(small_mesh(2))
    m.fields["areaCell"] = m.fields["areaCell"] * 1.01
    for writer in (write_mpas, write_scrip, write_ugrid):
        path = tmp_path / f"{writer.__name__}.nc"
        with pytest.raises(MeshInvariantError):
            writer(m, path)
        assert not path.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left behind


def test_index_arrays_written_back_as_floats_with_nan_padding_read_as_the_integers(tmp_path):
    # xarray decodes an integer variable with a _FillValue to floats with NaN and writes it
    # back so: read as padding (cull and region once crashed on INT_MAX indices); a
    # fractional index is refused naming the variable
    import netCDF4

    from sphcvt.errors import InputError
    from sphcvt.grids.mpas import FIELDS

    m = small_mesh(2)
    src = tmp_path / "m.nc"
    write_mpas(m, src)
    ref = read_mpas(src)
    dst = tmp_path / "xr.nc"
    with netCDF4.Dataset(src) as a, netCDF4.Dataset(dst, "w", format="NETCDF4") as b:
        b.setncatts({k: a.getncattr(k) for k in a.ncattrs()})
        for d, dim in a.dimensions.items():
            b.createDimension(d, None if dim.isunlimited() else len(dim))
        for name, v in a.variables.items():
            index = name in FIELDS and FIELDS[name][1] == "index"
            if index:
                w = b.createVariable(name, "f8", v.dimensions, fill_value=np.nan)
                x = np.asarray(v[:], dtype=float)
                w[:] = np.where(x == 0, np.nan, x)
            else:
                w = b.createVariable(name, v.dtype, v.dimensions)
                w[:] = v[:]
    got = read_mpas(dst)
    for name in ("cellsOnCell", "edgesOnCell", "verticesOnCell", "edgesOnEdge",
                 "cellsOnVertex", "cellsOnEdge"):
        np.testing.assert_array_equal(got.fields[name], ref.fields[name])
    with netCDF4.Dataset(dst, "a") as b:
        b["cellsOnCell"][0, 0] = 1.5
    with pytest.raises(InputError, match="cellsOnCell.*whole numbers"):
        read_mpas(dst)


def test_meshes_other_tools_made_are_written_back_with_the_attributes_mpas_requires(tmp_path):
    # NCAR's x1 grid (indices padded by repetition, no sphere_radius): written as MPAS, SCRIP
    # and UGRID after the checks `sphcvt check` runs on files (the strict invariants of a mesh
    # built here refused it: 20,520 "out-of-range" indices); the MPAS file carries
    # on_a_sphere, sphere_radius, is_periodic and mesh_spec; for the ocean a unit-sphere
    # mesh is scaled to metres
    import os

    import netCDF4

    from sphcvt.grids.mpas import for_target
    from sphcvt.grids.resolution import MPAS_EARTH_RADIUS

    src = os.path.join(os.path.dirname(__file__), "data", "x1.2562.grid.nc")
    m = read_mpas(src)
    assert m.read_from == src and m.copy().read_from == src
    write_mpas(m, tmp_path / "a.nc")
    write_scrip(m, tmp_path / "s.nc")
    write_ugrid(m, tmp_path / "u.nc")
    with netCDF4.Dataset(tmp_path / "a.nc") as ds:
        assert ds.on_a_sphere == "YES" and ds.is_periodic == "NO"
        assert float(ds.sphere_radius) == pytest.approx(m.radius) and ds.mesh_spec
    ocean = for_target(m, "ocean")
    assert ocean.radius == MPAS_EARTH_RADIUS == 6371229.0
    np.testing.assert_allclose(ocean.fields["dcEdge"], m.fields["dcEdge"] * MPAS_EARTH_RADIUS
                               / m.radius, rtol=1e-15)
    assert for_target(ocean, "ocean") is ocean     # a mesh in metres is left as it is


def test_planar_meshes_are_refused_by_the_lonlat_formats_and_masks(tmp_path):
    from sphcvt.errors import InputError
    from sphcvt.grids.cull import cull_mask
    from sphcvt.grids.planar import planar_hex_mesh

    m = planar_hex_mesh(6, 6, 1000.0)
    for w in (write_scrip, write_ugrid):
        with pytest.raises(InputError, match="planar mesh"):
            w(m, tmp_path / "x.nc")
    for mask in ("land", "ocean", "coast.geojson"):
        with pytest.raises(InputError, match="longitude and latitude"):
            cull_mask(m, mask)
    m.fields["cullCell"] = (np.arange(m.n_cells) < 5).astype(np.int32)
    assert cull_mask(m, "cullCell").sum() == 5


def test_scrip_and_ugrid_name_the_variables_a_mesh_lacks(tmp_path):
    from sphcvt.errors import InputError

    m = small_mesh(2).copy()
    del m.fields["latVertex"]
    for w in (write_scrip, write_ugrid):
        with pytest.raises(InputError, match="latVertex"):
            w(m, tmp_path / "x.nc", check=False)
