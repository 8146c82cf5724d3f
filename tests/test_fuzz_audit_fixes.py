"""The bad-input fuzz audit (stop 36): a checkpoint path that names a user's file, points
repeated thousands of times (the pair search had listed every pair of copies: 2e8 pairs,
10 GB), the Lebesgue constant of too few points, flags the planar hex grid would ignore."""


import numpy as np
import pytest

import sphcvt
from sphcvt._pairs import close_pairs, exact_copies
from sphcvt.cli import main
from sphcvt.errors import InputError


# --------------------------------------------------------------------------- close pairs
def test_close_pairs_against_the_full_search():
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0)
    P = rng.random((400, 3))
    P[50] = P[10] + 1e-3                      # near, distinct
    ref = np.sort(cKDTree(P).query_pairs(0.02, output_type="ndarray"), axis=1)
    ref = ref[np.lexsort((ref[:, 1], ref[:, 0]))]
    np.testing.assert_array_equal(close_pairs(P, 0.02), ref)
    assert exact_copies(P) is None
    # copies: each joined to its first copy, the distinct places' pairs as before
    Q = np.r_[P, P[[10, 10, 10, 7]]]
    first = exact_copies(Q)
    np.testing.assert_array_equal(first[400:], [10, 10, 10, 7])
    got = {tuple(r) for r in close_pairs(Q, 0.02).tolist()}
    assert {(10, 400), (10, 401), (10, 402), (7, 403)} <= got
    assert (400, 401) not in got
    assert {tuple(r) for r in ref.tolist()} <= got
    # -0.0 and 0.0 are one place
    assert exact_copies(np.array([[0.0, 1.0], [-0.0, 1.0]])).tolist() == [0, 0]


def test_many_copies_of_one_point_are_refused_quickly():
    P = sphcvt.fibonacci(50_000)
    P[:20_000] = P[0]
    # 19,999 pairs: each copy with the first (the full search listed 2e8 pairs, 10 GB)
    with pytest.raises(sphcvt.errors.DuplicatePointsError, match="19999 duplicate"):
        sphcvt.SphereVoronoi(P)
    from sphcvt.interp import gram_matrix

    with pytest.raises(sphcvt.errors.DegenerateInputError, match="duplicate"):
        gram_matrix(np.tile(sphcvt.fibonacci(100), (2000, 1)), 3)
    # the mesh norm drops the copies
    h = sphcvt.mesh_norm(np.tile(sphcvt.fibonacci(100), (2000, 1)))
    assert h == pytest.approx(sphcvt.mesh_norm(sphcvt.fibonacci(100)), rel=1e-12)


# --------------------------------------------------------------------------- checkpoints
@pytest.mark.parametrize("cmd", [["ccvt", "-n", "60"], ["grid", "--resolution", "1500km"]])
def test_checkpoint_never_overwrites_a_users_file(tmp_path, cmd):
    user = tmp_path / "points.npz"
    np.savez(user, a=np.arange(3))
    before = user.read_bytes()
    out = tmp_path / ("o.npy" if cmd[0] == "ccvt" else "o.nc")
    assert main([*cmd, "--checkpoint", str(user), "--out", str(out), "--quiet"]) == 2
    assert user.read_bytes() == before and not out.exists()
    other = tmp_path / "mesh.nc"
    other.write_bytes(b"CDF\x01 not really")
    assert main([*cmd, "--checkpoint", str(other), "--out", str(out), "--quiet"]) == 2
    assert other.read_bytes() == b"CDF\x01 not really"
    # a sphcvt checkpoint there is written over, or resumed
    ck = tmp_path / "ck.npz"
    args = [*cmd, "--checkpoint", str(ck), "--checkpoint-every", "1", "--out", str(out),
            "--quiet"]
    assert main(args) == 0 and ck.exists()
    assert main(args) == 0
    assert main([*args, "--resume"]) == 0


def test_checkpoint_messages_name_the_flag(tmp_path, capsys):
    user = tmp_path / "u.npz"
    np.savez(user, a=1)
    main(["ccvt", "-n", "60", "--checkpoint", str(user), "--out", str(tmp_path / "o.npy")])
    err = capsys.readouterr().err
    assert "--checkpoint" in err and "not a sphcvt checkpoint" in err
    main(["ccvt", "-n", "60", "--checkpoint", str(tmp_path / "c.npy"),
          "--out", str(tmp_path / "o.npy")])
    assert ".npz" in capsys.readouterr().err


def test_planar_hex_refuses_the_flags_it_would_ignore(tmp_path, capsys):
    out = tmp_path / "ph.nc"
    for extra in (["-n", "500"], ["--ellipsoid"], ["--coast-refine", "50,100"],
                  ["--method", "lloyd"], ["--radius", "6371000"],
                  ["--checkpoint", str(tmp_path / "c.npz")]):
        assert main(["grid", "--planar-hex", "10,10,1000", *extra, "--out", str(out),
                     "--quiet"]) == 2, extra
        assert "do not apply to --planar-hex" in capsys.readouterr().err.replace("does", "do")
        assert not out.exists()
    assert main(["grid", "--planar-hex", "10,10,1000", "--out", str(out), "--quiet"]) == 0


@pytest.mark.parametrize("scale", [1e200, 1e-200, 1e300, 1e-300])
def test_points_far_from_unit_size_are_no_origin(tmp_path, scale, capsys):
    # |x|^2 had overflowed (or underflowed): 'points at the origin' for every row
    from sphcvt._vectors import row_norms

    P = sphcvt.fibonacci(60)
    np.testing.assert_allclose(row_norms(P * scale) / scale, 1.0, rtol=1e-15)
    ref = sphcvt.SphereVoronoi(P)
    v = sphcvt.SphereVoronoi(P * scale, normalize=True)
    np.testing.assert_allclose(v.areas, ref.areas, rtol=1e-12)
    np.save(tmp_path / "p.npy", P * scale)
    assert main(["voronoi", str(tmp_path / "p.npy"), "--normalize"]) == 0
    capsys.readouterr()
    # the origin itself is still refused, naming the row
    Z = P * scale
    Z[3] = 0.0
    with pytest.raises(InputError, match=r"rows \[3\]"):
        sphcvt.SphereVoronoi(Z, normalize=True)


def test_grid_flags_that_were_silently_replaced_or_unchecked(tmp_path, capsys):
    out = str(tmp_path / "g.nc")
    assert main(["grid", "--resolution", "1500km", "--radius", "6371229", "--target",
                 "atmosphere", "--out", out, "--quiet"]) == 2
    assert "--radius" in capsys.readouterr().err
    assert main(["grid", "--refine", "40,-400,1500,300,1200", "--out", out, "--quiet"]) == 2
    assert "LON must lie in [-360, 360]" in capsys.readouterr().err
    from sphcvt.grids.regions import Circle

    with pytest.raises(InputError, match="longitude"):
        Circle(40.0, 1000.0, 1500.0)


def test_library_arguments_that_were_accepted_silently():
    import sphcvt.grids as G
    from sphcvt.grids.resolution import estimate_cell_count, quasi_uniform

    with pytest.raises(InputError, match="tol"):
        G.planar_scvt(20, 1.0, 1.0, tol=-1.0)
    with pytest.raises(InputError, match="shorter side"):
        G.planar_scvt(20, 1.0, 1e-300)
    for bad in (0, -5):
        with pytest.raises(InputError, match="samples"):
            estimate_cell_count(quasi_uniform(120.0), samples=bad)


def test_messages_name_the_argument_at_fault(tmp_path, capsys):
    # a sphere density on a planar surface: had been "raised IndexError"
    assert main(["ccvt", "-n", "10", "--surface", "square", "--density", "exp6z2",
                 "--out", str(tmp_path / "o.npy")]) == 2
    err = capsys.readouterr().err
    assert "--density" in err and "3-D" in err and "IndexError" not in err
    # a degenerate torus domain: had blamed --dx alone
    assert main(["gcvt", "--domain", "torus:1e-300,1e-301", "--K", "4", "--quiet",
                 "--out", str(tmp_path / "g.npz")]) == 2
    assert "--domain torus:1e-300,1e-301" in capsys.readouterr().err


def test_an_hdf5_file_is_probed_once_per_command(monkeypatch, tmp_path):
    # the size estimate and the reader had each waited the full limit (41.6 s for 20 s)
    import shutil
    from pathlib import Path

    from sphcvt.grids import netcdf_guard

    calls = []

    def slow(path, seconds):
        calls.append(path)
        raise InputError(f"the NetCDF-4/HDF5 library did not finish opening it in {seconds:g} s")

    monkeypatch.setattr(netcdf_guard, "_probe_child", slow)
    f = tmp_path / "h.nc"
    shutil.copy(Path(__file__).parent / "data" / "hdf5_open_hang.nc", f)
    assert main(["check", str(f)]) == 2
    assert len(calls) == 1


def test_copies_of_one_point_are_named_as_copies():
    # ten copies of one point had been 'all points lie on one circle'
    P = np.tile(sphcvt.fibonacci(5)[0], (10, 1))
    with pytest.raises(sphcvt.errors.DuplicatePointsError, match="9 duplicate"):
        sphcvt.SphereVoronoi(P)
    with pytest.raises(sphcvt.errors.DegenerateInputError, match="one great circle"):
        t = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        sphcvt.SphereVoronoi(np.c_[np.cos(t), np.sin(t), np.zeros(12)])


def test_an_option_of_the_wrong_type_names_the_flag(tmp_path, capsys):
    assert main(["ccvt", "-n", "100", "--method", "plloyd", "-O", "q=nan",
                 "--out", str(tmp_path / "o.npy")]) == 2
    err = capsys.readouterr().err
    assert "-O q must be an integer" in err and "'nan'" in err


def test_cull_mask_var_needs_a_netcdf_mask(tmp_path, capsys):
    from _grids_helpers import small_mesh
    from sphcvt.grids import write_mpas

    src = tmp_path / "m.nc"
    write_mpas(small_mesh(2), src)
    assert main(["cull", str(src), "--mask", "land", "--mask-var", "foo",
                 "--out", str(tmp_path / "c.nc")]) == 2
    assert "--mask-var applies to a NetCDF --mask" in capsys.readouterr().err


def test_a_two_column_points_table_gets_the_lonlat_hint(tmp_path, capsys):
    f = tmp_path / "ll.csv"
    f.write_text("lon,lat\n10,20\n30,40\n-50,10\n100,-30\n170,80\n")
    assert main(["voronoi", str(f)]) == 2
    assert "lonlat_to_xyz" in capsys.readouterr().err
