"""``sphcvt ccvt``: outputs, report, bad arguments (exit code 2), progress bar."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.cli.ccvt import parse_option
from sphcvt.optimize import METHODS, StopRule, run
from sphcvt.optimize.lloyd import lloyd
from sphcvt.sphere.energy import evaluate
from sphcvt.sphere.pointsets import uniform_random

REPORT_KEYS = {"n", "method", "density", "seed", "iterations", "evaluations", "energy", "r_max",
               "r_rms", "grad_scaled", "grad_sqrt_scaled", "seconds"}


@pytest.mark.parametrize("method", ["lloyd", "macqueen", "plloyd"])
def test_outputs_and_report(tmp_path, method, capsys):
    out, rep = tmp_path / "sub" / "points.npy", tmp_path / "report.json"
    rc = main(["ccvt", "--n", "64", "--density", "exp3pole", "--method", method, "--seed", "3",
               "--max-iter", "5", "--out", str(out), "--report", str(rep)])
    assert rc == 3  # stopped by --max-iter before reaching --tol: results written, status 3
    pts = np.load(out)
    assert pts.shape == (64, 3) and pts.dtype == np.float64
    report = json.loads(rep.read_text())
    assert REPORT_KEYS <= set(report)
    assert report["n"] == 64 and report["method"] == method and report["seed"] == 3
    assert report["density"] == "exp3pole" and report["iterations"] == 5
    assert report["converged"] is False
    ev = evaluate(pts, "exp3pole", degree=report["degree"])
    assert report["energy"] == pytest.approx(ev.energy, rel=1e-12)
    assert report["r_rms"] == pytest.approx(ev.r_rms, rel=1e-10)
    captured = capsys.readouterr()
    assert json.loads(captured.out) == report  # the same report on stdout
    assert "not converged" in captured.err
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]  # atomic writes


def test_matches_library_and_is_reproducible(tmp_path):
    a, b = tmp_path / "a.npy", tmp_path / "b.npy"
    for path in (a, b):
        assert main(["ccvt", "--n", "50", "--seed", "7", "--tol", "1e-3", "--quiet",
                     "--out", str(path)]) == 0
    np.testing.assert_array_equal(np.load(a), np.load(b))
    # the default method is "auto"; the command runs exactly the library's optimizer
    lib = run("auto", 50, None, rng=np.random.default_rng(7), stop=StopRule(tol=1e-3))
    np.testing.assert_array_equal(np.load(a), lib.points)
    assert main(["ccvt", "--n", "50", "--seed", "7", "--tol", "1e-3", "--quiet", "--method",
                 "lloyd", "--out", str(a)]) == 0
    lib = lloyd(50, rng=np.random.default_rng(7), stop=StopRule(tol=1e-3))
    np.testing.assert_array_equal(np.load(a), lib.points)


def test_init_points_and_method_options(tmp_path):
    start = uniform_random(40, 2)
    np.save(tmp_path / "start.npy", start * 3.0)
    rep = tmp_path / "r.json"
    assert main(["ccvt", "--init", str(tmp_path / "start.npy"), "--normalize", "--method",
                 "plloyd", "-O", "q=4000", "--option", "alpha1=0.25", "--max-iter", "2",
                 "--quiet", "--report", str(rep)]) == 3  # --max-iter 2: not converged
    report = json.loads(rep.read_text())
    assert report["options"] == {"q": 4000, "alpha1": 0.25}
    assert report["info"]["q"] == 4000 and report["info"]["alpha2"] == 0.75
    assert report["start"].endswith("start.npy")


def test_parse_option_values():
    assert parse_option("q=100") == ("q", 100)
    assert parse_option("move-tol=0.5") == ("move_tol", 0.5)
    assert parse_option("sampling=procedure1") == ("sampling", "procedure1")
    assert parse_option("max_count=None") == ("max_count", None)


@pytest.mark.parametrize("argv, message", [
    (["--n", "3"], "--n must be >= 4"),
    (["--n", "20", "--seed", "-1"], "--seed must be >= 0"),
    (["--n", "20", "--tol", "-1"], "tol must be"),
    (["--n", "20", "--max-evals", "0"], "--max-evals must be"),
    (["--n", "20", "--radius", "0"], "radius"),
    (["--n", "20", "-O", "q=5"], "does not take option(s) q"),
    (["--n", "20", "-O", "noequals"], "KEY=VALUE"),
    (["--n", "20", "-O", "rng=3"], "not allowed"),
    (["--n", "20", "--method", "plloyd", "-O", "q=0"], "q must be"),
    (["--init", "missing.npy"], "does not exist"),
])
def test_bad_arguments_exit_2(argv, message, capsys):
    assert main(["ccvt", *argv]) == 2
    assert message in capsys.readouterr().err


def test_argparse_errors_exit_2(capsys):
    for argv in (["ccvt"], ["ccvt", "--n", "20", "--density", "nope"],
                 ["ccvt", "--n", "20", "--method", "nope"], ["ccvt", "--n", "x"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
    capsys.readouterr()


def test_subprocess_progress_bar_and_exit_code(tmp_path):
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    ok = subprocess.run([sys.executable, "-m", "sphcvt", "ccvt", "--n", "30", "--max-iter",
                         "3", "--progress", "--quiet", "--out", str(tmp_path / "p.npy")],
                        capture_output=True, text=True, env=env, timeout=120)
    assert ok.returncode == 3, ok.stderr  # stopped by --max-iter: not converged
    assert "ccvt auto" in ok.stderr  # the tqdm bar, forced on although stderr is a pipe
    assert "r_rms=" in ok.stderr and "/it" in ok.stderr  # the residual and its observed rate
    quiet = subprocess.run([sys.executable, "-m", "sphcvt", "ccvt", "--n", "30", "--max-iter",
                            "3", "--quiet"], capture_output=True, text=True, env=env,
                           timeout=120)
    assert quiet.returncode == 3 and quiet.stdout == ""
    assert quiet.stderr.startswith("sphcvt ccvt: warning: not converged")
    assert len(quiet.stderr.splitlines()) == 1
    bad = subprocess.run([sys.executable, "-m", "sphcvt", "ccvt", "--n", "2"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode == 2 and "--n must be >= 4" in bad.stderr


def test_a_user_density_that_raises_is_a_clear_error(tmp_path, monkeypatch, capsys):
    # module:function densities run the user's code: an exception there is one line naming
    # --density and the exception, exit 2 (it was a traceback)
    (tmp_path / "userdens.py").write_text("def boom(x):\n    raise RuntimeError('user bug')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["ccvt", "-n", "30", "--density", "userdens:boom",
                 "--out", str(tmp_path / "p.npy")]) == 2
    err = capsys.readouterr().err
    assert "--density" in err and "RuntimeError: user bug" in err and "Traceback" not in err


def test_resume_names_what_changed_and_that_init_is_not_used(tmp_path, capsys):
    ck = tmp_path / "ck.npz"
    out = str(tmp_path / "p.npy")
    assert main(["ccvt", "-n", "2000", "--checkpoint", str(ck), "--max-evals", "15",
                 "--out", out]) == 3
    capsys.readouterr()
    assert main(["ccvt", "-n", "1000", "--checkpoint", str(ck), "--resume", "--out", out]) == 2
    assert "written for n = 2000, not 1000" in capsys.readouterr().err
    assert main(["ccvt", "-n", "2000", "--density", "exp6z2", "--checkpoint", str(ck),
                 "--resume", "--out", out]) == 2
    assert "density = 'const', not 'exp6z2'" in capsys.readouterr().err
    assert main(["ccvt", "-n", "2000", "--seed", "5", "--checkpoint", str(ck), "--resume",
                 "--out", out]) == 2
    assert "--seed: checkpoint" in capsys.readouterr().err
    import numpy as np

    np.save(tmp_path / "z.npy", np.load(out))
    rc = main(["ccvt", "--init", str(tmp_path / "z.npy"), "--checkpoint", str(ck),
               "--resume", "--max-evals", "20", "--out", out])
    err = capsys.readouterr().err
    assert rc in (0, 3) and "--init" in err and "not used" in err


def test_too_few_sites_get_one_message(capsys):
    for n in ("0", "3"):
        assert main(["ccvt", "-n", n]) == 2
        assert "--n must be >= 4" in capsys.readouterr().err
