"""Cell moments: closed forms for constant density, convergent quadrature otherwise."""

import numpy as np
import pytest
from scipy.special import erf

from sphcvt import SphereVoronoi, cell_moments, evaluate
from sphcvt.errors import DensityError, ZeroDensityError
from sphcvt.sphere.triangle_rules import spherical_triangle_rule, triangle_rule

from conftest import random_sphere


@pytest.fixture(scope="module")
def vor():
    return SphereVoronoi(random_sphere(200, seed=11))


@pytest.mark.parametrize("degree", [1, 2, 3, 4, 5, 7, 10])
def test_triangle_rule_exact_for_polynomials(degree):
    bary, w = triangle_rule(degree)
    assert np.isclose(w.sum(), 0.5)
    s, t = bary[:, 1], bary[:, 2]
    from math import factorial
    for i in range(degree + 1):
        for j in range(degree + 1 - i):
            exact = factorial(i) * factorial(j) / factorial(i + j + 2)
            assert np.isclose((w * s**i * t**j).sum(), exact, rtol=1e-12, atol=1e-15)


def test_constant_density_closed_forms_match_fine_quadrature(vor):
    exact = cell_moments(vor)
    quad = cell_moments(vor, lambda x: np.ones(len(x)), degree=14)
    np.testing.assert_allclose(quad.mass, exact.mass, rtol=1e-12)
    np.testing.assert_allclose(quad.first_moment, exact.first_moment, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(quad.energy, exact.energy, rtol=1e-9, atol=1e-14)


def test_constant_density_totals(vor):
    m = cell_moments(vor)
    assert abs(m.mass.sum() - 4 * np.pi) < 1e-12 * 4 * np.pi
    # ∫_S x dA = 0 over the whole sphere
    assert np.abs(m.first_moment.sum(axis=0)).max() < 1e-13
    # the constrained centroid is on the sphere, the centroid inside the ball
    assert np.allclose(np.linalg.norm(m.constrained_centroid, axis=1), 1.0)
    assert (np.linalg.norm(m.centroid, axis=1) < 1.0).all()


def test_constant_value_scales():
    vor = SphereVoronoi(random_sphere(50, seed=2))
    a, b = cell_moments(vor, 1.0), cell_moments(vor, 2.5)
    np.testing.assert_allclose(b.mass, 2.5 * a.mass)
    np.testing.assert_allclose(b.energy, 2.5 * a.energy)


def test_quadrature_converges_as_degree_rises(vor):
    ref = cell_moments(vor, "exp6z2", degree=20)
    errs = [np.abs(cell_moments(vor, "exp6z2", degree=d).mass - ref.mass).max() for d in (2, 4, 8)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-8


@pytest.mark.parametrize("radius", [1.0, 3.0])
def test_known_integrals(vor, radius):
    v = SphereVoronoi(vor.points * radius, radius=radius)
    r2 = radius**2
    # ∫ z^2 dA = 4π R^4 / 3 (polynomial density, evaluated at x on the radius-R sphere)
    m = cell_moments(v, lambda x: x[:, 2] ** 2, degree=10)
    assert np.isclose(m.mass.sum(), 4 * np.pi * r2 * r2 / 3, rtol=1e-10)
    # ∫ (1 + x) x dA = (4π R^4 / 3, 0, 0)
    m = cell_moments(v, lambda x: 1 + x[:, 0] / radius, degree=10)
    np.testing.assert_allclose(m.first_moment.sum(0), [4 * np.pi * r2 * radius / 3, 0, 0],
                               atol=1e-9 * r2 * radius)
    # built-in exp(-6 z^2) on the unit sphere: 2π sqrt(π/6) erf(sqrt 6) (scaled by R^2)
    m = cell_moments(v, "exp6z2", degree=12)
    assert np.isclose(m.mass.sum(), r2 * 2 * np.pi * np.sqrt(np.pi / 6) * erf(np.sqrt(6)),
                      rtol=1e-10)


def test_energy_closed_form_monte_carlo():
    # E = Σ ∫_{V_i} |x - z_i|^2 dA, checked against a Monte Carlo estimate with nearest-generator
    # assignment (independent of the diagram's geometry).
    pts = random_sphere(40, seed=5)
    m = cell_moments(SphereVoronoi(pts))
    x = random_sphere(200_000, seed=6)
    d2 = ((x[:, None, :] - pts[None, :, :]) ** 2).sum(-1).min(1)
    mc = 4 * np.pi * d2.mean()
    se = 4 * np.pi * d2.std() / np.sqrt(len(x))
    assert abs(m.total_energy - mc) < 5 * se


def test_gradient_matches_finite_differences():
    pts = random_sphere(64, seed=8)
    rng = np.random.default_rng(1)
    d = rng.standard_normal(pts.shape)
    d -= (d * pts).sum(1)[:, None] * pts

    def f(t, density=None):
        y = pts + t * d
        return evaluate(y / np.linalg.norm(y, axis=1)[:, None], density, degree=12).energy

    for density in (None, "exp3pole"):
        ev = evaluate(pts, density, degree=12)
        h = 1e-6
        fd = (f(h, density) - f(-h, density)) / (2 * h)
        assert np.isclose(fd, (ev.gradient * d).sum(), rtol=1e-5)
        assert np.allclose((ev.gradient * pts).sum(1), 0, atol=1e-14)


def test_residuals_zero_for_symmetric_set():
    from sphcvt.sphere.pointsets import icosahedral
    ev = evaluate(icosahedral(0))
    assert ev.r_max < 1e-12
    assert ev.grad_scaled < 1e-12


def test_bad_density_errors(vor):
    with pytest.raises(DensityError, match="negative"):
        cell_moments(vor, lambda x: x[:, 2])
    with pytest.raises(DensityError, match="NaN or inf"):
        cell_moments(vor, lambda x: np.full(len(x), np.nan))
    with pytest.raises(ZeroDensityError, match="zero at every sample"):
        cell_moments(vor, lambda x: np.zeros(len(x)))
    with pytest.raises(DensityError, match=r"must return shape \(\d+,\)"):
        cell_moments(vor, lambda x: np.ones((len(x), 2)))
    with pytest.raises(TypeError, match="diagram must be a SphereVoronoi"):
        cell_moments(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="degree must be >= 1"):
        cell_moments(vor, "exp6z2", degree=0)


def test_spherical_triangle_rule_area():
    # an octant: area π/2
    z, a, b = np.eye(3)[[0]], np.eye(3)[[1]], np.eye(3)[[2]]
    _, w = spherical_triangle_rule(z, a, b, 16)
    assert np.isclose(w.sum(), np.pi / 2, rtol=1e-7)
