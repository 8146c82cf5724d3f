"""``sphcvt grid`` and ``sphcvt demo`` end to end (small grids), and bad input -> exit code 2."""

import json

import numpy as np
import pytest

from sphcvt.cli import main

pytest.importorskip("netCDF4")


def _run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out


@pytest.mark.parametrize("fmt", ["mpas", "scrip", "ugrid"])
def test_grid_quasi_uniform(tmp_path, capsys, fmt):
    out = tmp_path / f"g.{fmt}.nc"
    code, o = _run(["grid", "--resolution", "1500km", "--format", fmt, "--out", str(out),
                    "--max-evals", "3", "--no-progress", "--quality",
                    str(tmp_path / "q.json")], capsys)
    assert code == 3, o.err  # --max-evals 3: stopped before --tol (status 3)
    s = json.loads(o.out)
    assert out.exists() and s["invariants_ok"] and s["format"] == fmt
    assert s["generation"]["n_cells"] == s["quality"]["nCells"]
    assert json.loads((tmp_path / "q.json").read_text())["nCells"] == s["quality"]["nCells"]


def test_grid_refine_and_resume(tmp_path, capsys):
    out, ck = tmp_path / "rrm.nc", tmp_path / "ck.npz"
    args = ["grid", "--refine", "40,-100,1500,600,1800", "--out", str(out), "--max-evals", "3",
            "--checkpoint", str(ck), "--checkpoint-every", "1", "--no-progress", "--method",
            "lloyd"]
    code, o = _run(args, capsys)
    assert code == 3, o.err  # --max-evals 3: stopped before --tol (status 3)
    first = json.loads(o.out)["generation"]
    assert ck.exists() and first["start"] == "density"
    code, o = _run(args[:-2] + ["--max-evals", "6", "--resume", "--method", "lloyd"], capsys)
    assert code == 3, o.err  # --max-evals 6: stopped before --tol (status 3)
    second = json.loads(o.out)["generation"]
    assert second["start"] == "density (resumed)" and second["iterations"] == 5


def test_grid_cell_width_file(tmp_path, capsys):
    import netCDF4

    path = tmp_path / "cw.nc"
    lon = np.linspace(-180.0, 180.0, 37)
    lat = np.linspace(-90.0, 90.0, 19)
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("lat", len(lat))
        ds.createDimension("lon", len(lon))
        ds.createVariable("lat", "f8", ("lat",))[:] = lat
        ds.createVariable("lon", "f8", ("lon",))[:] = lon
        v = ds.createVariable("cellWidth", "f8", ("lat", "lon"))
        v[:] = 1200.0 + 600.0 * (np.abs(lat)[:, None] / 90.0) * np.ones((1, len(lon)))
        v.units = "km"
    code, o = _run(["grid", "--cell-width", str(path), "--out", str(tmp_path / "g.nc"),
                    "--max-evals", "3", "--no-progress"], capsys)
    assert code == 3, o.err  # --max-evals 3: stopped before --tol (status 3)
    s = json.loads(o.out)
    assert s["generation"]["width"]["kind"] == "lonlat-grid"


@pytest.mark.parametrize("argv, msg", [
    (["--resolution", "abc"], "resolution"),
    (["--refine", "40,-100,1500,30"], "--refine"),
    (["--refine", "40,-100,1500,130,30"], "FINE_KM"),
    (["--resolution", "1500km", "--resume"], "--checkpoint"),
    (["--resolution", "1500km", "--format", "scrip", "--ellipsoid"], "ellipsoid"),
    (["--cell-width", "/nonexistent/cw.nc"], "does not exist"),
])
def test_grid_bad_input(tmp_path, capsys, argv, msg):
    code, o = _run(["grid", *argv, "--out", str(tmp_path / "x.nc"), "--no-progress"], capsys)
    assert code == 2
    assert msg in o.err
    assert not (tmp_path / "x.nc").exists()


def test_demo_small(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    pytest.importorskip("pyvista")
    code, o = _run(["demo", "--out", str(tmp_path), "--resolution", "1000km", "--max-evals",
                    "3", "--no-progress"], capsys)
    assert code == 3, o.err  # --max-evals 3: stopped before --tol (status 3)
    s = json.loads(o.out)
    assert s["invariants_ok"] and s["nCells"] == 642  # the icosahedral level-3 start
    for key in ("mesh", "quality_report"):
        assert (tmp_path / s[key].split("/")[-1]).exists()
    assert {"map", "quality", "globe"} <= set(s["pictures"]), s["pictures"]
    for key in ("map", "quality", "globe"):
        if key in s["pictures"]:
            assert (tmp_path / s["pictures"][key].split("/")[-1]).stat().st_size > 10000
    assert json.loads((tmp_path / "demo_summary.json").read_text())["nCells"] == 642



def test_grid_max_evals_default_is_the_library_s():
    import argparse

    from sphcvt.cli import grid as cli_grid
    from sphcvt.grids.generate import GRID_MAX_EVALS

    parser = argparse.ArgumentParser()
    cli_grid.register(parser.add_subparsers())
    args = parser.parse_args(["grid", "--resolution", "240km", "--out", "x.nc"])
    assert args.max_evals == GRID_MAX_EVALS


def test_a_failed_export_keeps_the_optimized_generators(tmp_path, capsys, monkeypatch):
    """An export refused by the invariants (the 60-3 km mesh was, after 56 minutes, by a
    too-tight TRiSK floor) is exit 2 -- and the optimisation is not lost: the generators go
    to ``OUT.generators.npy`` (and a checkpoint, when there is one, is named for
    ``--resume``)."""
    import sphcvt.cli.grid as grid_cli
    from sphcvt.grids.invariants import MeshInvariantError

    seen = []

    def refuse(args, grid, width, counts):
        seen.append(np.array(grid.points))
        raise MeshInvariantError("mesh invariants failed: {'trisk_antisymmetry': ...}")

    monkeypatch.setattr(grid_cli, "_export", refuse)
    out = tmp_path / "g.nc"
    base = ["grid", "--resolution", "1500km", "--out", str(out), "--max-evals", "3",
            "--no-progress"]
    code, o = _run(base, capsys)
    assert code == 2 and "trisk_antisymmetry" in o.err and "Traceback" not in o.err
    kept = tmp_path / "g.nc.generators.npy"
    assert kept.exists() and str(kept) in o.err and "--resume" not in o.err
    assert np.array_equal(np.load(kept), seen[-1])  # exactly the optimized generators
    kept.unlink()
    ck = tmp_path / "ck.npz"
    code, o = _run(base + ["--checkpoint", str(ck), "--checkpoint-every", "1"], capsys)
    assert code == 2 and str(ck) in o.err and "--resume" in o.err
    assert np.array_equal(np.load(kept), seen[-1])  # saved with a checkpoint too


def test_grid_small_forced_cascade_count_is_exact(tmp_path, capsys):
    """``--method multilevel -n 13``: the coarse set is the 12-point minimum, its refinement
    makes 42, and the count is adjusted down to 13 (not refused)."""
    out = tmp_path / "g13.nc"
    code, o = _run(["grid", "--resolution", "1500km", "-n", "13", "--method", "multilevel",
                    "--max-evals", "20", "--out", str(out), "--no-progress"], capsys)
    assert code in (0, 3), o.err
    assert json.loads(o.out)["generation"]["n_cells"] == 13 and out.exists()


@pytest.mark.parametrize("fmt, nc, model", [("ugrid", "cdf5", "NETCDF3_64BIT_DATA"),
                                            ("scrip", "netcdf4", "NETCDF4")])
def test_netcdf_format_applies_to_ugrid_and_scrip(tmp_path, fmt, nc, model):
    # --netcdf-format was honoured for MPAS files only (UGRID stayed NETCDF4, SCRIP CDF-2)
    import netCDF4

    out = tmp_path / "g.nc"
    assert main(["grid", "--resolution", "960km", "--format", fmt, "--netcdf-format", nc,
                 "--out", str(out), "--quiet"]) == 0
    with netCDF4.Dataset(out) as ds:
        assert ds.data_model == model


def test_a_radius_in_the_wrong_unit_is_refused(capsys, tmp_path):
    # --radius is in metres: --radius 1 with 480 km cells gave a 4-cell tetrahedron, exit 0
    out = tmp_path / "t.nc"
    assert main(["grid", "--resolution", "480km", "--radius", "1", "--out", str(out)]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert "--radius" in err and "metres" in err


def test_seeds_of_a_variable_width_differ_and_no_warning(tmp_path, capsys):
    out = str(tmp_path / "g{seed}.nc")
    rc = main(["grid", "--refine", "40,-100,3000,700,1400", "--seeds", "0,1", "--max-evals",
               "6", "--no-progress", "--out", out])
    assert rc in (0, 3)
    assert "members are identical" not in capsys.readouterr().err
    assert (tmp_path / "g0.nc").read_bytes() != (tmp_path / "g1.nc").read_bytes()


def test_seeds_of_a_constant_width_with_a_sampling_method_are_not_called_identical(tmp_path,
                                                                                  capsys):
    out = str(tmp_path / "g{seed}.nc")
    rc = main(["grid", "--resolution", "1500km", "--method", "macqueen", "--seeds", "0,1",
               "--max-evals", "4", "--no-progress", "--quiet", "--out", out])
    assert rc in (0, 3)
    assert "members are identical" not in capsys.readouterr().err
    assert (tmp_path / "g0.nc").read_bytes() != (tmp_path / "g1.nc").read_bytes()
