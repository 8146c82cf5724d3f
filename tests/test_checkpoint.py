"""Checkpoint every k iterations, resume = an uninterrupted run; atomic writes."""

import os

import numpy as np
import pytest

from sphcvt.errors import InputError
from sphcvt.optimize import StopRule, run
from sphcvt.optimize.checkpoint import load_checkpoint, save_checkpoint


class Killed(Exception):
    pass


def _kill_at(iteration):
    def callback(it, ev):
        if it == iteration:
            raise Killed
    return callback


CASES = [
    ("lbfgs", {}, 27),
    ("plbfgs", {}, 27),
    ("plbfgs", {"solver": "splu", "update_every": 4}, 27),
    ("plbfgs", {"preconditioner": "hessian", "update_every": 5}, 27),
    ("pnlcg", {}, 21),
    ("anderson", {"memory": 4}, 27),
    ("multilevel", {"levels": 1, "coarse_tol": 1e-3}, 10),  # killed on the fine level
    ("multilevel", {"levels": 1, "coarse_tol": 1e-3, "optimizer": "pnlcg"}, 10),
    ("lloyd", {}, 27),
    ("macqueen", {}, 27),
    ("plloyd", {"q": 20000}, 27),
    ("multilevel", {"levels": 1, "coarse_tol": 1e-3, "optimizer": "macqueen"}, 10),
    ("multilevel", {"levels": 1, "coarse_tol": 1e-3, "optimizer": "lloyd"}, 10),
]


@pytest.mark.parametrize("method,kw,kill", CASES)
def test_resume_equals_uninterrupted_run(tmp_path, method, kw, kill):
    stop = StopRule(tol=1e-9, max_evals=70)
    full = run(method, 642, None, stop=stop, rng=5, **kw)
    path = tmp_path / "run.npz"
    with pytest.raises(Killed):
        run(method, 642, None, stop=stop, rng=5, checkpoint=path, checkpoint_every=4,
            callback=_kill_at(kill), **kw)
    assert path.exists()
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]
    resumed = run(method, 642, None, stop=stop, rng=5, checkpoint=path, checkpoint_every=4,
                  resume=True, **kw)
    np.testing.assert_array_equal(resumed.points, full.points)
    assert resumed.energy == full.energy
    assert resumed.iterations == full.iterations
    assert resumed.evaluations == full.evaluations
    np.testing.assert_array_equal(resumed.energy_history, full.energy_history)
    np.testing.assert_array_equal(resumed.residual_history, full.residual_history)


def test_checkpoint_interval(tmp_path):
    path = tmp_path / "c.npz"
    res = run("lbfgs", 162, None, stop=StopRule(tol=0, max_evals=40, max_iter=10), rng=1,
              checkpoint=path, checkpoint_every=3)
    # iterations 3, 6, 9, and the last one (10): the run stopped at its cap, unconverged,
    # so that raising the cap and resuming goes on from where it ended
    assert res.info["checkpoints"] == 4
    meta, arrays = load_checkpoint(path)
    assert meta["state"]["iterations"] == 10
    assert arrays["points"].shape == (162, 3)
    assert meta["signature"]["n"] == 162


def test_resume_refuses_another_problem(tmp_path):
    path = tmp_path / "c.npz"
    run("lbfgs", 162, None, stop=StopRule(tol=0, max_evals=20), checkpoint=path,
        checkpoint_every=2)
    with pytest.raises(InputError, match="memory"):
        run("lbfgs", 162, None, stop=StopRule(tol=0, max_evals=20), checkpoint=path,
            resume=True, memory=3)
    with pytest.raises(InputError, match="method"):
        run("pnlcg", 162, None, checkpoint=path, resume=True)
    with pytest.raises(InputError, match="density"):
        run("lbfgs", 162, "exp6z2", checkpoint=path, resume=True)
    with pytest.raises(FileNotFoundError):
        run("lbfgs", 162, None, checkpoint=tmp_path / "none.npz", resume=True)


@pytest.mark.parametrize("method", ["lloyd", "plbfgs", "multilevel"])
def test_resume_refuses_another_integer_seed(tmp_path, method):
    # the saved random state would continue as if the first seed had been given
    path = tmp_path / "c.npz"
    stop = StopRule(tol=0, max_evals=6)
    run(method, 400, "exp6z2", stop=stop, checkpoint=path, checkpoint_every=1, rng=3)
    with pytest.raises(InputError, match="rng: .*seed 3, not 4"):
        run(method, 400, "exp6z2", stop=stop, checkpoint=path, resume=True, rng=4)
    more = StopRule(tol=0, max_evals=9)
    a = run(method, 400, "exp6z2", stop=more, checkpoint=path, resume=True, rng=3)
    assert a.evaluations == 9   # the same seed goes on from the sixth evaluation
    # a Generator has no seed to compare: it resumes the saved state, as before
    b = run(method, 400, "exp6z2", stop=StopRule(tol=0, max_evals=11), checkpoint=path,
            resume=True, rng=np.random.default_rng(4))
    assert b.evaluations == 11


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "c.npz"
    save_checkpoint(path, {"a": 1}, {"x": np.arange(3)})

    def broken(fh, **arrays):
        fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken)
    with pytest.raises(OSError):
        save_checkpoint(path, {"a": 2}, {"x": np.arange(5)})
    monkeypatch.undo()
    meta, arrays = load_checkpoint(path)
    assert meta["a"] == 1 and len(arrays["x"]) == 3
    assert os.listdir(tmp_path) == ["c.npz"]


def test_not_a_checkpoint(tmp_path):
    p = tmp_path / "junk.npz"
    p.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a sphcvt checkpoint"):
        load_checkpoint(p)


def test_cli_checkpoint_and_resume(tmp_path):
    from sphcvt.cli import main

    ck = tmp_path / "ck.npz"
    common = ["ccvt", "--n", "642", "--method", "lbfgs", "--tol", "1e-9", "--seed", "2",
              "--checkpoint", str(ck), "--checkpoint-every", "5", "--quiet", "--no-progress"]
    full = tmp_path / "full.npy"
    assert main(["ccvt", "--n", "642", "--method", "lbfgs", "--tol", "1e-9", "--seed", "2",
                 "--max-evals", "40", "--quiet", "--no-progress", "--out", str(full)]) == 3
    assert main(common + ["--max-evals", "22"]) == 3  # a run cut short by its budget (status 3)
    assert ck.exists()
    out = tmp_path / "resumed.npy"
    assert main(common + ["--max-evals", "40", "--resume", "--out", str(out)]) == 3
    np.testing.assert_array_equal(np.load(out), np.load(full))
    # another problem in the same file is refused; --resume needs --checkpoint
    assert main(["ccvt", "--n", "50", "--method", "lbfgs", "--checkpoint", str(ck),
                 "--resume", "--quiet"]) == 2
    assert main(["ccvt", "--n", "50", "--method", "lbfgs", "--resume"]) == 2


def _interrupt_at(iteration):
    def callback(it, ev):
        if it == iteration:
            raise KeyboardInterrupt
    return callback


@pytest.mark.parametrize("method,kw", [("lbfgs", {}), ("lloyd", {}), ("macqueen", {}),
                                       ("multilevel", {"levels": 1, "coarse_tol": 1e-3})])
def test_ctrl_c_writes_a_checkpoint_and_resumes_exactly(tmp_path, method, kw):
    from sphcvt.errors import Interrupted

    stop = StopRule(tol=1e-9, max_evals=40)
    full = run(method, 162, None, stop=stop, rng=4, **kw)
    path = tmp_path / "ck.npz"
    # checkpoint_every is large: the only checkpoint is the one written on the interrupt
    with pytest.raises(Interrupted) as info:
        run(method, 162, None, stop=stop, rng=4, checkpoint=path, checkpoint_every=1000,
            callback=_interrupt_at(7), **kw)
    assert isinstance(info.value, KeyboardInterrupt)
    assert info.value.checkpoint == str(path) and path.exists()
    assert "resume" in str(info.value)
    resumed = run(method, 162, None, stop=stop, rng=4, checkpoint=path,
                  checkpoint_every=1000, resume=True, **kw)
    np.testing.assert_array_equal(resumed.points, full.points)
    assert resumed.evaluations == full.evaluations
    np.testing.assert_array_equal(resumed.residual_history, full.residual_history)


def test_interrupt_without_checkpoint_says_so():
    from sphcvt.errors import Interrupted

    with pytest.raises(Interrupted, match="no checkpoint was asked for") as info:
        run("lloyd", 50, None, callback=_interrupt_at(2))
    assert info.value.checkpoint is None and info.value.iterations >= 1


def test_checkpoints_by_wall_clock(tmp_path):
    path = tmp_path / "c.npz"
    res = run("lbfgs", 162, None, stop=StopRule(tol=0, max_evals=40, max_iter=6), rng=1,
              checkpoint=path, checkpoint_every=1000, checkpoint_seconds=1e-9)
    assert res.info["checkpoints"] == 6  # every iteration: the clock is always due
    res = run("lbfgs", 162, None, stop=StopRule(tol=0, max_evals=40, max_iter=6), rng=1,
              checkpoint=tmp_path / "d.npz", checkpoint_every=1000, checkpoint_seconds=3600)
    assert res.info["checkpoints"] == 1  # none due: only the final, unconverged state
    with pytest.raises(ValueError, match="checkpoint_seconds"):
        run("lbfgs", 162, None, checkpoint=path, checkpoint_seconds=0)


def test_a_temporary_left_by_a_killed_writer_is_removed_by_the_next_write(tmp_path):
    """kill -9 between creating a temporary and renaming it leaves the temporary; the next
    atomic write of the same file removes it (its writer is gone), and leaves alone those of
    live writers and of other files."""
    import subprocess
    import sys

    from sphcvt._io import _HOST, atomic_write_bytes

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    pid = int(dead.stdout)
    target = tmp_path / "ck.npz"
    stale = tmp_path / f".ck.npz.{_HOST}.{pid}.abc123.tmp"
    live = tmp_path / f".ck.npz.{_HOST}.{os.getpid()}.def456.tmp"
    other = tmp_path / f".other.npz.{_HOST}.{pid}.abc123.tmp"
    for p in (stale, live, other):
        p.write_bytes(b"half a file")
    atomic_write_bytes(target, b"whole file")
    assert target.read_bytes() == b"whole file"
    assert not stale.exists()
    assert live.exists() and other.exists()


def test_a_run_stopped_at_its_cap_resumes_where_it_ended(tmp_path):
    # no checkpoint was due (every 1000 iterations), yet the capped run leaves its last state:
    # raising the cap and resuming equals one run with the higher cap
    path = tmp_path / "c.npz"
    short = run("lbfgs", 162, None, stop=StopRule(tol=0, max_evals=100, max_iter=5), rng=1,
                checkpoint=path, checkpoint_every=1000)
    assert not short.converged and load_checkpoint(path)[0]["state"]["iterations"] == 5
    resumed = run("lbfgs", 162, None, stop=StopRule(tol=0, max_evals=100, max_iter=12), rng=1,
                  checkpoint=path, checkpoint_every=1000, resume=True)
    full = run("lbfgs", 162, None, stop=StopRule(tol=0, max_evals=100, max_iter=12), rng=1)
    assert resumed.iterations == full.iterations == 12
    np.testing.assert_array_equal(resumed.points, full.points)
    # a converged run writes nothing extra
    done = run("lbfgs", 162, None, stop=StopRule(tol=1e-3, max_evals=500), rng=1,
               checkpoint=tmp_path / "d.npz", checkpoint_every=1000)
    assert done.converged and done.info["checkpoints"] == 0


@pytest.mark.parametrize("edit", ["nbr_range", "tri_range", "nbr_swapped", "tri_shape"])
def test_a_corrupt_saved_triangulation_is_refused_not_walked(tmp_path, edit):
    # compiled code walks the saved triangulation: out-of-range indices crashed the process
    path = tmp_path / "c.npz"
    stop = StopRule(tol=0, max_evals=5)
    run("lbfgs", 300, None, stop=stop, checkpoint=path, checkpoint_every=1)
    meta, arrays = load_checkpoint(path)
    tri, nbr = arrays["tri"].copy(), arrays["nbr"].copy()
    if edit == "nbr_range":
        nbr[0, 0] = 10**7
    elif edit == "tri_range":
        tri += 10**6
    elif edit == "nbr_swapped":
        nbr[[0, 1]] = nbr[[1, 0]]
    else:
        tri = tri[:-2]
    save_checkpoint(path, meta, {**arrays, "tri": tri, "nbr": nbr})
    with pytest.raises(InputError, match="corrupt"):
        run("lbfgs", 300, None, stop=StopRule(tol=0, max_evals=8), checkpoint=path,
            resume=True)
