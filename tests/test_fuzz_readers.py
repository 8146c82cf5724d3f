"""Fuzzed readers (issue 17): every file reader given truncated, bit-flipped, wrong-type files
and absurd headers gives a clear error (a ``sphcvt.errors`` type; the command: exit 2 with one
line naming the file) -- never a traceback, a MemoryError, a hang or a crash.

The files come from a seeded generator (``tests/_fuzz.py``): valid seed files of each reader,
structurally wrong ones written on purpose (missing variables, wrong dtypes and shapes, NaN,
headers claiming 10^12 cells), and random mutations of them.  They are read in a worker
process under a 4 GiB address-space limit and a per-file alarm, so a crash or a hang names the
file and fails the test instead of stalling the suite.  ``validation/reliability_long.py``
runs the same with thousands of files per reader.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import _fuzz

pytest.importorskip("netCDF4")

#: files per reader in CI (seeds included); the validation script runs thousands
CI_FILES = {"points": 80, "cellwidth": 60, "mpas_check": 40, "regions": 60,
            "surface_mesh": 60, "checkpoint": 16, "trimesh": 20}

#: seed files that are valid: they must be read, not refused
VALID = {"points": {"p.npy", "p.npz", "p.txt", "p.csv", "p4.txt", "f16.npy"},
         "cellwidth": {"cw.nc", "cw4.nc", "cw_lonlat.nc", "cw_m.nc", "cw_int.nc", "cw_f4.nc",
                       "cw_nounits.nc", "cw_cdf5.nc"},
         "mpas_check": {"m.nc", "m4.nc", "ncar.nc", "float_index.nc", "scrip.nc", "ugrid.nc",
                        "esmf.nc"},
         "regions": {"custom.pts", "circle.pts", "ellipse.pts", "channel.pts", "box.geojson",
                     "multi.geojson"},
         "surface_mesh": {"sq.obj", "sq.vtk", "sq.vtu", "sq.msh", "sq.off", "sq.ply", "sq.stl",
                          "sq.npz"},
         "checkpoint": {"ck_lloyd.npz", "ck_lbfgs.npz", "ck_multilevel.npz",
                        "ck_lbfgs_copy.npz"},
         "trimesh": {"sq.obj", "sq.vtk", "sq.vtu", "sq.msh", "sq.off", "sq.ply", "sq.stl",
                     "ball.obj", "ball.ply", "ball.stl", "ball.off", "ball.vtk",
                     "cubeq.off", "cubevn.obj", "cubepoly.vtk", "cubepoly.vtp"}}


def _report(jobs):
    bad = [j for j in jobs if j["outcome"].startswith("failure")]
    return "\n".join(f"{Path(j['path']).name} ({j['how']}): {j['outcome']}" for j in bad[:20])


@pytest.mark.parametrize("reader", _fuzz.READERS)
def test_fuzzed_files_give_clear_errors(reader, tmp_path):
    jobs = _fuzz.fuzz(reader, CI_FILES[reader], seed=17, workdir=tmp_path)
    assert len(jobs) >= CI_FILES[reader]
    failures = [j for j in jobs if j["outcome"].startswith("failure")]
    assert not failures, f"{len(failures)} of {len(jobs)} files:\n{_report(jobs)}"
    outcome = {Path(j["path"]).name: j["outcome"] for j in jobs if j["how"] == "seed"}
    # the valid seeds are read (a reader that refuses everything would pass the line above)
    for name in VALID[reader]:
        if name in outcome:
            assert outcome[name] == "ok", (name, outcome[name])
    assert sum(name in outcome for name in VALID[reader]) >= 3
    # the structurally wrong seeds are refused, not accepted
    wrong = [n for n, o in outcome.items() if n not in VALID[reader] and o == "ok"]
    assert len(wrong) <= _ACCEPTED_WRONG[reader], wrong
    # and most mutants are refused (a mutation of a text file can stay valid)
    mutants = [j for j in jobs if j["how"] != "seed"]
    if len(mutants) >= 20:
        assert sum(j["outcome"] == "refused" for j in mutants) >= 0.5 * len(mutants)


#: structurally odd seeds that are legitimately readable (e.g. a 10-points zero array is
#: refused, a polygon with a self-intersection is an MPAS-Limited-Area polygon all the same,
#: an MPAS file with a bad index is read and *reported failing* by ``sphcvt check``: exit 1)
_ACCEPTED_WRONG = {"points": 2, "cellwidth": 0, "mpas_check": 5, "regions": 4,
                   "surface_mesh": 2, "checkpoint": 0, "trimesh": 0}


def _cli(args, **kw):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "sphcvt", *args], capture_output=True,
                          text=True, env=env, timeout=300, **kw)


def _one_error_line(proc, cmd, path):
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"sphcvt {cmd}: error: "), lines[0]
    assert "Traceback" not in proc.stderr
    assert Path(path).name in lines[0], lines[0]


def test_cli_points_header_claiming_1e12_rows(tmp_path):
    p = tmp_path / "huge.npy"
    p.write_bytes(_fuzz._npy_header((10**12, 3)) + b"\0" * 64)
    proc = _cli(["voronoi", str(p), "--json"])
    _one_error_line(proc, "voronoi", p)
    assert "truncated or corrupt" in proc.stderr


def test_cli_check_truncated_mesh(tmp_path):
    data = _fuzz.write_small_mpas(tmp_path / "m.nc").read_bytes()
    p = tmp_path / "cut.nc"
    p.write_bytes(data[: len(data) // 3])
    _one_error_line(_cli(["check", str(p)]), "check", p)  # the real command, end to end
    p.write_bytes(data[:-100])  # the netCDF library reads the missing tail as zeros
    assert _fuzz._cli(["check", str(p)]) == "refused"


def test_read_mpas_refuses_header_claiming_1e11_cells(tmp_path):
    from sphcvt.errors import InputError
    from sphcvt.grids.mpas import read_mpas

    p = tmp_path / "huge4_cells.nc"
    _fuzz.write_huge4(p)
    assert p.stat().st_size < 10**6
    with pytest.raises(InputError, match="too large to read.*nCells = 100,000,000,000"):
        read_mpas(p)


def test_cli_grid_corrupt_cell_width(tmp_path):
    _fuzz._cellwidth_seeds(tmp_path, np.random.default_rng(0))
    data = (tmp_path / "cw.nc").read_bytes()
    p = tmp_path / "bad.nc"
    p.write_bytes(data[: len(data) // 2])
    out = tmp_path / "g.nc"
    _one_error_line(_cli(["grid", "--cell-width", str(p), "--out", str(out)]), "grid", p)
    assert not out.exists()
    # header garbage, in this process
    rng = np.random.default_rng(5)
    b = bytearray(data)
    for i in rng.integers(4, 200, 20):
        b[i] = int(rng.integers(0, 256))
    p.write_bytes(bytes(b))
    assert _fuzz._cli(["grid", "--cell-width", str(p), "--out", str(out)]) == "refused"
    assert not out.exists()


def test_cli_resume_from_corrupt_checkpoint(tmp_path):
    _fuzz._checkpoint_seeds(tmp_path, methods=("lbfgs",))
    good = (tmp_path / "ck_lbfgs.npz").read_bytes()
    run = [*_fuzz.CKPT_RUN, "--method", "lbfgs", "--resume", "--checkpoint"]
    p = tmp_path / "flip.npz"  # a flipped bit: the zip's CRC
    data = good[:200] + bytes([good[200] ^ 0x10]) + good[201:]
    p.write_bytes(data)
    _one_error_line(_cli(["ccvt", *run, str(p)]), "ccvt", p)  # end to end
    assert p.read_bytes() == data  # the user's file is not overwritten by a refusal
    for name, data in (("cut.npz", good[: len(good) // 2]), ("shape", None)):
        p = tmp_path / name if data is not None else tmp_path / "ck_lbfgs_shape.npz"
        if data is not None:
            p.write_bytes(data)
        before = p.read_bytes()
        assert _fuzz._cli(["ccvt", *run, str(p)]) == "refused"
        assert p.read_bytes() == before


def test_resume_without_checkpoint_starts_over_and_says_so(tmp_path):
    """A run killed before its first checkpoint leaves none: --resume starts from the
    beginning (with a warning), as ``sphcvt grid`` does, instead of failing."""
    import contextlib
    import io

    from sphcvt.cli import main

    ck = tmp_path / "ck.npz"
    out = tmp_path / "p.npy"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["ccvt", *_fuzz.CKPT_RUN, "--method", "lbfgs", "--checkpoint", str(ck),
                   "--resume", "--out", str(out)])
    assert rc in (0, 3), err.getvalue()
    assert "starting from the beginning" in err.getvalue()
    assert out.exists() and ck.exists()


def test_mutations_are_seeded():
    rng1, rng2 = np.random.default_rng(3), np.random.default_rng(3)
    data = bytes(range(256)) * 8
    assert [_fuzz.mutate(data, rng1) for _ in range(20)] == \
        [_fuzz.mutate(data, rng2) for _ in range(20)]


def test_runner_survives_a_crashing_reader(tmp_path, monkeypatch):
    """A reader that kills the interpreter (here: SIGSEGV) is reported as a crash of that
    file and the other files are still read."""
    p = tmp_path / "x.txt"
    p.write_text("1 2 3\n")
    jobs = [{"reader": "points", "path": str(p), "how": "seed"},
            {"reader": "crash", "path": str(p), "how": "seed"},
            {"reader": "points", "path": str(p), "how": "seed"}]
    res = _fuzz.run_jobs(jobs, workdir=tmp_path, timeout=60)
    assert res[1]["outcome"].startswith("failure:crash"), res
    assert res[0]["outcome"] != "" and not res[0]["outcome"].startswith("failure:crash")
    assert not res[2]["outcome"].startswith("failure:crash")


@pytest.mark.parametrize("fmt", ["NETCDF3_CLASSIC", "NETCDF3_64BIT_OFFSET",
                                 "NETCDF3_64BIT_DATA"])
def test_classic_layout_ends_where_the_file_ends(fmt, tmp_path):
    """The header parser finds each variable's last byte (record variables included): a
    complete file ends there (up to the 4-byte padding), a truncated one is refused --
    the netCDF C library reads the missing part of a classic file as zeros."""
    import netCDF4

    from sphcvt.errors import InputError
    from sphcvt.grids.netcdf_guard import check_netcdf_sizes, classic_layout

    p = tmp_path / "r.nc"
    with netCDF4.Dataset(p, "w", format=fmt) as ds:
        ds.createDimension("Time", None)
        ds.createDimension("n", 5)
        ds.createDimension("S", 3)
        ds.createVariable("a", "f8", ("n",))[:] = np.arange(5.0)
        ds.createVariable("x", "S1", ("Time", "S"))[:] = np.full((2, 3), b"a")
        ds.createVariable("y", "i2", ("Time", "n"))[:] = np.ones((2, 5))
    layout = classic_layout(p)
    size = p.stat().st_size
    assert set(layout) == {"a", "x", "y"}
    assert size - 4 < max(end for end, _ in layout.values()) <= size
    assert layout["y"][1] == (("Time", 2), ("n", 5))
    data = p.read_bytes()
    for cut in (size - 3, size - 12, size // 2 + 40):
        q = tmp_path / f"cut{cut}.nc"
        q.write_bytes(data[:cut])
        try:
            ds = netCDF4.Dataset(q)
        except OSError:  # the library itself noticed
            continue
        with ds:
            ends = {k: e for k, (e, _) in layout.items() if e > cut}
            if not ends:
                continue
            with pytest.raises(InputError, match="truncated or corrupt"):
                check_netcdf_sizes(ds, q, list(layout))


def test_truncated_classic_mesh_is_not_read_as_zeros(tmp_path):
    """Regression (issue 17): an MPAS mesh cut 100 bytes short passed ``sphcvt check``
    (its last variable read as zeros); now refused, naming the variable and the sizes."""
    from sphcvt.errors import InputError
    from sphcvt.grids.mpas import read_mpas

    data = _fuzz.write_small_mpas(tmp_path / "m.nc").read_bytes()
    p = tmp_path / "short.nc"
    p.write_bytes(data[:-100])
    with pytest.raises(InputError, match=r"short\.nc.*truncated or corrupt: variable \w+\("):
        read_mpas(p)


def test_cell_width_with_a_corrupt_variable_type(tmp_path):
    """Regression (issue 17, found by the long fuzz run, seed 2024, mutant 629: four bits
    flipped in cw_f4.nc): netCDF4 raised a bare ValueError on opening ("Variable length
    strings are only supported for the NETCDF4 format"); now an InputError naming the file."""
    from sphcvt.errors import InputError
    from sphcvt.grids import from_netcdf

    jobs = _fuzz.fuzz_files("cellwidth", tmp_path, 630 + 24, seed=2024)
    path = next(j["path"] for j in jobs if Path(j["path"]).name.startswith("00629-"))
    assert Path(path).name == "00629-cw_f4.nc"
    # (since the classic header is parsed before netCDF4 opens it, the parser names it first)
    with pytest.raises(InputError,
                       match=r"00629-cw_f4.nc.*(NETCDF4 format|corrupt NetCDF header)"):
        from_netcdf(path)
