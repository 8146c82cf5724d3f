"""Mesh norm (covering radius): exact from Voronoi vertices, and the paper's sampled estimate."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sphcvt.errors import InputError
from sphcvt.meshnorm import HEXAGONAL_CONSTANT, mesh_norm, mesh_norm_sampled
from sphcvt.sphere.pointsets import fibonacci, icosahedral, uniform_random
from sphcvt.sphere.voronoi import SphereVoronoi

from _interp_helpers import TETRAHEDRON


def test_regular_tetrahedron_is_arccos_one_third():
    # the farthest points are the face centres -x_opp, at arccos(1/3) from their face's vertices
    h, where = mesh_norm(TETRAHEDRON, return_point=True)
    assert h == pytest.approx(math.acos(1 / 3), abs=1e-14)
    assert np.abs(TETRAHEDRON @ where).max() == pytest.approx(1.0)  # antipode of a vertex
    assert mesh_norm_sampled(TETRAHEDRON) <= h


def test_octahedron_cube_and_icosahedron():
    octa = np.vstack([np.eye(3), -np.eye(3)])
    assert mesh_norm(octa) == pytest.approx(math.acos(1 / math.sqrt(3)), abs=1e-14)
    cube = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) / math.sqrt(3)
    assert mesh_norm(cube) == pytest.approx(math.acos(1 / math.sqrt(3)), abs=1e-14)
    # icosahedron: farthest points are the face centres; circumradius of a face
    ico = icosahedral(0)
    g = (1 + math.sqrt(5)) / 2
    expected = math.acos(g ** 2 / math.sqrt(3) / math.sqrt(1 + g ** 2))
    assert mesh_norm(ico) == pytest.approx(expected, abs=1e-13)


def test_sampled_is_below_exact_and_converges():
    x = uniform_random(300, 7)
    h = mesh_norm(x)
    errors = []
    for m in (500, 5_000, 50_000):
        hs = mesh_norm_sampled(x, samples=m)
        assert hs <= h + 1e-15
        # triangle inequality: h - h_M <= covering radius of the sample set
        assert h - hs <= mesh_norm(fibonacci(m)) + 1e-12
        errors.append(h - hs)
    assert errors[-1] < errors[0] / 5


def test_rotation_invariance_and_radius():
    x = uniform_random(100, 1)
    q, _ = np.linalg.qr(np.random.default_rng(2).standard_normal((3, 3)))
    assert mesh_norm(x @ q.T) == pytest.approx(mesh_norm(x), abs=1e-13)
    assert mesh_norm(6371.0 * x, radius=6371.0) == pytest.approx(mesh_norm(x), abs=1e-12)
    d = SphereVoronoi(x)
    assert mesh_norm(x, diagram=d) == mesh_norm(x)


def test_points_in_a_hemisphere_antipode_and_long_arc_candidates():
    # exactness also when h >= π/2: compare with dense sampling (error bounded by its spacing)
    x = uniform_random(400, 3)
    bound = mesh_norm(fibonacci(60_000))
    for cap in (x[x[:, 2] > 0.0], x[x[:, 2] > 0.8]):
        h = mesh_norm(cap)
        hs = mesh_norm_sampled(cap, samples=60_000)
        assert hs <= h + 1e-15
        assert h - hs <= bound
        assert h > math.pi / 2
    # a cap around the north pole: the farthest point is the south pole region
    assert mesh_norm(x[x[:, 2] > 0.8], return_point=True)[1][2] < -0.9


def test_ccvt_like_sets_are_near_the_hexagonal_constant():
    # the icosahedral grid is the most uniform family: h sqrt(k) close to 2.2
    x = icosahedral(3)
    assert 2.2 < mesh_norm(x) * math.sqrt(len(x)) < 2.6
    assert HEXAGONAL_CONSTANT == pytest.approx(2.199, abs=1e-3)


def _sampled_bound(pts, h, m=200_000):
    # the sampled estimate is below h and within the samples' own covering radius of it
    hs = mesh_norm_sampled(pts, samples=m)
    assert hs <= h + 1e-12 and h - hs < 0.02


def test_few_points_and_points_on_one_circle():
    # no Voronoi diagram: the poles of the circle, antipodes and long-arc midpoints
    rng = np.random.default_rng(7)
    z = np.array([0.0, 0.0, 1.0])
    assert mesh_norm(z[None, :]) == pytest.approx(math.pi, abs=1e-15)
    a = 0.7  # two points an angle a apart: the long-arc midpoint, pi - a/2 from both
    two = np.array([[0, 0, 1], [math.sin(a), 0, math.cos(a)]])
    h, where = mesh_norm(two, return_point=True)
    assert h == pytest.approx(math.pi - a / 2, abs=1e-14)
    assert abs(where @ two[0] - where @ two[1]) < 1e-14
    assert mesh_norm(np.array([z, -z])) == pytest.approx(math.pi / 2, abs=1e-14)
    # three points: the two circumcentres of the triangle are the Voronoi vertices
    three = np.eye(3)
    assert mesh_norm(three) == pytest.approx(math.acos(-1 / math.sqrt(3)), abs=1e-14)
    c = 0.8
    for k in (3, 5, 9):
        r = Rotation.random(random_state=rng).as_matrix()
        # k regular points on a small circle at height c: the far pole, pi - arccos(c) away
        t = rng.uniform(0, 2 * math.pi) + 2 * math.pi * np.arange(k) / k
        pts = np.stack([0.6 * np.cos(t), 0.6 * np.sin(t), np.full(k, c)], axis=1) @ r.T
        h = mesh_norm(pts)
        assert h == pytest.approx(math.pi - math.acos(c), abs=1e-12)
        _sampled_bound(pts, h)
        # k random points on it: no closed form, bounded by the sampled estimate
        t = rng.uniform(0, 2 * math.pi, k)
        pts = np.stack([0.6 * np.cos(t), 0.6 * np.sin(t), np.full(k, c)], axis=1) @ r.T
        h = mesh_norm(pts)
        assert h >= math.pi - math.acos(c) - 1e-12
        _sampled_bound(pts, h)
    # on a great circle with a gap wider than pi: the long-arc midpoint of the gap's ends
    t = np.array([0.0, 0.5, 1.0, 2.0])
    pts = np.stack([np.cos(t), np.sin(t), 0 * t], axis=1)
    h = mesh_norm(pts)
    assert h == pytest.approx(math.pi - 1.0, abs=1e-14)  # half of the 2 pi - 2 arc, from 0 or 2
    _sampled_bound(pts, h)
    # a repeated point counts once; with ties the answer is the distinct set's
    tet_twice = np.concatenate([TETRAHEDRON, TETRAHEDRON[:2]])
    assert mesh_norm(tet_twice) == pytest.approx(math.acos(1 / 3), abs=1e-14)


def test_bad_input():
    with pytest.raises(InputError):
        mesh_norm(np.ones((3, 3)))
    with pytest.raises(InputError, match="sphere"):
        mesh_norm_sampled(2 * TETRAHEDRON)
    with pytest.raises(InputError, match="samples"):
        mesh_norm_sampled(TETRAHEDRON, samples=0)
    with pytest.raises(TypeError, match="diagram"):
        mesh_norm(TETRAHEDRON, diagram="x")
    with pytest.raises(InputError, match="origin"):
        mesh_norm_sampled(TETRAHEDRON, samples=np.zeros((2, 3)))


def test_two_point_maximum_off_the_voronoi_vertices():
    # A, B span the smallest cap containing the set; the farthest point is the long-arc midpoint
    # of A and B (the south pole), at pi - a, which is not a Voronoi vertex.
    a = 0.6
    s, c = math.sin(a), math.cos(a)
    pts = np.array([[s, 0, c], [-s, 0, c], [0, 0.3 * s, 1], [0, -0.3 * s, 1], [0.1, 0.05, 1]])
    pts /= np.linalg.norm(pts, axis=1)[:, None]
    d = SphereVoronoi(pts)
    h_vertices = max(np.arccos(np.clip(d.unit_vertices @ pts.T, -1, 1)).min(axis=1))
    h, where = mesh_norm(pts, diagram=d, return_point=True)
    assert h == pytest.approx(math.pi - a, abs=1e-12)
    assert h > h_vertices + 1e-3
    np.testing.assert_allclose(where, [0, 0, -1], atol=1e-12)


def test_a_diagram_of_other_points_is_refused():
    # mesh_norm and evaluate gave the other diagram's answers for the points given
    from sphcvt.sphere.energy import evaluate

    p, q = fibonacci(50), fibonacci(60)
    d = SphereVoronoi(q)
    for f in (lambda: mesh_norm(p, diagram=d), lambda: evaluate(p, diagram=d),
              lambda: evaluate(3 * q, radius=3.0, diagram=d)):
        with pytest.raises(InputError, match="diagram"):
            f()
    assert mesh_norm(q, diagram=d) == mesh_norm(q)
    assert evaluate(q, diagram=d).energy == evaluate(q).energy


def test_a_tiny_cluster_and_a_chain_of_near_duplicates_are_exact():
    # a cluster 1e-6 wide is flat to the one-circle test: the circle's pole was 1.5e-7 off the
    # farthest point; a chain of points 2.5e-8 apart lost its far end when repeats were
    # dropped transitively.  Reference: the sampled estimate on a dense cap around the answer
    # (always below h), and its own convergence
    rng = np.random.default_rng(4)
    for _ in range(5):
        p = rng.normal(size=(6, 3)) * 1e-6 + [0, 0, 1]
        p /= np.linalg.norm(p, axis=1)[:, None]
        h, where = mesh_norm(p, return_point=True)
        q = rng.normal(size=(200_000, 3)) * 1e-7 + where
        q /= np.linalg.norm(q, axis=1)[:, None]
        hs = mesh_norm_sampled(p, samples=q)
        assert hs <= h + 1e-15 and h - hs < 2e-9   # the pole was 1.5e-7 below
    t = TETRAHEDRON.copy()
    t[0] = (t[0] + [0.1, 0, 0]) / np.linalg.norm(t[0] + [0.1, 0, 0])  # one farthest point
    far = mesh_norm(t, return_point=True)[1]
    a = t[np.argmax(t @ far)]              # a nearest vertex; the chain runs towards far
    d = far - (far @ a) * a
    d /= np.linalg.norm(d)
    chain = a + 2.5e-8 * np.arange(1, 21)[:, None] * d
    chain /= np.linalg.norm(chain, axis=1)[:, None]
    pts = np.vstack([t, chain])
    h, where = mesh_norm(pts, return_point=True)
    q = rng.normal(size=(200_000, 3)) * 1e-7 + where
    q /= np.linalg.norm(q, axis=1)[:, None]
    hs = mesh_norm_sampled(pts, samples=q)
    assert hs <= h + 1e-15 and h - hs < 2e-9


def test_a_diagram_built_with_normalize_from_the_points_is_theirs():
    rng = np.random.default_rng(0)
    off = fibonacci(100) * (1 + 1e-3 * rng.random((100, 1)))
    d = SphereVoronoi(off, normalize=True)
    assert mesh_norm(off / np.linalg.norm(off, axis=1)[:, None], diagram=d) == \
        mesh_norm(d.points, diagram=d)
    from sphcvt.sphere.energy import evaluate

    assert evaluate(off, diagram=d).energy == evaluate(d.points).energy
