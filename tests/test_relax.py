"""Local relaxation of obtuse triangles and short Voronoi edges (sphcvt.grids.relax): a
converged CVT with three generators pushed off their centroids gets its obtuse triangles back
out, only near the pushes, and its energy back to the converged one; a mesh without spots is
not touched; the nudge puts an obtuse corner at its target angle; generate_grid reports it."""

import numpy as np
import pytest

from sphcvt import Sphere
from sphcvt.optimize import StopRule, get_method
from sphcvt.grids.relax import (NUDGE_MAX_DEGREES, NUDGE_MAX_MOVE, NUDGE_TARGET_DEGREES, _nudge,
                                obtuse_triangles, relax_spots)
from sphcvt.errors import InputError
from sphcvt.sphere.voronoi import SphereVoronoi, triangle_angles


@pytest.fixture(scope="module")
def converged():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((1500, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    r = get_method("plbfgs")(x, None, surface=Sphere(1.0), stop=StopRule(tol=1e-6))
    return r.points


def _pushed(z, rng, step=0.6):
    ev = Sphere(1.0).evaluator(None).evaluate(z)
    h = np.sqrt(ev.cell_areas).mean()
    zz = z.copy()
    for i in (10, 500, 1000):
        d = rng.standard_normal(3)
        d -= d.dot(zz[i]) * zz[i]
        zz[i] += step * h * d / np.linalg.norm(d)
        zz[i] /= np.linalg.norm(zz[i])
    return zz, ev.energy


def test_pushed_generators_are_relaxed_locally(converged):
    S = Sphere(1.0)
    assert not obtuse_triangles(converged, SphereVoronoi(converged).triangles).any()
    zz, e_conv = _pushed(converged, np.random.default_rng(3))
    e_pushed = S.evaluator(None).evaluate(zz).energy
    p, ev, rep = relax_spots(zz, None, surface=S, tol=1e-6)
    assert rep["obtuse_before"] > 0 and rep["kept"]
    assert rep["obtuse_after"] == 0 and rep["short_edges_after"] == 0
    assert not obtuse_triangles(p, SphereVoronoi(p).triangles).any()   # independently
    # Lloyd's map lowers the energy back to (about) the converged CVT's
    assert ev.energy < e_pushed and ev.energy == pytest.approx(e_conv, rel=1e-6)
    assert rep["energy_change"] == pytest.approx(ev.energy / e_pushed - 1, rel=1e-9)
    # only the pushes' neighbourhoods moved
    same = np.all(p == zz, axis=1)
    assert same.sum() >= 800 and rep["moved"] == int((~same).sum())


def test_no_spots_nothing_is_touched(converged):
    d = SphereVoronoi(converged)
    p, ev, rep = relax_spots(converged, None, surface=Sphere(1.0), diagram=d)
    assert p is converged or np.array_equal(p, converged)
    assert ev is None and not rep["kept"] and rep["obtuse_before"] == 0


def _obtuse_triangle(degrees):
    """An isosceles triangle with a ``degrees`` corner at C, small, on the unit sphere."""
    A = np.array([1.0, -0.01, 0.0])
    B = np.array([1.0, 0.01, 0.0])
    C = np.array([1.0, 0.0, 0.01 / np.tan(np.radians(degrees) / 2)])
    P = np.stack([A, B, C])
    return P / np.linalg.norm(P, axis=1)[:, None]


def test_nudge_reaches_its_target_angle():
    P = _obtuse_triangle(91.5)
    before = np.degrees(triangle_angles(P[[2]], P[[0]], P[[1]])[0, 0])
    assert before == pytest.approx(91.5, abs=0.05)
    out, k, frac = _nudge(P, np.array([[0, 1, 2]]), np.full(3, 1e-2))
    after = np.degrees(triangle_angles(out[[2]], out[[0]], out[[1]])[0, 0])
    assert k == 1 and after == pytest.approx(NUDGE_TARGET_DEGREES, abs=1e-6)
    assert np.array_equal(out[:2], P[:2]) and np.linalg.norm(out[2]) == pytest.approx(1.0)
    assert 0 < frac <= NUDGE_MAX_MOVE


def test_nudge_leaves_large_angles_and_large_moves():
    P = _obtuse_triangle(NUDGE_MAX_DEGREES + 1.0)   # beyond NUDGE_MAX_DEGREES
    assert _nudge(P, np.array([[0, 1, 2]]), np.full(3, 1e-2))[1] == 0
    P = _obtuse_triangle(91.5)                      # a tiny cell: the move would be too large
    assert _nudge(P, np.array([[0, 1, 2]]), np.full(3, 1e-8))[1] == 0


def test_bad_arguments_are_named(converged):
    with pytest.raises(ValueError, match="halo"):
        relax_spots(converged, None, surface=Sphere(1.0), halo=1)
    with pytest.raises(ValueError, match="surface"):
        relax_spots(converged, None, surface="sphere")


def test_generate_grid_reports_the_relaxation(converged):
    from sphcvt.grids import generate_grid, quasi_uniform
    from sphcvt.grids.resolution import MPAS_EARTH_RADIUS as R

    zz, _ = _pushed(converged, np.random.default_rng(3))
    width = quasi_uniform(600.0)
    # a stop rule the pushed start already meets: the optimizer returns it as converged
    stop = StopRule(tol=0.5, max_evals=3)
    a = generate_grid(width, n_cells=len(zz), start=zz * R, method="lloyd", stop=stop)
    b = generate_grid(width, n_cells=len(zz), start=zz * R, method="lloyd", stop=stop,
                      relax=False)
    rep = a.report["relax"]
    assert "relax" not in b.report and b.report["converged"]
    assert rep["kept"] and rep["obtuse_before"] > 0 and rep["obtuse_after"] == 0
    assert a.report["energy"] < b.report["energy"]
    assert a.report["r_rms"] <= max(0.5, b.report["r_rms"])
    assert "relaxed to 0" in a.report["message"]
    np.testing.assert_array_equal(b.points, zz * R)


def test_unconverged_runs_are_not_relaxed():
    from sphcvt.grids import generate_grid, quasi_uniform

    g = generate_grid(quasi_uniform(1500.0), n_cells=300, start="density", method="lloyd",
                      stop=StopRule(tol=1e-9, max_evals=3), rng=1)
    assert not g.report["converged"]
    assert not g.report["relax"]["kept"] and "did not converge" in g.report["relax"]["reason"]


def test_kept_results_stay_within_the_tolerance(converged, monkeypatch):
    zz, _ = _pushed(converged, np.random.default_rng(5), step=0.5)
    S = Sphere(1.0)
    r0 = S.evaluator(None).evaluate(zz).r_rms
    p, ev, rep = relax_spots(zz, None, surface=S, tol=1e-6)
    assert rep["kept"] and rep["obtuse_after"] < rep["obtuse_before"]
    assert ev.r_rms <= max(1e-6, r0) and ev.r_rms < r0
    # a limit it cannot meet (no energy change allowed): the optimizer's points come back
    # unchanged, with the reason
    import sphcvt.grids.relax as rx

    monkeypatch.setattr(rx, "ENERGY_SLACK", -1.0)
    q, ev2, rep2 = relax_spots(zz, None, surface=S, tol=1e-6)
    assert not rep2["kept"] and "energy" in rep2["reason"]
    assert np.array_equal(q, zz) and ev2.r_rms == pytest.approx(r0, rel=1e-12)


# --------------------------------------------------------------------------- settle_residuals
def test_settle_brings_a_disturbed_cvt_below_the_tolerance_locally(converged):
    from sphcvt.grids.relax import settle_residuals

    S = Sphere(1.0)
    zz, e_conv = _pushed(converged, np.random.default_rng(7), step=0.3)
    ev0 = S.evaluator(None).evaluate(zz)
    tol = 1e-4
    assert ev0.r_rms > 10 * tol
    p, ev, rep = settle_residuals(zz, None, surface=S, tol=tol, steps=60)
    assert rep["converged"] and rep["rounds"] >= 1
    # the returned evaluation is of the returned points, checked independently
    check = S.evaluator(None).evaluate(p)
    assert check.r_rms == pytest.approx(ev.r_rms, rel=1e-9) and check.r_rms <= tol
    assert rep["r_rms_after"] == pytest.approx(check.r_rms, rel=1e-9)
    assert check.energy < ev0.energy and rep["energy_change"] < 0
    # only the disturbed neighbourhoods moved, and the work is a fraction of global steps
    same = np.all(p == zz, axis=1)
    assert same.sum() >= 700 and rep["moved"] >= int((~same).sum())
    assert rep["cell_evaluations"] < rep["patch_evaluations"]


def test_settle_tells_a_progress_bar_each_round(converged):
    from sphcvt.grids.relax import settle_residuals

    class Bar:
        def __init__(self):
            self.said = []

        def set_postfix_str(self, text):
            self.said.append(text)

    bar = Bar()
    zz, _ = _pushed(converged, np.random.default_rng(7), step=0.3)
    _, _, rep = settle_residuals(zz, None, surface=Sphere(1.0), tol=1e-4, steps=60,
                                 progress=bar)
    assert len(bar.said) == rep["rounds"] >= 1 and "settling: round 1" in bar.said[0]


def test_settle_without_residual_above_tol_touches_nothing(converged):
    from sphcvt.grids.relax import settle_residuals

    S = Sphere(1.0)
    ev = S.evaluator(None).evaluate(converged)
    p, ev2, rep = settle_residuals(converged, None, surface=S, tol=1e-3, evaluation=ev)
    assert p is converged and ev2 is ev
    assert rep["rounds"] == 0 and rep["converged"] and rep["evaluations"] == 0


def test_settle_keeps_no_round_that_raises_the_energy(converged, monkeypatch):
    import sphcvt.grids.relax as rx
    from sphcvt.grids.relax import settle_residuals

    S = Sphere(1.0)
    zz, _ = _pushed(converged, np.random.default_rng(7), step=0.3)
    # an energy limit no round can meet: the points come back unchanged, with their own
    # evaluation
    monkeypatch.setattr(rx, "ENERGY_SLACK", -1.0)
    p, ev, rep = settle_residuals(zz, None, surface=S, tol=1e-5)
    assert rep["rounds"] == 1 and rep["best_round"] == 0 and not rep["converged"]
    assert np.array_equal(p, zz) and rep["r_rms_after"] == pytest.approx(rep["r_rms_before"])


def test_settle_rounds_are_bounded_and_the_best_comes_back(converged):
    from sphcvt.grids.relax import settle_residuals

    S = Sphere(1.0)
    zz, _ = _pushed(converged, np.random.default_rng(7), step=0.3)
    # a tolerance below what three short rounds reach: they all run, and the state of the
    # lowest r_rms is returned with its own evaluation
    p, ev, rep = settle_residuals(zz, None, surface=S, tol=1e-5, steps=1, max_rounds=3)
    assert not rep["converged"] and rep["rounds"] == 3 and 1 <= rep["best_round"] <= 3
    assert ev.r_rms == pytest.approx(S.evaluator(None).evaluate(p).r_rms, rel=1e-9)
    assert ev.r_rms < rep["r_rms_before"]


def test_settle_refuses_a_residual_that_is_not_in_spots(converged):
    from sphcvt.grids.relax import settle_residuals

    S = Sphere(1.0)
    zz, _ = _pushed(converged, np.random.default_rng(7), step=0.3)
    # every cell is above 1e-12: local rounds would be global Lloyd steps
    p, ev, rep = settle_residuals(zz, None, surface=S, tol=1e-12)
    assert rep["rounds"] == 0 and "not in spots" in rep["reason"]
    assert p is zz or np.array_equal(p, zz)


def test_settle_bad_arguments_are_named(converged):
    from sphcvt.grids.relax import settle_residuals

    for kw, name in (({"tol": 0.0}, "tol"), ({"tol": 1e-4, "patience": 0}, "patience"),
                     ({"tol": 1e-4, "halo": 1}, "halo"), ({"tol": 1e-4, "steps": 0}, "steps"),
                     ({"tol": 1e-4, "max_share": 0.0}, "max_share")):
        with pytest.raises(ValueError, match=name):
            settle_residuals(converged, None, surface=Sphere(1.0), **kw)
    with pytest.raises(ValueError, match="surface"):
        settle_residuals(converged, None, surface="sphere", tol=1e-4)


@pytest.fixture()
def small_refined():
    from sphcvt.grids import refined_circle

    return refined_circle(40.0, -100.0, 2500.0, 300.0, 1200.0)


def test_generate_grid_settles_after_its_iterations(small_refined, monkeypatch):
    import sphcvt.grids.generate as gen
    from sphcvt.grids import generate_grid

    import sphcvt.grids.relax as rx

    # a small grid's residual is never in spots: let the rounds take the whole mesh
    monkeypatch.setattr(gen, "SETTLE_AFTER", 8)
    monkeypatch.setattr(gen, "SETTLE_SHARE", 1.0)
    monkeypatch.setattr(rx, "SETTLE_MAX_SHARE", 1.0)
    stop = StopRule(tol=1e-4, max_evals=2000)
    a = generate_grid(small_refined, stop=stop, relax=False, rng=2)
    b = generate_grid(small_refined, stop=stop, relax=False, rng=2, settle=False)
    rep = a.report["settle"]
    assert "settle" not in b.report and b.report["converged"]
    assert a.report["converged"] and a.report["r_rms"] <= 1e-4
    assert "local rounds from iteration 8 of the finest level" in a.report["message"]
    assert rep["rounds"] >= 1 and rep["r_rms_after"] < rep["r_rms_before"]
    # the report's residual is the result's, evaluated independently with rho at every node
    S = Sphere(a.radius)
    ev = S.evaluator(small_refined.density(), smooth=0.0).evaluate(a.points)
    assert ev.r_rms == pytest.approx(a.report["r_rms"], rel=1e-3)
    assert len(a.points) == len(b.points)


def test_generate_grid_settle_continues_with_a_checkpoint(small_refined, monkeypatch,
                                                          tmp_path):
    import sphcvt.grids.generate as gen
    from sphcvt.grids import generate_grid

    import sphcvt.grids.relax as rx

    monkeypatch.setattr(gen, "SETTLE_AFTER", 2)   # too early for the rounds alone
    monkeypatch.setattr(gen, "SETTLE_SHARE", 1.0)
    monkeypatch.setattr(gen, "SETTLE_MIN_TOL", 1e-6)
    monkeypatch.setattr(rx, "SETTLE_MAX_SHARE", 1.0)
    ck = tmp_path / "g.npz"
    stop = StopRule(tol=1e-5, max_evals=3000)
    a = generate_grid(small_refined, stop=stop, relax=False, rng=2, checkpoint=ck,
                      checkpoint_every=1)
    assert a.report["converged"] and a.report["r_rms"] <= 1.05e-5
    assert not a.report["settle"]["converged"]       # the optimizer went on after it
    assert (tmp_path / "g.npz.settled.npz").exists()  # ... into its own checkpoint
    assert "after" in a.report["message"] and "local rounds" in a.report["message"]
    assert (tmp_path / "g.npz.settled.json").exists()
    # a resume goes on from the later optimisation: neither the cascade nor the settling is
    # redone (the same settling is reported)
    b = generate_grid(small_refined, stop=stop, relax=False, rng=2, checkpoint=ck,
                      resume=True, checkpoint_every=1)
    assert b.report["converged"] and b.report["r_rms"] <= 1.05e-5
    assert b.report["settle"] == a.report["settle"]
    assert b.report["evaluations"] >= a.report["evaluations"] - 2
    # a fresh run at the same path removes the earlier run's settling files
    generate_grid(small_refined, stop=StopRule(tol=1e-3, max_evals=5), relax=False, rng=2,
                  checkpoint=ck, settle=False)
    assert not (tmp_path / "g.npz.settled.npz").exists()
    assert not (tmp_path / "g.npz.settled.json").exists()


def test_generate_grid_settle_keeps_the_evaluation_budget(small_refined, monkeypatch):
    import sphcvt.grids.generate as gen
    import sphcvt.grids.relax as rx
    from sphcvt.grids import generate_grid

    monkeypatch.setattr(gen, "SETTLE_AFTER", 2)
    monkeypatch.setattr(gen, "SETTLE_SHARE", 1.0)
    monkeypatch.setattr(gen, "SETTLE_MIN_TOL", 1e-12)
    monkeypatch.setattr(rx, "SETTLE_MAX_SHARE", 1.0)
    for cap in (12, 40):
        g = generate_grid(small_refined, stop=StopRule(tol=1e-9, max_evals=cap), relax=False,
                          rng=2, method="plbfgs")
        assert not g.report["converged"] and g.report["evaluations"] <= cap


def test_the_finest_level_stops_for_settling_only_with_few_cells_above_tol(converged):
    from sphcvt.grids.generate import _stop_to_settle
    from sphcvt.grids.relax import settle_share

    S = Sphere(1.0)
    zz, _ = _pushed(converged, np.random.default_rng(7), step=0.3)
    pushed = S.evaluator(None).evaluate(zz)
    done = S.evaluator(None).evaluate(converged)
    share, free = settle_share(pushed, 1e-4)
    assert 0 < share < free < 0.6        # the pushes' neighbourhoods: spots
    stop = _stop_to_settle(10, 1e-4, 0.25)
    assert stop.internal_order
    assert not stop(9, pushed) and stop(10, pushed) and stop(50, pushed)
    assert not stop(10, done)                                  # converged already
    assert not _stop_to_settle(10, 1e-4, share / 2)(10, pushed)  # too many above tol
    assert not _stop_to_settle(10, 1e-12, 1.0)(10, pushed)       # all cells would be free


def test_the_cells_a_settling_would_free_are_retested_every_few_iterations(converged,
                                                                           monkeypatch):
    # the grown share builds the mesh's adjacency (a sixth to a third of an evaluation at
    # 472k cells): once it has failed it is not tried again at every iteration
    import sphcvt.grids.generate as gen
    import sphcvt.grids.relax as rx

    S = Sphere(1.0)
    zz, _ = _pushed(converged, np.random.default_rng(7), step=0.3)
    pushed = S.evaluator(None).evaluate(zz)
    calls = []
    monkeypatch.setattr(rx, "settle_share", lambda ev, tol: calls.append(1) or (0.1, 0.9))
    stop = gen._stop_to_settle(10, 1e-4, 0.25)
    assert not any(stop(it, pushed) for it in range(10, 10 + 3 * gen._SETTLE_RETEST))
    assert len(calls) == 3


def test_tight_tolerances_are_not_settled(small_refined, monkeypatch):
    import sphcvt.grids.generate as gen
    import sphcvt.grids.relax as rx
    from sphcvt.grids import generate_grid

    monkeypatch.setattr(gen, "SETTLE_AFTER", 2)
    monkeypatch.setattr(gen, "SETTLE_SHARE", 1.0)
    monkeypatch.setattr(rx, "SETTLE_MAX_SHARE", 1.0)
    g = generate_grid(small_refined, stop=StopRule(tol=1e-5, max_evals=3000), relax=False,
                      rng=2)
    assert "settle" not in g.report and g.report["converged"]


def test_nudge_mends_a_mesh_no_pass_improved(converged, monkeypatch):
    import sphcvt.grids.relax as rx

    S = Sphere(1.0)
    h = np.sqrt(S.evaluator(None).evaluate(converged).cell_areas).mean()
    d = np.cross(converged[10], [0.3, 0.5, 0.8])
    d /= np.linalg.norm(d)

    def pushed(step):
        zz = converged.copy()
        zz[10] += step * h * d
        zz[10] /= np.linalg.norm(zz[10])
        return zz

    monkeypatch.setattr(rx, "_patch_lloyd", lambda *a, **k: 1)   # passes change nothing
    # one triangle of ~90.8 deg: the nudge alone mends it, within the tolerance
    zz = pushed(0.45)
    tri = SphereVoronoi(zz).triangles
    assert obtuse_triangles(zz, tri).sum() == 1
    p, ev, rep = relax_spots(zz, None, surface=S, tol=1e-2)
    assert rep["kept"] and rep["nudged"] == 1 and rep["obtuse_after"] == 0
    assert not obtuse_triangles(p, SphereVoronoi(p).triangles).any()
    assert ev.r_rms <= 1e-2 and 0 < rep["nudge_max"] <= NUDGE_MAX_MOVE
    # far beyond NUDGE_MAX_DEGREES (~104 deg here): left as it was, with the reason
    zz = pushed(0.65)
    p, ev, rep = relax_spots(zz, None, surface=S, tol=1e-2)
    assert not rep["kept"] and rep["nudged"] == 0 and "no pass" in rep["reason"]
    assert np.array_equal(p, zz)


def test_a_closed_patch_gives_the_free_cells_the_same_lloyd_steps(converged):
    # the patch's Lloyd steps on the sphere run with closing points (the repair path); the
    # free cells' centroids are those of the open patch (its general diagram path), bitwise,
    # and the closing points keep three local spacings from every patch point
    from scipy.spatial import cKDTree

    from sphcvt.grids import relax

    rng = np.random.default_rng(5)
    z, _ = _pushed(converged, rng)
    S = Sphere(1.0)
    ev = S.evaluator(None).evaluate(z)
    adj = relax._adjacency(np.asarray(ev.triangulation.triangles), len(z))
    seeds = np.zeros(len(z), dtype=bool)
    seeds[[10, 500, 1000]] = True
    free = relax._grow(adj, seeds, 2)
    patch = relax._grow(adj, free, 3)
    g = relax.closing_points(z[patch])
    assert len(g) > 20
    d, j = cKDTree(z[patch]).query(g)
    nn = cKDTree(z[patch]).query(z[patch], k=2)[0][:, 1]
    assert np.all(d > relax.CLOSING_GAP * nn[j])
    closed, opened, made = _closed_and_open_lloyd(z, adj, free)
    assert len(made) == 1 and made[0].stats["repairs"] >= 4 and made[0].stats["core"] == 0
    assert np.abs(closed - z).max() > 1e-3   # the free generators moved
    np.testing.assert_array_equal(closed, opened)


def _closed_and_open_lloyd(z, adj, free):
    """Five patch Lloyd steps from ``z`` on the unit sphere closed (a plain Sphere) and open
    (a subclass, which is not closed), the closed run's evaluators (the first closed; a
    second one when the steps went on without the closing points)."""
    from sphcvt.grids import relax

    class OpenSphere(Sphere):   # the same sphere, not closed (only a plain Sphere is)
        pass

    S = Sphere(1.0)
    closed, opened = z.copy(), z.copy()
    made = []
    orig = S.evaluator

    def spy(rho, **kw):
        made.append(orig(rho, **kw))
        return made[-1]

    S.evaluator = spy
    try:
        relax._patch_lloyd(closed, adj, free, 3, 5, S, None, {})
    finally:
        del S.evaluator
    relax._patch_lloyd(opened, adj, free, 3, 5, OpenSphere(1.0), None, {})
    return closed, opened, made


def test_a_relaxed_mesh_above_the_tolerance_is_polished_back_within_it(converged, monkeypatch):
    # at a tight tolerance the fixed halos' mismatch can leave the relaxed mesh's r_rms just
    # above it (60-15 km at --tol 1e-5: 9.4e-6 -> 1.04e-5, its 4 obtuse triangles gone): a few
    # P-L-BFGS evaluations bring it back, kept when no kind of spot comes back; polish=0 keeps
    # the refusal.  Here the patch steps are followed by a small disturbance of the free
    # generators (so the relaxed r_rms exceeds the tolerance), and the optimizer's evaluation
    # says it had converged (r_rms 1e-7: the limit is the tolerance itself).
    import sphcvt.grids.relax as rx

    zz, _ = _pushed(converged, np.random.default_rng(3))
    S = Sphere(1.0)
    h = np.sqrt(4 * np.pi / len(zz))
    real = rx._patch_lloyd

    def disturbed(z, adj, free, *args):
        out = real(z, adj, free, *args)
        idx = np.flatnonzero(free)
        d = np.random.default_rng(len(idx)).standard_normal((len(idx), 3))
        z[idx] += 2e-3 * h * d
        z[idx] /= np.linalg.norm(z[idx], axis=1)[:, None]
        return out

    class Converged:   # the optimizer's evaluation, as if it had met the tolerance
        def __init__(self, ev):
            self._ev = ev
            self.r_rms = 1e-7

        def __getattr__(self, name):
            return getattr(self._ev, name)

    monkeypatch.setattr(rx, "_patch_lloyd", disturbed)
    tol = 1e-4
    fake = Converged(S.evaluator(None).evaluate(zz))
    q, ev0, rep0 = relax_spots(zz, None, surface=S, tol=tol, evaluation=fake, polish=0)
    assert not rep0["kept"] and "exceeded" in rep0["reason"] and rep0["obtuse_before"] > 0
    assert np.array_equal(q, zz)
    p, ev, rep = relax_spots(zz, None, surface=S, tol=tol, evaluation=fake)
    assert rep["kept"] and 1 <= rep["polish_evaluations"] <= rx.POLISH_EVALUATIONS + 1
    assert ev.r_rms <= tol and rep["obtuse_after"] == 0 and rep["short_edges_after"] == 0
    assert not obtuse_triangles(p, SphereVoronoi(p).triangles).any()   # independently
    assert S.evaluator(None).evaluate(p).r_rms == pytest.approx(ev.r_rms, rel=1e-9)


def test_closing_points_give_way_where_they_would_touch_a_free_cell():
    # on a set far from centroidal (random points) a closing point can become a Delaunay
    # neighbour of a free cell (a review found 8-22 such cells): the steps then go on without
    # them, so the closed patch's result is still the open patch's, bitwise
    from sphcvt.grids import relax

    gave_way = 0
    for seed in range(3):
        rng = np.random.default_rng(seed)
        z = rng.standard_normal((3000, 3))
        z /= np.linalg.norm(z, axis=1)[:, None]
        ev = Sphere(1.0).evaluator(None).evaluate(z)
        adj = relax._adjacency(np.asarray(ev.triangulation.triangles), len(z))
        seeds = np.zeros(len(z), dtype=bool)
        seeds[rng.choice(len(z), 12, replace=False)] = True
        free = relax._grow(adj, seeds, 3)
        closed, opened, made = _closed_and_open_lloyd(z, adj, free)
        np.testing.assert_array_equal(closed, opened)
        gave_way += len(made) > 1   # a second evaluator: the open patch's
    assert gave_way >= 1


def test_the_compiled_obtuse_test_is_the_angles_test(monkeypatch):
    # obtuse_triangles at 90 degrees is the sign of the tangents' dot product (compiled); it
    # is the largest-angle test of triangle_angles on random triangulations (half their
    # triangles obtuse), on a generator radius other than 1, int32 and strided triangles, and
    # on triangles built a hair either side of a right angle; other limits compare angles
    for seed in range(3):
        rng = np.random.default_rng(seed)
        z = rng.standard_normal((5000, 3)) * 7.0
        tri = SphereVoronoi(z, normalize=True).triangles
        u = z / np.linalg.norm(z, axis=1)[:, None]
        ang = triangle_angles(u[tri[:, 0]], u[tri[:, 1]], u[tri[:, 2]]).max(axis=1)
        got = obtuse_triangles(z, tri)
        assert 0.2 < got.mean() < 0.8
        np.testing.assert_array_equal(got, ang > np.pi / 2)
        np.testing.assert_array_equal(obtuse_triangles(z, tri.astype(np.int32)), got)
        wide = np.repeat(tri, 2, axis=1)[:, ::2]   # a non-contiguous view of the same rows
        np.testing.assert_array_equal(obtuse_triangles(z, wide), got)
        np.testing.assert_array_equal(obtuse_triangles(z, tri, max_angle=100.0),
                                      ang > np.radians(100.0))
    # corner C at angle 90 -+ 1e-4 degrees: A, B on the equator, C on the meridian between
    # them at the height g (found by bisection) that gives its angle
    pts, tris = [], []
    for k, delta in enumerate((-1e-4, 1e-4)):
        h = 0.05
        a = np.array([np.cos(h), np.sin(h), 0.0])
        b = np.array([np.cos(h), -np.sin(h), 0.0])
        # the spherical angle at C for a height g: found by bisection to 90 + delta degrees
        lo, hi = 1e-3, 0.2
        for _ in range(200):
            g = 0.5 * (lo + hi)
            c = np.array([np.cos(g), 0.0, np.sin(g)])
            if np.degrees(triangle_angles(c[None], a[None], b[None])[0, 0]) > 90 + delta:
                lo = g
            else:
                hi = g
        pts += [a, b, c]
        tris.append([3 * k, 3 * k + 1, 3 * k + 2])
    got = obtuse_triangles(np.array(pts), np.array(tris))
    np.testing.assert_array_equal(got, [False, True])
    # the 90-degree test does not go through the angles at all (the compiled branch ran)
    import sphcvt.sphere.voronoi as voronoi

    def refuse(*args):
        raise AssertionError("triangle_angles called")

    monkeypatch.setattr(voronoi, "triangle_angles", refuse)
    np.testing.assert_array_equal(obtuse_triangles(np.array(pts), np.array(tris)),
                                  [False, True])
    assert obtuse_triangles(np.array(pts), np.empty((0, 3), dtype=int)).shape == (0,)
    assert obtuse_triangles(np.array(pts), []).shape == (0,)
    for bad, what in ((np.array([[0, 1, 6]]), "in \\[0, 6\\)"),
                      (np.array([[0, -1, 2]]), "in \\[0, 6\\)"),
                      (np.array([[0.0, 1.0, 2.0]]), "integer"),
                      (np.array([0, 1, 2]), "integer")):
        with pytest.raises(InputError, match=what):
            obtuse_triangles(np.array(pts), bad)


def test_closing_points_are_no_more_than_the_patch():
    # a patch of small cells (here ~70 of a 30,000-point Fibonacci set) is closed by at most
    # as many points as it has (a Fibonacci set at three of its spacings would be ~15x more),
    # still three local spacings from each, and its Lloyd steps stay the open patch's
    from scipy.spatial import cKDTree

    from sphcvt.grids import relax
    from sphcvt.sphere.pointsets import fibonacci

    z = fibonacci(30000)
    ev = Sphere(1.0).evaluator(None).evaluate(z)
    adj = relax._adjacency(np.asarray(ev.triangulation.triangles), len(z))
    seeds = np.zeros(len(z), dtype=bool)
    seeds[7000] = True
    free = relax._grow(adj, seeds, 1)
    patch = np.flatnonzero(relax._grow(adj, free, 3))
    g = relax.closing_points(z[patch])
    nn = cKDTree(z[patch]).query(z[patch], k=2)[0][:, 1]
    assert relax.CLOSING_MIN // 2 <= len(g) <= max(relax.CLOSING_MIN, len(patch))
    assert 4.0 / (relax.CLOSING_GAP * nn.max()) ** 2 > 10 * len(patch)   # the old count
    d, j = cKDTree(z[patch]).query(g)
    assert np.all(d > relax.CLOSING_GAP * nn[j])

    rng = np.random.default_rng(1)
    zz = z.copy()
    zz[7000] += 0.3 * np.sqrt(4 * np.pi / len(z)) * rng.standard_normal(3)
    zz[7000] /= np.linalg.norm(zz[7000])
    closed, opened, made = _closed_and_open_lloyd(zz, adj, free)
    assert len(made) == 1 and made[0].stats["repairs"] >= 4   # stayed closed
    assert np.abs(closed - zz).max() > 1e-5
    np.testing.assert_array_equal(closed, opened)


def test_a_small_patch_gets_at_least_the_fewest_closing_points():
    # a patch of 7 points (fewer than CLOSING_MIN) is closed from a Fibonacci set of
    # CLOSING_MIN points, those three local spacings from it kept
    from sphcvt.grids import relax
    from sphcvt.sphere.pointsets import fibonacci

    z = fibonacci(30000)
    near = np.argsort(z @ z[123])[-7:]
    g = relax.closing_points(z[near])
    assert relax.CLOSING_MIN - 2 <= len(g) <= relax.CLOSING_MIN
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, rtol=1e-14)


def test_the_obtuse_sign_test_and_the_angles_disagree_only_at_a_rounded_right_angle():
    # the compiled test takes the sign of the dot product triangle_angles takes the arctangent
    # of (the same arithmetic, the same order): on triangles within 1e-11 rad of a right angle
    # at small edges (where the tangents lose digits) the two differ only where the angle
    # rounds to pi/2 itself
    rng = np.random.default_rng(0)
    m, h = 20000, 1.6e-4
    C = rng.standard_normal((m, 3))
    C /= np.linalg.norm(C, axis=1)[:, None]
    t1 = rng.standard_normal((m, 3))
    t1 -= np.sum(t1 * C, axis=1)[:, None] * C
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    t2 = np.cross(C, t1)
    e = rng.uniform(-1e-11, 1e-11, m)[:, None]
    A, B = C + h * t1, C + h * (np.cos(e) * t2 + np.sin(e) * t1)
    P = np.concatenate([C, A, B])
    P /= np.linalg.norm(P, axis=1)[:, None]
    tri = np.arange(3 * m).reshape(3, m).T
    u = P / np.linalg.norm(P, axis=1)[:, None]   # the unit vectors obtuse_triangles takes
    ang = triangle_angles(u[tri[:, 0]], u[tri[:, 1]], u[tri[:, 2]])
    sign = obtuse_triangles(P, tri)
    by_angle = ang.max(axis=1) > np.pi / 2
    assert 0.3 < sign.mean() < 0.7                     # both sides of the right angle
    differ = sign != by_angle
    assert np.all(ang[differ].max(axis=1) == np.pi / 2)
