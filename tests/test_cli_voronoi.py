"""``sphcvt voronoi`` and the top-level command line."""

import json
import subprocess
import sys

import numpy as np
import pytest

from sphcvt.cli import main

from conftest import random_sphere


def test_help_lists_subcommands():
    out = subprocess.run([sys.executable, "-m", "sphcvt", "--help"], capture_output=True,
                         text=True, check=True).stdout
    assert "voronoi" in out and "demo" in out


def test_voronoi_json(tmp_path, capsys):
    p = tmp_path / "pts.npy"
    np.save(p, random_sphere(500, seed=1))
    assert main(["voronoi", str(p), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["n_cells"] == 500
    assert s["n_vertices"] == 2 * 500 - 4
    assert s["n_edges"] == 3 * 500 - 6
    assert abs(s["area_total"] - 4 * np.pi) < 1e-11
    assert 0 < s["area_min"] <= s["area_max"]
    assert s["seconds"] >= 0


def test_voronoi_text_file_and_radius(tmp_path, capsys):
    p = tmp_path / "pts.txt"
    np.savetxt(p, np.column_stack([random_sphere(30, seed=2) * 5, np.ones(30)]))
    assert main(["voronoi", str(p), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert np.isclose(s["radius"], 5.0) and np.isclose(s["area_total"], 100 * np.pi)


@pytest.mark.parametrize("content, message", [
    (np.zeros((5, 2)), "must hold an"),
    (random_sphere(3), "at least 4 points"),
    (np.vstack([random_sphere(5), random_sphere(5)]), "duplicate"),
])
def test_voronoi_bad_input_exit_2(tmp_path, capsys, content, message):
    p = tmp_path / "bad.npy"
    np.save(p, content)
    assert main(["voronoi", str(p), "--json"]) == 2
    assert message in capsys.readouterr().err


def test_voronoi_missing_file(capsys):
    assert main(["voronoi", "/nonexistent/x.npy"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_unknown_option_exit_2():
    with pytest.raises(SystemExit) as e:
        main(["voronoi"])
    assert e.value.code == 2
