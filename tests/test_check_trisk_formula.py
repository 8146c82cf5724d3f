"""``sphcvt check`` against the TRiSK formula and the edge points (helper-77's audit): the
antisymmetry W(e,e') = -W(e',e) and the geostrophic identity hold for weights negated, scaled or
zeroed; an interior stencil cut short passed; edge points off the sphere or away from their
cells' midpoint passed."""

import os

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.grids import write_mpas
from sphcvt.grids.check import check_mesh

from _grids_helpers import random_mesh, small_mesh

DATA = os.path.join(os.path.dirname(__file__), "data")
X1 = os.path.join(DATA, "x1.2562.grid.nc")
X16 = os.path.join(DATA, "x16.2562.grid.nc")


@pytest.mark.parametrize("path", [X1, X16])
def test_ncar_grids_follow_the_formula(path):
    """NCAR's grids (verticesOnCell clockwise starts, canonicalised first) agree with the
    formula to ~1e-11."""
    rep = check_mesh(path)
    assert rep["ok"]
    assert rep["checks"]["trisk_weights_formula"]["value"] < 1e-10
    assert rep["checks"]["trisk_stencils"]["value"] == 0


@pytest.mark.parametrize("mesh", [small_mesh, random_mesh], ids=["hex", "random"])
def test_our_meshes_follow_the_formula(mesh):
    rep = check_mesh(mesh())
    assert rep["ok"], rep["errors"]
    assert rep["checks"]["trisk_weights_formula"]["value"] < 1e-12


@pytest.mark.parametrize("factor", [-1.0, 0.0, 2.0, 1.01])
def test_scaled_weights_fail(factor):
    m = small_mesh(2).copy()
    m.fields["weightsOnEdge"] = m.fields["weightsOnEdge"] * factor
    rep = check_mesh(m)
    assert not rep["ok"] and "trisk_weights_formula" in rep["errors"]
    # the identity the check had relied on cannot see it
    assert rep["checks"]["trisk_antisymmetry"]["ok"]


def test_permuted_stencil_row_passes():
    """Matched by edge: a row in another order (another tool's) is the same stencil."""
    m = small_mesh(2).copy()
    f = m.fields
    f["edgesOnEdge"] = f["edgesOnEdge"].copy()
    f["weightsOnEdge"] = f["weightsOnEdge"].copy()
    k = int(f["nEdgesOnEdge"][5])
    order = np.arange(k)[::-1]
    f["edgesOnEdge"][5, :k] = f["edgesOnEdge"][5, order]
    f["weightsOnEdge"][5, :k] = f["weightsOnEdge"][5, order]
    rep = check_mesh(m)
    assert rep["checks"]["trisk_stencils"]["ok"] and rep["checks"]["trisk_weights_formula"]["ok"]


def test_interior_stencil_cut_short_fails():
    m = small_mesh(2).copy()
    f = m.fields
    for name in ("nEdgesOnEdge", "edgesOnEdge", "weightsOnEdge"):
        f[name] = f[name].copy()
    k = int(f["nEdgesOnEdge"][10])
    f["nEdgesOnEdge"][10] = k - 1
    f["edgesOnEdge"][10, k - 1] = -1
    f["weightsOnEdge"][10, k - 1] = 0.0
    rep = check_mesh(m)
    assert not rep["ok"] and "trisk_stencils" in rep["errors"]


def test_edge_points_off_the_sphere_fail(tmp_path, capsys):
    m = small_mesh(2).copy()
    f = m.fields
    for c in ("xEdge", "yEdge", "zEdge"):
        f[c] = f[c] / m.radius if m.radius != 1 else f[c] * 0.5
    rep = check_mesh(m)
    assert not rep["ok"] and "edge_points_on_sphere" in rep["errors"]
    path = tmp_path / "edges.nc"
    write_mpas(m, path, check=False)
    assert main(["check", str(path)]) == 1
    assert "edge_points_on_sphere" in capsys.readouterr().out


def test_an_edge_point_moved_along_the_sphere_is_named():
    m = small_mesh(2).copy()
    f = m.fields
    e = 10
    p = np.array([f["xEdge"][e], f["yEdge"][e], f["zEdge"][e]])
    c = f["cellsOnEdge"][e]
    toward = np.array([f["xCell"][c[1]], f["yCell"][c[1]], f["zCell"][c[1]]])
    q = p + 0.3 * (toward - p)
    q *= np.linalg.norm(p) / np.linalg.norm(q)
    for j, name in enumerate(("xEdge", "yEdge", "zEdge")):
        f[name] = f[name].copy()
        f[name][e] = q[j]
    f["latEdge"] = f["latEdge"].copy()
    f["lonEdge"] = f["lonEdge"].copy()
    f["latEdge"][e] = np.arcsin(q[2] / np.linalg.norm(q))
    f["lonEdge"][e] = np.mod(np.arctan2(q[1], q[0]), 2 * np.pi)
    rep = check_mesh(m)
    assert "edge_points_position" in rep["warnings"]
    assert rep["checks"]["edge_points_position"]["value"] == pytest.approx(0.15, rel=0.1)
