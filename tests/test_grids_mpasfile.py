"""Model-ready MPAS files: Time, boundary fields, the automatic CDF-5 switch, atmosphere/ocean
targets and their default names, byte-identical files whatever the thread count, uxarray on
culled and regional files."""

import os

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.grids import write_mpas
from sphcvt.grids.mpas import (CDF5_MIN_CELLS, _dims, choose_format, default_filename,
                               for_target, read_mpas, scale_mesh)
from sphcvt.grids.resolution import MPAS_EARTH_RADIUS

from _grids_helpers import small_mesh

netCDF4 = pytest.importorskip("netCDF4")


def _dims_for(n_cells):
    return {"nCells": n_cells, "nEdges": 3 * n_cells, "nVertices": 2 * n_cells,
            "maxEdges": 7, "maxEdges2": 14, "TWO": 2, "vertexDegree": 3}


def test_cdf5_switch_synthetic():
    assert choose_format(_dims_for(40962)) == "NETCDF3_64BIT_OFFSET"
    assert choose_format(_dims_for(CDF5_MIN_CELLS - 1)) == "NETCDF3_64BIT_OFFSET"
    assert choose_format(_dims_for(CDF5_MIN_CELLS)) == "NETCDF3_64BIT_DATA"
    # below 2M cells but a variable past CDF-2's 4 GiB: weightsOnEdge (f8, nEdges x maxEdges2)
    d = {**_dims_for(1_900_000), "nEdges": 40_000_000, "maxEdges2": 14}
    assert choose_format(d) == "NETCDF3_64BIT_DATA"
    assert choose_format(d, ["latCell", "areaCell"]) == "NETCDF3_64BIT_OFFSET"
    # MPAS-Tools' converter overflow: ~111M edges -> edgesOnEdge alone is > 4 GiB
    assert choose_format({**_dims_for(1000), "nEdges": 111_000_000},
                         ["edgesOnEdge"]) == "NETCDF3_64BIT_DATA"
    # a dimension past 2**31 - 1
    assert choose_format({**_dims_for(1000), "nVertices": 2**31}, ["latCell"]) \
        == "NETCDF3_64BIT_DATA"


def test_written_file_has_time_boundary_vertex_and_cdf2(tmp_path):
    m = small_mesh(2)
    p = tmp_path / "m.nc"
    write_mpas(m, p)
    with netCDF4.Dataset(p) as ds:
        assert ds.data_model == "NETCDF3_64BIT_OFFSET"
        assert ds.dimensions["Time"].isunlimited()
        assert (ds.variables["boundaryVertex"][:] == 0).all()
    p5 = tmp_path / "m5.nc"
    write_mpas(m, p5, format="NETCDF3_64BIT_DATA")
    with netCDF4.Dataset(p5) as ds:
        assert ds.data_model == "NETCDF3_64BIT_DATA"
    assert choose_format(_dims(m)) == "NETCDF3_64BIT_OFFSET"


def test_atmosphere_target_is_the_unit_sphere(tmp_path):
    m = small_mesh(2)
    a = for_target(m, "atmosphere")
    assert a.radius == 1.0 and a.attrs["sphere_radius"] == 1.0
    assert a["areaCell"].sum() == pytest.approx(4 * np.pi, rel=1e-12)
    np.testing.assert_allclose(a["dcEdge"], m["dcEdge"] / MPAS_EARTH_RADIUS, rtol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(a.cell_xyz, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_array_equal(a["angleEdge"], m["angleEdge"])
    # another file, another file_id (MPAS mesh spec: it identifies the file); the same one
    # however the mesh came to the unit sphere (test_grids_export: byte-identical files)
    assert a.attrs["file_id"] != m.attrs["file_id"]
    assert scale_mesh(m, 1.0).attrs["file_id"] == a.attrs["file_id"]
    assert for_target(m, "ocean").radius == MPAS_EARTH_RADIUS
    assert default_filename(a, "atmosphere") == "x1.162.grid.nc"
    assert default_filename(m, "ocean") == "base_mesh.nc"
    b = scale_mesh(a, 6371000.0)
    np.testing.assert_allclose(b["areaCell"].sum(), 4 * np.pi * 6371000.0**2, rtol=1e-12)


def test_cli_targets_default_names_and_partitions(tmp_path):
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        # exit 3: not converged in 3 evaluations, files written (sphcvt grid's convention)
        assert main(["grid", "--resolution", "2000km", "--max-evals", "3", "--target",
                     "atmosphere", "--partitions", "2,4", "--quiet"]) in (0, 3)
        assert main(["grid", "--resolution", "2000km", "--max-evals", "3", "--target",
                     "ocean", "--quiet"]) in (0, 3)
    finally:
        os.chdir(cwd)
    names = set(os.listdir(tmp_path))
    assert {"x1.162.grid.nc", "graph.info", "graph.info.part.2", "graph.info.part.4",
            "base_mesh.nc"} <= names
    with netCDF4.Dataset(tmp_path / "x1.162.grid.nc") as ds:
        assert float(ds.sphere_radius) == 1.0
    with netCDF4.Dataset(tmp_path / "base_mesh.nc") as ds:
        assert float(ds.sphere_radius) == MPAS_EARTH_RADIUS


def test_same_command_same_bytes_whatever_the_thread_count(tmp_path):
    """MPAS test suites compare meshes across machines: one and two numba threads give the
    same file, byte for byte (a variable-resolution grid: density-adapted start, variable
    density in every evaluation, METIS partition).  ``numba.set_num_threads`` switches the
    thread count of the parallel kernels in this process, as ``NUMBA_NUM_THREADS`` does for a
    new one (validation/bench_mpas_pipeline.py runs the two environments)."""
    numba = pytest.importorskip("numba")
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs NUMBA_NUM_THREADS >= 2")
    before = numba.get_num_threads()
    out = {}
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            path = tmp_path / f"rrm{threads}.nc"
            assert main(["grid", "--refine", "40,-100,1500,500,1500", "--max-evals", "6",
                         "--out", str(path), "--quiet", "--partitions", "3"]) in (0, 3)
            out[threads] = (path.read_bytes(), (tmp_path / "graph.info.part.3").read_bytes())
    finally:
        numba.set_num_threads(before)
    assert out[1] == out[2]


def test_uxarray_reads_culled_and_regional_files(tmp_path):
    ux = pytest.importorskip("uxarray")
    from sphcvt.grids.cull import cull_mask, cull_mesh
    from sphcvt.grids.region import regional_mesh
    from sphcvt.grids.regions import Circle

    m = small_mesh(3)
    for name, sub in (("culled", cull_mesh(m, cull_mask(m, "land"))[0]),
                      ("region", regional_mesh(m, Circle(0.0, 0.0, 2500.0))[0])):
        p = tmp_path / f"{name}.nc"
        write_mpas(sub, p)
        g = ux.open_grid(p)
        assert g.n_face == sub.n_cells
        areas = np.asarray(g.compute_face_areas(quadrature_rule="triangular", order=4))
        np.testing.assert_allclose(areas, sub["areaCell"] / sub.radius**2, rtol=1e-5)
        back = read_mpas(p)
        np.testing.assert_array_equal(back["cellsOnEdge"], sub["cellsOnEdge"])


def test_forced_cdf2_that_cannot_hold_the_mesh_is_refused_before_the_work(tmp_path, capsys):
    # review finding: --netcdf-format cdf2 for ~18M+ cells failed in netCDF4 (RuntimeError:
    # variable sizes violate format constraints) only after the whole SCVT
    from sphcvt.cli import main
    from sphcvt.grids.mpas import cdf2_fits

    small = {"nCells": 40962, "nEdges": 122880, "nVertices": 81920, "maxEdges": 10,
             "maxEdges2": 20, "TWO": 2, "vertexDegree": 3}
    assert cdf2_fits(small)
    big = {k: (v * 1000 if k in ("nCells", "nEdges", "nVertices") else v)
           for k, v in small.items()}
    assert not cdf2_fits(big)  # edgesOnEdge: 1.2e8 x 20 x 4 bytes > 4 GiB
    assert main(["grid", "--resolution", "4km", "--netcdf-format", "cdf2",
                 "--out", str(tmp_path / "g.nc")]) == 2
    err = capsys.readouterr().err
    assert "--netcdf-format cdf2 cannot hold" in err and not (tmp_path / "g.nc").exists()
