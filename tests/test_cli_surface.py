"""``sphcvt ccvt --surface``: planar surfaces on the command line, same methods and report."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from sphcvt import Polygon
from sphcvt.cli import main
from sphcvt.surfaces import parse_surface

#: the installed console script (the real command a user runs)
SPHCVT = [shutil.which("sphcvt")] if shutil.which("sphcvt") else [sys.executable, "-m", "sphcvt"]

REPORT_KEYS = {"n", "method", "density", "seed", "iterations", "evaluations", "energy", "r_max",
               "r_rms", "grad_scaled", "seconds", "surface"}


@pytest.mark.parametrize("spec,area", [("square", 1.0), ("rect:2,0.5", 1.0),
                                       ("ngon:6,2", 1.5 * np.sqrt(3) * 4),
                                       ("polygon:0,0;3,0;0,4", 6.0)])
def test_parse_surface(spec, area):
    s = parse_surface(spec)
    assert isinstance(s, Polygon) and s.area == pytest.approx(area, rel=1e-14)
    assert parse_surface("sphere", radius=2.0).radius == 2.0


@pytest.mark.parametrize("method", ["lloyd", "plbfgs", "multilevel"])
def test_planar_ccvt_writes_n_by_2(tmp_path, method):
    out, rep = tmp_path / "p.npy", tmp_path / "r.json"
    rc = main(["ccvt", "--n", "60", "--surface", "ngon:8,2", "--method", method, "--tol", "1e-4",
               "--seed", "1", "--out", str(out), "--report", str(rep), "--quiet",
               "--no-progress"])
    assert rc == 0
    pts = np.load(out)
    assert pts.shape == (60, 2)
    report = json.loads(rep.read_text())
    assert REPORT_KEYS <= set(report) and report["surface"] == "ngon:8,2"
    ev = Polygon.regular(8, 2.0).evaluate(pts)
    assert report["energy"] == pytest.approx(ev.energy, rel=1e-10)


def test_init_points_on_a_planar_surface(tmp_path):
    start = Polygon.square().sample(30, None, 0)
    np.savetxt(tmp_path / "s.txt", start)
    out = tmp_path / "o.npy"
    assert main(["ccvt", "--init", str(tmp_path / "s.txt"), "--surface", "square",
                 "--max-iter", "3", "--method", "lloyd", "--out", str(out),
                 "--quiet"]) == 3  # stopped by --max-iter before --tol: exit status 3
    assert np.load(out).shape == (30, 2)


@pytest.mark.parametrize("argv,needle", [
    (["--surface", "polygon:0,0;1,0;0.2,0.2;0,1"], "not convex"),
    (["--surface", "polygon:0,0;1,0"], "at least 3 vertices"),
    (["--surface", "polygon:0,0;1,0;1,0;0,1"], "same point"),
    (["--surface", "rect:2"], "rect needs W,H"),
    (["--surface", "ngon:2.5,1"], "integer K"),
    (["--surface", "cube"], "--surface must be one of"),
    (["--surface", "square", "--radius", "3"], "radius applies to the sphere only"),
])
def test_bad_surfaces_exit_2(argv, needle):
    proc = subprocess.run([*SPHCVT, "ccvt", "--n", "20", *argv],
                          capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr and "Traceback" not in proc.stderr


def test_init_points_outside_the_polygon_exit_2(tmp_path):
    np.save(tmp_path / "s.npy", np.array([[0.5, 0.5], [2.0, 0.5], [0.1, 0.9]]))
    proc = subprocess.run([*SPHCVT, "ccvt", "--init",
                           str(tmp_path / "s.npy"), "--surface", "square"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "must lie in the polygon" in proc.stderr
    np.save(tmp_path / "t.npy", np.zeros((5, 3)))
    proc = subprocess.run([*SPHCVT, "ccvt", "--init",
                           str(tmp_path / "t.npy"), "--surface", "square"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "2 columns" in proc.stderr
