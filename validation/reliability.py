"""The reliability figures of issue 17: inputs tried, faults injected, files fuzzed, failures.

Runs (or, with ``--from-existing``, reads the JSON of) ``validation/reliability_long.py``
(property tests and fuzzed readers) and ``validation/fault_injection.py`` (kill -9 and
SIGINT), and writes ``data_out/reliability.json`` -- ``inputs_tried``, ``faults_injected``,
``files_fuzzed``, ``failures_found``, ``results_lost`` and the per-routine / per-command /
per-reader detail -- and ``data_out/reliability_table.md``, the table of the README::

    python3 validation/reliability.py --quick      # a few minutes: quick profile, 200 files
                                                   # per reader, 3 kills per command
    python3 validation/reliability.py              # long profile, 10^4 files, 50 kills
    python3 validation/reliability.py --from-existing

``--from-existing`` reads ``data_out/reliability_long*.json`` and ``reliability_fuzz*.json``
(the property tests and the fuzzer may run apart) and every ``fault_injection*.json``.

``failures_found`` counts the failures of this run plus the bugs the suite found and that
were fixed during issue 17 (``FIXED``: each has a regression test).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "data_out"

#: bugs found by the reliability suite and fixed (each with its regression test)
FIXED = (
    "SphereVoronoi silently wrong for near-duplicates 1e-9..1e-7 apart (now refused)",
    "cell areas off by 4e-7 in a tiny cap (nearly antipodal triangle corners)",
    "centroids of 1e-7-wide cells off by 4e-4 of their width (arc moments)",
    "optimizer starts accepted pairs closer than the hull resolution",
    "MPAS builder wrote meshes failing `sphcvt check` (co-circular generators, wide caps)",
    "Lebesgue refinement at degree 0: NaN from a flat lambda",
    "planar Polygon far from the origin: areas and cells lost digits",
    "truncated classic NetCDF read as zeros (a cut mesh passed `sphcvt check`)",
    "corrupt checkpoints gave tracebacks on --resume",
    "Newton's Hessian NaN at zero-length Voronoi edges with a non-constant density",
    "disk full: error did not name the file; NetCDF export gave a traceback (exit 1)",
    "ccvt --resume without a checkpoint failed instead of starting over",
    "region/cull: read-only output folder found only after the work",
    "readers: .npy headers claiming 10^12 rows, meshio's sys.exit, GeoJSON/pts edge cases",
    "NetCDF readers: a corrupt variable type raised netCDF4's bare ValueError on opening",
    "an HDF5 mutant of a cell-width/MPAS file kept the HDF5 library looping (a hang)",
    "sphcvt region exited 0 after Ctrl-C (netCDF4 swallowed the interrupt during its reads)",
    "sphcvt check called correct Earth-radius meshes with short edges broken (length tolerance "
    "below the coordinates' own rounding)",
    "Interpolator: NaN Lebesgue constants and weights for non-unisolvent nodes",
    "multilevel refused its own refined level (coinciding midpoints of a symmetric diagram)",
    "exp6z2/exp3pole NaN at the origin (the developable patch contains it)",
    "a corrupt classic NetCDF header crashed the interpreter inside nc_open (signal 11)",
    "two corrupt HDF5 files took the 60 s probe limit (counted as hangs): limit now 20 s",
    "mesh files whose faces name missing vertices gave IndexError tracebacks",
    "a kill -9 during an atomic write left its temporary file for good (now removed by the "
    "next write of that file)",
    "preconditioned optimizers on 1e-9 clusters: the graph Laplacian's coarsest AMG matrix "
    "(or its direct factorization) singular to rounding, a scipy RuntimeError",
)


def _run(script: str, *args: str) -> None:
    subprocess.run([sys.executable, str(ROOT / "validation" / script), *args], cwd=ROOT,
                   check=False)


def collect() -> dict:
    # the property tests and the fuzzer may have run apart (``reliability_long.py
    # --files 0`` and ``--no-properties --out data_out/reliability_fuzz.json``)
    props, fuzz = {}, {}
    for p in sorted(OUT.glob("reliability_long*.json")) + sorted(
            OUT.glob("reliability_fuzz*.json")):
        run = json.loads(p.read_text())
        if run.get("properties", {}).get("inputs_tried"):
            props = run["properties"]
        fuzz.update(run.get("fuzz") or {})
    faults = {}
    for p in sorted(OUT.glob("fault_injection*.json")):
        faults.update(json.loads(p.read_text()).get("commands", {}))
    fails_now = (len(props.get("failed_tests", [])) + sum(len(v.get("failures", []))
                                                          for v in fuzz.values())
                 + sum(len(v["failures"]) for v in faults.values()))
    return {
        "inputs_tried": props.get("inputs_tried", 0),
        "faults_injected": sum(v["kills"] + v["sigints"] for v in faults.values()),
        "files_fuzzed": sum(v["files"] for v in fuzz.values()),
        "failures_found": fails_now + len(FIXED),
        "failures_this_run": fails_now,
        "failures_fixed": list(FIXED),
        "results_lost": sum(v["results_lost"] for v in faults.values()),
        "profile": props.get("profile"),
        "routines": props.get("routines", {}),
        "readers": {k: {kk: vv for kk, vv in v.items() if kk != "failures"}
                    for k, v in fuzz.items()},
        "commands": {k: {kk: vv for kk, vv in v.items() if kk != "failures"}
                     for k, v in faults.items()},
    }


def table(s: dict) -> str:
    rows = ["| what | count | outcome |", "|---|---:|---|"]
    for k, v in s["routines"].items():
        other = ", ".join(f"{o} {n}" for o, n in v.items() if o not in ("inputs", "ok"))
        rows.append(f"| inputs: `{k}` ({s['profile']}) | {v['inputs']} | ok {v.get('ok', 0)}"
                    f"{', ' + other if other else ''} |")
    for k, v in s["commands"].items():
        rows.append(f"| faults: `{k}` | {v['kills']} kill -9 + {v['sigints']} SIGINT | "
                    f"after kill: " + ", ".join(f"{a.replace('_', ' ')} {b}" for a, b in
                                                sorted(v['after_kill'].items())) +
                    f"; resumed = uninterrupted "
                    f"{v['reruns_equal_to_uninterrupted']}/{v['kills']}; lost "
                    f"{v['results_lost']} |")
    for k, v in s["readers"].items():
        rows.append(f"| files fuzzed: `{k}` | {v['files']} | refused {v.get('refused', 0)},"
                    f" read {v.get('ok', 0)}, failures {v.get('failure', 0)} |")
    rows.append(f"| failures found and fixed | {len(s['failures_fixed'])} | each with a "
                f"regression test (notes: issue 17) |")
    rows.append(f"| failures in this run | {s['failures_this_run']} | |")
    rows.append(f"| results lost | {s['results_lost']} | |")
    return "\n".join(rows) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--from-existing", action="store_true")
    a = ap.parse_args(argv)
    if not a.from_existing:
        if a.quick:
            _run("reliability_long.py", "--profile", "quick", "--files", "200",
                 "--timeout", "900")
            _run("fault_injection.py", "--kills", "3", "--sigints", "1")
        else:
            _run("reliability_long.py")
            _run("fault_injection.py")
    s = collect()
    sys.path.insert(0, str(ROOT))
    from sphcvt._io import atomic_write_bytes, atomic_write_json

    atomic_write_json(OUT / "reliability.json", s)
    atomic_write_bytes(OUT / "reliability_table.md", table(s).encode())
    print(table(s))
    return 0 if s["results_lost"] == 0 and s["failures_this_run"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
