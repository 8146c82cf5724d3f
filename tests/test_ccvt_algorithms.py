"""MacQueen (Algorithm 1) and probabilistic Lloyd (Algorithm 3) of Du, Gunzburger & Ju (2003),
checked against Lloyd (Algorithm 2) and against Table 4.1 of the paper."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sphcvt.optimize import StopRule, run
from sphcvt.optimize.lloyd import lloyd
from sphcvt.optimize.macqueen import macqueen, macqueen_sweep
from sphcvt.optimize.plloyd import probabilistic_lloyd, relaxation_weights
from sphcvt.sphere.energy import evaluate
from sphcvt.sphere.pointsets import uniform_random
from sphcvt.sphere.sampling import DensitySampler, monte_carlo_points

# Table 4.1 (published.json du_gunzburger_ju_2003.table_4_1_sphere_256): 256 generators on the
# unit sphere, rho = 1, exp(-6 z^2), exp(-3 (1 - z)^2).
DENSITIES = ["const", "exp6z2", "exp3pole"]
TABLE_MC = {"const": 0.19382, "exp6z2": 0.05670, "exp3pole": 0.03081}
TABLE_CCVT = {"const": 0.09995, "exp6z2": 0.02533, "exp3pole": 0.01293}


@pytest.fixture(scope="module")
def plloyd_256():
    # The paper's method: Algorithm 3 with alpha1 = beta1 = 0 from a Monte Carlo start.
    # q = 200 samples per generator and 150 iterations keep the sampling error of the final
    # energy near 0.5 % (it shrinks like n / q) while the test stays a few seconds per density.
    return {d: probabilistic_lloyd(256, d, rng=0, q=200 * 256, eval_every=50,
                                   stop=StopRule(tol=0.0, max_iter=150)) for d in DENSITIES}


@pytest.mark.slow
@pytest.mark.parametrize("density", DENSITIES)
def test_table_4_1_probabilistic_lloyd(plloyd_256, density):
    res = plloyd_256[density]
    # A CCVT is a local minimiser, our Monte Carlo start differs from the paper's and pLloyd
    # converges only within sampling error, so the energy reached varies by a few tenths of a
    # percent between runs: compare with the table at 1 %.
    assert res.energy == pytest.approx(TABLE_CCVT[density], rel=0.01)
    # ... and the paper's observation: the CCVT energy is roughly half the Monte Carlo energy
    assert 0.4 < res.energy / res.energy_history[0] < 0.6
    # the reported energy is the exact energy of the final points, not a sampled estimate
    assert res.energy == pytest.approx(
        evaluate(res.points, density, degree=res.info["degree"]).energy, rel=1e-12)


@pytest.mark.parametrize("density", DENSITIES)
def test_monte_carlo_energies_match_table_4_1(density):
    # The paper's Monte Carlo row is one random draw; the energy of a 256-point Monte Carlo set
    # by rho scatters by ~6 % (sd), so compare the mean of 12 draws with 2.5 sd of one draw.
    # Sampling uniformly instead of by rho would give 0.084 and 0.065 for the non-constant
    # densities: far outside.
    e = np.array([evaluate(monte_carlo_points(256, density, s), density).energy
                  for s in range(12)])
    assert abs(e.mean() - TABLE_MC[density]) < 2.5 * e.std(ddof=1)
    assert abs(e.mean() - TABLE_MC[density]) < 0.06 * TABLE_MC[density]


@pytest.mark.slow
def test_three_algorithms_agree_on_the_energy_level(plloyd_256):
    # the same Monte Carlo start (rng=0, 256 points, rho = 1) for all three
    ll = lloyd(256, "const", rng=0, stop=StopRule(tol=1e-3))
    pl = plloyd_256["const"]
    np.testing.assert_array_equal(pl.iteration_history[:1], [0])
    assert ll.energy_history[0] == pytest.approx(pl.energy_history[0], rel=1e-14)
    # MacQueen with its counters capped at 50 (a constant-gain variant, see macqueen's
    # docstring): 10^4 samples per generator
    mq = macqueen(256, "const", rng=0, samples_per_iteration=100 * 256, max_count=50,
                  eval_every=25, stop=StopRule(tol=0.0, max_iter=100))
    assert mq.energy_history[0] == pytest.approx(ll.energy_history[0], rel=1e-14)
    for r in (pl, mq):
        assert r.energy == pytest.approx(ll.energy, rel=0.015)
    # Algorithm 1 as published (gain 1/j) converges very slowly (the paper, section 3.1): after
    # 2000 samples per generator it is still ~7 % above the CVT energy, but well below the start
    mq0 = macqueen(256, "const", rng=0, samples_per_iteration=100 * 256, eval_every=20,
                   stop=StopRule(tol=0.0, max_iter=20))
    assert ll.energy < mq0.energy < 1.1 * ll.energy
    assert mq0.energy < 0.6 * mq0.energy_history[0]
    assert (np.diff(mq0.energy_history) < 0).all()


def test_macqueen_sweep_one_sample_by_hand():
    z = uniform_random(10, 1)
    y = uniform_random(1, 2)
    i = int(np.argmin(np.linalg.norm(z - y, axis=1)))
    j = np.arange(1.0, 11.0)
    expect = (j[i] * z[i] + y[0]) / (j[i] + 1)
    expect /= np.linalg.norm(expect)
    z2, j2 = z.copy(), j.copy()
    macqueen_sweep(z2, j2, y)
    np.testing.assert_allclose(z2[i], expect, atol=1e-15)
    assert j2[i] == j[i] + 1
    mask = np.arange(10) != i
    np.testing.assert_array_equal(z2[mask], z[mask])
    np.testing.assert_array_equal(j2[mask], j[mask])


def _sweep_reference(z, j, y, radius, jmax):
    """Plain NumPy MacQueen sweep: the oracle for the compiled kernel."""
    for s in range(len(y)):
        bi = int(np.argmax(z @ y[s]))
        w = (j[bi] * z[bi] + y[s]) / (j[bi] + 1.0)
        norm = float(np.sqrt(w @ w))
        if norm > 0.0:
            z[bi] = w * (radius / norm)
        j[bi] = min(j[bi] + 1.0, jmax)


def test_macqueen_compiled_kernel_matches_reference():
    z = uniform_random(64, 3)
    y = uniform_random(5000, 4)
    za, ja = z.copy(), np.ones(64)
    zb, jb = z.copy(), np.ones(64)
    macqueen_sweep(za, ja, y, max_count=30)
    _sweep_reference(zb, jb, y, 1.0, 30.0)
    np.testing.assert_allclose(za, zb, atol=1e-13)
    np.testing.assert_array_equal(ja, jb)
    assert ja.max() == 30 and ja.sum() > 64
    with pytest.raises(TypeError, match="C-contiguous"):
        macqueen_sweep(np.asfortranarray(z), ja, y)
    with pytest.raises(ValueError, match="samples"):
        macqueen_sweep(za, ja, y[:, :2])


def test_plloyd_one_iteration_by_hand():
    z = uniform_random(50, 5)
    q = 2000
    res = probabilistic_lloyd(z, "exp6z2", rng=9, q=q, stop=StopRule(tol=0.0, max_iter=1))
    # replay: the sampler is deterministic given the generator
    rng = np.random.default_rng(9)
    y = DensitySampler("exp6z2").sample(q, rng)
    owner = cKDTree(z).query(y)[1]
    expect = z.copy()
    for i in range(50):  # a plain loop: this is the reference
        w = y[owner == i]
        if len(w):
            m = w.mean(axis=0)
            expect[i] = m / np.linalg.norm(m)
    np.testing.assert_allclose(res.points, expect, atol=1e-14)
    assert res.iterations == 1 and res.evaluations == 2 and res.info["samples"] == q


def test_plloyd_relaxation_formula():
    # alpha1 = 0.5, beta1 = 0.25: z' = ((0.5 j + 0.25) z + (0.5 j + 0.75) y*) / (j + 1), j = 1
    z = uniform_random(30, 6)
    res = probabilistic_lloyd(z, rng=4, q=3000, alpha1=0.5, beta1=0.25,
                              stop=StopRule(tol=0.0, max_iter=1))
    y = DensitySampler(None).sample(3000, np.random.default_rng(4))
    owner = cKDTree(z).query(y)[1]
    for i in range(30):
        w = y[owner == i]
        if len(w):
            e = (0.75 * z[i] + 1.25 * w.mean(axis=0)) / 2.0
            np.testing.assert_allclose(res.points[i], e / np.linalg.norm(e), atol=1e-14)
    assert relaxation_weights(None, None, None, None) == (0.0, 1.0, 0.0, 1.0)
    assert relaxation_weights(None, 0.75, -0.5, None) == (0.25, 0.75, -0.5, 1.5)


def test_plloyd_empty_cells_keep_their_generator():
    z = uniform_random(200, 7)
    res = probabilistic_lloyd(z, rng=1, q=100, stop=StopRule(tol=0.0, max_iter=1))
    unmoved = np.all(res.points == z, axis=1)
    assert res.info["empty_cells"] == unmoved.sum() > 50


def test_move_tol_and_eval_every():
    res = probabilistic_lloyd(64, rng=2, q=64 * 50, move_tol=0.1,
                              stop=StopRule(tol=0.0, max_iter=200))
    assert res.converged and "RMS move" in res.message
    assert res.info["move_history"][-1] < 0.1 <= res.info["move_history"][:-1].min()
    assert res.iterations >= 2
    res = macqueen(64, rng=2, eval_every=4, stop=StopRule(tol=0.0, max_iter=10))
    np.testing.assert_array_equal(res.iteration_history, [0, 4, 8, 10])
    assert res.evaluations == 4 and res.iterations == 10
    assert res.energy == pytest.approx(evaluate(res.points).energy, rel=1e-12)
    json.dumps(res.report())


def test_sampling_methods_reproducible_and_on_sphere():
    for name in ("plloyd", "macqueen"):
        a = run(name, 40, "exp3pole", rng=3, radius=2.0, sampling="procedure1",
                stop=StopRule(tol=0.0, max_iter=3))
        b = run(name, 40, "exp3pole", rng=np.random.default_rng(3), radius=2.0,
                sampling="procedure1", stop=StopRule(tol=0.0, max_iter=3))
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_allclose(np.linalg.norm(a.points, axis=1), 2.0, rtol=1e-14)
        assert a.method == name and len(a.energy_history) == 4


def test_bad_options():
    z = uniform_random(20, 0)
    with pytest.raises(ValueError, match="alpha1 \\+ alpha2 must be 1"):
        probabilistic_lloyd(z, alpha1=0.5, alpha2=0.6)
    with pytest.raises(ValueError, match="beta2 must be > 0"):
        probabilistic_lloyd(z, beta1=1.0)
    with pytest.raises(TypeError, match="alpha1"):
        probabilistic_lloyd(z, alpha1="0")
    with pytest.raises(ValueError, match="q must be"):
        probabilistic_lloyd(z, q=0)
    with pytest.raises(ValueError, match="eval_every"):
        macqueen(z, eval_every=0)
    with pytest.raises(ValueError, match="move_tol"):
        macqueen(z, move_tol=-1.0)
    with pytest.raises(ValueError, match="max_count"):
        macqueen(z, max_count=0.5)
    with pytest.raises(ValueError, match="samples_per_iteration"):
        macqueen(z, samples_per_iteration=0)
    with pytest.raises(ValueError, match="sampling must be"):
        probabilistic_lloyd(z, sampling="grid")
    with pytest.raises(TypeError, match="unexpected keyword"):
        macqueen(z, q=10)
