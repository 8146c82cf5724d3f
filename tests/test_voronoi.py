"""Invariants of SphereVoronoi (in the style of scipy.spatial's tests)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import SphericalVoronoi

from sphcvt import SphereVoronoi
from sphcvt.errors import DegenerateInputError, InputError
from sphcvt.sphere.pointsets import icosahedral

from conftest import random_rotation, random_sphere


def platonic(name):
    g = (1 + 5**0.5) / 2
    if name == "tetrahedron":
        v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    elif name == "octahedron":
        v = np.vstack([np.eye(3), -np.eye(3)])
    elif name == "cube":
        v = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    elif name == "icosahedron":
        v = icosahedral(0)
    elif name == "dodecahedron":
        v = [[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]
        for a in (-1, 1):
            for b in (-1, 1):
                v += [[0, a / g, b * g], [a / g, b * g, 0], [a * g, 0, b / g]]
        v = np.array(v, float)
    return v / np.linalg.norm(v, axis=1)[:, None]


FACES = {"tetrahedron": 3, "octahedron": 4, "cube": 3, "icosahedron": 5, "dodecahedron": 3}


def check_topology(vor):
    n = vor.n_cells
    # Euler characteristic of the sphere
    assert vor.n_cells - vor.n_edges + vor.n_vertices == 2
    assert vor.cell_ptr[0] == 0 and vor.cell_ptr[-1] == 3 * vor.n_vertices
    # neighbour relation is symmetric and matches edge_cells
    idx = vor.cell_index
    pairs = np.sort(np.stack([idx, vor.cell_neighbors], 1), axis=1)
    ec = vor.edge_cells
    assert (ec[:, 0] < ec[:, 1]).all()
    assert np.array_equal(pairs, ec[vor.cell_edges])
    # every edge appears in exactly two cells
    assert np.array_equal(np.bincount(vor.cell_edges, minlength=vor.n_edges),
                          np.full(vor.n_edges, 2))
    # Voronoi vertices are equidistant from their three generators
    p = vor.points[vor.triangles]
    d = np.linalg.norm(p - vor.vertices[:, None, :], axis=2)
    assert np.allclose(d, d[:, :1], rtol=0, atol=1e-9 * vor.radius)
    # cell polygon edges: consecutive vertices, the edge's vertex pair matches
    a = vor.cell_vertices
    b = vor.cell_vertices[vor.next_position]
    ev = vor.edge_vertices[vor.cell_edges]
    assert (np.sort(ev, 1) == np.sort(np.stack([a, b], 1), 1)).all()
    assert n == len(vor.areas)


@pytest.mark.parametrize("n", [4, 10, 100, 2000])
@pytest.mark.parametrize("radius", [1.0, 6.371e6])
def test_areas_sum_to_sphere(n, radius):
    pts = random_sphere(n, seed=n, radius=radius)
    vor = SphereVoronoi(pts, radius=radius)
    assert abs(vor.areas.sum() / (4 * np.pi * radius**2) - 1) <= 1e-12
    assert (vor.areas > 0).all()
    check_topology(vor)


@pytest.mark.parametrize("name", list(FACES))
def test_platonic_solids_give_equal_cells(name):
    pts = platonic(name)
    vor = SphereVoronoi(pts)
    n = len(pts)
    np.testing.assert_allclose(vor.areas, 4 * np.pi / n, rtol=1e-12)
    check_topology(vor)
    # distinct Voronoi vertices per cell = number of faces meeting at a vertex of the solid
    for i in range(n):
        c = vor.cell(i)
        distinct = np.unique(np.round(c, 9), axis=0)
        assert len(distinct) == FACES[name]


def test_cells_counter_clockwise_from_outside():
    pts = random_sphere(500, seed=3)
    vor = SphereVoronoi(pts)
    z = vor.points[vor.cell_index]
    a = vor.vertices[vor.cell_vertices]
    b = a[vor.next_position]
    assert (np.einsum("ij,ij->i", z, np.cross(a - z, b - z)) > 0).all()
    # Delaunay triangles are counter-clockwise seen from outside
    t = vor.points[vor.triangles]
    assert (np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])) > 0).all()


def test_cells_are_nearest_generator_regions():
    pts = random_sphere(300, seed=4)
    vor = SphereVoronoi(pts)
    # the cell's vertices are at least as close to its generator as to any other generator
    v = vor.vertices[vor.cell_vertices]
    own = np.linalg.norm(v - pts[vor.cell_index], axis=1)
    best = np.min(np.linalg.norm(v[:, None, :] - pts[None, :, :], axis=2), axis=1)
    assert np.allclose(own, best, atol=1e-12)


def test_rotation_and_permutation_invariance():
    pts = random_sphere(400, seed=5)
    vor = SphereVoronoi(pts)
    rot = random_rotation(7)
    perm = np.random.default_rng(8).permutation(len(pts))
    vor2 = SphereVoronoi((pts @ rot.T)[perm])
    np.testing.assert_allclose(vor2.areas, vor.areas[perm], rtol=1e-10)
    nb1 = {(perm_inv, tuple(sorted(vor2.cell_neighbors[vor2.cell_ptr[i]:vor2.cell_ptr[i + 1]])))
           for perm_inv, i in [(int(perm[i]), i) for i in range(len(pts))]}
    inv = np.argsort(perm)
    nb0 = {(int(i), tuple(sorted(inv[vor.cell_neighbors[vor.cell_ptr[i]:vor.cell_ptr[i + 1]]])))
           for i in range(len(pts))}
    assert nb0 == nb1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_agrees_with_scipy_spherical_voronoi(seed):
    pts = random_sphere(1000, seed=seed)
    vor = SphereVoronoi(pts)
    sv = SphericalVoronoi(pts)
    sv.sort_vertices_of_regions()
    np.testing.assert_allclose(vor.areas, sv.calculate_areas(), rtol=1e-10, atol=1e-14)
    for i in range(0, 1000, 37):
        ours = vor.cell(i)
        theirs = sv.vertices[sv.regions[i]]
        assert len(ours) == len(theirs)
        # same cyclic order up to direction (scipy does not fix the orientation)
        k = np.argmin(np.linalg.norm(theirs - ours[0], axis=1))
        cyc = np.roll(theirs, -k, axis=0)
        rev = np.roll(cyc[::-1], 1, axis=0)
        assert np.allclose(cyc, ours, atol=1e-10) or np.allclose(rev, ours, atol=1e-10)


def test_lat_lon_grid_with_poles():
    lat = np.radians(np.arange(-80, 81, 10.0))
    lon = np.radians(np.arange(0, 360, 15.0))
    la, lo = np.meshgrid(lat, lon)
    pts = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], -1).reshape(-1, 3)
    pts = np.vstack([pts, [[0, 0, 1], [0, 0, -1]]])
    vor = SphereVoronoi(pts)
    assert abs(vor.areas.sum() / (4 * np.pi) - 1) <= 1e-12
    check_topology(vor)
    # the two polar cells are equal regular 24-gons (up to zero-length edges)
    assert np.isclose(vor.areas[-1], vor.areas[-2], rtol=1e-12)
    # by symmetry, all cells on one latitude ring have the same area
    ring = vor.areas[:-2].reshape(len(lon), len(lat))
    np.testing.assert_allclose(ring, ring[:1].repeat(len(lon), 0), rtol=1e-10)


@pytest.mark.parametrize("seed", [0, 1])
def test_one_hemisphere(seed):
    pts = random_sphere(60, seed=seed)
    pts[:, 2] = np.abs(pts[:, 2]) + 1e-3
    pts /= np.linalg.norm(pts, axis=1)[:, None]
    vor = SphereVoronoi(pts)
    assert abs(vor.areas.sum() / (4 * np.pi) - 1) <= 1e-12
    check_topology(vor)
    sv = SphericalVoronoi(pts)
    sv.sort_vertices_of_regions()
    np.testing.assert_allclose(vor.areas, sv.calculate_areas(), rtol=1e-9)


def test_near_duplicates_above_tolerance():
    pts = random_sphere(50, seed=9)
    extra = pts[0] + 1e-7 * np.cross(pts[0], [0, 0, 1])
    pts = np.vstack([pts, extra / np.linalg.norm(extra)])
    vor = SphereVoronoi(pts)
    assert abs(vor.areas.sum() / (4 * np.pi) - 1) <= 1e-12
    check_topology(vor)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(4, 300), seed=st.integers(0, 10**6),
       radius=st.floats(1e-3, 1e7), squash=st.floats(0.0, 0.99))
def test_property_random_sets(n, seed, radius, squash):
    x = np.random.default_rng(seed).standard_normal((n, 3))
    x[:, 2] *= 1 - squash  # flattened sets crowd near the equator
    x /= np.linalg.norm(x, axis=1)[:, None]
    try:
        vor = SphereVoronoi(radius * x, radius=radius)
    except DegenerateInputError:
        return  # duplicates are refused with a clear error, tested elsewhere
    assert abs(vor.areas.sum() / (4 * np.pi * radius**2) - 1) <= 1e-11
    check_topology(vor)


@settings(max_examples=15, deadline=None)
@given(level=st.integers(0, 3), rot=st.integers(0, 1000))
def test_property_degenerate_symmetric_sets(level, rot):
    pts = icosahedral(level) @ random_rotation(rot).T
    vor = SphereVoronoi(pts)
    assert abs(vor.areas.sum() / (4 * np.pi) - 1) <= 1e-12
    check_topology(vor)


def test_normalize_projects():
    pts = random_sphere(20, seed=1) * np.linspace(0.5, 3, 20)[:, None]
    vor = SphereVoronoi(pts, radius=2.0, normalize=True)
    np.testing.assert_allclose(np.linalg.norm(vor.points, axis=1), 2.0)


# ----------------------------------------------------------------------------- errors
def test_error_wrong_shape():
    with pytest.raises(ValueError, match=r"points must have shape \(n, 3\)"):
        SphereVoronoi(np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"points must have shape"):
        SphereVoronoi(np.zeros(12))


def test_error_dtype():
    with pytest.raises(TypeError, match="points must be a numeric array"):
        SphereVoronoi(np.array([["a", "b", "c"]] * 5))
    with pytest.raises(TypeError, match="points must be real"):
        SphereVoronoi(random_sphere(5) + 0j)


def test_error_too_few_points():
    with pytest.raises(ValueError, match="at least 4 points, got 3"):
        SphereVoronoi(random_sphere(3))


def test_error_nan_inf():
    pts = random_sphere(10)
    pts[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf \(rows \[3\]\)"):
        SphereVoronoi(pts)
    pts[3, 1] = np.inf
    with pytest.raises(ValueError, match="NaN or inf"):
        SphereVoronoi(pts)


def test_error_off_sphere():
    pts = random_sphere(10)
    pts[2] *= 1.001
    with pytest.raises(ValueError, match="must lie on the unit sphere.*row 2.*normalize=True"):
        SphereVoronoi(pts)
    with pytest.raises(ValueError, match="must lie on the sphere of radius 2.0"):
        SphereVoronoi(random_sphere(10), radius=2.0)


def test_error_duplicates_named():
    pts = random_sphere(10)
    pts = np.vstack([pts, pts[4]])
    with pytest.raises(ValueError, match=r"duplicate.*\(4, 10\)"):
        SphereVoronoi(pts)
    near = pts[:10].copy()
    near[7] = near[2] + 1e-13
    near[7] /= np.linalg.norm(near[7])
    with pytest.raises(ValueError, match=r"\(2, 7\)"):
        SphereVoronoi(near)


def test_error_great_circle():
    t = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    pts = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], 1)
    with pytest.raises(ValueError, match="one great circle"):
        SphereVoronoi(pts)
    small = np.stack([0.6 * np.cos(t), 0.6 * np.sin(t), np.full_like(t, 0.8)], 1)
    with pytest.raises(ValueError, match="one circle"):
        SphereVoronoi(small)


def test_error_radius():
    with pytest.raises(ValueError, match="radius must be a finite number > 0"):
        SphereVoronoi(random_sphere(5), radius=-1.0)
    with pytest.raises(TypeError, match="radius must be a real number"):
        SphereVoronoi(random_sphere(5), radius="1")


def test_error_normalize_origin():
    pts = random_sphere(6)
    pts[1] = 0
    with pytest.raises(ValueError, match=r"rows \[1\] are \(near\) the origin"):
        SphereVoronoi(pts, normalize=True)


def test_input_not_modified():
    pts = random_sphere(30) * 2
    before = pts.copy()
    SphereVoronoi(pts, radius=1.0, normalize=True)
    assert np.array_equal(pts, before)
    assert isinstance(InputError("x"), ValueError)


def test_one_on_sphere_test_everywhere():
    # diagrams, optimizers, mesh norms and interpolation accept and refuse the same points
    import warnings

    from sphcvt.errors import ProjectionWarning
    from sphcvt.interp.gram import unit_points
    from sphcvt.meshnorm import mesh_norm_sampled
    from sphcvt.optimize import StopRule, run

    z = np.asarray(icosahedral(1))
    rounded = np.round(z, 8)  # off by ~1e-8, as in scipy's own fixtures: projected, once
    far = z * (1 + 1e-4)
    calls = [lambda p: SphereVoronoi(p), lambda p: unit_points(p),
             lambda p: mesh_norm_sampled(p, samples=500),
             lambda p: run("lloyd", p, None, stop=StopRule(max_evals=1))]
    for call in calls:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            call(rounded)
        assert [w.category for w in seen] == [ProjectionWarning]
        with pytest.raises(ValueError, match="must lie on the unit sphere"):
            call(far)


def test_flags_must_be_booleans():
    # normalize="no" was true (a non-empty string); a numpy bool is a bool
    import sphcvt
    from sphcvt.errors import InputError

    p = np.random.default_rng(0).normal(size=(20, 3))
    with pytest.raises(InputError, match="normalize must be True or False"):
        sphcvt.SphereVoronoi(p, normalize="no")
    with pytest.raises(InputError, match="check_duplicates must be True or False"):
        sphcvt.SphereVoronoi(p / np.linalg.norm(p, axis=1)[:, None], check_duplicates=1)
    assert sphcvt.SphereVoronoi(p, normalize=np.True_).n_cells == 20


def test_a_thin_band_is_a_diagram_and_a_great_circle_is_not():
    # 40 points 3e-7 either side of the equator were refused as "one great circle" (the
    # flatness test was on the variances: a thickness of 1e-6); scipy resolves them
    from scipy.spatial import SphericalVoronoi

    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0, 2 * np.pi, 40))
    lat = 3e-7 * np.where(np.arange(40) % 2, 1.0, -1.0)
    x = np.stack([np.cos(t) * np.cos(lat), np.sin(t) * np.cos(lat), np.sin(lat)], axis=1)
    v = SphereVoronoi(x)
    assert v.areas.sum() == pytest.approx(4 * np.pi, rel=1e-12)
    ref = SphericalVoronoi(x)
    np.testing.assert_allclose(v.areas, ref.calculate_areas(), rtol=1e-8)
    flat = x.copy()
    flat[:, 2] = 0.0
    flat /= np.linalg.norm(flat, axis=1)[:, None]
    with pytest.raises(ValueError, match=r"one great circle \(within"):
        SphereVoronoi(flat)


# --------------------------------------------------------------- the empty-circle verification
def _circumcentres(u, tri):
    a, b, c = u[tri[:, 0]], u[tri[:, 1]], u[tri[:, 2]]
    n = np.cross(b - a, c - a)
    return n / np.linalg.norm(n, axis=1)[:, None]


def _global_violations(u, tri, V):
    """The pre-stop-36 test: every Voronoi vertex against every generator (KD-tree)."""
    from scipy.spatial import cKDTree

    own = np.linalg.norm(V - u[tri[:, 0]], axis=1)
    side = np.minimum.reduce([np.linalg.norm(u[tri[:, a]] - u[tri[:, b]], axis=1)
                              for a, b in ((0, 1), (1, 2), (2, 0))])
    slack = 1e-13 + 8 * np.finfo(float).eps / side
    near, _ = cKDTree(u).query(V, k=1)
    return int((own - near > slack).sum())


def test_local_empty_circle_test_agrees_with_the_global_one():
    # Delaunay's lemma: the neighbour test finds a violation whenever a generator is inside
    # some triangle's circumcircle; moving generators with the triangles kept makes some
    from sphcvt.sphere._kernels import empty_circle_violations

    rng = np.random.default_rng(3)
    u0 = random_sphere(400, seed=11)
    vor = SphereVoronoi(u0)
    tri, nbr = np.asarray(vor.triangles), vor.triangle_neighbors
    flags = np.zeros(len(tri), dtype=np.bool_)
    assert empty_circle_violations(tri, nbr, vor.unit_vertices, u0, 0.0, 0.0, flags) == 0
    seen = {True: 0, False: 0}
    for trial in range(40):
        u = u0.copy()
        i = rng.integers(len(u))
        u[i] += rng.uniform(0.0, 0.08) * rng.standard_normal(3)
        u[i] /= np.linalg.norm(u[i])
        V = _circumcentres(u, tri)
        if (np.einsum("ij,ij->i", V, u[tri[:, 0]]) <= 0).any():
            continue  # a folded triangle: no longer a triangulation
        local = empty_circle_violations(tri, nbr, V, u, 0.0, 0.0, flags)
        glob = _global_violations(u, tri, V)
        assert (local > 0) == (glob > 0), (trial, local, glob)
        seen[glob > 0] += 1
    assert seen[True] >= 5 and seen[False] >= 5  # both outcomes exercised


def test_verification_near_a_short_edge(monkeypatch):
    pts = random_sphere(500, seed=4)
    extra = pts[0] + 1e-7 * np.cross(pts[0], [0, 0, 1])
    pts = np.vstack([pts, extra / np.linalg.norm(extra)])
    calls = []
    real = SphereVoronoi._verify_delaunay
    monkeypatch.setattr(SphereVoronoi, "_verify_delaunay",
                        lambda self: calls.append(1) or real(self))
    vor = SphereVoronoi(pts)  # verified (the pair is 1e-7 apart) and right
    assert calls == [1]
    check_topology(vor)
    # A Voronoi vertex of the pair's cell moved towards a generator two rings away is refused
    # by the KD-tree test alone (the local one switched off), and one far from the pair that a
    # neighbour's corner is nearer to by the local test (the KD-tree does not look there).
    import sphcvt.sphere.voronoi as voronoi_module

    real_local = voronoi_module.empty_circle_violations
    ring2 = np.flatnonzero(vor._ring_mask(np.array([0]), 2) & ~vor._ring_mask(np.array([0]), 1))
    for where in ("near", "far"):
        bad = SphereVoronoi(pts)
        if where == "near":
            t = int(bad.cell_vertices[bad.cell_ptr[0]])
            target = int(ring2[0])
        else:
            far = int(np.argmax(np.linalg.norm(bad.points - bad.points[0], axis=1)))
            t = int(bad.cell_vertices[bad.cell_ptr[far]])
            corner = set(bad.triangles[t].tolist())
            s = int(bad.triangle_neighbors[t, 0])
            target = next(p for p in bad.triangles[s].tolist() if p not in corner)
        V = bad._unit_vertices.copy()
        V[t] = 0.2 * V[t] + 0.8 * bad.points[target]
        V[t] /= np.linalg.norm(V[t])
        bad._unit_vertices = V
        with pytest.raises(DegenerateInputError, match="would be wrong"):
            bad._verify_delaunay()
        monkeypatch.setattr(voronoi_module, "empty_circle_violations",
                            lambda *a: real_local(*a) * 0)  # flags the short edges, counts 0
        if where == "near":
            with pytest.raises(DegenerateInputError, match="would be wrong"):
                bad._verify_delaunay()
        else:
            bad._verify_delaunay()  # outside the KD-tree's rings: only the local test sees it
        monkeypatch.setattr(voronoi_module, "empty_circle_violations", real_local)


def test_unverified_without_short_edges(monkeypatch):
    calls = []
    monkeypatch.setattr(SphereVoronoi, "_verify_delaunay", lambda self: calls.append(1))
    SphereVoronoi(random_sphere(500, seed=4))
    assert calls == []
