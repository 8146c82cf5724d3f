"""Large Voronoi fans on the sphere with a varying density (helper-75's audit): a cell with a
vertex far from its generator -- sets of a few points, or points near one great circle -- had
been integrated by one radially mapped triangle rule per fan, whose error grows without bound
as a fan's side nears π/2 (five points near the equator: masses summing to 2.7x ∫ρ, raising the
degree no help).  Fans above ``engine.BIG_FAN`` are now split by normalised midpoints.

References are independent: ∫ exp(-6 z²) dA = 2π sqrt(π/6) erf(sqrt 6) in closed form, and a
2·10⁶-point Fibonacci lattice sum with nearest-generator labels (its error ~3e-5 relative per
cell here, measured against the degree-20 moments)."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

import sphcvt
from sphcvt.tessellation import engine

EXACT = 2 * math.pi * math.sqrt(math.pi / 6) * math.erf(math.sqrt(6))   # ∫ exp(-6 z²) dA


def _equator_five():
    P = np.c_[np.cos(np.arange(5) * 1.3), np.sin(np.arange(5) * 1.3),
              0.01 * np.array([1, -1, 1, -1, 0.5])]
    return P / np.linalg.norm(P, axis=1)[:, None]


@pytest.mark.parametrize("degree, rtol", [(4, 2e-5), (10, 1e-10), (20, 1e-13)])
def test_masses_sum_to_the_integral_near_a_great_circle(degree, rtol):
    m = sphcvt.cell_moments(sphcvt.SphereVoronoi(_equator_five()), "exp6z2", degree=degree)
    assert m.mass.sum() == pytest.approx(EXACT, rel=rtol)


@pytest.mark.parametrize("n", [4, 5, 6, 8, 12])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_few_random_points(n, seed):
    vor = sphcvt.SphereVoronoi(sphcvt.uniform_random(n, rng=seed))
    m = sphcvt.cell_moments(vor, "exp6z2", degree=8)
    assert m.mass.sum() == pytest.approx(EXACT, rel=1e-7)
    # ρ(x) = ρ(-x): the first moments sum to 0
    assert np.abs(m.first_moment.sum(axis=0)).max() < 1e-6   # degree 8: ~3e-7 at n = 4


def test_cells_against_a_lattice_sum():
    P = _equator_five()
    m = sphcvt.cell_moments(sphcvt.SphereVoronoi(P), "exp6z2", degree=10)
    N = 2_000_000
    F = sphcvt.fibonacci(N)
    rho = np.exp(-6 * F[:, 2] ** 2) * (4 * np.pi / N)
    lab = cKDTree(P).query(F)[1]
    mass = np.bincount(lab, rho, minlength=5)
    energy = np.bincount(lab, rho * ((F - P[lab]) ** 2).sum(axis=1), minlength=5)
    fm = np.stack([np.bincount(lab, rho * F[:, j], minlength=5) for j in range(3)], axis=1)
    np.testing.assert_allclose(m.mass, mass, rtol=2e-4)
    np.testing.assert_allclose(m.energy, energy, rtol=2e-4)
    np.testing.assert_allclose(m.first_moment, fm, rtol=0, atol=2e-4)


def test_split_kernel_tiles_the_fan():
    """The split rule's weights sum to the fan's exact area, and its nodes are unit vectors."""
    from sphcvt.tessellation.triangle_rules import triangle_rule

    vor = sphcvt.SphereVoronoi(_equator_five())
    from sphcvt.sphere.moments import edge_layout

    u, v, e4 = edge_layout(vor)
    bary, w = triangle_rule(12)
    fans = np.arange(2 * len(e4), dtype=np.int64)
    for k in (1, 2, 3):
        nodes, wts = engine._sphere_fan_nodes_split(u, v, e4, fans, bary, w, k)
        assert wts.shape == (len(fans), 4 ** k * len(w))
        np.testing.assert_allclose(np.linalg.norm(nodes, axis=2), 1.0, atol=1e-15)
        # these fans' sides reach ~π: one split leaves pieces of ~π/2 (2e-6 at degree 12)
        assert wts.sum() == pytest.approx(4 * np.pi, rel={1: 1e-5, 2: 1e-9, 3: 1e-13}[k])


def test_ordinary_meshes_take_no_split():
    """Cells of 400 generators have no fan above BIG_FAN: their moments are the one mapped rule
    per fan (the public spherical_triangle_rule, summed here independently of the engine)."""
    from sphcvt.sphere.moments import edge_layout
    from sphcvt.tessellation.triangle_rules import spherical_triangle_rule

    vor = sphcvt.SphereVoronoi(sphcvt.uniform_random(400, rng=3))
    u, v, e4 = edge_layout(vor)
    t, t2, p1, p2 = e4.T
    z = np.concatenate([u[p1], u[p2]])
    a = np.concatenate([v[t2], v[t]])
    b = np.concatenate([v[t], v[t2]])
    cells = np.concatenate([p1, p2])
    nodes, w = spherical_triangle_rule(z, a, b, 6)
    rho = np.exp(-6 * nodes[..., 2] ** 2)
    ref = np.bincount(cells, weights=(w * rho).sum(axis=1), minlength=len(u))
    got = sphcvt.cell_moments(vor, "exp6z2", degree=6).mass
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    # and the five near-equatorial generators' fans are large: the one rule is far off there
    vor5 = sphcvt.SphereVoronoi(_equator_five())
    u, v, e4 = edge_layout(vor5)
    t, t2, p1, p2 = e4.T
    nodes, w = spherical_triangle_rule(np.concatenate([u[p1], u[p2]]),
                                       np.concatenate([v[t2], v[t]]),
                                       np.concatenate([v[t], v[t2]]), 6)
    one_rule = float((w * np.exp(-6 * nodes[..., 2] ** 2)).sum())
    assert abs(one_rule / EXACT - 1) > 1e-2
    assert sphcvt.cell_moments(vor5, "exp6z2", degree=6).mass.sum() == pytest.approx(EXACT,
                                                                                   rel=1e-6)


def test_optimizer_energy_is_the_diagrams():
    """L-BFGS on five generators had minimised the broken energy (E = 0.034 reported where
    the diagram's is ~0.97); its reported energy is now the lattice sum of its diagram."""
    from sphcvt.optimize import StopRule, run

    r = run("lbfgs", 5, "exp6z2", rng=0, degree=10, stop=StopRule(tol=1e-6, max_evals=400))
    P = r.points
    N = 1_000_000
    F = sphcvt.fibonacci(N)
    rho = np.exp(-6 * F[:, 2] ** 2) * (4 * np.pi / N)
    lab = cKDTree(P).query(F)[1]
    energy = float((rho * ((F - P[lab]) ** 2).sum(axis=1)).sum())
    assert r.energy == pytest.approx(energy, rel=5e-4)
