"""The exact Hessian of the CVT energy on the sphere, and the modified-Cholesky preconditioner."""

import numpy as np
import pytest
import scipy.sparse as sp

from sphcvt.density import as_density
from sphcvt.optimize import StopRule, run
from sphcvt.optimize.preconditioners import HessianPreconditioner, modified_cholesky
from sphcvt.sphere.energy import evaluate
from sphcvt.sphere.hessian import energy_hessian
from sphcvt.sphere.repair import Evaluator


def _tangent(z, v):
    u = z / np.linalg.norm(z, axis=1)[:, None]
    return v - np.einsum("ij,ij->i", v, u)[:, None] * u


@pytest.mark.parametrize("density,radius", [(None, 1.0), ("exp6z2", 1.0), (None, 2.5)])
def test_hessian_matches_finite_differences_of_the_tangent_gradient(density, radius):
    z = run("lloyd", 150, density, stop=StopRule(tol=0, max_evals=4), radius=radius,
            degree=10).points  # not a critical point: the curvature term matters
    ev = evaluate(z, density, radius=radius, degree=12)
    H = energy_hessian(ev, density, nodes=8)
    assert H.shape == (450, 450)
    assert abs(H - H.T).max() <= 1e-13 * abs(H).max()
    v = _tangent(z, np.random.default_rng(1).standard_normal(z.shape))
    hv = (H @ v.ravel()).reshape(-1, 3)
    eps = 1e-6 * radius

    def grad(p):
        p = p / np.linalg.norm(p, axis=1)[:, None] * radius
        return evaluate(p, density, radius=radius, degree=12).gradient

    fd = _tangent(z, (grad(z + eps * v) - grad(z - eps * v)) / (2 * eps))
    assert np.abs(hv - fd).max() <= 1e-6 * np.abs(fd).max()
    # the repair path's evaluation gives the same matrix; normal fields are annihilated
    fast = Evaluator(as_density(density), radius=radius, degree=12).evaluate(z)
    assert abs(energy_hessian(fast, density, nodes=8) - H).max() <= 1e-12 * abs(H).max()
    assert np.abs(H @ z.ravel()).max() <= 1e-12 * abs(H).max() * radius


def test_rotations_are_null_modes_at_a_cvt():
    res = run("plbfgs", 162, None, stop=StopRule(tol=1e-10, max_evals=800), rng=2)
    assert res.converged
    ev = evaluate(res.points)
    H = energy_hessian(ev)
    z = res.points
    scale = abs(H).max()
    for w in np.eye(3):
        rot = np.cross(w, z)
        assert np.linalg.norm(H @ rot.ravel()) <= 1e-6 * scale * np.linalg.norm(rot)
    # and the Hessian is positive semi-definite there (a local minimum)
    lam = np.linalg.eigvalsh(H.toarray())
    assert lam.min() >= -1e-8 * lam.max()


def test_small_cells_follow_the_planar_block_formula():
    # Asami / Iri in the plane (the small-cell limit on the sphere): for neighbours at distance
    # d sharing an edge of length L centred on their midpoint,
    # H_ij = -(d L / 2) e e^T + (L^3 / 6 d) t t^T (e along z_j - z_i, t along the edge)
    from sphcvt.sphere.hessian import voronoi_edge_arcs
    from sphcvt.sphere.pointsets import icosahedral

    z = icosahedral(5)
    ev = Evaluator(None).evaluate(z)
    H = energy_hessian(ev).tocsr()
    cells, a, b = voronoi_edge_arcs(ev)
    for k in range(0, len(cells), len(cells) // 7):
        i, j = cells[k]
        d = np.linalg.norm(z[i] - z[j])
        e = (z[j] - z[i]) / d
        L = np.arccos(np.clip(a[k] @ b[k], -1, 1))
        t = (b[k] - a[k]) / np.linalg.norm(b[k] - a[k])
        off = np.linalg.norm(0.5 * (a[k] + b[k]) - 0.5 * (z[i] + z[j]))  # edge not centred
        block = H[3 * i:3 * i + 3, 3 * j:3 * j + 3].toarray()
        assert e @ block @ e == pytest.approx(-d * L / 2, rel=5e-3)
        assert t @ block @ t == pytest.approx(L**3 / (6 * d) + 2 * L * off**2 / d, rel=5e-2)


def test_modified_cholesky_shifts_until_definite():
    A = sp.csr_matrix(np.diag([2.0, 1.0, -0.5, 3.0]) + 0.1 * np.ones((4, 4)))
    lu, tau = modified_cholesky(A, np.ones(4), tau=1e-3)
    assert tau > 0.4  # -0.5 + 0.1 needs a shift of about 0.4
    assert np.linalg.eigvalsh(A.toarray() + tau * np.eye(4)).min() > 0
    x = lu.solve(np.ones(4))
    np.testing.assert_allclose((A.toarray() + tau * np.eye(4)) @ x, np.ones(4), atol=1e-12)
    lu, tau = modified_cholesky(sp.eye(4) * 2.0, np.ones(4), tau=1e-3)
    assert tau == 1e-3
    with pytest.raises(ValueError, match="D"):
        modified_cholesky(A, np.zeros(4), tau=1e-3)
    with pytest.raises(ValueError, match="tau"):
        modified_cholesky(A, np.ones(4), tau=0.0)


def test_hessian_preconditioner_validates_and_is_symmetric_positive():
    z = run("lloyd", 100, None, stop=StopRule(tol=0, max_evals=3)).points
    ev = evaluate(z)
    H = energy_hessian(ev)
    pre = HessianPreconditioner(H, z, ev.moments.mass, areas_mean=4 * np.pi / 100)
    rng = np.random.default_rng(0)
    a, b = (_tangent(z, rng.standard_normal(z.shape)) for _ in range(2))
    pa, pb = pre.apply(z, a), pre.apply(z, b)
    assert np.sum(pa * b) == pytest.approx(np.sum(a * pb), rel=1e-10)
    assert np.sum(pa * a) > 0
    with pytest.raises(ValueError, match="hessian"):
        HessianPreconditioner(H[:30, :30], z, ev.moments.mass, areas_mean=0.1)
    with pytest.raises(ValueError, match="mass"):
        HessianPreconditioner(H, z, 0 * ev.moments.mass, areas_mean=0.1)


@pytest.mark.parametrize("method", ["plbfgs", "pnlcg"])
def test_optimizers_with_the_exact_hessian_converge(method):
    res = run(method, 642, None, stop=StopRule(tol=1e-7, max_evals=600), rng=4,
              preconditioner="hessian")
    assert res.converged, res.message
    ref = run("plbfgs", 642, None, stop=StopRule(tol=1e-7, max_evals=600), rng=4)
    # both reach a CVT of about the same energy (local minima differ slightly)
    assert res.energy == pytest.approx(ref.energy, rel=5e-3)
    with pytest.raises(ValueError, match="preconditioner"):
        run(method, 50, None, preconditioner="cholesky")


@pytest.mark.parametrize("n, density, tol0", [(50, None, 1e-3), (400, None, 1e-4),
                                             (50, "exp6z2", 1e-3)])
def test_newton_converges_superlinearly_on_the_sphere(n, density, tol0):
    # the rotations make H singular at a CVT; the shift falls by 10 per Newton step instead
    # of staying at tau_0 = mean area (0.25 at n = 50: a linear rate, 118 iterations from
    # r_rms 1e-3 to 1e-10 before the change, 95 at n = 400 and 159 unconverged with exp6z2)
    start = run("lbfgs", n, density, rng=1, stop=StopRule(tol=tol0)).points
    # a fixed degree: the automatic one is raised on the way (a jump in the residual)
    res = run("newton", start, density, stop=StopRule(tol=1e-10, max_evals=40), degree=16)
    assert res.converged and res.iterations <= 8, (res.iterations, res.message)
    if density is None:
        r = res.residual_history
        q = r[-3:] / r[-4:-1]   # contraction factors shrink (a linear rate keeps them constant)
        assert (q[1:] < 0.5 * q[:-1]).all(), q
        assert res.info["preconditioner"]["tau"] < 1e-3 * (4 * np.pi / n)
    # with exp6z2 the shift stops at 1e-3 tau_0, where H + tau D stops factoring (the density's
    # Hessian at degree 16 is definite only to about that): a linear rate of about 0.04
