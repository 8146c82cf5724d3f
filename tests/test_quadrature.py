"""Interpolatory quadrature weights w = G^{-1} e and the Quadrature object."""

import math
import warnings

import numpy as np
import pytest

from sphcvt.errors import DegenerateInputError, IllConditionedWarning, InputError
from sphcvt.interp.gram import Interpolator, gram_matrix
from sphcvt.quadrature import Quadrature, interpolatory_weights
from sphcvt.sphere.pointsets import fibonacci

from _interp_helpers import harmonic_degrees, maxdet, real_harmonics


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 12, 17, 25])
def test_maxdet_weights_reproduced(n):
    pts, w_file = maxdet(n)
    w = interpolatory_weights(pts, n)
    assert np.max(np.abs(w - w_file)) <= 1e-12
    assert w.sum() == pytest.approx(4 * math.pi, abs=1e-12 * len(w))


@pytest.mark.parametrize("n", [2, 4, 7, 10])
def test_exact_for_spherical_harmonics_up_to_degree_n(n):
    pts, _ = maxdet(n)
    q = Quadrature.interpolatory(pts, n)
    ip = q.interpolator
    y = real_harmonics(pts, n + 2)
    deg = harmonic_degrees(n + 2)
    integrals = q.integrate(y)
    exact = np.where(deg == 0, math.sqrt(4 * math.pi), 0.0)
    err = np.abs(integrals - exact)
    assert err[deg <= n].max() <= 1e-12 * ip.cond
    # ... and not beyond degree n (so the test above could fail)
    assert err[deg > n].max() > 1e-6


def test_fibonacci_exactness_and_weight_sum():
    n = 6
    pts = fibonacci((n + 1) ** 2)
    q = Quadrature(pts, degree=n)
    y = real_harmonics(pts, n)
    exact = np.zeros(y.shape[1])
    exact[0] = math.sqrt(4 * math.pi)
    assert np.abs(q.integrate(y) - exact).max() <= 1e-12 * q.interpolator.cond
    assert q.weights.sum() == pytest.approx(4 * math.pi, rel=1e-13)
    # the callable form integrates z^2 (degree 2) exactly: 4π/3
    assert q(lambda p: p[:, 2] ** 2) == pytest.approx(4 * math.pi / 3, rel=1e-12)


def test_scaled_weights_summary_and_explicit_weights():
    pts, w_file = maxdet(4)
    q = Quadrature(pts, w_file)
    assert q.degree is None and q.interpolator is None
    s = q.summary()
    assert s["k"] == 25 and s["positive"]
    np.testing.assert_allclose(q.scaled_weights, w_file * 25 / (4 * math.pi))
    assert s["w_min"] == pytest.approx(q.scaled_weights.min())
    assert s["w_sum"] == pytest.approx(4 * math.pi, rel=1e-12)


def test_gram_is_symmetric_positive_definite_with_known_diagonal():
    pts, _ = maxdet(5)
    g = gram_matrix(pts, 5)
    np.testing.assert_array_equal(g, g.T)
    np.testing.assert_allclose(np.diag(g), 36 / (4 * math.pi), rtol=1e-14)
    assert np.linalg.eigvalsh(g)[0] > 0


def test_near_singular_gram_warns_with_condition_number():
    # four points almost on the equator: z vanishes (nearly) at all nodes of degree 1
    eps = 1e-7
    a = np.array([[1, 0, eps], [0, 1, -eps], [-1, 0, eps], [0, -1, -eps]], float)
    a /= np.linalg.norm(a, axis=1)[:, None]
    with pytest.warns(IllConditionedWarning, match=r"cond\(G\) = [0-9.]+e\+1[0-9]"):
        Interpolator(a, 1)
    # exactly on the equator: G is singular to working precision -- a clear error, not NaN
    # weights with a warning (found by the long property profile, issue 17)
    b = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    with pytest.raises(DegenerateInputError, match="not unisolvent at degree 1"):
        interpolatory_weights(b, 1)
    # a well-conditioned set gives no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", IllConditionedWarning)
        Interpolator(maxdet(3)[0], 3)


def test_bad_input():
    pts, _ = maxdet(2)
    with pytest.raises(InputError, match="dimension"):
        Interpolator(np.vstack([pts, maxdet(1)[0][:1] * -1]), 2)
    with pytest.raises(DegenerateInputError, match="duplicate"):
        Interpolator(np.vstack([pts[:5], pts[:1]]), 2)
    with pytest.raises(InputError, match="unit sphere"):
        Interpolator(2 * pts, 2)
    assert Interpolator(2 * pts, 2, normalize=True).k == 9
    with pytest.raises(InputError, match="degree is required"):
        Quadrature(pts)
    with pytest.raises(InputError, match="weights must have shape"):
        Quadrature(pts, np.ones(3))
    q = Quadrature(pts, degree=2)
    with pytest.raises(InputError, match="values must have shape"):
        q.integrate(np.ones(4))
    with pytest.raises(TypeError, match="callable"):
        q(3.0)
    with pytest.raises(TypeError):
        Interpolator("abc", 2)
