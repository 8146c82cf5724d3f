"""The compiled kernels' threads: the same results bitwise for any thread count."""

import multiprocessing
import os

import numpy as np
import pytest

import sphcvt
from sphcvt import _threads
from sphcvt.errors import InputError

from conftest import assert_same_evaluation


@pytest.fixture
def small_parts(monkeypatch):
    """Split even small sets among threads, so the tests reach the parallel paths."""
    from sphcvt.tessellation import engine

    monkeypatch.setattr(_threads, "PARALLEL_MIN_ITEMS", 7)
    monkeypatch.setattr(_threads, "OWNER_SHIFT", 3)
    monkeypatch.setattr(engine, "PARALLEL_MIN_CELLS", 10)
    monkeypatch.setattr(engine, "PARALLEL_MIN_POINTS", 10)


def test_setting_and_environment(monkeypatch):
    monkeypatch.delenv(_threads.ENV, raising=False)
    default = sphcvt.get_num_threads()
    assert 1 <= default <= _threads.MAX_DEFAULT
    assert sphcvt.set_num_threads(3) is None
    assert sphcvt.get_num_threads() == 3
    assert sphcvt.set_num_threads(None) == 3
    monkeypatch.setenv(_threads.ENV, "2")
    assert sphcvt.get_num_threads() == 2
    with _threads.num_threads(1):
        assert sphcvt.get_num_threads() == 1
    assert sphcvt.get_num_threads() == 2
    for bad in (0, -1, 1.5, "two", True):
        with pytest.raises(InputError, match="n must be a whole number from 1 to"):
            sphcvt.set_num_threads(bad)
    monkeypatch.setenv(_threads.ENV, "zero")
    with pytest.raises(InputError, match="SPHCVT_NUM_THREADS"):
        sphcvt.get_num_threads()


def test_parts_raise_and_nest():
    def job(k, parts):
        if k == 1:
            raise ValueError("part 1 failed")
        return k

    with pytest.raises(ValueError, match="part 1 failed"):
        _threads.run_parts(job, 3)
    assert _threads.run_parts(lambda k, p: (k, p), 3) == [(0, 3), (1, 3), (2, 3)]

    # a part that splits again runs its own parts in its own thread
    def outer(k, parts):
        return (_threads.parts_here(), _threads.run_parts(lambda j, q: j * 10 + k, 2))

    assert _threads.run_parts(outer, 2) == [(1, [0, 10]), (1, [1, 11])]
    with _threads.num_threads(3):  # consecutive ranges, at most n // min_items of them
        assert _threads.run_ranges(lambda lo, hi: (lo, hi), 20, min_items=5) == [
            (0, 6), (6, 13), (13, 20)]
        assert _threads.run_ranges(lambda lo, hi: (lo, hi), 14, min_items=5) == [
            (0, 7), (7, 14)]
        assert _threads.run_ranges(lambda lo, hi: (lo, hi), 9, min_items=5) == [(0, 9)]


def _child(queue):
    queue.put(_threads.run_parts(lambda k, p: k, 2))


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork only")
def test_pool_survives_fork():
    _threads.run_parts(lambda k, p: k, 2)  # the parent's pool exists
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(queue,))
    proc.start()
    proc.join(60)
    assert proc.exitcode == 0
    assert queue.get(timeout=5) == [0, 1]


def _variable_width():
    from sphcvt.grids.resolution import refined_circle

    return refined_circle(30.0, 10.0, 3000.0, 150.0, 600.0)


@pytest.mark.parametrize("smooth", [0.0, 1e-3])
def test_evaluation_bitwise_for_any_thread_count(small_parts, smooth):
    from sphcvt.grids.generate import starting_points
    from sphcvt.grids.resolution import MPAS_EARTH_RADIUS
    from sphcvt.surfaces import Sphere

    w = _variable_width()
    X, _ = starting_points(w, 3000, rng=1)
    S = Sphere(MPAS_EARTH_RADIUS)
    rng = np.random.default_rng(2)
    q = S.project(X + 0.05 * S.spacing(len(X)) * rng.standard_normal(X.shape))
    results = []
    for threads in (1, 2, 3):
        with _threads.num_threads(threads):
            ev = S.evaluator(w.density(), degree=4, smooth=smooth)
            base = ev.evaluate(X)
            e = ev.evaluate(q, base=base)
            results.append((e, ev.stats["rough_fans"], ev.stats["repairs"]))
    e1, rough1, rep1 = results[0]
    assert rep1 == 1 and 0 < rough1 <= ev.stats["fans"]
    for e, rough, rep in results[1:]:
        assert_same_evaluation(e, e1)
        assert np.array_equal(e.kite_mass, e1.kite_mass)
        assert (rough, rep) == (rough1, rep1)


@pytest.mark.parametrize("smooth", [0.0, 1e-3])
def test_python_density_is_called_by_the_calling_thread(small_parts, smooth):
    """A density without a compiled evaluator is called by the calling thread only (it may
    not be thread-safe; numpy's error state is the caller's)."""
    import threading

    from sphcvt.sphere.pointsets import fibonacci
    from sphcvt.surfaces import Sphere

    calls = []

    def rho(x):
        calls.append((threading.get_ident(), len(x)))
        with np.errstate(over="raise"):
            return np.exp(2.0 * x[:, 2])

    X = fibonacci(3000)
    out = []
    for threads in (1, 2, 3):
        with _threads.num_threads(threads):
            ev = Sphere().evaluator(sphcvt.as_density(rho), degree=3, smooth=smooth)
            out.append(ev.evaluate(X))
    assert {who for who, _ in calls} == {threading.get_ident()}
    assert len(calls) > 3
    for e in out[1:]:
        assert e.energy == out[0].energy
        assert np.array_equal(e.gradient, out[0].gradient)
        assert np.array_equal(e.kite_mass, out[0].kite_mass)


def test_thread_settings_are_per_block_and_checked(monkeypatch):
    import threading

    monkeypatch.delenv(_threads.ENV, raising=False)
    seen = {}

    def other():
        with _threads.num_threads(4):
            seen["inner"] = sphcvt.get_num_threads()

    with _threads.num_threads(1):
        t = threading.Thread(target=other)
        t.start()
        t.join()
        assert sphcvt.get_num_threads() == 1  # the other thread's block is its own
    assert seen["inner"] == 4
    assert _threads._setting is None
    for bad in (float("inf"), float("nan"), _threads.MAX_THREADS + 1):
        with pytest.raises(InputError, match="from 1 to"):
            sphcvt.set_num_threads(bad)


def test_parts_when_no_thread_can_start(monkeypatch):
    """While the interpreter shuts down no pool takes work: every part runs here, once."""
    monkeypatch.setattr(_threads, "_submit", lambda workers, jobs: [])
    ran = []
    assert _threads.run_parts(lambda k, p: ran.append(k) or k, 3) == [0, 1, 2]
    assert ran == [0, 1, 2]


def test_concurrent_callers_and_a_growing_pool():
    """Callers in several threads, each asking for more parts than the last (the pool is
    replaced while others use it): every call gets all its parts' results."""
    import threading

    errors, results = [], {}

    def caller(i):
        try:
            for rep in range(30):
                parts = 2 + (i + rep) % 6
                out = _threads.run_parts(lambda k, p: (k, p), parts)
                assert out == [(k, parts) for k in range(parts)]
            results[i] = True
        except BaseException as exc:  # pragma: no cover - the failure reported below
            errors.append(repr(exc))

    threads = [threading.Thread(target=caller, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors and len(results) == 6


def test_geometry_kernels_bitwise(small_parts):
    from sphcvt.sphere.pointsets import fibonacci
    from sphcvt.sphere.repair import _orientation_ok
    from sphcvt.surfaces import Sphere
    from sphcvt.tessellation.engine import triangle_edges
    from sphcvt.tessellation.kernels import circumcentres

    u = fibonacci(1000)
    tr = Sphere().evaluator(None).evaluate(u).triangulation
    out = []
    for threads in (1, 2, 3):
        with _threads.num_threads(threads):
            v, ok = circumcentres(u, tr.triangles, 1e-12)
            e4 = triangle_edges(tr.triangles, tr.neighbors)
            out.append((v, ok, e4, _orientation_ok(u, tr.triangles),
                        _orientation_ok(u, tr.triangles[:, ::-1].copy())))
    v1, ok1, e41, o1, r1 = out[0]
    assert ok1 and o1 and not r1 and len(e41) == 3 * len(u) - 6
    for v, ok, e4, o, r in out[1:]:
        assert np.array_equal(v, v1) and ok == ok1 and np.array_equal(e4, e41)
        assert (o, r) == (o1, r1)


def test_vcycle_bitwise_for_any_thread_count(small_parts, monkeypatch):
    from sphcvt.optimize import preconditioners as pc
    from sphcvt.sphere.pointsets import fibonacci
    from sphcvt.surfaces import Sphere

    monkeypatch.setattr(pc, "_PARALLEL_MIN_ROWS", 5)
    column_sweeps = []
    real = pc._gs_column

    def counted(*args):
        column_sweeps.append(1)
        return real(*args)

    monkeypatch.setattr(pc, "_gs_column", counted)
    X = fibonacci(3000)
    ev = Sphere().evaluator(None).evaluate(X)
    g = np.random.default_rng(3).standard_normal(X.shape)
    out, sweeps = [], []
    for threads in (1, 2, 3):
        with _threads.num_threads(threads):
            pre = pc.LaplacianPreconditioner(ev.edges, ev.kite_mass, len(X),
                                             areas_mean=4 * np.pi / len(X), radius=1.0,
                                             solver="amg")
            column_sweeps.clear()
            out.append(pre.apply(X, g))
            sweeps.append(len(column_sweeps))
    assert np.abs(out[0]).max() > 0
    for y in out[1:]:
        assert np.array_equal(y, out[0])
    # a thread per column sweeps the columns apart; fewer threads sweep all three in one
    assert sweeps[0] == sweeps[1] == 0 and sweeps[2] > 0 and sweeps[2] % 3 == 0


def test_constant_density_evaluation_bitwise(small_parts):
    from sphcvt.surfaces import Sphere

    X = sphcvt.uniform_random(4000, np.random.default_rng(5))
    out = []
    for threads in (1, 2, 3):
        with _threads.num_threads(threads):
            ev = Sphere(2.0).evaluator(None)
            base = ev.evaluate(2.0 * X)
            out.append(ev.evaluate(Sphere(2.0).project(2.0 * X + 1e-4), base=base))
    for e in out[1:]:
        assert e.energy == out[0].energy
        assert np.array_equal(e.gradient, out[0].gradient)
        assert np.array_equal(e.areas, out[0].areas)
        assert np.array_equal(e.moments.first_moment, out[0].moments.first_moment)
    assert abs(out[0].areas.sum() - 16 * np.pi) < 1e-9


def test_a_thread_that_does_not_start_runs_no_part_twice(monkeypatch):
    """The pool queues a job before it starts the job's thread: when the start fails the
    caller runs that part, and the queued job, run later by another worker, must not."""
    import threading

    real_start = threading.Thread.start
    started = []

    def start(self):
        if self.name.startswith("sphcvt"):
            started.append(self.name)
            if len(started) == 2:
                raise RuntimeError("can't start new thread")
        return real_start(self)

    monkeypatch.setattr(_threads, "_pool", None)
    monkeypatch.setattr(_threads, "_pool_workers", 0)
    monkeypatch.setattr(threading.Thread, "start", start)
    lock = threading.Lock()
    calls = []

    def job(k, parts):
        with lock:
            calls.append(k)
        return k * k

    assert _threads.run_parts(job, 3) == [0, 1, 4]
    monkeypatch.setattr(threading.Thread, "start", real_start)
    assert _threads.run_parts(job, 3) == [0, 1, 4]   # the pool's live worker takes the rest
    import time

    time.sleep(0.2)  # a queued job a worker picks up late finds its part claimed
    assert sorted(calls) == [0, 0, 1, 1, 2, 2]


def test_cli_refuses_a_bad_thread_count_before_any_work(monkeypatch, tmp_path, capsys):
    from sphcvt.cli import main

    monkeypatch.setenv(_threads.ENV, "zero")
    out = tmp_path / "p.npy"
    assert main(["ccvt", "-n", "100", "--out", str(out)]) == 2
    assert "SPHCVT_NUM_THREADS must be a whole number" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("threads", [1, 3])
def test_every_node_areas_are_the_constant_closed_forms_bitwise(small_parts, threads):
    # with ρ at every node (smooth = 0) the cell areas come from the tiers' kernel, cell by
    # cell in edge order: bitwise the constant-density closed forms' compensated sums
    from sphcvt.grids.generate import starting_points
    from sphcvt.sphere.repair import Evaluator
    from sphcvt.tessellation.engine import sphere_constant_moments, sphere_moments, triangle_edges
    from sphcvt.tessellation.kernels import circumcentres
    from sphcvt.tessellation.triangle_rules import triangle_rule

    w = _variable_width()
    R = 6.371e6
    X, _ = starting_points(w, 2000, rng=3)
    u = np.ascontiguousarray(X / np.linalg.norm(X, axis=1)[:, None])
    tr = Evaluator(None)(u).triangulation
    v, ok = circumcentres(u, tr.triangles, 1e-14)
    e4 = triangle_edges(tr.triangles, tr.neighbors)
    area_closed, _ = sphere_constant_moments(u, v, e4, np.empty(len(e4)))
    with _threads.num_threads(threads):
        stats = {}
        area, mass, *_ = sphere_moments(u * R, u, v, e4, radius=R, density=w.density(),
                                        rule=triangle_rule(4), smooth=0.0, stats=stats)
    assert ok and stats["rough_fans"] == stats["fans"] == 2 * len(e4)  # every fan at the nodes
    assert np.array_equal(area, area_closed * (R * R))
    assert (mass > 0).all()
