"""The graph-Laplacian preconditioner of Hateley, Wei & Chen (2015, eq. 8) on the sphere."""

import numpy as np
import pytest
import scipy.sparse as sp

from sphcvt.errors import InputError
from sphcvt.optimize.linesearch import transport
from sphcvt.optimize.preconditioners import (LaplacianPreconditioner, graph_laplacian, ic0_solve,
                                             incomplete_cholesky)
from sphcvt.sphere.energy import evaluate
from sphcvt.sphere.pointsets import icosahedral, uniform_random
from sphcvt.sphere.repair import Evaluator


@pytest.fixture(scope="module")
def ico_eval():
    return Evaluator(None, radius=2.0)(icosahedral(3, radius=2.0))


def test_laplacian_structure(ico_eval):
    ev = ico_eval
    A = graph_laplacian(ev.edges, ev.kite_mass, len(ev.points))
    assert abs(A - A.T).max() == 0
    np.testing.assert_allclose(np.asarray(A.sum(axis=1)).ravel(), 0, atol=1e-14 * A.max())
    off = A - sp.diags(A.diagonal())
    assert off.max() <= 0
    # every fan triangle belongs to exactly one kite: the kites tile the sphere
    assert ev.kite_mass.sum() == pytest.approx(4 * np.pi * 2.0**2, rel=1e-12)
    # for near-regular hexagonal cells a_ii = m_i + Σ_j mass(τ_ji) ≈ 2 m_i (Hessian diagonal)
    ratio = A.diagonal() / ev.moments.mass
    assert 1.9 < ratio.min() and ratio.max() < 2.1
    # the nonzero pattern is the Voronoi adjacency
    assert A.nnz == len(ev.points) + 2 * len(ev.edges)


def test_kites_with_density_are_masses():
    z = uniform_random(300, 3)
    ev = Evaluator("exp6z2", degree=6)(z)
    assert ev.kite_mass.sum() == pytest.approx(ev.moments.mass.sum(), rel=1e-12)
    # the diagram path computes the same kites with the same engine (one implementation)
    core = evaluate(z, "exp6z2", degree=6)
    order = np.lexsort(core.edges.T[::-1])
    mine = np.lexsort(np.sort(ev.edges, axis=1).T[::-1])
    np.testing.assert_array_equal(core.edges[order], np.sort(ev.edges, axis=1)[mine])
    np.testing.assert_allclose(core.kite_mass[order], ev.kite_mass[mine], rtol=1e-12)


@pytest.mark.parametrize("solver", ["splu", "amg", "jacobi", "ic0"])
def test_preconditioner_is_spd_on_the_tangent_space(ico_eval, solver):
    ev = ico_eval
    rng = np.random.default_rng(0)
    pre = LaplacianPreconditioner.from_evaluation(ev, solver=solver)
    z = ev.points
    a = transport(z, rng.standard_normal(z.shape))
    b = transport(z, rng.standard_normal(z.shape))
    pa, pb = pre.apply(z, a), pre.apply(z, b)
    # tangent output
    assert np.abs(np.einsum("ij,ij->i", pa, z)).max() <= 1e-12 * np.abs(pa).max() * 2.0
    # symmetric and positive definite
    lhs, rhs = np.sum(a * pb), np.sum(pa * b)
    assert lhs == pytest.approx(rhs, rel=1e-9)
    assert np.sum(a * pa) > 0 and np.sum(b * pb) > 0


def test_splu_solves_the_shifted_laplacian(ico_eval):
    ev = ico_eval
    pre = LaplacianPreconditioner.from_evaluation(ev, solver="splu", shift=2.0)
    rng = np.random.default_rng(1)
    b = rng.standard_normal((len(ev.points), 3))
    x = pre.solve(b)
    np.testing.assert_allclose(pre.matrix @ x, b, atol=1e-9 * np.abs(b).max())
    assert pre.sigma == pytest.approx(2.0 * np.mean(ev.areas) / 4.0)


def test_amg_approximates_the_exact_solve_on_smooth_fields(ico_eval):
    ev = ico_eval
    exact = LaplacianPreconditioner.from_evaluation(ev, solver="splu")
    amg = LaplacianPreconditioner.from_evaluation(ev, solver="amg", cycles=4)
    z = ev.points / 2.0
    g = transport(z, np.stack([z[:, 1] * z[:, 2], np.sin(2 * z[:, 0]), z[:, 0]], 1))
    x0, x1 = exact.apply(z, g), amg.apply(z, g)
    assert np.linalg.norm(x1 - x0) <= 0.05 * np.linalg.norm(x0)


def _dense_ic0(D):
    """IC(0) by its definition, dense and slow: Cholesky with every update outside A's
    pattern dropped."""
    n = len(D)
    P = D != 0
    M = D.astype(float).copy()
    L = np.zeros_like(M)
    for k in range(n):
        L[k, k] = np.sqrt(M[k, k])
        for i in range(k + 1, n):
            if P[i, k]:
                L[i, k] = M[i, k] / L[k, k]
        for j in range(k + 1, n):
            for i in range(j, n):
                if P[i, j] and P[i, k] and P[j, k]:
                    M[i, j] -= L[i, k] * L[j, k]
    return L


def test_ic0_is_the_zero_fill_cholesky_factor():
    # on a shifted graph Laplacian of 42 cells: the compiled factor equals the definition's,
    # and the solve inverts L L^T
    small = evaluate(icosahedral(1), None)
    pre = LaplacianPreconditioner.from_evaluation(small, solver="ic0")
    D = pre.matrix.toarray()
    L = _dense_ic0(D)
    ip, ix, data = incomplete_cholesky(pre.matrix)
    mine = sp.csc_matrix((data, ix, ip), shape=D.shape).toarray()
    np.testing.assert_allclose(mine, L, rtol=1e-13, atol=1e-15 * np.abs(L).max())
    assert not np.allclose(L @ L.T, D)  # incomplete: fill was dropped
    # on the pattern of A, L L^T equals A (the defining property of IC(0))
    np.testing.assert_allclose((L @ L.T)[D != 0], D[D != 0], rtol=1e-12)
    b = np.random.default_rng(2).standard_normal((len(D), 3))
    np.testing.assert_allclose(L @ (L.T @ pre.solve(b)), b, atol=1e-12 * np.abs(b).max())


def test_ic0_is_exact_without_fill():
    # a path graph in natural order has no fill: IC(0) is the Cholesky factor
    n = 40
    A = sp.diags([-np.ones(n - 1), 2.01 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]).tocsr()
    b = np.random.default_rng(3).standard_normal(n)
    x = ic0_solve(incomplete_cholesky(A), b)
    np.testing.assert_allclose(A @ x, b, atol=1e-12)
    with pytest.raises(InputError, match="non-positive pivot"):
        incomplete_cholesky(sp.diags([-np.ones(2), np.ones(3), -np.ones(2)], [-1, 0, 1]))
    f = incomplete_cholesky(A)
    with pytest.raises(InputError, match=r"b must have shape \(40,\)"):
        ic0_solve(f, np.ones(3))
    with pytest.raises(InputError, match="square"):
        incomplete_cholesky(sp.csr_matrix(np.ones((2, 3))))
    with pytest.raises(InputError, match="diagonal entry"):
        incomplete_cholesky(sp.csr_matrix(np.array([[1.0, 0.0], [0.0, 0.0]])))


def test_a_component_without_boundary_contact_is_shifted():
    # a boundary only at cell 0 of two separate pairs: the pair {2, 3} has zero row sums, so
    # A is singular there -- exactly with unit weights, to rounding with random ones (IC(0)
    # then met a pivot of ~1e-8 and its solves gave 1e15); such a component gets the shift
    # of a closed surface, and IC(0) and the exact solve stay in use
    rng = np.random.default_rng(7)
    for weights in (np.ones(3), rng.uniform(0.3, 3.0, 3)):
        for solver in ("ic0", "splu"):
            pre = LaplacianPreconditioner(np.array([[0, 1], [2, 3], [3, 4]]), weights, 5,
                                          areas_mean=1.0, solver=solver,
                                          boundary_mass=np.array([1.0, 0, 0, 0, 0]))
            assert pre.solver == solver and pre.sigma > 0
            b = rng.standard_normal((5, 2))
            np.testing.assert_allclose(pre.matrix @ pre.solve(b), b, atol=1e-10)
    ok = LaplacianPreconditioner(np.array([[0, 1], [1, 2]]), np.ones(2), 3, areas_mean=1.0,
                                 solver="ic0", boundary_mass=np.array([1.0, 0.0, 0.0]))
    assert ok.solver == "ic0" and ok.sigma == 0.0    # one component touching the boundary
    b = np.random.default_rng(5).standard_normal((3, 2))
    np.testing.assert_allclose(ok.matrix @ ok.solve(b), b, atol=1e-12)  # a path: no fill


def test_bad_input():
    with pytest.raises(InputError, match="edges"):
        graph_laplacian(np.zeros((3, 3), int), np.ones(3), 5)
    with pytest.raises(InputError, match="kite_mass"):
        graph_laplacian(np.zeros((3, 2), int), np.ones(2), 5)
    with pytest.raises(InputError, match="edges"):
        graph_laplacian(np.array([[0, 7]]), np.ones(1), 5)
    with pytest.raises(InputError, match="solver"):
        LaplacianPreconditioner(np.array([[0, 1]]), np.ones(1), 2, areas_mean=1.0,
                                solver="nope")
    with pytest.raises(InputError, match="zero row"):   # nothing but zero rows
        LaplacianPreconditioner(np.array([[0, 1]]), np.zeros(1), 3, areas_mean=1.0,
                                solver="jacobi")
    # an isolated cell (rho = 0 on it and around it) gets the mean diagonal: definite
    pre = LaplacianPreconditioner(np.array([[0, 1]]), np.ones(1), 3, areas_mean=1.0,
                                  solver="jacobi")
    d = pre.matrix.diagonal()
    assert d[2] > 0 and d[2] == pytest.approx(d[0])   # the mean of the rows that have one


def _scipy_laplacian(edges, w, n, b=None, sigma=None):
    """Eq. (8) by scipy's sparse arithmetic: the reference the in-place assembly must equal."""
    i, j = edges[:, 0].astype(np.int64), edges[:, 1].astype(np.int64)
    w = np.abs(w)
    W = sp.csr_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                      shape=(n, n))
    W.sum_duplicates()
    diag = W @ np.ones(n)
    if b is not None:
        diag = diag + 2.0 * np.abs(b)
    A = (sp.diags(diag, format="csr") - W).tocsr()
    if sigma is not None:
        A = (A + sp.diags(sigma * A.diagonal())).tocsr()
    return A


def _same_csr(A, B):
    A, B = sp.csr_matrix(A), sp.csr_matrix(B)
    assert (A.indptr.dtype, A.indices.dtype) == (B.indptr.dtype, B.indices.dtype)
    np.testing.assert_array_equal(A.indptr, B.indptr)
    np.testing.assert_array_equal(A.indices, B.indices)
    assert A.data.tobytes() == B.data.tobytes()  # bitwise


_LEAN = ("sphere", "shuffled", "boundary", "int64")


@pytest.mark.parametrize("case", [*_LEAN, "duplicate", "loop", "zero weight", "isolated",
                                  "big-endian", "hub"])
def test_graph_laplacian_equals_scipys_arithmetic_bitwise(ico_eval, case):
    # the in-place assembly (issue 14: a third of the temporary memory) must give the matrix
    # scipy's sums give, entry by entry and bit by bit, and hand the inputs it does not cover
    # (repeated edges, loops, zero weights, cells without edges) to that arithmetic itself
    rng = np.random.default_rng(3)
    edges, w, n = ico_eval.edges.copy(), ico_eval.kite_mass.copy(), len(ico_eval.points)
    b = None
    if case == "shuffled":
        p = rng.permutation(len(edges))
        edges, w = edges[p][:, ::-1].copy(), w[p] * np.where(rng.random(len(p)) < 0.5, -1, 1)
    elif case == "boundary":
        b = rng.random(n) * (rng.random(n) < 0.3)
    elif case == "int64":
        edges = edges.astype(np.int64)
    elif case == "duplicate":
        edges, w = np.vstack([edges, edges[:5, ::-1]]), np.concatenate([w, w[:5] * 0.5])
    elif case == "loop":
        edges, w = np.vstack([edges, [[7, 7]]]).astype(edges.dtype), np.concatenate([w, [1.0]])
    elif case == "zero weight":
        w[11] = 0.0
    elif case == "isolated":
        n = n + 2
    elif case == "big-endian":  # e.g. read from a file written on another machine
        edges = edges.astype(">i8")
    elif case == "hub":  # one cell next to 100 others, listed backwards
        edges = np.vstack([edges, [[n + k, 0] for k in range(99, -1, -1)]]).astype(edges.dtype)
        w, n = np.concatenate([w, np.full(100, 0.5)]), n + 100
        edges = np.vstack([edges, [[n - 1 - k, n - 2 - k] for k in range(99)]]).astype(edges.dtype)
        w = np.concatenate([w, np.full(99, 0.25)])
    from sphcvt.optimize.preconditioners import _assemble_laplacian

    A, lean = _assemble_laplacian(edges, w, n, b)
    assert (lean is not None) == (case in _LEAN)  # the in-place assembly ran where it should
    _same_csr(A, _scipy_laplacian(edges, w, n, b))
    if case not in ("isolated", "zero weight"):
        areas_mean = 4 * np.pi * 4.0 / len(ico_eval.points)
        pre = LaplacianPreconditioner(edges, w, n, areas_mean=areas_mean, radius=2.0,
                                      solver="jacobi", boundary_mass=b)
        _same_csr(pre.matrix, _scipy_laplacian(edges, w, n, b, sigma=pre.sigma))
