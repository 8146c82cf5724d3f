"""Peak memory and time of the ``sphcvt grid`` pipeline, stage by stage (issue 14, memory).

Each case runs the real command line (``sphcvt.cli.main``) in a **fresh subprocess** of this
script (``--child``), which samples its own resident set (``/proc/self/statm``, every 20 ms) in
a thread and marks where generation ends and the export begins (a wrapper around
``sphcvt.grids.generate_grid``).  Per case it reports the wall time of each stage, the peak RSS
of the import, the generation and the export (sampled), the process's true peak
(``ru_maxrss``, which also catches spikes shorter than a sample), the export's increment over
what generation left held, kB per cell of each, and this machine's speed factor
(``shared/tools/speed_unit.py`` when it is found, run before the cases; multiply the issue's
reference-machine times by it).

Cases (issue 14's memory targets; ``--cases`` picks, ``--max-evals`` caps the optimizer for a
quick look at the export's share, which does not depend on it)::

    refine      sphcvt grid --refine 40,-100,4500,15,60            (~472,700 cells, <= 1 GB)
    qu30        sphcvt grid --resolution 30km                      (655,362 cells, <= 1 GB)
    qu15        sphcvt grid --resolution 15km                      (2,621,442 cells, <= 4 GB,
                                                                    <= 3 min x speed factor)
    small       sphcvt grid --resolution 240km                     (a smoke test, seconds)
    refine-scrip, refine-ugrid, qu30-parts, qu30-atm : other formats / targets / partitions

Writes ``data_out/grid_memory/bench_grid_memory.json`` (one record per case; a run adds to the
file).  Usage::

    nice python3 validation/bench_grid_memory.py --cases refine,qu30 [--max-evals 30]
    nice python3 validation/bench_grid_memory.py --cases qu15
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "data_out", "grid_memory")

CASES = {
    "small": ["--resolution", "240km"],
    "refine": ["--refine", "40,-100,4500,15,60"],
    "refine-30": ["--refine", "40,-100,4500,30,120"],
    "refine-scrip": ["--refine", "40,-100,4500,15,60", "--format", "scrip"],
    "refine-ugrid": ["--refine", "40,-100,4500,15,60", "--format", "ugrid"],
    "qu30": ["--resolution", "30km"],
    "qu30-parts": ["--resolution", "30km", "--target", "ocean", "--partitions", "16,64"],
    "qu30-atm": ["--resolution", "30km", "--target", "atmosphere"],
    "qu15": ["--resolution", "15km"],
}

#: the issue's targets: (peak RSS MB, seconds on the reference machine or None)
TARGETS = {"refine": (1000, None), "qu30": (1000, None), "qu15": (4000, 180.0)}


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def child(argv: list[str]) -> None:
    """Run ``sphcvt`` with ``argv`` here, sampling RSS; print one JSON line."""
    import resource

    samples: list[tuple[float, float]] = []
    marks: dict[str, float] = {"start": time.perf_counter()}
    done = threading.Event()

    def sampler():
        while not done.is_set():
            samples.append((time.perf_counter(), _rss_mb()))
            time.sleep(0.02)

    threading.Thread(target=sampler, daemon=True).start()
    import sphcvt.grids as grids
    from sphcvt.cli import main

    original = grids.generate_grid

    cpu: dict[str, tuple[float, float]] = {}

    def usage() -> tuple[float, float]:
        ru = resource.getrusage(resource.RUSAGE_SELF)
        return ru.ru_utime, ru.ru_stime

    def generate_grid(*a, **k):
        marks["generate_start"] = time.perf_counter()
        cpu["generate_start"] = usage()
        out = original(*a, **k)
        marks["generate_end"] = time.perf_counter()
        cpu["generate_end"] = usage()
        return out

    grids.generate_grid = generate_grid
    marks["imported"] = time.perf_counter()
    code = main(argv)
    marks["end"] = time.perf_counter()
    cpu["end"] = usage()
    done.set()
    time.sleep(0.05)

    def peak(t0, t1):
        vals = [m for t, m in samples if t0 <= t <= t1]
        return max(vals) if vals else None

    def at(t):
        vals = [m for tt, m in samples if tt <= t]
        return vals[-1] if vals else None

    g0, g1 = marks.get("generate_start", marks["imported"]), marks.get("generate_end")
    rec = {
        "exit_code": code,
        "seconds": {"total": marks["end"] - marks["start"],
                    "generate": (g1 - g0) if g1 else None,
                    "export": (marks["end"] - g1) if g1 else None},
        "cpu_user_sys_s": {
            "generate": ([b - a for a, b in zip(cpu["generate_start"], cpu["generate_end"])]
                         if g1 else None),
            "export": ([b - a for a, b in zip(cpu["generate_end"], cpu["end"])]
                       if g1 else None)},
        "rss_mb": {"before_generate": at(g0),
                   "generate_peak": peak(g0, g1) if g1 else None,
                   "after_generate": at(g1) if g1 else None,
                   "export_peak": peak(g1, marks["end"]) if g1 else None,
                   "process_peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024},
    }
    step = max(len(samples) // 60, 1)  # a coarse timeline: ~60 (seconds, MB) points
    rec["timeline"] = [(round(t - marks["start"], 2), round(m, 1)) for t, m in samples[::step]]
    print("BENCH " + json.dumps(rec), flush=True)


def speed_factor(tool: str | None = None) -> float | None:
    """``shared/tools/speed_unit.py``'s factor (``tool``, or that tool found next to the
    checkout)."""
    bases = (ROOT, os.path.dirname(ROOT), os.path.dirname(os.path.dirname(ROOT)))
    tools = [tool] if tool else [os.path.join(b, "shared", "tools", "speed_unit.py")
                                 for b in bases]
    for tool in tools:
        if os.path.exists(tool):
            p = subprocess.run([sys.executable, tool], capture_output=True, text=True)
            for word in p.stdout.split():
                try:
                    return float(word)
                except ValueError:
                    continue
    return None


def run_case(name: str, max_evals: int | None, env_extra: dict) -> dict:
    os.makedirs(OUT, exist_ok=True)
    out = os.path.join(OUT, f"{name}.nc")
    argv = ["grid", *CASES[name], "--out", out, "--quiet", "--no-progress", "--force",
            "--quality", os.path.join(OUT, f"{name}.quality.json")]
    if max_evals is not None:
        argv += ["--max-evals", str(max_evals)]
    env = dict(os.environ)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    env.update(env_extra)
    t = time.perf_counter()
    p = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", json.dumps(argv)],
                       capture_output=True, text=True, env=env, cwd=OUT)
    wall = time.perf_counter() - t
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("BENCH ")]
    if not lines:
        raise RuntimeError(f"{name}: no result (exit {p.returncode}): {p.stderr[-3000:]}")
    rec = json.loads(lines[-1][6:])
    with open(os.path.join(OUT, f"{name}.quality.json")) as fh:
        q = json.load(fh)
    n = int(q["nCells"])
    rss = rec["rss_mb"]
    digest = hashlib.sha1()
    with open(out, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 24), b""):
            digest.update(block)
    rec.update(case=name, command="sphcvt " + " ".join(a for a in argv),
               wall_s=wall, nCells=n, file_mb=os.path.getsize(out) / 2**20,
               file_sha1=digest.hexdigest(), r_rms=q.get("r_rms"),
               env=env_extra, max_evals=max_evals,
               kB_per_cell={k: (v * 1024 / n if v is not None else None) for k, v in rss.items()},
               export_increment_kB_per_cell=(
                   (rss["export_peak"] - rss["after_generate"]) * 1024 / n
                   if rss["export_peak"] is not None and rss["after_generate"] is not None
                   else None))
    return rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--cases", default="small,refine,qu30",
                    help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--max-evals", type=int, default=None,
                    help="cap the optimizer (default: the command's own default)")
    ap.add_argument("--threads", default=None, help="NUMBA_NUM_THREADS for the children")
    ap.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                    help="more environment for the children (repeatable)")
    ap.add_argument("--tag", default="", help="a label stored with the records")
    ap.add_argument("--speed-unit", default=None, metavar="PATH",
                    help="speed_unit.py to run (default: shared/tools/ beside the checkout)")
    args = ap.parse_args()
    if args.child is not None:
        child(json.loads(args.child))
        return
    names = [c.strip() for c in args.cases.split(",") if c.strip()]
    bad = [c for c in names if c not in CASES]
    if bad:
        ap.error(f"--cases: unknown {bad}; known: {', '.join(CASES)}")
    factor = speed_factor(args.speed_unit)
    env_extra = {"NUMBA_NUM_THREADS": args.threads} if args.threads else {}
    for item in args.env:
        key, _, value = item.partition("=")
        env_extra[key] = value
    path = os.path.join(OUT, "bench_grid_memory.json")
    os.makedirs(OUT, exist_ok=True)
    old = []
    if os.path.exists(path):
        with open(path) as fh:
            old = json.load(fh)
    for name in names:
        rec = run_case(name, args.max_evals, env_extra)
        rec["speed_factor"] = factor
        rec["speed_factor_after"] = speed_factor(args.speed_unit)
        rec["load_average"] = os.getloadavg()
        rec["tag"] = args.tag
        if name in TARGETS:
            mb, secs = TARGETS[name]
            rec["target"] = {"peak_rss_mb": mb,
                             "seconds_here": secs * factor if secs and factor else None}
            rec["meets_memory_target"] = rec["rss_mb"]["process_peak"] <= mb
        old.append(rec)
        with open(path, "w") as fh:
            json.dump(old, fh, indent=1)
        r = rec["rss_mb"]
        print(f"{name:13s} n={rec['nCells']:>9,d} total {rec['seconds']['total']:7.1f} s "
              f"(generate {rec['seconds']['generate'] or 0:6.1f}, export "
              f"{rec['seconds']['export'] or 0:6.1f})  peak {r['process_peak']:7.0f} MB "
              f"(generate {r['generate_peak'] or 0:6.0f}, export {r['export_peak'] or 0:6.0f}; "
              f"{rec['kB_per_cell']['process_peak']:.2f} kB/cell)  speed factor {factor}",
              flush=True)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
