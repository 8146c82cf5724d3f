"""The restricted Voronoi diagram (RVD) of generators on a triangulated surface, and its evaluator.

The cell of generator ``z_i`` on a surface S is ``S ∩ Vor_i`` with ``Vor_i`` its 3-D Voronoi
cell (the Euclidean distance of the constrained CVT).  On a triangle mesh every piece
``T ∩ Vor_i`` is a convex polygon, so the diagram is computed as in geogram's ``RVD`` (Yan,
Lévy, Liu, Tu & Wang 2009): triangle by triangle, starting from the generators nearest to
its corners (a KD-tree query), each triangle is clipped by the bisector planes of a
generator's nearest neighbours in order of distance until the *security radius* is met (a
neighbour farther than twice the largest distance from ``z_i`` to the clipped polygon cannot
cut it), and the neighbours across the polygon's bisector edges are visited next, until the
triangle is covered.  A generator whose neighbour list ran out before the security radius was
met gets a longer list and its triangles are clipped again, so the diagram is exact whatever
the spacing.  The loop is compiled (numba).

Pieces are convex polygons in R^3 with a label per edge: the neighbour cell across a bisector
edge (``>= 0``) or ``-1 - k`` for edge ``k`` of the triangle (``v_k -> v_{k+1}``).  Their
moments come from the one moment engine (:func:`sphcvt.tessellation.engine.flat_moments`):
each piece is fanned from its first corner into flat triangles (closed forms for a constant
density, triangle rules otherwise).

Analytic surfaces (torus, developable patch) are evaluated on a fine inscribed triangulation
``S_h`` with the quadrature nodes *mapped to the exact surface* by its closest-point
projection π, weighted by the area Jacobian ``J = |n_T · n| / ((1 + t κ1)(1 + t κ2))`` (``t``
the signed distance of the node from S, ``κ`` the principal curvatures): the energy is then
that of the partition ``{π(S_h ∩ Vor_i)}`` of the exact surface,

    F_h(z) = Σ_i ∫_{S_h ∩ Vor_i} ρ(π x) |π x - z_i|^2 J(x) dA(x),

within quadrature error.  F_h differs from the true energy F only at second order in the
distance δ between the mapped cell boundaries and the true ones (the Voronoi partition is
stationary), δ ≈ η κ |z_j - z_i| / 2 with η <= h^2 κ / 8 the gap between ``S_h`` and S (the
bisector planes cross S nearly at right angles).  The derivative of F_h has, besides
``2 (m_i z_i - M_i)``, a boundary term, because on the flat bisector ``|π x - z_i|^2 -
|π x - z_j|^2 = 2 (π x - x) · (z_j - z_i)`` does not vanish:

    B_i = Σ_j ∫_{Γ_ij} 2 ρ(π x) J(x) ((π x - x) · (z_j - z_i)) (x - z_i) / |P_T (z_j - z_i)| ds,

(``Γ_ij`` the flat bisector edges of cell i, ``P_T`` the projection to the triangle's plane),
computed by Gauss-Legendre rules on every bisector edge.  The evaluation reports the
*effective* first moment ``M_i - B_i / 2``, so that the gradient ``P_i 2 (m_i z_i - M_i)`` of
Liu et al.'s eq. (7), the constrained centroids of Theorem 2.1 and the residuals are those of
F_h exactly and every optimizer converges on F_h to any tolerance.  (``B`` is zero on a
triangle mesh, where π is the identity.)
"""

from __future__ import annotations

import numpy as np
from numba import njit

import functools
from dataclasses import dataclass

from .._validate import positive_int
from ..density import ConstantDensity, as_density, check_not_all_zero
from ..errors import DegenerateInputError, duplicate_pairs_error
from ..tolerances import tol
from .engine import DensityValues, _flat_accumulate, _flat_nodes, adjacency_kites, flat_moments
from .evaluation import CellMoments, Evaluation, energy_noise
from .kernels import flat_tri_jacobian
from .triangle_rules import gauss_legendre

__all__ = ["MeshData", "triangle_adjacency", "patch_areas", "RVDPieces", "restricted_voronoi",
           "RestrictedVoronoi", "RVDEvaluator", "DEFAULT_NEIGHBOURS", "piece_components",
           "TranslatedMoments"]

#: neighbours first tried per generator (the list grows where the security radius needs it)
DEFAULT_NEIGHBOURS = 20

_QCHUNK = 1 << 16


# --------------------------------------------------------------------------- the clipping
@njit(cache=True)
def _grow_int(a, cap):  # pragma: no cover - compiled
    out = np.empty(cap, a.dtype)
    out[:a.shape[0]] = a
    return out


@njit(cache=True)
def _grow_pts(a, cap):  # pragma: no cover - compiled
    out = np.empty((cap, 3))
    out[:a.shape[0]] = a
    return out


@njit(cache=True)
def _rvd_pieces(V, T, tris, seed_ptr, seed_idx, z, nbr_ptr, nbr_idx):  # pragma: no cover
    """Clip the triangles ``tris`` by the 3-D Voronoi cells of ``z`` (see the module notes).

    Returns ``(ptri, pcell, pptr, pv, plab, fail_cell, fail_tri)``: per piece its triangle,
    cell and offsets into the corners ``pv`` / edge labels ``plab``; generators whose
    neighbour list ended before the security radius, and the positions in ``tris`` of the
    triangles they touched (to be clipped again).
    """
    n = z.shape[0]
    ntr = tris.shape[0]
    maxdeg = 0
    for i in range(n):
        maxdeg = max(maxdeg, nbr_ptr[i + 1] - nbr_ptr[i])
    cap = maxdeg + 8
    cur = np.empty((cap, 3))
    curl = np.empty(cap, np.int64)
    nxt = np.empty((cap, 3))
    nxtl = np.empty(cap, np.int64)
    mark = np.zeros(n, np.int64)
    stack = np.empty(n, np.int64)
    fail_cell = np.zeros(n, np.bool_)
    fail_tri = np.zeros(ntr, np.bool_)
    pcap = 2 * ntr + 16
    vcap = 5 * pcap
    ptri = np.empty(pcap, np.int64)
    pcell = np.empty(pcap, np.int64)
    pptr = np.empty(pcap + 1, np.int64)
    pv = np.empty((vcap, 3))
    plab = np.empty(vcap, np.int64)
    npc = 0
    nvt = 0
    pptr[0] = 0
    for s in range(ntr):
        t = tris[s]
        stamp = s + 1
        top = 0
        for q in range(seed_ptr[s], seed_ptr[s + 1]):
            i = seed_idx[q]
            if mark[i] != stamp:
                mark[i] = stamp
                stack[top] = i
                top += 1
        while top > 0:
            top -= 1
            i = stack[top]
            zi0 = z[i, 0]
            zi1 = z[i, 1]
            zi2 = z[i, 2]
            m = 3
            R2 = 0.0
            for k in range(3):
                for c in range(3):
                    cur[k, c] = V[T[t, k], c]
                curl[k] = -1 - k
                d0 = cur[k, 0] - zi0
                d1 = cur[k, 1] - zi1
                d2 = cur[k, 2] - zi2
                R2 = max(R2, d0 * d0 + d1 * d1 + d2 * d2)
            exhausted = True
            for q in range(nbr_ptr[i], nbr_ptr[i + 1]):
                j = nbr_idx[q]
                e0 = z[j, 0] - zi0
                e1 = z[j, 1] - zi1
                e2 = z[j, 2] - zi2
                if e0 * e0 + e1 * e1 + e2 * e2 > 4.0 * R2:
                    exhausted = False  # the security radius: no farther neighbour can cut
                    break
                h0 = 0.5 * (z[j, 0] + zi0)
                h1 = 0.5 * (z[j, 1] + zi1)
                h2 = 0.5 * (z[j, 2] + zi2)
                fmax = -np.inf
                for p in range(m):
                    f = (cur[p, 0] - h0) * e0 + (cur[p, 1] - h1) * e1 + (cur[p, 2] - h2) * e2
                    fmax = max(fmax, f)
                if fmax <= 0.0:
                    continue
                mm = 0
                fa = (cur[0, 0] - h0) * e0 + (cur[0, 1] - h1) * e1 + (cur[0, 2] - h2) * e2
                for p in range(m):
                    p2 = p + 1 if p + 1 < m else 0
                    fb = ((cur[p2, 0] - h0) * e0 + (cur[p2, 1] - h1) * e1
                          + (cur[p2, 2] - h2) * e2)
                    if fa <= 0.0:
                        for c in range(3):
                            nxt[mm, c] = cur[p, c]
                        nxtl[mm] = curl[p]
                        mm += 1
                        if fb > 0.0:
                            w = fa / (fa - fb)
                            for c in range(3):
                                nxt[mm, c] = cur[p, c] + w * (cur[p2, c] - cur[p, c])
                            nxtl[mm] = j
                            mm += 1
                    elif fb <= 0.0:
                        w = fa / (fa - fb)
                        for c in range(3):
                            nxt[mm, c] = cur[p, c] + w * (cur[p2, c] - cur[p, c])
                        nxtl[mm] = curl[p]
                        mm += 1
                    fa = fb
                m = mm
                R2 = 0.0
                for p in range(m):
                    for c in range(3):
                        cur[p, c] = nxt[p, c]
                    curl[p] = nxtl[p]
                    d0 = cur[p, 0] - zi0
                    d1 = cur[p, 1] - zi1
                    d2 = cur[p, 2] - zi2
                    R2 = max(R2, d0 * d0 + d1 * d1 + d2 * d2)
                if m == 0:
                    exhausted = False
                    break
            if exhausted and nbr_ptr[i + 1] - nbr_ptr[i] < n - 1:
                fail_cell[i] = True
                fail_tri[s] = True
            if m < 3:
                continue
            if npc + 1 >= pcap:
                pcap *= 2
                ptri = _grow_int(ptri, pcap)
                pcell = _grow_int(pcell, pcap)
                pptr = _grow_int(pptr, pcap + 1)
            if nvt + m >= vcap:
                vcap = 2 * vcap + m
                pv = _grow_pts(pv, vcap)
                plab = _grow_int(plab, vcap)
            ptri[npc] = t
            pcell[npc] = i
            for p in range(m):
                for c in range(3):
                    pv[nvt + p, c] = cur[p, c]
                plab[nvt + p] = curl[p]
                j = curl[p]
                if j >= 0 and mark[j] != stamp:
                    mark[j] = stamp
                    stack[top] = j
                    top += 1
            nvt += m
            npc += 1
            pptr[npc] = nvt
    return (ptri[:npc].copy(), pcell[:npc].copy(), pptr[:npc + 1].copy(), pv[:nvt].copy(),
            plab[:nvt].copy(), fail_cell, fail_tri)


@njit(cache=True)
def _piece_areas(pptr, pv):  # pragma: no cover - compiled
    """Areas of the convex pieces (fans from the first corner)."""
    npc = pptr.shape[0] - 1
    out = np.zeros(npc)
    for k in range(npc):
        s = pptr[k]
        for p in range(s + 1, pptr[k + 1] - 1):
            out[k] += 0.5 * flat_tri_jacobian(pv[s], pv[p], pv[p + 1], 3)
    return out


@njit(cache=True)
def _fans(pcell, pptr, pv):  # pragma: no cover - compiled
    """Fan triangles ``(c_0, c_p, c_{p+1})`` of every piece: cells, pieces, corners."""
    npc = pcell.shape[0]
    nf = 0
    for k in range(npc):
        nf += pptr[k + 1] - pptr[k] - 2
    cell = np.empty(nf, np.int64)
    piece = np.empty(nf, np.int64)
    tri = np.empty((nf, 3, 3))
    r = 0
    for k in range(npc):
        s = pptr[k]
        for p in range(s + 1, pptr[k + 1] - 1):
            cell[r] = pcell[k]
            piece[r] = k
            for c in range(3):
                tri[r, 0, c] = pv[s, c]
                tri[r, 1, c] = pv[p, c]
                tri[r, 2, c] = pv[p + 1, c]
            r += 1
    return cell, piece, tri


@njit(cache=True)
def _edge_rows(pptr, plab, ptri, tri_adj, kind):  # pragma: no cover - compiled
    """Piece edges ``(piece, start corner, end corner)`` of one kind: bisector edges
    (``kind = 0``, label >= 0) or edges on the mesh boundary (``kind = 1``)."""
    npc = pptr.shape[0] - 1
    count = 0
    for k in range(npc):
        for p in range(pptr[k], pptr[k + 1]):
            lab = plab[p]
            if (kind == 0 and lab >= 0) or (kind == 1 and lab < 0
                                             and tri_adj[ptri[k], -1 - lab] < 0):
                count += 1
    out = np.empty((count, 3), np.int64)
    r = 0
    for k in range(npc):
        s = pptr[k]
        e = pptr[k + 1]
        for p in range(s, e):
            lab = plab[p]
            if (kind == 0 and lab >= 0) or (kind == 1 and lab < 0
                                             and tri_adj[ptri[k], -1 - lab] < 0):
                out[r, 0] = k
                out[r, 1] = p
                out[r, 2] = p + 1 if p + 1 < e else s
                r += 1
    return out


#: 3-point Gauss-Legendre rule on [0, 1]: nodes and weights
_GAUSS3 = gauss_legendre(3)


@njit(cache=True)
def _edge_nodes(pv, rows, s):  # pragma: no cover - compiled
    """Nodes ``a + s_g (b - a)`` (ne, g, 3) of a 1-D rule on the piece edges ``rows``."""
    ne = rows.shape[0]
    g = s.shape[0]
    x = np.empty((ne, g, 3))
    for e in range(ne):
        p = rows[e, 1]
        p2 = rows[e, 2]
        for k in range(g):
            for c in range(3):
                x[e, k, c] = pv[p, c] + s[k] * (pv[p2, c] - pv[p, c])
    return x


@njit(cache=True)
def _boundary_sum(rows, pcell, plab, pv, x, y, J, rho, nT, z, ws):  # pragma: no cover
    """``B_i = Σ_edges Σ_g w_g |b - a| 2 ρ J ((y - x)·d) (x - z_i) / |P_T d|`` (module notes)."""
    n = z.shape[0]
    B = np.zeros((n, 3))
    for e in range(rows.shape[0]):
        k = rows[e, 0]
        p = rows[e, 1]
        p2 = rows[e, 2]
        i = pcell[k]
        j = plab[p]
        d0 = z[j, 0] - z[i, 0]
        d1 = z[j, 1] - z[i, 1]
        d2 = z[j, 2] - z[i, 2]
        dn = d0 * nT[e, 0] + d1 * nT[e, 1] + d2 * nT[e, 2]
        t0 = d0 - dn * nT[e, 0]
        t1 = d1 - dn * nT[e, 1]
        t2 = d2 - dn * nT[e, 2]
        norm = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        if not norm > 0.0:
            continue
        l0 = pv[p2, 0] - pv[p, 0]
        l1 = pv[p2, 1] - pv[p, 1]
        l2 = pv[p2, 2] - pv[p, 2]
        scale = 2.0 * np.sqrt(l0 * l0 + l1 * l1 + l2 * l2) / norm
        for g in range(ws.shape[0]):
            gap = ((y[e, g, 0] - x[e, g, 0]) * d0 + (y[e, g, 1] - x[e, g, 1]) * d1
                   + (y[e, g, 2] - x[e, g, 2]) * d2)
            c = ws[g] * scale * rho[e, g] * J[e, g] * gap
            for a in range(3):
                B[i, a] += c * (x[e, g, a] - z[i, a])
    return B


# --------------------------------------------------------------------------- the mesh
class MeshData:
    """A triangulation as the RVD needs it.

    Attributes
    ----------
    vertices : (nv, 3) float64
    triangles : (nt, 3) int64
    adjacency : (nt, 3) int64
        The triangle across edge ``k`` (``v_k -> v_{k+1}``) of each triangle, -1 on the
        boundary.
    normals : (nt, 3) float64
        Unit normals ``(v_1 - v_0) x (v_2 - v_0) / |...|``.
    areas : (nt,) float64
    """

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray) -> None:
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.triangles = np.ascontiguousarray(triangles, dtype=np.int64)
        V, T = self.vertices, self.triangles
        cr = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
        norm = np.sqrt(np.einsum("ij,ij->i", cr, cr))
        self.areas = 0.5 * norm
        self.normals = cr / np.where(norm > 0, norm, 1.0)[:, None]
        self.adjacency = triangle_adjacency(T)

    @property
    def area(self) -> float:
        return float(self.areas.sum())

    def moved(self, vertices: np.ndarray) -> "MeshData":
        """The same triangulation with the vertices ``vertices``, which must be these moved
        by an exact translation (a mesh in its own coordinates): triangles, adjacency,
        normals and areas are shared -- the translation's differences are exact, so they
        are the same numbers."""
        out = object.__new__(MeshData)
        out.__dict__.update(self.__dict__)
        out.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        return out


def patch_areas(surface, mesh: MeshData, degree: int = 12) -> np.ndarray:
    """(nt,) float: the areas of the patches of an analytic surface that its triangulation's
    triangles map to (degree-12 rule on each whole triangle, mapped nodes; computed once per
    mesh and cached on it)."""
    cached = getattr(mesh, "_patch_areas", None)
    if cached is not None:
        return cached
    from .triangle_rules import triangle_rule

    bary, w = triangle_rule(degree)
    tri = np.ascontiguousarray(mesh.vertices[mesh.triangles])
    out = np.empty(len(tri))
    for lo in range(0, len(tri), _QCHUNK):
        hi = min(lo + _QCHUNK, len(tri))
        nodes, wts = _flat_nodes(tri, lo, hi, np.ascontiguousarray(bary), w)
        _, J = surface.map_nodes(nodes, mesh.normals[lo:hi])
        out[lo:hi] = (wts * J).sum(axis=1)
    mesh._patch_areas = out
    return out


def triangle_adjacency(triangles: np.ndarray) -> np.ndarray:
    """(nt, 3) int64: the triangle sharing edge ``k`` (``v_k -> v_{k+1}``) of each triangle,
    -1 where no other triangle has it (edges of more than two triangles: one of them)."""
    T = np.asarray(triangles, dtype=np.int64)
    nt = len(T)
    a = T.ravel()
    b = np.roll(T, -1, axis=1).ravel()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * (int(T.max(initial=0)) + 1) + hi
    order = np.argsort(key, kind="stable")
    ks = key[order]
    adj = np.full(3 * nt, -1, dtype=np.int64)
    same = ks[1:] == ks[:-1]
    first = order[:-1][same]
    second = order[1:][same]
    adj[first] = second // 3
    adj[second] = first // 3
    return adj.reshape(nt, 3)


# --------------------------------------------------------------------------- the diagram
class RVDPieces:
    """The pieces of a restricted Voronoi diagram (see the module notes).

    Attributes
    ----------
    triangle, cell : (np,) int64
        Mesh triangle and generator of each piece.
    ptr : (np + 1,) int64
        Offsets into ``vertices`` / ``labels``.
    vertices : (nc, 3) float
        Corners, piece after piece (convex, in the order of the triangle's orientation).
    labels : (nc,) int64
        Per edge from a corner to the next: the neighbour cell across it (``>= 0``) or
        ``-1 - k`` for edge ``k`` of the mesh triangle.
    rounds : int
        Clipping rounds (1 + the rounds that lengthened neighbour lists).
    """

    def __init__(self, triangle, cell, ptr, vertices, labels, rounds: int = 1) -> None:
        self.triangle = triangle
        self.cell = cell
        self.ptr = ptr
        self.vertices = vertices
        self.labels = labels
        self.rounds = int(rounds)

    @property
    def n_pieces(self) -> int:
        return len(self.cell)

    @property
    def sizes(self) -> np.ndarray:
        return np.diff(self.ptr)

    def areas(self) -> np.ndarray:
        """(np,) float: flat areas of the pieces."""
        return _piece_areas(self.ptr, self.vertices)

    def translated(self, offset: np.ndarray) -> "RVDPieces":
        """The same pieces with their corners moved by ``offset`` (3,) (this object where the
        offset is zero): from a mesh's local coordinates to the surface's."""
        offset = np.asarray(offset, dtype=np.float64).reshape(3)
        if not offset.any():
            return self
        return RVDPieces(self.triangle, self.cell, self.ptr, self.vertices + offset,
                         self.labels, self.rounds)


def _neighbour_lists(tree, z: np.ndarray, k: np.ndarray, old=None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR lists of each generator's ``k[i]`` nearest other generators, nearest first (rows
    whose length did not change are copied from ``old = (ptr, idx, k)``), and the distance of
    each generator queried to its nearest other generator (``inf`` for the rows copied, and
    where ``k[i] = 0``)."""
    n = len(z)
    near = np.full(n, np.inf)
    ptr = np.zeros(n + 1, np.int64)
    ptr[1:] = np.cumsum(k)
    idx = np.empty(int(ptr[-1]), np.int64)
    todo = np.ones(n, dtype=bool)
    if old is not None:
        optr, oidx, ok_ = old
        same = ok_ == k
        if same.any():
            rows = np.flatnonzero(same)
            src = np.repeat(optr[rows], k[rows]) + _ranks(k[rows])
            dst = np.repeat(ptr[rows], k[rows]) + _ranks(k[rows])
            idx[dst] = oidx[src]
        todo = ~same
    for kk in np.unique(k[todo]):
        rows = np.flatnonzero(todo & (k == kk))
        if kk == 0:
            continue
        dd, nb = tree.query(z[rows], k=int(kk) + 1, workers=-1 if len(rows) > 20000 else 1)
        nb = np.asarray(nb, dtype=np.int64).reshape(len(rows), -1)
        is_self = nb == rows[:, None]
        pos = np.where(is_self.any(axis=1), np.argmax(is_self, axis=1), kk)
        keep = np.ones(nb.shape, dtype=bool)
        keep[np.arange(len(rows)), pos] = False
        lists = nb[keep].reshape(len(rows), kk)
        near[rows] = np.asarray(dd, dtype=float).reshape(len(rows), -1)[keep].reshape(
            len(rows), kk)[:, 0]
        starts = ptr[rows]
        cols = np.arange(kk)
        idx[(starts[:, None] + cols[None, :]).ravel()] = lists.ravel()
    return ptr, idx, near


def _ranks(k: np.ndarray) -> np.ndarray:
    """0, 1, ..., k[0]-1, 0, 1, ..., k[1]-1, ..."""
    total = int(k.sum())
    starts = np.repeat(np.cumsum(k) - k, k)
    return np.arange(total, dtype=np.int64) - starts


def restricted_voronoi(vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray, *,
                       neighbours: int = DEFAULT_NEIGHBOURS, tree=None,
                       length_scale: float | None = None, name: str = "points") -> RVDPieces:
    """The restricted Voronoi diagram of ``points`` on the mesh ``(vertices, triangles)``.

    Parameters
    ----------
    vertices : (nv, 3) float
        Mesh vertices.
    triangles : (nt, 3) int64
        Mesh triangles.
    points : (n, 3) float
        Generators (anywhere in R^3; typically on the surface).
    neighbours : int
        Neighbours first tried per generator (grown where needed).
    tree : scipy.spatial.cKDTree, optional
        A KD-tree of ``points`` (built if not given).
    length_scale : float, optional
        The surface's length scale: generators closer than ``sphcvt.tol.duplicate`` times it
        are refused.  Coincident generators are refused always: both would take every
        triangle near them whole (their bisector plane is undefined), so cells overlap.
    name : str
        What to call ``points`` in that refusal.

    Returns
    -------
    RVDPieces

    Raises
    ------
    DuplicatePointsError
        Generators at most ``sphcvt.tol.duplicate * length_scale`` apart (coincident ones
        without ``length_scale``), naming the pairs.  Read off the neighbour lists' first
        query (each generator's nearest other one): no extra search unless there is one.
    """
    from scipy.spatial import cKDTree

    V = np.ascontiguousarray(vertices, dtype=np.float64)
    T = np.ascontiguousarray(triangles, dtype=np.int64)
    z = np.ascontiguousarray(points, dtype=np.float64)
    n = len(z)
    if n == 0:
        raise DegenerateInputError("a restricted Voronoi diagram needs at least one generator")
    tree = cKDTree(z) if tree is None else tree
    k = np.full(n, min(n - 1, positive_int(neighbours, name="neighbours")), dtype=np.int64)
    nbr_ptr, nbr_idx, near = _neighbour_lists(tree, z, k)
    limit = 0.0 if length_scale is None else tol.duplicate * float(length_scale)
    if (near <= limit).any():
        from .._pairs import close_pairs   # copies paired with their first only

        raise duplicate_pairs_error(name, close_pairs(z, limit).tolist(),
                                    "0 (coincident)" if length_scale is None
                                    else f"{tol.duplicate} * length_scale")
    _, owner = tree.query(V, workers=-1)
    owner = np.asarray(owner, dtype=np.int64)
    tris = np.arange(len(T), dtype=np.int64)
    seed_ptr = np.arange(0, 3 * len(T) + 1, 3, dtype=np.int64)
    seed_idx = owner[T].ravel()
    out = _rvd_pieces(V, T, tris, seed_ptr, seed_idx, z, nbr_ptr, nbr_idx)
    ptri, pcell, pptr, pv, plab, fail_cell, fail_tri = out
    rounds = 1
    while fail_tri.any():
        rounds += 1
        old = (nbr_ptr, nbr_idx, k.copy())
        k[fail_cell] = np.minimum(n - 1, 2 * k[fail_cell] + 8)
        nbr_ptr, nbr_idx, _ = _neighbour_lists(tree, z, k, old)
        redo = tris[fail_tri]
        s_ptr = np.arange(0, 3 * len(redo) + 1, 3, dtype=np.int64)
        s_idx = owner[T[redo]].ravel()
        new = _rvd_pieces(V, T, redo, s_ptr, s_idx, z, nbr_ptr, nbr_idx)
        ptri, pcell, pptr, pv, plab = _replace(ptri, pcell, pptr, pv, plab, redo, new[:5])
        tris, fail_cell, fail_tri = redo, new[5], new[6]
    pieces = RVDPieces(ptri, pcell, pptr, pv, plab, rounds)
    _check_cover(pieces, V, T, tree, z, owner, nbr_ptr, nbr_idx)
    return pieces


def _replace(ptri, pcell, pptr, pv, plab, redo, new):
    """The pieces with those of the triangles ``redo`` replaced by ``new`` (the kept pieces in
    their order, then the new ones)."""
    drop = np.zeros(int(max(ptri.max(initial=-1), redo.max(initial=-1))) + 1, np.bool_)
    drop[redo] = True
    return _splice(ptri, pcell, pptr, pv, plab, drop, *new)


@njit(cache=True)
def _splice(ptri, pcell, pptr, pv, plab, drop, ntri, ncell, nptr, nv, nlab
            ):  # pragma: no cover - compiled
    """:func:`_replace` in one pass (numpy's masked copies of the corners took a third of an
    evaluation at 4e5 triangles)."""
    kp = 0
    kc = 0
    for i in range(ptri.shape[0]):
        if not drop[ptri[i]]:
            kp += 1
            kc += pptr[i + 1] - pptr[i]
    m = ntri.shape[0]
    mc = nptr[m]
    o_tri = np.empty(kp + m, ptri.dtype)
    o_cell = np.empty(kp + m, pcell.dtype)
    o_ptr = np.empty(kp + m + 1, pptr.dtype)
    o_v = np.empty((kc + mc, pv.shape[1]), pv.dtype)
    o_lab = np.empty(kc + mc, plab.dtype)
    o_ptr[0] = 0
    q = 0
    c = 0
    for part in range(2):  # the kept pieces, then the new ones
        a_tri = ptri if part == 0 else ntri
        a_cell = pcell if part == 0 else ncell
        a_ptr = pptr if part == 0 else nptr
        a_v = pv if part == 0 else nv
        a_lab = plab if part == 0 else nlab
        for i in range(a_tri.shape[0]):
            if part == 0 and drop[a_tri[i]]:
                continue
            o_tri[q] = a_tri[i]
            o_cell[q] = a_cell[i]
            for j in range(a_ptr[i], a_ptr[i + 1]):
                for d in range(a_v.shape[1]):
                    o_v[c, d] = a_v[j, d]
                o_lab[c] = a_lab[j]
                c += 1
            q += 1
            o_ptr[q] = c
    return o_tri, o_cell, o_ptr, o_v, o_lab


def _check_cover(pieces: RVDPieces, V, T, tree, z, owner, nbr_ptr, nbr_idx) -> None:
    """Re-clip, seeded with every generator that could reach them, the triangles whose
    pieces do not add up to their area (a piece lost to rounding would cut the visit short)."""
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    tri_area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    got = np.bincount(pieces.triangle, weights=pieces.areas(), minlength=len(T))
    bad = np.flatnonzero(np.abs(got - tri_area) > 1e-9 * np.maximum(tri_area, tri_area.mean()))
    if not len(bad):
        return
    cen = (a[bad] + b[bad] + c[bad]) / 3.0
    far = np.max([np.linalg.norm(v[bad] - cen, axis=1) for v in (a, b, c)], axis=0)
    nn = np.max([np.linalg.norm(V[T[bad, k]] - z[owner[T[bad, k]]], axis=1) for k in range(3)],
                axis=0)
    seeds = tree.query_ball_point(cen, 2.0 * far + nn + 1e-12)
    s_ptr = np.zeros(len(bad) + 1, np.int64)
    s_ptr[1:] = np.cumsum([len(s) for s in seeds])
    s_idx = np.concatenate([np.asarray(s, dtype=np.int64) for s in seeds])
    new = _rvd_pieces(V, T, bad.astype(np.int64), s_ptr, s_idx, z, nbr_ptr, nbr_idx)
    (pieces.triangle, pieces.cell, pieces.ptr, pieces.vertices,
     pieces.labels) = _replace(pieces.triangle, pieces.cell, pieces.ptr, pieces.vertices,
                               pieces.labels, bad, new[:5])


def piece_components(pieces: RVDPieces, tri_adj: np.ndarray, n: int) -> np.ndarray:
    """(n,) int64: the connected components of each cell (its pieces joined across shared
    mesh edges); 0 for a cell without pieces."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nt = len(tri_adj)
    owner = np.repeat(np.arange(pieces.n_pieces), pieces.sizes)
    lab = pieces.labels
    on_mesh = lab < 0
    k = -1 - lab[on_mesh]
    t = pieces.triangle[owner[on_mesh]]
    other = tri_adj[t, k]
    src = owner[on_mesh][other >= 0]
    other = other[other >= 0]
    key = pieces.cell.astype(np.int64) * nt + pieces.triangle
    order = np.argsort(key)
    want = pieces.cell[src].astype(np.int64) * nt + other
    pos = np.clip(np.searchsorted(key[order], want), 0, max(len(key) - 1, 0))
    hit = key[order][pos] == want if len(key) else np.zeros(0, bool)
    dst = order[pos[hit]]
    src = src[hit]
    npc = pieces.n_pieces
    graph = coo_matrix((np.ones(len(src)), (src, dst)), shape=(npc, npc))
    _, comp = connected_components(graph, directed=False)
    pairs = np.unique(np.stack([pieces.cell, comp], axis=1), axis=0)
    return np.bincount(pairs[:, 0], minlength=n).astype(np.int64)


class RestrictedVoronoi:
    """The restricted Voronoi diagram of generators on a surface (CSR cells of pieces).

    Parameters
    ----------
    surface : Surface
        A surface with a triangulation (:class:`sphcvt.TriangleMesh`, :class:`sphcvt.Torus`,
        :class:`sphcvt.DevelopableSurface`).
    points : (n, 3) array_like of float
        Generators on the surface (validated; no duplicates).

    Attributes
    ----------
    points : (n, 3) float
    pieces : RVDPieces
        The clipped pieces (flat polygons on the triangulation), corners in the surface's
        coordinates (clipped about its ``local_origin``).
    cell_ptr : (n + 1,) int64
        CSR offsets into ``cell_pieces``: the pieces of cell i are
        ``cell_pieces[cell_ptr[i]:cell_ptr[i+1]]``.
    cell_pieces : (np,) int64
        Piece indices, cell after cell.
    areas : (n,) float
        Cell areas on the surface (on an analytic surface: of the mapped cells).
    components : (n,) int64
        Connected components of each cell: on a curved surface a 3-D Voronoi cell can meet
        the surface in several pieces that do not touch.
    edge_cells : (ne, 2) int64
        Pairs of cells sharing a bisector edge of positive length, i < j.
    cell_index, cell_neighbors : (2 ne,) int64
        The same adjacency as directed pairs (both directions), for colourings.
    """

    def __init__(self, surface, points, *, _pieces=None, _areas=None) -> None:
        self.surface = surface
        if _pieces is None:
            pts = surface.validate_points(points, name="points")
        else:
            pts = points
        self.points = pts
        mesh = surface.rvd_mesh()
        origin = surface.local_origin
        # the pieces in the surface's own coordinates (about its local origin), given or
        # clipped there
        if _pieces is None:
            local = surface.centred().rvd_mesh()
            _pieces = restricted_voronoi(local.vertices, local.triangles, pts - origin,
                                         length_scale=surface.length_scale)
        p = _pieces
        n = len(pts)
        order = np.argsort(p.cell, kind="stable")
        self.cell_pieces = order.astype(np.int64)
        self.cell_ptr = np.zeros(n + 1, np.int64)
        self.cell_ptr[1:] = np.cumsum(np.bincount(p.cell, minlength=n))
        if _areas is None:
            _areas = surface.evaluator(None).evaluate(pts).areas
        self.areas = _areas
        self.components = piece_components(p, mesh.adjacency, n)
        owner = np.repeat(np.arange(p.n_pieces), p.sizes)
        nxt = _next_corner(p.ptr)
        length = np.linalg.norm(p.vertices[nxt] - p.vertices, axis=1)
        keep = (p.labels >= 0) & (length > 1e-12 * surface.length_scale)
        i = p.cell[owner[keep]]
        j = p.labels[keep]
        lo, hi = np.minimum(i, j), np.maximum(i, j)
        pairs = np.unique(np.stack([lo, hi], axis=1), axis=0) if len(lo) else np.zeros(
            (0, 2), np.int64)
        self.edge_cells = pairs.astype(np.int64)
        self.cell_index = np.concatenate([pairs[:, 0], pairs[:, 1]]).astype(np.int64)
        self.cell_neighbors = np.concatenate([pairs[:, 1], pairs[:, 0]]).astype(np.int64)
        self.pieces = p.translated(origin)   # corners in the surface's coordinates

    @property
    def n_cells(self) -> int:
        return len(self.points)

    @property
    def n_pieces(self) -> int:
        return self.pieces.n_pieces

    def cell(self, i: int) -> list[np.ndarray]:
        """The pieces of cell ``i``: a list of ``(m, 3)`` corner arrays (flat polygons on
        the triangulation)."""
        if not 0 <= i < self.n_cells:
            raise IndexError(f"cell index {i} out of range [0, {self.n_cells})")
        p = self.pieces
        return [p.vertices[p.ptr[k]:p.ptr[k + 1]]
                for k in self.cell_pieces[self.cell_ptr[i]:self.cell_ptr[i + 1]]]

    def summary(self) -> dict:
        """Counts and area statistics as a JSON-friendly dict."""
        comp = self.components
        return {"n_cells": self.n_cells, "n_pieces": int(self.n_pieces),
                "n_edges": int(len(self.edge_cells)), "n_triangles": int(
                    len(self.surface.rvd_mesh().triangles)),
                "area_total": float(self.areas.sum()), "area_surface": float(self.surface.area),
                "area_min": float(self.areas.min()), "area_max": float(self.areas.max()),
                "multi_component_cells": int((comp > 1).sum()),
                "max_components": int(comp.max(initial=0)),
                "empty_cells": int((comp == 0).sum())}

    def __repr__(self) -> str:
        return (f"RestrictedVoronoi(n_cells={self.n_cells}, n_pieces={self.n_pieces}, "
                f"surface={self.surface!r})")


def _next_corner(ptr: np.ndarray) -> np.ndarray:
    nc = int(ptr[-1])
    nxt = np.arange(1, nc + 1, dtype=np.int64)
    sizes = np.diff(ptr)
    last = ptr[1:][sizes > 0] - 1
    nxt[last] = ptr[:-1][sizes > 0]
    return nxt


# --------------------------------------------------------------------------- the evaluator
class RVDEvaluator:
    """CVT energy, tangent gradient and moments on a triangulated surface (see the module
    notes).

    Parameters
    ----------
    surface : Surface
        Its ``rvd_mesh()`` gives the triangulation; when ``surface.mapped`` is true the
        quadrature nodes are mapped to the exact surface by ``surface.map_nodes``.
    density : optional
        ρ (see :func:`sphcvt.density.as_density`).
    degree : int, optional
        Triangle-rule degree: for a non-constant density on a mesh, and for every density on
        a mapped surface (default: the surface's ``default_degree``).
    neighbours : int
        Neighbours first tried per generator.

    Notes
    -----
    Stateless: every evaluation clips afresh.  ``stats`` counts evaluations, pieces and the
    clipping rounds that had to lengthen neighbour lists.
    """

    def __init__(self, surface, density=None, *, degree: int | None = None,
                 neighbours: int = DEFAULT_NEIGHBOURS) -> None:
        from .triangle_rules import triangle_rule

        self.surface = surface
        self.density = as_density(density)
        self.mapped = bool(getattr(surface, "mapped", False))
        default = getattr(surface, "default_degree", 4)
        self.degree = default if degree is None else positive_int(degree, name="degree")
        bary, w = triangle_rule(self.degree)
        self._rule = (np.ascontiguousarray(bary), np.ascontiguousarray(w))
        self._values = DensityValues(self.density)
        #: the frame's origin in the surface's coordinates while an evaluation runs (ρ is
        #: evaluated at nodes + origin: the density is the user's, in their coordinates)
        self._origin = None
        self.neighbours = positive_int(neighbours, name="neighbours")
        self._const = (self.density.constant_value(surface.probe_points(1)[:1])
                       if self.density.is_constant else None)
        self.stats = {"evaluations": 0, "pieces": 0, "extra_rounds": 0}

    # ----------------------------------------------------------------- moments
    def _flat(self, fan_cell, fan_tri, z):
        return flat_moments(fan_cell, fan_tri, z, density=self.density, rule=self._rule,
                            values=self._rho)

    def _mapped(self, fan_cell, fan_piece, fan_tri, z, pieces, mesh):
        """Moments with the nodes mapped to the exact surface.  The node weights of every
        mesh triangle's pieces are scaled by one factor (1 + O(quadrature error)) so that
        they add up to the exact area of the triangle's patch of the surface
        (:func:`patch_areas`): cell areas then sum to the surface's area to rounding."""
        bary, w = self._rule
        nf = len(fan_cell)
        own = np.arange(nf, dtype=np.int64)
        zf = np.ascontiguousarray(z[fan_cell])
        mass = np.zeros(nf)
        fm = np.zeros((nf, 3))
        en = np.zeros(nf)
        tri_mass = np.empty(nf)
        tri_area = np.empty(nf)
        normals = mesh.normals[pieces.triangle]
        for lo in range(0, nf, _QCHUNK):
            hi = min(lo + _QCHUNK, nf)
            nodes, wts = _flat_nodes(fan_tri, lo, hi, bary, w)
            m_, q = wts.shape
            y, J = self.surface.map_nodes(nodes, normals[fan_piece[lo:hi]])
            aw = wts * J
            vals = aw * self._rho(y.reshape(-1, 3)).reshape(m_, q)
            _flat_accumulate(own, lo, zf, np.ascontiguousarray(y), vals, mass, fm, en, tri_mass)
            tri_area[lo:hi] = aw.sum(axis=1)
        tri = pieces.triangle[fan_piece]
        got = np.bincount(tri, weights=tri_area, minlength=len(mesh.triangles))
        exact = patch_areas(self.surface, mesh)
        scale = np.where(got > 0, exact / np.where(got > 0, got, 1.0), 1.0)[tri]
        n = len(z)

        def per_cell(v):
            return np.bincount(fan_cell, weights=v * scale, minlength=n)

        tri_mass *= scale
        tri_area *= scale
        M = np.stack([per_cell(fm[:, c]) for c in range(3)], axis=1)
        # the size of the quadrature error, by the weight correction it took: the rule's
        # error changes abruptly where a piece's fan changes (a corner crossing a bisector),
        # so energy differences below this are noise to the line search
        self._quadrature_noise = float(np.sum(np.abs(scale - 1.0) * en))
        return (np.bincount(fan_cell, weights=tri_area, minlength=n),
                np.bincount(fan_cell, weights=tri_mass, minlength=n), M, per_cell(en),
                tri_mass, tri_area)

    def _rho(self, y):
        """ρ at nodes ``y`` of the evaluation's frame (about the surface's local origin)."""
        if self.density.is_constant:
            return np.full(len(y), self._const)
        if self._origin is not None:
            return self._values(y + self._origin)
        return self._values(y)

    def _boundary_term(self, pieces, z, normals):
        """``B`` of the module notes (n, 3): the boundary term of the mapped energy's
        derivative, by 3-point Gauss-Legendre rules on every bisector edge."""
        rows = _edge_rows(pieces.ptr, pieces.labels, pieces.triangle,
                          self.surface.rvd_mesh().adjacency, 0)
        n = len(z)
        if not len(rows):
            return np.zeros((n, 3))
        x = _edge_nodes(pieces.vertices, rows, _GAUSS3[0])
        nT = normals[rows[:, 0]]
        y, J = self.surface.map_nodes(x, nT)
        rho = self._rho(y.reshape(-1, 3)).reshape(J.shape)
        return _boundary_sum(rows, pieces.cell, pieces.labels, pieces.vertices, x, y, J, rho,
                             nT, z, _GAUSS3[1])

    # ----------------------------------------------------------------- evaluate
    def evaluate(self, points: np.ndarray, *, base=None) -> Evaluation:
        """Energy, gradient and moments of ``points`` ((n, 3) on the surface; not validated,
        except that generators closer than ``sphcvt.tol.duplicate`` times the surface's
        length scale are refused, :class:`~sphcvt.errors.DuplicatePointsError`: a line
        search takes that as a step too long).

        Everything is computed about the surface's ``local_origin`` (a triangle mesh far
        from 0 is held about its own centre, :attr:`sphcvt.TriangleMesh.local_origin`): the
        generators are moved there once (and
        projected there, the rounding of their coordinates far from 0 taken off), the
        clipping, the moments, the gradient and the constrained centroids are formed there
        (on ``surface.centred()``), and the evaluation reports the moments and diagram in the
        surface's coordinates (:class:`TranslatedMoments`)."""
        surface = self.surface
        pts = np.ascontiguousarray(points, dtype=np.float64)
        origin = surface.local_origin
        shifted = bool(origin.any())
        frame = surface.centred() if shifted else surface
        mesh = frame.rvd_mesh()
        z = pts
        if shifted:
            # generators of a mesh far from 0 are off it by their rounding there (up to half
            # a last digit of the origin), far more than their rounding about it: their
            # closest points about the origin (what they stand for) are evaluated.  Off it
            # by 1e-7 of a 1 mm mesh's size at 1e6 m, they changed its energy by 1e-8
            # (relative), hiding every step of a converging line search
            z = pts - origin
            on = frame.project(z)
            z = np.where(np.isfinite(on).all(axis=1)[:, None], on, z)
        self._origin = origin if shifted else None
        pieces = restricted_voronoi(mesh.vertices, mesh.triangles, z,
                                    neighbours=self.neighbours,
                                    length_scale=surface.length_scale)
        self.stats["evaluations"] += 1
        self.stats["pieces"] = pieces.n_pieces
        self.stats["extra_rounds"] += pieces.rounds - 1
        fan_cell, fan_piece, fan_tri = _fans(pieces.cell, pieces.ptr, pieces.vertices)
        if self.mapped:
            areas, mass, M, E, tri_mass, tri_area = self._mapped(fan_cell, fan_piece, fan_tri,
                                                                 z, pieces, mesh)
            check_not_all_zero(mass, self.density.name)
            B = self._boundary_term(pieces, z, mesh.normals[pieces.triangle])
            M = M - 0.5 * B
        else:
            areas, mass, M, E, tri_mass = self._flat(fan_cell, fan_tri, z)
            tri_area = None
        mom = CellMoments(mass=mass, first_moment=M, energy=E, points=z, surface=frame)
        grad = frame.tangent(z, mom.ambient_gradient)
        grad = frame.crease_gradient(mom, grad)  # generators held on a crease (meshes)
        if shifted:
            mom = TranslatedMoments.about(mom, origin, pts, surface)
        energy = float(E.sum())
        value = self._const

        def kites():
            return _kites(pieces, z, mesh.adjacency, fan_piece, tri_mass, tri_area, value)

        def tessellate():
            return RestrictedVoronoi(surface, pts, _pieces=pieces, _areas=areas)

        noise = energy_noise(energy) + (self._quadrature_noise if self.mapped else 0.0)
        return Evaluation(pts, energy, grad, mom, areas, surface=surface, kites=kites,
                          noise=noise, tessellate=tessellate, density=self.density)

    __call__ = evaluate

    def checkpoint_arrays(self, evaluation) -> dict:
        """Nothing to save: the evaluator keeps no state."""
        return {}

    def restore(self, points: np.ndarray, arrays: dict) -> Evaluation:
        return self.evaluate(points)


@dataclass
class TranslatedMoments(CellMoments):
    """Cell moments integrated about a local origin, reported in the surface's coordinates.

    ``first_moment`` and ``points`` are the surface's (``M_i + m_i o``, ``z_i``); ``local``
    holds the moments about the origin ``o`` (its ``surface`` the surface moved there), where
    the differences that lose the digits of ``o`` are formed: the ambient gradient
    ``2 (m_i z_i - M_i)`` and the constrained centroids (``proj(M_i / m_i)`` there, then
    ``+ o``).  A mesh of 1 mm at 1e6 m had its gradients 1e-6 off (relative) and converged
    "to r_rms 9e-7" 1.2e-5 from a CVT.
    """

    local: CellMoments | None = None
    origin: np.ndarray | None = None

    @classmethod
    def about(cls, local: CellMoments, origin: np.ndarray, points: np.ndarray, surface
              ) -> "TranslatedMoments":
        """The moments ``local`` (about ``origin``) for ``surface``, whose generators are
        ``points``."""
        first = local.first_moment + local.mass[:, None] * origin
        return cls(mass=local.mass, first_moment=first, energy=local.energy, points=points,
                   surface=surface, local=local, origin=origin)

    @property
    def ambient_gradient(self) -> np.ndarray:
        """(n, 3) float: ``2 (m_i z_i - M_i)``, formed about the origin."""
        return self.local.ambient_gradient

    @functools.cached_property
    def constrained_centroid(self) -> np.ndarray:
        """(n, 3) float: the constrained centroids, projected about the origin."""
        return self.local.constrained_centroid + self.origin

    def reordered(self, index: np.ndarray) -> "TranslatedMoments":
        """The same moments with the cells taken in the order ``index``."""
        return TranslatedMoments.about(self.local.reordered(index), self.origin,
                                       self.points[index], self.surface)


def _kites(pieces: RVDPieces, z, tri_adj, fan_piece, tri_mass, tri_area, value):
    """Adjacency, kite masses and boundary masses (Hateley et al., eq. 8) of an RVD: the
    triangles ``(z_i, v, v')`` of every bisector edge and mesh-boundary edge ``v -> v'`` of
    cell i's pieces, weighted by the piece's mean density."""
    rows = np.concatenate([_edge_rows(pieces.ptr, pieces.labels, pieces.triangle, tri_adj, 0),
                           _edge_rows(pieces.ptr, pieces.labels, pieces.triangle, tri_adj, 1)])
    k, p, p2 = rows[:, 0], rows[:, 1], rows[:, 2]
    cell = pieces.cell[k]
    nbr = np.where(pieces.labels[p] >= 0, pieces.labels[p], -1)
    tri = np.stack([z[cell], pieces.vertices[p], pieces.vertices[p2]], axis=1)
    area = flat_moments(cell, tri, z, density=ConstantDensity(1.0))[4]
    npc = pieces.n_pieces
    if value is not None:
        dens = np.full(npc, value)
    else:
        if tri_area is None:
            tri_area = _fan_areas(pieces)
        pm = np.bincount(fan_piece, weights=tri_mass, minlength=npc)
        pa = np.bincount(fan_piece, weights=tri_area, minlength=npc)
        dens = np.where(pa > 0, pm / np.where(pa > 0, pa, 1.0), 0.0)
    edges, kite, boundary = adjacency_kites(cell, nbr, area * dens[k])
    n = len(z)
    if len(boundary) < n:
        boundary = np.concatenate([boundary, np.zeros(n - len(boundary))])
    has_boundary = bool((tri_adj < 0).any())
    return edges, kite, (boundary[:n] if has_boundary else None)


def _fan_areas(pieces: RVDPieces) -> np.ndarray:
    _, _, tri = _fans(pieces.cell, pieces.ptr, pieces.vertices)
    return flat_moments(np.zeros(len(tri), np.int64), tri, np.zeros((1, 3)),
                        density=ConstantDensity(1.0))[4]
