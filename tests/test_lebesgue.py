"""Interpolation with the kernel basis, Lebesgue functions and Lebesgue constants."""

import math
import warnings

import numpy as np
import pytest

from sphcvt.errors import IllConditionedWarning, InputError
from sphcvt.interp import Interpolator, lebesgue_constant, lebesgue_function
from sphcvt.interp.gram import kernel_matrix
from sphcvt.sphere.pointsets import fibonacci, uniform_random

from _interp_helpers import TETRAHEDRON, maxdet, real_harmonics


def test_lagrange_property_and_polynomial_reproduction():
    n = 5
    pts, _ = maxdet(n)
    ip = Interpolator(pts, n)
    np.testing.assert_allclose(ip.lagrange(pts), np.eye(len(pts)), atol=1e-12)
    np.testing.assert_allclose(ip.lebesgue_function(pts), 1.0, atol=1e-12)
    # interpolation reproduces every polynomial of degree <= n, elsewhere too
    x = uniform_random(200, 4)
    f_nodes = real_harmonics(pts, n)
    p = ip.fit(f_nodes)
    np.testing.assert_allclose(p(x), real_harmonics(x, n), atol=1e-11)
    np.testing.assert_allclose(p(x[0]), real_harmonics(x[:1], n)[0], atol=1e-11)
    # ... but not degree n + 1
    g = real_harmonics(pts, n + 1)[:, -1]
    assert np.abs(ip.fit(g)(x) - real_harmonics(x, n + 1)[:, -1]).max() > 1e-3


def test_lebesgue_constant_bounds_and_refinement_finds_the_peak():
    n = 4
    pts, _ = maxdet(n)
    res = lebesgue_constant(pts, n, samples=2_000)
    assert res.refined >= res.sampled >= 1.0
    # the refined value is the true maximum: dense sampling does not exceed it
    dense = lebesgue_function(pts, n, fibonacci(300_000))
    assert res.refined >= dense.max() - 1e-9
    assert res.refined - dense.max() < 1e-3  # and it is a maximum, not an overshoot
    assert res.refined > res.sampled + 1e-6  # coarse sampling missed part of the peak
    lam_at = lebesgue_function(pts, n, res.argmax[None])[0]
    assert lam_at == pytest.approx(res.refined, rel=1e-12)
    assert res.cond == pytest.approx(np.linalg.cond(Interpolator(pts, n).gram), rel=1e-8)
    d = res.report()
    assert d["k"] == 25 and len(d["argmax"]) == 3


def test_tetrahedron_lebesgue_constant_is_two():
    # n = 1 at the regular tetrahedron: ℓ_i(x) = (1 + 3 x.x_i)/4; at a face centre -x_4 the
    # moduli are 1/2, 1/2, 1/2 and |-1/2|, so λ = 2 there, its maximum
    res = lebesgue_constant(TETRAHEDRON, 1, samples=5_000)
    assert res.refined == pytest.approx(2.0, abs=1e-6)


def test_maxdet_lebesgue_constants_grow_like_1_2_n():
    # the reference: maximum-determinant points have Λ ≈ 1.2 n (Sloan & Womersley)
    for n in (6, 12):
        pts, _ = maxdet(n)
        lam = lebesgue_constant(pts, n, samples=10_000).refined
        assert 0.8 * n < lam < 1.25 * n + 1


def test_gradient_and_hessian_of_lebesgue_function_match_finite_differences():
    n = 6
    pts, _ = maxdet(n)
    ip = Interpolator(pts, n)
    y = uniform_random(5, 11)
    lam, grad, hess = ip.lebesgue_gradient(y, order=2)
    np.testing.assert_allclose(lam, ip.lebesgue_function(y), rtol=1e-13)
    rng = np.random.default_rng(0)
    for i in range(len(y)):
        v = rng.standard_normal(3)
        v -= (v @ y[i]) * y[i]
        v /= np.linalg.norm(v)
        h = 1e-5
        f = [ip.lebesgue_function((np.cos(s) * y[i] + np.sin(s) * v)[None])[0]
             for s in (-h, 0.0, h)]
        assert (f[2] - f[0]) / (2 * h) == pytest.approx(grad[i] @ v, rel=1e-5, abs=1e-6)
        assert (f[2] - 2 * f[1] + f[0]) / h ** 2 == pytest.approx(v @ hess[i] @ v, rel=1e-3,
                                                                   abs=1e-3)


def test_chunking_and_backends_do_not_change_the_result(monkeypatch):
    n = 8
    pts, _ = maxdet(n)
    y = fibonacci(3_000)
    ip = Interpolator(pts, n)
    full = ip.lebesgue_function(y)
    np.testing.assert_allclose(ip.lebesgue_function(y, chunk=7), full, rtol=1e-13)
    ipn = Interpolator(pts, n, backend="numpy")
    np.testing.assert_allclose(ipn.lebesgue_function(y), full, rtol=1e-12)
    # the kernel matrix used is G_n of the dot products
    km = kernel_matrix(pts, y[:10], n)
    np.testing.assert_allclose(ip.lagrange(y[:10]), np.linalg.solve(ip.gram, km).T, atol=1e-11)


def test_near_singular_nodes_warn_and_report_a_large_condition_number():
    # a CCVT-like degeneracy: 25 Fibonacci points are fine at n = 4 ...
    with warnings.catch_warnings():
        warnings.simplefilter("error", IllConditionedWarning)
        lebesgue_constant(fibonacci(25), 4, samples=500, refine=False)
    # ... but random points at n = 9 are nearly singular for this seed
    x = uniform_random(100, 5)
    with pytest.warns(IllConditionedWarning, match=r"cond\(G\)"):
        res = lebesgue_constant(x, 9, samples=1_000, refine=False, cond_warn=1e6)
    assert res.cond > 1e6


def test_bad_input():
    pts, _ = maxdet(2)
    with pytest.raises(InputError, match="n_starts"):
        lebesgue_constant(pts, 2, n_starts=0)
    with pytest.raises(InputError, match="samples"):
        lebesgue_constant(pts, 2, samples=0)
    with pytest.raises(InputError, match="built for degree 3, not 2"):
        lebesgue_constant(pts, 2, interpolator=Interpolator(pts, 3))
    with pytest.raises(TypeError, match="Interpolator"):
        lebesgue_constant(pts, 2, interpolator="x")
    ip = Interpolator(pts, 2)
    with pytest.raises(InputError, match="values"):
        ip.fit(np.ones(3))
    with pytest.raises(InputError, match="rhs"):
        ip.solve(np.ones(2))
    with pytest.raises(InputError, match="cond_warn"):
        Interpolator(pts, 2, cond_warn=0.5)
    assert math.isfinite(ip.log_det) and ip.eigenvalues.shape == (9,)


def test_fewer_nodes_than_the_dimension_give_a_minimum_norm_interpolant():
    from sphcvt.sphere.pointsets import icosahedral

    x = icosahedral(1)  # 42 nodes, degree 6 has dimension 49
    ip = Interpolator(x, 6)
    f = np.cos(3 * x[:, 0]) + x[:, 2]
    np.testing.assert_allclose(ip.fit(f)(x), f, atol=1e-12)
    assert lebesgue_constant(x, 6, samples=2_000, refine=False).sampled >= 1.0
