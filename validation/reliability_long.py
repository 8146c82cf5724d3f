"""The long profile of the reliability suite (issue 17): property tests and fuzzed readers.

Runs the property tests (``tests/test_properties*.py``) under the hypothesis profile
``long`` (10^4 generated inputs per routine; ``--profile quick``: 10^3) with every case
counted per routine (``SPHCVT_RELIABILITY_COUNTS``), and the reader fuzzer
(``tests/_fuzz.py``) with ``--files`` files per reader, then writes a JSON summary::

    python3 validation/reliability_long.py [--profile long] [--files 10000]
        [--only test_properties_rvd.py,...] [--readers points,mpas_check,...]
        [--workers 2] [--timeout 7200] [--out data_out/reliability_long.json]

``--workers N`` runs the property tests in N pytest-xdist processes (``-n N --dist
worksteal``, each with its share of the cores' BLAS threads; 1: one serial process); each
process writes its own counts file, and the summary adds them up.

The summary holds, per routine, the inputs tried and their outcomes (``ok``, ``refused:Type``),
per reader the files read and their outcomes, the pytest exit status and every failure
(a falsifying example printed by hypothesis, a fuzzed file that crashed its reader).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TESTS = ROOT / "tests"


def _xdist_args(workers: int, log=print) -> list[str]:
    """The pytest arguments of ``workers`` xdist processes (none: serial)."""
    if workers <= 1:
        return []
    try:
        import xdist  # noqa: F401
    except ImportError:
        log("pytest-xdist is not installed: the property tests run in one process")
        return []
    # worksteal: an idle worker takes tests queued on a busy one (the tests' lengths differ
    # by orders of magnitude in the long profile)
    return ["-n", str(workers), "--dist", "worksteal"]


def run_properties(profile: str, only: list[str] | None, timeout: float, log=print,
                   workers: int = 2) -> dict:
    """pytest on the property tests under ``profile`` (in ``workers`` processes); counts per
    routine and failures."""
    files = sorted(p.name for p in TESTS.glob("test_properties*.py"))
    if only:
        files = [f for f in files if f in only]
    with tempfile.TemporaryDirectory() as counts:
        env = dict(os.environ, HYPOTHESIS_PROFILE=profile, SPHCVT_RELIABILITY_COUNTS=counts,
                   PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in os.environ.get(
                       "PYTHONPATH", "").split(os.pathsep) if p]))
        t0 = time.time()
        xdist = _xdist_args(workers, log)
        if xdist:  # the cores shared among the workers: no BLAS threads fighting over them
            for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
                env.setdefault(var, str(max(1, (os.cpu_count() or 1) // workers)))
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
               "-o", "faulthandler_timeout=0", *xdist, *[str(TESTS / f) for f in files]]
        # a session of its own: a timeout ends pytest and its xdist workers together
        # SIGINT at its default even when this script was started with '&' (see _stop)
        from fault_injection import _sigint_as_in_a_terminal

        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True,
                                preexec_fn=_sigint_as_in_a_terminal)
        try:
            out, _ = proc.communicate(timeout=timeout)
            status = proc.returncode
        except subprocess.TimeoutExpired:
            status = "timeout"
            out = _stop(proc)
        seconds = time.time() - t0
        routines: dict = {}
        for f in Path(counts).glob("counts-*.json"):
            for routine, outcomes in json.loads(f.read_text()).items():
                c = routines.setdefault(routine, Counter())
                c.update(outcomes)
    failures = [ln for ln in out.splitlines() if ln.startswith(("FAILED", "ERROR"))]
    examples = [blk for blk in out.split("Falsifying example")[1:]]
    log(f"properties ({profile}): exit {status}, {sum(sum(c.values()) for c in routines.values())}"
        f" inputs in {seconds:.0f} s, {len(failures)} failed tests")
    return {"profile": profile, "files": files, "workers": workers if xdist else 1,
            "pytest_exit": status,
            "seconds": round(seconds, 1),
            "routines": {k: {"inputs": sum(v.values()), **dict(v)}
                         for k, v in sorted(routines.items())},
            "inputs_tried": sum(sum(v.values()) for v in routines.values()),
            "failed_tests": failures,
            "falsifying_examples": ["Falsifying example" + e[:3000] for e in examples],
            "summary_line": out.strip().splitlines()[-1] if out.strip() else ""}


def _stop(proc) -> str:
    """End a timed-out pytest and its workers; its output so far.  SIGINT first (what Ctrl-C
    sends: pytest reports the failures so far and each process writes its counts at exit),
    then SIGTERM and SIGKILL for a process stuck in compiled code."""
    for sig, wait in ((signal.SIGINT, 120), (signal.SIGTERM, 30), (signal.SIGKILL, 30)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            return proc.communicate(timeout=wait)[0] or ""
        except subprocess.TimeoutExpired:
            continue
    return ""


def run_fuzz(readers: list[str], files: int, seed: int, log=print) -> dict:
    sys.path.insert(0, str(TESTS))
    import _fuzz

    out = {}
    for r in readers:
        t0 = time.time()
        jobs = _fuzz.fuzz(r, files, seed=seed)
        c = Counter(j["outcome"].split(":")[0] for j in jobs)
        fails = [f"{Path(j['path']).name} ({j['how']}): {j['outcome'][:300]}" for j in jobs
                 if j["outcome"].startswith("failure")]
        out[r] = {"files": len(jobs), **dict(c), "seconds": round(time.time() - t0, 1),
                  "failures": fails}
        log(f"fuzz {r}: {dict(c)} in {time.time() - t0:.0f} s")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", default="long", choices=["ci", "quick", "long"])
    ap.add_argument("--files", type=int, default=10_000, help="fuzzed files per reader")
    ap.add_argument("--only", default="", help="property test files (comma-separated)")
    ap.add_argument("--readers", default="", help="readers to fuzz (default: all)")
    ap.add_argument("--no-properties", action="store_true")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--workers", type=int, default=2,
                    help="pytest-xdist processes for the property tests (1: serial)")
    ap.add_argument("--timeout", type=float, default=7200.0,
                    help="seconds for the property tests")
    ap.add_argument("--out", default=str(ROOT / "data_out" / "reliability_long.json"))
    a = ap.parse_args(argv)
    sys.path.insert(0, str(TESTS))
    import _fuzz

    readers = [r for r in a.readers.split(",") if r] or list(_fuzz.READERS)
    t0 = time.time()
    summary = {"started": time.strftime("%Y-%m-%d %H:%M:%S")}
    if not a.no_properties:
        summary["properties"] = run_properties(a.profile, [f for f in a.only.split(",") if f],
                                               a.timeout, workers=a.workers)
    summary["fuzz"] = run_fuzz(readers, a.files, a.seed) if a.files > 0 else {}
    summary["inputs_tried"] = summary.get("properties", {}).get("inputs_tried", 0)
    summary["files_fuzzed"] = sum(v["files"] for v in summary["fuzz"].values())
    summary["failures"] = (len(summary.get("properties", {}).get("failed_tests", []))
                           + sum(len(v["failures"]) for v in summary["fuzz"].values()))
    summary["seconds"] = round(time.time() - t0, 1)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(ROOT))
    from sphcvt._io import atomic_write_json

    atomic_write_json(a.out, summary)
    print(f"wrote {a.out}: {summary['inputs_tried']} inputs, {summary['files_fuzzed']} files, "
          f"{summary['failures']} failures")
    return 0 if summary["failures"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
