"""Quality measures on meshes whose answers are known in closed form, and the JSON report."""

import json

import numpy as np
import pytest

from sphcvt.grids import build_mesh, quality_report, write_quality_json
from sphcvt.grids.generate import polar_icosahedral
from sphcvt.grids.quality import quality_fields, triangle_angles
from sphcvt.sphere.voronoi import SphereVoronoi

from _grids_helpers import R, random_mesh, small_grid, small_mesh


def test_icosahedron_is_perfect():
    # 12 regular pentagons; Delaunay triangles are the 20 equilateral faces with spherical
    # angles 72 degrees (five meet at each vertex); neighbours are atan(2) apart
    m = build_mesh(SphereVoronoi(polar_icosahedral(0, radius=R), radius=R))
    q = quality_fields(m)
    np.testing.assert_allclose(q["cellQuality"], 1.0, rtol=1e-12)
    np.testing.assert_allclose(q["triangleQuality"], 1.0, rtol=1e-12)
    np.testing.assert_allclose(q["triangleAngleQuality"], 1.0, rtol=1e-12)
    np.testing.assert_allclose(q["gridSpacing"], R * np.arctan(2.0), rtol=1e-12)
    assert q["obtuseTriangle"].sum() == 0
    rep = quality_report(m, residuals=True)
    assert rep["hexagon_share"] == 0.0 and rep["polygons"] == {"5": 12}
    assert rep["max_triangle_angle_deg"] == pytest.approx(72.0, abs=1e-9)
    assert rep["area_ratio_max_min"] == pytest.approx(1.0, abs=1e-12)
    assert rep["dcEdge_ratio_neighbours"]["max"] == pytest.approx(1.0, abs=1e-12)
    assert rep["r_max"] < 1e-12  # the icosahedron is a CVT


def test_triangle_angles_octant():
    # the octant triangle has three right angles
    a, b, c = np.eye(3)[None, 0], np.eye(3)[None, 1], np.eye(3)[None, 2]
    np.testing.assert_allclose(triangle_angles(a, b, c), np.pi / 2, rtol=1e-14)


@pytest.mark.parametrize("seed", range(8))
def test_octahedron_right_angles_are_not_obtuse(seed):
    # the octahedron's Delaunay triangles are octants, three right angles each; rotated, their
    # computed angles are pi/2 to a rounding (2.2e-16 above it for seeds 1, 2, 4, 5), which
    # the file's obtuseTriangle and quality_report called obtuse while sphcvt check did not
    from scipy.spatial.transform import Rotation

    from sphcvt.grids.check import check_mesh

    Q = Rotation.random(random_state=seed).as_matrix()
    m = build_mesh(SphereVoronoi(R * np.vstack([np.eye(3), -np.eye(3)]) @ Q.T, radius=R))
    X = m.cell_xyz / R
    cov = m["cellsOnVertex"]
    ang = triangle_angles(X[cov[:, 0]], X[cov[:, 1]], X[cov[:, 2]])
    np.testing.assert_allclose(ang, np.pi / 2, atol=1e-14)
    assert quality_fields(m)["obtuseTriangle"].sum() == 0
    assert quality_report(m, residuals=False)["obtuse_triangles"] == 0
    assert check_mesh(m)["quality"]["obtuse_triangles"] == 0


def test_obtuse_count_matches_brute_force():
    m = random_mesh()
    X = m.cell_xyz / R
    cov = m["cellsOnVertex"]
    count = 0
    for t in range(m.n_vertices):  # corner angles from tangent vectors, one triangle at a time
        p = X[cov[t]]
        for k in range(3):
            a, b, c = p[k], p[(k + 1) % 3], p[(k + 2) % 3]
            tb, tc = b - (a @ b) * a, c - (a @ c) * a
            if np.degrees(np.arccos(tb @ tc / np.linalg.norm(tb) / np.linalg.norm(tc))) > 90:
                count += 1
                break
    rep = quality_report(m, residuals=False)
    assert rep["obtuse_triangles"] == count > 0
    assert rep["circumcentre_outside_triangles"] <= count


def test_report_on_scvt_and_json(tmp_path):
    g = small_grid(2)
    m = small_mesh(2)
    rep = quality_report(m, width=g.width, diagram=g.diagram)
    assert rep["polygons"] == {"5": 12, "6": 150}
    assert rep["hexagon_share"] == pytest.approx(150 / 162)
    assert rep["obtuse_triangles"] == 0
    assert rep["r_rms"] == pytest.approx(g.report["r_rms"], rel=1e-6)
    assert 0.5 < rep["cellQuality"]["min"] <= rep["cellQuality"]["mean"] <= 1.0
    assert rep["cell_width"]["n_cells"] == 162
    path = tmp_path / "q.json"
    write_quality_json(rep, path)
    back = json.loads(path.read_text())
    assert back["nCells"] == 162 and back["polygons"] == rep["polygons"]


def test_dcedge_ratio_across_neighbours_against_a_direct_count():
    # per cell: the largest over the smallest distance to its neighbours (issue 14, "dcEdge
    # ratio across neighbours"); checked against the cell centres' own distances
    m = random_mesh(300, seed=5)
    rep = quality_report(m, residuals=False)
    f = m.fields
    X = m.cell_xyz / m.radius
    direct = []
    for i in range(m.n_cells):
        nb = f["cellsOnCell"][i, :f["nEdgesOnCell"][i]]
        d = np.arccos(np.clip(X[nb] @ X[i], -1, 1)) * m.radius
        direct.append(d.max() / d.min())
    stats = rep["dcEdge_ratio_neighbours"]
    assert stats["max"] == pytest.approx(max(direct), rel=1e-9)
    assert stats["median"] == pytest.approx(float(np.median(direct)), rel=1e-9)
    assert 1.0 <= stats["min"] <= stats["median"] <= stats["max"]
