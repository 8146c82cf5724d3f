"""The Jacobi reproducing kernel G_n(t) = (n+1)/(4π) P_n^{(1,0)}(t) and its derivatives."""

import math

import numpy as np
import pytest
from scipy.special import eval_jacobi, roots_legendre

from sphcvt.errors import InputError
from sphcvt.interp import kernel as K
from sphcvt.interp.kernel import (dimension, jacobi_kernel, jacobi_kernel_derivatives,
                                  kernel_at_one, legendre_sum_kernel)

from _interp_helpers import real_harmonics

T = np.concatenate([np.linspace(-1, 1, 2001), [-1.0, 1.0, 0.0]])
BACKENDS = ["numpy"] + (["numba"] if K.HAVE_NUMBA else [])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 16, 31, 50, 80])
def test_matches_scipy_jacobi_and_legendre_sum(n, backend):
    ref = (n + 1) / (4 * math.pi) * eval_jacobi(n, 1, 0, T)
    scale = (n + 1) ** 2 / (4 * math.pi)  # = max |G_n| = G_n(1)
    g = jacobi_kernel(T, n, backend=backend)
    assert np.max(np.abs(g - ref)) <= 1e-14 * scale * max(n, 1)
    assert np.max(np.abs(g - legendre_sum_kernel(T, n))) <= 1e-14 * scale * max(n, 1)
    assert g[-2] == pytest.approx(kernel_at_one(n), rel=1e-13)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n", [1, 2, 5, 20, 50])
def test_derivatives_match_scipy(n, backend):
    # d/dt P_n^{(1,0)} = (n+2)/2 P_{n-1}^{(2,1)},  d2/dt2 = (n+2)(n+3)/4 P_{n-2}^{(3,2)}
    c = (n + 1) / (4 * math.pi)
    d1 = c * (n + 2) / 2 * eval_jacobi(n - 1, 2, 1, T)
    d2 = c * (n + 2) * (n + 3) / 4 * eval_jacobi(n - 2, 3, 2, T) if n >= 2 else 0 * T
    g, g1, g2 = jacobi_kernel_derivatives(T, n, order=2, backend=backend)
    assert np.max(np.abs(g1 - d1)) <= 1e-13 * np.abs(d1).max()
    assert np.max(np.abs(g2 - d2)) <= 1e-13 * max(np.abs(d2).max(), 1.0)
    g0, h1 = jacobi_kernel_derivatives(T, n, backend=backend)
    np.testing.assert_array_equal(g0, g)
    np.testing.assert_array_equal(h1, g1)
    # the closed form at t = 1
    assert g1[-2] == pytest.approx((n + 1) ** 2 * n * (n + 2) / (16 * math.pi), rel=1e-13)


def test_unit_integral_over_sphere():
    # ∫_{S^2} G_n(x . y) dy = 2π ∫_{-1}^{1} G_n(t) dt = 1 (only the l = 0 term survives)
    t, w = roots_legendre(60)
    for n in (0, 3, 10, 40):
        # (scipy's Gauss-Legendre nodes and weights are accurate to ~1e-14)
        assert 2 * math.pi * (w @ jacobi_kernel(t, n)) == pytest.approx(1.0, abs=1e-12)


def test_addition_theorem_with_spherical_harmonics():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((7, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    n = 6
    y = real_harmonics(x, n)
    np.testing.assert_allclose(jacobi_kernel(x @ x.T, n), y @ y.T, atol=1e-13)
    assert y.shape[1] == dimension(n) == 49


def test_shapes_out_and_large_arrays_agree_between_backends():
    rng = np.random.default_rng(0)
    t = rng.uniform(-1, 1, (300, 40))  # 12,000 values: the compiled path when available
    g = jacobi_kernel(t, 12)
    assert g.shape == t.shape
    np.testing.assert_allclose(g, jacobi_kernel(t, 12, backend="numpy"), rtol=0, atol=1e-13)
    buf = t.copy()
    res = jacobi_kernel(buf, 12, out=buf)
    assert res.base is buf or res is buf
    np.testing.assert_allclose(buf, g, atol=1e-13)
    assert jacobi_kernel(0.3, 4).shape == ()


def test_bad_input():
    with pytest.raises(InputError, match="degree"):
        jacobi_kernel(T, -1)
    with pytest.raises(TypeError, match="degree"):
        jacobi_kernel(T, 2.0)
    with pytest.raises(TypeError, match="degree"):
        jacobi_kernel(T, True)
    with pytest.raises(InputError, match="NaN"):
        jacobi_kernel([0.1, np.nan], 3)
    with pytest.raises(InputError, match="out"):
        jacobi_kernel(T, 3, out=np.empty(3))
    with pytest.raises(InputError, match="backend"):
        jacobi_kernel(T, 3, backend="gpu")
    with pytest.raises(InputError, match="order"):
        jacobi_kernel_derivatives(T, 3, order=3)
