"""SCVT generation: starting sets, method choice, convergence, checkpoint and resume."""


import numpy as np
import pytest

from sphcvt.grids import generate_grid, polar_icosahedral, quasi_uniform, refined_circle
from sphcvt.grids.resolution import MPAS_EARTH_RADIUS
from sphcvt.grids.generate import GRID_METHOD, pick_method, starting_points
from sphcvt.optimize import StopRule, get_method

from _grids_helpers import R, small_grid


def test_polar_icosahedral_has_pole_vertices():
    p = polar_icosahedral(3, radius=R)
    assert len(p) == 642
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), R, rtol=1e-14)
    z = p[:, 2] / R
    assert z.max() == pytest.approx(1.0, abs=1e-14) and z.min() == pytest.approx(-1.0, abs=1e-14)


def test_starting_points_kinds():
    w = quasi_uniform(120.0)
    p, kind = starting_points(w, 40904)
    assert kind == "icosahedral-L6" and len(p) == 40962
    # no bisected icosahedron within 15 %: the geodesic grid of the nearest frequency
    # (nu = 45: 20,252), 12 pentagons (a Fibonacci start of 20,000 left hundreds of defects)
    p, kind = starting_points(w, 20000)
    assert kind == "icosahedral-nu45" and len(p) == 20252
    np.testing.assert_allclose(p[0], [0, 0, MPAS_EARTH_RADIUS], atol=1e-6)  # a pole vertex
    # a count the user fixed: exactly it, the geodesic grid only at its own counts
    p, kind = starting_points(w, 20000, exact=True)
    assert kind == "fibonacci" and len(p) == 20000
    p, kind = starting_points(w, 20252, exact=True)
    assert kind == "icosahedral-nu45" and len(p) == 20252
    p, kind = starting_points(w, 40962, exact=True)
    assert kind == "icosahedral-L6"
    r = refined_circle(0.0, 0.0, 1500.0, 100.0, 400.0)
    p, kind = starting_points(r, 3000, rng=0)
    assert kind == "density" and len(p) == 3000   # exactly n (1,387 for 1,400 asked before)
    for n in (7, 1400, 7999):
        assert len(starting_points(r, n, rng=n)[0]) == n
    # p ~ 1 almost everywhere: the slack adds nothing there, the candidates' surplus does
    # (19,998 for 20,000 before it; review)
    from sphcvt.grids.resolution import from_lonlat_grid

    lon, lat = np.linspace(-180, 180, 361), np.linspace(-90, 90, 181)
    LO, LA = np.meshgrid(lon, lat)
    flat = from_lonlat_grid(lon, lat, np.where(np.hypot(LO, LA) < 10, 1000.0, 100.0))
    for seed in (1, 2):   # 59,998 with seed 1 before
        assert len(starting_points(flat, 60000, rng=seed)[0]) == 60000
    # denser where the width is small: count within 1500 km of the centre vs the antipode
    cosd = p[:, 0] / R
    near = (cosd > np.cos(1500 / 6371.229)).sum()
    far = (cosd < -np.cos(1500 / 6371.229)).sum()
    assert near > 8 * far
    with pytest.raises(ValueError, match="kind"):
        starting_points(w, 100, kind="hex")


def test_pick_method():
    assert GRID_METHOD == "plbfgs"
    name, func = pick_method("auto")
    assert name == GRID_METHOD and func is get_method(GRID_METHOD)
    assert pick_method("lloyd") == ("lloyd", get_method("lloyd"))
    with pytest.raises(ValueError, match="method must be 'auto' or one of"):
        pick_method("simulated-annealing")
    with pytest.raises(TypeError, match="method must be a string"):
        pick_method(3)


def test_generation_lowers_the_residual():
    g = small_grid(2)
    rep = g.report
    assert rep["n_cells"] == 162 and rep["start"] == "icosahedral-L2"
    assert rep["method"] == "lloyd" and rep["evaluations"] == 4
    from sphcvt.sphere.energy import evaluate

    r0 = evaluate(polar_icosahedral(2, radius=R), None, radius=R).r_rms
    assert rep["r_rms"] < 0.5 * r0
    assert g.diagram.n_cells == 162


def test_refined_grid_follows_the_width():
    w = refined_circle(30.0, 60.0, 1200.0, 400.0, 1200.0)
    g = generate_grid(w, stop=StopRule(tol=1e-3, max_evals=25), rng=1)
    from sphcvt.grids import resolution_report

    rep = resolution_report(g.diagram, w)
    assert abs(g.report["n_cells"] / g.report["n_cells_estimated"] - 1) < 0.1
    assert abs(rep["ratio_achieved_to_target"]["median"] - 1) < 0.06
    assert rep["rms_relative_error"] < 0.12


@pytest.mark.parametrize("method", ["auto", "lloyd"])
def test_checkpoint_and_resume(tmp_path, method):
    w = quasi_uniform(1500.0)
    ck = tmp_path / "ck.npz"
    kw = dict(n_cells=300, start="fibonacci", method=method, rng=0, checkpoint=ck,
              checkpoint_every=2)
    full = generate_grid(w, stop=StopRule(tol=0.0, max_evals=8), **kw)
    part = generate_grid(w, stop=StopRule(tol=0.0, max_evals=4), **{**kw, "checkpoint":
                                                                     tmp_path / "ck2.npz"})
    assert (tmp_path / "ck2.npz").exists()
    resumed = generate_grid(w, stop=StopRule(tol=0.0, max_evals=8), resume=True,
                            **{**kw, "checkpoint": tmp_path / "ck2.npz"})
    assert resumed.report["iterations"] > part.report["iterations"]
    assert resumed.report["iterations"] == full.report["iterations"]
    # resuming continues the same run: it ends exactly where the uninterrupted run ends (Lloyd
    # from the stored points; the quasi-Newton methods restore their whole state)
    np.testing.assert_array_equal(resumed.points, full.points)


def test_resume_refuses_another_grid(tmp_path):
    ck = tmp_path / "ck.npz"
    generate_grid(quasi_uniform(1500.0), n_cells=200, start="fibonacci", method="lloyd",
                  stop=StopRule(tol=0.0, max_evals=2), checkpoint=ck, checkpoint_every=1)
    with pytest.raises(ValueError, match="another grid"):
        generate_grid(quasi_uniform(1000.0), n_cells=200, start="fibonacci", method="lloyd",
                      stop=StopRule(tol=0.0, max_evals=2), checkpoint=ck, resume=True)


def test_generate_rejects_bad_input():
    with pytest.raises(TypeError, match="CellWidth"):
        generate_grid(120.0)
    with pytest.raises(ValueError, match="checkpoint"):
        generate_grid(quasi_uniform(1500.0), resume=True)


def test_multilevel_cascade_uses_the_optimizers_policy():
    from sphcvt.optimize.multilevel import auto_levels

    # one cascade policy: the grid generator's depths are the optimizers' own
    assert [auto_levels(n, constant=False) for n in (5000, 40000, 70000, 300000)] == [0, 2, 2, 3]
    w = refined_circle(0.0, 0.0, 2000.0, 500.0, 1500.0)
    g = generate_grid(w, n_cells=2000, method="multilevel", stop=StopRule(tol=1e-3,
                                                                         max_evals=30))
    rep = g.report
    assert rep["method"].startswith("multilevel(1 levels")
    assert rep["n_cells"] == 2000 and rep["r_rms"] < 5e-3  # a count the user fixed, exactly
    assert len(g.points) == 2000


def test_multilevel_budget_spent_on_coarse_level_still_gives_fine_grid():
    w = refined_circle(0.0, 0.0, 2000.0, 500.0, 1500.0)
    g = generate_grid(w, n_cells=2000, method="multilevel", stop=StopRule(tol=1e-9,
                                                                         max_evals=3))
    assert g.report["n_cells"] == 2000
    assert not g.report["converged"] and g.report["evaluations"] <= 3


def test_an_estimated_count_keeps_the_cascades_count():
    """Without n_cells the count follows the width: the estimate, or the cascade's nearby
    icosahedral-like count (within 1 %)."""
    w = refined_circle(0.0, 0.0, 2000.0, 250.0, 750.0)
    g = generate_grid(w, stop=StopRule(tol=1e-3, max_evals=40), method="multilevel")
    est = g.report["n_cells_estimated"]
    assert abs(g.report["n_cells"] / est - 1) < 0.01


def test_resume_says_what_differs_and_checks_the_seed(tmp_path):
    # a resumed grid must be the run it continues: another seed, or another width, is named
    ck = tmp_path / "ck.npz"
    stop = StopRule(tol=1e-9, criterion="r_rms", max_evals=3)
    generate_grid(quasi_uniform(1500.0), stop=stop, rng=0, checkpoint=ck, relax=False)
    with pytest.raises(ValueError, match="another grid or method: seed 0, not 3"):
        generate_grid(quasi_uniform(1500.0), stop=stop, rng=3, checkpoint=ck, resume=True)
    with pytest.raises(ValueError, match="width_km 1500.0, not 1000.0"):
        generate_grid(quasi_uniform(1000.0), stop=stop, rng=0, checkpoint=ck, resume=True)


@pytest.mark.parametrize("text", ["[]", "null", "{", '{"n": null}', '{"n": "x"}', "\xff"])
def test_a_corrupt_sidecar_is_named(tmp_path, text):
    # valid JSON that is not an object was an AttributeError traceback, a truncated file a
    # bare JSON message
    ck = tmp_path / "ck.npz"
    stop = StopRule(tol=0.0, max_evals=2)
    generate_grid(quasi_uniform(1500.0), n_cells=200, start="fibonacci", method="lloyd",
                  stop=stop, checkpoint=ck, checkpoint_every=1)
    side = tmp_path / "ck.npz.grid.json"
    if text.startswith("{\"n\""):   # a real sidecar with n spoiled
        import json

        stored = json.loads(side.read_text())
        stored["n"] = json.loads(text)["n"]
        side.write_text(json.dumps(stored))
    else:
        side.write_bytes(text.encode("latin-1"))
    with pytest.raises(ValueError, match="ck.npz.grid.json"):
        generate_grid(quasi_uniform(1500.0), n_cells=200, start="fibonacci", method="lloyd",
                      stop=stop, checkpoint=ck, resume=True)


@pytest.mark.parametrize("nu", [1, 2, 3, 5, 7])
def test_geodesic_icosahedral_grid_has_twelve_pentagons(nu):
    from sphcvt.sphere.pointsets import geodesic_icosahedral
    from sphcvt.sphere.voronoi import SphereVoronoi

    x = geodesic_icosahedral(nu, radius=2.0)
    assert x.shape == (10 * nu * nu + 2, 3)
    np.testing.assert_allclose(np.linalg.norm(x, axis=1), 2.0, rtol=1e-15)
    sides = np.diff(SphereVoronoi(x, radius=2.0).cell_ptr)  # no duplicates, no gaps
    assert (sides == 5).sum() == 12 and (sides[sides != 5] == 6).all()


def test_quasi_uniform_grid_away_from_the_mpas_sizes_and_exact_counts():
    # 1,500 km asks for about 240 cells: the geodesic grid nu = 5 (252), no defects; -n N is
    # exactly N (the icosahedral 2562 came back for any N within 15 % of it)
    stop = StopRule(tol=1e-4, max_evals=300)
    w = quasi_uniform(1500.0)
    g = generate_grid(w, stop=stop)
    assert g.report["start"] == "icosahedral-nu5" and g.report["n_cells"] == 252
    sides = np.diff(g.diagram.cell_ptr)
    assert (sides == 5).sum() == 12 and (sides == 6).sum() == 240
    for n in (230, 252):
        assert generate_grid(w, n_cells=n, stop=stop).report["n_cells"] == n


def _resume_after_editing_the_sidecar(tmp_path, width, edit, **kw):
    """A 3-evaluation lloyd grid checkpointed every iteration, its sidecar edited by
    ``edit(stored)`` (after its checks), then resumed for 5 evaluations: the resumed grid."""
    import json

    ck = tmp_path / "ck.npz"
    generate_grid(width, method="lloyd", stop=StopRule(tol=0.0, max_evals=3), checkpoint=ck,
                  checkpoint_every=1, relax=False, **kw)
    side = tmp_path / "ck.npz.grid.json"
    stored = json.loads(side.read_text())
    edit(stored)
    side.write_text(json.dumps(stored))
    return generate_grid(width, method="lloyd", stop=StopRule(tol=0.0, max_evals=5),
                         checkpoint=ck, resume=True, relax=False)


def test_a_grid_checkpoint_resumes_at_its_stored_count(tmp_path):
    # a sidecar says start "auto": what "auto" picks changed (Fibonacci 262 -> geodesic 252
    # at 1,500 km), and the resume was refused as "another problem"; it restarts from the
    # stored count exactly
    def auto(stored):
        assert stored["n_started"] == 262
        stored["start"] = "auto"

    g = _resume_after_editing_the_sidecar(tmp_path, quasi_uniform(1500.0), auto, n_cells=262)
    assert g.report["n_cells"] == 262


def test_a_sidecar_with_the_estimate_for_its_count_resumes_at_the_started_count(tmp_path):
    # sidecars written before the start's own count was recorded hold the estimate (696 for
    # the icosahedral 642 at 920 km): the resume takes the optimizer checkpoint's count (found
    # by the kill -9 harness)
    def legacy(stored):
        assert stored["n"] == 696 and stored["n_started"] == 642
        del stored["n_started"]   # as written before the start's own count was recorded

    g = _resume_after_editing_the_sidecar(tmp_path, quasi_uniform(920.0), legacy)
    assert g.report["n_cells"] == 642


def test_a_stale_checkpoint_under_a_new_sidecar_is_refused_and_given_starts_resume(tmp_path):
    # a fresh run rewrites the sidecar; killed before its first save, the old checkpoint is
    # left under it: the resume must not continue the old run (300 cells for the 400 asked)
    import shutil

    ck = tmp_path / "ck.npz"
    stop = StopRule(tol=0.0, max_evals=3)
    generate_grid(quasi_uniform(1500.0), n_cells=300, method="lloyd", stop=stop,
                  checkpoint=ck, checkpoint_every=1, relax=False)
    old = tmp_path / "old.npz"
    shutil.copy(ck, old)
    generate_grid(quasi_uniform(1500.0), n_cells=400, method="lloyd", stop=stop,
                  checkpoint=ck, checkpoint_every=1, relax=False)
    shutil.copy(old, ck)   # as if the second run had been killed before its first save
    with pytest.raises(ValueError, match="n = 300 in the file, 400 now"):
        generate_grid(quasi_uniform(1500.0), n_cells=400, method="lloyd", stop=stop,
                      checkpoint=ck, resume=True, relax=False)
    # -n is compared on resume too
    with pytest.raises(ValueError, match="cells 400, not 500"):
        generate_grid(quasi_uniform(1500.0), n_cells=500, method="lloyd", stop=stop,
                      checkpoint=ck, resume=True, relax=False)
    # a run from given points resumes (the sidecar's start "given" was passed on as a kind)
    from sphcvt.sphere.pointsets import fibonacci

    ck2 = tmp_path / "given.npz"
    z = fibonacci(260, radius=MPAS_EARTH_RADIUS)
    generate_grid(quasi_uniform(1500.0), start=z, method="lloyd", stop=stop, checkpoint=ck2,
                  checkpoint_every=1, relax=False)
    g = generate_grid(quasi_uniform(1500.0), method="lloyd", checkpoint=ck2, resume=True,
                      stop=StopRule(tol=0.0, max_evals=5), relax=False)
    assert g.report["n_cells"] == 260
