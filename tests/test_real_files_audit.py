"""Files other tools write (the real-files audit, stop 36): MeshLab's textured PLY (per-face
texture coordinates, which VTK's reader splits vertices for), ParaView's LZ4-compressed
``.vtu`` and multiblock ``.vtm``, ``mesh:~/...`` paths, MPAS meshes padded with MPAS's older
``nCells + 1`` (``sphcvt check`` passed them, ``cull`` / ``region`` refused them), and meshes
without the variables a model reads (``check`` said nothing)."""

import os

import numpy as np
import pytest

import sphcvt
from sphcvt.cli import main
from sphcvt.grids import write_mpas
from sphcvt.grids.check import check_mesh
from sphcvt.grids.mpas import read_mpas

from _grids_helpers import small_mesh
from test_surfaces_audit import icosphere

netCDF4 = pytest.importorskip("netCDF4")


def _textured_ply(path, V, F, *, binary: bool) -> None:
    """A PLY as MeshLab / VCGLIB writes a textured mesh: per-face ``texcoord`` lists (three
    corners, (u, v) each) that differ between the faces around a vertex."""
    head = ("ply\nformat {} 1.0\ncomment VCGLIB generated\nelement vertex {}\n"
            "property float x\nproperty float y\nproperty float z\nelement face {}\n"
            "property list uchar int vertex_indices\nproperty list uchar float texcoord\n"
            "end_header\n").format("binary_little_endian" if binary else "ascii", len(V), len(F))
    rng = np.random.default_rng(0)
    tex = rng.random((len(F), 6)).astype(np.float32)
    if not binary:
        body = "".join("%.9g %.9g %.9g\n" % tuple(p) for p in V.astype(np.float32))
        body += "".join("3 %d %d %d 6 %s\n" % (*t, " ".join("%.6g" % x for x in uv))
                        for t, uv in zip(F, tex))
        path.write_text(head + body)
        return
    rec = np.dtype([("n", "u1"), ("i", "<i4", 3), ("m", "u1"), ("uv", "<f4", 6)])
    faces = np.zeros(len(F), rec)
    faces["n"], faces["i"], faces["m"], faces["uv"] = 3, F, 6, tex
    path.write_bytes(head.encode() + V.astype("<f4").tobytes() + faces.tobytes())


@pytest.mark.parametrize("binary", [False, True])
def test_meshlab_textured_ply_reads_as_its_mesh(tmp_path, binary):
    V, F = icosphere(2)
    p = tmp_path / "tex.ply"
    _textured_ply(p, V, F, binary=binary)
    m = sphcvt.TriangleMesh.read(p)
    ref = sphcvt.TriangleMesh(V.astype(np.float32).astype(float), F)
    assert len(m.vertices) == len(V) and len(m.triangles) == len(F)
    assert m.euler_characteristic == 2
    assert m.area == pytest.approx(ref.area, rel=1e-12)


def test_a_truncated_textured_ply_is_still_refused(tmp_path):
    V, F = icosphere(2)
    p = tmp_path / "tex.ply"
    _textured_ply(p, V, F, binary=True)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) - 200])
    with pytest.raises(sphcvt.errors.InputError, match="could not be read"):
        sphcvt.TriangleMesh.read(p)


def test_paraview_lz4_vtu_and_multiblock_vtm(tmp_path):
    pv = pytest.importorskip("pyvista")
    s = pv.Icosphere(nsub=3)
    s.cast_to_unstructured_grid().save(tmp_path / "lz4.vtu", compression="lz4")
    pv.MultiBlock([s]).save(tmp_path / "mb.vtm")
    ref = s.area
    for name in ("lz4.vtu", "mb.vtm"):
        m = sphcvt.TriangleMesh.read(tmp_path / name)
        assert len(m.triangles) == s.n_cells
        assert m.area == pytest.approx(ref, rel=1e-6)   # float32 points in the files


def test_mesh_paths_expand_the_home_folder(tmp_path, monkeypatch):
    V, F = icosphere(1)
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    import meshio

    meshio.write_points_cells(str(home / "x.obj"), V, [("triangle", F)])
    s = sphcvt.surfaces.parse_surface("mesh:~/x.obj")
    assert len(s.triangles) == len(F)
    pts = s.sample(30, rng=0)
    np.save(tmp_path / "p.npy", pts)
    assert main(["voronoi", "--surface", "mesh:~/x.obj", str(tmp_path / "p.npy")]) == 0


# --------------------------------------------------------------------------- MPAS files
@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mpas")
    path = folder / "m.nc"
    write_mpas(small_mesh(3), path)
    return path


def _old_padding(src, dst):
    """``src`` rewritten with MPAS's older padding: nCells + 1, nEdges + 1, nVertices + 1
    (1-based) beyond nEdgesOnCell and nEdgesOnEdge."""
    import shutil

    shutil.copy(src, dst)
    with netCDF4.Dataset(dst, "a") as d:
        k = d["nEdgesOnCell"][:]
        for v, dim in {"cellsOnCell": "nCells", "edgesOnCell": "nEdges",
                       "verticesOnCell": "nVertices"}.items():
            a = d[v][:]
            cols = np.arange(a.shape[1])[None, :] >= k[:, None]
            a[cols] = len(d.dimensions[dim]) + 1
            d[v][:] = a
        a = d["edgesOnEdge"][:]
        cols = np.arange(a.shape[1])[None, :] >= d["nEdgesOnEdge"][:][:, None]
        a[cols] = len(d.dimensions["nEdges"]) + 1
        d["edgesOnEdge"][:] = a


def test_older_mpas_padding_is_read_alike_by_check_cull_and_region(mesh_file, tmp_path):
    pad = tmp_path / "pad.nc"
    _old_padding(mesh_file, pad)
    rep = check_mesh(str(pad))
    assert rep["ok"] and "padding" in rep["warnings"]
    for flags, name in [(["--mask", "land"], "cull"), (["--circle", "10,20,2500"], "region")]:
        outs = []
        for src in (mesh_file, pad):
            out = tmp_path / f"{name}-{src.stem}.nc"
            assert main([name, str(src), *flags, "--out", str(out)]) == 0
            outs.append(read_mpas(str(out)))
            assert check_mesh(str(out))["ok"]
        a, b = outs
        assert a.n_cells == b.n_cells > 0
        for v in ("cellsOnCell", "edgesOnCell", "verticesOnCell", "edgesOnEdge",
                  "weightsOnEdge", "cellsOnEdge", "xCell", "areaCell"):
            np.testing.assert_array_equal(a.fields[v], b.fields[v], err_msg=f"{name} {v}")


def test_check_warns_of_a_mesh_without_the_model_variables(mesh_file, tmp_path):
    xr = pytest.importorskip("xarray")
    assert "model_fields" not in check_mesh(str(mesh_file))["warnings"]
    out = tmp_path / "noeoe.nc"
    with xr.open_dataset(mesh_file) as ds:
        ds.drop_vars(["nEdgesOnEdge", "edgesOnEdge", "weightsOnEdge", "kiteAreasOnVertex",
                      "areaTriangle"]).to_netcdf(out)
    rep = check_mesh(str(out))
    assert rep["ok"] and "model_fields" in rep["warnings"]
    said = str(rep["checks"]["model_fields"])
    assert "edgesOnEdge" in said and "cull and region" in said
