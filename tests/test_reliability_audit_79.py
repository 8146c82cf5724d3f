"""Helper-79's audit of checkpoints and outputs."""

import json
import os

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.grids import write_mpas

from _grids_helpers import small_mesh


def test_region_default_out_never_overwrites_its_grid(tmp_path, monkeypatch, capsys):
    """``region GRID --circle ...`` names its output <name>.grid.nc: a GRID called so had
    been replaced by its own cut (exit 0)."""
    monkeypatch.chdir(tmp_path)
    write_mpas(small_mesh(2), "circle.grid.nc")
    before = open("circle.grid.nc", "rb").read()
    assert main(["region", "circle.grid.nc", "--circle", "10,20,2000", "--quiet"]) == 2
    assert "GRID" in capsys.readouterr().err
    assert open("circle.grid.nc", "rb").read() == before


def test_grid_resume_compares_n_with_the_first_runs_count():
    """A first run without -n stores its resolution-driven count as n; an -n that differs had
    been ignored on resume."""
    from sphcvt.grids.generate import _sidecar_differences

    sig = json.dumps({"radius": 1.0, "width": {"w": 1}})
    stored = {"signature": sig, "method": "m", "options": {}, "seed": 0, "n": 2957,
              "n_cells": None}
    diff = _sidecar_differences(stored, sig=sig, method="m", options={}, seed=0, n_cells=3000)
    assert diff and "2957" in diff[0] and "-n" in diff[0]
    assert _sidecar_differences(stored, sig=sig, method="m", options={}, seed=0,
                                n_cells=2957) == []
    assert _sidecar_differences(stored, sig=sig, method="m", options={}, seed=0) == []


def test_write_protected_out_is_refused(tmp_path, capsys):
    """The atomic rename had replaced a 0444 file (and made it writable)."""
    out = tmp_path / "keep.npy"
    np.save(out, np.zeros((3, 3)))
    os.chmod(out, 0o444)
    before = out.read_bytes()
    try:
        assert main(["ccvt", "-n", "50", "--quiet", "--out", str(out)]) == 2
        assert "write-protected" in capsys.readouterr().err
        assert out.read_bytes() == before
    finally:
        os.chmod(out, 0o644)


def test_rerun_without_resume_warns_before_replacing_a_checkpoint(tmp_path, capsys):
    ck, out = tmp_path / "ck.npz", tmp_path / "a.npy"
    args = ["ccvt", "-n", "200", "--max-evals", "10", "--checkpoint", str(ck), "--out", str(out)]
    main(args)
    assert ck.exists() and "earlier run" not in capsys.readouterr().err
    main(args)
    assert "holds an earlier run's checkpoint" in capsys.readouterr().err
    main(args + ["--resume"])
    assert "earlier run" not in capsys.readouterr().err


def test_checkpoint_with_a_broken_order_is_refused_on_resume(tmp_path):
    """perm[:] = 0 had run the whole optimisation, then an IndexError came out of finish()."""
    from sphcvt.errors import InputError
    from sphcvt.optimize import StopRule, run
    from sphcvt.optimize.checkpoint import load_checkpoint, save_checkpoint

    ck = tmp_path / "ck.npz"
    run("lloyd", 300, "exp6z2", rng=1, degree=4, stop=StopRule(tol=1e-9, max_evals=6),
        checkpoint=ck, checkpoint_every=1)
    meta, arrays = load_checkpoint(ck)
    arrays = dict(arrays)
    arrays["perm"] = np.zeros_like(arrays["perm"])
    save_checkpoint(ck, meta, arrays)
    with pytest.raises(InputError, match="permutation"):
        run("lloyd", 300, "exp6z2", rng=1, degree=4, stop=StopRule(tol=1e-9, max_evals=12),
            checkpoint=ck, resume=True)
