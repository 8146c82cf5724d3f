"""The exact Hessian of the CVT energy in polygons and on intervals (Iri / Asami; Hateley et
al. eq. 9), the Hessian preconditioner on any surface, and Newton's method."""

import numpy as np
import pytest
import scipy.sparse as sp

import sphcvt
from sphcvt import Interval, Polygon
from sphcvt.errors import InputError
from sphcvt.optimize import StopRule, run
from sphcvt.optimize.preconditioners import HessianPreconditioner, PreconditionerCache
from sphcvt.optimize.result import grad_norm
from sphcvt.tessellation.hessian import energy_hessian


def liu_density(x):
    """Liu et al. Example 4."""
    return (np.exp(-20.0 * (x[:, 0] ** 2 + x[:, 1] ** 2))
            + 0.05 * np.sin(np.pi * x[:, 0]) ** 2 * np.sin(np.pi * x[:, 1]) ** 2)


def _fd_check(surface, density, z, *, degree, eps=1e-6, **options):
    """max |H v - (g(z + eps v) - g(z - eps v)) / (2 eps)| / max |H v| for a random v."""
    ev = surface.evaluator(density, degree=degree)
    e = ev.evaluate(z)
    H = energy_hessian(e, density, **options)
    v = np.random.default_rng(1).standard_normal(z.shape)
    fd = (ev.evaluate(z + eps * v).gradient - ev.evaluate(z - eps * v).gradient) / (2 * eps)
    Hv = (H @ v.reshape(-1)).reshape(z.shape)
    return H, float(np.abs(fd - Hv).max() / np.abs(Hv).max())


def test_polygon_hessian_matches_finite_differences_constant_density():
    P = Polygon.regular(8, 2.0)
    z = P.sample(150, None, 0) * 0.98  # keep every generator strictly inside
    H, err = _fd_check(P, None, z, degree=4)
    assert H.shape == (300, 300)
    assert abs(H - H.T).max() < 1e-13 * abs(H).max()
    assert err < 1e-6


def test_polygon_hessian_matches_finite_differences_with_a_density():
    P = Polygon.regular(6, 2.0)
    z = P.sample(150, liu_density, 2) * 0.98
    _, err = _fd_check(P, liu_density, z, degree=12)
    assert err < 1e-4  # the edge rule (8 points) and the cells' degree-12 rule


def test_hexagonal_lattice_blocks():
    # for a regular hexagonal lattice of spacing d and edge length L = d / sqrt 3, the block
    # between neighbours is -(d L / 2) e e^T + (L^3 / (6 d)) t t^T (e the direction between
    # them, t the edge's)
    d = 0.1
    rows = []
    for j in range(-6, 7):
        for i in range(-6, 7):
            rows.append([(i + 0.5 * (j % 2)) * d, j * d * np.sqrt(3) / 2])
    z = np.array(rows) + 1e-9
    P = Polygon([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    e = P.evaluate(z)
    H = energy_hessian(e).toarray()
    c = int(np.argmin(np.linalg.norm(z, axis=1)))
    nb = int(np.argmin(np.linalg.norm(z - z[c] - [d, 0], axis=1)))
    L = d / np.sqrt(3)
    block = H[2 * c:2 * c + 2, 2 * nb:2 * nb + 2]
    np.testing.assert_allclose(block, np.diag([-d * L / 2, L**3 / (6 * d)]), atol=1e-9)


def test_interval_hessian_is_eq_9():
    I = Interval(0.0, 2.0)
    rho = lambda x: 6 * x[:, 0] ** 2 * np.exp(-2 * x[:, 0] ** 3)  # noqa: E731
    z = np.sort(I.sample(30, rho, 3), axis=0)
    H, err = _fd_check(I, rho, z, degree=20)
    assert err < 1e-6
    H = H.toarray()
    zz = z[:, 0]
    dmid = 0.5 * (zz[1:] + zz[:-1])
    rd = rho(dmid[:, None])
    np.testing.assert_allclose(np.diag(H, 1), -0.5 * rd * np.diff(zz), rtol=1e-10)
    m = I.evaluator(rho, degree=20).evaluate(z).moments.mass
    half = 0.5 * rd * np.diff(zz)
    off = np.concatenate([[0], half]) + np.concatenate([half, [0]])
    np.testing.assert_allclose(np.diag(H), 2 * m - off, rtol=1e-10)
    assert np.count_nonzero(np.triu(H, 2)) == 0


def test_sphere_hessian_through_the_shared_blocks():
    # the sphere's Riemannian Hessian is built from the same Euclidean blocks: it still
    # matches finite differences of the tangent gradient along tangent directions
    S = sphcvt.Sphere(1.0)
    z = S.sample(120, None, 4)
    ev = S.evaluator(None)
    e = ev.evaluate(z)
    H = energy_hessian(e)
    v = S.tangent(z, np.random.default_rng(0).standard_normal(z.shape))
    eps = 1e-6
    g = lambda p: S.tangent(z, ev.evaluate(S.project(p)).gradient)  # noqa: E731
    fd = (g(z + eps * v) - g(z - eps * v)) / (2 * eps)
    Hv = (H @ v.reshape(-1)).reshape(z.shape)
    assert np.abs(fd - Hv).max() < 1e-6 * np.abs(Hv).max()


def test_surfaces_without_a_hessian_say_so():
    assert Polygon.square().has_hessian and Interval().has_hessian
    assert sphcvt.Sphere().has_hessian

    class Plain(Polygon):  # a surface that does not implement energy_hessian
        energy_hessian = sphcvt.Surface.energy_hessian

    plain = Plain([[0, 0], [1, 0], [0, 1]])
    assert not plain.has_hessian
    with pytest.raises(InputError, match="exact Hessian"):
        PreconditionerCache(kind="hessian", surface=plain)
    with pytest.raises(InputError, match="no exact Hessian"):
        energy_hessian(plain.evaluate([[0.2, 0.2], [0.5, 0.1], [0.1, 0.6]]))
    with pytest.raises(InputError, match="exact Hessian"):
        run("newton", 10, None, surface=plain)


def test_hessian_preconditioner_is_exact_newton_in_a_polygon():
    # at a stable CVT the planar Hessian is positive definite: tau = 0, the preconditioned
    # gradient is the Newton step
    P = Polygon.square()
    res = run("plbfgs", 60, None, surface=P, rng=0, stop=StopRule(tol=1e-9))
    e = P.evaluate(res.points)
    H = energy_hessian(e)
    pre = HessianPreconditioner(H, e.points, e.moments.mass, areas_mean=1 / 60, surface=P)
    assert pre.tau == 0.0
    g = e.gradient
    np.testing.assert_allclose(pre.apply(e.points, g).reshape(-1),
                               sp.linalg.spsolve(H.tocsc(), g.reshape(-1)), rtol=1e-8)
    # far from a CVT the Hessian is indefinite: a positive shift is found
    z = P.sample(60, None, 1)
    e0 = P.evaluate(z)
    pre0 = HessianPreconditioner(energy_hessian(e0), z, e0.moments.mass, areas_mean=1 / 60,
                                 surface=P)
    assert pre0.tau > 0


def test_newton_converges_quadratically_in_the_square():
    # Liu et al. Fig. 7: Newton's method on 20 sites in a square takes ||grad F|| to 1e-16
    res = run("newton", 20, None, surface=Polygon.square(), rng=0,
              stop=StopRule(tol=1e-14, criterion="grad_norm", max_evals=200))
    assert res.converged
    r = res.residual_history
    # the last steps converge superlinearly: each contraction factor r[k+1]/r[k] is at most a
    # tenth of the previous one (a linear rate keeps it constant); the last one reaches the
    # rounding floor, so the order itself (log r[-1] / log r[-2] = 1.6) is not asserted
    assert r[-1] < 1e-14 and r[-2] < 1e-8
    q = r[-3:] / r[-4:-1]
    assert (q[1:] <= 0.1 * q[:-1]).all(), q
    assert res.info["preconditioner"]["builds"] == res.iterations


def test_newton_and_hessian_plbfgs_with_a_density_and_on_an_interval():
    H6 = Polygon.regular(6, 2.0)
    stop = StopRule(tol=1e-8, criterion="grad_norm", max_evals=400)
    a = run("newton", 80, liu_density, surface=H6, rng=3, degree=10, stop=stop)
    b = run("plbfgs", 80, liu_density, surface=H6, rng=3, degree=10, stop=stop,
            preconditioner="hessian", memory=20, update_every=20)
    assert a.converged and b.converged
    assert grad_norm(H6.evaluator(liu_density, degree=10).evaluate(a.points)) <= 1e-8
    I = Interval(-1.0, 1.0)
    c = run("newton", I.grid(64), lambda x: np.exp(-10 * x[:, 0] ** 2), surface=I, degree=12,
            stop=StopRule(tol=1e-12, criterion="grad_scaled"))
    assert c.converged and c.iterations <= 12


def test_newton_resumes_exactly(tmp_path):
    P = Polygon.regular(8, 2.0)
    kw = dict(surface=P, rng=4, stop=StopRule(tol=1e-10, criterion="grad_norm"))
    full = run("newton", 50, None, **kw)
    path = tmp_path / "newton.npz"
    run("newton", 50, None, surface=P, rng=4,
        stop=StopRule(tol=1e-10, criterion="grad_norm", max_evals=12), checkpoint=path,
        checkpoint_every=1)
    res = run("newton", 50, None, **kw, checkpoint=path, resume=True)
    np.testing.assert_array_equal(res.points, full.points)
    assert res.evaluations == full.evaluations


def test_grad_norm_criterion():
    from sphcvt.optimize import CRITERIA

    assert "grad_norm" in CRITERIA
    P = Polygon.square()
    e = P.evaluate(P.sample(30, None, 0))
    rule = StopRule(tol=1e-7, criterion="grad_norm")
    assert rule.value(e) == pytest.approx(float(np.linalg.norm(e.gradient)), rel=1e-14)
    with pytest.raises(InputError, match="criterion"):
        StopRule(criterion="gradnorm")


def test_grad_sqrt_scaled_criterion_is_the_lloyd_energy_gap():
    # ||D^-1/2 grad F|| = 2 (Σ m_i |z_i - c_i|^2)^(1/2): with grad_i F = 2 m_i (z_i - c_i),
    # twice the root of the energy one Lloyd step releases with the cells held fixed
    from sphcvt.optimize import CRITERIA
    from sphcvt.optimize.result import grad_sqrt_scaled

    assert "grad_sqrt_scaled" in CRITERIA
    P = Polygon.regular(6, 2.0)
    z = P.sample(300, lambda x: 1.0 + x[:, 0] ** 2, np.random.default_rng(3))
    ev = P.evaluator(lambda x: 1.0 + x[:, 0] ** 2, degree=8).evaluate(z)
    m, c = ev.moments.mass, ev.moments.centroid
    gap = float(np.sum(m * np.sum((z - c) ** 2, axis=1)))
    rule = StopRule(tol=1e-6, criterion="grad_sqrt_scaled")
    assert rule.value(ev) == pytest.approx(2.0 * np.sqrt(gap), rel=1e-12)
    # every result reports it for its final generators
    res = run("lbfgs", z, lambda x: 1.0 + x[:, 0] ** 2, surface=P, degree=8,
              stop=StopRule(tol=1e-6, criterion="grad_sqrt_scaled", max_evals=500))
    assert res.converged and res.grad_sqrt_scaled < 1e-6
    assert res.grad_sqrt_scaled == pytest.approx(
        grad_sqrt_scaled(P.evaluator(lambda x: 1.0 + x[:, 0] ** 2, degree=8).evaluate(
            res.points)), rel=1e-12)
    assert res.report()["grad_sqrt_scaled"] == res.grad_sqrt_scaled
    # ||D^-1 F|| scaled by sqrt(m) bounds it from both sides
    assert (np.sqrt(m.min()) * ev.grad_scaled <= rule.value(ev)
            <= np.sqrt(m.max()) * ev.grad_scaled)
