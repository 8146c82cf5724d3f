"""Graph partitions of MPAS meshes: ``graph.info`` and ``graph.info.part.<N>``.

MPAS runs on ``N`` MPI tasks read the cell-to-task map ``graph.info.part.N`` (one line per
cell, the 0-based task), which MPAS users make with METIS's ``gpmetis graph.info N`` from the
mesh's ``graph.info``.  :func:`write_graph_info` writes that graph in METIS's format (header
``nCells nEdges``, then, for cell ``i``, its neighbours 1-based: the cells across its interior
edges, in ``cellsOnCell`` order, as MPAS-Tools' converter and culler write it) and
:func:`partition_mesh` partitions it with ``pymetis`` (k-way, METIS's default load-imbalance
tolerance ``ufactor = 30``, i.e. 1.03, contiguous parts when the graph is connected, a fixed
seed), so the files are what ``gpmetis`` would give and the same on every run.
"""

from __future__ import annotations

import numbers
import os

import numpy as np

from .._io import atomic_write_bytes
from ..errors import InputError
from .mpas import MPASMesh

__all__ = ["graph_csr", "write_graph_info", "partition_mesh", "write_partitions",
           "parse_partitions", "partition_report", "check_partition_counts",
           "stale_part_files", "METIS_UFACTOR"]

#: METIS's default load-imbalance tolerance for k-way partitions (1 + ufactor / 1000)
METIS_UFACTOR = 30


def graph_csr(mesh: MPASMesh) -> tuple[np.ndarray, np.ndarray]:
    """The cell graph as METIS's CSR arrays ``(xadj, adjncy)`` (0-based, int64).

    Row ``i`` lists the cells across cell ``i``'s interior edges in ``cellsOnCell`` order.
    """
    f = mesh.fields
    coc = f["cellsOnCell"]
    used = np.arange(coc.shape[1])[None, :] < f["nEdgesOnCell"][:, None]
    has = used & (coc >= 0)
    adjncy = coc[has].astype(np.int64)
    xadj = np.concatenate([[0], np.cumsum(has.sum(axis=1))]).astype(np.int64)
    return xadj, adjncy


def write_graph_info(mesh: MPASMesh, path: str | os.PathLike) -> str:
    """Write ``graph.info`` (METIS graph format) for the mesh's cells, atomically.

    Returns
    -------
    str
        The path written.
    """
    xadj, adjncy = graph_csr(mesh)
    n = mesh.n_cells
    n_edges = len(adjncy) // 2
    one = (adjncy + 1).astype(str)
    parts = np.split(one, xadj[1:-1]) if n > 1 else [one]
    lines = [f"{n} {n_edges}"]
    lines.extend(" ".join(p) for p in parts)  # an isolated cell is an empty line, as METIS expects
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())
    return os.fspath(path)


def parse_partitions(text, *, name: str = "--partitions") -> list[int]:
    """Parse ``"2,4,16"`` (or a list) into sorted distinct task counts >= 2; errors name
    ``name`` (the CLI flag, or the library argument)."""
    if isinstance(text, str):
        items = [t.strip() for t in text.split(",") if t.strip()]
        try:
            values = [int(t) for t in items]
        except ValueError:
            raise InputError(f"{name} needs comma-separated integers, got {text!r}") from None
    else:
        try:
            items = list(text)
        except TypeError:
            raise TypeError(f"{name} must be task counts (a list of integers or '2,4,16'), "
                            f"got {type(text).__name__}") from None
        if any(isinstance(v, bool) or not isinstance(v, numbers.Integral) for v in items):
            raise TypeError(f"{name} must be integers, got {items!r}")
        values = [int(v) for v in items]
    if not values:
        raise InputError(f"{name} needs at least one task count")
    bad = [v for v in values if v < 2]
    if bad:
        raise InputError(f"{name}: task counts must be >= 2, got {bad}")
    return sorted(set(values))


def check_partition_counts(counts, n_cells: int, *, about: bool = False,
                           name: str = "--partitions") -> None:
    """Refuse task counts above the mesh's number of cells (each MPI task owns cells).

    Parameters
    ----------
    counts : list of int
        Task counts (:func:`parse_partitions`).
    n_cells : int
        The mesh's cells, or an estimate of them (``about=True``: the message says so, and a
        count up to 25 % above it passes, to be checked against the mesh itself later: the
        estimate of a coarse grid's count is 10 % off).

    name : str
        What the errors call the counts (the CLI flag, or the library argument).

    Raises
    ------
    InputError
        Naming ``name`` and the counts that are too large.
    """
    limit = int(n_cells * 1.25) + 1 if about else int(n_cells)
    big = [int(n) for n in counts if int(n) > limit]
    if big:
        raise InputError(f"{name} {','.join(map(str, big))}: more MPI tasks than the "
                         f"mesh's {'about ' if about else ''}{int(n_cells):,} cells (each task "
                         "must own cells)")


def stale_part_files(folder: str | os.PathLike, graph_name: str, n_cells: int,
                     written=()) -> list[str]:
    """Partition files ``<graph_name>.part.<N>`` in ``folder``, not among the counts just
    ``written``, whose line count is not ``n_cells``: left by another mesh's run beside a
    ``graph_name`` that now describes this mesh."""
    import glob

    prefix = os.path.join(os.fspath(folder), f"{graph_name}.part.")
    written = set(map(int, written))
    stale = []
    for path in sorted(glob.glob(glob.escape(prefix) + "*")):
        tail = path[len(prefix):]
        if not (tail.isascii() and tail.isdigit()) or int(tail) in written:   # not '²'
            continue
        try:
            with open(path, "rb") as fh:
                lines = sum(1 for _ in fh)
        except OSError:
            continue
        if lines != int(n_cells):
            stale.append(path)
    return stale


def _connected(xadj, adjncy, n) -> int:
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    g = csr_matrix((np.ones(len(adjncy), dtype=np.int8), adjncy, xadj), shape=(n, n))
    return int(connected_components(g, directed=False)[0])


def partition_mesh(mesh: MPASMesh, nparts: int, *, seed: int = 0,
                   contiguous: bool | None = None) -> np.ndarray:
    """The METIS k-way partition of the mesh's cells into ``nparts`` parts, ``(nCells,)`` int.

    Parameters
    ----------
    mesh : MPASMesh
        The mesh.
    nparts : int
        Number of parts (MPI tasks), ``2 <= nparts <= nCells``.
    seed : int, optional
        METIS's random seed (fixed: the same partition on every run).
    contiguous : bool, optional
        Ask METIS for connected parts (default: when the cell graph is connected).
    """
    import pymetis

    nparts = int(nparts)
    if not 2 <= nparts <= mesh.n_cells:
        raise InputError(f"nparts must be in [2, nCells = {mesh.n_cells}], got {nparts}")
    xadj, adjncy = graph_csr(mesh)
    if contiguous is None:
        contiguous = _connected(xadj, adjncy, mesh.n_cells) == 1
    opts = pymetis.Options(seed=int(seed), ufactor=METIS_UFACTOR, contig=int(bool(contiguous)))
    graph = pymetis.CSRAdjacency(xadj.astype(np.int32), adjncy.astype(np.int32))
    _, parts = pymetis.part_graph(nparts, graph, options=opts)
    return np.asarray(parts, dtype=np.int64)


def partition_report(mesh: MPASMesh, parts: np.ndarray, nparts: int | None = None) -> dict:
    """Balance, edge cut and connectivity of a partition into ``nparts`` parts (default: the
    largest part id + 1; give it, or parts left empty at the top are not counted) — JSON-friendly."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    parts = np.asarray(parts)
    k = int(parts.max()) + 1 if nparts is None else int(nparts)
    counts = np.bincount(parts, minlength=k)
    xadj, adjncy = graph_csr(mesh)
    rows = np.repeat(np.arange(mesh.n_cells), np.diff(xadj))
    cut = int((parts[rows] != parts[adjncy]).sum() // 2)
    same = parts[rows] == parts[adjncy]
    g = csr_matrix((np.ones(int(same.sum()), dtype=np.int8), (rows[same], adjncy[same])),
                   shape=(mesh.n_cells, mesh.n_cells))
    ncomp, labels = connected_components(g, directed=False)
    # pieces of each part: the distinct (part, component) pairs (one pass, not one per part)
    pair = np.unique(parts.astype(np.int64) * max(int(ncomp), 1) + labels)
    pieces = np.bincount(pair // max(int(ncomp), 1), minlength=k)
    return {"nparts": k, "cells_min": int(counts.min()), "cells_max": int(counts.max()),
            "empty_parts": int((counts == 0).sum()),
            "imbalance": float(counts.max() / (mesh.n_cells / k)), "edge_cut": cut,
            "parts_connected": bool((pieces == 1).all()), "pieces_max": int(pieces.max())}


def write_partitions(mesh: MPASMesh, folder: str | os.PathLike, counts, *,
                     graph_name: str = "graph.info", seed: int = 0,
                     progress=None, name: str = "counts") -> dict:
    """Write ``graph.info`` and ``graph.info.part.<N>`` for each ``N`` in ``counts``
    (refused counts are named ``name`` in the error: the CLI gives its flag).

    Returns
    -------
    dict
        ``"graph"``: the graph file; ``"parts"``: ``N -> {"file", report}`` (the report's
        ``empty_parts``: tasks METIS gave no cell, which happens when ``N`` is near
        ``nCells``); ``"stale"``: other ``<graph_name>.part.<K>`` files in the folder whose
        line count is not this mesh's ``nCells`` (:func:`stale_part_files`).
    """
    counts = parse_partitions(counts, name=name)
    check_partition_counts(counts, mesh.n_cells, name=name)  # before any file is written
    folder = os.fspath(folder)
    graph = write_graph_info(mesh, os.path.join(folder, graph_name))
    out = {"graph": graph, "parts": {}}
    for n in counts:
        parts = partition_mesh(mesh, n, seed=seed)
        name = os.path.join(folder, f"{graph_name}.part.{n}")
        atomic_write_bytes(name, ("\n".join(map(str, parts.tolist())) + "\n").encode())
        out["parts"][n] = {"file": name, **partition_report(mesh, parts, n)}
        if progress is not None:
            progress.update(1)
    out["stale"] = stale_part_files(folder, graph_name, mesh.n_cells, counts)
    return out
