"""The torus of Du, Gunzburger & Ju (2003, §4.3): projection, sampling, cells, every method."""

import warnings

import numpy as np
import pytest
from scipy import integrate, stats

import sphcvt
from sphcvt import Torus
from sphcvt.errors import InputError
from sphcvt.optimize import METHODS, StopRule, run

#: a coarse triangulation keeps the tests fast (the default is 0.14)
COARSE = 0.3


@pytest.fixture(scope="module")
def torus():
    return Torus(resolution=COARSE)


def paper_proj(p):
    """§4.3's proj written as printed (R = 1, tube radius 0.3)."""
    x, y, z = p
    d = np.hypot(x, y)
    xb, yb = x / d, y / d
    d2 = np.sqrt((x - xb) ** 2 + (y - yb) ** 2 + z**2)
    return np.array([xb + 0.3 / d2 * (x - xb), yb + 0.3 / d2 * (y - yb), 0.3 / d2 * z])


def test_projection_is_the_papers_proj_and_the_closest_point():
    T = Torus()
    rng = np.random.default_rng(0)
    # points of the paper's set Q: x^2 + y^2 < 1.3^2, |z| < 0.3
    q = rng.uniform([-1.3, -1.3, -0.3], [1.3, 1.3, 0.3], (2000, 3))
    q = q[np.hypot(q[:, 0], q[:, 1]) < 1.3]
    y = T.project(q)
    np.testing.assert_allclose(y, np.array([paper_proj(p) for p in q]), atol=1e-14)
    assert T.distance(y).max() < 1e-14
    # no point of a dense sample of the torus is closer
    dense = T.sample(200000, None, 1)
    from scipy.spatial import cKDTree

    near, _ = cKDTree(dense).query(q[:200])
    assert (np.linalg.norm(q[:200] - y[:200], axis=1) <= near + 1e-12).all()


def test_projection_is_undefined_on_the_axis_and_the_centre_circle():
    T = Torus(2.0, 0.5)
    bad = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.7], [2.0, 0.0, 0.0], [0.0, -2.0, 0.0]])
    assert np.isnan(T.project(bad)).all()
    with pytest.raises(ValueError, match="no unique closest point on the torus"):
        T.validate_points(bad[:1], normalize=True)
    # a cell whose centroid falls on the axis keeps its generator (Theorem 2.1 has no answer)
    c = T.constrained_centroid(np.zeros((1, 3)), np.ones(1), fallback=np.array([[2.5, 0, 0]]))
    np.testing.assert_array_equal(c, [[2.5, 0, 0]])
    with pytest.raises(ValueError, match="must lie on the torus"):
        T.validate_points([[2.6, 0, 0.01]])
    np.testing.assert_allclose(T.validate_points([[2.6, 0, 0.0]], normalize=True),
                               [[2.5, 0, 0]], atol=1e-15)
    with pytest.raises(ValueError, match="r < R"):
        Torus(1.0, 1.0)


def test_areas_sum_to_four_pi_squared_R_r_and_symmetric_generators_get_equal_cells(torus):
    u, v = np.meshgrid(2 * np.pi * np.arange(6) / 6, 2 * np.pi * np.arange(24) / 24,
                       indexing="ij")
    z = torus.point(u.ravel(), v.ravel())
    ev = torus.evaluate(z)
    assert ev.areas.sum() == pytest.approx(4 * np.pi**2 * 1.0 * 0.3, rel=1e-9)
    rings = ev.areas.reshape(6, 24)
    # the grid of generators is invariant under rotations by 15 degrees about the axis
    assert np.ptp(rings, axis=1).max() < 1e-5 * rings.mean()
    # rings at u and -u are mirror images (up to the triangulation's alternating diagonals)
    np.testing.assert_allclose(rings[1], rings[5], rtol=1e-6)
    assert rings[0].mean() > rings[3].mean()  # the outer ring has the larger cells


def test_default_resolution_gets_energies_right_to_1e_5():
    """The issue's target: energies within 1e-5 (relative) of a much finer evaluation."""
    z = Torus().sample(64, "exp5y", 2)
    for density in (None, "exp5y"):
        default = Torus().evaluate(z, density).energy
        fine = Torus(resolution=0.07).evaluate(z, density, degree=6).energy  # error ~2e-8
        assert abs(default / fine - 1) < 1e-5


@pytest.mark.parametrize("density", [None, "exp5y"])
def test_gradient_matches_finite_differences(torus, density):
    z = torus.sample(50, None, 3)
    d = torus.tangent(z, np.random.default_rng(4).standard_normal(z.shape))
    ev = torus.evaluator(density, degree=6)
    g = ev.evaluate(z).gradient
    h = 1e-6
    plus = ev.evaluate(torus.retract(z, d, h)[0]).energy
    minus = ev.evaluate(torus.retract(z, d, -h)[0]).energy
    _, vel = torus.retract(z, d, 0.0)
    assert (plus - minus) / (2 * h) == pytest.approx(np.sum(g * vel), rel=1e-6)


def test_retraction_reports_its_velocity(torus):
    z = torus.sample(100, None, 5)
    d = torus.tangent(z, np.random.default_rng(6).standard_normal(z.shape))
    a = 0.05
    h = 1e-7
    y, vel = torus.retract(z, d, a)
    np.testing.assert_allclose((torus.retract(z, d, a + h)[0] - y) / h, vel, atol=1e-5)
    assert torus.distance(y).max() < 1e-14


def test_uniform_sampler_follows_the_area_measure_and_procedure3_does_not():
    T = Torus()
    R, r = T.R, T.r
    n = 200000

    def cdf_u(u):
        return (R * u + r * np.sin(u)) / (2 * np.pi * R)

    u, v = T.angles(T.sample(n, None, 7))
    assert stats.kstest(np.mod(u, 2 * np.pi), cdf_u).pvalue > 1e-3
    assert stats.kstest(np.mod(v, 2 * np.pi), lambda t: t / (2 * np.pi)).pvalue > 1e-3
    # Procedure 3: u has density (R + 2 r cos u / 3) sqrt(R^2 + r^2 + 2 R r cos u) instead
    x = T.sampler(None, method="procedure3").sample(n, 8)
    u3, _ = T.angles(x)
    assert stats.kstest(np.mod(u3, 2 * np.pi), cdf_u).statistic > 0.02

    def biased(t):
        return (R + 2 * r * np.cos(t) / 3) * np.sqrt(R * R + r * r + 2 * R * r * np.cos(t))

    outer = integrate.quad(biased, -np.pi / 2, np.pi / 2)[0] / integrate.quad(
        biased, -np.pi, np.pi)[0]
    assert np.mean(np.cos(u3) > 0) == pytest.approx(outer, abs=0.004)
    assert np.mean(np.cos(u) > 0) == pytest.approx(0.5 + r / (np.pi * R), abs=0.004)
    assert outer - (0.5 + r / (np.pi * R)) > 0.05  # the measured bias


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_runs_on_the_torus(torus, method):
    opts = {"eval_every": 4} if method in ("macqueen", "plloyd") else {}
    if method == "newton":  # needs an exact Hessian: a clear error, before any work
        assert not torus.has_hessian
        with pytest.raises(InputError, match="exact Hessian"):
            run(method, 40, "exp5y", surface=torus, stop=StopRule(tol=1e-3, max_evals=12))
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run(method, 40, "exp5y", surface=torus, stop=StopRule(tol=1e-3, max_evals=12),
                  rng=9, **opts)
    assert res.points.shape == (40, 3)
    assert torus.distance(res.points).max() < 1e-12
    assert res.energy < res.energy_history[0]
    assert res.info["surface"] == "torus"


def test_lloyd_decreases_the_energy_and_lbfgs_converges(torus):
    res = sphcvt.lloyd(60, None, surface=torus, stop=StopRule(tol=0, max_evals=15), rng=10)
    assert res.info["max_energy_increase"] < 1e-9
    fast = sphcvt.lbfgs(60, None, surface=torus, stop=StopRule(tol=1e-7, max_evals=400),
                        rng=10)
    assert fast.converged and fast.r_rms <= 1e-7
    assert fast.energy < res.energy


def test_macqueen_batches_match_the_sample_by_sample_algorithm(torus):
    """Algorithm 1 projects after every sample; sphcvt's sweep keeps the running means within
    a batch and projects after it.  Same samples budget, same start: the energies agree
    within the method's run-to-run spread."""
    z0 = torus.sample(30, None, 11)
    stop = StopRule(tol=0, max_evals=2)
    energies = {}
    for spi, iters in ((30, 100), (1, 3000)):
        res = sphcvt.macqueen(z0, None, surface=torus, samples_per_iteration=spi,
                              eval_every=iters, stop=StopRule(tol=0, max_evals=2,
                                                              max_iter=iters), rng=12)
        assert res.info["samples"] == 3000
        energies[spi] = res.energy
    assert energies[30] == pytest.approx(energies[1], rel=0.05)
    assert stop.max_evals == 2


def test_ccvt_over_monte_carlo_energy_is_one_half():
    """Figs. 4.2-4.3's energy ratio, against independent mathematics: N uniform points on a
    surface of area A have E[E_MC] = A^2 / (π (N + 1)) (the squared distance to the nearest
    of N points), an optimal quantiser E ≈ 2 G A^2 / N with the hexagon's G = 5 / (36 √3)
    (Fejes Tóth), so CCVT / Monte Carlo -> 5 π / (18 √3) = 0.5038.  Measured at N = 256 on
    the torus (no boundary): Monte Carlo mean 0.3 % from the first, CCVT 0.6 % above the
    second, ratio 0.508."""
    from sphcvt.optimize import StopRule

    torus = Torus(1.0, 0.3)
    n, area = 256, 4 * np.pi**2 * 1.0 * 0.3
    mc = [torus.evaluate(torus.sample(n, None, np.random.default_rng(s))).energy
          for s in range(20)]
    assert np.mean(mc) == pytest.approx(area**2 / (np.pi * (n + 1)), rel=0.03)  # 1 % sd
    res = sphcvt.lbfgs(torus.sample(n, None, np.random.default_rng(2003)), None,
                       surface=torus, stop=StopRule(tol=1e-5, max_evals=2000))
    assert res.converged
    hexagonal = 2 * 5 / (36 * np.sqrt(3)) * area**2 / n
    assert 0.995 * hexagonal < res.energy < 1.03 * hexagonal
    assert res.energy / np.mean(mc) == pytest.approx(5 * np.pi / (18 * np.sqrt(3)), abs=0.02)


def test_a_lone_generator_at_its_minimum_is_centroidal():
    # its cell's mass centroid is the torus's centre (to rounding), whose closest points are the
    # whole inner equator: the one projected to was arbitrary, r_rms 0.47, and lbfgs ran out
    # of evaluations at the minimum; the generator is one of those closest points
    from sphcvt.optimize import StopRule, run

    t = Torus(2.0, 0.5)
    for method in ("lbfgs", "plbfgs", "lloyd"):
        r = run(method, 1, None, surface=t, rng=0, stop=StopRule(tol=1e-6, max_evals=100))
        assert r.converged and r.evaluations < 20, (method, r.message)
        assert np.linalg.norm(r.points[0]) == pytest.approx(1.5, abs=1e-9)  # inner equator
