"""Ctrl-C (SIGINT) on the real console script: prompt exit 130, the checkpoint written, a
one-line message saying how to resume, and a resume that continues the run."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

SPHCVT = [shutil.which("sphcvt")] if shutil.which("sphcvt") else [sys.executable, "-m", "sphcvt"]


def _interrupt(cmd, ck, cwd):
    """Start ``cmd``, wait for its first checkpoint (compilation done, the loop running), send
    SIGINT and return (seconds to exit, returncode, stderr)."""
    proc = subprocess.Popen(cmd, cwd=cwd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            text=True)
    t0 = time.time()
    while not os.path.exists(ck) and time.time() - t0 < 240 and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read()
    os.unlink(ck)  # the checkpoint we check below must be the one written on Ctrl-C
    time.sleep(0.5)
    t = time.time()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    return time.time() - t, proc.returncode, err


@pytest.mark.parametrize("method", ["lloyd", "plbfgs", "macqueen"])
def test_ccvt_ctrl_c(tmp_path, method):
    ck = tmp_path / "ck.npz"
    cmd = [*SPHCVT, "ccvt", "-n", "3000", "--method", method, "--tol", "0", "--max-evals",
           "100000", "--checkpoint", str(ck), "--checkpoint-seconds", "0.2", "--quiet",
           "--no-progress", "--out", str(tmp_path / "p.npy")]
    seconds, rc, err = _interrupt(cmd, ck, tmp_path)
    assert rc == 130, err
    assert seconds < 5.0  # the issue's ~2 s, with room for a loaded machine (a loop
    # that does not check the flag takes minutes)
    assert ck.exists()
    assert "interrupted after" in err and "--resume --checkpoint" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "p.npy").exists()  # nothing half-done under the final name
    # the checkpoint resumes: a capped continuation finishes and writes its output
    state = json.loads(bytes(np.load(ck)["__meta__"]).decode())["state"]
    done = int(state["evaluations"])
    cmd = cmd[:cmd.index("--max-evals") + 1] + [str(done + 3)] + cmd[cmd.index("--max-evals") + 2:]
    proc = subprocess.run([*cmd, "--resume"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr  # capped, so unconverged by design
    assert np.load(tmp_path / "p.npy").shape == (3000, 3)


def test_grid_ctrl_c(tmp_path):
    ck = tmp_path / "ck.npz"
    cmd = [*SPHCVT, "grid", "--resolution", "240km", "--out", str(tmp_path / "g.nc"),
           "--tol", "0", "--max-evals", "100000", "--method", "lloyd", "--checkpoint", str(ck),
           "--checkpoint-seconds", "0.2", "--no-progress", "--quiet"]
    seconds, rc, err = _interrupt(cmd, ck, tmp_path)
    assert rc == 130 and seconds < 5.0, err
    assert ck.exists() and "--resume --checkpoint" in err
    assert not (tmp_path / "g.nc").exists()


def test_no_checkpoint_says_nothing_was_saved(tmp_path):
    import select

    proc = subprocess.Popen([*SPHCVT, "ccvt", "-n", "3000", "--method", "lloyd", "--tol", "0",
                             "--max-evals", "100000", "--quiet", "--progress"],
                            cwd=tmp_path, stderr=subprocess.PIPE)
    import re

    # wait for the progress bar's first updates: the loop is running
    seen, t0 = b"", time.time()
    while not re.search(rb"[1-9][0-9]*it", seen) and time.time() - t0 < 240:
        ready, _, _ = select.select([proc.stderr], [], [], 1.0)
        if ready:
            seen += os.read(proc.stderr.fileno(), 4096)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    err = err.decode()
    assert proc.returncode == 130, err
    assert "no --checkpoint was given, so nothing was saved" in err
    assert "Traceback" not in err


def test_region_ctrl_c_is_never_exit_0(tmp_path):
    """netCDF4 swallows a KeyboardInterrupt raised inside its reads (the command then finishes):
    the CLI records every SIGINT and still exits 130, saying the outputs are complete."""
    grid = tmp_path / "g.nc"
    subprocess.run(SPHCVT + ["grid", "--resolution", "240km", "--out", str(grid), "--quiet"],
                   check=True, capture_output=True)
    out = tmp_path / "r.nc"
    signalled = 0
    for delay in np.linspace(0.1, 1.5, 15):
        if out.exists():
            out.unlink()
        proc = subprocess.Popen(SPHCVT + ["region", str(grid), "--circle", "40,-100,3000",
                                          "--out", str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        # finished, or its output already renamed into place (the process is ending: a signal
        # then may land after the interpreter stopped running handlers): nothing to check
        if proc.poll() is not None or out.exists():
            proc.communicate()
            continue
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode != 0, (delay, err)   # never exit 0 after a SIGINT
        if (proc.returncode not in (130, -signal.SIGINT) and "sphcvt region" not in err
                and "sphcvt" + os.sep not in err):
            # on a loaded machine the SIGINT can land during the interpreter's own start-up
            # (site, frozen imports: "KeyboardInterrupt", exit 1) before any sphcvt code runs
            continue
        signalled += 1
        # 130, or killed by SIGINT itself while the interpreter was already shutting down
        assert proc.returncode in (130, -signal.SIGINT), (delay, proc.returncode, err)
        if proc.returncode == 130:
            assert "interrupted" in err
    assert signalled >= 1


def test_error_an_interrupt_caused_is_an_interruption(monkeypatch, capsys):
    """A Ctrl-C inside an import raises numpy's ImportError with the KeyboardInterrupt not
    chained (seen in CI: a SIGINT 0.1 s into 'sphcvt region'): exit 130 and one line, no
    traceback."""
    import sphcvt.cli.check as check_cli
    from sphcvt.cli import main

    def interrupted_import(args):
        try:
            # raise_signal: to this thread, its handler run before it returns (os.kill let
            # the kernel hand it to another thread of a busy worker, numba's or BLAS's, and
            # the handler ran only after main() had looked: CI, stop 36)
            signal.raise_signal(signal.SIGINT)
            time.sleep(1)
        except KeyboardInterrupt:
            pass
        raise ImportError('PyCapsule_Import could not import module "datetime"')

    monkeypatch.setattr(check_cli, "run", interrupted_import)
    # Python's own handler, unblocked, as in a fresh command: main() records interrupts only
    # under the default handler, and an xdist worker that has run other files may hold
    # another one (CI, stop 36: the ImportError came out of main() twice)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    try:
        assert main(["check", "whatever.nc"]) == 130
    finally:
        signal.signal(signal.SIGINT, previous)
    err = capsys.readouterr().err
    assert "sphcvt check: interrupted" in err and "Traceback" not in err

    def plain_error(args):
        raise ImportError("a real import error")

    monkeypatch.setattr(check_cli, "run", plain_error)  # without an interrupt: raised as before
    with pytest.raises(ImportError, match="real"):
        main(["check", "whatever.nc"])
