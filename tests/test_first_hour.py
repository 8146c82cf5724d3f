"""Issue 10, "the first hour of a new user": the real ``sphcvt`` console script in a subprocess
(and, where a check repeats with other arguments, :func:`sphcvt.cli.main` in process, which
runs the same code without paying the imports again).

Every test here failed on the behaviour the issue describes: size checks before long work (3),
no tracebacks (5), honest messages (6), honoured output extensions (7), help (8), exit status
3 for unconverged runs (2), a headless demo without VTK's X warning (1) and the quality verdict
(11).  The pictures themselves (10) are checked in tests/test_plot_pictures.py.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.sphere.pointsets import fibonacci

SPHCVT = shutil.which("sphcvt")


def sphcvt(*args, env=None, timeout=120, cwd=None):
    """Run the console script (or ``python -m sphcvt`` where it is not installed)."""
    cmd = [SPHCVT] if SPHCVT else [sys.executable, "-m", "sphcvt"]
    full_env = dict(os.environ)
    full_env.pop("SPHCVT_MEMORY_LIMIT", None)
    full_env.update(env or {})
    return subprocess.run(cmd + [str(a) for a in args], capture_output=True, text=True,
                          env=full_env, timeout=timeout, cwd=cwd)


class Result:
    """What :func:`run_main` saw: ``returncode``, ``stdout``, ``stderr``."""

    def __init__(self, code, out, err):
        self.returncode, self.stdout, self.stderr = code, out, err


def run_main(capsys, *args, env=None, monkeypatch=None):
    """:func:`sphcvt.cli.main` in process, captured like a subprocess."""
    if env:
        for k, v in env.items():
            monkeypatch.setenv(k, v)
    capsys.readouterr()
    try:
        code = main([str(a) for a in args])
    except SystemExit as exc:  # argparse
        code = exc.code
    out = capsys.readouterr()
    return Result(code, out.out, out.err)


def assert_clean_error(proc, *needles):
    """Exit 2, one line ``sphcvt CMD: error: ...`` holding every needle, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and ": error: " in lines[0], proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def _read_only_folder(tmp_path):
    """A folder this process cannot write into (chmod for users, /sys for root)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        fd, name = tempfile.mkstemp(dir=ro)
    except OSError:
        return ro
    os.close(fd)
    os.unlink(name)
    if os.path.isdir("/sys") and not os.access("/sys", os.W_OK):
        return "/sys"
    try:  # root on a normal file system: /sys refuses new files even to root
        fd, name = tempfile.mkstemp(dir="/sys")
        os.close(fd)
        os.unlink(name)
    except OSError:
        return "/sys"
    pytest.skip("no read-only folder available")


@pytest.fixture(scope="module")
def points_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("points")
    p = fibonacci(100)
    np.save(d / "fib.npy", p)
    np.savez(d / "one.npz", p)
    np.savez(d / "two.npz", a=p, b=p)
    q = p.copy()
    q[3] = np.nan
    np.save(d / "nan.npy", q)
    q = p.copy()
    q[5] = 0.0
    np.save(d / "zero.npy", q)
    np.save(d / "rounded.npy", np.round(p, 8))  # norms off by ~1e-8, as scipy's fixtures
    q = p.copy()
    q[7] *= 1.01
    np.save(d / "off.npy", q)
    (d / "empty.npy").write_bytes(b"")
    (d / "text.npy").write_text("1 0 0\n0 1 0\n0 0 1\n")
    (d / "cw.nc").write_text("this is not a NetCDF file\n")
    return d


# ------------------------------------------------------------------------------- item 3
def test_typo_resolution_refused_at_once(tmp_path):
    t0 = time.perf_counter()
    proc = sphcvt("grid", "--resolution", "480m", "--out", tmp_path / "x.nc", timeout=60)
    line = assert_clean_error(proc, "--resolution 480m", "cells", "memory", "--force",
                              "480km")
    assert time.perf_counter() - t0 < 30 and not (tmp_path / "x.nc").exists()
    assert "2.6e+09 cells" in line  # 4 pi R^2 / ((sqrt 3 / 2) 0.48 km^2)
    assert_clean_error(sphcvt("grid", "--resolution", "120", "--out", tmp_path / "x.nc"),
                       "--resolution", "unit")


def test_demo_checks_its_size_too(tmp_path, capsys):
    assert_clean_error(run_main(capsys, "demo", "--resolution", "480m", "--out",
                                tmp_path / "d"), "--resolution 480m", "memory")
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("argv, needles", [
    (["ccvt", "-n", "1000000000"], ["-n 1000000000", "memory", "--force"]),
    (["ccvt", "-n", "100", "--degree", "99"], ["--degree must be <= 20"]),
    (["analyze", "--family", "fibonacci", "--degree", "500"], ["--degree must be <= 200"]),
    (["analyze", "--family", "fibonacci", "--degree", "150"], ["--degree 150", "memory"]),
    (["analyze", "--family", "fibonacci", "--degree", "5", "--samples", "1000000000"],
     ["--samples must be <="]),
    (["section5", "--nmax", "1000"], ["--nmax must be <= 100"]),
    (["grid", "--resolution", "240km", "--cells", "10000000000", "--out", "x.nc"],
     ["--cells 10000000000", "memory"]),
])
def test_unbounded_options_have_limits(tmp_path, capsys, monkeypatch, argv, needles):
    monkeypatch.chdir(tmp_path)
    assert_clean_error(run_main(capsys, *argv, env={"SPHCVT_MEMORY_LIMIT": "8G"},
                                monkeypatch=monkeypatch), *needles)
    assert not list(tmp_path.iterdir())


def test_memory_limit_refuses_and_force_runs(points_dir, capsys, monkeypatch):
    env = {"SPHCVT_MEMORY_LIMIT": "20M"}
    assert_clean_error(sphcvt("voronoi", points_dir / "fib.npy", env=env),
                       "POINTS", "SPHCVT_MEMORY_LIMIT", "--force")
    forced = run_main(capsys, "voronoi", points_dir / "fib.npy", "--force", "--json", env=env,
                      monkeypatch=monkeypatch)
    assert forced.returncode == 0, forced.stderr
    assert "warning" in forced.stderr and "--force" in forced.stderr
    assert json.loads(forced.stdout)["n_cells"] == 100


def test_commands_that_read_a_mesh_estimate_it_too(tmp_path, capsys, monkeypatch):
    # check, cull and region read the whole file (7.8 / 6.1 / 2.6 kB per cell measured) and
    # had no estimate and no --force; region --scvt generated a global grid unannounced
    from sphcvt.cli import main

    mesh = tmp_path / "m.nc"
    assert main(["grid", "--resolution", "1500km", "--out", str(mesh), "--quiet"]) in (0, 3)
    env = {"SPHCVT_MEMORY_LIMIT": "20M"}
    for argv, flag in ((["check", mesh], "FILE"),
                       (["cull", mesh, "--mask", "land", "--out", tmp_path / "c.nc"], "GRID"),
                       (["region", mesh, "--circle", "0,0,2000", "--out", tmp_path / "r.nc"],
                        "GRID"),
                       (["region", "--scvt", "600,1200", "--circle", "0,0,2000", "--out",
                         tmp_path / "s.nc"], "--scvt 600,1200")):
        assert_clean_error(run_main(capsys, *argv, env=env, monkeypatch=monkeypatch),
                           flag, "SPHCVT_MEMORY_LIMIT", "--force")
    forced = run_main(capsys, "check", mesh, "--force", env=env, monkeypatch=monkeypatch)
    assert forced.returncode == 0 and "--force" in forced.stderr
    assert not (tmp_path / "c.nc").exists() and not (tmp_path / "r.nc").exists()


def test_ccvt_report_holds_its_estimate(tmp_path, capsys):
    rep = tmp_path / "r.json"
    proc = run_main(capsys, "ccvt", "-n", "40", "--tol", "1e-2", "--quiet", "--report", rep)
    assert proc.returncode == 0, proc.stderr
    est = json.loads(rep.read_text())["estimate"]
    assert est["n"] == 40 and 0 < est["seconds_low"] <= est["seconds_high"]
    assert est["memory_bytes"] < est["memory_available_bytes"]


# ------------------------------------------------------------------------------- item 5
def test_empty_npy_and_text_cell_width(points_dir, tmp_path, capsys):
    assert_clean_error(sphcvt("voronoi", points_dir / "empty.npy"), "POINTS", "empty")
    assert_clean_error(run_main(capsys, "ccvt", "--init", points_dir / "empty.npy"), "--init",
                       "empty")
    assert_clean_error(sphcvt("grid", "--cell-width", points_dir / "cw.nc", "--out",
                              tmp_path / "g.nc"), "--cell-width", "not a NetCDF file")


def test_unwritable_output_refused_before_the_work(tmp_path):
    ro = _read_only_folder(tmp_path)
    # each of these would run for minutes before writing: the check comes first
    for argv, flag in (
            (["ccvt", "-n", "200000", "--out", f"{ro}/p.npy"], "--out"),
            (["ccvt", "-n", "200000", "--report", f"{ro}/r.json"], "--report"),
            (["grid", "--resolution", "30km", "--out", f"{ro}/g.nc"], "--out"),
            (["grid", "--resolution", "30km", "--out", tmp_path / "g.nc", "--quality",
              f"{ro}/q.json"], "--quality"),
            (["demo", "--resolution", "30km", "--out", f"{ro}/demo"], "--out"),
            (["section5", "--nmax", "60", "--out", f"{ro}/s5"], "--out")):
        assert_clean_error(sphcvt(*argv, timeout=60), flag, "cannot be written")


# ------------------------------------------------------------------------------- item 6
@pytest.mark.parametrize("name, needles, forbidden", [
    ("nan.npy", ["NaN", "row 3"], ["radius"]),
    ("zero.npy", ["origin", "row 5"], ["np.float64", "radius of"]),
    ("text.npy", ["not a NumPy file", ".txt"], ["pickle"]),
    ("two.npz", [".npz", "'a'", "'b'"], ["utf-8"]),
    ("off.npy", ["--normalize", "1 of 100"], ["normalize=True", "np.float64"]),
])
def test_messages_name_the_real_problem(points_dir, name, needles, forbidden):
    line = assert_clean_error(sphcvt("voronoi", points_dir / name), *needles)
    for word in forbidden:
        assert word not in line


def test_cli_errors_name_flags_not_python_arguments(points_dir, capsys):
    for argv in (["ccvt", "--init", points_dir / "off.npy"],
                 ["analyze", points_dir / "off.npy", "--degree", "9"],
                 ["ccvt", "-n", "20", "--max-evals", "0"], ["ccvt", "-n", "20", "--radius", "0"],
                 ["grid", "--refine", "40,-100,1500,130,30", "--out", "x.nc"]):
        line = assert_clean_error(run_main(capsys, *argv), "--")
        for python_name in (r"normalize=True", r"np\.float64", r"max_evals",
                            r"(?<![-\w])radius must be", r"(?<![-\w])fine_km"):
            assert not re.search(python_name, line), line
    assert "--normalize" in assert_clean_error(run_main(capsys, "ccvt", "--init",
                                                        points_dir / "off.npy"))
    for argv in (["ccvt", "--init", points_dir / "off.npy"],):
        line = assert_clean_error(sphcvt(*argv), "--normalize")
        assert "normalize=True" not in line and "np.float64" not in line


def test_points_scipy_accepts_are_projected_with_one_warning(points_dir, tmp_path, capsys):
    proc = sphcvt("voronoi", points_dir / "rounded.npy", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["n_cells"] == 100
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "warning" in lines[0] and "projected" in lines[0]
    proc = run_main(capsys, "analyze", points_dir / "rounded.npy", "--degree", "9", "--samples",
                    "200", "--no-refine", "--json")
    assert proc.returncode == 0 and proc.stderr.count("projected") == 1
    rep = tmp_path / "r.json"
    proc = run_main(capsys, "ccvt", "--init", points_dir / "rounded.npy", "--tol", "1e-2",
                    "--quiet", "--report", rep)
    assert proc.returncode == 0 and proc.stderr.count("projected") == 1
    # a single-array .npz is read like a .npy
    proc = run_main(capsys, "voronoi", points_dir / "one.npz", "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout)["n_cells"] == 100


# ------------------------------------------------------------------------------- item 7
def test_output_extensions_honoured_or_refused(tmp_path, capsys):
    common = ["ccvt", "-n", "40", "--seed", "4", "--max-iter", "3", "--quiet"]
    assert sphcvt(*common, "--out", tmp_path / "p.txt").returncode == 3  # capped: status 3
    for name in ("p.npy", "p.csv"):
        assert run_main(capsys, *common, "--out", tmp_path / name).returncode == 3
    ref = np.load(tmp_path / "p.npy")
    assert (tmp_path / "p.npy").read_bytes()[:6] == b"\x93NUMPY"
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "p.txt"), ref)  # 17 digits: exact
    assert "," in (tmp_path / "p.csv").read_text().splitlines()[0]
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "p.csv", delimiter=","), ref)
    assert_clean_error(sphcvt(*common, "--out", tmp_path / "p.dat"), "--out", ".npy, .txt")
    assert_clean_error(run_main(capsys, *common, "--report", tmp_path / "r.txt"), "--report",
                       ".json")
    assert_clean_error(sphcvt("grid", "--resolution", "2000km", "--out", tmp_path / "x.txt"),
                       "--out", ".nc")
    assert not list(tmp_path.glob("p.dat*")) and not (tmp_path / "x.txt").exists()
    save = tmp_path / "fib.txt"
    proc = run_main(capsys, "analyze", "--family", "fibonacci", "--degree", "3", "--samples",
                    "100", "--no-refine", "--save", save)
    assert proc.returncode == 0 and np.loadtxt(save).shape == (16, 3)


# ------------------------------------------------------------------------------- item 8
COMMANDS = ("analyze", "ccvt", "check", "cull", "demo", "gcvt", "grid", "region", "section5",
            "voronoi")


def test_top_level_help_is_light_and_lists_commands():
    proc = sphcvt("--help")
    assert proc.returncode == 0
    for name in COMMANDS:
        assert name in proc.stdout
    assert "exit status" in proc.stdout and "example" in proc.stdout
    code = ("import sys; from sphcvt.cli import main; main(['--help'])")
    out = subprocess.run([sys.executable, "-c", code + "\n"], capture_output=True, text=True)
    assert out.returncode == 0
    code = ("import sys\nfrom sphcvt.cli import build_parser\nbuild_parser()\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'scipy', 'numba', "
            "'matplotlib', 'pyvista', 'netCDF4', 'tqdm'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"  # registration imports nothing heavy


@pytest.mark.parametrize("name", COMMANDS)
def test_subcommand_help_reads_well(name):
    text = sphcvt(name, "--help").stdout
    usage, _, rest = text.partition("\n\n")
    assert usage.startswith("usage: sphcvt " + name)
    assert len(rest.split("\n\n")[0]) > 80  # a description
    assert "example:\n  sphcvt " + name in text
    assert "(default: None)" not in text and "(default: [])" not in text
    for line in text.splitlines():
        assert line.count("default") <= 1, line
    assert "never show a progress bar (default" not in text.replace("\n", " ")


def test_help_tells_the_defaults_the_code_uses():
    from sphcvt.grids.resolution import refined_circle
    from sphcvt.optimize import StopRule

    grid = " ".join(sphcvt("grid", "--help").stdout.split())
    assert "default: max(10 (coarse - fine), coarse)" in grid
    for fine, coarse in ((30.0, 120.0), (100.0, 105.0)):
        cw = refined_circle(0.0, 0.0, 1000.0, fine, coarse)
        assert cw.spec["transition_km"] == max(10 * (coarse - fine), coarse)
    ccvt = " ".join(sphcvt("ccvt", "--help").stdout.split())
    stop = StopRule()
    assert f"cap on Voronoi evaluations (default: {stop.max_evals})" in ccvt
    assert f"tolerance on --criterion (default: {stop.tol})" in ccvt
    assert "lloyd, macqueen, plloyd" in ccvt  # the methods, listed from the registry


def test_n_means_the_count_everywhere_old_spellings_kept(tmp_path, capsys):
    from sphcvt.cli import build_parser

    parser = build_parser()
    for spelling in ("-n", "--n"):
        assert parser.parse_args(["ccvt", spelling, "256"]).n == 256
        args = parser.parse_args(["grid", "--resolution", "240km", "--out", "x.nc",
                                  spelling, "9000"])
        assert args.cells == 9000
    assert parser.parse_args(["grid", "--resolution", "240km", "--out", "x.nc", "--cells",
                              "12"]).cells == 12
    assert parser.parse_args(["analyze", "p.npy", "-n", "6"]).degree == 6  # old spelling
    assert not re.search(r"(?<![-\w])-n\b", sphcvt("analyze", "--help").stdout)  # hidden
    proc = run_main(capsys, "ccvt", "-n", "30", "--tol", "1e-2", "--quiet")
    assert proc.returncode == 0, proc.stderr


def test_section5_families_match_the_library():
    from sphcvt.cli.section5 import FAMILIES
    from sphcvt.interp.analysis import SWEEP_FAMILIES

    assert FAMILIES == SWEEP_FAMILIES


# ------------------------------------------------------------------------------- item 2
def test_unconverged_runs_say_so_and_exit_3(tmp_path, capsys):
    rep = tmp_path / "r.json"
    proc = sphcvt("ccvt", "-n", "50", "--max-evals", "2", "--quiet", "--report", rep,
                  "--out", tmp_path / "p.npy")
    assert proc.returncode == 3
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "not converged" in lines[0] and "--max-evals" in lines[0]
    assert json.loads(rep.read_text())["converged"] is False
    assert np.load(tmp_path / "p.npy").shape == (50, 3)  # the results are still written
    proc = run_main(capsys, "grid", "--resolution", "2500km", "--max-evals", "2", "--quiet",
                    "--out", tmp_path / "g.nc")
    assert proc.returncode == 3 and "not converged" in proc.stderr
    assert (tmp_path / "g.nc").exists()
    ok = run_main(capsys, "grid", "--resolution", "2500km", "--tol", "1e-2", "--quiet",
                  "--out", tmp_path / "g2.nc")
    assert ok.returncode == 0 and "not converged" not in ok.stderr


# ------------------------------------------------------------------------------- items 1, 2, 11
def test_demo_headless_quiet_honest(tmp_path):
    pytest.importorskip("pyvista")
    pytest.importorskip("matplotlib")
    env = {"DISPLAY": "", "WAYLAND_DISPLAY": "", "VTK_DEFAULT_OPENGL_WINDOW": ""}
    out = tmp_path / "demo"
    proc = sphcvt("demo", "--resolution", "2000km", "--max-evals", "2", "--out", out,
                  "--no-progress", "--quiet", env=env, timeout=300)
    assert proc.returncode == 3, proc.stderr  # two evaluations cannot reach 1e-6
    assert "bad X server" not in proc.stderr and "vtk" not in proc.stderr.lower()
    assert "Traceback" not in proc.stderr
    summary = json.loads((out / "demo_summary.json").read_text())
    assert summary["converged"] is False and "globe" in summary["pictures"], summary
    for key in ("map", "quality", "globe"):
        assert os.path.getsize(summary["pictures"][key]) > 10000
    quality = json.loads(open(summary["quality_report"]).read())["quality"]
    assert set(quality["verdict"]) >= {"acceptable", "checks", "problems", "advice"}
    # every stderr line is one of ours: not converged, or the quality verdict
    for line in proc.stderr.strip().splitlines():
        assert line.startswith("sphcvt demo: "), line


def test_library_accepts_what_scipy_accepts():
    import warnings

    from scipy.spatial import SphericalVoronoi

    from sphcvt.sphere.voronoi import SphereVoronoi, validate_sphere_points
    from sphcvt.tolerances import tol

    pts = np.round(fibonacci(200), 8)
    SphericalVoronoi(pts)  # scipy accepts them (relative threshold 1e-6)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = validate_sphere_points(pts)
        vor = SphereVoronoi(pts)
    assert len([w for w in caught if "projected" in str(w.message)]) == 2  # once per call
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, rtol=1e-15)
    assert vor.n_cells == 200
    far = fibonacci(200)
    far[9] *= 1.0 + 10 * tol.on_surface_project
    with pytest.raises(ValueError, match="off it") as exc:
        validate_sphere_points(far)
    assert "np.float64" not in str(exc.value)


def test_the_mesh_file_estimate_counts_cells_in_every_format(tmp_path):
    # a UGRID file's largest dimension is its edges: 1,920 "cells" for 642
    from sphcvt.cli import main
    from sphcvt.cli._budget import mesh_file_cells

    for fmt in ("mpas", "scrip", "ugrid"):
        out = tmp_path / f"g_{fmt}.nc"
        assert main(["grid", "--resolution", "920km", "--format", fmt, "--out", str(out),
                     "--quiet"]) in (0, 3)
        assert mesh_file_cells(out) == 642, fmt
    assert mesh_file_cells(tmp_path / "missing.nc") is None
