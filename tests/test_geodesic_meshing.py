"""Meshes of the paper's domains, periodic lattices, point location, mesh files."""

from __future__ import annotations

import numpy as np
import pytest

from sphcvt.errors import DegenerateInputError, InputError
from sphcvt.geodesic.domains import Domain, named_domain
from sphcvt.geodesic.meshing import (disk_mesh, estimate_nodes, hole_domain_mesh, icosphere_mesh,
                                     load_mesh, lshape_mesh, periodic_rectangle_mesh)
from sphcvt.geodesic.mesh import TriMesh


def test_planar_domain_areas():
    assert lshape_mesh(0.1).areas.sum() == pytest.approx(3.0, rel=1e-12)
    m = disk_mesh(0.05)
    # inscribed polygon: area below pi by O(dx^2)
    assert np.pi * (1 - 0.01) < m.areas.sum() < np.pi
    h = hole_domain_mesh(0.05)
    assert h.areas.sum() == pytest.approx(2 + np.pi / 4 - 0.04 * np.pi, rel=5e-3)
    # no node inside the hole B((-0.4, 0.4), 0.2)
    assert np.linalg.norm(h.points - [-0.4, 0.4], axis=1).min() > 0.2 - 1e-9


def test_dx_sets_the_mesh_size():
    m = disk_mesh(0.02)
    assert 0.8 * 0.02 < m.h_mean < 1.2 * 0.02
    assert 0.6 < m.n_nodes / estimate_nodes(np.pi, 0.02) < 1.5
    with pytest.raises(InputError, match="dx must be a finite number > 0"):
        disk_mesh(0.0)
    with pytest.raises(InputError, match="would make about"):
        disk_mesh(1e-5)


def test_periodic_lattice_measures_the_torus():
    d = named_domain("torus", 0.1)
    m = d.mesh
    assert m.periodic and (m.period == 2 * np.pi).all()
    assert m.areas.sum() == pytest.approx(4 * np.pi ** 2, rel=1e-12)
    # surface area 4 pi^2 R r (R = 1, r = 0.5) from the area element
    assert d.mass() == pytest.approx(4 * np.pi ** 2 * 0.5, rel=2e-3)
    c = named_domain("cylinder", 0.1)
    assert c.mass() == pytest.approx(4 * np.pi, rel=1e-12)
    # every interior node of a periodic lattice has six neighbours: the seams match
    deg = np.diff(m.star_ptr)
    assert (deg == 6).all()


def test_locate_wraps_and_clamps():
    m = periodic_rectangle_mesh(0.2, bounds=(-np.pi, np.pi, -1, 1))
    t, b, p, inside = m.locate(np.array([[np.pi + 0.1, 0.0], [0.0, 2.0]]))
    assert inside.tolist() == [True, False]
    assert p[0, 0] == pytest.approx(-np.pi + 0.1)
    assert p[1, 1] == pytest.approx(1.0)   # clamped onto the boundary y = 1
    loc = np.einsum("j,jd->d", b[0], m.loc[t[0]])
    assert m.min_image(loc - p[0]) == pytest.approx([0.0, 0.0], abs=1e-12)


def test_icosphere_counts():
    m = icosphere_mesh(3)
    assert m.n_nodes == 10 * 4 ** 3 + 2 and m.dim == 3
    assert m.areas.sum() == pytest.approx(4 * np.pi, rel=0.02)


def test_mesh_file_round_trip(tmp_path):
    m = lshape_mesh(0.2)
    f = tmp_path / "l.npz"
    np.savez(f, points=m.points, triangles=m.triangles)
    m2 = load_mesh(f)
    np.testing.assert_array_equal(m2.triangles, m.triangles)
    np.savez(tmp_path / "bad.npz", points=m.points)
    with pytest.raises(InputError, match="lacks arrays"):
        load_mesh(tmp_path / "bad.npz")
    with pytest.raises(FileNotFoundError):
        load_mesh(tmp_path / "none.npz")


def test_mesh_validation():
    with pytest.raises(InputError, match="outside"):
        TriMesh(np.zeros((3, 2)), [[0, 1, 5]])
    with pytest.raises(DegenerateInputError, match="zero area"):
        TriMesh(np.array([[0, 0], [1, 0], [2, 0.0], [0, 1]]), [[0, 1, 2], [0, 1, 3]])
    with pytest.raises(InputError, match="no triangle"):
        TriMesh(np.array([[0, 0], [1, 0], [0, 1.0], [5, 5]]), [[0, 1, 2]])
    d = Domain(lshape_mesh(0.2))
    assert d.contains(np.array([[0.5, 0.5], [0.5, -0.5]])).tolist() == [True, False]


def test_meshes_from_other_tools(tmp_path):
    meshio = pytest.importorskip("meshio")
    m = lshape_mesh(0.2)
    pts = np.c_[m.points, np.zeros(m.n_nodes)]
    # gmsh 2.2 file with an extra geometry point used only by a vertex cell
    meshio.write_points_cells(tmp_path / "l.msh", np.r_[pts, [[5.0, 5.0, 0.0]]],
                              [("triangle", m.triangles), ("vertex", np.array([[m.n_nodes]]))],
                              file_format="gmsh22")
    g = load_mesh(tmp_path / "l.msh")
    assert g.dim == 2 and g.n_nodes == m.n_nodes
    assert g.areas.sum() == pytest.approx(3.0, rel=1e-12)
    # quadrilaterals (VTK) are split into triangles
    X, Y = np.meshgrid(np.linspace(0, 1, 4), np.linspace(0, 1, 4))
    P = np.c_[X.ravel(), Y.ravel(), np.zeros(16)]
    quads = np.array([[j * 4 + i, j * 4 + i + 1, (j + 1) * 4 + i + 1, (j + 1) * 4 + i]
                      for j in range(3) for i in range(3)])
    meshio.write_points_cells(tmp_path / "q.vtk", P, [("quad", quads)])
    q = load_mesh(tmp_path / "q.vtk")
    assert q.n_triangles == 18 and q.areas.sum() == pytest.approx(1.0)
    # a 3-d surface (STL) stays 3-d
    s = icosphere_mesh(1)
    meshio.write_points_cells(tmp_path / "s.vtk", s.points, [("triangle", s.triangles)])
    assert load_mesh(tmp_path / "s.vtk").dim == 3
