"""Voronoi diagrams clipped to a convex polygon, and their evaluator.

The cell of generator ``z_i`` in the polygon P is ``P ∩ ⋂_j {x : (x - (z_i + z_j)/2) · (z_j -
z_i) <= 0}`` over its Delaunay neighbours j (exactly the cells that share a Voronoi edge with
it), so each cell is the polygon clipped by a few bisectors (Sutherland-Hodgman, compiled).
Every edge of a clipped cell carries a label: the neighbour across it, or the polygon edge it
lies on.  The cells are fanned from their generator into the moment engine's flat triangles
(:func:`sphcvt.tessellation.engine.flat_moments`); the triangles against a bisector give the
kite masses of the graph Laplacian.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial import Delaunay, QhullError

from .._validate import positive_int
from ..density import as_density
from ..errors import DegenerateInputError
from ..tolerances import tol
from .engine import DensityValues, adjacency_kites, flat_moments
from .evaluation import CellMoments, Evaluation, energy_noise

__all__ = ["PolygonVoronoi", "PolygonEvaluator", "clip_cells", "delaunay_neighbors"]



@njit(cache=True)
def clip_cells(z, poly, nbr_ptr, nbr_idx):  # pragma: no cover - compiled
    """Clip the polygon by the bisectors of each generator's neighbours.

    Parameters
    ----------
    z : (n, 2) float64
        Generators.
    poly : (k, 2) float64
        Convex polygon, counter-clockwise.
    nbr_ptr, nbr_idx : int64
        CSR neighbour lists (candidates; extra candidates are harmless).

    Returns
    -------
    cell_ptr : (n + 1,) int64
    verts : (nc, 2) float64
        Cell corners, counter-clockwise, cell after cell.
    label : (nc,) int64
        Label of the edge from each corner to the next: the neighbour ``j >= 0`` across it, or
        ``-1 - e`` for polygon edge e.
    """
    n = z.shape[0]
    k = poly.shape[0]
    maxdeg = 0
    total = 0
    for i in range(n):
        d = nbr_ptr[i + 1] - nbr_ptr[i]
        maxdeg = max(maxdeg, d)
        total += k + d
    cap = k + maxdeg + 4
    cur = np.empty((cap, 2))
    curl = np.empty(cap, np.int64)
    nxt = np.empty((cap, 2))
    nxtl = np.empty(cap, np.int64)
    verts = np.empty((total, 2))
    label = np.empty(total, np.int64)
    cell_ptr = np.zeros(n + 1, np.int64)
    pos = 0
    for i in range(n):
        m = k
        for p in range(k):
            cur[p, 0] = poly[p, 0]
            cur[p, 1] = poly[p, 1]
            curl[p] = -1 - p
        zi0 = z[i, 0]
        zi1 = z[i, 1]
        for q in range(nbr_ptr[i], nbr_ptr[i + 1]):
            j = nbr_idx[q]
            if j == i or m == 0:
                continue
            d0 = z[j, 0] - zi0
            d1 = z[j, 1] - zi1
            # f(x) = (x - midpoint).d <= 0 keeps x (closer to z_i); about the midpoint, not
            # as x.d - (|z_j|^2 - |z_i|^2)/2, which loses the digits of close generators far
            # from the origin
            m0 = zi0 + 0.5 * d0
            m1 = zi1 + 0.5 * d1
            fmax = -np.inf
            for p in range(m):
                f = (cur[p, 0] - m0) * d0 + (cur[p, 1] - m1) * d1
                if f > fmax:
                    fmax = f
            if fmax <= 0.0:
                continue
            mm = 0
            for p in range(m):
                p2 = p + 1 if p + 1 < m else 0
                a0 = cur[p, 0]
                a1 = cur[p, 1]
                b0 = cur[p2, 0]
                b1 = cur[p2, 1]
                fa = (a0 - m0) * d0 + (a1 - m1) * d1
                fb = (b0 - m0) * d0 + (b1 - m1) * d1
                if fa <= 0.0:
                    nxt[mm, 0] = a0
                    nxt[mm, 1] = a1
                    if fb <= 0.0:
                        nxtl[mm] = curl[p]
                        mm += 1
                    else:
                        nxtl[mm] = curl[p]
                        mm += 1
                        t = fa / (fa - fb)
                        nxt[mm, 0] = a0 + t * (b0 - a0)
                        nxt[mm, 1] = a1 + t * (b1 - a1)
                        nxtl[mm] = j
                        mm += 1
                elif fb <= 0.0:
                    t = fa / (fa - fb)
                    nxt[mm, 0] = a0 + t * (b0 - a0)
                    nxt[mm, 1] = a1 + t * (b1 - a1)
                    nxtl[mm] = curl[p]
                    mm += 1
            for p in range(mm):
                cur[p, 0] = nxt[p, 0]
                cur[p, 1] = nxt[p, 1]
                curl[p] = nxtl[p]
            m = mm
        for p in range(m):
            verts[pos + p, 0] = cur[p, 0]
            verts[pos + p, 1] = cur[p, 1]
            label[pos + p] = curl[p]
        pos += m
        cell_ptr[i + 1] = pos
    return cell_ptr, verts[:pos].copy(), label[:pos].copy()


@njit(cache=True)
def _fans(z, cell_ptr, verts):  # pragma: no cover - compiled
    """Fan triangles (z_i, c_p, c_{p+1}) of every cell edge: cells (nc,) and corners (nc, 3, 2)."""
    n = cell_ptr.shape[0] - 1
    nc = verts.shape[0]
    cell = np.empty(nc, np.int64)
    tri = np.empty((nc, 3, 2))
    for i in range(n):
        s = cell_ptr[i]
        e = cell_ptr[i + 1]
        for p in range(s, e):
            p2 = p + 1 if p + 1 < e else s
            cell[p] = i
            tri[p, 0, 0] = z[i, 0]
            tri[p, 0, 1] = z[i, 1]
            tri[p, 1, 0] = verts[p, 0]
            tri[p, 1, 1] = verts[p, 1]
            tri[p, 2, 0] = verts[p2, 0]
            tri[p, 2, 1] = verts[p2, 1]
    return cell, tri


def delaunay_neighbors(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CSR lists ``(indptr, indices)`` of each point's Delaunay neighbours (every pair for
    fewer than 3 points; a joggled triangulation for collinear sets)."""
    n = len(points)
    if n >= 3:
        for options in (None, "QJ"):
            try:
                tri = Delaunay(points, qhull_options=options)
            except QhullError:
                continue
            ptr, idx = tri.vertex_neighbor_vertices
            if len(np.unique(tri.simplices)) == n:
                return ptr.astype(np.int64), idx.astype(np.int64)
    if n > 4000:
        raise DegenerateInputError(f"the Delaunay triangulation of the {n} generators drops "
                                   "some of them (duplicates?)")
    return _all_pairs(n)


def _all_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every other point as a candidate neighbour (CSR), for tiny or degenerate sets."""
    j = np.tile(np.arange(n, dtype=np.int64), n).reshape(n, n)
    idx = j[~np.eye(n, dtype=bool)]
    return np.arange(n + 1, dtype=np.int64) * (n - 1), idx


class PolygonVoronoi:
    """The Voronoi diagram of generators clipped to a convex polygon.

    Parameters
    ----------
    surface : Polygon
        The polygon.
    points : (n, 2) array_like of float
        Generators in the polygon (validated; no duplicates).

    Attributes
    ----------
    points : (n, 2) float
    vertices : (nc, 2) float
        Cell corners, each cell's own (corners shared by cells are repeated).
    cell_ptr : (n + 1,) int64
        CSR offsets into ``vertices``/``cell_neighbors``: cell i owns
        ``cell_ptr[i]:cell_ptr[i+1]``, counter-clockwise.
    cell_neighbors : (nc,) int64
        The cell across the edge from each corner to the next, or -1 on the polygon's boundary.
    boundary_edges : (nc,) int64
        The polygon edge under that cell edge, or -1 for an interior (bisector) edge.
    areas : (n,) float
        Cell areas (sum: the polygon's area).
    """

    def __init__(self, surface, points, *, _arrays=None) -> None:
        self.surface = surface
        if _arrays is None:
            pts = surface.validate_points(points, name="points")
            cell_ptr, verts, label = clip_polygon_cells(surface, pts)
        else:
            pts = points
            cell_ptr, verts, label = _arrays
        self.points = pts
        self.cell_ptr = cell_ptr
        self.vertices = verts
        self._label = label
        self.cell_neighbors = np.where(label >= 0, label, -1)
        self.boundary_edges = np.where(label < 0, -1 - label, -1)
        self.areas = _cell_areas(pts, cell_ptr, verts)

    @property
    def n_cells(self) -> int:
        return len(self.points)

    @property
    def cell_sizes(self) -> np.ndarray:
        """(n,) int64: corners (= edges) of each cell."""
        return np.diff(self.cell_ptr)

    def cell(self, i: int) -> np.ndarray:
        """The corners of cell ``i``, ``(m, 2)``, counter-clockwise."""
        if not 0 <= i < self.n_cells:
            raise IndexError(f"cell index {i} out of range [0, {self.n_cells})")
        return self.vertices[self.cell_ptr[i]:self.cell_ptr[i + 1]]

    @property
    def edge_cells(self) -> np.ndarray:
        """(ne, 2) int64: pairs of cells sharing a Voronoi edge of positive length, i < j."""
        i = np.repeat(np.arange(self.n_cells), self.cell_sizes)
        j = self._label
        w = self.vertices[_next_position(self.cell_ptr)]
        length = np.sqrt(np.einsum("ij,ij->i", w - self.vertices, w - self.vertices))
        keep = (j > i) & (length > tol.zero * self.surface.length_scale)
        return np.unique(np.stack([i[keep], j[keep]], axis=1), axis=0)

    def summary(self) -> dict:
        """Counts and area statistics as a JSON-friendly dict."""
        return {"n_cells": self.n_cells, "n_edges": int(len(self.edge_cells)),
                "area_total": float(self.areas.sum()), "area_min": float(self.areas.min()),
                "area_max": float(self.areas.max())}

    def __repr__(self) -> str:
        return f"PolygonVoronoi(n_cells={self.n_cells}, surface={self.surface!r})"


def _next_position(cell_ptr: np.ndarray) -> np.ndarray:
    nc = int(cell_ptr[-1])
    nxt = np.arange(1, nc + 1, dtype=np.int64)
    sizes = np.diff(cell_ptr)
    last = cell_ptr[1:][sizes > 0] - 1
    nxt[last] = cell_ptr[:-1][sizes > 0]
    return nxt


def clip_polygon_cells(surface, points: np.ndarray):
    """``(cell_ptr, vertices, labels)`` of the clipped cells (see :func:`clip_cells`); checks
    that the cells tile the polygon, retrying with every pair as candidates if not."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    poly = np.ascontiguousarray(surface.vertices)
    ptr, idx = delaunay_neighbors(pts)
    out = clip_cells(pts, poly, ptr, idx)
    if not _tiles(out, surface, pts) and len(pts) <= 4000:
        out = clip_cells(pts, poly, *_all_pairs(len(pts)))
    if not _tiles(out, surface, pts):
        raise DegenerateInputError("the clipped Voronoi cells do not tile the polygon (duplicate "
                                   "or nearly coincident generators?)")
    return out


def _cell_areas(points: np.ndarray, cell_ptr: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Shoelace areas of the cells, each about its own generator (translation invariant: a
    polygon far from the origin keeps its digits; about the origin, a cell 1e-6 wide at 1e-3
    lost 3e-9 of its area)."""
    n = len(points)
    if len(verts) == 0:
        return np.zeros(n)
    sizes = np.diff(cell_ptr)
    anchor = np.repeat(np.asarray(points, dtype=float), sizes, axis=0)
    v = verts - anchor
    w = verts[_next_position(cell_ptr)] - anchor
    cross = v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]
    areas = np.zeros(n)
    nz = sizes > 0
    areas[nz] = 0.5 * np.add.reduceat(cross, cell_ptr[:-1][nz])
    return areas


def _tiles(out, surface, points) -> bool:
    cell_ptr, v, _ = out
    if len(v) == 0:
        return False
    total = float(_cell_areas(points, cell_ptr, v).sum())
    return abs(total - surface.area) <= tol.cover * surface.area


class PolygonEvaluator:
    """CVT energy, gradient and moments of generator sets in a convex polygon.

    Parameters
    ----------
    surface : Polygon
        The polygon.
    density : optional
        ρ (see :func:`sphcvt.density.as_density`); constant densities use closed forms.
    degree : int, optional
        Quadrature degree for non-constant densities (default 4).

    Notes
    -----
    Stateless: every evaluation triangulates afresh (scipy's Delaunay) and clips the cells.
    """

    def __init__(self, surface, density=None, *, degree: int | None = None) -> None:
        from .triangle_rules import DEFAULT_DEGREE, triangle_rule

        self.surface = surface
        self.density = as_density(density)
        self.degree = DEFAULT_DEGREE if degree is None else positive_int(degree, name="degree")
        bary, w = triangle_rule(self.degree)
        self._rule = (np.ascontiguousarray(bary), w)
        self._values = DensityValues(self.density)
        self.stats = {"evaluations": 0}

    def evaluate(self, points: np.ndarray, *, base=None) -> Evaluation:
        """Energy, gradient and moments of ``points`` ((n, 2) in the polygon; not validated)."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        self.stats["evaluations"] += 1
        cell_ptr, verts, label = clip_polygon_cells(self.surface, pts)
        cell, tri = _fans(pts, cell_ptr, verts)
        areas, mass, M, E, tri_mass = flat_moments(cell, tri, pts, density=self.density,
                                                   rule=self._rule, values=self._values)
        mom = CellMoments(mass=mass, first_moment=M, energy=E, points=pts, surface=self.surface)
        grad = mom.ambient_gradient
        energy = float(E.sum())
        surface = self.surface

        def kites():
            return adjacency_kites(cell, label, tri_mass)

        def tessellate():
            return PolygonVoronoi(surface, pts, _arrays=(cell_ptr, verts, label))

        return Evaluation(pts, energy, grad, mom, areas, surface=surface, kites=kites,
                          noise=energy_noise(energy), tessellate=tessellate,
                          density=self.density)

    __call__ = evaluate

    def checkpoint_arrays(self, evaluation) -> dict:
        """Nothing to save: the evaluator keeps no state."""
        return {}

    def restore(self, points: np.ndarray, arrays: dict) -> Evaluation:
        return self.evaluate(points)
