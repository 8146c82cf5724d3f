"""Planar MPAS meshes: MPAS-Tools' hexagonal layout (periodic or not), periodic planar SCVTs,
written by the same writer and passing ``sphcvt check``."""

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.errors import InputError
from sphcvt.grids import write_mpas
from sphcvt.grids.check import check_mesh
from sphcvt.grids.invariants import circulation, reconstruct_tangential
from sphcvt.grids.mpas import read_mpas
from sphcvt.grids.planar import hex_generators, periodic_planar_mesh, planar_hex_mesh, planar_scvt

netCDF4 = pytest.importorskip("netCDF4")
SQ3 = np.sqrt(3.0)


def test_doubly_periodic_hex_is_regular():
    nx, ny, dc = 8, 6, 1000.0
    m = planar_hex_mesh(nx, ny, dc)
    f = m.fields
    n = nx * ny
    assert (m.n_cells, m.n_edges, m.n_vertices) == (n, 3 * n, 2 * n)
    assert m.attrs["is_periodic"] == "YES" and m.attrs["on_a_sphere"] == "NO"
    assert m.attrs["x_period"] == nx * dc and m.attrs["y_period"] == pytest.approx(ny * dc * SQ3 / 2)
    np.testing.assert_allclose(f["dcEdge"], dc, rtol=1e-12)
    np.testing.assert_allclose(f["dvEdge"], dc / SQ3, rtol=1e-12)
    np.testing.assert_allclose(f["areaCell"], SQ3 / 2 * dc**2, rtol=1e-12)
    np.testing.assert_allclose(f["areaTriangle"], SQ3 / 4 * dc**2, rtol=1e-12)
    np.testing.assert_allclose(f["kiteAreasOnVertex"], SQ3 / 12 * dc**2, rtol=1e-12)
    assert (f["nEdgesOnCell"] == 6).all() and (f["nEdgesOnEdge"] == 10).all()
    # MPAS-Tools' hex weights: (1/sqrt 3) {1/3, 1/6, 0, 1/6, 1/3} in magnitude per half
    w = np.sort(np.abs(f["weightsOnEdge"][:, :5]), axis=1)
    np.testing.assert_allclose(w, np.tile([0, 1 / 6, 1 / 6, 1 / 3, 1 / 3], (m.n_edges, 1)) / SQ3,
                               atol=1e-12)
    # the cell centres are MPAS-Tools' (row-major, staggered rows)
    np.testing.assert_allclose(np.stack([f["xCell"], f["yCell"]], 1), hex_generators(nx, ny, dc))
    # angleEdge: 0, 60 or 120 degrees (mod 180) on a hex mesh
    a = np.degrees(f["angleEdge"]) % 180.0
    assert np.allclose(np.minimum(np.abs(a[:, None] - [0, 60, 120, 180]), 1e9).min(axis=1), 0,
                       atol=1e-9)
    rep = check_mesh(m)
    assert rep["ok"] and not rep["warnings"], (rep["errors"], rep["warnings"])
    assert rep["checks"]["euler"]["value"] == 0  # a torus


def test_trisk_geostrophic_on_the_plane():
    m = planar_hex_mesh(8, 8, 500.0)
    f = m.fields
    xv, yv = f["xVertex"], f["yVertex"]
    lx, ly = m.attrs["x_period"], m.attrs["y_period"]
    psi = np.sin(2 * np.pi * xv / lx) * np.cos(2 * np.pi * yv / ly)
    voe = f["verticesOnEdge"]
    u = (psi[voe[:, 1]] - psi[voe[:, 0]]) / f["dvEdge"]
    circ = circulation(m, reconstruct_tangential(m, u))
    assert np.abs(circ).max() < 1e-9 * np.abs(u).max() * 500.0


@pytest.mark.parametrize("px,py", [(True, False), (False, True), (False, False)])
def test_nonperiodic_hex_is_culled_like_mpas_tools(px, py):
    nx, ny = 6, 8
    m = planar_hex_mesh(nx, ny, 2000.0, periodic_x=px, periodic_y=py)
    assert m.n_cells == nx * ny
    assert m.attrs["is_periodic"] == ("YES" if px or py else "NO")
    assert (m.attrs["x_period"] > 0) == px and (m.attrs["y_period"] > 0) == py
    f = m.fields
    assert (f["cellsOnEdge"][:, 1] < 0).any() and f["boundaryVertex"].any()
    rep = check_mesh(m)
    assert rep["ok"], rep["errors"]


def test_planar_file_roundtrip_and_cli(tmp_path, capsys):
    m = planar_hex_mesh(6, 6, 1000.0, periodic_y=False)
    p = tmp_path / "hex.nc"
    write_mpas(m, p)
    with netCDF4.Dataset(p) as ds:
        assert ds.on_a_sphere == "NO" and float(ds.sphere_radius) == 0.0
        assert ds.is_periodic == "YES" and float(ds.x_period) == 6000.0
        assert float(ds.y_period) == 0.0 and ds.dimensions["Time"].isunlimited()
    back = read_mpas(p)
    assert back.radius == 0.0 and not back.on_sphere
    assert check_mesh(p)["ok"]
    out = tmp_path / "planar.nc"
    assert main(["grid", "--planar-hex", "10,8,5000", "--periodic", "x", "--out", str(out),
                 "--quiet"]) == 0
    assert main(["check", str(out)]) == 0
    capsys.readouterr()
    assert main(["grid", "--planar-hex", "10,7,5000", "--out", str(out)]) == 2
    assert "--planar-hex" in capsys.readouterr().err
    assert main(["grid", "--planar-hex", "10,8", "--out", str(out)]) == 2
    assert main(["grid", "--planar-hex", "10,8,100", "--periodic", "z", "--out", str(out)]) == 2
    assert "--periodic" in capsys.readouterr().err


def test_planar_scvt_with_a_density():
    lx, ly = 1.0e6, 6.0e5

    def rho(x, y):
        return 1.0 + 15.0 * np.exp(-((x - 5e5) ** 2 + (y - 3e5) ** 2) / (1.2e5) ** 2)

    m, rep = planar_scvt(300, lx, ly, density=rho, iterations=40, rng=1)
    assert check_mesh(m)["ok"]
    f = m.fields
    np.testing.assert_allclose(f["areaCell"].sum(), lx * ly, rtol=1e-12)
    r = np.hypot(f["xCell"] - 5e5, f["yCell"] - 3e5)
    # SCVT: cell size ~ rho^(-1/2) in the plane: cells near the peak are much smaller
    assert np.median(f["areaCell"][r < 8e4]) < 0.3 * np.median(f["areaCell"][r > 3e5])
    assert rep["max_move_relative"] < 0.1


def test_periodic_planar_mesh_rejects_bad_input():
    with pytest.raises(InputError):
        periodic_planar_mesh(np.zeros((2, 2)), 1.0, 1.0)
    with pytest.raises(InputError, match="even"):
        planar_hex_mesh(6, 5, 1.0)
