"""Fault injection on long runs and exports (issue 17): ``kill -9`` at random moments, SIGINT.

For each command -- a checkpointed CCVT run (``ccvt``), a multilevel cascade (``multilevel``),
a grid export (``grid``: optimisation with a checkpoint, then the MPAS NetCDF export) and a
regional cut (``region``: read a global mesh, write the regional one) -- the harness

1. runs it once uninterrupted (the reference result and its wall time T);
2. ``--kills`` times: puts a *previous good output* under the final name (a valid file of
   the same kind, different content), starts the command, sends SIGKILL to its process
   group after a random delay in (0, 1.1 T) -- a third of the kills are aimed at the last
   20 % of the run, where the outputs are written -- and then checks that
   * the file under the final name is either byte-identical to the previous good one or a
     complete new one (equal to the reference), never truncated or half-written,
   * the checkpoint, if there is one, loads;
   then reruns the command (``--resume`` where it checkpoints) and checks that the result
   equals the uninterrupted run's (and that a resume without a checkpoint says it starts
   from the beginning);
3. ``--sigints`` times: SIGINT instead, checking exit code 130, a one-line message saying how
   to resume, and a checkpoint that loads.

Usage::

    python3 validation/fault_injection.py [--kills 50] [--sigints 5] [--only ccvt,grid]
                                          [--out data_out/fault_injection.json]

The JSON summary holds, per command: kills, outcomes (``previous_intact``, ``complete``,
``corrupt``), resumes equal to the reference, before-first-checkpoint restarts, leftover
temporary files, SIGINT outcomes, and every failure in words.  ``tests/test_faults.py``
runs a few kills of each command with the same code.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

#: the commands: arguments (``{out}``, ``{ck}``, ``{grid}`` filled in), output name, whether
#: it checkpoints (and so resumes), and the arguments of the *previous* output's run
COMMANDS = {
    "ccvt": dict(args=["ccvt", "-n", "4000", "--method", "lbfgs", "--seed", "1", "--tol", "0",
                       "--max-iter", "150", "--checkpoint", "{ck}", "--checkpoint-every", "5",
                       "--out", "{out}", "--quiet", "--no-progress"],
                 out="points.npy", resumable=True,
                 prev=["ccvt", "-n", "50", "--max-iter", "2", "--out", "{out}", "--quiet",
                       "--no-progress"]),
    "multilevel": dict(args=["ccvt", "-n", "6000", "--method", "multilevel", "--seed", "2",
                             "--tol", "1e-7", "--max-evals", "120", "--checkpoint", "{ck}",
                             "--checkpoint-every", "3", "--out", "{out}", "--quiet",
                             "--no-progress"],
                       out="points.npy", resumable=True,
                       prev=["ccvt", "-n", "50", "--max-iter", "2", "--out", "{out}",
                             "--quiet", "--no-progress"]),
    "grid": dict(args=["grid", "--resolution", "400km", "--max-evals", "60", "--tol", "1e-9",
                       "--checkpoint", "{ck}", "--checkpoint-every", "3", "--out", "{out}",
                       "--quiet", "--no-progress"],
                 out="grid.nc", resumable=True,
                 prev=["grid", "--resolution", "1500km", "--max-evals", "5", "--out", "{out}",
                       "--quiet", "--no-progress"]),
    "region": dict(args=["region", "{grid}", "--circle", "20,30,4000", "--layers", "7",
                         "--out", "{out}", "--quiet", "--no-progress"],
                   out="region.nc", resumable=False,
                   prev=["region", "{grid}", "--circle=-40,100,1500", "--out", "{out}",
                         "--quiet", "--no-progress"]),
}
#: the global mesh the regional cut reads (made once)
REGION_SOURCE = ["grid", "--resolution", "150km", "--max-evals", "30", "--out", "{out}",
                 "--quiet", "--no-progress"]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in env.get(
        "PYTHONPATH", "").split(os.pathsep) if p and Path(p).resolve() != ROOT])
    env.setdefault("NUMBA_NUM_THREADS", "1")
    return env


def _fill(args, **kw):
    return [a.format(**kw) for a in args]


def _sigint_as_in_a_terminal() -> None:
    """In the child: SIGINT back to its default disposition.  A harness started in the
    background by a non-interactive shell (``... &``) inherits SIGINT *ignored*, and so would
    every command it starts: Python then installs no Ctrl-C handler and the SIGINT trials would
    test nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _run(args, cwd, timeout=900):
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "sphcvt", *args], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=timeout)
    return proc, time.perf_counter() - t0


# ------------------------------------------------------------------------------ contents
def content(path: Path):
    """What a complete output holds, to compare runs: the array of a ``.npy``; of a NetCDF
    file every variable's values and the dimensions (attributes such as a creation time
    may differ between runs).  Raises on an unreadable (truncated, half-written) file."""
    if path.suffix == ".npy":
        return {"points": np.load(path, allow_pickle=False)}
    import netCDF4

    with netCDF4.Dataset(path) as ds:
        ds.set_auto_mask(False)
        out = {f"dim:{k}": len(d) for k, d in ds.dimensions.items()}
        for k, v in ds.variables.items():
            out[k] = np.asarray(v[:])
    # the classic-format size check of the readers (a truncated file reads as zeros)
    from sphcvt.grids.netcdf_guard import classic_layout

    layout = classic_layout(path) or {}
    if any(end > path.stat().st_size for end, _ in layout.values()):
        raise ValueError(f"{path.name} is truncated")
    return out


def same_content(a: dict, b: dict) -> bool:
    if set(a) != set(b):
        return False
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, np.ndarray):
            if x.shape != y.shape or x.dtype != y.dtype or not np.array_equal(
                    x, y, equal_nan=x.dtype.kind == "f"):
                return False
        elif x != y:
            return False
    return True


def _checkpoint_loads(path: Path) -> bool:
    from sphcvt.optimize.checkpoint import load_checkpoint

    try:
        load_checkpoint(path)
        return True
    except Exception:  # noqa: BLE001 - any failure is the finding
        return False


def _temporaries(folder: Path) -> list[str]:
    """Hidden files in a kill's folder: temporaries of the atomic writes (``.tmp``, ``.nc``,
    ``.png``: the folder holds nothing else hidden)."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# ------------------------------------------------------------------------------ harness
class Harness:
    """The reference run and the previous output of one command, in ``workdir``."""

    def __init__(self, name: str, workdir: Path, *, seed: int = 0, spec: dict | None = None,
                 source: list[str] | None = None, repeats: int = 2,
                 prev_bytes: bytes | None = None, grid_file: Path | None = None) -> None:
        self.name = name
        self.spec = COMMANDS[name] if spec is None else spec
        self.work = Path(workdir) / name
        self.work.mkdir(parents=True, exist_ok=True)
        self.rng = np.random.default_rng(seed)
        self.grid = None
        if name == "region":
            self.grid = Path(grid_file) if grid_file else self.work / "global.nc"
            if not self.grid.exists():
                proc, _ = _run(_fill(source or REGION_SOURCE, out=self.grid), self.work)
                if proc.returncode not in (0, 3):
                    raise RuntimeError(f"global mesh: {proc.stderr[-2000:]}")
        ref = self.work / "ref"
        ref.mkdir(exist_ok=True)
        out = ref / self.spec["out"]
        runs = []
        for _ in range(repeats):  # the first run may compile (numba's cache): time the last
            for p in ref.iterdir():
                p.unlink()
            proc, seconds = _run(self.args(ref), ref)
            if proc.returncode not in (0, 3) or not out.exists():
                raise RuntimeError(f"{name} reference run failed ({proc.returncode}): "
                                   f"{proc.stderr[-2000:]}")
            runs.append(content(out))
        self.seconds = seconds
        if not all(same_content(runs[0], r) for r in runs[1:]):
            raise RuntimeError(f"{name}: two uninterrupted runs differ (not reproducible)")
        self.reference = runs[0]
        if prev_bytes is not None:  # any bytes will do to see whether they survive
            self.prev_bytes = prev_bytes
            return
        prev = self.work / "prev"
        prev.mkdir(exist_ok=True)
        self.prev_file = prev / self.spec["out"]
        proc, _ = _run(_fill(self.spec["prev"], out=self.prev_file, grid=self.grid), prev)
        if proc.returncode not in (0, 3) or not self.prev_file.exists():
            raise RuntimeError(f"{name} previous output: {proc.stderr[-2000:]}")
        self.prev_bytes = self.prev_file.read_bytes()

    def args(self, folder: Path, *, resume: bool = False) -> list[str]:
        a = _fill(self.spec["args"], out=folder / self.spec["out"], ck=folder / "ck.npz",
                  grid=self.grid)
        return a + (["--resume"] if resume else [])

    def _start(self, folder: Path):
        return subprocess.Popen([sys.executable, "-m", "sphcvt", *self.args(folder)],
                                cwd=folder, env=_env(), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True, start_new_session=True,
                                preexec_fn=_sigint_as_in_a_terminal)

    def _delay(self) -> float:
        T = self.seconds
        if self.rng.random() < 1 / 3:  # aimed at the end, where the outputs are written
            return float(self.rng.uniform(0.8, 1.1) * T)
        return float(self.rng.uniform(0.02, 1.1) * T)

    def kill_once(self, k: int, *, fraction: float | None = None) -> dict:
        """One kill -9 (after ``fraction`` of the reference time, default random) and the
        rerun; a record of what was found."""
        folder = self.work / f"kill{k:03d}"
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()
        out = folder / self.spec["out"]
        out.write_bytes(self.prev_bytes)
        delay = self._delay() if fraction is None else fraction * self.seconds
        proc = self._start(folder)
        try:
            proc.wait(timeout=delay)
            finished = True
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            finished = False
        rec = {"kill": k, "delay_s": round(delay, 3), "finished_before_kill": finished,
               "failures": []}
        data = out.read_bytes() if out.exists() else None
        if data == self.prev_bytes:
            rec["after_kill"] = "previous_intact"
        else:
            try:
                rec["after_kill"] = ("complete" if data is not None
                                     and same_content(content(out), self.reference)
                                     else "corrupt")
            except Exception as exc:  # noqa: BLE001
                rec["after_kill"] = "corrupt"
                rec["failures"].append(f"unreadable output after the kill: {exc}")
            if rec["after_kill"] == "corrupt" and not rec["failures"]:
                rec["failures"].append("the output is neither the previous one nor complete")
        ck = folder / "ck.npz"
        rec["checkpoint"] = ck.exists()
        if ck.exists() and not _checkpoint_loads(ck):
            rec["failures"].append("the checkpoint left by the kill does not load")
        # a kill -9 between creating a temporary and renaming it leaves the temporary (no
        # process can clean up after SIGKILL); the next write of that file removes it
        rec["left_by_kill"] = _temporaries(folder)
        # the rerun: --resume where the command checkpoints
        resume = self.spec["resumable"]
        proc, _ = _run(self.args(folder, resume=resume), folder)
        rec["rerun_exit"] = proc.returncode
        if proc.returncode not in (0, 3):
            rec["failures"].append(f"rerun exit {proc.returncode}: {proc.stderr[-500:]}")
        else:
            try:
                rec["rerun_equal"] = same_content(content(out), self.reference)
            except Exception as exc:  # noqa: BLE001
                rec["rerun_equal"] = False
                rec["failures"].append(f"rerun output unreadable: {exc}")
            if not rec["rerun_equal"]:
                rec["failures"].append("the resumed result differs from the uninterrupted run")
            if resume and not rec["checkpoint"] and self.name != "grid":
                rec["restart_said"] = "starting from the beginning" in proc.stderr
                if not rec["restart_said"]:
                    rec["failures"].append("--resume without a checkpoint did not say it "
                                           "starts from the beginning")
        rec["temporaries"] = _temporaries(folder)
        if rec["temporaries"]:
            rec["failures"].append(f"temporaries left after the rerun: {rec['temporaries']}")
        shutil.rmtree(folder, ignore_errors=True)
        return rec

    def sigint_once(self, k: int) -> dict:
        """SIGINT (Ctrl-C) mid-run: exit 130, one line saying how to resume, a checkpoint."""
        folder = self.work / f"int{k:03d}"
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()
        delay = float(self.rng.uniform(0.4, 0.8) * self.seconds)
        proc = self._start(folder)
        try:
            proc.wait(timeout=delay)
            rec = {"sigint": k, "delay_s": round(delay, 3), "finished_before": True,
                   "failures": []}
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                _, err = proc.communicate(timeout=120)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                _, err = proc.communicate()
                err += "\n(no exit within 120 s of SIGINT)"
            rec = {"sigint": k, "delay_s": round(delay, 3), "finished_before": False,
                   "exit": proc.returncode, "failures": []}
            lines = [ln for ln in err.splitlines() if ln.strip()]
            # 130; or killed by SIGINT itself (-2, a shell's 130) when it came while the
            # interpreter was already shutting down, after every output was written
            if proc.returncode not in (130, -signal.SIGINT):
                rec["failures"].append(f"exit {proc.returncode} after SIGINT: {err[-300:]}")
            elif proc.returncode == 130 and self.spec["resumable"]:
                text = " ".join(lines)
                finished = "had finished" in text  # swallowed inside a library; outputs done
                before = "before the first checkpoint" in text
                if len(lines) != 1:
                    rec["failures"].append(f"SIGINT message is not one line: {lines}")
                elif not (finished or before):
                    ck = folder / "ck.npz"
                    if not (ck.exists() and _checkpoint_loads(ck)):
                        rec["failures"].append("no loadable checkpoint after SIGINT")
                    if "--resume" not in lines[0]:
                        rec["failures"].append(f"SIGINT message does not name --resume: "
                                               f"{lines}")
        if proc.returncode is None:
            proc.wait()
        shutil.rmtree(folder, ignore_errors=True)
        return rec


def summarise(name: str, h: Harness, kills: list[dict], ints: list[dict]) -> dict:
    outcomes = {}
    for r in kills:
        outcomes[r["after_kill"]] = outcomes.get(r["after_kill"], 0) + 1
    return {
        "command": "sphcvt " + " ".join(h.args(Path("DIR"))),
        "reference_seconds": round(h.seconds, 2),
        "kills": len(kills),
        "killed_mid_run": sum(not r["finished_before_kill"] for r in kills),
        "after_kill": outcomes,
        "killed_before_first_checkpoint": sum(not r["checkpoint"] and not
                                              r["finished_before_kill"] for r in kills),
        "reruns_equal_to_uninterrupted": sum(bool(r.get("rerun_equal")) for r in kills),
        "leftover_temporaries": sum(len(r["temporaries"]) for r in kills),
        "temporaries_left_by_kills": sum(len(r.get("left_by_kill", [])) for r in kills),
        "sigints": len(ints),
        "sigints_mid_run": sum(not r["finished_before"] for r in ints),
        "results_lost": sum(r["after_kill"] == "corrupt" or not r.get("rerun_equal")
                            for r in kills),
        "failures": [f"kill {r['kill']} at {r['delay_s']} s: {f}" for r in kills
                     for f in r["failures"]] + [f"sigint {r['sigint']}: {f}" for r in ints
                                                for f in r["failures"]],
    }


def run_all(names, kills: int, sigints: int, workdir: Path, seed: int = 0,
            log=print) -> dict:
    out = {}
    for i, name in enumerate(names):
        h = Harness(name, workdir, seed=seed + i)
        log(f"{name}: reference {h.seconds:.1f} s")
        recs = []
        for k in range(kills):
            recs.append(h.kill_once(k))
            r = recs[-1]
            log(f"  kill {k:3d} at {r['delay_s']:6.2f} s: {r['after_kill']:16s} "
                f"ck={int(r['checkpoint'])} rerun_equal={r.get('rerun_equal')} "
                f"{'; '.join(r['failures'])}")
        ints = [h.sigint_once(k) for k in range(sigints)]
        out[name] = summarise(name, h, recs, ints)
        log(json.dumps({k: v for k, v in out[name].items() if k != "command"}))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kills", type=int, default=50)
    ap.add_argument("--sigints", type=int, default=5)
    ap.add_argument("--only", default=",".join(COMMANDS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "data_out" / "fault_injection.json"))
    ap.add_argument("--workdir", default=None)
    a = ap.parse_args(argv)
    names = [n for n in a.only.split(",") if n]
    unknown = set(names) - set(COMMANDS)
    if unknown:
        ap.error(f"--only: unknown commands {sorted(unknown)}")
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(a.workdir or tmp)
        res = run_all(names, a.kills, a.sigints, work, a.seed)
    summary = {"commands": res, "kills": sum(r["kills"] for r in res.values()),
               "sigints": sum(r["sigints"] for r in res.values()),
               "faults_injected": sum(r["kills"] + r["sigints"] for r in res.values()),
               "results_lost": sum(r["results_lost"] for r in res.values()),
               "failures": sum(len(r["failures"]) for r in res.values()),
               "seconds": round(time.time() - t0, 1)}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    from sphcvt._io import atomic_write_json

    atomic_write_json(a.out, summary)
    print(f"wrote {a.out}: {summary['faults_injected']} faults, "
          f"{summary['results_lost']} results lost, {summary['failures']} failures")
    return 0 if summary["failures"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
