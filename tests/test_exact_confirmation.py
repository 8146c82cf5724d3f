"""A run that interpolates a smooth density between the corners of its fans (``smooth > 0``)
confirms its convergence with ρ at every node before it stops (helper-75's audit: P-L-BFGS had
reported ``converged`` with the exact r_rms 2.04e-3 above its tolerance 2e-3, and the last
entries of the histories disagreed with the result)."""

import numpy as np
import pytest

from sphcvt.optimize import StopRule, run


@pytest.mark.parametrize("method", ["plbfgs", "lbfgs", "lloyd"])
@pytest.mark.parametrize("seed", [0, 7, 17])
def test_converged_means_the_exact_criterion_is_met(method, seed):
    tol = 2e-3
    r = run(method, 40, "exp6z2", rng=seed, stop=StopRule(tol=tol, max_evals=400))
    assert r.converged
    assert r.r_rms <= tol
    # the histories end at the reported (exact) evaluation
    assert r.residual_history[-1] == pytest.approx(r.r_rms, rel=1e-12)
    assert r.energy_history[-1] == pytest.approx(r.energy, rel=1e-12)
    check = r.info["exact_check"]
    assert check["iteration"] <= r.iterations
    if not check["passed"]:   # the run went on with the exact evaluator
        assert check["iteration"] < r.iterations


def test_constant_density_needs_no_confirmation():
    r = run("lbfgs", 40, None, rng=0, stop=StopRule(tol=1e-5))
    assert r.converged and "exact_check" not in r.info


def test_confirmation_costs_one_evaluation():
    """Degree given, so no probes: an L-BFGS run's evaluations are its line searches' plus the
    start's plus the one confirmation."""
    r = run("lbfgs", 60, "exp6z2", rng=1, degree=8, stop=StopRule(tol=1e-3))
    ls = r.info["line_search"]
    assert r.converged
    # later iterations, if the check failed, are line searches' trials too
    assert r.evaluations == 1 + ls["trial_evaluations"] + 1
    assert np.isfinite(r.energy)
