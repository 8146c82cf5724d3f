"""pnlcg's initial step: Hateley, Wei & Chen's Hessian-based α⁰ (§2.4) against Nocedal &
Wright's previous-step rule; which one ``initial_step="auto"`` picks on which surface."""

import numpy as np
import pytest

import sphcvt
from sphcvt.errors import InputError
from sphcvt.optimize import StopRule, run
from sphcvt.optimize.nlcg import _initial_step_rule

STOP = StopRule(tol=1e-6, criterion="grad_scaled", max_evals=3000)


def test_auto_uses_the_hessian_where_the_paper_does_and_keeps_the_sphere_as_it_was():
    assert _initial_step_rule("auto", sphcvt.Polygon.regular(8, 2.0)) == "hessian"
    assert _initial_step_rule("auto", sphcvt.Interval(0.0, 1.0)) == "hessian"
    assert _initial_step_rule("auto", sphcvt.Sphere()) == "previous"
    assert _initial_step_rule("auto", sphcvt.Torus()) == "previous"
    assert _initial_step_rule("hessian", sphcvt.Sphere()) == "hessian"
    with pytest.raises(InputError, match="initial_step='hessian' needs a surface"):
        _initial_step_rule("hessian", sphcvt.Torus())
    with pytest.raises(InputError, match="initial_step must be one of"):
        _initial_step_rule("newton", sphcvt.Sphere())


def test_hessian_initial_step_meets_wolfe_at_once_and_saves_evaluations():
    # Hateley et al. §2.4: with α⁰ = F^T A^-1 F / |p^T H p| "the strong Wolfe condition will
    # be satisfied" in most iterations.  200 generators in their octagon, a random start:
    # measured 0.90 of the line searches take α⁰, 0.70 of the evaluations of the previous-step
    # rule (seeds 0-2, with and without the graph Laplacian: 0.48-0.70)
    octagon = sphcvt.Polygon.regular(8, 2.0)
    z = octagon.sample(200, None, np.random.default_rng(0))
    opts = dict(surface=octagon, preconditioner="laplacian", update_every=1, stop=STOP)
    fast = run("pnlcg", z, None, **opts)
    slow = run("pnlcg", z, None, initial_step="previous", **opts)
    assert fast.converged and slow.converged
    assert fast.info["initial_step"] == "hessian" and slow.info["initial_step"] == "previous"
    ls = fast.info["line_search"]
    assert ls["hessian_steps"] == ls["line_searches"]
    assert ls["first_trial_accepted"] >= 0.75 * ls["line_searches"]
    assert fast.evaluations <= 0.8 * slow.evaluations
    assert fast.energy == pytest.approx(slow.energy, rel=5e-3)  # other local minima (0.2 %)


def test_plain_nlcg_with_the_hessian_step_and_exact_resume(tmp_path):
    octagon = sphcvt.Polygon.regular(8, 2.0)
    z = octagon.sample(120, None, np.random.default_rng(1))
    stop = StopRule(tol=1e-6, criterion="grad_scaled", max_evals=60)
    ck = tmp_path / "nlcg.npz"
    ref = run("pnlcg", z, None, surface=octagon, preconditioner="none", stop=stop)
    part = run("pnlcg", z, None, surface=octagon, preconditioner="none", checkpoint=ck,
               checkpoint_every=1, stop=StopRule(tol=1e-6, criterion="grad_scaled",
                                                 max_evals=30))
    assert part.evaluations <= 30 and ck.exists()
    done = run("pnlcg", z, None, surface=octagon, preconditioner="none", checkpoint=ck,
               resume=True, stop=stop)
    assert done.evaluations == ref.evaluations
    np.testing.assert_array_equal(done.points, ref.points)


def test_pnlcg_prfr_with_ic0_converges_and_resumes_exactly(tmp_path):
    # PR bounded by FR, the Laplacian solved by IC(0), c2 = 0.49: converges on 150 generators
    # in the octagon, and an interrupted run resumes bitwise
    octagon = sphcvt.Polygon.regular(8, 2.0)
    z = octagon.sample(150, None, np.random.default_rng(4))
    opts = dict(surface=octagon, solver="ic0", beta="prfr", c2=0.49, update_every=1)
    stop = StopRule(tol=1e-6, criterion="grad_scaled", max_evals=400)
    ref = run("pnlcg", z, None, stop=stop, **opts)
    assert ref.converged
    assert octagon.evaluate(ref.points).grad_scaled < 1e-6
    ck = tmp_path / "prfr.npz"
    part = run("pnlcg", z, None, checkpoint=ck, checkpoint_every=1, **opts,
               stop=StopRule(tol=1e-6, criterion="grad_scaled", max_evals=25))
    assert not part.converged and ck.exists()
    done = run("pnlcg", z, None, checkpoint=ck, resume=True, stop=stop, **opts)
    assert done.evaluations == ref.evaluations
    np.testing.assert_array_equal(done.points, ref.points)
    # a checkpoint of another rule or solver is refused
    for other in ({"solver": "amg"}, {"beta": "pr+"}):
        with pytest.raises(InputError, match="different problem"):
            run("pnlcg", z, None, checkpoint=ck, resume=True, stop=stop, **{**opts, **other})


def test_sphere_default_is_the_previous_step_rule():
    z = sphcvt.Sphere().sample(100, None, np.random.default_rng(2))
    stop = StopRule(tol=1e-4, max_evals=40)
    a = run("pnlcg", z, None, stop=stop)
    b = run("pnlcg", z, None, stop=stop, initial_step="previous", c2=0.1)
    assert a.info["initial_step"] == "previous"
    np.testing.assert_array_equal(a.points, b.points)
    assert a.evaluations == b.evaluations


def test_conjugacy_rules():
    # Hateley et al. Table 4's problem (Liu's density in the hexagon), 300 generators: every
    # rule converges, they are different methods, and the default PR+ is unchanged by the
    # option; an unknown rule is an InputError naming the option
    import sphcvt
    from sphcvt.errors import InputError
    from sphcvt.optimize import StopRule, run

    hexagon = sphcvt.Polygon.regular(6, 2.0)

    def rho(x):
        return (np.exp(-20.0 * (x[:, 0] ** 2 + x[:, 1] ** 2))
                + 0.05 * np.sin(np.pi * x[:, 0]) ** 2 * np.sin(np.pi * x[:, 1]) ** 2)

    z = hexagon.sample(300, rho, np.random.default_rng(1))
    stop = StopRule(tol=1e-6, criterion="grad_sqrt_scaled", max_evals=3000)
    out = {}
    for beta in (None, "pr+", "pr", "hs+"):
        kw = {} if beta is None else {"beta": beta}
        res = run("pnlcg", z, rho, surface=hexagon, degree=8, stop=stop, update_every=1,
                  **kw)
        assert res.converged and res.info.get("beta", "pr+") == (beta or "pr+")
        out[beta] = res
    np.testing.assert_array_equal(out[None].points, out["pr+"].points)
    assert out["pr"].evaluations != out["pr+"].evaluations
    assert out["hs+"].evaluations != out["pr+"].evaluations
    with pytest.raises(InputError, match="beta"):
        run("pnlcg", z, rho, surface=hexagon, beta="dy")


def test_conjugacy_coefficients_by_hand():
    # one generator in the plane, A = 2 I: x = -g / 2
    from sphcvt.optimize.nlcg import conjugacy

    g_prev = np.array([[2.0, 0.0]])
    g = np.array([[1.0, 1.0]])
    x_prev, x = -g_prev / 2, -g / 2
    p_prev = np.array([[-1.0, 0.5]])
    y = g - g_prev                                          # (-1, 1)
    # PR: g^T A^-1 y / g_prev^T A^-1 g_prev = (1/2)(-1 + 1) / (1/2)(4) = 0
    assert conjugacy("pr", x, y, p_prev, g_prev, x_prev) == pytest.approx(0.0)
    y2 = np.array([[0.5, 1.0]])
    # PR with y2: (1/2)(0.5 + 1) / 2 = 0.375; HS: (1/2)(1.5) / (p_prev . y2 = 0) -> 0
    assert conjugacy("pr", x, y2, p_prev, g_prev, x_prev) == pytest.approx(0.375)
    assert conjugacy("hs+", x, y2, p_prev, g_prev, x_prev) == 0.0
    p2 = np.array([[1.0, 1.0]])                             # p . y2 = 1.5
    assert conjugacy("hs+", x, y2, p2, g_prev, x_prev) == pytest.approx(0.5)
    # clipping: a negative PR is 0 for pr+, kept for pr
    y3 = np.array([[-2.0, 0.0]])                            # g^T A^-1 y3 = -1
    assert conjugacy("pr", x, y3, p_prev, g_prev, x_prev) == pytest.approx(-0.5)
    assert conjugacy("pr+", x, y3, p_prev, g_prev, x_prev) == 0.0
    # PR bounded by FR = g^T A^-1 g / g_prev^T A^-1 g_prev = (1/2)(2) / 2 = 0.5
    assert conjugacy("prfr", x, y2, p_prev, g_prev, x_prev, g) == pytest.approx(0.375)
    assert conjugacy("prfr", x, y3, p_prev, g_prev, x_prev, g) == pytest.approx(-0.5)
    y4 = np.array([[3.0, 3.0]])                             # PR = 1.5 -> FR
    assert conjugacy("prfr", x, y4, p_prev, g_prev, x_prev, g) == pytest.approx(0.5)
    y5 = np.array([[-4.0, 0.0]])                            # PR = -1 -> -FR
    assert conjugacy("prfr", x, y5, p_prev, g_prev, x_prev, g) == pytest.approx(-0.5)
    with pytest.raises(InputError, match="gradient"):
        conjugacy("prfr", x, y5, p_prev, g_prev, x_prev)
    with pytest.raises(InputError, match="beta must be one of"):
        conjugacy("fr", x, y5, p_prev, g_prev, x_prev, g)


def test_the_quadratic_initial_step_is_the_model_minimiser_along_p():
    # initial_step="quadratic": -g'p / p'Hp, the minimiser of the quadratic model along p
    # (stop 35's experiment on Hateley et al.'s tables).  Along the first direction (p = x, the
    # preconditioned gradient) it equals the paper's F'A^-1 F / |p'Hp|, so the two runs start
    # alike; both converge to local minima of the same depth; the rule needs a Hessian
    octagon = sphcvt.Polygon.regular(8, 2.0)
    z = octagon.sample(200, None, np.random.default_rng(0))
    opts = dict(surface=octagon, preconditioner="laplacian", update_every=1, stop=STOP)
    quad = run("pnlcg", z, None, initial_step="quadratic", **opts)
    paper = run("pnlcg", z, None, initial_step="hessian", **opts)
    assert quad.converged and quad.info["initial_step"] == "quadratic"
    ls = quad.info["line_search"]
    assert ls["hessian_steps"] >= 0.9 * ls["line_searches"]
    assert quad.energy_history[1] == pytest.approx(paper.energy_history[1], rel=1e-12)
    assert quad.energy == pytest.approx(paper.energy, rel=5e-3)
    with pytest.raises(InputError, match="initial_step='quadratic' needs a surface"):
        _initial_step_rule("quadratic", sphcvt.Torus())
