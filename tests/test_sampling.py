"""Sampling on the sphere by density (Du, Gunzburger & Ju 2003, Procedure 1) and Monte Carlo sets."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from sphcvt.density import FunctionDensity
from sphcvt.errors import DensityError
from sphcvt.sphere.sampling import DensitySampler, monte_carlo_points, sample

METHODS = ["uniform", "procedure1"]

# On the sphere dA = dz dphi, so the z-marginal of a density rho(z) is proportional to rho(z)
# on [-1, 1] and the longitude is uniform: exact reference distributions to test against.
Z_DENSITIES = {
    "const": lambda z: np.ones_like(z),
    "exp6z2": lambda z: np.exp(-6.0 * z**2),
    "exp3pole": lambda z: np.exp(-3.0 * (1.0 - z) ** 2),
}


def _z_cdf(name):
    f = Z_DENSITIES[name]
    total = integrate.quad(f, -1, 1)[0]
    return np.vectorize(lambda t: integrate.quad(f, -1, min(max(t, -1), 1))[0] / total)


def _z_moment(name, k):
    f = Z_DENSITIES[name]
    return integrate.quad(lambda z: z**k * f(z), -1, 1)[0] / integrate.quad(f, -1, 1)[0]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", sorted(Z_DENSITIES))
def test_z_marginal_matches_density(name, method):
    x = sample(4000, name, np.random.default_rng(7), method=method)
    assert x.shape == (4000, 3) and x.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(x, axis=1), 1.0, rtol=0, atol=1e-14)
    # Kolmogorov-Smirnov against the exact z-marginal; fixed seed, so this is deterministic,
    # and a wrong sampler (e.g. uniform for a non-constant density) fails with p ~ 1e-100.
    assert stats.kstest(x[:, 2], _z_cdf(name)).pvalue > 1e-3
    lon = np.arctan2(x[:, 1], x[:, 0])
    assert stats.kstest(lon, stats.uniform(-np.pi, 2 * np.pi).cdf).pvalue > 1e-3


@pytest.mark.parametrize("name", ["exp6z2", "exp3pole"])
def test_moments_within_sampling_error(name):
    n = 20000
    x = sample(n, name, 3)
    for k in (1, 2):
        exact = _z_moment(name, k)
        sd = np.sqrt(_z_moment(name, 2 * k) - exact**2) / np.sqrt(n)
        assert abs((x[:, 2] ** k).mean() - exact) < 4.5 * sd


def test_reproducible_and_seed_dependent():
    a = sample(500, "exp3pole", np.random.default_rng(1))
    b = sample(500, "exp3pole", 1)
    c = sample(500, "exp3pole", 2)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_radius_scales_points():
    x = sample(300, "exp6z2", 5, radius=6371.0)
    u = sample(300, "exp6z2", 5)
    np.testing.assert_allclose(np.linalg.norm(x, axis=1), 6371.0, rtol=1e-14)
    np.testing.assert_allclose(x / 6371.0, u, atol=1e-13)


def test_sampler_bound_sources():
    assert DensitySampler(None).bound_source == "constant"
    assert DensitySampler("exp6z2").bound_source == "maximum"
    est = DensitySampler(lambda x: 2.0 + x[:, 0])
    assert est.bound_source == "estimated"
    assert 3.0 <= est.bound <= 1.25 * 3.0 + 1e-12
    assert DensitySampler(lambda x: 2.0 + x[:, 0], bound=5.0).bound_source == "given"


def test_estimated_bound_too_low_is_raised_and_draw_restarted():
    # a peak of height 10 at the north pole, narrower than the spacing of a 16-point probe
    width = 0.01

    def peak(x):
        return 1.0 + 9.0 * np.exp(-(1.0 - x[:, 2]) / width)

    s = DensitySampler(peak, probe=16)
    assert s.bound < 10.0  # the probe misses the peak
    x = s.sample(20000, np.random.default_rng(11))
    assert s.restarts >= 1 and s.bound >= 10.0 - 1e-9
    # the fraction of points in the cap 1 - z < 2 width matches the exact probability
    f = lambda z: 1.0 + 9.0 * np.exp(-(1.0 - z) / width)  # noqa: E731
    p = integrate.quad(f, 1 - 2 * width, 1)[0] / integrate.quad(f, -1, 1, points=[1 - width])[0]
    frac = np.mean(1.0 - x[:, 2] < 2 * width)
    assert abs(frac - p) < 4.5 * np.sqrt(p * (1 - p) / len(x))


def test_declared_maximum_too_low_raises():
    rho = FunctionDensity(lambda x: np.ones(len(x)) * 2.0, name="two", maximum=1.0)
    with pytest.raises(DensityError, match="declared maximum"):
        sample(10, rho, 0)
    with pytest.raises(DensityError, match="bound= argument"):
        sample(10, lambda x: 2.0 + 0 * x[:, 0], 0, bound=1.0)


def test_bad_arguments():
    with pytest.raises(ValueError, match="n must be"):
        sample(-1, None, 0)
    with pytest.raises(TypeError, match="n must be an integer"):
        sample(2.5, None, 0)
    with pytest.raises(ValueError, match="method must be"):
        sample(10, None, 0, method="grid")
    with pytest.raises(TypeError, match="rng"):
        sample(10, None, "seed")
    with pytest.raises(ValueError, match="radius"):
        sample(10, None, 0, radius=-1.0)
    with pytest.raises(ValueError, match="safety"):
        DensitySampler(lambda x: 1.0 + x[:, 0], safety=1.0)
    with pytest.raises(DensityError, match="zero at all"):
        sample(10, lambda x: np.zeros(len(x)), 0)
    with pytest.raises(ValueError, match="n must be >= 4"):
        monte_carlo_points(3, None, 0)
    assert sample(0, "exp6z2", 0).shape == (0, 3)


def test_nearly_zero_density_fails_loudly():
    # a tiny support: acceptance rate ~ 1e-9, so the draw cannot finish and must say so
    rho = FunctionDensity(lambda x: np.where(x[:, 2] > 1 - 2e-9, 1.0, 0.0), maximum=1.0)
    with pytest.raises(DensityError, match="accepted only"):
        DensitySampler(rho).sample(5, 0)
