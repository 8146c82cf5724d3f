"""Helper-75's audit of the sphere core, the optimizers and Section 5 (the large fans and the
exact confirmation have their own files: test_large_fans.py, test_exact_confirmation.py)."""

import numpy as np
import pytest

import sphcvt
from sphcvt.cli import main
from sphcvt.errors import DensityError
from sphcvt.optimize import StopRule, run


def test_sampler_takes_densities_near_the_largest_double():
    """safety x max had overflowed to inf and the mean of the values too: int(NaN)."""
    x = sphcvt.sample(10, lambda x: np.full(len(x), 1.5e308), 0)
    assert x.shape == (10, 3) and np.allclose(np.linalg.norm(x, axis=1), 1.0)
    big = sphcvt.sample(4000, lambda x: 1.7e308 * np.exp(-6 * x[:, 2] ** 2), 0)
    ref = sphcvt.sample(4000, lambda x: np.exp(-6 * x[:, 2] ** 2), 0)
    # the same law: E|z| = 0.2325 for exp(-6 z^2) (4,000 samples: sd ~0.003)
    assert abs(np.abs(big[:, 2]).mean() - np.abs(ref[:, 2]).mean()) < 0.02


def test_subnormal_density_is_refused():
    """1e-310 x ρ had "converged" at its start, every residual 0."""
    with pytest.raises(DensityError, match="subnormal"):
        run("lloyd", 40, lambda x: 1e-310 * np.exp(-6 * x[:, 2] ** 2), rng=0, degree=6)
    r = run("lloyd", 40, lambda x: 1e-300 * np.exp(-6 * x[:, 2] ** 2), rng=0, degree=6,
            stop=StopRule(tol=1e-3))
    assert r.converged and r.iterations > 0


@pytest.mark.parametrize("name", ["multilevel", "auto"])
def test_run_passes_method_to_the_cascade(name):
    """run(method, ...) had taken method= as its own argument (TypeError)."""
    r = run(name, 200, None, method="lloyd", stop=StopRule(tol=1e-3))
    assert r.method == "multilevel"
    assert {lev["method"] for lev in r.info["levels"]} == {"lloyd"}


def test_run_takes_density_by_keyword_once():
    r = run("lloyd", 50, density="exp6z2", stop=StopRule(tol=1e-3))
    assert r.info["density"] == "exp6z2"
    with pytest.raises(TypeError, match="twice"):
        run("lloyd", 50, "exp6z2", density="exp6z2")


def test_section5_refuses_a_method_before_its_estimate(capsys, tmp_path):
    assert main(["section5", "--nmax", "2", "--method", "foo", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--method" in err[0] and "estimate" not in err[0]


def test_analyze_family_degree_zero_names_the_flag(capsys):
    assert main(["analyze", "--family", "fibonacci", "--degree", "0"]) == 2
    assert "--degree" in capsys.readouterr().err
