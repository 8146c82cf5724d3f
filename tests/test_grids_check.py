"""``sphcvt check`` on meshes no one here made (NCAR's x1/x16 grids), on an MPAS-Tools-style
float32-limited file, on culled/regional/planar meshes, and on broken meshes."""

import json
import os

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.grids import write_mpas
from sphcvt.grids.check import canonical_mesh, check_mesh, mesh_precision
from sphcvt.grids.mpas import read_mpas

from _grids_helpers import random_mesh, small_mesh

netCDF4 = pytest.importorskip("netCDF4")
DATA = os.path.join(os.path.dirname(__file__), "data")
X1 = os.path.join(DATA, "x1.2562.grid.nc")
X16 = os.path.join(DATA, "x16.2562.grid.nc")


@pytest.mark.parametrize("path", [X1, X16])
def test_ncar_grids_pass_with_convention_warnings(path):
    rep = check_mesh(path)
    assert rep["ok"], rep["errors"]
    assert rep["mesh"]["nCells"] == 2562 and rep["mesh"]["kind"] == "global sphere"
    assert rep["conventions"] == {"padding": "repeat", "verticesOnCell": "cw-start",
                                  "boundary_edges": "kept-first"}
    for w in ("padding", "verticesOnCell_convention", "longitude_range", "attributes"):
        assert w in rep["warnings"]
    # topology and the exact metrics of a double-precision file
    assert rep["precision"] == "float64" and rep["tolerance"] == 1e-9
    for name in ("edge_two_cells", "cells_across_edges", "kites_triangle", "kites_cell",
                 "trisk_antisymmetry", "area_cells", "euler"):
        assert rep["checks"][name]["ok"], name
    assert rep["mesh"]["sphere_radius"] == pytest.approx(1.0)


def test_x16_obtuse_triangles_are_a_warning():
    rep = check_mesh(X16)
    q = rep["quality"]
    assert q["obtuse_triangles"] == 3 and "obtuse_triangles" in rep["warnings"]
    assert q["polygons"]["7"] == 18  # heptagons
    # unsigned kites at the obtuse triangles: areaCell differs from the polygon there only
    c = rep["checks"]["areaCell_vs_coordinates"]
    assert c["severity"] == "warning" and 1e-3 < c["value"] < 0.1
    r = rep["resolution"]["gridSpacing_km"]
    assert r["max"] / r["min"] > 10  # the 16:1 refinement (length ratio ~ 16^(1/4)... ~ 20)


def test_canonical_mesh_fixes_ncar_conventions():
    m = read_mpas(X1)
    c, conv = canonical_mesh(m)
    f = c.fields
    used = np.arange(f["edgesOnCell"].shape[1])[None, :] < f["nEdgesOnCell"][:, None]
    assert (f["edgesOnCell"][~used] == -1).all()
    # verticesOnCell(j) is now the vertex shared by edges j and j+1
    voe = f["verticesOnEdge"]
    for cell in (0, 5, 100):
        k = f["nEdgesOnCell"][cell]
        for j in range(k):
            e0, e1 = f["edgesOnCell"][cell, j], f["edgesOnCell"][cell, (j + 1) % k]
            shared = set(voe[e0]) & set(voe[e1])
            assert f["verticesOnCell"][cell, j] in shared


def _float32_like(mesh):
    """What MPAS-Tools' converter writes: metrics rounded to float32, stored as doubles."""
    m = mesh.copy()
    for k in ("dcEdge", "dvEdge", "areaCell", "areaTriangle", "kiteAreasOnVertex",
              "weightsOnEdge", "angleEdge", "xVertex", "yVertex", "zVertex"):
        m.fields[k] = m.fields[k].astype(np.float32).astype(float)
    return m


def test_float32_limited_file_passes_with_loose_tolerance(tmp_path):
    m = _float32_like(small_mesh(3))
    path = tmp_path / "mpas_tools_like.nc"
    write_mpas(m, path, check=False)
    rep = check_mesh(path)
    assert rep["ok"], rep["errors"]
    assert rep["precision"] == "float32-limited" and rep["tolerance"] == 1e-4
    # the strict tolerance the old checker used refuses it
    assert not check_mesh(path, rtol=1e-9)["ok"]
    cls, tol, ev = mesh_precision(m)
    assert cls == "float32-limited" and max(ev.values()) > 1e-12


def test_our_meshes_pass_in_double_precision():
    for m in (small_mesh(2), random_mesh()):
        rep = check_mesh(m)
        assert rep["ok"] and rep["precision"] == "float64", rep["errors"]
    assert "obtuse_triangles" in check_mesh(random_mesh())["warnings"]


def _broken(kind):
    m = small_mesh(2).copy()
    f = m.fields
    if kind == "edgesOnCell":
        f["edgesOnCell"][3, [0, 1]] = f["edgesOnCell"][3, [1, 0]]
        return m, "cells_across_edges"
    if kind == "edge_listed_twice":
        f["edgesOnCell"][3, 0] = f["edgesOnCell"][3, 1]
        return m, "edge_two_cells"
    if kind == "cellsOnCell":
        f["cellsOnCell"][5, 0] = f["cellsOnCell"][6, 0]
        return m, "cells_across_edges"
    if kind == "orientation":
        f["cellsOnEdge"][7] = f["cellsOnEdge"][7, ::-1]
        return m, "edge_orientation"
    if kind == "range":
        f["verticesOnEdge"][0, 0] = m.n_vertices + 4
        return m, "index_ranges"
    if kind == "dcEdge":
        f["dcEdge"][11] *= 1.5
        return m, "dcEdge_vs_coordinates"
    if kind == "kites":
        f["kiteAreasOnVertex"][4, 0] *= 1.1
        return m, "kites_triangle"
    raise ValueError(kind)


@pytest.mark.parametrize("kind", ["edgesOnCell", "edge_listed_twice", "cellsOnCell",
                                  "orientation", "range", "dcEdge", "kites"])
def test_broken_meshes_fail_with_errors(kind):
    m, name = _broken(kind)
    rep = check_mesh(m)
    assert not rep["ok"] and name in rep["errors"]


def test_short_edges_of_an_earth_radius_mesh_are_not_an_error():
    # Found by the long property profile (issue 17; size_limit family, seed 18354): 20,000
    # random generators on the Earth-radius sphere have Voronoi edges ~1e-7 R long, whose
    # length recomputed from the stored coordinates carries their rounding (~1e-16 R): 1.1e-9
    # relative, above the double-precision tolerance 1e-9 -- `sphcvt check` called a correct
    # mesh broken.  Lengths are now compared beyond the coordinates' own rounding.
    import sphcvt
    from sphcvt.grids import build_mesh

    R = 6.4e6
    pts = sphcvt.uniform_random(20000, rng=np.random.default_rng(18354)) * R
    mesh = build_mesh(sphcvt.SphereVoronoi(pts, radius=R))
    dv = mesh.fields["dvEdge"]
    assert dv.min() < 1e-6 * R  # the short edges the case is about
    rep = check_mesh(mesh)
    assert rep["ok"], rep["errors"]
    # ... while a real error of the stored lengths is still found
    bad = mesh.copy()
    wrong = dv.copy()
    wrong[np.argsort(dv)[:20]] *= 1 + 1e-6  # the shortest edges, 1e-6 off
    bad.fields["dvEdge"] = wrong
    assert "dvEdge_vs_coordinates" in check_mesh(bad)["errors"]


def test_consistently_reversed_orientation_is_a_warning():
    m = small_mesh(2).copy()
    f = m.fields
    f["cellsOnEdge"] = f["cellsOnEdge"][:, ::-1].copy()
    f["verticesOnEdge"] = f["verticesOnEdge"][:, ::-1].copy()  # n and t both flip: still fine
    assert check_mesh(m)["checks"]["edge_orientation"]["ok"]
    f["verticesOnEdge"] = f["verticesOnEdge"][:, ::-1].copy()  # now every edge is reversed
    rep = check_mesh(m)
    assert rep["checks"]["edge_orientation"]["severity"] == "warning"
    assert "edge_orientation" in rep["warnings"] and "edge_orientation" not in rep["errors"]


def test_cli_exit_codes_and_json(tmp_path, capsys):
    assert main(["check", X1]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "warning" in out
    assert main(["check", X16, "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["ok"] and rep["mesh"]["nCells"] == 2562
    m, _ = _broken("edgesOnCell")
    bad = tmp_path / "bad.nc"
    write_mpas(m, bad, check=False)
    assert main(["check", str(bad)]) == 1
    assert "FAIL" in capsys.readouterr().out
    junk = tmp_path / "junk.nc"
    junk.write_text("not netcdf")
    assert main(["check", str(junk)]) == 2
    assert "check: error:" in capsys.readouterr().err
    assert main(["check", str(tmp_path / "missing.nc")]) == 2
    other = tmp_path / "other.nc"
    with netCDF4.Dataset(other, "w") as ds:
        ds.createDimension("x", 3)
        ds.createVariable("v", "f8", ("x",))[:] = [1, 2, 3]
    assert main(["check", str(other)]) == 2
    assert "is none of MPAS mesh, UGRID, SCRIP or ESMF mesh" in capsys.readouterr().err


def test_mpas_limited_area_style_boundary_edges_are_a_warning():
    """MPAS-Limited-Area keeps cellsOnEdge(1) = 0 where the first cell was cut away."""
    from sphcvt.grids.region import regional_mesh
    from sphcvt.grids.regions import Circle

    sub, info = regional_mesh(small_mesh(3), Circle(0.0, 0.0, 2000.0), layers=2)
    m = sub.copy()
    f = m.fields
    flipped = info["maps"]["edge"][info["maps"]["flipped"]]
    f["cellsOnEdge"][flipped] = f["cellsOnEdge"][flipped][:, ::-1]
    f["verticesOnEdge"][flipped] = f["verticesOnEdge"][flipped][:, ::-1]
    rep = check_mesh(m)
    assert rep["ok"], rep["errors"]
    assert "boundary_edges" in rep["warnings"]
    assert rep["conventions"]["boundary_edges"] == "first-missing"


@pytest.mark.parametrize("name, kind, summary", [
    ("outCSne8.scrip.nc", "a SCRIP grid file", "SCRIP global sphere, 384 cells, 768 edges"),
    ("quad-hexagon.ugrid.nc", "a UGRID mesh", "UGRID sphere with boundaries (regional or "
                                              "culled), 4 cells, 19 edges")])
def test_scrip_and_ugrid_files_from_other_tools(name, kind, summary, capsys):
    # real files made by other tools (uxarray's test data: TempestRemap's cubed sphere ne8 as
    # SCRIP, four MPAS hexagons as UGRID): `check` checks them as what they are (a cube's
    # 6 * 8^2 cells, V - E + F = 386 - 768 + 384 = 2), read_mpas names what they are
    path = os.path.join(DATA, name)
    assert main(["check", path]) == 0
    out = capsys.readouterr().out
    assert summary in out and "PASS" in out
    with pytest.raises(ValueError, match=kind):
        read_mpas(path)


@pytest.mark.parametrize("variables, kind", [
    ({"grid_center_lon": ("n",), "grid_corner_lon": ("n", "c")}, "a SCRIP grid file"),
    ({"grid_center_lat": ("n",), "grid_center_lon": ("n",)}, "a SCRIP grid file"),
    ({"nodeCoords": ("nodeCount", "coordDim"), "elementConn": ("elementCount", "c"),
      "numElementConn": ("elementCount",)}, "an ESMF unstructured grid file"),
    ({"xCell": ("n",)}, None)])
def test_other_grid_formats_are_named_from_any_of_their_variables(tmp_path, variables, kind):
    # ESMF's unstructured format (nodeCoords / elementConn / numElementConn) and SCRIP files
    # that carry only some of the four centre/corner variables are recognised; a lone MPAS
    # variable is just "not an MPAS mesh"
    import netCDF4

    path = tmp_path / "other.nc"
    with netCDF4.Dataset(path, "w") as ds:
        for dim, size in (("n", 4), ("c", 4), ("nodeCount", 4), ("coordDim", 2),
                          ("elementCount", 2)):
            ds.createDimension(dim, size)
        for name, dims in variables.items():
            ds.createVariable(name, "f8" if name != "elementConn" else "i4", dims)[:] = 0
    with pytest.raises(ValueError) as err:
        read_mpas(path)
    msg = str(err.value)
    if kind is None:
        assert "is not an MPAS mesh: no variable(s)" in msg
    else:
        assert "is not an MPAS mesh but " + kind in msg


def test_a_cut_of_ncars_x16_mesh_passes_as_the_mesh_does(tmp_path, capsys):
    # NCAR's x16.2562 passes `sphcvt check` with areaCell warnings (cells next to obtuse
    # triangles, unsigned kites); after a cut the boundary vertices have lost the third cell
    # that showed the triangle obtuse -- those cells keep the exemption, so cull works
    out = tmp_path / "x16_ocean.nc"
    assert main(["cull", X16, "--mask", "land", "--out", str(out)]) == 0
    rep = check_mesh(read_mpas(out))
    assert rep["ok"], rep["errors"]
    assert "areaCell_vs_coordinates" in rep["warnings"]
    # a cut mesh whose areaCell is wrong is still refused: the exemption needs the interior
    # to show the convention
    m = read_mpas(out)
    m.fields["areaCell"] = m.fields["areaCell"] * 1.05
    assert not check_mesh(m)["ok"]


def test_a_sphere_radius_that_disagrees_with_the_coordinates_is_named(tmp_path):
    # NCAR's unit-sphere x1.2562 given sphere_radius = 6371229 (or the reverse): every length
    # and area check fails; the report says why, and a refusal before writing is one line
    from sphcvt.grids import subset
    from sphcvt.grids.invariants import MeshInvariantError, check_before_write

    m = read_mpas(X1)
    m.attrs["sphere_radius"] = 6371229.0
    m.radius = 6371229.0
    rep = check_mesh(m)
    assert "sphere_radius_vs_coordinates" in rep["errors"]
    assert "disagrees with the cell centres" in rep["checks"]["sphere_radius_vs_coordinates"][
        "detail"]
    assert "sphere_radius_vs_coordinates" not in check_mesh(read_mpas(X1))["errors"]
    cut, _ = subset.subset_mesh(m, np.arange(m.n_cells) < m.n_cells // 2)
    with pytest.raises(MeshInvariantError) as err:
        check_before_write(cut, True)
    msg = str(err.value)
    assert msg.startswith("mesh checks failed: ") and "{" not in msg
    assert "sphere_radius_vs_coordinates" in msg and "tolerance" in msg
    # `sphcvt check` and the refusal before writing state a failed check in the same words
    from sphcvt.grids.check import format_report
    from sphcvt.grids.invariants import describe_failure

    cut_rep = check_mesh(cut)
    text = format_report(cut_rep)
    for name in cut_rep["errors"]:
        clause = describe_failure(name, cut_rep["checks"][name])
        assert clause in msg and clause in text


def test_index_ids_mesh_density_and_angle_edge():
    # the MPAS variables check read but did not check (audit of stop 33): 0-based IDs, a
    # zero meshDensity, an angleEdge turned by pi on one edge
    base = small_mesh(2)
    rep = check_mesh(base)
    assert rep["ok"] and rep["checks"]["angleEdge"]["ok"]
    assert rep["checks"]["angleEdge"]["value"] < 1e-12
    for name in ("indexToCellID", "indexToEdgeID", "indexToVertexID", "meshDensity"):
        assert rep["checks"][name]["ok"], name
    m = base.copy()
    m.fields["indexToCellID"] = m.fields["indexToCellID"] - 1   # 0..n-1 in the file
    rep = check_mesh(m)
    assert "indexToCellID" in rep["errors"] and "0-based" in rep["checks"]["indexToCellID"]["detail"]
    m = base.copy()
    m.fields["indexToVertexID"] = m.fields["indexToVertexID"][::-1].copy()
    rep = check_mesh(m)
    assert rep["ok"] and "indexToVertexID" in rep["warnings"]
    m = base.copy()
    m.fields["meshDensity"] = np.zeros(m.n_cells)
    assert "meshDensity" in check_mesh(m)["errors"]
    m = base.copy()
    m.fields["angleEdge"] = m.fields["angleEdge"].copy()
    m.fields["angleEdge"][5] += np.pi
    rep = check_mesh(m)
    assert rep["ok"] and "angleEdge" in rep["warnings"]
    assert rep["checks"]["angleEdge"]["value"] == pytest.approx(np.pi, abs=1e-9)


def test_angle_edge_of_ncars_grids_is_a_warning():
    # NCAR's older generator: 0.02 rad off near the poles (x1), up to 2 rad in the coarse
    # cells of x16; the files still pass
    for path, worst in ((X1, 0.0199), (X16, 2.03)):
        rep = check_mesh(path)
        assert rep["ok"] and "angleEdge" in rep["warnings"]
        assert rep["checks"]["angleEdge"]["value"] == pytest.approx(worst, abs=0.005)


def test_ugrid_rows_out_of_side_order_are_a_warning(tmp_path):
    from sphcvt.grids.check_cells import check_grid_file

    from _grids_helpers import mesh_files

    _, paths = mesh_files(tmp_path)
    rep = check_grid_file(paths["ugrid"])
    assert rep["ok"] and rep["checks"]["face_edge_order"]["ok"]
    assert rep["checks"]["face_face_order"]["ok"]
    with netCDF4.Dataset(paths["ugrid"], "a") as ds:
        for name in ("face_edge_connectivity", "face_face_connectivity"):
            v = ds[name]
            a = v[:]
            row = a[3].compressed() if np.ma.isMaskedArray(a) else a[3][a[3] >= 0]
            a[3, :len(row)] = np.roll(row, 2)   # one cell's row turned by two places
            v[:] = a
    rep = check_grid_file(paths["ugrid"])
    assert rep["ok"]
    for name in ("face_edge_order", "face_face_order"):
        assert name in rep["warnings"] and "1 cells" in rep["checks"][name]["detail"]


def test_angle_edge_of_boundary_edges_turned_as_mpas_limited_area_leaves_them(tmp_path):
    # MPAS-Limited-Area keeps the global cellsOnEdge order (the outside cell becomes 0 in
    # slot 1) and angleEdge as it was: check turns such edges round, and their angle with them
    from sphcvt.grids.region import regional_mesh
    from sphcvt.grids.regions import Circle

    mesh, _ = regional_mesh(small_mesh(3), Circle(0.0, 0.0, 3000.0))
    f = mesh.fields
    bnd = np.flatnonzero(f["cellsOnEdge"][:, 1] < 0)
    assert len(bnd)
    m = mesh.copy()
    g = m.fields
    g["cellsOnEdge"] = f["cellsOnEdge"].copy()
    g["cellsOnEdge"][bnd] = f["cellsOnEdge"][bnd][:, ::-1]
    g["verticesOnEdge"] = f["verticesOnEdge"].copy()
    g["verticesOnEdge"][bnd] = f["verticesOnEdge"][bnd][:, ::-1]
    g["angleEdge"] = f["angleEdge"].copy()
    g["angleEdge"][bnd] = np.angle(np.exp(1j * (f["angleEdge"][bnd] + np.pi)))
    rep = check_mesh(m)
    assert rep["conventions"]["boundary_edges"] == "first-missing"
    assert rep["checks"]["angleEdge"]["ok"], rep["checks"]["angleEdge"]
