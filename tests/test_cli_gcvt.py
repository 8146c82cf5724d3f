"""``sphcvt gcvt``: report keys, outputs, and exit code 2 naming the flag for bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sphcvt.cli import main

KEYS = {"centroids", "masses", "weights", "iterations", "energy", "nodes", "seconds"}


def test_lshape_chebyshev_report_and_outputs(tmp_path, capsys):
    rep, out = tmp_path / "r.json", tmp_path / "cells.npz"
    rc = main(["gcvt", "--domain", "lshape", "--metric", "chebyshev", "--K", "3",
               "--init", "-0.6,-0.6;-0.4,-0.6;-0.4,0", "--dx", "0.08", "--report", str(rep),
               "--out", str(out)])
    assert rc == 0
    r = json.loads(rep.read_text())
    assert KEYS <= set(r)
    assert np.array(r["centroids"]).shape == (3, 2) and r["weights"] is None
    assert r["centroids_xyz"] is None and r["nodes"] > 100 and r["iterations"] >= 1
    assert sum(r["masses"]) == pytest.approx(3.0, rel=1e-9)
    # Test 3's exact centroids, to a tolerance of the order of dx
    exact = np.array([[-0.5, -0.5], [-0.5, 0.5], [0.5, 0.5]])
    c = np.array(r["centroids"])
    nearest = np.linalg.norm(c[:, None] - exact[None], axis=2).argmin(axis=1)
    assert sorted(nearest) == [0, 1, 2]
    np.testing.assert_allclose(c, exact[nearest], atol=0.05)
    with np.load(out) as z:
        assert z["labels"].shape == (r["nodes"],) and z["generators"].shape == (3, 2)
    assert json.loads(capsys.readouterr().out) == r


def test_power_diagram_and_surface(tmp_path):
    rep = tmp_path / "p.json"
    assert main(["gcvt", "--domain", "square", "--K", "2", "--capacities", "0.7,0.3",
                 "--dx", "0.1", "--report", str(rep), "--quiet"]) == 0
    r = json.loads(rep.read_text())
    np.testing.assert_allclose(r["masses"], [0.7, 0.3], rtol=1e-3)
    assert len(r["weights"]) == 2
    # stopped by --max-iter before --tol: exit 3, results written
    assert main(["gcvt", "--domain", "cylinder", "--K", "3", "--dx", "0.3", "--max-iter", "3",
                 "--tol", "1e-9", "--report", str(rep), "--quiet"]) == 3
    r = json.loads(rep.read_text())
    assert r["converged"] is False and r["iterations"] == 3
    assert np.array(r["centroids_xyz"]).shape == (3, 3)
    assert sum(r["masses"]) == pytest.approx(4 * np.pi, rel=1e-9)


def test_riemann_metric_module_and_mesh_file(tmp_path):
    mod = tmp_path / "mymetric.py"
    mod.write_text("import numpy as np\n"
                   "def g(p):\n    out = np.zeros((len(p), 2, 2))\n"
                   "    out[:, 0, 0] = 1 + p[:, 0] ** 2\n    out[:, 1, 1] = 1.0\n    return out\n"
                   "def bad(p):\n    return -np.ones((len(p), 2, 2))\n")
    rep = tmp_path / "r.json"
    assert main(["gcvt", "--domain", "disk", "--metric", f"riemann:{mod}:g", "--K", "2",
                 "--dx", "0.2", "--report", str(rep), "--quiet"]) == 0
    assert json.loads(rep.read_text())["metric"].startswith("riemann:")
    from sphcvt.geodesic.meshing import rectangle_mesh

    m = rectangle_mesh(0.2)
    np.savez(tmp_path / "m.npz", points=m.points, triangles=m.triangles)
    assert main(["gcvt", "--domain", f"mesh:{tmp_path / 'm.npz'}", "--K", "2",
                 "--report", str(rep), "--quiet"]) == 0
    assert json.loads(rep.read_text())["nodes"] == m.n_nodes
    rc = main(["gcvt", "--domain", "disk", "--metric", f"riemann:{mod}:bad", "--K", "2",
               "--dx", "0.2", "--quiet"])
    assert rc == 2


@pytest.mark.parametrize("args,flag", [
    (["--K", "0"], "--K"),
    (["--dx", "0"], "--dx"),
    (["--dx", "-0.1"], "--dx"),
    (["--capacities", "1,1,0.5"], "--capacities"),       # sums to 2.5, mass is 3
    (["--capacities", "1,2"], "--capacities"),           # two values for K = 3
    (["--init", "2,2;0,0.5;-0.5,0.5"], "--init"),        # (2, 2) is outside the L-shape
    (["--init", "0.5,-0.5;0.5,0.5;-0.5,0.5"], "--init"),  # (0.5, -0.5) is the missing corner
    (["--init", "0.5,0.5"], "--init"),                   # one point for K = 3
    (["--metric", "minkowski:0.5"], "--metric"),
    (["--metric", "riemann:no_such_module_xyz:f"], "--metric"),
    (["--density", "banana"], "--density"),
    (["--dx", "1e-6"], "--dx"),                          # far too many nodes
    (["--resume"], "--resume"),                          # without --checkpoint
    (["--dx", "0.0002"], "--dx"),                        # more memory than the machine has
])
def test_bad_input_exits_2_naming_the_flag(args, flag, capsys):
    base = {"--K": "3", "--dx": "0.1"}
    argv = ["gcvt", "--domain", "lshape"]
    for k, v in base.items():
        if k not in args:
            argv += [k, v]
    rc = main(argv + args + ["--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("sphcvt gcvt: error:") and flag in err and "Traceback" not in err


def test_unknown_domain_and_surface_metric(capsys):
    assert main(["gcvt", "--domain", "moon", "--K", "2", "--quiet"]) == 2
    assert "--domain" in capsys.readouterr().err
    assert main(["gcvt", "--domain", "torus", "--metric", "chebyshev", "--K", "2",
                 "--quiet"]) == 2
    assert "--metric" in capsys.readouterr().err


def test_torus_with_its_radii(tmp_path, capsys):
    """--domain torus:R,r as ccvt's --surface: the cells' masses tile the torus, 4 pi^2 R r."""
    rep = tmp_path / "t.json"
    rc = main(["gcvt", "--domain", "torus:2,0.5", "--K", "8", "--dx", "0.15", "--max-iter", "2",
               "--report", str(rep), "--quiet", "--no-progress"])
    assert rc in (0, 3)
    r = json.loads(rep.read_text())
    assert sum(r["masses"]) == pytest.approx(4 * np.pi ** 2 * 2 * 0.5, rel=1e-6)
    xyz = np.asarray(r["centroids_xyz"])
    rho = np.hypot(xyz[:, 0], xyz[:, 1])   # on the torus: (rho - R)^2 + z^2 = r^2
    np.testing.assert_allclose((rho - 2.0) ** 2 + xyz[:, 2] ** 2, 0.25, rtol=1e-9)
    # the mesh lives on the parameter square whatever the radii: no size refusal for big ones
    assert main(["gcvt", "--domain", "torus:20,10", "--K", "4", "--dx", "0.3", "--max-iter",
                 "1", "--quiet", "--no-progress"]) in (0, 3)
    # a checkpoint of one torus does not resume on another
    ck = tmp_path / "ck.npz"
    base = ["--K", "4", "--dx", "0.3", "--quiet", "--no-progress", "--checkpoint", str(ck)]
    assert main(["gcvt", "--domain", "torus:2,0.5", "--max-iter", "2",
                 "--checkpoint-every", "1", *base]) in (0, 3)
    capsys.readouterr()
    assert main(["gcvt", "--domain", "torus:5,1", "--max-iter", "3", "--resume", *base]) == 2
    assert "torus(2,0.5)" in capsys.readouterr().err
    for bad in ("torus:1,2", "torus:a,b", "torus:1", "disk:1"):
        assert main(["gcvt", "--domain", bad, "--K", "3", "--quiet"]) == 2
        err = capsys.readouterr().err
        assert "--domain" in err and "Traceback" not in err


def test_random_start_puts_a_generator_in_every_component(tmp_path):
    """Two spheres far apart, one tiny: the by-mass draw of K = 2 alone would miss the tiny
    one most of the time (and the start was then refused); every component gets one."""
    import pyvista as pv

    big = pv.Sphere(radius=1.0, theta_resolution=10, phi_resolution=10).triangulate()
    tiny = pv.Sphere(radius=0.1, center=(3, 0, 0), theta_resolution=10,
                     phi_resolution=10).triangulate()
    pts = np.vstack([big.points, tiny.points])
    tri = np.vstack([big.faces.reshape(-1, 4)[:, 1:],
                     tiny.faces.reshape(-1, 4)[:, 1:] + big.n_points])
    p = tmp_path / "two.npz"
    np.savez(p, points=pts, triangles=tri)
    for seed in range(3):
        rep = tmp_path / f"r{seed}.json"
        rc = main(["gcvt", "--domain", f"mesh:{p}", "--K", "2", "--seed", str(seed),
                   "--max-iter", "1", "--report", str(rep), "--quiet", "--no-progress"])
        assert rc in (0, 3)
        c = np.asarray(json.loads(rep.read_text())["centroids"])
        assert sorted(np.round(np.linalg.norm(c - [3, 0, 0], axis=1) < 0.5)) == [0, 1]


def test_non_manifold_mesh_is_refused(tmp_path, capsys):
    """As ccvt --surface mesh:FILE: three triangles on one edge, exit 2 naming --domain."""
    p = tmp_path / "nm.npz"
    np.savez(p, points=np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1.0]]),
             triangles=np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]))
    assert main(["gcvt", "--domain", f"mesh:{p}", "--K", "2", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--domain" in err and "not a 2-manifold" in err and "edge (0, 1)" in err


def test_checkpoint_and_resume(tmp_path):
    ck, a, b = tmp_path / "ck.npz", tmp_path / "a.json", tmp_path / "b.json"
    base = ["gcvt", "--domain", "square", "--K", "3", "--dx", "0.1", "--tol", "1e-9",
            "--quiet"]
    assert main(base + ["--max-iter", "6", "--report", str(a)]) == 3   # tol not reached
    assert main(base + ["--max-iter", "3", "--checkpoint", str(ck),
                        "--checkpoint-every", "3"]) == 3
    assert main(base + ["--max-iter", "6", "--checkpoint", str(ck), "--resume",
                        "--report", str(b)]) == 3
    ra, rb = json.loads(a.read_text()), json.loads(b.read_text())
    assert ra["centroids"] == rb["centroids"] and ra["iterations"] == rb["iterations"] == 6


def test_help_follows_the_house_style(capsys):
    with pytest.raises(SystemExit):
        main(["gcvt", "--help"])
    text = capsys.readouterr().out
    assert "example:\n  sphcvt gcvt" in text and "exit status" in text
    assert "(default: None)" not in text


def test_gcvt_refuses_generators_that_would_leave_the_mesh_uncovered(tmp_path, capsys):
    # two disjoint spheres with both generators on one: the other's points belonged to no
    # cell (infinite distances, half the mass missing) and the run said "converged"; more
    # generators than nodes gave empty cells
    import meshio

    from sphcvt.geodesic.meshing import icosphere_mesh

    s = icosphere_mesh(1)
    pts = np.vstack([s.points, s.points + [3.0, 0.0, 0.0]])
    tri = np.vstack([s.triangles, s.triangles + len(s.points)])
    path = tmp_path / "two.ply"
    meshio.write_points_cells(str(path), pts, [("triangle", tri)])
    base = ["gcvt", "--domain", f"mesh:{path}", "--out", str(tmp_path / "o.npz"),
            "--report", str(tmp_path / "r.json"), "--max-iter", "2"]
    assert main(base + ["--K", "2", "--init", "0,0,1;0,0,-1"]) == 2
    assert "connected components" in capsys.readouterr().err
    assert main(base + ["--K", str(len(pts) + 1)]) == 2
    assert "--K" in capsys.readouterr().err
    assert main(base + ["--K", "2", "--init", "0,0,1;3,0,-1"]) in (0, 3)


def test_gcvt_stopped_at_max_iter_can_be_resumed(tmp_path):
    # the warning says "raise --max-iter": the capped run leaves its last state (no checkpoint
    # was due after 2 iterations), and the resumed run equals one run of 5 iterations
    ck = tmp_path / "g.npz"
    base = ["gcvt", "--domain", "disk", "--K", "5", "--dx", "0.05", "--seed", "3"]
    assert main(base + ["--max-iter", "2", "--checkpoint", str(ck), "--out",
                        str(tmp_path / "a.npz"), "--report", str(tmp_path / "a.json")]) == 3
    assert ck.exists()
    assert main(base + ["--max-iter", "5", "--checkpoint", str(ck), "--resume", "--out",
                        str(tmp_path / "b.npz"), "--report", str(tmp_path / "b.json")]) in (0, 3)
    assert main(base + ["--max-iter", "5", "--out", str(tmp_path / "c.npz"), "--report",
                        str(tmp_path / "c.json")]) in (0, 3)
    b = json.loads((tmp_path / "b.json").read_text())
    c = json.loads((tmp_path / "c.json").read_text())
    assert b["iterations"] == c["iterations"]
    np.testing.assert_allclose(b["centroids"], c["centroids"], rtol=0, atol=1e-14)


def test_gcvt_resume_without_a_checkpoint_starts_over(tmp_path, capsys):
    ck = tmp_path / "none.npz"
    assert main(["gcvt", "--domain", "disk", "--K", "3", "--dx", "0.1", "--max-iter", "2",
                 "--checkpoint", str(ck), "--resume", "--out", str(tmp_path / "o.npz"),
                 "--report", str(tmp_path / "r.json")]) in (0, 3)
    assert "starting from the beginning" in capsys.readouterr().err
    assert ck.exists()


def test_gcvt_resume_names_another_seed_or_start_and_checks_the_count(tmp_path, capsys):
    # a resume with another --seed or --init continued the saved run as if the first had been
    # given; a checkpoint whose generators disagree with --K was an IndexError traceback
    ck = tmp_path / "c.npz"
    base = ["gcvt", "--domain", "square", "--K", "5", "--dx", "0.05", "--quiet",
            "--checkpoint", str(ck)]
    assert main(base + ["--max-iter", "3", "--seed", "0"]) == 3
    capsys.readouterr()
    assert main(base + ["--max-iter", "40", "--resume", "--seed", "7"]) == 2
    assert "seed = 0 in the file, 7 now" in capsys.readouterr().err
    init = "0.1,0.1;0.2,0.3;0.5,0.2;0.7,0.7;0.9,0.1"
    assert main(base + ["--max-iter", "40", "--resume", "--init", init]) == 2
    assert "different problem" in capsys.readouterr().err
    from sphcvt.optimize.checkpoint import load_checkpoint, save_checkpoint

    meta, arrays = load_checkpoint(ck)
    save_checkpoint(ck, meta, {**arrays, "generators": arrays["generators"][:3],
                               "trajectory": arrays["trajectory"][:, :3]})
    assert main(base + ["--max-iter", "40", "--resume", "--seed", "0"]) == 2
    err = capsys.readouterr().err
    assert "corrupt" in err and "Traceback" not in err


def test_gcvt_warns_about_cells_without_nodes(tmp_path, capsys):
    out = tmp_path / "r.json"
    main(["gcvt", "--domain", "square", "--dx", "0.2", "--K", "30", "--quiet",
          "--report", str(out)])
    err = capsys.readouterr().err
    rep = json.loads(out.read_text())
    assert rep["empty_cells"] == sum(m <= 0 for m in rep["masses"]) > 0
    assert f"{rep['empty_cells']} of the 30 cells hold no mesh node" in err


def test_a_gcvt_checkpoint_from_before_the_start_was_recorded_resumes(tmp_path, capsys):
    # files written before seed / start_sha1 were in the signature lack them: not compared
    from sphcvt.optimize.checkpoint import load_checkpoint, save_checkpoint

    ck = tmp_path / "c.npz"
    base = ["gcvt", "--domain", "square", "--K", "5", "--dx", "0.05", "--quiet",
            "--checkpoint", str(ck)]
    assert main(base + ["--max-iter", "3"]) == 3
    meta, arrays = load_checkpoint(ck)
    for key in ("seed", "start_sha1"):
        meta["signature"].pop(key)
    save_checkpoint(ck, meta, arrays)
    assert main(base + ["--max-iter", "40", "--resume"]) == 0
