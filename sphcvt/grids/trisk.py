"""TRiSK tangential-reconstruction weights from an MPAS mesh's own fields.

Thuburn et al. (2009, J. Comput. Phys. 228:8321), eq. (33) with ``R_{i,v}`` = kite area / cell
area, in MPAS's layout: for edge ``e`` the edges of ``cellsOnEdge(1)`` after ``e``
counter-clockwise, then those of ``cellsOnEdge(2)``;
``weightsOnEdge = ±(1/2 - Σ R) dvEdge(e') / dcEdge(e)``, the sum running over the vertices of
the cell from ``e`` to ``e'``.  Only the connectivity, ``kiteAreasOnVertex``, ``areaCell``,
``dcEdge`` and ``dvEdge`` are used, so any mesh in the conventions of
:mod:`sphcvt.grids.mpas` (spherical or planar) gets its weights here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["trisk_weights"]


def trisk_weights(f: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``edgesOnEdge`` (0-based, -1 padding), ``weightsOnEdge``, ``nEdgesOnEdge``.

    Parameters
    ----------
    f : dict
        Mesh fields with ``nEdgesOnCell``, ``edgesOnCell``, ``verticesOnCell``,
        ``cellsOnEdge``, ``cellsOnVertex``, ``kiteAreasOnVertex``, ``areaCell``, ``dcEdge``,
        ``dvEdge`` (every edge with two cells).
    """
    sizes = np.asarray(f["nEdgesOnCell"]).astype(np.int64)
    eoc, voc = f["edgesOnCell"], f["verticesOnCell"]
    ec = f["cellsOnEdge"]
    cov, kav = f["cellsOnVertex"], f["kiteAreasOnVertex"]
    dc, dv, area = f["dcEdge"], f["dvEdge"], f["areaCell"]
    n, me = eoc.shape
    ne = len(ec)
    used = np.arange(me)[None, :] < sizes[:, None]
    cidx = np.repeat(np.arange(n), sizes)  # CSR order: cell by cell, slot by slot
    ptr = np.concatenate([[0], np.cumsum(sizes)])
    cell_edges = eoc[used]
    vert = voc[used]  # counter-clockwise end of each CSR edge
    slot = np.argmax(cov[vert] == cidx[:, None], axis=1)
    kite_csr = kav[vert, slot]
    G = np.concatenate([[0.0], np.cumsum(kite_csr)])
    m = sizes[cidx]
    local = np.arange(len(cidx)) - ptr[cidx]
    reps = m - 1
    k_of = np.repeat(np.arange(len(cidx)), reps)
    s = np.arange(len(k_of)) - np.repeat(np.cumsum(reps) - reps, reps) + 1  # 1..m-1
    c = cidx[k_of]
    base = ptr[c]
    mm = m[k_of]
    a = local[k_of]
    b = a + s
    cur = cell_edges[base + b % mm]
    e = cell_edges[k_of]
    wrap = b > mm
    rsum = (G[base + np.minimum(b, mm)] - G[base + a]
            + np.where(wrap, G[base + np.where(wrap, b - mm, 0)] - G[base], 0.0)) / area[c]
    side = (ec[e, 0] != c).astype(np.int64)  # 0: c is cellsOnEdge(1)
    sign = np.where(ec[cur, 0] == c, 1.0, -1.0) * np.where(side == 0, 1.0, -1.0)
    w = sign * (0.5 - rsum) * dv[cur] / dc[e]
    col = np.where(side == 0, s - 1, sizes[ec[e, 0]] - 1 + s - 1)
    max_edges = int(sizes.max())
    eoe = np.full((ne, 2 * max_edges), -1, dtype=np.int64)
    woe = np.zeros((ne, 2 * max_edges))
    eoe[e, col] = cur
    woe[e, col] = w
    neoe = (sizes[ec[:, 0]] + sizes[ec[:, 1]] - 2).astype(np.int64)
    return eoe, woe, neoe
