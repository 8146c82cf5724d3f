"""Helper-77's audit of the grid products: a cut names the variables it does not keep, and the
padding warning names edgesOnEdge when that is where the stale entries are (the TRiSK formula
and edge-point checks are in test_check_trisk_formula.py)."""

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.grids import write_mpas
from sphcvt.grids.check import check_mesh
from sphcvt.grids.mpas import read_mpas

from _grids_helpers import small_mesh

netCDF4 = pytest.importorskip("netCDF4")


def _static(tmp_path):
    path = tmp_path / "static.nc"
    write_mpas(small_mesh(2), path)
    with netCDF4.Dataset(path, "a") as ds:
        n = len(ds.dimensions["nCells"])
        ds.createVariable("ter", "f8", ("nCells",))[:] = np.arange(n)
        ds.createVariable("defc_a", "f8", ("nCells", "maxEdges"))[:] = 1.0
        ds.createDimension("FIFTEEN", 15)
        ds.createVariable("deriv_two", "f8", ("nEdges", "TWO", "FIFTEEN"))[:] = 2.0
    return path


def test_reader_lists_what_it_does_not_carry(tmp_path):
    m = read_mpas(_static(tmp_path), carry=True)
    assert "ter" in m.carried
    assert m.not_carried == ("defc_a(nCells, maxEdges)", "deriv_two(nEdges, TWO, FIFTEEN)")
    assert read_mpas(_static(tmp_path)).not_carried == ()   # nothing carried, nothing listed


def test_cull_names_the_variables_it_drops(tmp_path, capsys):
    src = _static(tmp_path)
    out = tmp_path / "culled.nc"
    assert main(["cull", str(src), "--mask", "land", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "not kept" in err and "defc_a" in err and "deriv_two" in err
    with netCDF4.Dataset(out) as ds:
        assert "ter" in ds.variables and "defc_a" not in ds.variables


def test_stale_edges_on_edge_padding_is_named():
    m = small_mesh(2).copy()
    f = m.fields
    for name in ("nEdgesOnEdge",):
        f[name] = f[name].copy()
    f["nEdgesOnEdge"][10] -= 1   # the dropped entry stays in the padding
    rep = check_mesh(m)
    assert "nEdgesOnEdge" in rep["checks"]["padding"]["detail"]
    assert "trisk_stencils" in rep["errors"]
