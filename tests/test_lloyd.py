"""Lloyd's method for CCVTs on the sphere (Du, Gunzburger & Ju 2003, Algorithm 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sphcvt.optimize import CCVTResult, StopRule, get_method, run
from sphcvt.optimize.lloyd import lloyd, lloyd_step
from sphcvt.sphere.energy import evaluate
from sphcvt.sphere.pointsets import uniform_random

# Table 4.1 of Du, Gunzburger & Ju (2003): CCVT energies of 256 generators on the unit sphere
# for rho = 1, exp(-6 z^2), exp(-3 (1 - z)^2) (published.json: table_4_1_sphere_256).
TABLE_4_1_CCVT = {"const": 0.09995, "exp6z2": 0.02533, "exp3pole": 0.01293}


def test_quality_bar_constant_density_from_random_start():
    # issue 3 quality bar: rho = 1, 256 points, energy <= 0.1002 from a random start
    res = lloyd(uniform_random(256, 0), stop=StopRule(tol=1e-3, max_evals=1000))
    assert isinstance(res, CCVTResult) and res.converged
    assert res.energy <= 0.1002
    assert res.energy < 0.55 * res.energy_history[0]  # the paper: CCVT ~ half the MC energy


@pytest.mark.parametrize("density", ["exp6z2", "exp3pole"])
def test_table_4_1_from_monte_carlo_start(density):
    # A CCVT is only a local minimiser of the energy and the paper's Monte Carlo start differs
    # from ours, so the energies reached differ slightly between starts (we see +-0.2 %);
    # allow 1 %.
    res = lloyd(256, density, rng=0, stop=StopRule(tol=1e-3, max_evals=1000))
    assert res.converged
    assert res.energy == pytest.approx(TABLE_4_1_CCVT[density], rel=0.01)


def test_energy_decreases_monotonically_exact_moments():
    res = lloyd(uniform_random(200, 1), stop=StopRule(tol=0.0, max_iter=60))
    e = res.energy_history
    assert len(e) == 61 and res.iterations == 60 and res.evaluations == 61
    assert (np.diff(e) <= 1e-14 * e[0]).all()
    assert e[-1] < 0.6 * e[0]
    assert res.info["max_energy_increase"] <= 1e-14


def test_energy_decreases_monotonically_with_quadrature():
    # quadrature moments are not the exact Lloyd map of the quadrature energy, so allow
    # increases at the level of the quadrature error (degree 4, 256 cells: < 1e-6 relative)
    res = lloyd(256, "exp3pole", rng=2, stop=StopRule(tol=0.0, max_iter=80))
    e = res.energy_history
    assert (np.diff(e) <= 1e-6 * e[1:]).all()
    assert e[-1] < 0.6 * e[0]


def test_histories_and_counts_are_consistent():
    res = lloyd(uniform_random(64, 3), stop=StopRule(tol=1e-2, max_evals=500))
    k = res.iterations
    assert res.evaluations == k + 1
    for h in (res.energy_history, res.residual_history, res.time_history,
              res.iteration_history):
        assert len(h) == k + 1
    np.testing.assert_array_equal(res.iteration_history, np.arange(k + 1))
    assert res.residual_history[-1] <= 1e-2 < res.residual_history[0]
    assert (np.diff(res.time_history) >= 0).all()
    ev = evaluate(res.points)
    assert res.energy == pytest.approx(ev.energy, rel=1e-13)
    assert res.r_rms == pytest.approx(ev.r_rms, rel=1e-12)
    assert res.grad_scaled == pytest.approx(ev.grad_scaled, rel=1e-12)
    json.dumps(res.report())  # JSON-friendly


def test_fixed_point_regular_tetrahedron():
    t = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / np.sqrt(3.0)
    res = lloyd(t, stop=StopRule(tol=1e-12))
    assert res.converged and res.iterations == 0 and res.evaluations == 1
    np.testing.assert_allclose(res.points, t, atol=1e-15)


def test_rotation_equivariance():
    z = uniform_random(100, 4)
    rot = Rotation.from_euler("zyx", [0.3, -1.1, 2.0]).as_matrix()
    stop = StopRule(tol=0.0, max_iter=15)
    a = lloyd(z, stop=stop)
    b = lloyd(z @ rot.T, stop=stop)
    np.testing.assert_allclose(b.points, a.points @ rot.T, atol=1e-10)
    assert b.energy == pytest.approx(a.energy, rel=1e-12)


def test_radius_scaling():
    z = uniform_random(80, 5)
    stop = StopRule(tol=0.0, max_iter=10)
    a = lloyd(z, stop=stop)
    b = lloyd(6.0 * z, radius=6.0, stop=stop)
    np.testing.assert_allclose(b.points, 6.0 * a.points, atol=1e-11)
    assert b.energy == pytest.approx(6.0**4 * a.energy, rel=1e-11)  # area R^2 times R^2
    assert b.r_rms == pytest.approx(a.r_rms, rel=1e-8)  # dimensionless


def test_zero_mass_cells_keep_their_generator():
    rho = lambda x: np.where(x[:, 2] > 0.3, 1.0, 0.0)  # noqa: E731 - zero on most cells
    z = uniform_random(120, 6)
    ev = evaluate(z, rho)
    new = lloyd_step(ev)
    dead = ev.moments.mass == 0
    assert dead.sum() > 30 and (~dead).sum() > 10
    np.testing.assert_array_equal(new[dead], z[dead])
    assert (np.linalg.norm(new[~dead] - z[~dead], axis=1) > 0).all()
    res = lloyd(z, rho, stop=StopRule(tol=0.0, max_iter=5))
    assert np.isfinite(res.points).all()
    np.testing.assert_allclose(np.linalg.norm(res.points, axis=1), 1.0, atol=1e-14)


def test_caps_and_callback():
    z = uniform_random(50, 7)
    res = lloyd(z, stop=StopRule(tol=1e-12, max_evals=4))
    assert res.evaluations == 4 and res.iterations == 3 and not res.converged
    assert res.message.startswith("not converged")
    seen = []

    def cb(it, ev):
        seen.append((it, ev.energy))
        return it == 2

    res = lloyd(z, stop=StopRule(tol=0.0), callback=cb)
    assert res.iterations == 2 and res.message == "stopped by callback" and not res.converged
    assert [s[0] for s in seen] == [0, 1, 2]


def test_progress_is_advanced_per_evaluation():
    class Bar:
        n = 0
        post = ""

        def update(self, k):
            self.n += k

        def set_postfix_str(self, s):
            self.post = s

    bar = Bar()
    res = lloyd(uniform_random(40, 8), stop=StopRule(tol=0.0, max_iter=5), progress=bar)
    assert bar.n == res.evaluations == 6 and bar.post.startswith("r_rms=")


def test_monte_carlo_start_uses_rng_and_registry():
    a = run("lloyd", 40, "exp6z2", rng=3, stop=StopRule(max_iter=2))
    b = get_method("lloyd")(40, "exp6z2", rng=np.random.default_rng(3), stop=StopRule(max_iter=2))
    c = lloyd(40, "exp6z2", rng=4, stop=StopRule(max_iter=2))
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.allclose(a.points, c.points)


def test_bad_arguments():
    z = uniform_random(20, 0)
    with pytest.raises(ValueError, match="points must have shape"):
        lloyd(z[:, :2])
    with pytest.raises(ValueError, match="sphere"):
        lloyd(2 * z)
    with pytest.raises(ValueError, match="n must be >= 4"):
        lloyd(3)
    with pytest.raises(TypeError, match="stop must be a StopRule"):
        lloyd(z, stop={"tol": 1})
    with pytest.raises(ValueError, match="degree"):
        lloyd(z, "exp6z2", degree=0)
    with pytest.raises(TypeError, match="rng"):
        lloyd(20, rng="seed")
    with pytest.raises(TypeError, match="callback"):
        lloyd(z, callback=3)
    with pytest.raises(TypeError, match="unexpected keyword"):
        lloyd(z, q=10)
    with pytest.raises(ValueError, match="duplicate"):
        lloyd(np.vstack([z, z[:1]]))


def test_rng_none_is_fresh_entropy():
    # None means numpy's default_rng(): two runs draw different Monte Carlo starts
    stop = StopRule(tol=0.0, max_evals=1)
    a, b = lloyd(20, rng=None, stop=stop), lloyd(20, rng=None, stop=stop)
    assert not np.allclose(a.points, b.points)
