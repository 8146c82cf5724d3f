"""Point-set families of Section 5 and the paper's claims for CCVT points (small n)."""

import math
import warnings

import numpy as np
import pytest

from sphcvt.errors import IllConditionedWarning, InputError
from sphcvt.interp.analysis import analyze_points, paper_claims, section5_sweep
from sphcvt.interp.pointsets import (FAMILIES, ccvt_points, coulomb_energy, coulomb_points,
                                     family_points, icosahedral_points, logdet, maximize_logdet,
                                     minimize_lebesgue, select_ccvt)
from sphcvt.interp.lebesgue import lebesgue_constant
from sphcvt.sphere.pointsets import uniform_random

from _interp_helpers import maxdet


@pytest.mark.parametrize("family", [f for f in FAMILIES if f not in ("ccvt_lebesgue",)])
def test_every_family_gives_unit_points_of_the_right_count(family):
    n = 3
    pts = family_points(family, n, rng=1)
    if family == "icosahedral":
        assert pts is None  # (n+1)^2 is never 10 * 4^L + 2
        return
    assert pts.shape == (16, 3)
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 1.0, atol=1e-12)


def test_icosahedral_where_k_matches():
    assert icosahedral_points(42).shape == (42, 3)
    assert icosahedral_points(43) is None
    assert all(icosahedral_points((n + 1) ** 2) is None for n in range(1, 60))


def test_ccvt_points_are_centroidal_and_reproducible():
    r1 = ccvt_points(64, 3, tol=1e-6)
    r2 = ccvt_points(64, 3, tol=1e-6)
    assert r1.converged and r1.r_rms <= 1e-6
    np.testing.assert_array_equal(r1.points, r2.points)
    r3 = ccvt_points(64, 3, method="lloyd", tol=1e-4)
    assert r3.method == "lloyd" and r3.converged


def test_coulomb_twelve_points_is_the_icosahedron():
    # Thomson problem, N = 12: the icosahedron, energy 49.165253058 (known optimum)
    x = coulomb_points(12, 0)
    assert coulomb_energy(x) == pytest.approx(49.165253058, abs=1e-8)
    assert coulomb_energy(x) < coulomb_energy(uniform_random(12, 0))


def test_maximize_logdet_reaches_womersleys_maximum():
    for n in (2, 4):
        ref_pts, _ = maxdet(n)
        res = maximize_logdet(uniform_random((n + 1) ** 2, 0), n)
        assert res.value > res.start_value
        assert res.value == pytest.approx(logdet(ref_pts, n), abs=1e-9)
    with pytest.raises(InputError, match="rows"):
        maximize_logdet(uniform_random(10, 0), 2)


def test_select_ccvt_keeps_the_best_start():
    pts, info = select_ccvt(6, 0, starts=3, criterion="cond")
    assert len(info["values"]) == 3
    assert info["values"][info["chosen"]] == min(info["values"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        from sphcvt.interp.gram import Interpolator

        assert Interpolator(pts, 6).cond == pytest.approx(min(info["values"]), rel=1e-10)
    with pytest.raises(InputError, match="criterion"):
        select_ccvt(3, 0, criterion="energy")


def test_minimize_lebesgue_lowers_the_lebesgue_constant():
    n = 5
    start = maximize_logdet(ccvt_points(36, 2).points, n).points
    res = minimize_lebesgue(start, n, outer=6, rng=0)
    before = lebesgue_constant(start, n, samples=20_000).refined
    after = lebesgue_constant(res.points, n, samples=20_000).refined
    assert after < before - 0.05
    assert res.value == pytest.approx(after, rel=2e-3)


def test_paper_claims_for_ccvt_points_small_n():
    # published.json section_5 claims (Figs 5.1, 5.3): h(n+1) nearly constant near 2.2-2.5;
    # all weights positive; scaled weights within [0.6, 1.4] for n <= 18 (here n <= 8).
    rows = section5_sweep(8, families=("ccvt",), samples=20_000)
    c = paper_claims(rows)["ccvt"]
    assert c["h_np1_in_2.2_2.5"], c
    assert c["h_np1_relative_spread"] < 0.05
    assert c["weights_positive_all_n"]
    assert c["weights_in_0.6_1.4_for_n_le_18"], c
    for r in rows:  # sampled estimates are lower bounds of the exact / refined values
        assert r["mesh_norm_sampled"] <= r["mesh_norm"] + 1e-15
        assert r["lebesgue_sampled"] <= r["lebesgue"] + 1e-12
        assert r["w_sum"] == pytest.approx(4 * math.pi, rel=1e-12)


@pytest.mark.parametrize("n", [10, 16])
def test_paper_weight_claim_holds_for_most_ccvts(n):
    # Fig 5.3's claim (all weights positive, scaled weights in [0.6, 1.4] for n <= 18) holds for
    # most CCVTs but not all: nearly singular ones (large cond(G)) spread their weights
    # (validation/section5.py measures ~80% in the band at n = 10, 16, 18 over 16 starts).
    from sphcvt.interp.gram import Interpolator

    k = (n + 1) ** 2
    stats = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        for child in np.random.default_rng(n).spawn(8):
            ip = Interpolator(ccvt_points(k, child, tol=1e-5).points, n)
            w = ip.solve(np.ones(k)) * k / (4 * math.pi)
            stats.append((ip.cond, w.min(), w.max()))
    stats = np.array(stats)
    in_band = (stats[:, 1] >= 0.6) & (stats[:, 2] <= 1.4)
    assert in_band.mean() >= 0.6, stats
    assert (stats[:, 1] > 0).mean() >= 0.75, stats
    assert in_band[np.argmin(stats[:, 0])], stats  # the best-conditioned one is in the band


def test_polished_ccvts_are_no_worse_than_maxdet():
    # the goal, checked at small n (the full n <= 30 sweep is validation/section5.py)
    maxdet(2)
    rows = section5_sweep(5, nmin=2, families=("ccvt_lebesgue", "maxdet_file"), samples=20_000,
                          polish_options={"outer": 8})
    c = paper_claims(rows)["ccvt_lebesgue"]
    assert c["lebesgue_no_worse_than_maxdet_all_n"], c
    assert c["all_weights_positive"]


def test_analyze_points_keys_and_sweep_errors():
    pts, _ = maxdet(3)
    a = analyze_points(pts, 3, samples=2_000)
    for key in ("k", "degree", "mesh_norm", "mesh_norm_sampled", "lebesgue", "lebesgue_sampled",
                "w_min", "w_max", "w_sum", "cond", "seconds"):
        assert key in a
    assert a["h_np1"] == pytest.approx(4 * a["mesh_norm"])
    with pytest.raises(InputError, match="nmin"):
        section5_sweep(3, nmin=0)
    with pytest.raises(InputError, match="families"):
        section5_sweep(3, families=("hexagons",))
    with pytest.raises(InputError, match="family"):
        family_points("hexagons", 3)


def test_maximize_logdet_recovers_from_a_singular_start():
    # four points within 1e-9 of one great circle: G is numerically singular (no Cholesky), so
    # the ascent starts on the shifted G + δI and still reaches the regular tetrahedron
    n = 1
    flat = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0.0]]) + 1e-9 * uniform_random(4, 0)
    flat /= np.linalg.norm(flat, axis=1)[:, None]
    assert logdet(flat, n) == -math.inf
    res = maximize_logdet(flat, n)
    assert res.value == pytest.approx(logdet(maxdet(1)[0], 1), abs=1e-8)
