"""``sphcvt analyze`` and ``sphcvt section5``."""

import csv
import json
import math
import shutil

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.sphere.pointsets import fibonacci

from _interp_helpers import TETRAHEDRON, maxdet

KEYS = ("k", "degree", "mesh_norm", "mesh_norm_sampled", "lebesgue", "lebesgue_sampled",
        "w_min", "w_max", "w_sum", "cond", "seconds")


def test_analyze_npy_json(tmp_path, capsys):
    p = tmp_path / "tet.npy"
    np.save(p, TETRAHEDRON)
    assert main(["analyze", str(p), "--degree", "1", "--samples", "3000", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in KEYS:
        assert key in out
    assert out["k"] == 4 and out["degree"] == 1
    assert out["mesh_norm"] == pytest.approx(math.acos(1 / 3), abs=1e-14)
    assert out["mesh_norm_sampled"] <= out["mesh_norm"]
    assert out["lebesgue"] == pytest.approx(2.0, abs=1e-6)
    assert out["w_min"] == pytest.approx(1.0) and out["w_max"] == pytest.approx(1.0)
    assert out["w_sum"] == pytest.approx(4 * math.pi)
    assert out["warnings"] == []


def test_analyze_four_column_text_reports_weight_difference(tmp_path, capsys):
    pts, w = maxdet(6)
    p = tmp_path / "md6.txt"
    np.savetxt(p, np.column_stack([pts, w]), fmt="%.17g")
    # degree inferred from k = 49
    assert main(["analyze", str(p), "--samples", "2000", "--no-refine", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["degree"] == 6
    assert out["w_file_max_diff"] < 1e-12
    assert out["lebesgue"] == out["lebesgue_sampled"]  # --no-refine
    # plain text output too
    assert main(["analyze", str(p), "--samples", "500", "--no-refine"]) == 0
    assert "mesh_norm" in capsys.readouterr().out


def test_analyze_warns_on_ill_conditioned_points(tmp_path, capsys):
    # four points within 1e-7 of the equator: z nearly vanishes at every node (degree 1)
    a = np.array([[1, 0, 1e-7], [0, 1, -1e-7], [-1, 0, 1e-7], [0, -1, -1e-7]])
    p = tmp_path / "flat.npy"
    np.save(p, a / np.linalg.norm(a, axis=1)[:, None])
    assert main(["analyze", str(p), "--degree", "1", "--samples", "500", "--no-refine",
                 "--json"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["cond"] > 1e12
    assert out["warnings"] and "cond(G)" in out["warnings"][0]
    assert "warning" in captured.err and "cond(G)" in captured.err
    # too flat for a Voronoi diagram, but the mesh norm is defined: the poles, pi/2 away to the
    # size of the flatness (the sampled estimate is below it)
    assert out["mesh_norm"] == pytest.approx(math.pi / 2, abs=1e-6)
    assert "mesh_norm_note" not in out and out["mesh_norm_sampled"] <= out["mesh_norm"] + 1e-12


def test_analyze_bad_input(tmp_path, capsys):
    p = tmp_path / "fib.npy"
    np.save(p, fibonacci(20))
    assert main(["analyze", str(p), "--json"]) == 2  # 20 is not a square and no --degree
    assert "square" in capsys.readouterr().err
    assert main(["analyze", str(p), "--degree", "2"]) == 2  # 20 points > dimension 9
    assert main(["analyze", str(tmp_path / "missing.npy"), "--degree", "3"]) == 2
    np.save(p, 2 * fibonacci(16))
    assert main(["analyze", str(p), "--degree", "3"]) == 2  # off the unit sphere
    assert main(["analyze", str(p), "--degree", "3", "--normalize", "--samples", "300",
                 "--no-refine"]) == 0
    assert main(["analyze", str(p), "--degree", "3", "--samples", "0"]) == 2


def test_analyze_a_generated_family(tmp_path, capsys):
    save = tmp_path / "ccvt.npy"
    assert main(["analyze", "--family", "ccvt", "--degree", "4", "--samples", "2000", "--json",
                 "--save", str(save)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["family"] == "ccvt" and out["k"] == 25 and out["weights_positive"]
    assert np.load(save).shape == (25, 3)
    assert main(["analyze", "--family", "icosahedral", "--degree", "4"]) == 2  # 25 != 10*4^L+2
    assert main(["analyze", "--family", "ccvt"]) == 2  # no --degree
    assert main(["analyze", str(save), "--family", "ccvt", "--degree", "4"]) == 2
    assert main(["analyze"]) == 2


def test_section5_command_writes_csv_json(tmp_path, capsys):
    fams = "ccvt,fibonacci,icosahedral,maxdet_file"
    (tmp_path / "fig5_1.png").write_bytes(b"an earlier run's figure")
    assert main(["section5", "--nmax", "3", "--families", fams, "--samples", "3000",
                 "--out", str(tmp_path), "--no-plots", "--quiet", "--save-points"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    # --no-plots leaves the earlier figure (the user's file) and says it is not this run's
    assert (tmp_path / "fig5_1.png").read_bytes() == b"an earlier run's figure"
    assert "fig5_1.png" in captured.err and "earlier run" in captured.err
    assert summary["earlier_figures"] == [str(tmp_path / "fig5_1.png")]
    assert summary["claims"]["ccvt"]["weights_positive_all_n"]
    with open(tmp_path / "section5.csv") as fh:
        rows = list(csv.DictReader(fh))
    ccvt = [r for r in rows if r["family"] == "ccvt"]
    assert [int(r["degree"]) for r in ccvt] == [1, 2, 3]
    assert all(float(r["h_np1"]) > 2.2 for r in ccvt)
    assert any(r["family"] == "icosahedral" and r["k"] == "12" for r in rows)
    doc = json.loads((tmp_path / "section5.json").read_text())
    assert doc["differences_from_paper"] and doc["meta"]["nmax"] == 3
    assert np.load(tmp_path / "points" / "ccvt_n03.npy").shape == (16, 3)
    assert main(["section5", "--nmax", "2", "--families", "hexagons"]) == 2
    assert main(["section5", "--nmin", "0"]) == 2


def test_section5_plots(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    assert main(["section5", "--nmax", "2", "--families", "ccvt,random", "--samples", "1000",
                 "--out", str(tmp_path), "--quiet", "--no-refine"]) == 0
    for name in ("fig5_1.png", "fig5_2.png", "fig5_3.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave nothing behind
    shutil.rmtree(tmp_path)


def test_fewer_points_than_the_degree_needs_are_refused(tmp_path, capsys):
    # 50 points at degree 120 gave a "Lebesgue constant" of 0.18 and weights summing to 0.04
    # with exit 0; a square count names the degree that fits
    import numpy as np

    x = np.random.default_rng(0).normal(size=(49, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    np.save(tmp_path / "p.npy", x)
    assert main(["analyze", str(tmp_path / "p.npy"), "--degree", "12", "--samples", "50"]) == 2
    err = capsys.readouterr().err
    assert "--degree 12 needs (N+1)^2 = 169" in err and "--degree 6" in err
