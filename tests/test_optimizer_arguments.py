"""Optimizer keywords that are wrong say which keyword and why, before any work (an audit
found ones that were taken silently or failed deep inside with another name)."""

import numpy as np
import pytest

import sphcvt
from sphcvt.optimize import StopRule, run

STOP = StopRule(max_evals=3)


@pytest.mark.parametrize("method, kw, error, words", [
    ("anderson", {"safeguard": "no"}, ValueError, "safeguard"),   # was bool("no") = True
    ("multilevel", {"coarse_tol": "a"}, TypeError, "coarse_tol"),
    ("multilevel", {"optimizer_options": "x"}, TypeError, "optimizer_options"),
    ("macqueen", {"sampling": "bogus"}, ValueError, "sampling must be one of"),  # "method"
    ("plloyd", {"sampling": "bogus"}, ValueError, "sampling must be one of"),
])
def test_bad_keywords_are_named(method, kw, error, words):
    with pytest.raises(error, match=words):
        run(method, 200, None, stop=STOP, **kw)


def test_good_values_of_those_keywords_run():
    assert run("anderson", 200, None, stop=STOP, safeguard=False).evaluations == 3
    assert run("macqueen", 200, None, stop=STOP, sampling="uniform").evaluations >= 1


def test_cell_index_must_be_an_integer():
    v = sphcvt.SphereVoronoi(sphcvt.fibonacci(40))
    with pytest.raises(TypeError, match="integer"):
        v.cell(1.5)
    assert v.cell(np.int64(3)).shape[1] == 3


def test_off_sphere_points_are_told_how_to_project_them():
    # the message offered normalize=True to functions that have no such keyword
    with pytest.raises(ValueError, match=r"x \* radius / \|x\|"):
        run("lloyd", 2 * sphcvt.fibonacci(40), None, stop=STOP)


@pytest.mark.parametrize("method", ["auto", "multilevel"])
def test_the_cascade_keeps_the_iteration_cap_over_all_levels(method):
    # max_iter=0 ran 62 iterations on the coarse levels; max_iter caps all levels together
    for cap in (0, 5):
        r = run(method, 200, None, stop=StopRule(max_iter=cap))
        levels = len(r.info["levels"])
        assert r.iterations == sum(s["iterations"] for s in r.info["levels"]) <= cap
        assert not r.converged and r.message.startswith("not converged")
        if cap == 0:
            assert r.evaluations == levels   # one evaluation of each level's start
    # one message for every method that runs out of evaluations
    for m in ("lloyd", "lbfgs", "pnlcg", "auto"):
        assert run(m, 200, None, stop=StopRule(max_evals=4)).message.startswith(
            "not converged: r_rms")


@pytest.mark.parametrize("method", ["plbfgs", "pnlcg", "auto", "newton", "lloyd"])
def test_a_density_zero_on_part_of_the_sphere_is_taken_by_every_method(method):
    # the graph-Laplacian and Hessian preconditioners refused cells of zero mass ("zero
    # row"), so the default method refused what lloyd and lbfgs take
    def north(x):
        return np.where(x[:, 2] > 0, 1.0 + x[:, 2], 0.0)

    z = sphcvt.fibonacci(60)
    r = run(method, z, north, stop=StopRule(tol=1e-4, max_evals=40))
    e0 = sphcvt.evaluate(z, north).energy
    assert np.isfinite(r.points).all() and r.energy <= e0 * (1 + 1e-12)
    south = z[:, 2] < -0.6   # cells wholly where rho = 0 keep their generators
    np.testing.assert_allclose(r.points[south], z[south], atol=1e-12)


def test_a_density_of_strings_is_a_density_error_on_every_surface():
    # sample() said so; evaluate() let numpy's "could not convert string to float" through
    from sphcvt.errors import DensityError

    def words(x):
        return np.array(["a"] * len(x))

    for surface in (sphcvt.Torus(), sphcvt.DevelopableSurface()):
        with pytest.raises(DensityError, match="real numbers"):
            surface.evaluate(surface.sample(10, None, 0), words)
    with pytest.raises(DensityError, match="real numbers"):
        sphcvt.evaluate(sphcvt.fibonacci(20), words, degree=4)
