"""Multilevel CCVT: refinement by edge midpoints and grid cascading."""

import numpy as np
import pytest

from sphcvt.errors import InputError
from sphcvt.optimize import StopRule, run
from sphcvt.optimize.multilevel import coarse_count, refine
from sphcvt.sphere.energy import evaluate
from sphcvt.sphere.pointsets import icosahedral


def test_refining_the_icosahedral_grid_gives_the_next_level():
    a = refine(icosahedral(2, radius=3.0), radius=3.0)
    b = icosahedral(3, radius=3.0)
    assert len(a) == len(b) == 642
    # same point set (order aside)
    ia = np.lexsort(np.round(a, 12).T)
    ib = np.lexsort(np.round(b, 12).T)
    np.testing.assert_allclose(a[ia], b[ib], atol=1e-12)


@pytest.mark.parametrize("density", [None, "exp6z2"])
@pytest.mark.parametrize("how", ["delaunay", "voronoi"])
def test_refinement_quadruples_and_quarters_the_energy(density, how):
    coarse = run("plbfgs", 162, density, stop=StopRule(tol=1e-7, max_evals=400), rng=1,
                 degree=8)
    assert coarse.converged, coarse.message
    fine = refine(coarse.points, method=how)
    assert len(fine) == 4 * 162 - 6
    ratio = evaluate(fine, density, degree=8).energy / coarse.energy
    # Hateley et al. §6: the refined energy is slightly more than a quarter of the coarse one
    assert 0.25 <= ratio <= 0.27, ratio


def test_multilevel_cascade_counts_and_converges():
    res = run("multilevel", 642, None, stop=StopRule(tol=1e-6, max_evals=1500), rng=3,
              levels=2, coarse_tol=1e-4)
    assert len(res.points) == 642 and res.converged
    levels = res.info["levels"]
    assert [s["n"] for s in levels] == [42, 162, 642]
    assert res.evaluations == sum(s["evaluations"] for s in levels)
    assert res.info["fine_equivalent_evaluations"] < res.evaluations
    assert evaluate(res.points).r_rms <= 1.0001e-6
    # each level starts at about a quarter of the previous level's final energy
    for prev, cur in zip(levels, levels[1:]):
        assert 0.24 <= cur["start_energy"] / prev["energy"] <= 0.3


@pytest.mark.parametrize("method", ["lbfgs", "pnlcg", "anderson", "lloyd", "macqueen",
                                    "plloyd"])
def test_multilevel_works_with_other_methods(method):
    res = run("multilevel", np.asarray(icosahedral(1)), "exp6z2",
              stop=StopRule(tol=1e-3, max_evals=300), levels=1, optimizer=method, rng=0)
    assert len(res.points) == 162
    fine = res.info["levels"][-1]
    assert fine["method"] == method and fine["n"] == 162
    # the fine level improves on its refined start, and the result is the final points'
    assert res.energy < fine["start_energy"]
    ev = evaluate(res.points, "exp6z2", degree=fine["degree"])
    assert res.energy == pytest.approx(ev.energy, rel=1e-10)
    assert res.r_rms == pytest.approx(ev.r_rms, rel=1e-6)


@pytest.mark.parametrize("n,density", [(1000, None), (2345, None), (3000, "exp6z2")])
def test_multilevel_ends_with_exactly_the_requested_count(n, density):
    res = run("multilevel", n, density, stop=StopRule(tol=1e-4, max_evals=600), rng=1)
    assert len(res.points) == n and res.converged
    assert res.info["levels"][-1]["n"] == n
    # no near-duplicates were made by the count adjustment
    from scipy.spatial import cKDTree

    d, _ = cKDTree(res.points).query(res.points, k=2)
    assert d[:, 1].min() > 0.2 * np.sqrt(4 * np.pi / n)


def test_array_start_with_n_ends_with_exactly_n():
    """An array start and ``n``: the cascade refines the given set and adjusts the count."""
    import sphcvt

    z = sphcvt.Sphere().sample(700, "exp6z2", np.random.default_rng(3))
    res = run("multilevel", z, "exp6z2", levels=1, n=2790, rng=2,
              stop=StopRule(tol=1e-3, max_evals=200))
    assert len(res.points) == 2790 and res.info["levels"][-1]["n"] == 2790
    assert res.info["levels"][0]["n"] == 700
    free = run("multilevel", z, "exp6z2", levels=1, rng=2, stop=StopRule(tol=1e-3, max_evals=200))
    assert len(free.points) == 4 * 700 - 6  # without n: what the refinement gives
    with pytest.raises(ValueError, match="not both"):
        run("multilevel", 2790, None, n=2790)
    with pytest.raises(ValueError, match="refinement"):
        run("multilevel", z, None, levels=0, n=800)
    for far in (500, 700, 5589):  # not above the coarse set / mostly random samples
        with pytest.raises(ValueError, match=r"must lie in \(700, 5588\]"):
            run("multilevel", z, None, levels=1, n=far)


def test_coarse_count():
    assert coarse_count(2621442, 4) == 10242
    assert coarse_count(163842, 3) == 2562
    assert coarse_count(100000, 2) == 6252
    assert coarse_count(20, 3) == 12


def test_bad_arguments():
    with pytest.raises(InputError, match="optimizer"):
        run("multilevel", 100, optimizer="multilevel")
    with pytest.raises(InputError, match="refine"):
        run("multilevel", 100, refine_method="centre")
    with pytest.raises(InputError, match="coarse_tol"):
        run("multilevel", 100, coarse_tol=-1.0)
    with pytest.raises(ValueError, match="levels"):
        run("multilevel", 100, levels=-1)
    with pytest.raises(InputError, match="refine"):
        refine(icosahedral(1), method="x")


def test_a_small_budget_still_reaches_the_finest_level():
    res = run("multilevel", 642, None, stop=StopRule(tol=1e-9, max_evals=40), rng=2,
              levels=2, coarse_tol=1e-9)
    assert len(res.points) == 642
    assert res.evaluations <= 40
    assert [s["n"] for s in res.info["levels"]] == [42, 162, 642]
    assert res.info["levels"][-1]["evaluations"] >= 10


def test_method_is_an_alias_of_optimizer():
    from sphcvt.optimize.multilevel import multilevel

    res = multilevel(162, None, stop=StopRule(tol=1e-3, max_evals=100), levels=1,
                     method="lbfgs")
    assert res.info["fine_method"] == "lbfgs"


def test_auto_levels_deepest_cascade_near_the_requested_count():
    from sphcvt.optimize.multilevel import AUTO_COARSE_MIN, AUTO_COUNT_RTOL, auto_levels

    # icosahedral counts 10 * 4^k + 2: the cascade starts from the 12 of the icosahedron
    assert auto_levels(2621442) == 9 and coarse_count(2621442, 9) == 12
    assert auto_levels(163842) == 7
    for n in (50, 1000, 100000, 777777, 2621442):
        for constant in (True, False):
            L = auto_levels(n, constant=constant)
            floor = AUTO_COARSE_MIN["constant" if constant else "variable"]

            def ok(k):
                n0 = coarse_count(n, k)
                return n0 >= floor and abs(4**k * (n0 - 2) + 2 - n) <= AUTO_COUNT_RTOL * n

            assert L == 0 or ok(L)
            assert not any(ok(k) for k in range(L + 1, 15))
    assert auto_levels(100000, constant=False) < auto_levels(100000, constant=True)
    assert auto_levels(13) == 0  # nothing coarser than 12 generators
    with pytest.raises(ValueError, match="n"):
        auto_levels(3)


def test_default_depth_is_automatic_and_reported():
    res = run("multilevel", 642, None, stop=StopRule(tol=1e-5, max_evals=1500), rng=0)
    assert [s["n"] for s in res.info["levels"]] == [12, 42, 162, 642]
    assert res.converged


def test_coarse_levels_respect_their_own_cap():
    res = run("multilevel", 642, None, stop=StopRule(tol=1e-6, max_evals=5000), rng=0,
              levels=1, coarse_tol=1e-14, coarse_max_evals=7)
    coarse = res.info["levels"][0]
    assert coarse["evaluations"] <= 7 and not coarse["converged"]
    with pytest.raises(ValueError, match="coarse_max_evals"):
        run("multilevel", 642, None, levels=1, coarse_max_evals=0)


def test_time_history_counts_from_the_start_of_the_cascade():
    res = run("multilevel", 642, None, stop=StopRule(tol=1e-6, max_evals=1500), rng=3,
              levels=2)
    coarse = sum(s["seconds"] + s["refine_seconds"] for s in res.info["levels"][:-1])
    assert res.time_history[0] >= coarse > 0
    assert np.all(np.diff(res.time_history) >= 0)
    assert res.time_history[-1] <= res.seconds + 1e-6


def test_symmetric_coarse_levels_drop_coinciding_midpoints_and_say_so():
    # Found by the long property profile (issue 17): a symmetric coarse level whose refinement
    # gives midpoints that coincide; the next level used to refuse its start as "duplicates"
    # of the user's points.  Now they are dropped and each level says how short of 4n - 6 its
    # start was.  (The profile's case, four points near one circle, reached such a level only
    # through the large fans' quadrature error, fixed since: tests/test_large_fans.py.)  Here
    # the start is symmetric by construction: b and d are a and c turned by 180 degrees about
    # the z axis, so the edges ab and cd of the tetrahedron have one midpoint, the south pole;
    # exp6z2 is symmetric about the axis, so the first level's iteration keeps it so.
    import warnings

    from sphcvt.errors import ConvergenceWarning
    from sphcvt.optimize import StopRule, run

    pts = np.array([[0.6, 0.3, -0.5], [-0.6, -0.3, -0.5], [0.3, -0.6, -0.2], [-0.3, 0.6, -0.2]])
    pts /= np.linalg.norm(pts, axis=1)[:, None]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        res = run("multilevel", pts, "exp6z2", stop=StopRule(tol=0.0, max_iter=1, max_evals=8),
                  rng=1, degree=4, levels=2)
    short = [lev["short_of_refinement"] for lev in res.info["levels"]]
    assert short[0] == 0 and short[1] == 1 and short[2] > 0
    assert len(res.points) == 4 * (4 * 4 - 6 - 1) - 6 - short[2]
    assert np.allclose(np.linalg.norm(res.points, axis=1), 1.0)
    from scipy.spatial import cKDTree

    assert not cKDTree(res.points).query_pairs(1e-9)  # no duplicates left


def test_coarse_levels_of_a_variable_density_converge_to_1e4():
    """A variable density's coarse levels stop at r_rms <= 1e-4 (not 3e-3) under the grid
    generator's tolerance 1e-4: they place the transition zone's defects for the fine level
    (default_coarse_tol; measured by validation/bench_cascade_tol.py)."""
    from sphcvt.optimize.multilevel import default_coarse_tol

    assert default_coarse_tol(1e-4, constant=True) == pytest.approx(3e-3)
    assert default_coarse_tol(1e-4, constant=False) == pytest.approx(1e-4)
    assert default_coarse_tol(1e-6, constant=False) == pytest.approx(1e-4)
    assert default_coarse_tol(1e-3, constant=False) == pytest.approx(1e-3)  # never below tol
    res = run("multilevel", 650, "exp6z2", stop=StopRule(tol=1e-4, criterion="r_rms",
                                                         max_evals=2000), rng=2, levels=1)
    assert res.info["coarse_tol"] == pytest.approx(1e-4)
    coarse, fine = res.info["levels"]
    assert coarse["converged"] and coarse["r_rms"] <= 1e-4
    assert fine["converged"] and fine["r_rms"] <= 1e-4
    res_c = run("multilevel", 650, None, stop=StopRule(tol=1e-4, criterion="r_rms",
                                                       max_evals=2000), rng=2, levels=1)
    assert res_c.info["coarse_tol"] == pytest.approx(3e-3)
