"""The fast-marching eikonal solver: exact distances, fim-python, periodic seams, adjoint."""

from __future__ import annotations

import numpy as np
import pytest

from sphcvt.errors import InputError
from sphcvt.geodesic.domains import named_domain
from sphcvt.geodesic.eikonal import EikonalSolver
from sphcvt.geodesic.hamiltonians import Euclidean, Maximum, Minkowski, Riemannian, as_hamiltonian
from sphcvt.geodesic.meshing import disk_mesh, icosphere_mesh, rectangle_mesh

Y = np.array([0.1, 0.2])


@pytest.fixture(scope="module")
def disk():
    return disk_mesh(0.04)


@pytest.mark.parametrize("metric,order", [("euclid", 2), ("chebyshev", np.inf),
                                          ("manhattan", 1), ("minkowski:3", 3),
                                          ("minkowski:1.5", 1.5)])
def test_norm_distances_in_convex_domain(disk, metric, order):
    # in a convex domain the distance of a norm is the norm of the difference
    sol = EikonalSolver(disk, metric).solve(Y[None])
    exact = np.linalg.norm(disk.points - Y, ord=order, axis=1)
    err = sol.values - exact
    h = disk.h_mean
    # monotone scheme from exact initial values: never below the true distance
    assert err.min() > -1e-12
    # mean error O(h); the maximum sits on the kinks of the polyhedral norms (s = 1, inf),
    # where first-order interpolation smears (measured 0.4 h .. 2.2 h at this dx)
    assert err.mean() < 0.35 * h
    assert err.max() < (3.0 if order in (1, np.inf) else 0.6) * h


def test_error_decreases_with_dx():
    errs = []
    for dx in (0.08, 0.04, 0.02):
        m = disk_mesh(dx)
        sol = EikonalSolver(m, "chebyshev").solve(Y[None])
        errs.append(np.mean(sol.values - np.linalg.norm(m.points - Y, ord=np.inf, axis=1)))
    assert errs[2] < 0.7 * errs[1] < 0.5 * errs[0]


def test_constant_riemannian_metric_is_a_norm(disk):
    g = np.array([[2.0, 0.6], [0.6, 0.5]])
    sol = EikonalSolver(disk, Riemannian(g)).solve(Y[None])
    d = disk.points - Y
    exact = np.sqrt(np.einsum("ij,jk,ik->i", d, g, d))
    err = sol.values - exact
    assert err.min() > -1e-12 and err.mean() < 0.35 * disk.h_mean


def test_maximum_of_hamiltonians(disk):
    # max(|p|_1, |p|_inf) ... the gauge is min(|v|_inf, |v|_1) = |v|_inf: the maximum's
    # distance is the smaller one
    h = Maximum(Minkowski(np.inf), Minkowski(1.0))
    a = EikonalSolver(disk, h).solve(Y[None]).values
    b = EikonalSolver(disk, "chebyshev").solve(Y[None]).values
    np.testing.assert_allclose(a, b, atol=1e-12)
    # max(H_euclid, H_riemann) with g = 4 I: the gauge min(|v|, 2|v|) = |v|
    h2 = Maximum(Euclidean(), Riemannian(4 * np.eye(2)))
    np.testing.assert_allclose(EikonalSolver(disk, h2).solve(Y[None]).values,
                               EikonalSolver(disk).solve(Y[None]).values, atol=1e-12)


def test_agrees_with_fim_python_on_the_paraboloid_metric():
    fimpy = pytest.importorskip("fimpy.solver")
    d = named_domain("paraboloid", 0.08)
    m = d.mesh
    src = int(np.argmin(np.linalg.norm(m.points - [0.3, -0.2], axis=1)))
    # fim-python solves <grad phi, D grad phi> = 1 per element: D = g^-1
    D = np.linalg.inv(d.metric.tensors(m.points[m.triangles].mean(axis=1)))
    fim = fimpy.create_fim_solver(m.points, m.triangles, D, precision=np.float64, device="cpu")
    phi = fim.comp_fim(np.array([src]), np.array([0.0]))
    ours = EikonalSolver(m, d.metric).solve(m.points[src][None]).values
    diff = np.abs(phi - ours)
    # two first-order schemes on the same mesh: agree to O(h) (measured max 0.3 h, mean 0.1 h)
    assert diff.max() < 0.6 * m.h_mean and diff.mean() < 0.2 * m.h_mean
    assert np.corrcoef(phi, ours)[0, 1] > 0.999


def test_periodic_cylinder_distance_across_the_seam():
    d = named_domain("cylinder", 0.05)
    m = d.mesh
    y = np.array([3.0, 0.0])  # near the seam x = pi
    u = EikonalSolver(m, d.metric).solve(y[None]).values
    dx = m.min_image(m.points - y)
    exact = np.hypot(dx[:, 0], dx[:, 1])   # r = 1: the cylinder unrolls isometrically
    assert (u - exact).min() > -1e-9
    assert (u - exact).mean() < 0.35 * m.h_mean and (u - exact).max() < m.h_mean


def test_sphere_mesh_great_circle_distance():
    m = icosphere_mesh(4)
    y = np.array([0.0, 0.0, 1.0])
    u = EikonalSolver(m).solve(y[None]).values
    exact = np.arccos(np.clip(m.points @ y, -1, 1))
    # polyhedral distance is shorter than the great circle by O(h^2); plus the scheme's O(h)
    err = u - exact
    assert np.abs(err).max() < 0.5 * m.h_mean and abs(err.mean()) < 0.2 * m.h_mean


def test_multi_source_labels_nearest_generator(disk):
    rng = np.random.default_rng(1)
    ys = rng.uniform(-0.6, 0.6, (12, 2))
    sol = EikonalSolver(disk).solve(ys)
    d = np.linalg.norm(disk.points[:, None] - ys[None], axis=2)
    exact = d.argmin(axis=1)
    gap = np.sort(d, axis=1)[:, 1] - d.min(axis=1)
    clear = gap > 1.5 * disk.h_mean   # away from the bisectors the label is exact
    assert (sol.labels[clear] == exact[clear]).all()
    assert (sol.labels == exact).mean() > 0.97
    # the multi-source value is the minimum of the single-source solves
    single = np.stack([EikonalSolver(disk).solve(y[None]).values for y in ys[:3]])
    multi3 = EikonalSolver(disk).solve(ys[:3]).values
    # up to the bisectors, where a node's stencil may hold only one label
    diff = multi3 - single.min(axis=0)
    assert np.abs(diff).max() < 0.5 * disk.h_mean
    assert np.abs(diff).mean() < 0.02 * disk.h_mean


def test_power_offsets_shift_values(disk):
    s = EikonalSolver(disk)
    a = s.solve(Y[None]).values
    b = s.solve(Y[None], offsets=[0.3]).values
    np.testing.assert_allclose(b, a - 0.3, atol=1e-12)


@pytest.mark.parametrize("metric", ["euclid", "chebyshev", "minkowski:3",
                                    Riemannian(np.array([[2.0, 0.3], [0.3, 1.0]]))])
def test_adjoint_gradient_matches_finite_differences(metric):
    m = rectangle_mesh(0.05)
    s = EikonalSolver(m, metric)
    nodes = np.flatnonzero(np.linalg.norm(m.points - 0.5, axis=1) < 0.3)
    w = np.random.default_rng(0).uniform(0.5, 1.5, len(nodes)) * 1e-3
    y = np.array([0.47, 0.53])
    F, g, _, _ = s.objective(y, nodes, w)
    e = 1e-6
    fd = [(s.objective(y + e * v, nodes, w)[0] - s.objective(y - e * v, nodes, w)[0]) / (2 * e)
          for v in np.eye(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-9)
    # F is the sum over the nodes of the full solve's values
    full = s.solve(y[None]).values
    assert F == pytest.approx((w * full[nodes] ** 2).sum(), rel=1e-12)


def test_hamiltonian_arguments():
    assert as_hamiltonian("minkowski:inf").name == "chebyshev"
    assert as_hamiltonian(1).name == "minkowski:1"
    with pytest.raises(InputError, match="s must be >= 1"):
        Minkowski(0.5)
    with pytest.raises(InputError, match="unknown metric"):
        as_hamiltonian("taxicab")
    with pytest.raises(InputError, match="positive definite"):
        Riemannian(np.array([[1.0, 2.0], [2.0, 1.0]])).tensors(np.zeros((3, 2)))
    with pytest.raises(InputError, match="3-d surface meshes"):
        EikonalSolver(icosphere_mesh(1), "chebyshev")


@pytest.mark.parametrize("metric", ["euclid", "minkowski:3"])
def test_march_arrays_and_index_width_do_not_change_the_solution(metric):
    """The march reads 32-bit copies of the mesh's index arrays and each star entry's vertex
    position; the 64-bit arrays (meshes beyond 2^31 entries) give bitwise the same solve and
    the same objective and gradient (the reverse sweep's stencils)."""
    m = disk_mesh(0.05)
    tri, star_ptr, star_tri, star_j = m.march_arrays
    assert tri.dtype == np.int32 and star_j.dtype == np.int8
    a = np.repeat(np.arange(m.n_nodes), np.diff(m.star_ptr))
    assert np.array_equal(m.triangles[m.star_tri, star_j.astype(np.int64)], a)
    y = np.array([[0.3, 0.1], [-0.4, 0.2], [0.0, -0.5]])
    nodes = np.flatnonzero(np.linalg.norm(m.points - [0.3, 0.1], axis=1) < 0.4)
    w = np.full(len(nodes), 1e-3)
    s32 = EikonalSolver(m, metric)
    sol32, obj32 = s32.solve(y), s32.objective(y[0], nodes, w)[:2]
    m._march = (m.triangles.astype(np.int64), m.star_ptr.astype(np.int64),
                m.star_tri.astype(np.int64), star_j)
    s64 = EikonalSolver(m, metric)
    sol64, obj64 = s64.solve(y), s64.objective(y[0], nodes, w)[:2]
    assert s64._heap.dtype == np.int64
    assert np.array_equal(sol32.values, sol64.values)
    assert np.array_equal(sol32.labels, sol64.labels) and sol32.labels.dtype == np.int64
    assert np.array_equal(sol32.order, sol64.order)
    assert obj32[0] == obj64[0] and np.array_equal(obj32[1], obj64[1])
