"""MPAS mesh fields: orderings, metrics, angleEdge against GeographicLib, TRiSK identities and
the invariant checks (which must catch broken meshes)."""

import copy

import numpy as np
import pytest

from sphcvt.grids import build_mesh, check_invariants, MeshInvariantError
from sphcvt.grids.generate import polar_icosahedral
from sphcvt.grids.invariants import circulation, reconstruct_tangential
from sphcvt.sphere.voronoi import SphereVoronoi, spherical_triangle_area

from _grids_helpers import R, random_mesh, small_grid, small_mesh


def _copy(mesh):
    return copy.deepcopy(mesh)


def test_dimensions_and_counts():
    m = small_mesh(2)
    assert (m.n_cells, m.n_edges, m.n_vertices) == (162, 480, 320)
    f = m.fields
    assert f["edgesOnCell"].shape == (162, 6) and f["edgesOnEdge"].shape == (480, 12)
    assert sorted(np.bincount(f["nEdgesOnCell"])[5:].tolist()) == [12, 150]
    np.testing.assert_array_equal(f["nEdgesOnEdge"],
                                  f["nEdgesOnCell"][f["cellsOnEdge"]].sum(1) - 2)


@pytest.mark.parametrize("maker", [lambda: small_mesh(2), lambda: random_mesh()])
def test_invariants_hold(maker):
    rep = check_invariants(maker())
    assert rep["all_ok"], {k: v for k, v in rep.items() if isinstance(v, dict) and not v["ok"]}


def test_random_mesh_has_obtuse_triangles_and_negative_kites():
    # the signed kites keep the area identities even where circumcentres lie outside triangles
    m = random_mesh()
    assert m["obtuseTriangle"].sum() > 50
    assert (m["kiteAreasOnVertex"] < 0).sum() > 10


def test_cells_counter_clockwise_and_vertices_end_edges():
    m = small_mesh(2)
    f = m.fields
    X, V = m.cell_xyz / R, m.vertex_xyz / R
    n = f["nEdgesOnCell"]
    voc = f["verticesOnCell"]
    for c in range(m.n_cells):  # small mesh: a readable loop over 162 cells
        k = n[c]
        ring = V[voc[c, :k]]
        nxt = np.roll(ring, -1, axis=0)
        area = spherical_triangle_area(np.repeat(X[c:c + 1], k, 0), ring, nxt).sum()
        assert area * R**2 == pytest.approx(f["areaCell"][c], rel=1e-12)
        for j in range(k):  # edge j joins vertex j-1 and vertex j
            e = f["edgesOnCell"][c, j]
            assert set(f["verticesOnEdge"][e]) == {voc[c, (j - 1) % k], voc[c, j]}
            assert f["cellsOnCell"][c, j] in f["cellsOnEdge"][e] and c in f["cellsOnEdge"][e]


def test_edge_normal_tangent_orientation():
    m = small_mesh(2)
    f = m.fields
    X, V, E = m.cell_xyz, m.vertex_xyz, m.edge_xyz
    c, v = f["cellsOnEdge"], f["verticesOnEdge"]
    n = X[c[:, 1]] - X[c[:, 0]]
    t = V[v[:, 1]] - V[v[:, 0]]
    # t = k x n:  (n x t) . k > 0, and t . (k x n) > 0
    k = E / np.linalg.norm(E, axis=1)[:, None]
    assert (np.einsum("ij,ij->i", np.cross(n, t), k) > 0).all()
    assert (np.einsum("ij,ij->i", t, np.cross(k, n)) > 0).all()
    # the edge point is the midpoint of the two centres and lies on the Voronoi edge's circle
    mid = (X[c[:, 0]] + X[c[:, 1]])
    np.testing.assert_allclose(E, R * mid / np.linalg.norm(mid, axis=1)[:, None], rtol=1e-12)
    plane = np.cross(V[v[:, 0]], V[v[:, 1]])
    assert np.max(np.abs(np.einsum("ij,ij->i", plane / np.linalg.norm(plane, axis=1)[:, None],
                                   E))) < 1e-8 * R


def test_lengths_and_areas():
    m = small_mesh(2)
    f = m.fields
    X, V = m.cell_xyz / R, m.vertex_xyz / R
    c, v = f["cellsOnEdge"], f["verticesOnEdge"]
    np.testing.assert_allclose(f["dcEdge"],
                               R * np.arccos(np.clip(np.einsum("ij,ij->i", X[c[:, 0]],
                                                               X[c[:, 1]]), -1, 1)), rtol=1e-9)
    np.testing.assert_allclose(f["dvEdge"],
                               R * np.arccos(np.clip(np.einsum("ij,ij->i", V[v[:, 0]],
                                                               V[v[:, 1]]), -1, 1)), rtol=1e-9)
    assert f["areaCell"].sum() == pytest.approx(4 * np.pi * R**2, rel=1e-13)
    assert f["areaTriangle"].sum() == pytest.approx(4 * np.pi * R**2, rel=1e-13)
    # latitude / longitude conventions: radians, lon in [0, 2 pi)
    assert f["lonCell"].min() >= 0 and f["lonCell"].max() < 2 * np.pi
    np.testing.assert_allclose(np.sin(f["latCell"]), X[:, 2], atol=1e-14)


def _geographiclib_angle(mesh):
    """angleEdge from GeographicLib on the sphere: 90° minus the azimuth, at the edge point, of
    the geodesic from cellsOnEdge(1) to cellsOnEdge(2)."""
    from geographiclib.geodesic import Geodesic

    sphere = Geodesic(mesh.radius, 0.0)
    f = mesh.fields
    lat, lon = np.degrees(f["latCell"]), np.degrees(f["lonCell"])
    out = []
    for a, b in f["cellsOnEdge"]:
        line = sphere.InverseLine(lat[a], lon[a], lat[b], lon[b])
        azi = line.Position(0.5 * line.s13)["azi2"]
        out.append(np.radians(90.0 - azi))
    return np.array(out)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def test_angle_edge_matches_geographiclib():
    m = small_mesh(2)
    ref = _geographiclib_angle(m)
    assert np.max(np.abs(_wrap(m["angleEdge"] - ref))) < 1e-9
    assert np.all(np.abs(m["angleEdge"]) <= np.pi)


def test_angle_edge_at_the_poles():
    # rotate a grid so that one edge point sits 1e-7 rad from the north pole and another
    # 1e-5 rad from the south pole: the local east/north frame turns fast there
    pts = polar_icosahedral(2)
    vor = SphereVoronoi(pts)
    a, b = vor.edge_cells[0]
    mid = pts[a] + pts[b]
    mid /= np.linalg.norm(mid)
    k = np.array([0.0, 0.0, 1.0])
    axis = np.cross(mid, k)
    s, c = np.linalg.norm(axis), mid @ k
    axis /= s
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rot = np.eye(3) + s * K + (1 - c) * K @ K
    tilt = np.array([[1, 0, 0], [0, np.cos(1e-7), -np.sin(1e-7)], [0, np.sin(1e-7),
                                                                     np.cos(1e-7)]])
    p = (pts @ rot.T) @ tilt.T
    mesh = build_mesh(SphereVoronoi(R * p / np.linalg.norm(p, axis=1)[:, None], radius=R))
    assert np.min(np.pi / 2 - np.abs(mesh["latEdge"])) < 2e-7
    ref = _geographiclib_angle(mesh)
    near = np.abs(mesh["latEdge"]) > np.radians(80)
    assert near.sum() >= 5
    err = np.abs(_wrap(mesh["angleEdge"] - ref))
    assert err[near].max() < 1e-6 and err.max() < 1e-6


def test_trisk_weights_regular_hexagon_values():
    # on a (near-)regular hexagonal cell pair the TRiSK weights are ±(1/2 - k/6) dv/dc:
    # 1/3, 1/6, 0, -1/6, -1/3 times 1/√3 (Thuburn et al. 2009, their regular-hexagon case)
    m = small_mesh(3)
    f = m.fields
    hexhex = (f["nEdgesOnCell"][f["cellsOnEdge"]] == 6).all(axis=1)
    e = np.flatnonzero(hexhex)[0]
    w = np.sort(np.abs(f["weightsOnEdge"][e, :f["nEdgesOnEdge"][e]]))
    ref = np.sort(np.abs(np.array([1 / 3, 1 / 6, 0, -1 / 6, -1 / 3] * 2))) / np.sqrt(3)
    np.testing.assert_allclose(w, ref, atol=0.04)


@pytest.mark.parametrize("maker", [lambda: small_mesh(2), lambda: random_mesh()])
def test_trisk_energy_neutral_and_geostrophic(maker):
    m = maker()
    f = m.fields
    dc, dv = f["dcEdge"], f["dvEdge"]
    rng = np.random.default_rng(7)
    u = rng.standard_normal(m.n_edges)
    v = reconstruct_tangential(m, u)
    # the Coriolis term does no work: Σ_e dc dv u_e v_e = 0 for every u
    assert abs(np.sum(dc * dv * u * v)) < 1e-10 * np.sum(dc * dv * np.abs(u * v))
    # a discretely divergence-free u (from a vertex streamfunction) goes to a discrete gradient
    psi = rng.standard_normal(m.n_vertices)
    voe = f["verticesOnEdge"]
    u = (psi[voe[:, 1]] - psi[voe[:, 0]]) / dv
    x = reconstruct_tangential(m, u)
    circ = circulation(m, x)
    assert np.max(np.abs(circ)) < 1e-10 * np.max(np.abs(x)) * dc.mean()
    # ... which the circulation of a generic field is not
    assert np.max(np.abs(circulation(m, rng.standard_normal(m.n_edges)))) > 0.1 * dc.mean()


@pytest.mark.parametrize("breaker, check", [
    (lambda f: f["verticesOnEdge"].__setitem__(3, f["verticesOnEdge"][3, ::-1].copy()),
     "orientation"),
    (lambda f: f["kiteAreasOnVertex"].__setitem__((5, 0), f["kiteAreasOnVertex"][5, 0] * 1.01),
     "kites_triangle"),
    (lambda f: f["weightsOnEdge"].__setitem__((7, 2), f["weightsOnEdge"][7, 2] + 1e-3),
     "trisk_antisymmetry"),
    (lambda f: f["cellsOnVertex"].__setitem__(9, f["cellsOnVertex"][9, [1, 0, 2]]),
     "vertex_order"),
    (lambda f: f["areaCell"].__setitem__(0, f["areaCell"][0] * 1.001), "area_cells"),
    (lambda f: f["dvEdge"].__setitem__(11, 0.0), "lengths_positive"),
    (lambda f: f["cellsOnEdge"].__setitem__((4, 1), f["cellsOnEdge"][4, 0]), "edge_two_cells"),
    (lambda f: f["edgesOnCell"].__setitem__((2, 0), 10**6), "index_ranges"),
])
def test_invariants_catch_broken_meshes(breaker, check):
    m = _copy(small_mesh(2))
    breaker(m.fields)
    rep = check_invariants(m)
    assert not rep["all_ok"]
    assert not rep[check]["ok"]
    with pytest.raises(MeshInvariantError, match=check):
        check_invariants(m, raise_on_failure=True)


def test_geostrophic_check_catches_wrong_kites():
    # R_{i,v} are kite/cell areas: weights built from wrong kites break the TRiSK identity
    g = small_grid(2)
    m = _copy(small_mesh(2))
    f = m.fields
    rng = np.random.default_rng(1)
    f["kiteAreasOnVertex"] = f["kiteAreasOnVertex"] * (1 + 0.05 * rng.random((m.n_vertices, 3)))
    from sphcvt.grids.trisk import trisk_weights

    assert g.diagram.n_cells == m.n_cells
    f["edgesOnEdge"], f["weightsOnEdge"], _ = trisk_weights(f)
    rep = check_invariants(m)
    assert not rep["trisk_geostrophic"]["ok"]


def test_mesh_density_normalised():
    g = small_grid(2)
    from sphcvt.grids import refined_circle

    w = refined_circle(0.0, 0.0, 2000.0, 1000.0, 3000.0)
    m = build_mesh(g.diagram, width=w)
    rho = m["meshDensity"]
    assert rho.max() == pytest.approx(1.0) and rho.min() > 0
    np.testing.assert_allclose(rho / rho.max(), (w.at_points(g.points).min()
                                                 / w.at_points(g.points)) ** 4, rtol=1e-12)


def test_build_mesh_type_error():
    with pytest.raises(TypeError, match="SphereVoronoi"):
        build_mesh(np.zeros((10, 3)))


def test_trisk_reconstructs_the_tangential_wind():
    # solid-body rotation V = Ω x x: from its normal components u_e = V·n_e the weights must
    # give the tangential components V·t_e (t = k x n, from verticesOnEdge(1) to (2)); this
    # fixes the overall sign, which the identities above do not
    m = small_mesh(3)
    f = m.fields
    X, E = m.cell_xyz, m.edge_xyz
    c = f["cellsOnEdge"]
    k = E / np.linalg.norm(E, axis=1)[:, None]
    n = X[c[:, 1]] - X[c[:, 0]]
    n /= np.linalg.norm(n, axis=1)[:, None]
    t = np.cross(k, n)
    omega = np.array([0.3, -0.2, 1.0])
    V = np.cross(omega, E) / R
    u = np.einsum("ij,ij->i", V, n)
    v_true = np.einsum("ij,ij->i", V, t)
    v = reconstruct_tangential(m, u)
    err = np.sqrt(np.mean((v - v_true) ** 2)) / np.sqrt(np.mean(v_true**2))
    assert err < 0.05
    # angleEdge: the normal n = cos(angleEdge) east + sin(angleEdge) north
    from sphcvt.grids.mpas import east_north

    east, north = east_north(k)
    a = f["angleEdge"]
    np.testing.assert_allclose(np.cos(a)[:, None] * east + np.sin(a)[:, None] * north, n,
                               atol=1e-9)


def test_trisk_rounding_grows_with_the_cell_count_and_stays_below_its_floor():
    """trisk_antisymmetry's rounding grows like eps (R/h)^2 ∝ nCells (measured 7-9e-16 n from
    2,562 to 163,842 cells, 1.05e-15 n at 2.6M and 10.5M cells, icosahedral grids): the
    tolerance is 10 rtol up to ~565,000 cells and the floor TRISK_ROUNDING_PER_CELL n beyond,
    which keeps a 10x margin over the rounding and still refuses a wrong weight (1e-3)."""
    from sphcvt.grids.check import _antisymmetry
    from sphcvt.grids.generate import polar_icosahedral
    from sphcvt.grids.invariants import TRISK_ROUNDING_PER_CELL, trisk_tolerance
    from sphcvt.sphere.voronoi import SphereVoronoi

    R = 6371229.0
    per_cell = []
    for level in (4, 5):
        z = polar_icosahedral(level, radius=R)
        mesh = build_mesh(SphereVoronoi(z, radius=R), quality=False)
        per_cell.append(_antisymmetry(mesh.fields) / len(z))
    assert max(per_cell) < 0.1 * TRISK_ROUNDING_PER_CELL        # the floor's margin
    assert 0.25 < per_cell[1] / per_cell[0] < 4.0               # ∝ n, not faster
    assert trisk_tolerance(1e-9, 40962) == pytest.approx(1e-8)  # small meshes: unchanged
    assert trisk_tolerance(1e-9, 10_485_762) > 1.10e-8 * 10     # the measured 10^7 rounding
    assert trisk_tolerance(1e-9, 10**9) < 1e-3                  # a wrong weight still fails


def test_trisk_floor_follows_the_smallest_cells():
    """A refined mesh rounds like a quasi-uniform mesh of its smallest cells: the 60-3 km
    mesh (``sphcvt grid --refine 40,-100,1280,3,60 --tol 1e-5``, 835,586 cells, smallest cell
    5.44 km^2) measured trisk_antisymmetry 5.52e-8, which the nCells floor (1.48e-8) refused
    after a 56-minute run; 4 pi R^2 / min areaCell = 9.38e7 gives the floor 1.66e-6.  Here a
    small mesh with a 32x width ratio: the writer's invariants and ``sphcvt check`` both use
    the smallest-cell count (above the 565,000 where the floor starts to count), and the cap
    keeps the check able to fail."""
    from sphcvt.grids import check_invariants
    from sphcvt.grids.check import check_mesh
    from sphcvt.grids.generate import polar_icosahedral
    from sphcvt.grids.invariants import TRISK_FLOOR_MAX, trisk_cells, trisk_tolerance
    from sphcvt.sphere.voronoi import SphereVoronoi

    uniform = np.full(1000, 2.0)
    assert trisk_cells(uniform) == pytest.approx(1000)
    refined = np.concatenate([np.full(900, 1.0), np.full(100, 400.0)])  # a 20x width ratio
    assert trisk_cells(refined) == pytest.approx(900 + 100 * 400)
    assert trisk_cells(refined, 1e6) == pytest.approx(1e6)  # a regional mesh: the sphere's
    assert trisk_cells(np.array([])) == 0.0 and trisk_cells(np.array([0.0, 1.0])) == 2.0
    sphere = 4 * np.pi * 6371.229**2  # km^2
    assert trisk_tolerance(1e-9, sphere / 5.44) > 10 * 5.5e-8    # the measured 60-3 rounding
    assert trisk_tolerance(1e-9, 835_586) < 5.5e-8               # what refused it
    assert trisk_tolerance(1e-9, 1e20) == TRISK_FLOOR_MAX < 1e-4  # one tiny cell: capped

    R = 6371229.0
    rng = np.random.default_rng(0)
    a, b = polar_icosahedral(9), polar_icosahedral(4)
    a = a + 0.05 * rng.standard_normal(a.shape) / 2**9
    b = b + 0.05 * rng.standard_normal(b.shape) / 2**4
    a /= np.linalg.norm(a, axis=1)[:, None]
    b /= np.linalg.norm(b, axis=1)[:, None]
    z = np.concatenate([a[a[:, 2] > np.cos(0.02)], b[b[:, 2] < np.cos(0.02) - 1.5 / 2**4]]) * R
    mesh = build_mesh(SphereVoronoi(z, radius=R), quality=False)
    cells = trisk_cells(mesh.fields["areaCell"], 4 * np.pi * R * R)
    assert cells > 565_000 > 100 * mesh.n_cells  # the smallest cells are far below the mean
    rep = check_invariants(mesh)
    assert rep["all_ok"]
    assert rep["trisk_antisymmetry"]["tol"] == trisk_tolerance(1e-9, cells)
    assert rep["trisk_antisymmetry"]["tol"] > trisk_tolerance(1e-9, mesh.n_cells)
    assert rep["trisk_antisymmetry"]["value"] < 0.01 * rep["trisk_antisymmetry"]["tol"]
    checked = check_mesh(mesh)  # sphcvt check: the same floor from the stored areaCell
    entry = checked["checks"]["trisk_antisymmetry"]
    assert entry["ok"] and entry["tol"] > 10 * float(checked["tolerance"])
    assert entry["tol"] == pytest.approx(trisk_tolerance(float(checked["tolerance"]), cells))
