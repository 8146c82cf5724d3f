"""Planar convex polygons: clipped Voronoi cells, exact moments, every optimizer unchanged."""

import numpy as np
import pytest

import sphcvt
from sphcvt import Polygon
from sphcvt.errors import DegenerateInputError, InputError
from sphcvt.optimize import METHODS, StopRule, run


def _grid(k):
    g = np.stack(np.meshgrid(np.arange(k), np.arange(k), indexing="ij"), -1).reshape(-1, 2)
    return (g + 0.5) / k


def test_constructors():
    sq = Polygon.square()
    assert sq.area == pytest.approx(1.0) and sq.euler_characteristic == 1
    r = Polygon.rectangle(2.0, 0.5)
    np.testing.assert_allclose(r.vertices, [[0, 0], [2, 0], [2, 0.5], [0, 0.5]])
    h = Polygon.regular(6, 2.0)
    np.testing.assert_allclose(h.vertices[0], [2.0, 0.0])
    assert h.area == pytest.approx(1.5 * np.sqrt(3) * 4.0, rel=1e-14)
    # clockwise input is stored counter-clockwise
    cw = Polygon(sq.vertices[::-1])
    assert cw.area == pytest.approx(1.0)
    assert cw == sq or np.allclose(np.sort(cw.vertices, 0), np.sort(sq.vertices, 0))


@pytest.mark.parametrize("vertices,match", [
    ([[0, 0], [1, 0]], "at least 3 vertices"),
    ([[0, 0], [1, 0], [1, 0], [0, 1]], "same point"),
    ([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]], "not convex"),
    ([[0, 0], [1, 0], [2, 0], [1, 1]], "line of its neighbours"),
    ([[0, 0], [1, 1], [2, 2]], "line|no area"),
    ([[0, 0], [1, np.nan], [0, 1]], "NaN"),
])
def test_bad_polygons(vertices, match):
    with pytest.raises(InputError, match=match):
        Polygon(vertices)


def test_bad_points():
    sq = Polygon.square()
    with pytest.raises(InputError, match="must lie in the polygon"):
        sq.validate_points([[0.5, 0.5], [1.5, 0.5]])
    with pytest.raises(InputError, match="shape"):
        sq.validate_points(np.zeros((3, 3)))
    with pytest.raises(DegenerateInputError, match="duplicate"):
        sq.validate_points([[0.5, 0.5], [0.5, 0.5]])
    # points outside by less than the tolerance are moved onto the boundary
    p = sq.validate_points([[1.0 + 1e-12, 0.5]])
    np.testing.assert_array_equal(p, [[1.0, 0.5]])


def test_single_cell_is_the_polygon():
    sq = Polygon.square()
    z = np.array([[0.3, 0.6]])
    ev = sq.evaluate(z)
    assert ev.areas[0] == pytest.approx(1.0, rel=1e-14)
    np.testing.assert_allclose(ev.moments.first_moment, [[0.5, 0.5]], rtol=1e-14)
    # polar moment of the unit square about z: 1/6 + |c - z|^2
    assert ev.energy == pytest.approx(1 / 6 + 0.2**2 + 0.1**2, rel=1e-14)


def test_grid_cells_are_exact_squares():
    sq = Polygon.square()
    ev = sq.evaluate(_grid(4))
    np.testing.assert_allclose(ev.areas, 1 / 16, rtol=1e-13)
    assert ev.energy == pytest.approx(16 * (1 / 4) ** 4 / 6, rel=1e-13)
    assert ev.r_max < 1e-13  # a CVT: every generator at its centroid
    # adjacency: the 4x4 grid has 2 * 4 * 3 = 24 shared edges (corner contacts have length 0)
    d = ev.diagram
    assert len(d.edge_cells) == 24


def test_cells_tile_and_satisfy_the_voronoi_property():
    P = Polygon.regular(7, 1.5)
    z = P.sample(300, None, 3)
    d = P.tessellate(z)
    assert d.areas.sum() == pytest.approx(P.area, rel=1e-12)
    assert (d.areas > 0).all()
    # every corner of cell i is no closer to another generator than to z_i
    from scipy.spatial import cKDTree

    owner = np.repeat(np.arange(len(z)), d.cell_sizes)
    dist, _ = cKDTree(z).query(d.vertices)
    own = np.linalg.norm(d.vertices - z[owner], axis=1)
    assert np.all(own <= dist + 1e-12)
    # corners on a bisector edge are equidistant from both generators
    nb = d.cell_neighbors
    inner = nb >= 0
    a = np.linalg.norm(d.vertices[inner] - z[owner[inner]], axis=1)
    b = np.linalg.norm(d.vertices[inner] - z[nb[inner]], axis=1)
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_constant_density_moments_match_quadrature():
    P = Polygon.regular(5, 1.0)
    z = P.sample(80, None, 1)
    exact = P.evaluator(None).evaluate(z)
    rule = P.evaluator(lambda x: np.ones(len(x)), degree=2).evaluate(z)
    np.testing.assert_allclose(rule.moments.mass, exact.moments.mass, rtol=1e-12)
    np.testing.assert_allclose(rule.moments.first_moment, exact.moments.first_moment,
                               rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(rule.moments.energy, exact.moments.energy, rtol=1e-11)


def test_variable_density_against_monte_carlo():
    sq = Polygon.square()
    rho = lambda x: np.exp(-3.0 * ((x[:, 0] - 0.2) ** 2 + x[:, 1] ** 2))  # noqa: E731
    z = sq.sample(12, None, 5)
    ev = sq.evaluator(rho, degree=8).evaluate(z)
    rng = np.random.default_rng(0)
    x = rng.random((2_000_000, 2))
    from scipy.spatial import cKDTree

    _, owner = cKDTree(z).query(x)
    w = rho(x)
    mass = np.bincount(owner, weights=w, minlength=12) / len(x)
    np.testing.assert_allclose(ev.moments.mass, mass, rtol=0.01)


def test_gradient_matches_finite_differences():
    P = Polygon.regular(6, 1.0)
    z = P.sample(40, None, 2) * 0.9
    ev = P.evaluator(None).evaluate(z)
    rng = np.random.default_rng(0)
    d = rng.standard_normal(z.shape) * 1e-3
    h = 1e-3
    fp = P.evaluator(None).evaluate(z + h * d).energy
    fm = P.evaluator(None).evaluate(z - h * d).energy
    assert (fp - fm) / (2 * h) == pytest.approx(float(np.sum(ev.gradient * d)), rel=1e-6)


def test_energy_invariant_under_rigid_motions():
    P = Polygon.regular(5, 1.0)
    z = P.sample(50, None, 4)
    t = 0.7
    Q = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    shift = np.array([3.0, -2.0])
    P2 = Polygon(P.vertices @ Q.T + shift)
    a = P.evaluate(z)
    b = P2.evaluate(z @ Q.T + shift)
    assert b.energy == pytest.approx(a.energy, rel=1e-12)
    np.testing.assert_allclose(b.gradient, a.gradient @ Q.T, atol=1e-13)


def test_sampler_is_uniform_by_area():
    tri = Polygon([[0, 0], [1, 0], [0, 1]])
    x = tri.sample(200_000, None, 8)
    assert tri.outside_distance(x).max() <= 0
    # the marginal of x on the right triangle has density 2 (1 - x)
    from scipy.stats import kstest

    assert kstest(x[:, 0], lambda s: 1 - (1 - s) ** 2).pvalue > 1e-3


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_runs_on_a_polygon(method):
    P = Polygon.regular(8, 2.0)
    stop = StopRule(tol=1e-4, max_evals=60)
    res = run(method, 120, None, surface=P, stop=stop, rng=1)
    assert res.points.shape == (120, 2)
    assert P.outside_distance(res.points).max() <= 1e-12
    assert res.energy < res.energy_history[0]
    # the reported numbers are those of the final points
    ev = P.evaluate(res.points)
    assert res.energy == pytest.approx(ev.energy, rel=1e-10)
    assert res.r_rms == pytest.approx(ev.r_rms, rel=1e-6)


def test_quasi_newton_reaches_a_tight_tolerance_in_the_square():
    res = run("plbfgs", 200, None, surface=Polygon.square(), stop=StopRule(tol=1e-7), rng=0)
    assert res.converged and res.r_rms <= 1e-7
    # the energy of a planar CVT of n generators is near the hexagonal value 5 / (18 sqrt 3) / n
    hexagonal = 5 / (18 * np.sqrt(3)) / 200
    assert hexagonal < res.energy < 1.1 * hexagonal


def test_multilevel_ends_with_the_exact_count():
    P = Polygon.rectangle(2.0, 1.0)
    res = run("multilevel", 1000, None, surface=P, levels=2, stop=StopRule(tol=1e-5), rng=2)
    assert len(res.points) == 1000 and res.converged
    assert [s["n"] for s in res.info["levels"]][-1] == 1000


def test_polygon_with_a_density():
    P = Polygon.square()
    rho = lambda x: 1.0 + 20.0 * np.exp(-20 * ((x - 0.5) ** 2).sum(1))  # noqa: E731
    res = run("lbfgs", 150, rho, surface=P, stop=StopRule(tol=1e-5), rng=0)
    assert res.converged
    # generators crowd where rho is large
    r = np.linalg.norm(res.points - 0.5, axis=1)
    assert (r < 0.2).mean() > 2 * np.pi * 0.04


def test_radius_and_surface_conflict():
    with pytest.raises(InputError, match="conflicts"):
        run("lloyd", 50, None, surface=Polygon.square(), radius=2.0)
    with pytest.raises(TypeError, match="surface must be"):
        run("lloyd", 50, None, surface="square")
    # the sphere's own radius is consistent
    s = sphcvt.Sphere(2.0)
    res = run("lloyd", 20, None, surface=s, radius=2.0, stop=StopRule(max_evals=2))
    np.testing.assert_allclose(np.linalg.norm(res.points, axis=1), 2.0)


def test_graph_laplacian_counts_boundary_fans_twice():
    # Hateley, Wei & Chen eq. (8): a_ii = sum_j |a_ij| + 2 sum_k mass(tau_k) over boundary fans,
    # so on a grid of squares every diagonal is exactly 2 m_i (the Hessian's), boundary cells too
    from sphcvt.optimize.preconditioners import graph_laplacian

    ev = Polygon.square().evaluate(_grid(5))
    A = graph_laplacian(ev.edges, ev.kite_mass, 25, ev.boundary_mass)
    np.testing.assert_allclose(A.diagonal(), 2 * ev.moments.mass, rtol=1e-12)
    assert ev.boundary_mass.sum() == pytest.approx(4 * 5 * (1 / 25) / 4, rel=1e-12)
    # without the boundary term the boundary rows would be short of 2 m_i
    A0 = graph_laplacian(ev.edges, ev.kite_mass, 25)
    assert (A0.diagonal() < 2 * ev.moments.mass - 1e-12).sum() == 16


def test_the_one_sided_velocity_at_the_boundary_follows_the_fold():
    # a generator on the boundary moved outwards is held on the edge (the retraction folds
    # it onto it): the line search's phi'(0) uses that velocity, not the direction
    sq = Polygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    z = np.array([[0.5, 0.0], [0.5, 0.5], [1.0, 1.0]])
    d = np.array([[0.3, -1.0], [0.3, -1.0], [1.0, 0.5]])
    v = sq.initial_velocity(z, d)
    np.testing.assert_allclose(v, [[0.3, 0.0], [0.3, -1.0], [0.0, 0.0]], atol=1e-12)
    assert sq.has_features
