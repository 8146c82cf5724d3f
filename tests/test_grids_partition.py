"""graph.info and METIS partitions: format, balance within METIS's tolerance, connected parts,
reproducibility."""

import numpy as np
import pytest

from sphcvt.grids.partition import (METIS_UFACTOR, graph_csr, parse_partitions,
                                    partition_mesh, partition_report, write_partitions)
from sphcvt.errors import InputError

from _grids_helpers import small_mesh

pytest.importorskip("pymetis")


def test_graph_info_format(tmp_path):
    m = small_mesh(3)
    out = write_partitions(m, tmp_path, [4])
    lines = (tmp_path / "graph.info").read_text().splitlines()
    n, ne = map(int, lines[0].split())
    assert n == m.n_cells and ne == m.n_edges  # a global mesh: every edge is interior
    assert len(lines) == n + 1
    for i in (0, 17, n - 1):
        nb = [int(t) - 1 for t in lines[i + 1].split()]
        k = m["nEdgesOnCell"][i]
        assert nb == list(m["cellsOnCell"][i, :k])
    parts = np.loadtxt(tmp_path / "graph.info.part.4", dtype=int)
    assert parts.shape == (n,) and set(parts) == {0, 1, 2, 3}
    assert out["parts"][4]["file"].endswith("graph.info.part.4")


@pytest.mark.parametrize("nparts", [2, 5, 16])
def test_partitions_balanced_and_connected(nparts):
    m = small_mesh(3)
    parts = partition_mesh(m, nparts)
    rep = partition_report(m, parts)
    # METIS's tolerance ufactor/1000 on the ideal size (plus one cell of rounding)
    assert rep["cells_max"] <= np.ceil(m.n_cells / nparts * (1 + METIS_UFACTOR / 1000)) + 1
    assert rep["parts_connected"] and rep["nparts"] == nparts
    # a good partition: the cut is a small share of the edges
    assert rep["edge_cut"] < 0.35 * m.n_edges
    np.testing.assert_array_equal(parts, partition_mesh(m, nparts))  # reproducible


def test_culled_graph_skips_missing_neighbours():
    from sphcvt.grids.cull import cull_mask, cull_mesh

    m = small_mesh(3)
    sub, _ = cull_mesh(m, cull_mask(m, "land"))
    xadj, adj = graph_csr(sub)
    interior = (sub["cellsOnEdge"] >= 0).all(axis=1).sum()
    assert len(adj) == 2 * interior and adj.min() >= 0
    parts = partition_mesh(sub, 3)
    assert len(parts) == sub.n_cells


def test_parse_partitions():
    assert parse_partitions("16,2, 4,4") == [2, 4, 16]
    for bad in ("", "2,x", "1", "0,4"):
        with pytest.raises(InputError):
            parse_partitions(bad)
    with pytest.raises(InputError, match="nparts"):
        partition_mesh(small_mesh(2), 10_000)


def test_report_counts_empty_parts_at_the_top():
    # ids 0..2 used, parts 3 and 4 empty: the report of 5 parts says so
    m = small_mesh(2)
    parts = np.arange(m.n_cells) % 3
    rep = partition_report(m, parts, 5)
    assert rep["nparts"] == 5 and rep["empty_parts"] == 2 and rep["cells_min"] == 0
    assert not rep["parts_connected"]
    assert partition_report(m, parts)["nparts"] == 3  # without nparts: the ids seen


def test_pieces_counted_per_part():
    # two parts, one of them split into two pieces: cells of part 1 = two far-apart cells
    m = small_mesh(2)
    parts = np.zeros(m.n_cells, dtype=int)
    X = m.cell_xyz
    far = int(np.argmax(np.linalg.norm(X - X[0], axis=1)))
    parts[[0, far]] = 1
    rep = partition_report(m, parts)
    assert rep["pieces_max"] == 2 and not rep["parts_connected"]


def test_too_many_tasks_refused_before_any_file(tmp_path):
    from sphcvt.grids.partition import check_partition_counts

    m = small_mesh(2)
    with pytest.raises(InputError, match="counts 5000"):
        write_partitions(m, tmp_path, [4, 5000])
    with pytest.raises(InputError, match="--partitions 5000"):  # the CLI names its flag
        write_partitions(m, tmp_path, [4, 5000], name="--partitions")
    assert list(tmp_path.iterdir()) == []
    check_partition_counts([m.n_cells], m.n_cells)
    with pytest.raises(InputError, match="about"):
        check_partition_counts([2 * m.n_cells], m.n_cells, about=True)


def test_empty_parts_and_stale_files_reported(tmp_path):
    m = small_mesh(2)   # 162 cells
    (tmp_path / "graph.info.part.7").write_text("0\n" * 10)          # another mesh's
    (tmp_path / "graph.info.part.9").write_text("0\n" * m.n_cells)   # this mesh's size
    out = write_partitions(m, tmp_path, [100, 4])
    assert out["parts"][100]["empty_parts"] > 0     # METIS leaves tasks empty near nCells
    assert out["parts"][4]["empty_parts"] == 0
    assert [p.rsplit("/", 1)[-1] for p in out["stale"]] == ["graph.info.part.7"]


def test_cli_partitions_refused_before_the_work(tmp_path, capsys, monkeypatch):
    import sphcvt.grids
    from sphcvt.cli import main

    def no_work(*args, **kwargs):
        raise AssertionError("the grid was generated before --partitions was checked")

    with monkeypatch.context() as mp:   # refused against the estimate, before any work
        mp.setattr(sphcvt.grids, "generate_grid", no_work)
        assert main(["grid", "--resolution", "2000km", "--out", str(tmp_path / "g.nc"),
                     "--partitions", "4,5000", "--quiet", "--no-progress"]) == 2
        assert main(["grid", "--resolution", "2000km", "--cells", "150", "--out",
                     str(tmp_path / "g.nc"), "--partitions", "1000", "--no-progress"]) == 2
    capsys.readouterr()

    code = main(["grid", "--resolution", "2000km", "--out", str(tmp_path / "g.nc"),
                 "--partitions", "4,5000", "--quiet", "--no-progress"])
    assert code == 2 and list(tmp_path.iterdir()) == []
    assert "--partitions 5000" in capsys.readouterr().err
    # about as many tasks as cells: written, with a warning of the tasks METIS left empty
    code = main(["grid", "--resolution", "2000km", "--out", str(tmp_path / "g.nc"),
                 "--partitions", "100", "--quiet", "--no-progress"])
    assert code == 0 and (tmp_path / "graph.info.part.100").exists()
    assert "tasks no cell" in capsys.readouterr().err


def test_cli_partitions_above_the_final_count_do_not_lose_the_run(tmp_path, capsys):
    # 920 km asks for about 696 cells and snaps to the icosahedral 642: the estimate let 680
    # tasks pass; the mesh is written and that partition left out with a warning
    from sphcvt.cli import main

    out = tmp_path / "g.nc"
    code = main(["grid", "--resolution", "920km", "--max-evals", "5",
                 "--out", str(out), "--partitions", "4,680", "--quiet", "--no-progress"])
    assert code in (0, 3) and out.exists()
    assert (tmp_path / "graph.info.part.4").exists()
    assert not (tmp_path / "graph.info.part.680").exists()
    assert "--partitions 680: more MPI tasks than the mesh's 642 cells" in capsys.readouterr().err
