"""Compiled (numba) loops behind the sphere core: topology, cell areas, closed-form moments.

Each kernel is a single pass over cells or CSR positions; they are cached on disk after the
first compilation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..tessellation.kernels import facet_normal, sph_tri_area

__all__ = ["build_topology", "cell_areas", "orient_triangles"]


@njit(cache=True)
def build_topology(tri, nbr, counts):  # pragma: no cover - compiled
    """Cells of the Voronoi diagram from an oriented triangulation.

    Parameters
    ----------
    tri : (nt, 3) int64
        Counter-clockwise triangles.
    nbr : (nt, 3) int64
        ``nbr[t, j]`` is the triangle opposite vertex ``tri[t, j]``.
    counts : (n,) int64
        Number of triangles at each generator (all >= 3).

    Returns
    -------
    ok : bool
        False when the triangulation is not a closed surface.
    cell_ptr, cell_vertices, cell_neighbors, cell_edges, edge_cells, edge_vertices
        See :class:`sphcvt.SphereVoronoi`.
    """
    nt = tri.shape[0]
    n = counts.shape[0]
    nc = 3 * nt
    cell_ptr = np.zeros(n + 1, np.int64)
    for i in range(n):
        cell_ptr[i + 1] = cell_ptr[i] + counts[i]
    head = np.full(n, -1, np.int64)
    for c in range(nc):
        p = tri[c // 3, c % 3]
        if head[p] < 0:
            head[p] = c
    cell_vertices = np.empty(nc, np.int64)
    cell_neighbors = np.empty(nc, np.int64)
    pos_corner = np.empty(nc, np.int64)  # corner at each position
    ok = True
    for p in range(n):
        c = head[p]
        for j in range(counts[p]):
            pos = cell_ptr[p] + j
            t = c // 3
            k = c % 3
            cell_vertices[pos] = t
            cell_neighbors[pos] = tri[t, (k + 2) % 3]
            pos_corner[pos] = c
            # next triangle counter-clockwise around p: across the edge (p, r), i.e. opposite
            # the corner at position k + 1
            tn = nbr[t, (k + 1) % 3]
            if tri[tn, 0] == p:
                kn = 0
            elif tri[tn, 1] == p:
                kn = 1
            elif tri[tn, 2] == p:
                kn = 2
            else:
                ok = False
                kn = 0
            c = 3 * tn + kn
        if c != head[p]:
            ok = False
    # corner -> position
    corner_pos = np.empty(nc, np.int64)
    for pos in range(nc):
        corner_pos[pos_corner[pos]] = pos
    ne = nc // 2
    cell_edges = np.full(nc, -1, np.int64)
    edge_cells = np.empty((ne, 2), np.int64)
    edge_vertices = np.empty((ne, 2), np.int64)
    e = 0
    for p in range(n):
        start = cell_ptr[p]
        end = cell_ptr[p + 1]
        for pos in range(start, end):
            r = cell_neighbors[pos]
            if p < r:
                if e >= ne:
                    ok = False
                    break
                nxt = pos + 1 if pos + 1 < end else start
                cell_edges[pos] = e
                edge_cells[e, 0] = p
                edge_cells[e, 1] = r
                edge_vertices[e, 0] = cell_vertices[pos]
                edge_vertices[e, 1] = cell_vertices[nxt]
                e += 1
    if e != ne:
        ok = False
    if ok:
        for p in range(n):
            start = cell_ptr[p]
            end = cell_ptr[p + 1]
            for pos in range(start, end):
                if cell_edges[pos] < 0:
                    # twin: the corner of r in the next triangle around p
                    nxt = pos + 1 if pos + 1 < end else start
                    tn = cell_vertices[nxt]
                    kn = pos_corner[nxt] % 3
                    twin = 3 * tn + (kn + 1) % 3
                    cell_edges[pos] = cell_edges[corner_pos[twin]]
    return ok, cell_ptr, cell_vertices, cell_neighbors, cell_edges, edge_cells, edge_vertices


@njit(cache=True)
def cell_areas(z, v, cell_ptr, cell_vertices):  # pragma: no cover - compiled
    """Areas of the cells on the unit sphere: sum of signed fan triangles (z_i, v_j, v_j+1)."""
    n = z.shape[0]
    out = np.zeros(n)
    for i in range(n):
        start = cell_ptr[i]
        end = cell_ptr[i + 1]
        s = 0.0
        for pos in range(start, end):
            a = cell_vertices[pos]
            b = cell_vertices[pos + 1] if pos + 1 < end else cell_vertices[start]
            s += sph_tri_area(z[i, 0], z[i, 1], z[i, 2], v[a, 0], v[a, 1], v[a, 2],
                           v[b, 0], v[b, 1], v[b, 2])
        out[i] = s
    return out


@njit(cache=True)
def orient_triangles(tri, nbr, unit, outward):  # pragma: no cover - compiled
    """Orient hull facets counter-clockwise from outside; return their circumcentre directions.

    ``tri`` and ``nbr`` are modified in place (columns 1 and 2 swapped where a facet is
    clockwise).  The circumcentre of a facet on the sphere is the pole of its plane on the
    outward side: the normalised ``(b - a) x (c - a)``; a facet of (near) zero area uses qhull's
    plane normal ``outward`` instead.  Also returns the number of facets at each point.
    """
    nt = tri.shape[0]
    centres = np.empty((nt, 3))
    counts = np.zeros(unit.shape[0], np.int64)
    for t in range(nt):
        i0 = tri[t, 0]
        i1 = tri[t, 1]
        i2 = tri[t, 2]
        c0, c1, c2, scale = facet_normal(unit, i0, i1, i2)
        if c0 * outward[t, 0] + c1 * outward[t, 1] + c2 * outward[t, 2] < 0:
            tri[t, 1] = i2
            tri[t, 2] = i1
            k = nbr[t, 1]
            nbr[t, 1] = nbr[t, 2]
            nbr[t, 2] = k
            c0 = -c0
            c1 = -c1
            c2 = -c2
        norm = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if norm <= 1e-14 * scale:
            c0 = outward[t, 0]
            c1 = outward[t, 1]
            c2 = outward[t, 2]
            norm = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        centres[t, 0] = c0 / norm
        centres[t, 1] = c1 / norm
        centres[t, 2] = c2 / norm
        counts[i0] += 1
        counts[i1] += 1
        counts[i2] += 1
    return centres, counts
