"""The developable surface of Du, Gunzburger & Ju (2003, §4.2): z = -x^2, |x|, |y| <= 1/2."""

import numpy as np
import pytest
from scipy import stats

import sphcvt
from sphcvt import DevelopableSurface
from sphcvt.optimize import StopRule
from sphcvt.surfaces.developable import solve_projection_cubic

#: the patch's area, ∫_{-1/2}^{1/2} sqrt(1 + 4 x^2) dx
AREA = np.sqrt(2) / 2 + np.arcsinh(1.0) / 2


@pytest.fixture(scope="module")
def patch():
    return DevelopableSurface()


def brute_closest(p, m=400001):
    X = np.linspace(-0.5, 0.5, m)
    d = (X - p[0]) ** 2 + (X * X + p[2]) ** 2
    k = np.argmin(d)
    return np.array([X[k], np.clip(p[1], -0.5, 0.5), -X[k] ** 2])


def test_area_and_geometry(patch):
    assert patch.area == pytest.approx(AREA, rel=1e-15)
    assert patch.euler_characteristic == 1 and patch.has_boundary
    ev = patch.evaluate(patch.sample(50, None, 0))
    assert ev.areas.sum() == pytest.approx(AREA, rel=1e-13)


def test_projection_is_the_closest_point_of_the_patch(patch):
    rng = np.random.default_rng(1)
    # the paper's set Q (|x|, |y| < 1/2, -1/4 < z < -x^2), and points far outside it,
    # including z < -1/2 where the cubic has three real roots
    q = rng.uniform([-0.5, -0.5, -0.25], [0.5, 0.5, 0.0], (300, 3))
    q = q[q[:, 2] < -q[:, 0] ** 2]
    far = rng.uniform([-1.5, -1.5, -2.0], [1.5, 1.5, 1.0], (300, 3))
    for pts in (q, far):
        y = patch.project(pts)
        ref = np.array([brute_closest(p) for p in pts])
        assert np.abs(y - ref).max() < 1e-5  # the brute-force grid's spacing
        d = np.linalg.norm(pts - y, axis=1)
        assert (d <= np.linalg.norm(pts - ref, axis=1) + 1e-14).all()
    # inside Q the cubic (4.1) has exactly one real root, which is the closest x
    roots = solve_projection_cubic(q[:, 0], q[:, 2])
    assert (np.isfinite(roots).sum(axis=1) == 1).all()
    np.testing.assert_allclose(roots[:, 0], patch.project(q)[:, 0], atol=1e-13)


def test_the_printed_cubic_drops_a_factor_one_half():
    """(4.1) as printed, X^3 + (2z+1)/2 X - x = 0, is not the closest point; the paper's own
    first equation 2 X (z - Z) / (x - X) = 1 with Z = -X^2 gives X^3 + (2z+1)/2 X - x/2."""
    x, z = 0.3, -0.05
    X = np.roots([1.0, 0.0, (2 * z + 1) / 2, -x])
    X = X[np.abs(X.imag) < 1e-12].real[0]
    ours = solve_projection_cubic(np.array([x]), np.array([z]))[0, 0]
    assert 2 * ours * (z + ours**2) / (x - ours) == pytest.approx(1.0, rel=1e-12)
    assert 2 * X * (z + X**2) / (x - X) != pytest.approx(1.0, rel=1e-3)
    assert ours == pytest.approx(brute_closest([x, 0, z])[0], abs=1e-5)


def test_constrained_centroids_of_boundary_cells_stay_on_the_patch(patch):
    res = sphcvt.lloyd(40, "exp20x2", surface=patch, stop=StopRule(tol=0, max_evals=10), rng=2)
    ev = patch.evaluate(res.points, "exp20x2")
    c = ev.constrained_centroids
    assert (np.abs(c[:, :2]) <= 0.5).all()
    np.testing.assert_allclose(c[:, 2], -c[:, 0] ** 2, atol=1e-15)
    assert ev.boundary_mass is not None and (ev.boundary_mass > 0).sum() >= 10
    # a centroid beyond the edge is pulled back onto it
    out = patch.constrained_centroid(np.array([[0.7, 0.6, -0.3]]), np.ones(1),
                                     fallback=np.zeros((1, 3)))
    np.testing.assert_allclose(out[0, :2], [0.5, 0.5])
    with pytest.raises(ValueError, match="must lie on the developable surface"):
        patch.validate_points([[0.0, 0.0, 0.01]])


@pytest.mark.parametrize("method", ["uniform", "procedure2"])
def test_samplers_follow_the_area_measure(patch, method):
    x = patch.sampler(None, method=method).sample(200000, 3)
    s = 0.5 * x[:, 0] * np.sqrt(1 + 4 * x[:, 0] ** 2) + 0.25 * np.arcsinh(2 * x[:, 0])
    assert stats.kstest(s / AREA + 0.5, "uniform").pvalue > 1e-3
    assert stats.kstest(x[:, 1] + 0.5, "uniform").pvalue > 1e-3
    np.testing.assert_allclose(x[:, 2], -x[:, 0] ** 2)


@pytest.mark.parametrize("density", [None, "exp20x2"])
def test_gradient_matches_finite_differences(patch, density):
    z = patch.sample(40, None, 4)
    d = patch.tangent(z, np.random.default_rng(5).standard_normal(z.shape))
    ev = patch.evaluator(density, degree=6)
    g = ev.evaluate(z).gradient
    h = 1e-6
    plus = ev.evaluate(patch.retract(z, d, h)[0]).energy
    minus = ev.evaluate(patch.retract(z, d, -h)[0]).energy
    _, vel = patch.retract(z, d, 0.0)
    assert (plus - minus) / (2 * h) == pytest.approx(np.sum(g * vel), rel=1e-6)


def test_refinement_adds_points_along_the_boundary(patch):
    res = sphcvt.lbfgs(30, None, surface=patch, stop=StopRule(tol=1e-4, max_evals=100), rng=6)
    ev = patch.evaluate(res.points)
    fine = patch.refine(res.points, ev)
    assert abs(len(fine) - patch.refined_count(30)) <= 12
    assert patch.distance(fine).max() < 1e-14
    ml = sphcvt.multilevel(120, None, surface=patch, levels=1,
                           stop=StopRule(tol=1e-4, max_evals=200), rng=7)
    assert len(ml.points) == 120 and ml.converged


def test_default_resolution_gets_energies_right_to_1e_8():
    """The issue's target: energies within 1e-5 (relative) of a much finer evaluation.
    Measured 5.9e-10 (ρ = 1) and 2.5e-9 (exp20x2); the bound 1e-8 keeps that margin
    visible (a regression of the default would otherwise hide under the target)."""
    from sphcvt.surfaces.developable import DEFAULT_RESOLUTION, DevelopableSurface

    z = DevelopableSurface().sample(64, "exp20x2", 2)
    for density in (None, "exp20x2"):
        default = DevelopableSurface().evaluate(z, density).energy
        fine = DevelopableSurface(resolution=DEFAULT_RESOLUTION / 4).evaluate(
            z, density, degree=6).energy
        assert abs(default / fine - 1) < 1e-8
