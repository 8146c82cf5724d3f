"""The Lloyd polish of the quasi-Newton methods (``polish=``, :meth:`Run.lloyd_polish`)."""

import numpy as np
import pytest

from sphcvt.errors import InputError
from sphcvt.optimize import StopRule, run
from sphcvt.optimize.lbfgs import POLISH_FACTOR


@pytest.fixture(scope="module")
def polished():
    return run("plbfgs", 2000, "exp6z2", stop=StopRule(tol=1e-5, max_evals=2000), rng=1)


def test_polish_ends_a_run_only_at_the_tolerance(polished):
    ls = polished.info["line_search"]
    assert polished.info["polish"] == 5
    assert ls["polish_probes"] >= 1 and ls["polished"] == 1
    assert polished.converged and polished.r_rms <= 1e-5
    # a Lloyd step never raises the energy: the accepted polish is below the iterate it left
    e = np.asarray(polished.energy_history)
    assert e[-1] <= e[-2] * (1 + 1e-12)
    # probes start only once the criterion is within the factor of the tolerance
    r = np.asarray(polished.residual_history)
    assert r[:-1].min() <= POLISH_FACTOR * 1e-5


def test_without_polish_the_same_tolerance_is_reached(polished):
    plain = run("plbfgs", 2000, "exp6z2", stop=StopRule(tol=1e-5, max_evals=2000), rng=1,
                polish=0)
    assert plain.converged and plain.info["line_search"]["polish_probes"] == 0
    assert plain.energy == pytest.approx(polished.energy, rel=1e-6)


def test_gradient_criteria_never_polish():
    res = run("lbfgs", 400, "exp6z2", stop=StopRule(tol=1e-6, criterion="grad_scaled",
                                                    max_evals=600), rng=2)
    assert res.info["line_search"]["polish_probes"] == 0


def test_polish_is_validated():
    with pytest.raises(InputError, match="polish"):
        run("plbfgs", 100, None, polish=-1)
