"""A CVT does not depend on the density's scale: the sphere's moments and centroids of densities
near the ends of the double range (audit, stop 36: below ~1e-154 every residual had been 0,
and an optimizer 'converged' at its start; above ~1e154 r_rms was wrong and Lloyd failed)."""

import numpy as np
import pytest

import sphcvt
from sphcvt import lloyd
from sphcvt.optimize import StopRule


@pytest.mark.parametrize("scale", [1e-300, 1e-200, 1e200, 1e300])
def test_residuals_do_not_depend_on_the_density_scale(scale):
    p = sphcvt.uniform_random(40, 0)
    ref = sphcvt.evaluate(p)
    ev = sphcvt.evaluate(p, scale)
    assert ev.r_rms == pytest.approx(ref.r_rms, rel=1e-12)
    np.testing.assert_allclose(ev.residuals, ref.residuals, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(ev.constrained_centroids, ref.constrained_centroids, rtol=0, atol=1e-14)


@pytest.mark.parametrize("scale", [1e-200, 1e200])
def test_lloyd_with_a_tiny_or_huge_constant_density(scale):
    p = sphcvt.uniform_random(40, 1)
    stop = StopRule(tol=1e-6)
    ref = lloyd(p, stop=stop)
    res = lloyd(p, scale, stop=stop)
    assert res.converged and res.iterations == ref.iterations > 10
    np.testing.assert_allclose(res.points, ref.points, rtol=0, atol=1e-9)


def test_projection_of_tiny_and_huge_vectors():
    from sphcvt.surfaces import Sphere

    x = np.array([[3e-200, 4e-200, 0.0], [3e200, 0.0, 4e200], [0.0, 0.0, 0.0],
                  [5e-300, 0.0, 0.0]])
    out = Sphere(2.0).project(x)
    np.testing.assert_allclose(out[0], [1.2, 1.6, 0.0], rtol=1e-15)
    np.testing.assert_allclose(out[1], [1.2, 0.0, 1.6], rtol=1e-15)
    assert np.isnan(out[2]).all()
    np.testing.assert_allclose(out[3], [2.0, 0.0, 0.0], rtol=1e-15)


def test_energy_hessian_uses_the_evaluations_density():
    # audit (stop 36): energy_hessian(ev) had assumed rho = 1 whatever ev was evaluated with,
    # 211 % off against finite differences of the gradient
    from sphcvt.errors import InputError

    p = sphcvt.fibonacci(40)
    ev = sphcvt.evaluate(p, "exp6z2", degree=12)
    v = np.random.default_rng(0).standard_normal(p.shape)
    v -= (v * p).sum(1)[:, None] * p

    def grad(t):
        x = p + t * v
        x /= np.linalg.norm(x, axis=1)[:, None]
        return sphcvt.evaluate(x, "exp6z2", degree=12).gradient

    h = 1e-6
    fd = (grad(h) - grad(-h)) / (2 * h)
    fd -= (fd * p).sum(1)[:, None] * p
    for H in (sphcvt.energy_hessian(ev), sphcvt.energy_hessian(ev, "exp6z2")):
        assert np.linalg.norm(H @ v.ravel() - fd.ravel()) / np.linalg.norm(fd) < 1e-4
    with pytest.raises(InputError, match="density differs"):
        sphcvt.energy_hessian(ev, 1.0)
    # the planar engine records its density too
    sq = sphcvt.surfaces.Polygon.regular(4)
    pts = sq.sample(30, rng=1)
    pev = sq.evaluate(pts, "exp20x2")
    H1 = sphcvt.energy_hessian(pev)
    H2 = sphcvt.energy_hessian(pev, "exp20x2")
    assert abs(H1 - H2).max() == 0.0
    with pytest.raises(InputError, match="density differs"):
        sphcvt.energy_hessian(pev, 1.0)
