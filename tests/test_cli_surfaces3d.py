"""``sphcvt ccvt`` / ``sphcvt voronoi`` on the torus, the developable surface and meshes."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import sphcvt
from sphcvt import DevelopableSurface, Torus, TriangleMesh
from sphcvt.cli import main
from sphcvt.density import as_density
from sphcvt.surfaces import parse_surface

SPHCVT = [shutil.which("sphcvt")] if shutil.which("sphcvt") else [sys.executable, "-m", "sphcvt"]

REPORT_KEYS = {"n", "method", "density", "seed", "iterations", "evaluations", "energy", "r_max",
               "r_rms", "grad_scaled", "seconds", "surface"}


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory):
    import meshio

    v = sphcvt.icosahedral(2)
    path = tmp_path_factory.mktemp("mesh") / "ico.obj"
    meshio.write_points_cells(str(path), v, [("triangle", ConvexHull(v).simplices)])
    return path


def test_parse_surface_specs(mesh_file):
    assert parse_surface("torus") == Torus()
    t = parse_surface("torus:2,0.5")
    assert (t.R, t.r) == (2.0, 0.5)
    assert isinstance(parse_surface("developable"), DevelopableSurface)
    m = parse_surface(f"mesh:{mesh_file}")
    assert isinstance(m, TriangleMesh) and len(m.triangles) == 320
    for bad, needle in (("torus:1", "torus needs R,r"), ("torus:1,2", "r < R"),
                        ("mesh:", "mesh needs a file"), ("mesh:/no/such.obj", "does not exist")):
        with pytest.raises(ValueError, match=needle):
            parse_surface(bad, name="--surface")


def test_named_and_user_densities(tmp_path, monkeypatch):
    x = np.array([[0.3, -0.2, 0.1], [0.0, 0.5, 0.0]])
    np.testing.assert_allclose(as_density("exp20x2")(x), np.exp(-20 * x[:, 0] ** 2))
    np.testing.assert_allclose(as_density("exp5y")(x), np.exp(-5 * np.abs(x[:, 1])))
    (tmp_path / "mydens.py").write_text(
        "import numpy as np\ndef bump(x):\n    return 1 + x[:, 0] ** 2\nbump.maximum = 2.0\n")
    monkeypatch.chdir(tmp_path)
    d = as_density("mydens:bump")
    np.testing.assert_allclose(d(x), 1 + x[:, 0] ** 2)
    assert d.maximum == 2.0
    np.testing.assert_allclose(as_density(f"{tmp_path / 'mydens.py'}:bump")(x), d(x))
    for bad, needle in (("mydens:nothing", "has no attribute"), ("nosuchmod:f", "cannot import"),
                        ("1+x:2", "module:function")):
        with pytest.raises(ValueError, match=needle):
            as_density(bad)


@pytest.mark.parametrize("surface,density,method", [
    ("torus", "exp5y", "lbfgs"), ("developable", "exp20x2", "lloyd"),
    ("torus:1.5,0.5", "const", "multilevel"), ("mesh", "exp6z2", "plbfgs")])
def test_ccvt_on_3d_surfaces(tmp_path, mesh_file, surface, density, method):
    spec = f"mesh:{mesh_file}" if surface == "mesh" else surface
    out, rep = tmp_path / "p.npy", tmp_path / "r.json"
    rc = main(["ccvt", "--n", "40", "--surface", spec, "--density", density, "--method",
               method, "--tol", "1e-3", "--max-evals", "60", "--seed", "2", "--out", str(out),
               "--report", str(rep), "--quiet", "--no-progress"])
    assert rc in (0, 3)  # 3: stopped by --max-evals before --tol, results written
    pts = np.load(out)
    assert pts.shape == (40, 3)
    report = json.loads(rep.read_text())
    assert (rc == 0) == report["converged"]
    assert REPORT_KEYS <= set(report) and report["surface"] == spec
    s = parse_surface(spec)
    assert report["energy"] == pytest.approx(s.evaluate(pts, density).energy, rel=1e-9)
    assert report["energy"] < report["energy_start"]


def test_voronoi_summarises_a_restricted_diagram(tmp_path):
    z = Torus().sample(80, None, 3)
    np.save(tmp_path / "z.npy", z)
    proc = subprocess.run([*SPHCVT, "voronoi", "--surface", "torus", str(tmp_path / "z.npy"),
                           "--json"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["n_cells"] == 80 and s["empty_cells"] == 0
    assert s["area_total"] == pytest.approx(4 * np.pi**2 * 0.3, rel=1e-12)
    assert s["n_pieces"] >= s["n_triangles"]


def test_bad_input_exits_2_naming_the_argument(tmp_path, capsys):
    np.save(tmp_path / "off.npy", np.array([[1.3, 0, 0.1], [0, 1.3, 0.0], [-1.3, 0, 0.0]]))
    (tmp_path / "zero.py").write_text("import numpy as np\ndef f(x):\n    return 0 * x[:, 0]\n")
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    bad_mesh = tmp_path / "nm.obj"
    import meshio

    meshio.write_points_cells(str(bad_mesh), v, [("triangle", np.array(
        [[0, 1, 2], [0, 1, 3], [0, 1, 4]]))])
    cases = [
        (["ccvt", "--init", str(tmp_path / "off.npy"), "--surface", "torus"],
         "--init points must lie on the torus"),
        (["voronoi", "--surface", "torus", str(tmp_path / "off.npy")],
         "POINTS must lie on the torus"),
        (["ccvt", "--n", "20", "--surface", "developable", "--density",
          f"{tmp_path / 'zero.py'}:f"], "--density"),
        (["ccvt", "--n", "20", "--surface", f"mesh:{bad_mesh}"], "not a 2-manifold"),
        (["ccvt", "--n", "20", "--surface", "torus", "--density", "1 + x"], "--density"),
        (["ccvt", "--n", "20", "--surface", "torus:0.3,1"], "--surface"),
    ]
    for argv, needle in cases:
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse's own checks
            rc = exc.code
        assert rc == 2, argv
        err = capsys.readouterr().err
        assert needle in err and "error:" in err and "Traceback" not in err, err
        if "zero.py" in " ".join(argv):
            from sphcvt.sampling import PROBE_POINTS

            assert f"is zero at all {PROBE_POINTS} probe points" in err
    # and as the real command, without a traceback
    proc = subprocess.run([*SPHCVT, *cases[3][0]], capture_output=True, text=True)
    assert proc.returncode == 2 and "not a 2-manifold" in proc.stderr
    assert "Traceback" not in proc.stderr
