"""spherical_delaunay: the compiled incremental hull against qhull and against the mathematics.

Independent checks: every triangle's circumcap is empty (no point strictly beyond its plane),
Euler's formula, the spherical triangle areas add up to 4 pi, the neighbour table is that of a
closed surface; and exact equality with qhull's hull wherever no four points are co-circular
(where they are, the edges that every Delaunay triangulation shares agree).
"""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from sphcvt import SphereVoronoi
from sphcvt.errors import DegenerateInputError, InputError
from sphcvt.sphere import voronoi as voronoi_module
from sphcvt.sphere.delaunay import (DelaunayRefused, insertion_order, orient3d,
                                    spherical_delaunay)
from sphcvt.sphere.pointsets import icosahedral
from sphcvt.sphere.voronoi import spherical_triangle_area

from conftest import random_rotation, random_sphere
from test_voronoi import platonic


# ----------------------------------------------------------------------------- helpers
def canonical(tri):
    """Triangles as a set of vertex triples rotated to start at the smallest index."""
    t = np.asarray(tri)
    k = np.argmin(t, axis=1)
    r = np.arange(len(t))
    return set(map(tuple, np.stack([t[r, k], t[r, (k + 1) % 3], t[r, (k + 2) % 3]],
                                   1).tolist()))


def qhull_triangles(x):
    h = ConvexHull(x)
    t = h.simplices.copy()
    a, b, c = x[t[:, 0]], x[t[:, 1]], x[t[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), h.equations[:, :3]) < 0
    t[flip, 1], t[flip, 2] = t[flip, 2].copy(), t[flip, 1].copy()
    return t


def beyond(x, tri):
    """(nt, n) det[a - d, b - d, c - d] / (|b - a| |c - a| |d - a|): negative where d is beyond
    the plane of abc (a scale-free sine of d's elevation over the plane)."""
    a, b, c = (x[tri[:, j]][:, None, :] - x[None, :, :] for j in range(3))
    det = np.einsum("tij,tij->ti", a, np.cross(b, c))
    ab = np.linalg.norm(b - a, axis=2)
    ac = np.linalg.norm(c - a, axis=2)
    ad = np.linalg.norm(a, axis=2)
    return det / np.maximum(ab * ac * ad, 1e-300)


def check_triangulation(x, tri, nbr):
    """Closed, oriented, every point a vertex, empty circumcaps; returns whether the origin is
    inside the hull."""
    n = len(x)
    nt = len(tri)
    assert tri.dtype == np.int64 and nbr.dtype == np.int64
    assert tri.shape == (2 * n - 4, 3) and nbr.shape == tri.shape
    # Euler: V - E + F = 2 with E = 3F/2 (every edge in two triangles)
    edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    uniq, cnt = np.unique(edges, axis=0, return_counts=True)
    assert (cnt == 2).all()
    assert n - len(uniq) + nt == 2
    assert (np.bincount(tri.ravel(), minlength=n) >= 3).all()
    # neighbours: the triangle across the edge opposite corner k holds that edge reversed
    for k in range(3):
        p, q = tri[:, (k + 1) % 3], tri[:, (k + 2) % 3]
        u = nbr[:, k]
        assert (u != np.arange(nt)).all()
        back = np.zeros(nt, bool)
        for j in range(3):
            back |= (tri[u, (j + 1) % 3] == q) & (tri[u, (j + 2) % 3] == p) & (
                nbr[u, j] == np.arange(nt))
        assert back.all()
    # empty circumcaps: no point strictly beyond any facet's plane (outward = (b-a) x (c-a)),
    # and some point strictly inside (so the facet is not turned over)
    det = beyond(x, tri)
    assert det.min() >= -1e-10
    assert (det.max(axis=1) > 1e-10).all()
    # when the origin is inside the hull, the spherical triangles tile the sphere
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    origin_inside = bool((np.einsum("ij,ij->i", a, np.cross(b - a, c - a)) > 0).all())
    if origin_inside:
        assert np.sum(spherical_triangle_area(a, b, c)) == pytest.approx(4 * np.pi, rel=1e-12)
    return origin_inside


def strict_edges(x, tri, nbr, rel=1e-9):
    """Edges whose two triangles are not co-circular: in every Delaunay triangulation."""
    out = set()
    for t in range(len(tri)):
        for k in range(3):
            u = nbr[t, k]
            p, q = tri[t, (k + 1) % 3], tri[t, (k + 2) % 3]
            d = [v for v in tri[u] if v != p and v != q][0]
            a, b, c = x[tri[t]]
            det = np.linalg.det(np.array([a - x[d], b - x[d], c - x[d]]))
            scale = np.linalg.norm(b - a) * np.linalg.norm(c - a) * np.linalg.norm(x[d] - a)
            if abs(det) > rel * scale:
                out.add((min(p, q), max(p, q)))
    return out


def nonconvex_edges(x, tri, nbr):
    """Edges (p, q) whose opposite vertex lies beyond the triangle's plane, decided in exact
    rational arithmetic where floating point is not clear.  A closed triangulated surface with
    none is the convex hull (locally convex everywhere)."""
    opp = np.empty_like(tri)
    for k in range(3):
        p, q = tri[:, (k + 1) % 3], tri[:, (k + 2) % 3]
        tu = tri[nbr[:, k]]
        opp[:, k] = np.where((tu != p[:, None]) & (tu != q[:, None]), tu, -1).max(axis=1)
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    bad = set()
    for k in range(3):
        d = x[opp[:, k]]
        det = np.einsum("ij,ij->i", a - d, np.cross(b - d, c - d))
        for t in np.flatnonzero(det < 1e-8):
            if det[t] < -1e-8 or exact_orient(a[t], b[t], c[t], d[t]) < 0:
                p, q = sorted((int(tri[t, (k + 1) % 3]), int(tri[t, (k + 2) % 3])))
                bad.add((p, q))
    return bad


def _oriented_qhull(x):
    h = ConvexHull(x)
    t = h.simplices.astype(np.int64)
    nb = h.neighbors.astype(np.int64)
    a, b, c = x[t[:, 0]], x[t[:, 1]], x[t[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), h.equations[:, :3]) < 0
    t[flip, 1], t[flip, 2] = t[flip, 2].copy(), t[flip, 1].copy()
    nb[flip, 1], nb[flip, 2] = nb[flip, 2].copy(), nb[flip, 1].copy()
    return t, nb


def edge_quadruples(tri, nbr):
    """{edge (p, q), p < q: the four points of its two triangles}."""
    out = {}
    for t in range(len(tri)):
        for k in range(3):
            p, q = int(tri[t, (k + 1) % 3]), int(tri[t, (k + 2) % 3])
            d = [int(v) for v in tri[nbr[t, k]] if v != p and v != q][0]
            out[(min(p, q), max(p, q))] = (int(tri[t, k]), p, q, d)
    return out


def cocircularity(x, quad):
    """|det[a-d, b-d, c-d]| / (|b-a| |c-a| |d-a| max(...)): O(1) for points in general
    position at any scale, zero for four co-circular points."""
    a, b, c, d = x[list(quad)]
    det = abs(np.linalg.det(np.array([a - d, b - d, c - d])))
    lengths = [np.linalg.norm(b - a), np.linalg.norm(c - a), np.linalg.norm(d - a)]
    return det / (np.prod(lengths) * max(lengths))


def assert_same_as_qhull(x, tri, nbr, *, tie=1e-3):
    """Ours is exactly convex; it equals qhull's hull except across edges whose four points are
    co-circular to within qhull's floating-point precision (``tie``) or next to where qhull's
    own hull is (exactly) not convex."""
    assert not nonconvex_edges(x, tri, nbr)
    qt, qn = _oriented_qhull(x)
    ours = edge_quadruples(tri, nbr)
    theirs = edge_quadruples(qt, qn)
    diff = set(ours) ^ set(theirs)
    if diff:
        wrong = {v for e in nonconvex_edges(x, qt, qn) for v in theirs[e]}
        for e in diff:
            quad = ours[e] if e in ours else theirs[e]
            assert cocircularity(x, quad) < tie or wrong & set(quad), e


def lat_lon_with_poles():
    lat = np.radians(np.arange(-80, 81, 10.0))
    lon = np.radians(np.arange(0, 360, 15.0))
    la, lo = np.meshgrid(lat, lon)
    pts = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)],
                   -1).reshape(-1, 3)
    return np.vstack([pts, [[0, 0, 1], [0, 0, -1]]])


def exact_orient(a, b, c, d):
    m = [[Fraction(float(p[i])) - Fraction(float(d[i])) for i in range(3)] for p in (a, b, c)]
    det = (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
           - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
           + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
    return (det > 0) - (det < 0)


# ----------------------------------------------------------------------------- predicates
def test_orient3d_matches_exact_rationals_on_near_degenerate_quadruples():
    rng = np.random.default_rng(0)
    undecided = 0
    for _ in range(300):
        a, b, c = rng.standard_normal((3, 3))
        s, t = rng.random(2)
        d = a + s * (b - a) + t * (c - a)  # coplanar up to rounding
        d = d + rng.integers(-2, 3) * np.spacing(d)  # a few ulps either side
        ref = exact_orient(a, b, c, d)
        undecided += ref == 0 or abs(np.linalg.det(np.array([a - d, b - d, c - d]))) < 1e-14
        assert orient3d(a, b, c, d) == ref
    assert undecided > 100  # the exact stage was exercised


def test_orient3d_exactly_coplanar_and_signs():
    a, b, c = np.eye(3)
    assert orient3d(a, b, c, [1.0, 1.0, -1.0]) == 0  # on the plane x + y + z = 1
    assert orient3d(a, b, c, [0.0, 0.0, 0.0]) == 1   # the origin: below the plane
    assert orient3d(a, b, c, [1.0, 1.0, 1.0]) == -1
    eps = 2.0**-600  # far below the floating-point filter's resolution
    assert orient3d(a, b, c, [0.5, 0.5, 0.0]) == 0
    assert orient3d(a, b, c, [0.5, 0.5, eps]) == -1
    assert orient3d(a, b, c, [0.5, 0.5, -eps]) == 1
    assert orient3d(a, b, c, [1.0, 1.0, -1.0 + 2.0**-52]) == -1


# ----------------------------------------------------------------------------- against qhull
@pytest.mark.parametrize("n", [4, 5, 7, 20, 300, 3000])
def test_random_points_same_as_qhull(n):
    x = random_sphere(n, seed=n)
    tri, nbr = spherical_delaunay(x)
    assert canonical(tri) == canonical(qhull_triangles(x))
    if n <= 300:
        assert check_triangulation(x, tri, nbr) or n < 20


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_hemisphere_same_as_qhull(seed):
    x = random_sphere(200, seed=seed)
    x[:, 2] = np.abs(x[:, 2]) + 1e-3
    x /= np.linalg.norm(x, axis=1)[:, None]
    tri, nbr = spherical_delaunay(x)
    assert canonical(tri) == canonical(qhull_triangles(x))
    check_triangulation(x, tri, nbr)
    # the base facets (those facing the empty hemisphere) have caps larger than a hemisphere
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    assert (np.einsum("ij,ij->i", a, np.cross(b - a, c - a)) < 0).any()


@pytest.mark.parametrize("cap", [1e-1, 1e-3, 1e-5])
def test_points_in_a_small_cap_same_as_qhull(cap):
    rng = np.random.default_rng(4)
    x = np.column_stack([cap * rng.standard_normal((150, 2)), np.ones(150)])
    x /= np.linalg.norm(x, axis=1)[:, None]
    x = x @ random_rotation(5).T
    tri, nbr = spherical_delaunay(x)
    check_triangulation(x, tri, nbr)
    assert_same_as_qhull(x, tri, nbr)


def test_clusters_and_spread_points_same_as_qhull():
    rng = np.random.default_rng(6)
    spread = random_sphere(300, seed=7)
    centres = spread[:5]
    clusters = [c + s * rng.standard_normal((40, 3)) for c, s in zip(centres,
                                                                      [1e-2, 1e-3, 1e-4, 1e-5,
                                                                       1e-6])]
    x = np.vstack([spread] + clusters)
    x /= np.linalg.norm(x, axis=1)[:, None]
    tri, nbr = spherical_delaunay(x)
    check_triangulation(x, tri, nbr)
    assert_same_as_qhull(x, tri, nbr)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(4, 400), seed=st.integers(0, 10**6), squash=st.floats(0.0, 0.999),
       shift=st.floats(-0.9, 0.9))
def test_property_random_sets_same_as_qhull(n, seed, squash, shift):
    x = np.random.default_rng(seed).standard_normal((n, 3))
    x[:, 2] = x[:, 2] * (1 - squash) + shift  # flattened, or pushed towards a pole
    x /= np.linalg.norm(x, axis=1)[:, None]
    if np.linalg.eigvalsh(np.cov(x.T))[0] < 1e-10:
        return  # (numerically) on one circle: refused, tested below
    tri, nbr = spherical_delaunay(x)
    check_triangulation(x, tri, nbr)
    assert canonical(tri) == canonical(qhull_triangles(x))


# ----------------------------------------------------------------------------- co-circular sets
@pytest.mark.parametrize("name", ["tetrahedron", "octahedron", "cube", "icosahedron",
                                  "dodecahedron"])
def test_platonic_solids(name):
    x = platonic(name)
    tri, nbr = spherical_delaunay(x)
    check_triangulation(x, tri, nbr)
    assert strict_edges(x, tri, nbr) == strict_edges(x, *_oriented_qhull(x))


@pytest.mark.parametrize("rot", [None, 3])
def test_lat_lon_grid_with_poles(rot):
    x = lat_lon_with_poles()
    if rot is not None:
        x = x @ random_rotation(rot).T
    tri, nbr = spherical_delaunay(x)
    check_triangulation(x, tri, nbr)
    strict = strict_edges(x, tri, nbr)
    assert strict == strict_edges(x, *_oriented_qhull(x))
    # the ring edges are strict; each pole is joined to its whole ring of 24 points
    deg = np.bincount(tri.ravel())
    assert deg[-1] >= 24 and deg[-2] >= 24


@pytest.mark.parametrize("level", [1, 3])
def test_icosahedral_grids(level):
    x = icosahedral(level) @ random_rotation(level).T
    tri, nbr = spherical_delaunay(x)
    check_triangulation(x, tri, nbr)
    assert strict_edges(x, tri, nbr) == strict_edges(x, *_oriented_qhull(x))


# ----------------------------------------------------------------------------- invariance
def test_permutation_and_rotation_invariance():
    x = random_sphere(500, seed=11)
    tri, _ = spherical_delaunay(x)
    perm = np.random.default_rng(12).permutation(len(x))
    tri2, _ = spherical_delaunay((x @ random_rotation(13).T)[perm])
    assert canonical(perm[tri2]) == canonical(tri)


def test_insertion_order_is_a_deterministic_permutation():
    x = random_sphere(5000, seed=14)
    o = insertion_order(x)
    assert np.array_equal(np.sort(o), np.arange(len(x)))
    assert np.array_equal(o, insertion_order(x))
    # consecutive points of the last round (half of them) are close: a space-filling curve
    tail = x[o[len(x) // 2:]]
    step = np.linalg.norm(np.diff(tail, axis=0), axis=1)
    assert np.median(step) < 0.1


# ----------------------------------------------------------------------------- errors
def test_duplicates_are_named():
    x = random_sphere(30, seed=15)
    x = np.vstack([x, x[4]])
    with pytest.raises(DegenerateInputError, match=r"duplicate.*\(4, 30\)"):
        spherical_delaunay(x)
    near = random_sphere(30, seed=16)
    near[7] = near[2] + 1e-13
    near[7] /= np.linalg.norm(near[7])
    with pytest.raises(DegenerateInputError, match=r"\(2, 7\)"):
        spherical_delaunay(near)
    tri, nbr = spherical_delaunay(near, check_duplicates=False)  # distinct: triangulated
    check_triangulation(near, tri, nbr)


def test_one_circle_is_refused():
    t = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], 1)
    with pytest.raises(DegenerateInputError, match="one circle"):
        spherical_delaunay(ring)
    small = np.stack([0.6 * np.cos(t), 0.6 * np.sin(t), np.full_like(t, 0.8)], 1)
    with pytest.raises(DegenerateInputError, match="one circle"):
        spherical_delaunay(small)


def test_bad_arguments_are_named():
    with pytest.raises(InputError, match=r"unit_points must have shape \(n, 3\)"):
        spherical_delaunay(np.zeros((5, 2)))
    with pytest.raises(InputError, match="at least 4 points"):
        spherical_delaunay(random_sphere(3))
    bad = random_sphere(10)
    bad[3, 0] = np.nan
    with pytest.raises(InputError, match=r"NaN or inf \(rows \[3\]\)"):
        spherical_delaunay(bad)
    with pytest.raises(InputError, match="unit vectors.*row 0"):
        spherical_delaunay(2 * random_sphere(10))


def test_point_inside_the_hull_is_refused_not_misplaced():
    # a 4x4 patch at 2e-9 spacing: distinct (above the duplicate tolerance), but flatter than
    # rounding, so some points fall inside the hull of their neighbours
    base = random_sphere(50, seed=3)
    c = base[0]
    t1 = np.cross(c, [0, 0, 1.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(c, t1)
    g = np.array([[i, j] for i in range(4) for j in range(4)]) * 2e-9
    patch = c + g[:, :1] * t1 + g[:, 1:] * t2
    x = np.vstack([base[1:], patch / np.linalg.norm(patch, axis=1)[:, None]])
    with pytest.raises(DelaunayRefused, match="inside the convex hull"):
        spherical_delaunay(x)
    assert issubclass(DelaunayRefused, DegenerateInputError)


# ----------------------------------------------------------------------------- SphereVoronoi
def test_sphere_voronoi_uses_it_and_falls_back_to_qhull(monkeypatch):
    x = random_sphere(400, seed=17)
    vor = SphereVoronoi(x)
    assert canonical(vor.triangles) == canonical(qhull_triangles(x))
    check_triangulation(x, vor.triangles, vor.triangle_neighbors)

    def refuse(unit, **kw):
        raise DelaunayRefused("test")

    monkeypatch.setattr(voronoi_module, "triangulate_unit", refuse)
    ref = SphereVoronoi(x)
    assert canonical(ref.triangles) == canonical(vor.triangles)
    # same cells, same areas (the triangle numbering may differ)
    np.testing.assert_allclose(ref.areas, vor.areas, rtol=1e-12)
    assert np.array_equal(ref.cell_ptr, vor.cell_ptr)
    for i in range(0, 400, 23):
        a = set(ref.cell_neighbors[ref.cell_ptr[i]:ref.cell_ptr[i + 1]].tolist())
        b = set(vor.cell_neighbors[vor.cell_ptr[i]:vor.cell_ptr[i + 1]].tolist())
        assert a == b
    check_triangulation(x, ref.triangles, ref.triangle_neighbors)


@pytest.mark.parametrize("radius", [1.0, 6.371e6])
def test_sphere_voronoi_of_degenerate_sets(radius):
    for x in (lat_lon_with_poles(), platonic("cube"), icosahedral(2)):
        vor = SphereVoronoi(radius * x, radius=radius)
        assert vor.areas.sum() == pytest.approx(4 * np.pi * radius**2, rel=1e-12)
        assert vor.n_cells - vor.n_edges + vor.n_vertices == 2
        check_triangulation(x, vor.triangles, vor.triangle_neighbors)


def test_cell_areas_beyond_a_hemisphere_and_per_triangle_sums():
    # one generator at the north pole, four in a small square round the south pole: its cell
    # is nearly a hemisphere, the largest a spherical Voronoi cell can be (cell areas are
    # products of complex numbers with turns of pi counted; check them against plain sums of
    # the fan triangles' areas)
    s = 1e-4
    x = np.array([[0, 0, 1.0], [s, s, -1], [-s, s, -1], [-s, -s, -1], [s, -s, -1]])
    x /= np.linalg.norm(x, axis=1)[:, None]
    for pts in (x, np.vstack([x, random_sphere(30, seed=18)])):
        vor = SphereVoronoi(pts)
        z = vor.points[vor.cell_index]
        a = vor.vertices[vor.cell_vertices]
        ref = np.bincount(vor.cell_index, minlength=len(pts),
                          weights=spherical_triangle_area(z, a, a[vor.next_position]))
        np.testing.assert_allclose(vor.areas, ref, rtol=1e-13)
        assert vor.areas.sum() == pytest.approx(4 * np.pi, rel=1e-13)
    big = SphereVoronoi(x).areas[0]
    assert 2 * np.pi * (1 - 1e-3) < big < 2 * np.pi
