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
