"""What the user gave is never overwritten or lost, and outputs and bad meshes are refused
before the work (audit of stop 33, helper-47): an output on an input, an unwritable
--picture, a mesh with indices out of range, a user metric that fails, a cascade deeper than
its count allows."""

import os
import shutil

import numpy as np
import pytest

from sphcvt.cli import main

from _grids_helpers import small_mesh, write_lonlat

netCDF4 = pytest.importorskip("netCDF4")


@pytest.fixture
def grid_file(tmp_path):
    from sphcvt.grids import write_mpas

    path = tmp_path / "g.nc"
    write_mpas(small_mesh(2), path)
    return path


def _err(capsys):
    return capsys.readouterr().err


@pytest.mark.parametrize("cmd", [["cull", "{g}", "--mask", "land", "--out", "{g}"],
                                 ["region", "{g}", "--circle", "0,0,3000", "--out", "{d}/./g.nc"]])
def test_cut_onto_its_own_grid_is_refused(grid_file, tmp_path, capsys, cmd):
    before = grid_file.read_bytes()
    args = [a.format(g=grid_file, d=tmp_path) for a in cmd]
    assert main(args) == 2
    assert "is the GRID input" in _err(capsys)
    assert grid_file.read_bytes() == before


def test_ccvt_onto_its_init_and_grid_onto_its_width_are_refused(tmp_path, capsys):
    rng = np.random.default_rng(0)
    x = rng.standard_normal((50, 3))
    p = tmp_path / "p.npy"
    np.save(p, x / np.linalg.norm(x, axis=1)[:, None])
    before = p.read_bytes()
    assert main(["ccvt", "--init", str(p), "--out", str(p), "--quiet"]) == 2
    assert "--init input" in _err(capsys) and p.read_bytes() == before
    cw = tmp_path / "cw.nc"
    write_lonlat(cw, np.linspace(-90, 90, 19), np.linspace(0, 350, 36), "cellWidth", 1500.0)
    before = cw.read_bytes()
    os.symlink(cw, tmp_path / "link.nc")   # the same file by another name
    assert main(["grid", "--cell-width", str(cw), "--out", str(tmp_path / "link.nc"),
                 "--quiet"]) == 2
    assert "--cell-width input" in _err(capsys) and cw.read_bytes() == before


def test_outputs_checked_before_the_cut(grid_file, tmp_path, capsys):
    out = tmp_path / "c.nc"
    for extra, said in ((["--picture", "/proc/x.png"], "--picture"),
                        (["--picture", str(tmp_path / "x.jpg")], "--picture"),
                        ([], None)):
        target = out if said is not None else tmp_path / "c.txt"
        code = main(["cull", str(grid_file), "--mask", "land", "--out", str(target), *extra])
        assert code == 2 and not target.exists()
        assert (said or "--out") in _err(capsys)


def test_a_mesh_with_bad_indices_is_refused_naming_them(grid_file, tmp_path, capsys):
    bad = tmp_path / "bad.nc"
    shutil.copy(grid_file, bad)
    with netCDF4.Dataset(bad, "a") as ds:
        ds["cellsOnCell"][0, 0] = 99999
    for cmd in (["cull", str(bad), "--mask", "land", "--out", str(tmp_path / "c.nc")],
                ["region", str(bad), "--circle", "0,0,2000", "--out", str(tmp_path / "r.nc")]):
        assert main(cmd) == 2
        err = _err(capsys)
        assert "cellsOnCell (1 outside 1..162)" in err and "Traceback" not in err


def test_gcvt_outputs_and_metric_errors(tmp_path, capsys):
    base = ["gcvt", "--domain", "square", "--K", "3", "--dx", "0.1"]
    assert main(base + ["--out", str(tmp_path / "a.npz"), "--report", str(tmp_path / "a.npz")]) == 2
    assert "--report" in _err(capsys)
    assert main(base + ["--out", "/proc/sphcvt/a.npz"]) == 2
    assert "--out" in _err(capsys)
    assert main(["gcvt", "--domain", f"mesh:{tmp_path / 'none.npz'}", "--K", "3"]) == 2
    assert "no such file" in _err(capsys)
    mod = tmp_path / "badmetric.py"
    mod.write_text("def g(p):\n    return p[:, 2]\n")   # a 2-D point has no p[:, 2]
    assert main(base + [f"--metric", f"riemann:{mod}:g"]) == 2
    err = _err(capsys)
    assert "raised IndexError" in err and "Traceback" not in err
    assert main(base + ["--max-iter", "0", "--quiet"]) == 3   # stopped before --tol, as ccvt


@pytest.mark.parametrize("levels", [3, 5, 12])
def test_too_deep_a_cascade_is_refused_at_once(tmp_path, capsys, levels):
    # 100 generators: 12 coarse ones refined twice already make 162 (levels=12 used to run
    # towards 2e8 generators; 5 ended in numpy's "larger sample than population")
    assert main(["ccvt", "-n", "100", "--method", "multilevel", "-O", f"levels={levels}",
                 "--out", str(tmp_path / "o.npy"), "--quiet"]) == 2
    assert "use levels <= 2" in _err(capsys)


def test_flags_named_and_ranges_checked(tmp_path, capsys, grid_file):
    out = str(tmp_path / "a.npy")
    cases = [
        (["ccvt", "-n", "50", "--radius", "1e300", "--out", out], "--radius must lie in"),
        (["ccvt", "-n", "50", "--surface", "rect:0,1", "--out", out], "--surface 'rect:0,1'"),
        (["ccvt", "-n", "50", "--surface", "ngon:2,1", "--out", out], "--surface 'ngon:2,1'"),
        (["ccvt", "-n", "50", "--method", "plloyd", "-O", "q=-5", "--out", out], "-O q must"),
        (["grid", "--refine", "40,-100,30000,300,1200", "--out", str(tmp_path / "r.nc")],
         "covers the whole sphere"),
        (["grid", "--resolution", "2000km", "--periodic", "x", "--out", str(tmp_path / "r.nc")],
         "--periodic applies to --planar-hex only"),
        (["region", str(grid_file), "--circle", "0,0,2000", "--cells", "100",
          "--out", str(tmp_path / "r.nc")], "--cells applies to --scvt only"),
        (["region", "--scvt", "400,1200", "--circle", "0,0,2000", "--cells", "0",
          "--out", str(tmp_path / "r.nc")], "--cells must be >= 4"),
    ]
    for argv, said in cases:
        assert main(argv) == 2, argv
        assert said in _err(capsys), argv
    assert not list(tmp_path.glob("r.nc")) and not list(tmp_path.glob("a.npy"))


def test_a_fine_width_the_transition_hides_is_warned_of(capsys):
    # 100 km in a 500 km circle under the default 11,000 km transition: 113.8 km at the centre
    from sphcvt.cli.grid import width_from_args
    import argparse

    args = argparse.Namespace(resolution=None, cell_width=None, preset=None,
                              refine="40,-100,500,100,1200", transition_km=None, quiet=False)
    w = width_from_args(args, 6371229.0)
    assert w.h_min == pytest.approx(113.8, abs=0.1)
    assert "not FINE_KM 100" in _err(capsys)
    args.refine = "40,-100,4500,15,60"   # the 60-15 km grid reaches its 15 km
    width_from_args(args, 6371229.0)
    assert _err(capsys) == ""


def test_complex_density_grid_values_are_refused():
    from sphcvt.density import LonLatGridDensity

    lon, lat = np.linspace(0, 350, 36), np.linspace(-90, 90, 19)
    with pytest.raises(TypeError, match="must be real"):
        LonLatGridDensity(lon, lat, np.ones((19, 36)) + 1j)


def test_sizes_refused_with_their_flag(tmp_path, capsys):
    from sphcvt.cli._budget import format_seconds
    from sphcvt.surfaces import Polygon

    assert main(["grid", "--planar-hex", "1000000,1000000,1000", "--out",
                 str(tmp_path / "p.nc")]) == 2
    assert "--planar-hex 1000000,1000000,1000 means about" in _err(capsys)
    assert main(["ccvt", "--surface", "ngon:1000000,1", "-n", "50",
                 "--out", str(tmp_path / "a.npy")]) == 2
    assert "more than the 10,000 allowed" in _err(capsys)
    assert format_seconds(3e25) == "forever" and format_seconds(7200) == "2 h"
    # the duplicate test of a large polygon is a k-d tree's, not k^2 pairs
    p = Polygon.regular(10_000)
    assert p.area == pytest.approx(np.pi, rel=1e-6)
    with pytest.raises(ValueError, match="vertices 0 and 3 of the polygon are the same"):
        Polygon([[0, 0], [1, 0], [1, 1], [0, 1e-13], [0, 1]])


def test_messages_say_what_is_wrong(capsys):
    from sphcvt.grids.quality import _below
    from sphcvt.optimize import run

    assert _below(0.4996, 0.5) == "0.4996" and _below(0.33, 0.5) == "0.33"  # not "0.50 < 0.5"
    for bad in (100.0, True, 2.5):
        with pytest.raises(TypeError, match="generator count"):
            run("lloyd", bad)
    assert main(["analyze"]) == 2
    assert "give POINTS (a point file) or --family NAME" in _err(capsys)


def test_default_out_that_is_the_input_is_refused(tmp_path, capsys, monkeypatch):
    # without --out, cull writes culled_mesh.nc into the current folder: a GRID of that name
    # must not be replaced by its own cut (helper-48)
    from sphcvt.grids import write_mpas

    monkeypatch.chdir(tmp_path)
    write_mpas(small_mesh(2), tmp_path / "culled_mesh.nc")
    before = (tmp_path / "culled_mesh.nc").read_bytes()
    assert main(["cull", "culled_mesh.nc", "--mask", "land"]) == 2
    assert "--out (default)" in _err(capsys)
    assert (tmp_path / "culled_mesh.nc").read_bytes() == before


def test_stale_part_files_ignore_non_ascii_digits(tmp_path):
    from sphcvt.grids.partition import stale_part_files

    (tmp_path / "graph.info.part.\u00b2").write_text("0\n")   # '²'.isdigit() is True
    (tmp_path / "graph.info.part.3").write_text("0\n")
    assert [os.path.basename(p) for p in stale_part_files(tmp_path, "graph.info", 162)] == \
        ["graph.info.part.3"]


def test_surfaces_outside_the_lengths_the_energies_hold_are_refused(tmp_path, capsys):
    # a mesh scaled by 1e80 "converged" with energy inf at once (exit 0); Torus(1, 0.99)
    # asked for 1.47 TiB (helper-49)
    import sphcvt
    from sphcvt.surfaces import Interval, Polygon

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]])
    for s in (1e80, 1e-80):
        with pytest.raises(ValueError, match="scale the mesh"):
            sphcvt.TriangleMesh(V * s, F)
    sphcvt.TriangleMesh(V * 1e6 + 1e6, F)   # far from the origin, but within range
    with pytest.raises(ValueError, match="R must lie in"):
        sphcvt.Torus(1e100, 3e99)
    with pytest.raises(ValueError, match="39,889,344 triangles"):
        sphcvt.Torus(1, 0.99)
    with pytest.raises(ValueError, match="triangles"):
        sphcvt.Torus(resolution=1e-9)
    with pytest.raises(ValueError, match="size"):
        Polygon.rectangle(1e300, 1e300)
    with pytest.raises(ValueError, match="length b - a"):
        Interval(0, 1e308)
    assert main(["ccvt", "--surface", "torus:1,0.99", "-n", "10",
                 "--out", str(tmp_path / "a.npy")]) == 2
    assert "--surface 'torus:1,0.99'" in _err(capsys)


def test_newton_without_a_hessian_and_one_line_warnings(tmp_path, capsys):
    import warnings

    from sphcvt.cli import _one_line_warning
    from sphcvt.errors import ProjectionWarning

    assert main(["ccvt", "--surface", "torus", "-n", "30", "--method", "newton",
                 "--out", str(tmp_path / "a.npy")]) == 2
    assert "method 'newton' needs the exact Hessian" in _err(capsys)
    fmt = _one_line_warning("sphcvt voronoi")
    assert fmt(ProjectionWarning("projected"), ProjectionWarning, "f.py", 1) == \
        "sphcvt voronoi: warning: projected\n"
    assert fmt(RuntimeWarning("overflow"), RuntimeWarning, "f.py", 1) == \
        "sphcvt voronoi: warning: RuntimeWarning: overflow\n"
    before = warnings.formatwarning
    main(["analyze"])   # the command line restores Python's formatter afterwards
    assert warnings.formatwarning is before
    capsys.readouterr()


def test_section5_measures_say_what_they_need(tmp_path, capsys):
    # helper-50: weights of too few points did not sum to 4 pi, a Lebesgue constant fell below
    # 1, the degree had no bound, kernel_matrix took any vectors
    from sphcvt.interp import kernel_matrix, lebesgue_constant
    from sphcvt.interp.kernel import MAX_DEGREE
    from sphcvt.quadrature import interpolatory_weights
    from sphcvt.sphere.pointsets import icosahedral

    x = icosahedral(0)   # 12 points: degree 2 has dimension 9, degree 3 has 16
    with pytest.raises(ValueError, match=r"needs k = \(n\+1\)\^2 = 16 points"):
        interpolatory_weights(x, 3)
    lam = lebesgue_constant(x, 40, samples=200, refine=False)
    assert lam.sampled >= 1.0 and lam.samples == 200   # the nodes are candidates too
    with pytest.raises(ValueError, match=f"degree must be <= {MAX_DEGREE:,}"):
        lebesgue_constant(x, 2**40)
    with pytest.raises(ValueError, match="unit sphere"):
        kernel_matrix(3 * x, x, 3)
