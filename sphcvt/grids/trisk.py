"""TRiSK tangential-reconstruction weights from an MPAS mesh's own fields.

Thuburn et al. (2009, J. Comput. Phys. 228:8321), eq. (33) with ``R_{i,v}`` = kite area / cell
area, in MPAS's layout: for edge ``e`` the edges of ``cellsOnEdge(1)`` after ``e``
counter-clockwise, then those of ``cellsOnEdge(2)``;
``weightsOnEdge = ±(1/2 - Σ R) dvEdge(e') / dcEdge(e)``, the sum running over the vertices of
the cell from ``e`` to ``e'``.  Only the connectivity, ``kiteAreasOnVertex``, ``areaCell``,
``dcEdge`` and ``dvEdge`` are used, so any mesh in the conventions of
:mod:`sphcvt.grids.mpas` (spherical or planar) gets its weights here.

The weights are computed edge row by edge row (:func:`trisk_rows`) from the cells in CSR form
(:class:`TriskCells`): a row needs only its two cells, so a large mesh is done in pieces of
rows without the ``(nEdges, 2 maxEdges)`` temporaries of a whole-mesh computation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["trisk_weights", "trisk_rows", "trisk_cells", "TriskCells", "kite_prefix_sums"]

#: edge rows per piece in :func:`trisk_weights` (~10 stencil entries each)
ROWS = 1 << 14


@dataclass
class TriskCells:
    """The cells of a mesh in CSR form, as the TRiSK weights need them.

    Attributes
    ----------
    sizes : (nCells,) int
        Edges of each cell.
    ptr : (nCells + 1,) int
        CSR offsets (cell ``c`` owns positions ``ptr[c]:ptr[c+1]``).
    cell_edges : (nc,) int
        The edges of each cell, counter-clockwise (``edgesOnCell`` without padding).
    G : (nc + 1,) float
        Prefix sums of the kites in CSR order (:func:`kite_prefix_sums`): position ``k`` of
        cell ``c`` holds the kite of the counter-clockwise end of its edge ``k`` in ``c``.
    area : (nCells,) float
        ``areaCell``.
    edge_cells : (nEdges, 2) int
        ``cellsOnEdge`` (every edge with two cells).
    dc, dv : (nEdges,) float
        ``dcEdge``, ``dvEdge``.
    """

    sizes: np.ndarray
    ptr: np.ndarray
    cell_edges: np.ndarray
    G: np.ndarray
    area: np.ndarray
    edge_cells: np.ndarray
    dc: np.ndarray
    dv: np.ndarray

    @property
    def max_edges(self) -> int:
        return int(self.sizes.max())


def kite_prefix_sums(kites, *, out: np.ndarray | None = None, start: int = 0) -> np.ndarray:
    """``G = [0, cumsum(kites)]``, or, given ``out``, its entries ``start + 1 : start + 1 + m``
    filled from ``out[start]`` on: the same sequential sums, so a piecewise computation gives
    the same numbers as the whole one."""
    kites = np.asarray(kites, dtype=float)
    if out is None:
        return np.concatenate([[0.0], np.cumsum(kites)])
    out[start + 1:start + 1 + len(kites)] = np.cumsum(np.concatenate([out[start:start + 1],
                                                                      kites]))[1:]
    return out


def _weights(t: TriskCells, c, a, s, e, cur, side) -> np.ndarray:
    """The weight of ``cur`` in the row of ``e``, reached from local position ``a`` of ``e``
    in cell ``c`` after ``s`` steps counter-clockwise; ``side`` 0 where ``c`` is
    ``cellsOnEdge(1)`` of ``e``."""
    base = t.ptr[c]
    mm = t.sizes[c]
    G = t.G
    b = a + s
    wrap = b > mm
    rsum = (G[base + np.minimum(b, mm)] - G[base + a]
            + np.where(wrap, G[base + np.where(wrap, b - mm, 0)] - G[base], 0.0)) / t.area[c]
    sign = np.where(t.edge_cells[cur, 0] == c, 1.0, -1.0) * np.where(side == 0, 1.0, -1.0)
    return sign * (0.5 - rsum) * t.dv[cur] / t.dc[e]


def _local_position(t: TriskCells, edges: np.ndarray, cells: np.ndarray, width: int) -> np.ndarray:
    """Local position of each edge in the counter-clockwise list of its cell."""
    j = np.arange(width)
    m = t.sizes[cells]
    ok = j[None, :] < m[:, None]
    pos = np.where(ok, t.ptr[cells][:, None] + j[None, :], 0)
    return np.argmax(ok & (t.cell_edges[pos] == edges[:, None]), axis=1)


def trisk_rows(t: TriskCells, edges, *, width: int | None = None, dtype=np.int64,
               partner: bool = False, first_only: bool = False):
    """Rows ``edges`` of ``edgesOnEdge`` (0-based, -1 padding), ``weightsOnEdge`` and
    ``nEdgesOnEdge``.

    Parameters
    ----------
    t : TriskCells
        The mesh's cells.
    edges : (k,) int
        The edges whose rows are wanted.
    width : int, optional
        Row width (default ``2 * maxEdges``).
    dtype : numpy integer type
        Of ``edgesOnEdge`` and ``nEdgesOnEdge``.
    partner : bool
        Also return, in each stencil slot, Thuburn's antisymmetric weight of the *transposed*
        entry ``W(e', e) = w(e', e) dcEdge(e') / dvEdge(e)`` (0 in padding), computed from the
        same cell: the rows of ``e'`` hold that weight, so the invariant checks can test
        ``W(e, e') = -W(e', e)`` without holding every row.
    first_only : bool
        Only the half of ``cellsOnEdge(1)`` (a boundary edge of a regional mesh, whose second
        cell is missing).

    Returns
    -------
    eoe : (k, width) int, woe : (k, width) float, neoe : (k,) int[, partner : (k, width) float]
    """
    edges = np.asarray(edges, dtype=np.int64)
    me = t.max_edges
    width = 2 * me if width is None else int(width)
    k = len(edges)
    eoe = np.full((k, width), -1, dtype=dtype)
    woe = np.zeros((k, width))
    wp = np.zeros((k, width)) if partner else None
    ec = t.edge_cells
    first_size = t.sizes[ec[edges, 0]]
    for side in ((0,) if first_only else (0, 1)):
        c_of = ec[edges, side]
        a_of = _local_position(t, edges, c_of, me)
        m_of = t.sizes[c_of]
        reps = m_of - 1
        k_of = np.repeat(np.arange(k), reps)
        s = np.arange(len(k_of)) - np.repeat(np.cumsum(reps) - reps, reps) + 1  # 1..m-1
        c = c_of[k_of]
        mm = m_of[k_of]
        a = a_of[k_of]
        e = edges[k_of]
        cur = t.cell_edges[t.ptr[c] + (a + s) % mm]
        side_arr = np.full(len(k_of), side)
        w = _weights(t, c, a, s, e, cur, side_arr)
        col = s - 1 if side == 0 else first_size[k_of] - 1 + s - 1
        eoe[k_of, col] = cur
        woe[k_of, col] = w
        if partner:
            # the same pair seen from cur: position (a + s) mod m of c, m - s steps on to e
            side_p = (ec[cur, 0] != c).astype(np.int64)
            w_p = _weights(t, c, (a + s) % mm, mm - s, cur, e, side_p)
            wp[k_of, col] = w_p * t.dc[cur] / t.dv[e]
    neoe = (t.sizes[ec[edges, 0]] - 1 if first_only
            else t.sizes[ec[edges, 0]] + t.sizes[ec[edges, 1]] - 2).astype(dtype)
    if partner:
        return eoe, woe, neoe, wp
    return eoe, woe, neoe


def trisk_cells(f: dict) -> TriskCells:
    """The :class:`TriskCells` of mesh fields (``nEdgesOnCell``, ``edgesOnCell``,
    ``verticesOnCell``, ``cellsOnEdge``, ``cellsOnVertex``, ``kiteAreasOnVertex``,
    ``areaCell``, ``dcEdge``, ``dvEdge``; 0-based, -1 padding)."""
    sizes = np.asarray(f["nEdgesOnCell"]).astype(np.int64)
    eoc, voc = f["edgesOnCell"], f["verticesOnCell"]
    cov, kav = f["cellsOnVertex"], f["kiteAreasOnVertex"]
    n, me = eoc.shape
    used = np.arange(me)[None, :] < sizes[:, None]
    cidx = np.repeat(np.arange(n), sizes)  # CSR order: cell by cell, slot by slot
    vert = voc[used]  # counter-clockwise end of each CSR edge
    slot = np.argmax(cov[vert] == cidx[:, None], axis=1)
    G = kite_prefix_sums(kav[vert, slot])
    del vert, slot, cidx
    return TriskCells(sizes=sizes, ptr=np.concatenate([[0], np.cumsum(sizes)]),
                      cell_edges=eoc[used].astype(np.int64), G=G, area=f["areaCell"],
                      edge_cells=np.asarray(f["cellsOnEdge"]), dc=f["dcEdge"], dv=f["dvEdge"])


def trisk_weights(f: dict, *, rows: int = ROWS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``edgesOnEdge`` (0-based, -1 padding), ``weightsOnEdge``, ``nEdgesOnEdge``.

    Parameters
    ----------
    f : dict
        Mesh fields with ``nEdgesOnCell``, ``edgesOnCell``, ``verticesOnCell``,
        ``cellsOnEdge``, ``cellsOnVertex``, ``kiteAreasOnVertex``, ``areaCell``, ``dcEdge``,
        ``dvEdge`` (every edge with two cells).
    rows : int, optional
        Edge rows computed at a time.
    """
    t = trisk_cells(f)
    ec = t.edge_cells
    ne = len(ec)
    dtype = np.int32 if ne <= 2**31 - 1 else np.int64
    max_edges = t.max_edges
    eoe = np.empty((ne, 2 * max_edges), dtype=dtype)
    woe = np.empty((ne, 2 * max_edges))
    neoe = np.empty(ne, dtype=dtype)
    for e0 in range(0, ne, rows):
        e1 = min(e0 + rows, ne)
        eoe[e0:e1], woe[e0:e1], neoe[e0:e1] = trisk_rows(t, np.arange(e0, e1), dtype=dtype)
    return eoe, woe, neoe
