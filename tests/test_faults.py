"""Faults on long runs and exports (issue 17): kill -9, a full disk, a read-only folder.

* ``kill -9`` (a few kills of ``validation/fault_injection.py``'s harness, which makes 50 per
  command): after each, the previous good output is intact or the new one complete, the
  checkpoint loads, and the rerun (``--resume``) reproduces the uninterrupted run exactly.
* Disk full -- a file-size limit (``ulimit -f``: RLIMIT_FSIZE, with SIGXFSZ ignored so the
  write fails with EFBIG as on a full disk): exit 2, one error line naming the output, the
  previous file there untouched, no temporary file left.
* A read-only output folder (as root: a read-only bind mount in a user namespace): exit 2
  before any work, naming the flag and the path.
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "validation"))
import fault_injection as fi  # noqa: E402

pytest.importorskip("netCDF4")

SMALL = {
    "ccvt": dict(fi.COMMANDS["ccvt"], args=[
        "ccvt", "-n", "800", "--method", "lbfgs", "--seed", "1", "--tol", "0", "--max-iter",
        "60", "--checkpoint", "{ck}", "--checkpoint-every", "4", "--out", "{out}", "--quiet",
        "--no-progress"]),
    "grid": dict(fi.COMMANDS["grid"], args=[
        "grid", "--resolution", "900km", "--max-evals", "30", "--tol", "1e-9", "--checkpoint",
        "{ck}", "--checkpoint-every", "3", "--out", "{out}", "--quiet", "--no-progress"]),
    "region": dict(fi.COMMANDS["region"], args=[
        "region", "{grid}", "--circle", "20,30,3000", "--out", "{out}", "--quiet",
        "--no-progress"]),
}


@pytest.mark.parametrize("name,fractions", [("ccvt", (0.7,)), ("grid", (0.8,)),
                                            ("region", (0.6,))])
def test_kill9_leaves_good_files_and_resume_reproduces(name, fractions, tmp_path):
    grid = None
    if name == "region":  # the global mesh, made in this process
        import _fuzz

        grid = _fuzz.write_small_mpas(tmp_path / "global.nc")
    h = fi.Harness(name, tmp_path, spec=SMALL[name], repeats=1, seed=3, grid_file=grid,
                   prev_bytes=b"a previous good output\n" * 50)
    for k, f in enumerate(fractions):
        rec = h.kill_once(k, fraction=f)
        assert not rec["failures"], rec
        assert rec["after_kill"] in ("previous_intact", "complete")
        assert rec["rerun_equal"], rec
        assert rec["temporaries"] == []


def test_harness_detects_a_truncated_output(tmp_path):
    """The harness's check can fail: a truncated output is neither intact nor complete."""
    good = tmp_path / "p.npy"
    np.save(good, np.arange(300.0).reshape(100, 3))
    ref = fi.content(good)
    data = good.read_bytes()
    good.write_bytes(data[: len(data) // 2])
    with pytest.raises(Exception):
        fi.same_content(fi.content(good), ref)


# ------------------------------------------------------------------------------ disk full
def _limited(limit: int):
    def pre():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a core dump
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return pre


def _sphcvt(args, cwd, **kw):
    return subprocess.run([sys.executable, "-m", "sphcvt", *args], cwd=cwd, env=fi._env(),
                          capture_output=True, text=True, timeout=600, **kw)


def _one_line(proc, cmd, path):
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and ": warning: " not in ln]
    assert len(lines) == 1 and lines[0].startswith(f"sphcvt {cmd}: error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    assert str(path) in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("what", ["points", "checkpoint", "mpas", "netcdf4"])
def test_disk_full_names_the_file_and_keeps_the_previous_one(what, tmp_path):
    prev = b"previous good output\n" * 10
    if what == "points":
        target = tmp_path / "p.npy"
        args = ["ccvt", "-n", "3000", "--max-iter", "1", "--method", "lloyd", "--out",
                str(target), "--quiet", "--no-progress"]
    elif what == "checkpoint":
        target = tmp_path / "ck.npz"
        args = ["ccvt", "-n", "3000", "--max-iter", "2", "--method", "lbfgs", "--checkpoint",
                str(target), "--checkpoint-every", "1", "--quiet", "--no-progress"]
    else:
        target = tmp_path / "g.nc"
        args = ["grid", "--resolution", "800km", "--max-evals", "3", "--out", str(target),
                "--quiet", "--no-progress"]
        if what == "netcdf4":
            args += ["--netcdf-format", "netcdf4"]
    if what == "checkpoint":
        # a checkpoint of an earlier run (--checkpoint refuses to write over other files)
        from sphcvt.optimize.checkpoint import save_checkpoint

        save_checkpoint(target, {"method": "lbfgs", "note": "earlier run"},
                        {"points": np.zeros((4, 3))})
        prev = target.read_bytes()
    target.write_bytes(prev)
    proc = _sphcvt(args, tmp_path, preexec_fn=_limited(20_000))
    line = _one_line(proc, args[0], target.name)
    assert "nothing written" in line and "kept" in line, line
    assert target.read_bytes() == prev  # nothing good overwritten
    assert not [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


# ------------------------------------------------------------------------------ read-only
def _read_only_runner(folder: Path):
    """A function running ``sphcvt ARGS`` with ``folder`` read-only, or None (skip)."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return lambda args: _sphcvt(args, folder.parent)
    unshare = shutil.which("unshare")
    if unshare is None:
        return None
    probe = subprocess.run([unshare, "-rm", "sh", "-c",
                            f"mount --bind -o ro '{folder}' '{folder}' && ! touch '{folder}/x'"],
                           capture_output=True, timeout=60)
    if probe.returncode != 0:
        return None

    def run(args):
        cmd = " ".join(["exec", f"'{sys.executable}'", "-m", "sphcvt"]
                       + [f"'{a}'" for a in args])
        return subprocess.run([unshare, "-rm", "sh", "-c",
                               f"mount --bind -o ro '{folder}' '{folder}' && {cmd}"],
                              cwd=folder.parent, env=fi._env(), capture_output=True,
                              text=True, timeout=600)
    return run


@pytest.mark.parametrize("cmd", ["ccvt", "grid", "region"])
def test_read_only_output_folder_is_refused_before_work(cmd, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    prev = ro / ("out.npy" if cmd == "ccvt" else "out.nc")
    prev.write_bytes(b"previous")
    if cmd == "region":
        import _fuzz

        _fuzz.write_small_mpas(tmp_path / "global.nc")
    runner = _read_only_runner(ro)
    if runner is None:
        pytest.skip("cannot make a read-only folder here (root without user namespaces)")
    args = {"ccvt": ["ccvt", "-n", "50000", "--max-iter", "500", "--out", str(prev)],
            "grid": ["grid", "--resolution", "30km", "--out", str(prev)],
            "region": ["region", str(tmp_path / "global.nc"), "--circle", "0,0,2000",
                       "--out", str(prev)]}[cmd]
    import time

    t0 = time.perf_counter()
    proc = runner(args + ["--quiet", "--no-progress"])
    line = _one_line(proc, cmd, prev)
    assert "--out" in line and "cannot be written" in line, line
    # refused before the long work (50000 generators, a 30 km grid take minutes)
    assert time.perf_counter() - t0 < 60
    assert prev.read_bytes() == b"previous"
