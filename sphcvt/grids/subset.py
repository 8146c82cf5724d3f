"""Subsets of MPAS meshes: the cells kept by a region or a cull mask, reindexed.

:func:`subset_mesh` is the one implementation behind ``sphcvt cull`` (:mod:`.cull`) and
``sphcvt region`` (:mod:`.region`).  It keeps the chosen cells, every vertex and edge that
touches one of them, and rewrites the connectivity with the conventions of MPAS-Tools' cell
culler (``MpasCellCuller.x``):

* cells, edges and vertices keep their relative order; ``indexTo*ID`` become ``1..n``;
* a vertex is kept when at least one of its cells is, an edge when at least one of its two
  cells is (its two vertices then are kept too);
* references to removed elements become padding (``0`` in the file, ``-1`` in memory) in place:
  ``cellsOnCell``, ``cellsOnVertex``, ``edgesOnVertex``;
* on a boundary edge (one cell kept) the kept cell is ``cellsOnEdge(1)``: where it was the
  second one the edge is turned round (both cells and both vertices swapped, so
  ``n × t · k`` keeps its sign);
* ``kiteAreasOnVertex`` of removed cells become 0 and ``areaTriangle`` is the sum of the kites
  left (MPAS-Tools' culler does the same);
* ``boundaryVertex``, ``boundaryEdge`` and ``boundaryCell`` flag the elements on the new
  boundary.

Where we differ from MPAS-Tools' culler, on purpose:

* an edge that is turned round also gets ``angleEdge + π`` and the sign of every TRiSK weight
  that involves it flipped (the culler copies both unchanged, so the reconstruction of the
  tangential velocity from a turned edge has the wrong sign);
* on a boundary edge ``edgesOnEdge`` / ``weightsOnEdge`` keep the kept cell's half of the
  TRiSK stencil, compacted, and ``nEdgesOnEdge`` is its length (the culler keeps the full
  length with zeros in place of removed edges); the weights are cell-local, so the TRiSK
  antisymmetry holds on every pair of the subset.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, MeshFileWarning
from .mpas import FIELDS, MPASMesh

__all__ = ["subset_mesh", "boundary_fields", "cell_adjacency", "graph_layers"]


def _map(old_to_new: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Apply an old -> new index map (``-1`` = removed) to an index array with ``-1`` padding."""
    idx = np.asarray(idx)
    has = idx >= 0
    out = old_to_new[np.where(has, idx, 0)]
    out[~has] = -1
    return out


def boundary_fields(mesh: MPASMesh) -> dict[str, np.ndarray]:
    """``boundaryVertex``, ``boundaryEdge``, ``boundaryCell`` of a mesh (0/1).

    A vertex is on the boundary when one of its ``cellsOnVertex`` is missing, an edge when one
    of its ``cellsOnEdge`` is, a cell when one of its ``cellsOnCell`` is.
    """
    f = mesh.fields
    used = np.arange(f["cellsOnCell"].shape[1])[None, :] < f["nEdgesOnCell"][:, None]
    return {
        "boundaryVertex": (f["cellsOnVertex"] < 0).any(axis=1).astype(np.int64),
        "boundaryEdge": (f["cellsOnEdge"] < 0).any(axis=1).astype(np.int64),
        "boundaryCell": (used & (f["cellsOnCell"] < 0)).any(axis=1).astype(np.int64),
    }


def cell_adjacency(mesh: MPASMesh):
    """The cell graph (``scipy.sparse.csr_matrix``, boolean, symmetric) from ``cellsOnEdge``."""
    from scipy.sparse import csr_matrix

    coe = mesh.fields["cellsOnEdge"]
    ok = (coe >= 0).all(axis=1)
    a, b = coe[ok, 0].astype(np.int64), coe[ok, 1].astype(np.int64)
    n = mesh.n_cells
    rows = np.concatenate([a, b])
    cols = np.concatenate([b, a])
    return csr_matrix((np.ones(len(rows), dtype=bool), (rows, cols)), shape=(n, n))


def graph_layers(adjacency, seed: np.ndarray, layers: int) -> np.ndarray:
    """Graph distance from the ``seed`` cells, up to ``layers`` (``-1`` beyond), ``(n,)`` int.

    Layer ``k`` holds the cells ``k`` steps (through ``cellsOnCell``) from the seed set: the
    relaxation/specified layers of MPAS-Limited-Area.
    """
    n = adjacency.shape[0]
    seed = np.asarray(seed, dtype=bool)
    if seed.shape != (n,):
        raise InputError(f"seed must have shape ({n},), got {seed.shape}")
    dist = np.full(n, -1, dtype=np.int64)
    dist[seed] = 0
    reached = seed.copy()
    frontier = seed.copy()
    for k in range(1, int(layers) + 1):
        nxt = (adjacency @ frontier.astype(np.uint8)) > 0
        nxt &= ~reached
        if not nxt.any():
            break
        dist[nxt] = k
        reached |= nxt
        frontier = nxt
    return dist


#: variables beyond :data:`sphcvt.grids.mpas.REQUIRED` that :func:`subset_mesh` renumbers
SUBSET_NEEDS = ("nEdgesOnEdge", "edgesOnEdge")


def require_subset_fields(mesh: MPASMesh, *, name: str = "the mesh",
                          coordinates: bool = True) -> None:
    """Refuse a mesh that :func:`subset_mesh` cannot cut (before any long work: the command
    line calls this right after reading GRID).

    Parameters
    ----------
    mesh : MPASMesh
        The mesh to cut.
    name : str, optional
        How the messages name it (the command line: ``GRID 'file.nc'``).
    coordinates : bool, optional
        Also refuse a spherical mesh whose ``lat*``/``lon*`` are out of range or are not the
        directions of its ``x/y/z`` (:func:`sphcvt.grids.check.latlon_problems`): a cut
        selects by x/y/z and copies lat/lon, so its output would carry them wrong; and warn
        (:class:`~sphcvt.errors.MeshFileWarning`) when ``sphere_radius`` is off the coordinates' radius by more than
        their rounding (:data:`~sphcvt.grids.check.RADIUS_WARNING`; the cut keeps both as
        they are).  :func:`subset_mesh` itself leaves these to the check before writing.

    Raises
    ------
    InputError
        Naming ``name``: the missing variables of :data:`SUBSET_NEEDS`, indices out of
        range, coordinates not finite, lat/lon wrong (``coordinates``).
    """
    missing = [v for v in SUBSET_NEEDS if v not in mesh.fields]
    if missing:  # the cut mesh's TRiSK connectivity is renumbered from these
        raise InputError(f"{name} has no variable(s) {missing}, which cutting it needs "
                         "(the TRiSK edge connectivity of a model-ready MPAS mesh)")
    f = mesh.fields
    sizes = {"nCells": mesh.n_cells, "nEdges": mesh.n_edges, "nVertices": mesh.n_vertices}
    bad = []
    for var, dim in _INDEX_TARGETS.items():
        if var in f:
            a = np.asarray(f[var])
            k = int(((a < -1) | (a >= sizes[dim])).sum())
            if k:
                bad.append(f"{var} ({k} outside 1..{sizes[dim]})")
    for var in ("xCell", "yCell", "zCell", "xVertex", "yVertex", "zVertex", "xEdge", "yEdge",
                "zEdge", "latCell", "lonCell"):
        if var in f and not np.all(np.isfinite(f[var])):
            bad.append(f"{var} (not finite)")
    if bad:
        raise InputError(f"{name} is not a valid MPAS mesh: {', '.join(bad)}; sphcvt check "
                         "says more")
    if coordinates and mesh.on_sphere:
        from .check import RADIUS_ERROR, RADIUS_WARNING, latlon_problems, radius_mismatch

        ranges, mismatch, worst, tol = latlon_problems(mesh)
        if ranges or mismatch:
            said = "; ".join(ranges + mismatch)
            if mismatch:
                said += f" (up to {worst:.3g} rad, tolerance {tol:.3g})"
            raise InputError(f"{name} has wrong latitudes/longitudes: {said}; a cut selects "
                             "cells by x/y/z and would copy them into its output (sphcvt "
                             "check says more)")
        rel, norm = radius_mismatch(mesh)
        if RADIUS_WARNING < rel < RADIUS_ERROR:
            import warnings

            warnings.warn(f"{name}: sphere_radius {float(mesh.radius):.10g} differs from the "
                          f"cell centres' distance from the origin {norm:.10g} ({rel:.2g} "
                          "relative); the output keeps both as they are (sphcvt check "
                          "warns of it too)", MeshFileWarning, stacklevel=2)


#: index variables and the dimension their entries point into
_INDEX_TARGETS = {"cellsOnCell": "nCells", "edgesOnCell": "nEdges", "verticesOnCell": "nVertices",
                  "cellsOnEdge": "nCells", "verticesOnEdge": "nVertices", "edgesOnEdge": "nEdges",
                  "cellsOnVertex": "nCells", "edgesOnVertex": "nEdges"}


def _kept_half(out: dict, bnd: np.ndarray, eoe: np.ndarray, woe, neoe: np.ndarray,
               was_boundary: np.ndarray) -> np.ndarray:
    """The TRiSK stencil of each boundary edge ``bnd`` of a subset (its kept cell first):
    the kept cell's edges counter-clockwise after it, in place of the row of the mesh it was
    cut from (``eoe`` and ``woe`` already renumbered, removed edges -1).

    The entries are found by edge, not by position: a mesh cut by another tool keeps rows
    whose halves no longer follow ``cellsOnEdge`` (MPAS-Tools' culler turns an edge round but
    leaves its row, MPAS-Limited-Area keeps a first cell that is gone).  Each kept entry
    takes the weight it had in the row.  Returns the rows whose weights are to be computed
    instead (:func:`_formula_rows`, once the signs are fixed): those without the whole half,
    and those that were boundary edges already (``was_boundary``): how a tool keeps a boundary
    row -- its halves, their order, the weights' signs after turning the edge round -- is
    its own."""
    eoc, ne_c = out["edgesOnCell"], np.asarray(out["nEdgesOnCell"], dtype=np.int64)
    rows = np.flatnonzero(bnd)
    c = out["cellsOnEdge"][rows, 0]
    m = ne_c[c]
    width = eoe.shape[1]
    me = eoc.shape[1]
    j = np.arange(me)[None, :]
    a = np.argmax((eoc[c] == rows[:, None]) & (j < m[:, None]), axis=1)   # e's place in c
    want = np.where(j < (m - 1)[:, None], eoc[c[:, None], (a[:, None] + 1 + j) % m[:, None]], -1)
    if want.shape[1] < width:
        want = np.pad(want, ((0, 0), (0, width - want.shape[1])), constant_values=-1)
    want = want[:, :width]
    old = eoe[rows]
    hit = (old[:, None, :] == want[:, :, None]) & (want[:, :, None] >= 0)   # (k, width, width)
    found = hit.any(axis=2)
    complete = (found | (want < 0)).all(axis=1) & ~was_boundary[rows]
    if woe is not None:
        w_old = woe[rows]
        w = np.where(found, np.take_along_axis(w_old, np.argmax(hit, axis=2), axis=1), 0.0)
    eoe[rows] = want
    neoe[rows] = m - 1
    if woe is None:
        return rows[:0]
    woe[rows] = w
    return rows[~complete]


def _formula_rows(out: dict, redo: np.ndarray, eoe: np.ndarray, woe: np.ndarray,
                  neoe: np.ndarray) -> None:
    """Rows ``redo`` from the TRiSK formula on the subset's own fields and orientation
    (a boundary edge, its kept cell first: that cell's half)."""
    from .trisk import trisk_cells, trisk_rows

    t = trisk_cells(out)
    one = t.edge_cells[redo, 1] < 0
    for rows, first_only in ((redo[one], True), (redo[~one], False)):
        if len(rows):
            e_r, w_r, n_r = trisk_rows(t, rows, width=eoe.shape[1], first_only=first_only)
            eoe[rows], woe[rows], neoe[rows] = e_r, w_r, n_r



#: carried edge variables that are components along the edge's normal or tangent (MPAS-A's
#: and MPAS-O's names): negated on an edge a cut turns round; other carried variables are
#: copied as they are (``info["maps"]["flipped"]`` lists the turned edges)
NORMAL_COMPONENTS = frozenset({
    "u", "u_init", "ru", "ru_p", "ru_save", "tend_u", "v",
    "normalVelocity", "normalVelocityForcing", "normalBarotropicVelocity",
    "normalBaroclinicVelocity", "normalTransportVelocity", "normalGMBolusVelocity",
    "tangentialVelocity", "edgeNormalVectors", "edgeTangentVectors"})


def subset_mesh(mesh: MPASMesh, keep, *, history: str | None = None,
                source: str = "sphcvt") -> tuple[MPASMesh, dict]:
    """The mesh of the cells ``keep`` (MPAS-Tools' culled-mesh conventions; module docstring).

    Parameters
    ----------
    mesh : MPASMesh
        A global, regional or culled mesh (0-based).
    keep : (nCells,) array_like of bool
        Cells to keep.
    history : str, optional
        Line prepended to the ``history`` attribute.
    source : str, optional
        The ``source`` attribute.

    Returns
    -------
    mesh : MPASMesh
        The subset, with ``boundaryVertex/Edge/Cell``.
    maps : dict
        ``"cell"``, ``"edge"``, ``"vertex"``: old -> new index (``-1`` removed), and
        ``"cells"``, ``"edges"``, ``"vertices"``: the old index of each new element; ``"flipped"``:
        old indices of the edges turned round.
    """
    from .check import without_padding

    mesh = without_padding(mesh)   # padding as check_mesh reads it, whatever it held
    f = mesh.fields
    require_subset_fields(mesh, coordinates=False)
    keep = np.asarray(keep)
    if keep.dtype != bool or keep.shape != (mesh.n_cells,):
        raise InputError(f"keep must be a boolean array of shape ({mesh.n_cells},), "
                         f"got {keep.dtype} {keep.shape}")
    if not keep.any():
        raise InputError("the subset keeps no cell")
    itype = np.int32 if max(mesh.n_cells, mesh.n_edges, mesh.n_vertices) < 2**31 - 1 \
        else np.int64
    cell_map = np.full(mesh.n_cells, -1, dtype=itype)
    cells = np.flatnonzero(keep)
    cell_map[cells] = np.arange(len(cells))
    cov = f["cellsOnVertex"]
    vkeep = ((cov >= 0) & keep[np.where(cov >= 0, cov, 0)]).any(axis=1)
    coe = f["cellsOnEdge"]
    ekeep = ((coe >= 0) & keep[np.where(coe >= 0, coe, 0)]).any(axis=1)
    vertices, edges = np.flatnonzero(vkeep), np.flatnonzero(ekeep)
    vert_map = np.full(mesh.n_vertices, -1, dtype=itype)
    vert_map[vertices] = np.arange(len(vertices))
    edge_map = np.full(mesh.n_edges, -1, dtype=itype)
    edge_map[edges] = np.arange(len(edges))
    rows = {"nCells": cells, "nEdges": edges, "nVertices": vertices}

    nsides = f["nEdgesOnCell"][cells]
    max_edges = int(nsides.max())
    out: dict[str, np.ndarray] = {}
    for name, data in f.items():
        if name not in FIELDS:
            continue
        dims, kind, _, _ = FIELDS[name]
        data = np.asarray(data)
        if len(dims) > 1 and dims[1] in ("maxEdges", "maxEdges2"):
            width = max_edges if dims[1] == "maxEdges" else 2 * max_edges
            out[name] = data[rows[dims[0]], :width]  # a new array (fancy indexing)
        else:
            out[name] = data[rows[dims[0]]]
    for name, mp in (("cellsOnCell", cell_map), ("edgesOnCell", edge_map),
                     ("verticesOnCell", vert_map), ("cellsOnEdge", cell_map),
                     ("verticesOnEdge", vert_map), ("edgesOnEdge", edge_map),
                     ("cellsOnVertex", cell_map), ("edgesOnVertex", edge_map)):
        out[name] = _map(mp, out[name])
    for name, n in (("indexToCellID", len(cells)), ("indexToEdgeID", len(edges)),
                    ("indexToVertexID", len(vertices))):
        out[name] = np.arange(n, dtype=np.int64)

    # ------------------------------------------------------------ boundary edges
    c_new = out["cellsOnEdge"]
    flip_new = c_new[:, 0] < 0  # the kept cell is the second: turn the edge round
    c_new[flip_new] = c_new[flip_new][:, ::-1]
    out["verticesOnEdge"][flip_new] = out["verticesOnEdge"][flip_new][:, ::-1]
    if "angleEdge" in out:
        a = out["angleEdge"][flip_new] + np.pi
        out["angleEdge"][flip_new] = np.where(a > np.pi, a - 2.0 * np.pi, a)
    bnd = c_new[:, 1] < 0
    sign = np.where(flip_new, -1.0, 1.0)
    if "edgesOnEdge" in out:
        eoe = out["edgesOnEdge"]
        woe = out.get("weightsOnEdge")
        neoe = out["nEdgesOnEdge"]
        # a mesh another tool cut: how it kept its boundary rows is its own -- MPAS-Tools'
        # culler turns an edge round without changing the signs of its weights, nor of the
        # rows that hold it -- so its weights are computed again from the TRiSK formula on
        # the subset's fields (with the kites it needs); sphcvt's own cuts keep their rows
        # (and their files' bytes)
        ours = str(mesh.attrs.get("source", "")).startswith("sphcvt")
        foreign = (bool((coe < 0).any()) and not ours and woe is not None
                   and "kiteAreasOnVertex" in out and "areaCell" in out)
        was_boundary = np.full(len(edges), foreign)
        redo = (_kept_half(out, bnd, eoe, woe, neoe, was_boundary) if bnd.any()
                else bnd[:0])
        if foreign:
            redo = np.arange(len(eoe))
        elif woe is not None and "kiteAreasOnVertex" not in out:
            redo = redo[:0]   # no kites, no formula: the rows found by edge stay
        if woe is not None:
            valid = eoe >= 0
            colsign = np.where(valid, sign[np.where(valid, eoe, 0)], 1.0)
            woe *= sign[:, None] * colsign
            woe[~valid] = 0.0
            if len(redo):
                _formula_rows(out, redo, eoe, woe, neoe)

    # ------------------------------------------------------------ vertices
    cov_new = out["cellsOnVertex"]
    if "kiteAreasOnVertex" in out:
        out["kiteAreasOnVertex"] = np.where(cov_new >= 0, out["kiteAreasOnVertex"], 0.0)
        partial = (cov_new < 0).any(axis=1)
        if "areaTriangle" in out and partial.any():
            out["areaTriangle"][partial] = out["kiteAreasOnVertex"][partial].sum(axis=1)

    carried = {k: v.rows(rows) for k, v in mesh.carried.items()}
    for k, v in carried.items():
        if k in NORMAL_COMPONENTS and "nEdges" in v.dims and flip_new.any():
            # an edge turned round: its normal (and tangent) points the other way
            axis = v.dims.index("nEdges")
            shape = [1] * v.data.ndim
            shape[axis] = -1
            v.data = v.data * np.where(flip_new, -1, 1).reshape(shape).astype(v.data.dtype)
    sub = MPASMesh(radius=mesh.radius, fields=out, attrs=dict(mesh.attrs),
                   read_from=mesh.read_from, carried=carried)
    sub.fields.update(boundary_fields(sub))
    old_hist = str(mesh.attrs.get("history", ""))
    if history:
        sub.attrs["history"] = history + ("\n" + old_hist if old_hist else "")
    if "file_id" in mesh.attrs:
        parent = str(mesh.attrs["file_id"])
        if mesh.attrs.get("parent_id"):
            parent += "\n" + str(mesh.attrs["parent_id"])
        sub.attrs["parent_id"] = parent
    import hashlib

    digest = hashlib.sha1(cells.astype(np.int64).tobytes()
                          + str(mesh.attrs.get("file_id", "")).encode()).hexdigest()[:10]
    sub.attrs["file_id"] = digest
    sub.attrs["source"] = source
    maps = {"cell": cell_map, "edge": edge_map, "vertex": vert_map, "cells": cells,
            "edges": edges, "vertices": vertices, "flipped": edges[flip_new]}
    return sub, maps
