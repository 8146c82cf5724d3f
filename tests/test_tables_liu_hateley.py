"""Published numbers of Liu et al. (2009, Tables I-II) and Hateley, Wei & Chen (2015, Tables
1-6) that a run of the suite's size can check (the full reproductions, with every row and the
averages over random starts, are validation/liu_tables.py and validation/hateley_tables.py;
what cannot be matched, and why, is in the notes of issue 12).

Tolerances from the issue: final energies within 0.5 % of the published ones, evaluation
(or iteration) counts no worse than 1.2 times the published ones, for the same method and
stopping rule.  The papers start from random sets we cannot reproduce; the tests use the
first seed (0), fixed in advance.
"""

import numpy as np
import pytest
from scipy.integrate import quad

import sphcvt
from sphcvt.optimize import StopRule, run
from sphcvt.optimize.result import grad_norm


# --------------------------------------------------------------------------- Liu et al.
@pytest.fixture(scope="module")
def octagon_liu():
    """Liu et al. Example 3 run with L-BFGS(20) (H_0 = gamma I) to ||grad F|| <= 1e-7."""
    octagon = sphcvt.Polygon.regular(8, 2.0)
    z = octagon.sample(2000, None, np.random.default_rng(0))
    res = run("lbfgs", z, None, surface=octagon, memory=20, h0="scalar",
              stop=StopRule(tol=1e-7, criterion="grad_norm", max_iter=1000, max_evals=5000))
    return octagon, res


def test_liu_table_I_lbfgs_20(octagon_liu):
    # Liu et al. Table I (Example 3): 2000 sites, rho = 1, regular octagon of circumradius 2
    # (bounding box [-2, 2]^2), uniform random start; L-BFGS(20) (H_0 = gamma I): 451
    # iterations, 490 CVT function calls, F = 1.0363602e-2, stopping at ||grad F|| <= 1e-7
    # (§5.1).  A run's count depends on its start (and, chaotically, on rounding): over 20
    # starts ours took 240-649 calls, mean 368, median 357 (validation/liu_tables.py).
    octagon, res = octagon_liu
    assert res.converged
    assert grad_norm(octagon.evaluate(res.points)) <= 1e-7
    assert res.energy == pytest.approx(1.0363602e-2, rel=5e-3)
    assert res.evaluations <= 1.2 * 490


def test_hateley_table_3_energy_at_the_scaled_tolerance(octagon_liu):
    # Hateley et al. Table 3 (the same octagon, rho = 1, 2000 generators): PLBFGS(7) to
    # ||D^-1 grad E|| < 1e-6 ends at E = 1.0366e-2 on average (the five methods: 1.0362e-2 -
    # 1.0366e-2).  Continued from Liu's tolerance with PLBFGS(7) and the graph Laplacian:
    octagon, liu = octagon_liu
    res = run("plbfgs", liu.points, None, surface=octagon, memory=7, update_every=1,
              stop=StopRule(tol=1e-6, criterion="grad_scaled", max_evals=2000))
    assert res.converged and octagon.evaluate(res.points).grad_scaled < 1e-6
    assert res.energy == pytest.approx(1.0366e-2, rel=5e-3)
    assert res.energy <= liu.energy


def test_hateley_tables_3_4_stop_on_the_square_root_scaling(octagon_liu):
    # Hateley et al. Table 3 (rho = 1, every cell mass m ~ 5.65e-3) tabulates ||F|| and
    # ||D^-1 F||, D = diag(m).  Their Lloyd row's ratio is m, as labelled:
    # 9.4723e-6 / 1.6852e-3; their quasi-Newton rows' ratio is sqrt(m): LBFGS(7)
    # 6.8850e-8 / 9.1543e-7, PLBFGS(7) 6.9348e-8 / 9.2603e-7, NLCG 7.2866e-8 / 9.6693e-7,
    # PNLCG 6.9517e-8 / 9.2846e-7.  So what those rows stop on (< 1e-6) is ||D^-1/2 F||.
    from sphcvt.optimize.result import grad_norm, grad_sqrt_scaled

    octagon, res = octagon_liu
    ev = octagon.evaluate(res.points)
    ratio_m = grad_norm(ev) / ev.grad_scaled          # ~ m
    ratio_sqrt = grad_norm(ev) / grad_sqrt_scaled(ev)  # ~ sqrt(m)
    assert 9.4723e-6 / 1.6852e-3 == pytest.approx(ratio_m, rel=0.02)
    for f, g in ((6.8850e-8, 9.1543e-7), (6.9348e-8, 9.2603e-7), (7.2866e-8, 9.6693e-7),
                 (6.9517e-8, 9.2846e-7)):
        assert f / g == pytest.approx(ratio_sqrt, rel=0.02)
        assert f / g > 10 * ratio_m
    # Table 4 (Liu's density in the hexagon): PLBFGS(7), 230.90 iterations and 252.95 nFeval
    # on average, stopping on ||D^-1/2 F|| < 1e-6; ours from seed 0 (as labelled,
    # ||D^-1 F|| < 1e-6, ours average 337 evaluations over five starts: 1.33 x)
    hexagon, rho = _liu_example_4()
    z = hexagon.sample(2000, rho, np.random.default_rng(0))
    plb = run("plbfgs", z, rho, surface=hexagon, degree=10, memory=7, update_every=1,
              stop=StopRule(tol=1e-6, criterion="grad_sqrt_scaled", max_evals=5000))
    assert plb.converged
    assert grad_sqrt_scaled(hexagon.evaluator(rho, degree=10).evaluate(plb.points)) < 1e-6
    assert plb.evaluations <= 1.2 * 252.95 and plb.iterations <= 1.2 * 230.90


def test_hateley_table_3_pnlcg_with_the_hessian_initial_step():
    # Hateley et al. Table 3 (octagon, rho = 1, 2000 generators, ||D^-1 grad E|| < 1e-6):
    # PNLCG 219.85 iterations, 240.70 nFeval, E = 1.0366e-2 (average of 20 random starts).
    # Their line search starts from α⁰ = F^T A^-1 F / |p^T H p| (§2.4), pnlcg's default on
    # polygons; from seed 0 ours takes 203 iterations, 232 evaluations (over ten starts see
    # validation/hateley_tables.py and the notes of issue 12)
    octagon = sphcvt.Polygon.regular(8, 2.0)
    z = octagon.sample(2000, None, np.random.default_rng(0))
    res = run("pnlcg", z, None, surface=octagon, preconditioner="laplacian", update_every=1,
              stop=StopRule(tol=1e-6, criterion="grad_scaled", max_evals=5000))
    assert res.converged and res.info["initial_step"] == "hessian"
    assert octagon.evaluate(res.points).grad_scaled < 1e-6
    assert res.energy == pytest.approx(1.0366e-2, rel=5e-3)
    assert res.evaluations <= 1.2 * 240.70
    assert res.iterations <= 1.2 * 219.85


def test_hateley_table_3_nlcg_with_the_hessian_initial_step():
    # Hateley et al. Table 3: NLCG 363.10 iterations, 374.70 nFeval, E = 1.0365e-2; ours from
    # seed 0: 345 iterations, 367 evaluations (ten starts: 413.2 on average, 1.10 x)
    octagon = sphcvt.Polygon.regular(8, 2.0)
    z = octagon.sample(2000, None, np.random.default_rng(0))
    res = run("pnlcg", z, None, surface=octagon, preconditioner="none",
              stop=StopRule(tol=1e-6, criterion="grad_scaled", max_evals=5000))
    assert res.converged and res.info["initial_step"] == "hessian"
    assert res.energy == pytest.approx(1.0365e-2, rel=5e-3)
    assert res.evaluations <= 1.2 * 374.70
    assert res.iterations <= 1.2 * 363.10


def _liu_example_4():
    hexagon = sphcvt.Polygon.regular(6, 2.0)   # bounding box [-2, 2] x [-1.732, 1.732]

    def rho(x):
        return (np.exp(-20.0 * (x[:, 0] ** 2 + x[:, 1] ** 2))
                + 0.05 * np.sin(np.pi * x[:, 0]) ** 2 * np.sin(np.pi * x[:, 1]) ** 2)

    return hexagon, rho


def _central(z):
    return int(np.sum((np.abs(z[:, 0]) < 1.0) & (np.abs(z[:, 1]) < 1.0)))


def test_liu_table_II_the_start_sets_the_energy():
    # Liu et al. Table II (Example 4): the final energies (1.4174e-4 - 1.4402e-4) are a
    # property of the start, not of the method.  rho <= e^-20 on the lines |x| = 1 and
    # |y| = 1, so no optimizer moves a site across them: the number of sites the start put in
    # the central square decides the energy, ~0.09 % per site
    # (validation/liu_table_II_starts.py: 20 random starts by the density end at
    # 1.404e-4 - 1.512e-4, and their central counts 1363-1442, binomial 1402.5 +- 20.5).
    # The published P-L-BFGS(20,10) energy is that of a start with ~1371 central sites
    # (1.55 sd below the mean); at a fixed count the starts still differ by 0.5 % (sd), the
    # tolerance here is two of those.
    hexagon, rho = _liu_example_4()

    def inside(x):
        return (np.abs(x[:, 0]) < 1.0) & (np.abs(x[:, 1]) < 1.0)

    energies = {}
    for inner in (1371, 1440):
        g = np.random.default_rng(0)
        z = np.vstack([hexagon.sample(inner, lambda x: rho(x) * inside(x), g),
                       hexagon.sample(2000 - inner, lambda x: rho(x) * ~inside(x), g)])
        assert _central(z) == inner
        res = run("plbfgs", z, rho, surface=hexagon, degree=10, memory=20, update_every=10,
                  preconditioner="hessian",
                  stop=StopRule(tol=1e-7, criterion="grad_norm", max_iter=1000,
                                max_evals=5000))
        assert res.converged
        assert abs(_central(res.points) - inner) <= 3
        energies[inner] = res.energy
    assert energies[1371] == pytest.approx(1.4173879e-4, rel=1e-2)
    # 69 more central sites: ~6 % more energy (0.09 % per site), beyond every published row
    assert energies[1440] > 1.04 * energies[1371]
    assert energies[1440] > 1.4401771e-4 * 1.02


# --------------------------------------------------------------------------- Hateley 1-D
GAUSS = (sphcvt.Interval(-1.0, 1.0), lambda x: np.exp(-10.0 * x[:, 0] ** 2))
WEIBULL = (sphcvt.Interval(0.0, 2.0), lambda x: 6.0 * x[:, 0] ** 2 * np.exp(-2.0 * x[:, 0] ** 3))
#: Hateley et al. Tables 1 and 2, levels L = 7 and 8: iterations and energies
PUBLISHED_1D = {"gauss": {7: (10, 1.3264e-04), 8: (10, 3.3677e-05)},
                "weibull": {7: (12, 1.0288e-05), 8: (12, 2.5822e-06)}}


def _moments_gauss(x, a=10.0):
    """∫_0^x t^k exp(-a t^2) dt, k = 0, 1, 2, in closed form (up to constants that cancel)."""
    from scipy.special import erf

    e = np.exp(-a * x * x)
    m0 = np.sqrt(np.pi) / (2.0 * np.sqrt(a)) * erf(np.sqrt(a) * x)
    return m0, -e / (2.0 * a), m0 / (2.0 * a) - x * e / (2.0 * a)


def _moments_weibull(x):
    """∫_0^x t^k 6 t^2 exp(-2 t^3) dt = 2^(-k/3) Γ(k/3 + 1) P(k/3 + 1, 2 x^3), k = 0, 1, 2."""
    from scipy.special import gamma, gammainc

    return tuple(2.0 ** (-k / 3) * gamma(k / 3 + 1) * gammainc(k / 3 + 1, 2.0 * x**3)
                 for k in (0, 1, 2))


def _cvt_1d_exact(moments, a, b, n):
    """The CVT of (a, b) with n generators, independently of sphcvt: the centroid equations
    with exact cell integrals, solved by scipy's hybrid Powell method from a uniform grid.
    Both test densities are log-concave, so this CVT is the only one (Fleischer 1964)."""
    from scipy.optimize import root

    def cells(z):
        d = np.r_[a, 0.5 * (z[1:] + z[:-1]), b]
        return [np.diff(m) for m in moments(d)]

    def F(z):
        m0, m1, _ = cells(z)
        return z - m1 / m0

    z = root(F, a + (b - a) * (np.arange(n) + 0.5) / n, method="hybr", tol=1e-14).x
    assert np.abs(F(z)).max() < 1e-11
    m0, m1, m2 = cells(z)
    return float(np.sum(m2 - 2.0 * z * m1 + z * z * m0))


def _two_grid_start(surface, rho, n):
    """Hateley et al. §4.1: Lloyd from 32 equally spaced generators until ||D^-1 F|| < 1e-4,
    then successive uniform refinements to n."""
    coarse = run("lloyd", surface.grid(32), rho, surface=surface, degree=12,
                 stop=StopRule(tol=1e-4, criterion="grad_scaled", max_evals=5000))
    assert coarse.converged
    z = coarse.points
    while len(z) < n:
        z = surface.refine(z)
    return z


@pytest.mark.parametrize("name", ["gauss", "weibull"])
def test_hateley_tables_1_2_iterations_of_the_graph_laplacian_quasi_newton(name):
    surface, rho = GAUSS if name == "gauss" else WEIBULL
    c = quad(lambda t: rho(np.array([[t]]))[0] ** (1 / 3), surface.a, surface.b)[0]
    ratios = []
    for L in (7, 8):
        z = _two_grid_start(surface, rho, 2**L)
        assert len(z) == 2**L
        stop = StopRule(tol=1e-6, criterion="grad_scaled")
        # the quasi-Newton method with the graph Laplacian of eq. (10), rebuilt and solved
        # exactly every iteration, with 7 secant pairs
        res = run("plbfgs", z, rho, surface=surface, degree=12, stop=stop, memory=7,
                  update_every=1, solver="splu")
        iters, energy = PUBLISHED_1D[name][L]
        assert res.converged and res.iterations <= 1.2 * iters
        # the exact Hessian (eq. 9): Newton needs fewer
        newton = run("newton", z, rho, surface=surface, degree=12, stop=stop)
        assert newton.converged and newton.iterations <= iters
        assert newton.energy == pytest.approx(res.energy, rel=1e-8)
        # the published energies are not ours (see the notes), and not the CVT energy of the
        # stated problem: that CVT is unique, and ours is its energy (checked below against an
        # independent solution with exact integrals).  Ours are also the optimal
        # quantiser's, (∫ rho^1/3)^3 / (12 n^2) (1 + o(1)) (Panter & Dite; within 0.8 % at
        # n = 128 for the Weibull density, whose rho^1/3 is singular at 0), theirs are not
        assert res.energy == pytest.approx(c**3 / (12 * 4**L), rel=1e-2)
        # and exactly the energy of the unique CVT computed independently
        exact = _cvt_1d_exact(_moments_gauss if name == "gauss" else _moments_weibull,
                              surface.a, surface.b, 2**L)
        assert res.energy == pytest.approx(exact, rel=1e-8)
        ratios.append(energy / res.energy)
    if name == "weibull":
        # Table 2's energies are ours times one constant (1.142 at every level): a
        # normalisation, not a different CVT
        assert ratios[0] == pytest.approx(ratios[1], rel=5e-3)
        assert ratios[0] == pytest.approx(1.142, rel=5e-3)
    else:
        # Table 1's are 29.5-30 times ours and the factor drifts with the level
        assert 25 < ratios[0] < ratios[1] < 35


# --------------------------------------------------------------------------- Hateley 2-D
def test_hateley_table_6_refinement_count():
    # Hateley et al. Table 6: a coarse grid of 2000 generators refines to 7895 on average
    # (their extended-boundary midpoint refinement, §6); ours adds the Delaunay midpoints
    # and one generator per boundary edge
    hexagon = sphcvt.Polygon.regular(6, 2.0)
    octagon_like = hexagon.sample(2000, None, np.random.default_rng(0))
    res = run("lloyd", octagon_like, None, surface=hexagon, stop=StopRule(max_evals=30))
    coarse = hexagon.evaluate(res.points)
    fine = hexagon.refine(res.points, coarse)
    assert abs(len(fine) / 7895 - 1) < 0.02
    assert hexagon.outside_distance(fine).max() <= 1e-12
    # §6 / Fig. 17: refining takes the energy to "slightly more than one fourth of the old
    # one" (theirs 1.5284e-4 -> 4.5757e-5, 0.299, with 2000 -> 7902 generators): every cell,
    # boundary cells included, is split into about four of a fourth of its energy.  Ours
    # 0.254 here (rho = 1; 0.290 with Liu's density, 0.283 after the Table 6 coarse runs);
    # the Delaunay midpoints alone, without the points towards the boundary edges, give 7844
    # generators and 0.265 (measured), hence the bound 0.26 for this case.
    ratio = hexagon.evaluate(fine).energy / coarse.energy
    assert 0.25 <= ratio <= 0.2994
    assert ratio < 0.26
