"""The interval as a surface: cells, moments, gradients, the graph Laplacian of Hateley et al.
eq. (10), sampling, refinement, and every optimizer on it."""

import numpy as np
import pytest

import sphcvt
from sphcvt import Interval
from sphcvt.errors import DegenerateInputError, InputError
from sphcvt.optimize import METHODS, StopRule, run


def gauss(x):
    return np.exp(-10.0 * x[:, 0] ** 2)


def test_constructor_and_geometry():
    I = Interval(-1.0, 3.0)
    assert isinstance(I, sphcvt.Surface) and I.dim == 1 and I.euler_characteristic == 1
    assert I.area == I.length_scale == 4.0
    np.testing.assert_array_equal(I.boundary, [[-1.0], [3.0]])
    assert I.spacing(8) == pytest.approx(0.5)
    assert I == Interval(-1, 3) and I != Interval(-1, 2) and I != sphcvt.Polygon.square()
    with pytest.raises(InputError, match="a < b"):
        Interval(1.0, 1.0)
    with pytest.raises(TypeError, match="a must be a real number"):
        Interval("0", 1)
    with pytest.raises(InputError, match="finite"):
        Interval(0, np.inf)


def test_bad_points():
    I = Interval(0.0, 1.0)
    with pytest.raises(InputError, match=r"must lie in \[0, 1\]"):
        I.validate_points([[0.5], [1.5]])
    with pytest.raises(DegenerateInputError, match="duplicate"):
        I.validate_points([0.2, 0.7, 0.2])
    with pytest.raises(InputError, match="shape"):
        I.validate_points(np.zeros((3, 2)))
    # a flat vector is read as points; a point a hair outside is moved onto the end point
    z = I.validate_points([0.3, 1.0 + 1e-13])
    assert z.shape == (2, 1) and z[1, 0] == 1.0
    np.testing.assert_array_equal(I.validate_points([[2.0]], normalize=True), [[1.0]])


def test_cells_are_the_midpoint_segments():
    I = Interval(0.0, 1.0)
    z = np.array([[0.7], [0.1], [0.4]])
    vor = I.tessellate(z)
    np.testing.assert_allclose(vor.left, [0.55, 0.0, 0.25])
    np.testing.assert_allclose(vor.right, [1.0, 0.25, 0.55])
    assert vor.areas.sum() == pytest.approx(1.0, rel=1e-15)
    np.testing.assert_array_equal(vor.cell_neighbors, [[2, -1], [-1, 2], [1, 0]])
    np.testing.assert_array_equal(vor.edge_cells, [[1, 2], [0, 2]])
    assert vor.summary()["n_edges"] == 2


def test_constant_density_closed_forms_and_quadrature_agree():
    I = Interval(-1.0, 2.0)
    z = I.sample(40, None, 3)
    a = I.evaluator(None).evaluate(z)
    b = I.evaluator(lambda x: np.ones(len(x)), degree=2).evaluate(z)
    np.testing.assert_allclose(a.moments.mass, b.moments.mass, rtol=1e-13)
    np.testing.assert_allclose(a.moments.first_moment, b.moments.first_moment, rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_allclose(a.moments.energy, b.moments.energy, rtol=1e-11)
    # a uniform grid is the CVT of rho = 1: zero gradient, energy L^3 / (12 n^2)
    g = I.evaluate(I.grid(30))
    assert np.abs(g.gradient).max() < 1e-15
    assert g.energy == pytest.approx(27.0 / (12 * 900), rel=1e-13)


def test_variable_density_moments_are_exact_for_polynomials():
    I = Interval(0.0, 2.0)
    z = I.sample(17, None, 4)
    cubic = lambda x: 1.0 + x[:, 0] ** 3  # noqa: E731
    ev = I.evaluator(cubic, degree=4).evaluate(z)  # 3 points: exact to degree 5
    vor = I.tessellate(z)
    l, r = vor.left, vor.right
    mass = (r - l) + (r**4 - l**4) / 4
    M = (r**2 - l**2) / 2 + (r**5 - l**5) / 5
    np.testing.assert_allclose(ev.moments.mass, mass, rtol=1e-13)
    np.testing.assert_allclose(ev.moments.first_moment[:, 0], M, rtol=1e-13)


def test_gradient_matches_finite_differences():
    I = Interval(-1.0, 1.0)
    z = I.sample(25, gauss, 5)
    ev = I.evaluator(gauss, degree=20)
    e = ev.evaluate(z)
    rng = np.random.default_rng(0)
    v = rng.standard_normal(z.shape)
    h = 1e-6
    fd = (ev.evaluate(z + h * v).energy - ev.evaluate(z - h * v).energy) / (2 * h)
    assert fd == pytest.approx(float((e.gradient * v).sum()), rel=1e-7)


def test_graph_laplacian_is_eq_10_with_the_boundary_term():
    # Hateley et al. eq. (10): off-diagonals are the Hessian's -rho(d_i) (z_{i+1} - z_i) / 2,
    # the diagonal the sum of their magnitudes; the end cells add twice the mass of
    # (a, z_1) and (z_n, b) as eq. (8) does for boundary fans -- then on a uniform grid of
    # rho = 1 the Laplacian IS the Hessian, end rows included
    from sphcvt.optimize.preconditioners import graph_laplacian
    from sphcvt.tessellation.hessian import energy_hessian

    I = Interval(0.0, 1.0)
    ev = I.evaluate(I.grid(10))
    A = graph_laplacian(ev.edges, ev.kite_mass, 10, ev.boundary_mass).toarray()
    H = energy_hessian(ev).toarray()
    np.testing.assert_allclose(A, H, atol=1e-15)
    np.testing.assert_allclose(np.diag(H), [0.15] + [0.1] * 8 + [0.15], rtol=1e-12)
    # with a density the off-diagonals still agree exactly
    e = I.evaluator(gauss, degree=12).evaluate(I.sample(12, gauss, 1))
    A = graph_laplacian(e.edges, e.kite_mass, 12, e.boundary_mass).toarray()
    H = energy_hessian(e, gauss).toarray()
    off = ~np.eye(12, dtype=bool)
    np.testing.assert_allclose(A[off], H[off], rtol=1e-10, atol=1e-18)
    assert (np.linalg.eigvalsh(A) > 0).all()


def test_sampler_follows_the_density():
    from scipy.stats import kstest
    from scipy.special import erf

    I = Interval(-1.0, 1.0)
    x = I.sample(100_000, gauss, 7)[:, 0]
    assert x.min() >= -1 and x.max() <= 1
    s = np.sqrt(10.0)
    cdf = lambda t: (erf(s * t) + erf(s)) / (2 * erf(s))  # noqa: E731
    assert kstest(x, cdf).pvalue > 1e-3


def test_refine_doubles_a_uniform_grid_exactly():
    I = Interval(0.0, 3.0)
    z = I.grid(16)
    np.testing.assert_allclose(I.refine(z), I.grid(32), atol=1e-15)
    assert I.refined_count(16) == 32


def test_retraction_reflects_at_the_ends():
    I = Interval(-1.0, 1.0)
    z = np.array([[0.5], [-0.9], [0.0]])
    d = np.array([[1.0], [-1.0], [1.0]])
    new, vel = I.retract(z, d, 0.7)
    np.testing.assert_allclose(new, [[0.8], [-0.4], [0.7]])
    np.testing.assert_array_equal(vel, [[-1.0], [1.0], [1.0]])
    # two generators pushed past the same end stay apart (clipping would merge them)
    new, _ = I.retract(np.array([[0.9], [0.95]]), np.array([[1.0], [1.0]]), 0.5)
    assert abs(new[0, 0] - new[1, 0]) > 0.01


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_runs_on_an_interval(method):
    I = Interval(-1.0, 1.0)
    res = run(method, 40, gauss, surface=I, degree=8, rng=2,
              stop=StopRule(tol=1e-5, criterion="grad_scaled", max_evals=60))
    assert res.points.shape == (40, 1)
    assert res.points.min() >= -1 and res.points.max() <= 1
    assert res.energy < res.energy_history[0]
    ev = I.evaluator(gauss, degree=8).evaluate(res.points)
    assert res.energy == pytest.approx(ev.energy, rel=1e-10)


def test_cvt_energy_matches_the_asymptotic_quantiser():
    # Panter & Dite: the optimal 1-D quantiser of n points has energy
    # (∫ rho^(1/3))^3 / (12 n^2) (1 + O(n^-2)); the Newton CVT of 256 points is within 0.1 %
    from scipy.integrate import quad

    I = Interval(-1.0, 1.0)
    res = run("newton", I.grid(256), gauss, surface=I, degree=12,
              stop=StopRule(tol=1e-9, criterion="grad_scaled"))
    assert res.converged
    c = quad(lambda t: np.exp(-10 * t * t / 3), -1, 1)[0]
    assert res.energy == pytest.approx(c**3 / (12 * 256**2), rel=1e-3)


def test_multilevel_cascade_on_an_interval_reaches_the_count():
    I = Interval(0.0, 2.0)
    res = run("multilevel", 256, None, surface=I, levels=3, rng=0,
              stop=StopRule(tol=1e-8, criterion="grad_scaled"))
    assert len(res.points) == 256 and res.converged
    assert [lev["n"] for lev in res.info["levels"]] == [32, 64, 128, 256]
    np.testing.assert_allclose(np.sort(res.points[:, 0]), I.grid(256)[:, 0], atol=1e-8)


def test_checkpoint_resume_on_an_interval(tmp_path):
    I = Interval(-1.0, 1.0)
    path = tmp_path / "ck.npz"
    kw = dict(surface=I, degree=8, rng=1, stop=StopRule(tol=1e-9, criterion="grad_scaled"))
    full = run("plbfgs", 64, gauss, **kw)
    run("plbfgs", 64, gauss, **{**kw, "stop": StopRule(tol=1e-9, criterion="grad_scaled",
                                                      max_evals=8)},
        checkpoint=path, checkpoint_every=1)
    res = run("plbfgs", 64, gauss, **kw, checkpoint=path, resume=True)
    np.testing.assert_array_equal(res.points, full.points)
    assert res.evaluations == full.evaluations


def test_command_line_runs_on_an_interval(tmp_path):
    import json

    from sphcvt.cli import main
    from sphcvt.surfaces import parse_surface

    assert parse_surface("interval:-1,2") == Interval(-1.0, 2.0)
    with pytest.raises(InputError, match="interval needs A,B"):
        parse_surface("interval:1")
    with pytest.raises(InputError, match="a < b"):
        parse_surface("interval:2,1")
    out, rep = tmp_path / "z.npy", tmp_path / "r.json"
    rc = main(["ccvt", "--surface", "interval:0,3", "--n", "24", "--method", "newton",
               "--criterion", "grad_norm", "--tol", "1e-12", "--out", str(out),
               "--report", str(rep), "--quiet", "--no-progress"])
    assert rc == 0
    z = np.load(out)
    assert z.shape == (24, 1)
    np.testing.assert_allclose(np.sort(z[:, 0]), Interval(0, 3).grid(24)[:, 0], atol=1e-10)
    assert json.loads(rep.read_text())["converged"]
