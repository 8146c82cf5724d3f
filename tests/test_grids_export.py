"""The MPAS export in pieces (sphcvt.grids.mpas.export_mpas, sphcvt.grids.mpas_fields): the same
file byte for byte as the mesh written whole, whatever the piece size; the checks on the way
(atomic: nothing under the final name unless every check passed); the same invariant and
quality reports; int32 indices; and the memory it holds (tracemalloc: NumPy's buffers)."""

import tracemalloc

import numpy as np
import pytest

from sphcvt.grids import build_mesh, check_invariants, quality_report, refined_circle, write_mpas
from sphcvt.grids.invariants import MeshInvariantError
from sphcvt.grids.mpas import (_index_type, cell_graph_mesh, choose_format, export_mpas,
                               for_target)
from sphcvt.grids.mpas_fields import DiagramFields, index_dtype
from sphcvt.grids.generate import polar_icosahedral
from sphcvt.sphere.voronoi import SphereVoronoi

from _grids_helpers import R, small_grid

netCDF4 = pytest.importorskip("netCDF4")


def _random_diagram(n=500, seed=5):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, 3))
    return SphereVoronoi(R * x / np.linalg.norm(x, axis=1)[:, None], radius=R)


@pytest.fixture(scope="module")
def refined():
    g = small_grid(2)
    return g.diagram, refined_circle(0.0, 0.0, 2000.0, 1000.0, 3000.0)


@pytest.mark.parametrize("chunk", [7, 100, 1 << 16])
def test_same_bytes_as_the_mesh_written_whole(tmp_path, refined, chunk):
    d, w = refined
    whole = tmp_path / "whole.nc"
    write_mpas(build_mesh(d, width=w, history="h"), whole)
    piece = tmp_path / "piece.nc"
    out = export_mpas(d, piece, width=w, history="h", chunk=chunk, report=False)
    assert piece.read_bytes() == whole.read_bytes()
    assert out["invariants"]["all_ok"] and out["nCells"] == d.n_cells
    assert out["format"] == "NETCDF3_64BIT_OFFSET"


@pytest.mark.parametrize("target, fmt", [("atmosphere", "auto"), ("ocean", "NETCDF3_64BIT_DATA"),
                                         (None, "NETCDF4")])
def test_same_bytes_for_targets_and_formats(tmp_path, target, fmt):
    # random generators: obtuse triangles, negative kites, cells of up to 9+ sides
    d = _random_diagram()
    whole = tmp_path / "whole.nc"
    write_mpas(for_target(build_mesh(d, history="h"), target), whole, format=fmt)
    piece = tmp_path / "piece.nc"
    out = export_mpas(d, piece, history="h", target=target, format=fmt, chunk=33, report=False)
    assert piece.read_bytes() == whole.read_bytes()
    assert out["sphere_radius"] == (1.0 if target == "atmosphere" else R)


def test_build_mesh_does_not_depend_on_the_pieces(refined):
    d, w = refined
    a, b = build_mesh(d, width=w, history="h"), build_mesh(d, width=w, history="h", chunk=5)
    assert list(a.fields) == list(b.fields)
    for k in a.fields:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]), k


def test_int32_indices_below_two_to_the_31():
    m = build_mesh(_random_diagram(100))
    for k in ("edgesOnCell", "cellsOnEdge", "edgesOnEdge", "cellsOnVertex", "nEdgesOnCell",
              "indexToCellID"):
        assert m[k].dtype == np.int32, k
    assert index_dtype(2**31 - 1) == np.int32 and index_dtype(10, 2**31) == np.int64
    big = {"nCells": 800_000_000, "nEdges": 2_400_000_000, "nVertices": 1_600_000_000,
           "maxEdges": 10, "maxEdges2": 20, "TWO": 2, "vertexDegree": 3}
    assert _index_type(big) == "i8"  # 1-based edge indices pass 2**31 - 1: int64, CDF-5
    assert choose_format(big) == "NETCDF3_64BIT_DATA"
    assert _index_type({**big, "nEdges": 2**31 - 1}) == "i4"


def test_reports_equal_those_of_the_mesh_in_memory(tmp_path, refined):
    d, w = refined
    out = export_mpas(d, tmp_path / "x.nc", width=w, chunk=40)
    m = build_mesh(d, width=w)
    # the same pieces: the partner weights recomputed in the stream are the ones written
    assert out["invariants"] == check_invariants(m, rows=40)
    assert out["quality"] == quality_report(m, width=w, diagram=d)
    ref = check_invariants(m)
    assert {k: v["ok"] for k, v in out["invariants"].items() if isinstance(v, dict)} == \
        {k: v["ok"] for k, v in ref.items() if isinstance(v, dict)}


def test_checks_in_pieces_catch_what_the_whole_checks_catch():
    m = build_mesh(_random_diagram(300))
    whole = check_invariants(m, rows=10**9)
    pieces = check_invariants(m, rows=17)
    for k, v in whole.items():
        if isinstance(v, dict):
            assert pieces[k]["ok"] == v["ok"]
            assert pieces[k]["value"] == pytest.approx(v["value"], rel=1e-6, abs=1e-14), k


def _corrupt(monkeypatch, group, change):
    """Make DiagramFields.pieces alter the last piece of ``group``."""
    original = DiagramFields.pieces

    def pieces(self, **kw):
        totals = {"nCells": self.n_cells, "nEdges": self.n_edges, "nVertices": self.n_vertices}
        for p in original(self, **kw):
            if p.group == group and p.stop == totals[p.dim]:
                change(p.fields)
            yield p

    monkeypatch.setattr(DiagramFields, "pieces", pieces)


@pytest.mark.parametrize("group, change, check", [
    ("trisk", lambda f: f["weightsOnEdge"].__setitem__((-1, 1), 1.0), "trisk_antisymmetry"),
    ("cells", lambda f: f["edgesOnCell"].__setitem__((-1, 0), 10**6), "index_ranges"),
    ("vertices", lambda f: f["kiteAreasOnVertex"].__setitem__((-1, 0), 0.0), "kites_triangle"),
    ("edges", lambda f: f["verticesOnEdge"].__setitem__(-1, f["verticesOnEdge"][-1, ::-1].copy()),
     "orientation"),
])
def test_a_failed_check_leaves_nothing_under_the_name(tmp_path, monkeypatch, refined, group,
                                                      change, check):
    d, w = refined
    path = tmp_path / "mesh.nc"
    path.write_bytes(b"what the user had")
    _corrupt(monkeypatch, group, change)
    with pytest.raises(MeshInvariantError, match=check):
        export_mpas(d, path, width=w, chunk=50, report=False)
    assert path.read_bytes() == b"what the user had"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mesh.nc"]  # no temporary left


def test_cell_graph_mesh_gives_the_partition_graph():
    from sphcvt.grids.partition import graph_csr

    d = _random_diagram(200)
    a, b = graph_csr(build_mesh(d)), graph_csr(cell_graph_mesh(d))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_export_holds_a_fraction_of_the_mesh(tmp_path):
    # NumPy reports its buffers to tracemalloc: the peak of what the export allocates, per
    # cell (10,242 cells, pieces of 1,024 rows); the whole mesh with its checks takes ~3.5 kB
    d = SphereVoronoi(polar_icosahedral(5, radius=R), radius=R)
    n = d.n_cells
    export_mpas(d, tmp_path / "warm.nc", chunk=1024, report=False)  # imports, JIT
    tracemalloc.start()
    try:
        export_mpas(d, tmp_path / "a.nc", chunk=1024, report=True, residuals=False)
        piecewise = tracemalloc.get_traced_memory()[1] / n
        tracemalloc.reset_peak()
        write_mpas(build_mesh(d), tmp_path / "b.nc")
        whole = tracemalloc.get_traced_memory()[1] / n
    finally:
        tracemalloc.stop()
    assert piecewise < 700, piecewise  # bytes per cell
    assert piecewise < 0.25 * whole, (piecewise, whole)


# ------------------------------------------------------------------ SCRIP, UGRID, kept fields
@pytest.mark.parametrize("fmt", ["scrip", "ugrid"])
def test_scrip_and_ugrid_from_the_pieces_same_bytes(tmp_path, refined, fmt):
    from sphcvt.grids import write_scrip, write_ugrid
    from sphcvt.grids.mpas import collect_mesh
    from sphcvt.grids.scrip import SCRIP_FIELDS
    from sphcvt.grids.ugrid import UGRID_FIELDS

    d, w = refined
    writer, names = {"scrip": (write_scrip, SCRIP_FIELDS), "ugrid": (write_ugrid, UGRID_FIELDS)}[fmt]
    whole = tmp_path / "whole.nc"
    ref = writer(build_mesh(d, width=w, history="h"), whole)
    res = collect_mesh(d, names=names, width=w, history="h", chunk=45)
    assert set(res["mesh"].fields) == set(names)  # only what the file needs is held
    piece = tmp_path / "piece.nc"
    writer(res["mesh"], piece, check=False)
    assert piece.read_bytes() == whole.read_bytes()
    assert {k: v["ok"] for k, v in res["invariants"].items() if isinstance(v, dict)} == \
        {k: v["ok"] for k, v in ref.items() if isinstance(v, dict)}
    assert res["quality"] == quality_report(build_mesh(d, width=w), width=w, diagram=d)


def test_collect_mesh_checks_before_anything_is_written(monkeypatch, refined):
    from sphcvt.grids.mpas import collect_mesh

    d, w = refined
    _corrupt(monkeypatch, "vertices", lambda f: f["kiteAreasOnVertex"].__setitem__((-1, 0), 0.0))
    with pytest.raises(MeshInvariantError, match="kites_triangle"):
        collect_mesh(d, names=("latCell",), width=w, chunk=50)


def test_collect_mesh_rejects_unknown_names(refined):
    from sphcvt.errors import InputError
    from sphcvt.grids.mpas import collect_mesh

    with pytest.raises(InputError, match="names"):
        collect_mesh(refined[0], names=("latCell", "noSuchField"))


def test_kept_fields_are_those_of_build_mesh(tmp_path, refined):
    d, w = refined
    m = build_mesh(d, width=w, history="h")
    out = export_mpas(d, tmp_path / "a.nc", width=w, history="h", target="atmosphere",
                      keep=("verticesOnCell", "areaCell", "cellQuality"), chunk=30, report=False)
    kept = out["mesh"]
    assert set(kept.fields) == {"verticesOnCell", "areaCell", "cellQuality"}
    assert kept.radius == R and kept.n_cells == d.n_cells and kept.max_edges == m.max_edges
    for k, v in kept.fields.items():
        assert v.dtype == m[k].dtype and np.array_equal(v, m[k]), k  # before the unit sphere
    full = export_mpas(d, tmp_path / "b.nc", width=w, history="h", keep="all", report=False)
    assert list(full["mesh"].fields) == list(m.fields)
    write_mpas(m, tmp_path / "c.nc")
    assert (tmp_path / "b.nc").read_bytes() == (tmp_path / "c.nc").read_bytes()


def test_export_same_bytes_for_one_and_two_numba_threads(tmp_path, refined):
    numba = pytest.importorskip("numba")
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs NUMBA_NUM_THREADS >= 2")
    d = _random_diagram(800, seed=11)
    before = numba.get_num_threads()
    files = []
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            p = tmp_path / f"t{threads}.nc"
            export_mpas(d, p, history="h", chunk=100)
            files.append(p.read_bytes())
    finally:
        numba.set_num_threads(before)
    whole = tmp_path / "whole.nc"
    write_mpas(build_mesh(d, history="h"), whole)
    assert files[0] == files[1] == whole.read_bytes()


def test_co_circular_generators_refused_before_any_file(tmp_path):
    from sphcvt.errors import DegenerateInputError
    from sphcvt.grids.mpas import collect_mesh

    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    d = SphereVoronoi(R * cube / np.sqrt(3.0), radius=R)
    path = tmp_path / "cube.nc"
    for call in (lambda: export_mpas(d, path, chunk=3), lambda: collect_mesh(d),
                 lambda: build_mesh(d, chunk=2)):
        with pytest.raises(DegenerateInputError, match="co-circular"):
            call()
    assert not path.exists() and not list(tmp_path.iterdir())
