"""``--dask`` on the command line (issue 16): bad specs and unreachable schedulers are exit 2
naming the flag; ``ccvt`` and ``grid`` on a cluster give the library's distributed numbers and
the serial mesh; ensembles (``grid`` over seeds, ``section5`` over n) give the serial outputs.

One ``LocalCluster`` (2 worker processes) serves the module; the commands reach it by its
address (``--dask tcp://...``), and one command starts its own (``--dask local:1``).
"""

from __future__ import annotations

import csv
import json
import time

import numpy as np
import pytest

from sphcvt.cli import main

distributed = pytest.importorskip("distributed")

from sphcvt.distributed import DistributedSphere, connect  # noqa: E402
from sphcvt.optimize import StopRule, run  # noqa: E402


@pytest.fixture(scope="module")
def address():
    with connect("local:2") as client:
        yield client.scheduler.address


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err  # one line, no traceback
    return err[0]


@pytest.mark.parametrize("spec", ["foo", "local:0", "local:x", "tcp://host:99999",
                                  "127.0.0.1:8786", ""])
def test_bad_specs_exit_2_naming_the_flag(spec, capsys):
    for argv in (["ccvt", "--n", "50"], ["grid", "--resolution", "1500km", "--out", "x.nc"],
                 ["section5", "--nmax", "2"]):
        assert main([*argv, "--dask", spec]) == 2
        line = _error(capsys)
        assert line.startswith(f"sphcvt {argv[0]}: error:") and "--dask" in line


def test_option_errors_exit_2(capsys):
    assert main(["ccvt", "--n", "50", "--dask-blocks", "3"]) == 2
    assert "--dask" in _error(capsys)
    assert main(["ccvt", "--n", "50", "--dask", "local:1", "--dask-blocks", "0"]) == 2
    assert "--dask-blocks" in _error(capsys)
    assert main(["ccvt", "--n", "50", "--dask", "local:1", "--surface", "torus"]) == 2
    assert "--dask" in _error(capsys)  # refused before any cluster starts
    assert main(["grid", "--resolution", "1500km", "--seeds", "0,1", "--out", "g.nc"]) == 2
    assert "{seed}" in _error(capsys)


def test_unreachable_scheduler_is_exit_2_within_the_timeout(monkeypatch, capsys):
    import sphcvt.distributed.cluster as cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    t0 = time.perf_counter()
    assert main(["ccvt", "--n", "50", "--quiet", "--dask", "tcp://127.0.0.1:9"]) == 2
    assert time.perf_counter() - t0 < 30
    line = _error(capsys)
    assert "--dask tcp://127.0.0.1:9" in line and "cannot reach the scheduler" in line


@pytest.mark.parametrize("reply", [None, b"SSH-2.0-OpenSSH_9.6\r\n" * 4])
def test_a_server_that_is_not_dask_is_exit_2_not_a_hang(reply, monkeypatch, capsys):
    # a port that accepts and stays silent blocked Dask's handshake for good; one that sends
    # other bytes was read as a frame of exabytes and reported as "out of memory"
    import socket
    import threading

    import sphcvt.distributed.cluster as cluster

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held = []

    def serve():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            held.append(conn)
            if reply is not None:
                conn.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    t0 = time.perf_counter()
    try:
        assert main(["ccvt", "--n", "50", "--quiet", "--dask", address]) == 2
    finally:
        server.close()
    assert time.perf_counter() - t0 < 30
    line = _error(capsys)
    assert f"--dask {address}" in line and "out of memory" not in line
    assert ("no Dask scheduler" in line) if reply is None else ("not a Dask scheduler" in line)


def test_scheduler_without_workers_is_exit_2(monkeypatch, capsys):
    import sphcvt.distributed.cluster as cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    with distributed.LocalCluster(n_workers=0, dashboard_address=":0") as empty:
        assert main(["ccvt", "--n", "50", "--quiet", "--dask", empty.scheduler_address]) == 2
    assert "has no workers" in _error(capsys)


def test_ccvt_on_a_cluster_is_the_library_run_with_a_progress_bar(address, tmp_path, capsys):
    out, rep = tmp_path / "a.npy", tmp_path / "r.json"
    assert main(["ccvt", "--n", "300", "--seed", "4", "--tol", "1e-3", "--method", "plbfgs",
                 "--dask", address,
                 "--dask-blocks", "3", "--dask-min-cells", "0", "--out", str(out),
                 "--report", str(rep), "--progress"]) == 0
    err = capsys.readouterr().err
    assert "dask: 2 workers" in err and "ccvt plbfgs" in err  # where it runs, and the bar
    lib = run("plbfgs", 300, None, surface=DistributedSphere(1.0, blocks=3, min_cells=0),
              rng=np.random.default_rng(4), stop=StopRule(tol=1e-3))
    np.testing.assert_array_equal(np.load(out), lib.points)  # bitwise: any worker count
    report = json.loads(rep.read_text())
    assert report["dask"]["distributed"] and report["dask"]["workers"] == 2
    assert report["dask"]["blocks"] == 3 and report["energy"] == lib.energy
    # a cluster of its own: local:1 (one worker process), the same bits again
    assert main(["ccvt", "--n", "300", "--seed", "4", "--tol", "1e-3", "--method", "plbfgs",
                 "--dask", "local:1",
                 "--dask-blocks", "3", "--dask-min-cells", "0", "--out", str(out),
                 "--quiet", "--no-progress"]) == 0
    np.testing.assert_array_equal(np.load(out), lib.points)


def test_grid_on_a_cluster_has_the_serial_topology(address, tmp_path, capsys):
    netCDF4 = pytest.importorskip("netCDF4")
    base = ["grid", "--resolution", "1500km", "--tol", "1e-5", "--quiet", "--no-progress"]
    assert main([*base, "--out", str(tmp_path / "s.nc")]) == 0
    assert main([*base, "--out", str(tmp_path / "d.nc"), "--dask", address, "--dask-blocks",
                 "2", "--dask-min-cells", "0"]) == 0
    with netCDF4.Dataset(tmp_path / "s.nc") as s, netCDF4.Dataset(tmp_path / "d.nc") as d:
        for name in ("nEdgesOnCell", "cellsOnCell", "verticesOnCell", "cellsOnEdge"):
            np.testing.assert_array_equal(d[name][:], s[name][:])  # identical topology
        R = s.sphere_radius
        np.testing.assert_allclose(d["xCell"][:], s["xCell"][:], rtol=0, atol=1e-6 * R)
        np.testing.assert_allclose(d["areaCell"][:], s["areaCell"][:], rtol=1e-5)


def test_grid_ensemble_on_a_cluster_writes_the_serial_files(address, tmp_path, capsys):
    base = ["grid", "--resolution", "1500km", "--seeds", "0,3", "--max-evals", "8",
            "--no-progress"]
    code = main([*base, "--out", str(tmp_path / "s" / "g{seed}.nc")])
    assert code in (0, 3)   # the geodesic start (252 cells) may converge in 8 evaluations
    captured = capsys.readouterr()
    serial = json.loads(captured.out)
    # a constant width draws no seed: said, since the members are the same grid
    assert "--seeds: the constant width starts from fixed points" in captured.err
    assert main([*base, "--out", str(tmp_path / "d" / "g{seed}.nc"), "--dask", address]) == code
    mapped = json.loads(capsys.readouterr().out)
    assert serial["ensemble"] == mapped["ensemble"] == 2
    for seed in (0, 3):
        a = (tmp_path / "s" / f"g{seed}.nc").read_bytes()
        assert a == (tmp_path / "d" / f"g{seed}.nc").read_bytes()  # byte-identical
    # a member is the single run of its seed
    assert main(["grid", "--resolution", "1500km", "--seed", "3", "--max-evals", "8",
                 "--no-progress", "--quiet", "--out", str(tmp_path / "one.nc")]) == code
    assert (tmp_path / "one.nc").read_bytes() == (tmp_path / "d" / "g3.nc").read_bytes()
    for m, n in zip(serial["members"], mapped["members"]):
        assert m["seed"] == n["seed"] and m["exit"] == n["exit"] == code
        assert m["summary"]["quality"] == n["summary"]["quality"]
        assert m["summary"]["invariants_ok"] and n["summary"]["invariants_ok"]


def _rows(path) -> list[dict]:
    with open(path) as fh:
        return [{k: v for k, v in r.items() if "seconds" not in k} for r in csv.DictReader(fh)]


def test_section5_over_n_on_a_cluster_has_the_serial_rows(address, tmp_path, capsys):
    base = ["section5", "--nmax", "3", "--families", "ccvt,fibonacci,icosahedral",
            "--samples", "800", "--no-plots", "--quiet"]
    assert main([*base, "--out", str(tmp_path / "s")]) == 0
    assert main([*base, "--out", str(tmp_path / "d"), "--dask", address]) == 0
    serial, mapped = _rows(tmp_path / "s" / "section5.csv"), _rows(tmp_path / "d" / "section5.csv")
    assert len(serial) == 7 and serial == mapped  # every measure, every row, same order
