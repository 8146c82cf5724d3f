"""Algorithms 2-4 against exact answers: Test 3's centroids, Test 6's capacities, the
developable surface, the Euclidean CVT of a square."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

from sphcvt.errors import DegenerateInputError, InputError
from sphcvt.geodesic.algorithms import gcvt, initial_generators, power_diagram
from sphcvt.geodesic.cells import partition
from sphcvt.geodesic.domains import named_domain
from sphcvt.geodesic.eikonal import EikonalSolver
from sphcvt.geodesic.reference import (developable_reference, rectangle_lloyd,
                                       sampled_power_masses)


def _matched_error(got, exact):
    return min(np.linalg.norm(got[list(p)] - exact, axis=1).max()
               for p in itertools.permutations(range(len(exact))))


@pytest.mark.parametrize("init", [[[-0.6, -0.6], [-0.4, -0.6], [-0.4, 0.0]],
                                  [[-0.6, 0.6], [-0.4, 0.6], [-0.5, 0.4]]])
def test_test3_chebyshev_lshape_exact_centroids(init):
    # Test 3 (Fig. 5): the Chebyshev CVT of the L-shape is the three unit squares with centroids
    # (0.5, 0.5), (-0.5, -0.5), (-0.5, 0.5); the paper reports an error of order dx
    dx = 0.05
    d = named_domain("lshape", dx)
    r = gcvt(d, np.array(init), metric="chebyshev")
    assert r.converged and r.algorithm.startswith("algorithm 3")
    err = _matched_error(r.generators, np.array([[0.5, 0.5], [-0.5, -0.5], [-0.5, 0.5]]))
    assert err < 0.5 * dx      # measured 0.015 (= 0.3 dx) and 0.014
    np.testing.assert_allclose(r.masses, 1.0, rtol=0.03)
    # the K-means functional decreases along the iteration (Fig. 2, bottom right)
    e = np.array(r.history["energy"])
    assert (np.diff(e) <= 1e-3 * e[0]).all()


def test_mean_centroids_match_exact_square_cvt():
    # Algorithm 2 with the Euclidean metric in the unit square vs Lloyd with exact cells
    dx = 0.03
    d = named_domain("square", dx)
    init = np.array([[0.2, 0.3], [0.7, 0.2], [0.5, 0.8], [0.25, 0.75]])
    ref, _ = rectangle_lloyd(init, (0, 1, 0, 1))
    r = gcvt(d, ref, tol=1e-6)       # the exact CVT is (nearly) a fixed point
    assert np.abs(r.generators - ref).max() < 0.1 * dx
    r2 = gcvt(d, ref, centroid="geodesic", tol=1e-5)
    assert np.abs(r2.generators - ref).max() < 0.25 * dx


def test_developable_geodesic_cvt_equals_unrolled_rectangle_cvt():
    # z = -x^2 is isometric to a rectangle: its geodesic CVT is the Euclidean CVT of the
    # unrolled rectangle [s(-1), s(1)] x [0, 1], mapped back by x = s^-1
    dx = 0.04
    d = named_domain("developable", dx)
    init = np.array([[-0.5, 0.3], [0.1, 0.6], [0.6, 0.45]])
    ref, _ = developable_reference(init)
    r = gcvt(d, init, tol=1e-4)
    assert r.converged
    # measured 0.015 (0.38 dx): the discrete energy is flat along the strips' shift, and the
    # O(h) errors of the distances leave several discrete fixed points within O(dx)
    assert np.abs(r.generators - ref).max() < 0.5 * dx
    # the exact answer is (nearly) a fixed point of the discrete iteration: measured 0.0044
    r2 = gcvt(d, ref, tol=1e-4)
    assert np.abs(r2.generators - ref).max() < 0.2 * dx
    # without the surface's area element (Lebesgue measure in the parameters) the centroids are
    # visibly elsewhere: the test can tell
    assert np.abs(ref[0, 0] - (-2 / 3)) > 0.05
    np.testing.assert_allclose(r.masses.sum(), 2 * 1.4789428575445975, rtol=1e-3)


@pytest.mark.parametrize("caps", [[0.3, 0.25, 0.18, 0.12, 0.1, 0.05],
                                  [0.3, 0.24, 0.15, 0.1, 0.08, 0.06, 0.05, 0.02]])
def test_test6_power_diagram_capacities(caps):
    # Test 6 (Fig. 8): masses within 1 % of the capacities, checked on the exact Euclidean
    # additively weighted diagram of the final generators and weights (fine grid)
    dx = 0.025
    d = named_domain("square", dx)
    xs = [0.4, 0.5, 0.6] if len(caps) == 6 else [0.4, 0.45, 0.55, 0.6]
    init = np.array(list(itertools.product(xs, [0.4, 0.6])))
    r = power_diagram(d, init, caps)
    assert r.converged and r.weights is not None
    np.testing.assert_allclose(r.masses, caps, rtol=1e-3)
    caps = np.array(caps)
    exact = sampled_power_masses(r.generators, r.weights, n=800)
    rel = np.abs(exact - caps) / caps
    big = caps >= 0.06
    assert rel[big].max() < 0.01           # measured <= 0.75 %
    # the two smallest cells of the K = 8 list (radius about 3 dx) are within 2.5 % at this dx
    # (measured 1.2 % and 2.0 %); validation/camilli_festa.py shows 1 % at dx = 0.005
    assert rel.max() < 0.025
    # generators are the centroids of their cells (up to the stopping tolerance)
    part = r.partition
    cent = np.array([(w[:, None] * d.mesh.points[n]).sum(0) / w.sum() for n, w in part.cells()])
    assert np.abs(cent - r.generators).max() < 2 * d.mesh.dx / 10


def test_partition_masses_and_jacobian():
    d = named_domain("square", 0.04)
    s = EikonalSolver(d.mesh)
    y = np.array([[0.3, 0.4], [0.7, 0.6], [0.5, 0.15]])
    sol = s.solve(y, offsets=[0.0, 0.05, -0.02])
    p = partition(s, sol, d.node_density(), 3)
    assert p.masses.sum() == pytest.approx(1.0, rel=1e-12)
    exact = sampled_power_masses(y, [0.0, 0.05, -0.02], n=600)
    np.testing.assert_allclose(p.masses, exact, atol=0.01)
    J = p.mass_jacobian()
    np.testing.assert_allclose(J, J.T)
    np.testing.assert_allclose(J.sum(axis=1), 0, atol=1e-12)
    assert (np.diag(J) > 0).all() and (J[~np.eye(3, dtype=bool)] <= 0).all()


def test_surfaces_run_and_report_embedding():
    d = named_domain("torus", 0.15)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = gcvt(d, 6, rng=2, max_iter=5)
    assert r.embedded.shape == (6, 3)
    # embedded points lie on the torus (R = 1, r = 0.5)
    rho = np.hypot(r.embedded[:, 0], r.embedded[:, 1])
    np.testing.assert_allclose((rho - 1) ** 2 + r.embedded[:, 2] ** 2, 0.25, rtol=1e-12)
    assert r.masses.sum() == pytest.approx(d.mass(), rel=1e-12)


def test_gaussian_density_shrinks_central_cells():
    from sphcvt.density import FunctionDensity

    d = named_domain("disk", 0.05)
    gauss = FunctionDensity(lambda p: np.exp(-8 * (p ** 2).sum(axis=1)))
    r = gcvt(d, 5, density=gauss, rng=1)
    r0 = gcvt(d, 5, rng=1)
    assert np.linalg.norm(r.generators, axis=1).mean() < np.linalg.norm(r0.generators,
                                                                         axis=1).mean()


def test_bad_inputs():
    d = named_domain("lshape", 0.2)
    with pytest.raises(InputError, match="outside the domain"):
        gcvt(d, np.array([[0.5, -0.5], [0.5, 0.5]]))
    with pytest.raises(DegenerateInputError, match="coincide"):
        gcvt(d, np.array([[0.5, 0.5], [0.5, 0.5]]))
    with pytest.raises(InputError, match="K must be >= 1"):
        initial_generators(d, 0)
    with pytest.raises(InputError, match="domain's mass"):
        power_diagram(named_domain("square", 0.2), np.array([[0.3, 0.3], [0.7, 0.7]]),
                      [0.5, 0.4])
    with pytest.raises(InputError, match="its own metric"):
        gcvt(named_domain("cylinder", 0.3), 3, metric="chebyshev")


@pytest.mark.filterwarnings("ignore::sphcvt.errors.ConvergenceWarning")
def test_checkpoint_resume_repeats_the_uninterrupted_run(tmp_path):
    d = named_domain("lshape", 0.1)
    init = np.array([[-0.6, -0.6], [-0.4, -0.6], [-0.4, 0.0]])
    full = gcvt(d, init, metric="chebyshev", tol=1e-6, max_iter=8)
    ck = tmp_path / "ck.npz"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gcvt(d, init, metric="chebyshev", tol=1e-6, max_iter=5, checkpoint=ck,
             checkpoint_every=5)
    again = gcvt(d, init, metric="chebyshev", tol=1e-6, max_iter=8, checkpoint=ck,
                 resume=True)
    np.testing.assert_array_equal(again.generators, full.generators)
    assert again.iterations == full.iterations
    np.testing.assert_array_equal(again.trajectory, full.trajectory)
    with pytest.raises(InputError, match="different problem"):
        gcvt(d, init, metric="euclid", tol=1e-6, max_iter=8, checkpoint=ck, resume=True)
    # power diagrams too
    sq = named_domain("square", 0.1)
    y0 = np.array([[0.3, 0.3], [0.7, 0.6]])
    p_full = power_diagram(sq, y0, [0.7, 0.3], max_iter=6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        power_diagram(sq, y0, [0.7, 0.3], max_iter=3, checkpoint=tmp_path / "p.npz",
                      checkpoint_every=3)
    p2 = power_diagram(sq, y0, [0.7, 0.3], max_iter=6, checkpoint=tmp_path / "p.npz",
                       resume=True)
    np.testing.assert_array_equal(p2.generators, p_full.generators)
    np.testing.assert_array_equal(p2.weights, p_full.weights)
