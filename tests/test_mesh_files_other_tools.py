"""Mesh files as other tools write them (helper-57's audit of the readers): OFF count lines
with comments or without the edge count, legacy VTK unstructured grids with point data,
truncated files refused rather than read in part, binary STL headers with a wrong count,
upper-case ASCII STL, facets with a repeated corner dropped, polygons that cross themselves
refused, unreferenced NaN vertices dropped."""

from __future__ import annotations

import struct
import subprocess
import sys

import numpy as np
import pytest

import sphcvt
from sphcvt.errors import InputError
from sphcvt.surfaces._mesh_io import read_vtk_legacy

TETRA_AREA = 1.5 + np.sqrt(3) / 2  # the corner tetrahedron (0, e_x, e_y, e_z)


@pytest.mark.parametrize("counts", ["4 4 6  # counts", "4  4  6", "4\t4\t6", "4 4"])
def test_off_count_lines_meshio_refuses(tmp_path, counts):
    p = tmp_path / "t.off"
    p.write_text(f"OFF\n{counts}\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n"
                 "3 1 2 3\n")
    m = sphcvt.TriangleMesh.read(p)
    assert len(m.triangles) == 4 and m.area == pytest.approx(TETRA_AREA, rel=1e-14)


def _sphere_vtk(tmp_path, *, binary: bool, normals: bool = True):
    pv = pytest.importorskip("pyvista")
    s = pv.Sphere(theta_resolution=12, phi_resolution=8)
    ug = s.cast_to_unstructured_grid()
    if not normals:
        ug.point_data.clear()
    ug.cell_data["id"] = np.arange(ug.n_cells)
    p = tmp_path / ("ug_bin.vtk" if binary else "ug.vtk")
    ug.save(p, binary=binary)
    return p, s


@pytest.mark.parametrize("binary", [False, True])
def test_legacy_vtk_unstructured_grid_with_point_data(tmp_path, binary):
    # pyvista / ParaView write NORMALS and integer cell data, which meshio refuses
    p, s = _sphere_vtk(tmp_path, binary=binary)
    m = sphcvt.TriangleMesh.read(p)
    assert len(m.triangles) == s.n_cells
    assert m.area == pytest.approx(s.area, rel=1e-6)   # float32 points


def test_legacy_vtk_polydata_and_strips_read_strictly(tmp_path):
    # a square as two triangle strips and a polygon, ASCII, in the classic cell lists
    p = tmp_path / "strip.vtk"
    p.write_text("# vtk DataFile Version 3.0\nsquare\nASCII\nDATASET POLYDATA\n"
                 "POINTS 6 float\n0 0 0 1 0 0 0 1 0 1 1 0 2 0 0 2 1 0\n"
                 "TRIANGLE_STRIPS 1 5\n4 0 1 2 3\nPOLYGONS 1 5\n4 1 4 5 3\n"
                 "POINT_DATA 6\nSCALARS s float 1\nLOOKUP_TABLE default\n0 1 2 3 4 5\n")
    pts, blocks, kinds = read_vtk_legacy(str(p))
    m = sphcvt.TriangleMesh.read(p)
    assert m.area == pytest.approx(2.0, rel=1e-15) and len(m.triangles) == 4
    assert "triangle_strips" in kinds and "polygons" in kinds


@pytest.mark.parametrize("binary", [False, True])
def test_truncated_legacy_vtk_is_refused(tmp_path, binary):
    # VTK's own reader fills what is missing with zeros and reports nothing
    p, _ = _sphere_vtk(tmp_path, binary=binary, normals=False)
    raw = p.read_bytes()
    cut = raw.find(b"CELL_TYPES")
    q = tmp_path / "cut.vtk"
    q.write_bytes(raw[:cut // 2])      # inside the POINTS or CELLS
    with pytest.raises(InputError, match="cut.vtk.*truncated"):
        sphcvt.TriangleMesh.read(q)


def test_truncated_binary_ply_is_refused(tmp_path):
    pv = pytest.importorskip("pyvista")
    p = tmp_path / "s.ply"
    pv.Sphere().save(p)
    raw = p.read_bytes()
    q = tmp_path / "cut.ply"
    q.write_bytes(raw[:len(raw) - 13 * 100])   # 100 faces of 13 bytes short
    # it had been read as 1580 of its 1680 faces, in silence
    with pytest.raises(InputError, match=r"cut\.ply.*truncated.*1680 faces.*1580"):
        sphcvt.TriangleMesh.read(q)
    assert len(sphcvt.TriangleMesh.read(p).triangles) == 1680


def _binary_stl(tris: np.ndarray, count: int) -> bytes:
    out = bytearray(b"solid binary but not ASCII".ljust(80, b" "))
    out += struct.pack("<I", count)
    for t in tris:
        out += struct.pack("<3f", 0, 0, 0) + t.astype("<f4").tobytes() + b"\0\0"
    return bytes(out)


def _tetra_soup() -> np.ndarray:
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    return V[[[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]]


@pytest.mark.parametrize("count", [0, 7])
def test_binary_stl_with_a_wrong_count_in_its_header(tmp_path, count):
    p = tmp_path / "b.stl"
    p.write_bytes(_binary_stl(_tetra_soup(), count))
    with pytest.warns(UserWarning, match="header says %d triangles, its size holds 4" % count):
        m = sphcvt.TriangleMesh.read(p)
    assert len(m.triangles) == 4 and m.area == pytest.approx(TETRA_AREA, rel=1e-6)


def test_truncated_binary_stl_is_refused(tmp_path):
    p = tmp_path / "b.stl"
    p.write_bytes(_binary_stl(_tetra_soup(), 4)[:-20])
    with pytest.raises(InputError, match="header says 4 triangles.*truncated"):
        sphcvt.TriangleMesh.read(p)


def test_ascii_stl_in_upper_case_and_a_facet_with_a_repeated_corner(tmp_path):
    facets = "".join(
        "FACET NORMAL 0 0 0\nOUTER LOOP\n" + "".join(f"VERTEX {x:g} {y:g} {z:g}\n"
                                                      for x, y, z in t) + "ENDLOOP\nENDFACET\n"
        for t in _tetra_soup())
    # CAD exports hold facets with two equal corners: dropped, as the reader's docs say
    facets += "facet normal 0 0 0\nouter loop\nvertex 0 0 0\nvertex 0 0 0\nvertex 1 0 0\n" \
              "endloop\nendfacet\n"
    p = tmp_path / "up.stl"
    p.write_text(f"SOLID x\n{facets}ENDSOLID x\n")
    m = sphcvt.TriangleMesh.read(p)
    assert len(m.triangles) == 4 and m.area == pytest.approx(TETRA_AREA, rel=1e-6)


@pytest.mark.parametrize("corners, face", [
    ("0 0 0|3 0 0|3 1 0|0 2 0", "1 3 2 4"),          # a bow tie: two sides cross
    ("0 0 0|1 0 0|1 1 0|0 1 0", "1 3 2 4"),          # a symmetric one: no vector area
    ("0 0 0|1 0 0|2 1 0|1 2 0|0 1 0", "1 3 5 2 4"),  # a pentagram
])
def test_polygons_that_cross_themselves_are_refused(tmp_path, corners, face):
    p = tmp_path / "x.obj"
    p.write_text("".join(f"v {c}\n" for c in corners.split("|")) + f"f {face}\n")
    # they had become overlapping triangles (area 4.5 for the first, 1 for the second)
    with pytest.raises(InputError, match="not a simple polygon"):
        sphcvt.TriangleMesh.read(p)


def test_simple_polygons_still_read(tmp_path):
    # an L-shaped hexagon (concave, ear-clipped) and a convex quad beside it
    p = tmp_path / "l.obj"
    p.write_text("v 0 0 0\nv 2 0 0\nv 2 1 0\nv 1 1 0\nv 1 2 0\nv 0 2 0\nv 3 0 0\nv 3 1 0\n"
                 "f 1 2 3 4 5 6\nf 2 7 8 3\n")
    assert sphcvt.TriangleMesh.read(p).area == pytest.approx(4.0, rel=1e-15)


def test_an_unreferenced_nan_vertex_is_dropped(tmp_path):
    p = tmp_path / "un.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv nan nan nan\nv 0 1 0\nf 1 2 4\n")
    m = sphcvt.TriangleMesh.read(p)
    assert len(m.vertices) == 3 and m.area == pytest.approx(0.5, rel=1e-15)
    assert m.info["dropped_vertices"] == 1
    # the same through the constructor; a NaN a triangle uses is still refused
    V = np.array([[0, 0, 0], [1, 0, 0], [np.nan] * 3, [0, 1, 0]])
    assert sphcvt.TriangleMesh(V, [[0, 1, 3]]).area == pytest.approx(0.5, rel=1e-15)
    with pytest.raises(InputError, match="NaN"):
        sphcvt.TriangleMesh(V, [[0, 1, 2]])


def test_a_closed_output_pipe_ends_quietly(tmp_path):
    # `sphcvt ... | head` had printed "error: Broken pipe" and exited 1 or 2
    import os

    from sphcvt.sphere.pointsets import fibonacci

    pts = tmp_path / "p.npy"
    np.save(pts, fibonacci(50))
    r, w = os.pipe()
    os.close(r)
    proc = subprocess.run([sys.executable, "-m", "sphcvt", "voronoi", str(pts), "--json"],
                          stdout=w, stderr=subprocess.PIPE, text=True, timeout=120)
    os.close(w)
    assert proc.returncode == 141, proc.stderr
    assert "Broken pipe" not in proc.stderr and "Traceback" not in proc.stderr


# ---------------------------------------------------------------- helper-62's review
def test_legacy_vtk_the_strict_reader_does_not_read_goes_to_vtk(tmp_path):
    # a string FIELD array (and VTK 9's METADATA component names): read by VTK, as before
    pv = pytest.importorskip("pyvista")
    s = pv.Sphere(theta_resolution=8, phi_resolution=6)
    s.field_data["name"] = ["hello"]
    for binary in (False, True):
        p = tmp_path / f"f{binary}.vtk"
        s.save(p, binary=binary)
        m = sphcvt.TriangleMesh.read(p)
        assert len(m.triangles) == s.n_cells


def test_legacy_vtk_metadata_in_a_binary_file(tmp_path):
    pv = pytest.importorskip("pyvista")
    s = pv.Sphere(theta_resolution=8, phi_resolution=6)
    s.points = s.points.astype(np.float64)
    arr = s.GetPoints().GetData()
    for c, name in enumerate("XYZ"):
        arr.SetComponentName(c, name)
    p = tmp_path / "meta.vtk"
    s.save(p, binary=True)
    assert b"METADATA" in p.read_bytes()
    pts, blocks, _ = read_vtk_legacy(str(p))   # the strict reader itself skips it
    assert len(pts) == s.n_points and sum(len(b) for b in blocks) == s.n_cells


def test_a_ply_face_of_two_corners_is_not_truncation(tmp_path):
    V = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)]
    F = [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3), (3, 4)]
    p = tmp_path / "two.ply"
    p.write_text("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
                 "property float z\nelement face 5\nproperty list uchar int vertex_indices\n"
                 "end_header\n" + "".join(" ".join(map(str, v)) + "\n" for v in V)
                 + "".join(f"{len(f)} " + " ".join(map(str, f)) + "\n" for f in F))
    m = sphcvt.TriangleMesh.read(p)
    assert len(m.triangles) == 4 and m.area == pytest.approx(TETRA_AREA, rel=1e-6)


def test_a_sliver_polygon_with_corners_on_a_line_is_not_refused(tmp_path):
    # CAD exports hold such faces; the same face as a triangle was accepted already
    from sphcvt.surfaces._mesh_io import triangulate_polygons

    P = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0.5, 0, 0)], float)
    T = triangulate_polygons([np.array([[0, 4, 1, 4]])], P)
    assert len(T) <= 2
    # a convex polygon of many corners passes in O(k) (a 16,000-gon: 0.1 s, 36 MB)
    k = 16_000
    t = np.linspace(0, 2 * np.pi, k, endpoint=False)
    C = np.c_[np.cos(t), np.sin(t), np.zeros(k)]
    assert len(triangulate_polygons([np.arange(k)[None]], C)) == k - 2
    # a star of many corners that crosses itself is still found
    star = np.c_[np.cos(3 * t[::50]), np.sin(3 * t[::50]), np.zeros(len(t[::50]))]
    with pytest.raises(InputError, match="crosses itself"):
        triangulate_polygons([np.arange(len(star))[None]], star)


def test_stl_with_a_latin1_name_a_bom_or_trailing_bytes(tmp_path):
    body = "".join("facet normal 0 0 0\nouter loop\n" + "".join(
        f"vertex {x:g} {y:g} {z:g}\n" for x, y, z in t) + "endloop\nendfacet\n"
        for t in _tetra_soup())
    p = tmp_path / "latin.stl"
    p.write_bytes(b"\xef\xbb\xbfsolid Fl\xe4che\n" + body.encode() + b"endsolid\n")
    m = sphcvt.TriangleMesh.read(p)
    assert len(m.triangles) == 4
    q = tmp_path / "tail.stl"
    q.write_bytes(_binary_stl(_tetra_soup(), 4) + b"\n")
    with pytest.warns(UserWarning, match="1 bytes after its 4 triangles"):
        assert len(sphcvt.TriangleMesh.read(q).triangles) == 4


def test_a_ragged_points_table_is_named_without_numpys_advice(tmp_path):
    p = tmp_path / "ragged.txt"
    p.write_text("1 0 0\n0 1 0 5\n0 0 1\n")
    r = subprocess.run([sys.executable, "-m", "sphcvt", "voronoi", str(p)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2
    assert "columns changed from 3 to 4 at row 2" in r.stderr and "usecols" not in r.stderr


def test_the_off_surface_advice_on_the_command_line_names_the_flag(tmp_path):
    p = tmp_path / "p.npy"
    np.save(p, np.zeros((1, 3)))
    r = subprocess.run([sys.executable, "-m", "sphcvt", "voronoi", "--surface", "torus", str(p)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "pass --normalize to project them" in r.stderr
    assert "normalize=True" not in r.stderr


def test_a_folder_given_as_a_mesh_is_named(tmp_path):
    d = tmp_path / "mesh.obj"
    d.mkdir()
    with pytest.raises(InputError, match="is a folder, not a mesh file"):
        sphcvt.TriangleMesh.read(d)
