"""Fast evaluator (triangulation repair), gradients, line search, L-BFGS / P-L-BFGS / PNLCG."""

import numpy as np
import pytest

from sphcvt.errors import InputError
from sphcvt.optimize import StopRule, run
from sphcvt.optimize.linesearch import retract, strong_wolfe, transport
from sphcvt.sphere.energy import evaluate
from sphcvt.sphere.pointsets import icosahedral, uniform_random
from sphcvt.sphere.repair import Evaluator, lawson_flip, FLIP_TOL

from conftest import random_rotation


def _tangent(z, rng):
    d = rng.standard_normal(z.shape)
    return transport(z, d)


@pytest.mark.parametrize("density", [None, "exp6z2"])
def test_fast_evaluation_matches_core(density):
    z = uniform_random(400, 2, radius=2.0)
    ev = Evaluator(density, radius=2.0)
    a = ev(z)
    b = evaluate(z, density, radius=2.0)
    assert a.flips == -1  # first call: hull
    assert a.energy == pytest.approx(b.energy, rel=1e-13)
    np.testing.assert_allclose(a.moments.mass, b.moments.mass, rtol=1e-12, atol=0)
    np.testing.assert_allclose(a.moments.first_moment, b.moments.first_moment, rtol=0,
                               atol=1e-13 * np.abs(b.moments.first_moment).max())
    np.testing.assert_allclose(a.gradient, b.gradient, rtol=0,
                               atol=1e-12 * np.abs(b.gradient).max())
    assert a.r_rms == pytest.approx(b.r_rms, rel=1e-11)
    assert a.r_max == pytest.approx(b.r_max, rel=1e-11)
    assert a.grad_scaled == pytest.approx(b.grad_scaled, rel=1e-11)
    # the lazily built diagram is the core's
    assert a.diagram.n_cells == 400


def test_repair_gives_the_delaunay_triangulation():
    rng = np.random.default_rng(5)
    z = icosahedral(3)  # 642 points, well-shaped triangles
    ev = Evaluator(None)
    first = ev(z)
    h = np.sqrt(4 * np.pi / len(z))
    moved = z + 0.2 * h * rng.standard_normal(z.shape)
    moved /= np.linalg.norm(moved, axis=1)[:, None]
    rep = ev(moved, base=first)
    assert rep.flips > 0  # the topology changed and was repaired, not recomputed
    ref = evaluate(moved)
    key = lambda t: {tuple(np.roll(r, -int(np.argmin(r)))) for r in t}  # noqa: E731
    assert key(rep.triangulation.triangles) == key(ref.diagram.triangles)
    assert rep.energy == pytest.approx(ref.energy, rel=1e-13)
    np.testing.assert_allclose(rep.gradient, ref.gradient, atol=1e-12 * np.abs(ref.gradient).max())
    assert ev.stats["repairs"] == 1 and ev.stats["hulls"] == 1


def test_repair_falls_back_to_the_hull_when_triangles_invert():
    z = uniform_random(300, 1)
    ev = Evaluator(None)
    first = ev(z)
    jumped = z.copy()
    jumped[0] = -jumped[0]  # a point crosses the sphere: its fan inverts
    out = ev(jumped, base=first)
    assert out.flips == -1 and ev.stats["failed_repairs"] == 1
    assert out.energy == pytest.approx(evaluate(jumped).energy, rel=1e-13)


def test_lawson_flip_reports_inconsistent_input():
    z = icosahedral(1)
    tri = Evaluator(None)(z).triangulation.copy()
    tri.neighbors[0, 0] = tri.neighbors[0, 1]  # break the adjacency
    assert lawson_flip(z, tri.triangles, tri.neighbors, 100, FLIP_TOL) == -1


def _plain_lawson(u, tri, nbr, max_flips, rel_tol):
    """Lawson's algorithm as first written (every listed edge on one stack, popped and tested
    in turn): the reference the marked first pass must reproduce flip for flip."""
    from sphcvt.sphere.repair import _flip_excess, _slot

    stack = [3 * t + k for t in range(len(tri)) for k in range(3) if t < nbr[t, k]]
    flips = 0
    while stack:
        e = stack.pop()
        t, k = divmod(e, 3)
        t2 = nbr[t, k]
        k2 = _slot(nbr, t2, t)
        a, b, c, d = tri[t, k], tri[t, (k + 1) % 3], tri[t, (k + 2) % 3], tri[t2, k2]
        if not _flip_excess(u, a, b, c, d, rel_tol):
            continue
        if flips >= max_flips:
            return -1
        n_ab, n_ca = nbr[t, (k + 2) % 3], nbr[t, (k + 1) % 3]
        n_dc, n_bd = nbr[t2, (k2 + 2) % 3], nbr[t2, (k2 + 1) % 3]
        tri[t], nbr[t] = (a, b, d), (n_bd, t2, n_ab)
        tri[t2], nbr[t2] = (a, d, c), (n_dc, n_ca, t)
        nbr[n_bd, _slot(nbr, n_bd, t2)] = t
        nbr[n_ca, _slot(nbr, n_ca, t)] = t2
        stack += [3 * t, 3 * t + 2, 3 * t2, 3 * t2 + 1]
        flips += 1
    return flips


@pytest.mark.parametrize("amplitude", [0.0, 0.05, 0.2])
def test_lawson_flip_is_the_plain_algorithm_for_any_thread_count(amplitude, monkeypatch):
    # a smooth deformation of a Delaunay triangulation's points (hundreds of flips at 0.2,
    # none at 0): the same flips, triangles and neighbours as the one-stack algorithm, for 1-3
    # threads, and the result is the new points' Delaunay triangulation (every edge kept)
    from sphcvt import _threads
    from sphcvt.sphere.repair import _flip_marks

    monkeypatch.setattr(_threads, "PARALLEL_MIN_ITEMS", 100)
    z = uniform_random(3000, 5)
    base = Evaluator(None)(z).triangulation
    w = z + amplitude * np.stack([np.sin(3 * z[:, 1]), np.cos(2 * z[:, 2]),
                                  np.sin(2.5 * z[:, 0])], axis=1)
    w = np.ascontiguousarray(w / np.linalg.norm(w, axis=1)[:, None])
    ref = base.copy()
    want = _plain_lawson(w, ref.triangles, ref.neighbors, 10**6, FLIP_TOL)
    assert (want > 300) if amplitude == 0.2 else (want == 0 if amplitude == 0 else want > 0)
    for threads in (1, 2, 3):
        got = base.copy()
        with _threads.num_threads(threads):
            assert lawson_flip(w, got.triangles, got.neighbors, 10**6, FLIP_TOL) == want
        np.testing.assert_array_equal(got.triangles, ref.triangles)
        np.testing.assert_array_equal(got.neighbors, ref.neighbors)
    mark = np.empty(3 * len(got.triangles), np.uint8)
    assert not _flip_marks(w, got.triangles, got.neighbors, FLIP_TOL, mark, 0,
                           len(got.triangles))
    if want:  # too few flips allowed: refused, as before
        assert lawson_flip(w, base.copy().triangles, base.copy().neighbors, want - 1,
                           FLIP_TOL) == -1


@pytest.mark.parametrize("density,degree,rtol", [(None, None, 1e-6), ("exp3pole", 10, 1e-5)])
def test_gradient_matches_finite_differences(density, degree, rtol):
    rng = np.random.default_rng(11)
    z = uniform_random(200, 4, radius=1.5)
    ev = Evaluator(density, radius=1.5, degree=degree)
    base = ev(z)
    for _ in range(3):
        d = _tangent(z, rng)
        d *= 1e-3 / np.abs(d).max()
        slope = float(np.einsum("ij,ij->", base.gradient, d))
        h = 1e-3
        fp = ev(retract(z, d, h, 1.5)[0]).energy
        fm = ev(retract(z, d, -h, 1.5)[0]).energy
        fd = (fp - fm) / (2 * h)
        assert fd == pytest.approx(slope, rel=rtol)


def test_energy_is_rotation_invariant_and_gradient_equivariant():
    z = uniform_random(300, 8)
    Q = random_rotation(3)
    ev = Evaluator("exp6z2")
    a = ev(z)
    b = Evaluator(lambda x: np.exp(-6 * ((x @ Q)[:, 2]) ** 2))(z @ Q.T)
    assert b.energy == pytest.approx(a.energy, rel=1e-12)
    np.testing.assert_allclose(b.gradient, a.gradient @ Q.T, atol=1e-12)


class _Linear:
    """One point on the unit sphere, F(z) = -a.z plus energy noise much larger than the
    energy differences of the steps near the minimum."""

    def __init__(self, noise, rng):
        self.a = np.array([[0.0, 0.0, 1.0]])
        self.noise = noise
        self.rng = rng
        self.calls = 0

    def __call__(self, pts):
        self.calls += 1
        out = type("E", (), {})()
        out.points = pts
        out.energy = float(-(pts @ self.a.T).sum()) + self.noise * self.rng.standard_normal()
        out.gradient = transport(pts, -np.repeat(self.a, len(pts), axis=0))
        return out


def test_line_search_uses_derivatives_below_the_energy_noise():
    rng = np.random.default_rng(0)
    f = _Linear(1e-6, rng)
    theta = 1e-3  # near the minimum: energy changes ~ theta^2 / 2 = 5e-7 < noise
    z = np.array([[np.sin(theta), 0.0, np.cos(theta)]])
    g = f(z).gradient
    d = -g
    res = strong_wolfe(f, z, d, f(z).energy, float((g * d).sum()), radius=1.0, alpha0=0.3,
                       c2=0.5, noise=5e-6)
    assert res.ok
    # |φ'(α)| <= c2 |φ'(0)|: the new point is closer to the pole by the derivative test
    new = res.evaluation.points[0]
    assert np.arccos(min(1.0, new[2])) < 0.6 * theta
    assert res.status in ("approximate", "wolfe")


def test_line_search_without_noise_tolerance_refuses_noisy_increase():
    rng = np.random.default_rng(1)
    f = _Linear(0.0, rng)
    z = np.array([[np.sin(0.5), 0.0, np.cos(0.5)]])
    g = f(z).gradient
    res = strong_wolfe(f, z, g, f(z).energy, float((g * g).sum()), radius=1.0)
    assert not res.ok  # an ascent direction is refused


def _budget_run(method, n, evals, **kw):
    return run(method, n, None, stop=StopRule(tol=0.0, max_evals=evals), rng=7, **kw)


def test_lbfgs_and_plbfgs_beat_lloyd_at_the_same_budget():
    budget = 60
    lloyd = _budget_run("lloyd", 642, budget)
    for method in ("lbfgs", "plbfgs", "pnlcg"):
        res = _budget_run(method, 642, budget)
        assert res.evaluations <= budget
        assert res.energy <= lloyd.energy, method
        if method != "pnlcg":  # (CG's residual is not monotone; the issue asks for energy)
            assert res.r_rms < lloyd.r_rms, method
        assert res.method == method


def test_lbfgs_converges_to_tolerance_with_superlinear_finish():
    res = run("plbfgs", 162, None, stop=StopRule(tol=1e-9, max_evals=400), rng=2)
    assert res.converged and res.r_rms <= 1e-9
    ev = evaluate(res.points)
    assert ev.r_rms == pytest.approx(res.r_rms, rel=1e-6)
    assert res.energy == pytest.approx(ev.energy, rel=1e-12)
    # the energy history never rises by more than rounding (line search with decrease)
    inc = np.diff(res.energy_history)
    assert inc.max() <= 1e-12 * res.energy
    assert res.info["line_search"]["first_step_accepted"] > res.iterations // 2


def test_anderson_memory_zero_is_lloyd():
    a = run("anderson", 162, "exp6z2", stop=StopRule(tol=0, max_evals=15), rng=1, memory=0)
    b = run("lloyd", 162, "exp6z2", stop=StopRule(tol=0, max_evals=15), rng=1)
    np.testing.assert_allclose(a.points, b.points, atol=1e-12)
    np.testing.assert_allclose(a.energy_history, b.energy_history, rtol=1e-12)


def test_anderson_energy_is_monotone():
    res = run("anderson", 642, None, stop=StopRule(tol=0, max_evals=40), rng=1, memory=5)
    assert np.diff(res.energy_history).max() <= 1e-12 * res.energy
    assert res.info["accepted"] + res.info["rejected"] > 0


def test_nonconstant_density_plbfgs_reaches_tolerance():
    # large cells: degree 8 keeps the quadrature energy consistent with the gradient
    res = run("plbfgs", 642, "exp3pole", stop=StopRule(tol=1e-6, max_evals=400), rng=4,
              degree=8)
    assert res.converged, res.message
    assert evaluate(res.points, "exp3pole", degree=8).r_rms <= 1.01e-6


def test_stop_on_other_criteria_and_iteration_cap():
    res = run("lbfgs", 162, None, stop=StopRule(tol=1e-5, criterion="r_max", max_evals=400))
    assert res.converged and res.r_max <= 1e-5
    res = run("pnlcg", 162, None, stop=StopRule(tol=0, max_evals=400, max_iter=5))
    assert res.iterations == 5 and not res.converged


@pytest.mark.parametrize("method,kw,exc", [
    ("lbfgs", {"memory": -1}, ValueError),
    ("lbfgs", {"h0": "laplacian"}, ValueError),
    ("lbfgs", {"c1": 0.5, "c2": 0.4}, ValueError),
    ("plbfgs", {"solver": "magic"}, ValueError),
    ("plbfgs", {"shift": 0.0}, ValueError),
    ("pnlcg", {"preconditioner": "x"}, ValueError),
    ("anderson", {"mixing": 2.0}, ValueError),
    ("lbfgs", {"memory": 2.5}, TypeError),
    ("lbfgs", {"resume": True}, ValueError),
])
def test_bad_options(method, kw, exc):
    with pytest.raises(exc):
        run(method, 50, None, stop=StopRule(max_evals=3), **kw)


def test_bad_points():
    with pytest.raises(InputError, match="points"):
        run("lbfgs", np.zeros((10, 2)))


@pytest.mark.parametrize("method", ["lbfgs", "pnlcg", "anderson"])
def test_callback_sees_the_callers_order(method):
    z = uniform_random(300, 9)
    seen = {}

    def cb(it, ev):
        if it == 0:
            seen["points"] = ev.points
            seen["mass"] = ev.moments.mass
            seen["grad"] = ev.gradient
            seen["n_cells"] = ev.diagram.n_cells
        seen["last"] = ev.points
        return it >= 3

    res = run(method, z, None, stop=StopRule(tol=0, max_evals=50), callback=cb)
    np.testing.assert_array_equal(seen["points"], z)  # internal Morton order is hidden
    ref = evaluate(z)
    np.testing.assert_allclose(seen["mass"], ref.moments.mass, rtol=1e-12)
    np.testing.assert_allclose(seen["grad"], ref.gradient, atol=1e-12 * np.abs(ref.gradient).max())
    assert seen["n_cells"] == 300
    assert res.message == "stopped by callback" and not res.converged
    # the result is in the caller's order too
    np.testing.assert_array_equal(res.points, seen["last"])
    assert np.median(np.linalg.norm(res.points - z, axis=1)) < 0.2


def test_fast_path_still_rejects_bad_density_values():
    from sphcvt.errors import DensityError

    z = uniform_random(100, 1)
    with pytest.raises(DensityError, match="negative"):
        Evaluator(lambda x: x[:, 2])(z)
    with pytest.raises(DensityError, match="NaN"):
        Evaluator(lambda x: np.where(x[:, 2] > 0.9, np.nan, 1.0))(z)


def test_points_in_one_hemisphere_use_the_core_path_then_the_fast_one():
    z = uniform_random(300, 1)
    z[:, 2] = np.abs(z[:, 2]) + 0.05
    z /= np.linalg.norm(z, axis=1)[:, None]
    ev = Evaluator(None)
    first = ev(z)
    assert first.flips == -2 and ev.stats["core"] == 1  # hull facets not all outward-facing
    assert first.energy == pytest.approx(evaluate(z).energy, rel=1e-13)
    res = run("plbfgs", z, None, stop=StopRule(tol=1e-6, max_evals=600))
    assert res.converged
    assert res.info["evaluator"]["repairs"] > res.evaluations // 2


@pytest.mark.parametrize("method", ["lbfgs", "plbfgs"])
def test_float32_history_converges_like_float64_and_resumes_exactly(method, monkeypatch,
                                                                    tmp_path):
    """Large runs keep their secant pairs in float32 (``FLOAT32_HISTORY_MIN``); forced here."""
    import sphcvt.optimize.lbfgs as qn
    from sphcvt.optimize.checkpoint import load_checkpoint

    stop = StopRule(tol=1e-6, max_evals=1500)
    ref = run(method, 1500, "exp6z2", stop=stop, rng=5)
    monkeypatch.setattr(qn, "FLOAT32_HISTORY_MIN", 0)
    low = run(method, 1500, "exp6z2", stop=stop, rng=5)
    assert ref.converged and low.converged
    # another rounding, another trajectory: a CVT of the same quality (local minima of this
    # size differ by ~0.1 % in energy), at a similar cost -- the count itself is chaotic: P-L-BFGS
    # from seeds 1, 2, 3, 4, 6 took 318/485/381/248/503 evaluations in float64 and
    # 264/378/227/356/478 with float32 pairs
    assert low.energy == pytest.approx(ref.energy, rel=3e-3)
    assert low.evaluations <= 2 * ref.evaluations
    ck = tmp_path / "ck.npz"
    part = run(method, 1500, "exp6z2", stop=StopRule(tol=1e-6, max_evals=40), rng=5,
               checkpoint=ck, checkpoint_every=1)
    assert not part.converged
    _, arrays = load_checkpoint(ck)
    assert arrays["S"][0].dtype == np.float32 and arrays["Y"][0].dtype == np.float32
    resumed = run(method, 1500, "exp6z2", stop=stop, rng=5, checkpoint=ck, resume=True)
    np.testing.assert_array_equal(resumed.points, low.points)


def test_memory_a_preconditioner_build_holds_only_the_current_iterate(monkeypatch):
    # issue 14 (peak memory): when P-L-BFGS rebuilds its preconditioner, the old solver is
    # gone and the previous iterate's and line-search trials' evaluations are not held (at
    # 4.7e5 cells each is ~90 MB and the build peaks at ~200 MB above its input)
    import gc
    import weakref

    from sphcvt.optimize import preconditioners as P
    from sphcvt.tessellation.evaluation import Evaluation

    evaluations, solvers, seen = [], [], []
    init_ev, init_pre = Evaluation.__init__, P.LaplacianPreconditioner.__init__

    def track_ev(self, *a, **k):
        init_ev(self, *a, **k)
        evaluations.append(weakref.ref(self))

    def track_pre(self, *a, **k):
        gc.collect()
        seen.append((sum(r() is not None for r in evaluations),
                     sum(r() is not None for r in solvers)))
        init_pre(self, *a, **k)
        solvers.append(weakref.ref(self))

    monkeypatch.setattr(Evaluation, "__init__", track_ev)
    monkeypatch.setattr(P.LaplacianPreconditioner, "__init__", track_pre)
    z = uniform_random(400, 5)
    res = run("plbfgs", z, "exp6z2", stop=StopRule(tol=1e-12, max_evals=40), update_every=3)
    assert res.evaluations >= 30 and len(seen) >= 5
    assert all(old == 0 for _, old in seen)          # the old solver went first
    assert all(alive == 1 for alive, _ in seen[1:])  # the current iterate's evaluation only


def test_memory_the_line_search_holds_the_best_trial_only():
    # a trial that is neither the current bracket's low end nor the result is released before
    # the next trial is evaluated
    import gc
    import weakref

    z = uniform_random(300, 2)
    ev_fn = Evaluator(None)
    ev0 = ev_fn(z)
    refs, alive_at = [], []

    def evaluate(p):
        gc.collect()
        alive_at.append(sum(r() is not None for r in refs))
        e = ev_fn(p)
        refs.append(weakref.ref(e))
        return e

    # a direction far too long: trials shrink through several rejected steps
    d = -1e3 * ev0.gradient
    res = strong_wolfe(evaluate, ev0.points, d, ev0.energy,
                       float(np.sum(ev0.gradient * d)), max_evals=8)
    assert res.ok and len(alive_at) >= 3
    # here every earlier trial was too long (the bracket's high end, which keeps no
    # evaluation): none of them may be held while the next is evaluated
    assert alive_at == [0] * len(alive_at), alive_at
