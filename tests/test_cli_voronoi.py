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


def _table_variants(x):
    rows = [[f"{v:.17g}" for v in r] for r in x]
    return {
        "header.csv": "x,y,z\n" + "\n".join(",".join(r) for r in rows),     # pandas / Excel
        "bom.csv": "\ufeff" + "\n".join(",".join(r) for r in rows),       # Excel "CSV UTF-8"
        "semicolon.txt": "\n".join(";".join(r) for r in rows),            # European Excel
        "comma.xyz": "\n".join(",".join(r) for r in rows),                # commas, any name
        "percent.txt": "% made by octave\n" + "\n".join(" ".join(r) for r in rows),
        "tabs.tsv": "x\ty\tz\r\n" + "\r\n".join("\t".join(r) for r in rows) + "\r\n\r\n",
        "spacehead.csv": "x y z\n" + "\n".join(",".join(r) for r in rows),  # names, then commas
        # pandas' DataFrame.to_csv(): an unnamed index column first
        "pandas.csv": ",x,y,z\n" + "\n".join(f"{i}," + ",".join(r) for i, r in enumerate(rows)),
        # Fortran's double-precision exponents
        "fortran.txt": "\n".join(" ".join(f"{float(v):.16E}".replace("E", "D") for v in r)
                                 for r in rows),
    }


@pytest.mark.parametrize("name", sorted(_table_variants(np.eye(3))))
def test_text_tables_other_tools_write_are_read(tmp_path, name):
    from sphcvt.cli._common import load_points

    rng = np.random.default_rng(5)
    x = rng.normal(size=(30, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    path = tmp_path / name
    path.write_text(_table_variants(x)[name], encoding="utf-8")
    pts, w = load_points(path)
    if name == "fortran.txt":   # 17 significant digits written as 16 decimals of D
        np.testing.assert_allclose(pts, x, rtol=1e-15)
    else:
        np.testing.assert_array_equal(pts, x)
    assert w is None


def test_a_table_of_words_names_its_first_line(tmp_path):
    from sphcvt.cli._common import load_points
    from sphcvt.errors import InputError

    path = tmp_path / "words.txt"
    path.write_text("hello world\nfoo bar\n")
    with pytest.raises(InputError, match="after the column names 'hello world'"):
        load_points(path)


def test_a_data_row_with_a_bad_field_is_refused_not_dropped(tmp_path):
    # a first row with one non-number is data gone wrong, not column names: refused, where
    # taking it for a header would lose a point silently
    from sphcvt.cli._common import load_points
    from sphcvt.errors import InputError

    path = tmp_path / "bad.txt"
    path.write_text("1 0 0 x\n0 1 0\n0 0 1\n")
    with pytest.raises(InputError, match="first line is not all numbers"):
        load_points(path)


def test_points_within_the_tolerance_of_the_unit_sphere_on_both_sides(tmp_path, capsys):
    # points at 1 +- 5e-7: the median norm 0.9999995 put the outer ones 1.0e-6 off, and the
    # run was refused with "radius 1 ... off by more than 1e-06, up to 1e-06"
    from sphcvt.sphere.pointsets import fibonacci

    p = fibonacci(200)
    path = tmp_path / "o.npy"
    np.save(path, p * (1 + 5e-7 * np.sign(p[:, :1])))
    assert main(["voronoi", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["radius"] == 1.0 and "projected onto it" in captured.err


def test_surface_sphere_in_any_case_is_the_sphere(tmp_path, capsys):
    # audit (stop 36): 'Sphere' had taken the restricted-Voronoi path and refused --radius
    p = tmp_path / "pts.npy"
    np.save(p, random_sphere(50, seed=3) * 2)
    assert main(["voronoi", str(p), "--surface", "Sphere", "--radius", "2", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["n_cells"] == 50 and np.isclose(s["area_total"], 16 * np.pi)


def test_restricted_diagram_checks_the_size_first(tmp_path, capsys, monkeypatch):
    import sphcvt.cli._budget as budget

    p = tmp_path / "pts.npy"
    x = np.random.default_rng(0).uniform(-0.5, 0.5, (40, 2))
    np.save(p, np.column_stack([x[:, 0], x[:, 1], -x[:, 0] ** 2]))
    monkeypatch.setattr(budget, "available_memory", lambda: (1.0, "available"))
    assert main(["voronoi", str(p), "--surface", "developable"]) == 2
    err = capsys.readouterr().err
    assert "POINTS" in err and "--force" in err
