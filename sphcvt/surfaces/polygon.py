"""Planar convex polygons: the second surface, whose cells are Voronoi cells clipped exactly."""

from __future__ import annotations

import numbers

import numpy as np

from .._validate import as_points, positive_float, positive_int
from ..errors import InputError, duplicate_pairs_error
from ..tolerances import tol
from ._features import along_edges
from .base import Surface

__all__ = ["Polygon", "polygon_area", "polygon_centroid"]


def _shoelace(vertices) -> tuple[np.ndarray, np.ndarray]:
    """The vertices about the first one, and the cross products of consecutive ones there."""
    v = np.asarray(vertices, dtype=float)
    v = v - v[0]   # about a corner: no digits lost far from the origin
    w = np.roll(v, -1, axis=0)
    return v, v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]


def polygon_area(vertices) -> float:
    """The signed area of a simple polygon (shoelace formula about its first vertex).

    Parameters
    ----------
    vertices : (k, 2) float
        Corners in order, not repeated at the end.

    Returns
    -------
    float
        Positive for counter-clockwise corners, in the coordinates' units squared.
    """
    return 0.5 * float(np.sum(_shoelace(vertices)[1]))


def polygon_centroid(vertices) -> np.ndarray:
    """The centroid of a simple polygon (its area's first moment over its area).

    Parameters
    ----------
    vertices : (k, 2) float
        Corners in order, not repeated at the end, enclosing a non-zero area.

    Returns
    -------
    (2,) float
    """
    v, c = _shoelace(vertices)
    w = np.roll(v, -1, axis=0)
    inner = np.array([np.sum((v[:, 0] + w[:, 0]) * c),
                      np.sum((v[:, 1] + w[:, 1]) * c)]) / (3.0 * np.sum(c))
    return inner + np.asarray(vertices, dtype=float)[0]


#: the most vertices a :class:`Polygon` may have (its sides are tested against every point:
#: memory and time grow with points x sides)
MAX_VERTICES = 10_000


def _check_vertex_count(k: int) -> None:
    """Refuse a polygon of more than :data:`MAX_VERTICES` corners (the one cap, checked by
    the constructor and, before allocating its corners, by :meth:`Polygon.regular`)."""
    if k > MAX_VERTICES:
        raise InputError(f"a polygon of {k:,} vertices is more than the "
                         f"{MAX_VERTICES:,} allowed: every point is tested against each side "
                         "(a convex polygon that fine is a disk to the tessellation)")


class Polygon(Surface):
    """A convex polygon in the plane; points are ``(n, 2)``.

    Parameters
    ----------
    vertices : (k, 2) array_like of float
        The corners, k >= 3, in either orientation (stored counter-clockwise), no repeated
        vertices, strictly convex (no three consecutive corners on one line).

    Notes
    -----
    The tessellation is the Voronoi diagram of the generators clipped to the polygon: each
    cell is the polygon cut by the bisectors of its Delaunay neighbours
    (:mod:`sphcvt.tessellation.planar`).  Constant densities have exact polygon moments, others
    triangle rules of selectable degree; the constrained centroid is the centroid (a convex
    cell's centroid lies in the polygon).
    """

    dim = 2
    min_points = 1

    def __init__(self, vertices) -> None:
        v = as_points(vertices, name="vertices", dim=2)
        if len(v) < 3:
            raise InputError(f"a polygon needs at least 3 vertices, got {len(v)}")
        _check_vertex_count(len(v))
        scale = float(np.max(np.abs(v - v.mean(axis=0)))) or 1.0
        from .._validate import RADIUS_RANGE, surface_length

        surface_length(scale, name="the polygon's size (its largest vertex offset from the mean)")
        if float(np.abs(v).max()) > RADIUS_RANGE[1]:
            raise InputError(f"the polygon's vertices must lie within +-{RADIUS_RANGE[1]:g}")
        d = np.diff(np.vstack([v, v[:1]]), axis=0)
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        if (length <= tol.duplicate * scale).any():
            i = int(np.flatnonzero(length <= tol.duplicate * scale)[0])
            raise InputError(f"vertices {i} and {(i + 1) % len(v)} of the polygon are the same "
                             f"point {v[i].tolist()}")
        from scipy.spatial import cKDTree

        # repeated vertices anywhere (a k-d tree, not all k^2 pairs: O(k log k))
        pairs = cKDTree(v).query_pairs(tol.duplicate * scale, p=np.inf, output_type="ndarray")
        if len(pairs):
            i, j = sorted(map(int, pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))][0]))
            raise InputError(f"vertices {i} and {j} of the polygon are the same point "
                             f"{v[i].tolist()}")
        area2 = 2.0 * polygon_area(v)
        if abs(area2) <= tol.zero * scale * scale:
            raise InputError("the polygon's vertices enclose no area")
        if area2 < 0:
            v = v[::-1].copy()
        e = np.diff(np.vstack([v, v[:1]]), axis=0)
        cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        straight = np.abs(cross) <= 1e3 * tol.zero * np.sqrt(
            np.einsum("ij,ij->i", e, e) * np.einsum("ij,ij->i", np.roll(e, -1, 0),
                                                    np.roll(e, -1, 0)))
        if straight.any():
            i = int(np.flatnonzero(straight)[0])
            raise InputError(f"vertex {(i + 1) % len(v)} of the polygon lies on the line of its "
                             "neighbours (or the boundary doubles back there); leave it out")
        if (cross < 0).any():
            i = int(np.flatnonzero(cross < 0)[0])
            raise InputError(f"the polygon is not convex (it turns the wrong way at vertex "
                             f"{(i + 1) % len(v)})")
        # the winding number must be 1 (a star polygon turns left everywhere too)
        turn = np.arctan2(cross, np.einsum("ij,ij->i", e, np.roll(e, -1, 0)))
        if abs(turn.sum() - 2 * np.pi) > 1e-6:
            raise InputError("the polygon is not convex (its boundary winds around more than "
                             "once)")
        self.vertices = np.ascontiguousarray(v)
        self.vertices.setflags(write=False)
        #: outward unit normals and offsets of the edge lines: inside <=> n·x <= c
        normal = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.sqrt(
            np.einsum("ij,ij->i", e, e))[:, None]
        self._normal = normal
        self._offset = np.einsum("ij,ij->i", normal, v)
        self.name = f"polygon({len(v)})"

    # ------------------------------------------------------------------ constructors
    @classmethod
    def square(cls) -> "Polygon":
        """The unit square [0, 1]^2."""
        return cls([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])

    @classmethod
    def rectangle(cls, width: float, height: float) -> "Polygon":
        """The rectangle [0, width] x [0, height]."""
        w = positive_float(width, name="width")
        h = positive_float(height, name="height")
        return cls([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])

    @classmethod
    def regular(cls, k: int, circumradius: float = 1.0) -> "Polygon":
        """The regular k-gon centred at the origin with its first vertex at (circumradius, 0)."""
        if isinstance(k, bool) or not isinstance(k, numbers.Integral):
            raise TypeError(f"k must be an integer, got {type(k).__name__}")
        k = positive_int(k, name="k", minimum=3)
        _check_vertex_count(k)
        r = positive_float(circumradius, name="circumradius")
        t = 2.0 * np.pi * np.arange(k) / k
        return cls(np.stack([r * np.cos(t), r * np.sin(t)], axis=1))

    # ------------------------------------------------------------------ geometry
    @property
    def area(self) -> float:
        """float: the polygon's area (:func:`polygon_area`)."""
        return polygon_area(self.vertices)

    @property
    def centroid(self) -> np.ndarray:
        """(2,) float: the polygon's centroid (:func:`polygon_centroid`)."""
        return polygon_centroid(self.vertices)

    @property
    def length_scale(self) -> float:
        """The largest distance from the centroid to a vertex."""
        d = self.vertices - self.centroid
        return float(np.sqrt(np.einsum("ij,ij->i", d, d).max()))

    @property
    def euler_characteristic(self) -> int:
        return 1

    @property
    def boundary(self) -> np.ndarray:
        """(k, 2) float: the vertices, counter-clockwise."""
        return self.vertices

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def outside_distance(self, x: np.ndarray) -> np.ndarray:
        """(m,) float: how far each point lies outside the polygon (<= 0 inside)."""
        return (np.asarray(x, dtype=float) @ self._normal.T - self._offset).max(axis=1)

    def _closest(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest points of the polygon and, per row, -1 (inside), the edge k it lies on, or
        ``k + len(vertices)`` for vertex k."""
        x = np.asarray(x, dtype=float)
        out = x.copy()
        where = np.full(len(x), -1, dtype=np.int64)
        outside = self.outside_distance(x) > 0
        if not outside.any():
            return out, where
        p = x[outside]
        v = self.vertices
        w = np.roll(v, -1, axis=0)
        e = w - v
        t = np.einsum("mkj,kj->mk", p[:, None, :] - v[None], e) / np.einsum("ij,ij->i", e, e)
        tc = np.clip(t, 0.0, 1.0)
        q = v[None] + tc[..., None] * e[None]
        d = np.einsum("mkj,mkj->mk", p[:, None, :] - q, p[:, None, :] - q)
        k = np.argmin(d, axis=1)
        rows = np.arange(len(p))
        out[outside] = q[rows, k]
        tk = tc[rows, k]
        feat = np.where(tk <= 0.0, k + len(v), np.where(tk >= 1.0, (k + 1) % len(v) + len(v), k))
        where[outside] = feat
        return out, where

    def project(self, x: np.ndarray) -> np.ndarray:
        """The closest points of the polygon (points inside are returned unchanged)."""
        return self._closest(x)[0]

    def constrained_centroid(self, first_moment: np.ndarray, mass: np.ndarray, *,
                             fallback: np.ndarray) -> np.ndarray:
        """``M_i / m_i`` (in the polygon for convex cells, up to rounding: clamped)."""
        return super().constrained_centroid(first_moment, mass, fallback=fallback)

    def tangent(self, points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
        """The plane is its own tangent space: ``vectors`` (a copy)."""
        return np.array(vectors, dtype=float, copy=True)

    def retract(self, points: np.ndarray, direction: np.ndarray, alpha: float
                ) -> tuple[np.ndarray, np.ndarray]:
        """``proj(z + α d)``: points that would leave the polygon stop on its boundary; their
        velocity is the part of ``d`` along the edge they lie on (0 at a corner)."""
        new, where = self._closest(points + alpha * direction)
        vel = np.array(direction, dtype=float, copy=True)
        k = len(self.vertices)
        on_edge = (where >= 0) & (where < k)
        if on_edge.any():
            i = where[on_edge]
            vel[on_edge] = along_edges(vel[on_edge], self.vertices[i],
                                       self.vertices[(i + 1) % k])
        vel[where >= k] = 0.0
        return new, vel

    # ------------------------------------------------------------------ points
    def validate_points(self, points, *, name: str = "points", normalize: bool = False,
                        check_duplicates: bool = True, min_count: int | None = None
                        ) -> np.ndarray:
        """Validate ``(n, 2)`` generators in the polygon (a copy).

        Points outside by at most ``sphcvt.tol.on_surface`` times :attr:`length_scale` are
        moved onto the boundary; points farther out are refused (``normalize=True`` moves
        them to the closest boundary point instead).
        """
        pts = as_points(points, name=name, dim=2,
                        min_count=self.min_points if min_count is None else min_count)
        L = self.length_scale
        out = self.outside_distance(pts)
        far = out > tol.on_surface * L
        if far.any() and not normalize:
            i = int(np.flatnonzero(far)[0])
            raise InputError(f"{name} must lie in the polygon: {int(far.sum())} rows are outside "
                             f"it (row {i} = {pts[i].tolist()} is {float(out[i]):.3g} outside)")
        pts = self.project(pts)
        if check_duplicates and len(pts) > 1:
            from scipy.spatial import cKDTree

            pairs = cKDTree(pts).query_pairs(tol.duplicate * L, output_type="ndarray")
            if len(pairs):
                pairs = np.sort(pairs, axis=1)
                pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
                raise duplicate_pairs_error(name, pairs.tolist(),
                                            f"{tol.duplicate} * length_scale")
        return pts

    def uniform(self, m: int, rng: np.random.Generator) -> np.ndarray:
        """``m`` points uniform in the polygon (a fan of triangles chosen by area)."""
        v = self.vertices
        a, b, c = v[0], v[1:-1], v[2:]
        w = 0.5 * np.abs((b[:, 0] - a[0]) * (c[:, 1] - a[1]) - (b[:, 1] - a[1]) * (c[:, 0] - a[0]))
        t = rng.choice(len(w), size=m, p=w / w.sum())
        r1 = np.sqrt(rng.random(m))
        r2 = rng.random(m)
        return ((1 - r1)[:, None] * a + (r1 * (1 - r2))[:, None] * b[t]
                + (r1 * r2)[:, None] * c[t])

    def probe_points(self, k: int) -> np.ndarray:
        """About ``k`` points of a square grid inside the polygon (at least its centroid)."""
        lo, hi = self.bounding_box()
        h = np.sqrt(self.area / max(k, 1))
        xs = np.arange(lo[0] + h / 2, hi[0], h)
        ys = np.arange(lo[1] + h / 2, hi[1], h)
        g = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
        g = g[self.outside_distance(g) <= 0]
        return np.vstack([self.centroid[None], g])

    # ------------------------------------------------------------------ evaluation
    def evaluator(self, density=None, *, degree: int | None = None, **options):
        """A :class:`sphcvt.tessellation.planar.PolygonEvaluator`."""
        from ..tessellation.planar import PolygonEvaluator

        return PolygonEvaluator(self, density, degree=degree, **options)

    def tessellate(self, points):
        """:class:`sphcvt.tessellation.planar.PolygonVoronoi` of ``points``."""
        from ..tessellation.planar import PolygonVoronoi

        return PolygonVoronoi(self, points)

    def evaluate(self, points, density=None, *, degree: int | None = None):
        """One evaluation of ``points`` (validated) -- a convenience for a single call."""
        pts = self.validate_points(points, check_duplicates=False)
        return self.evaluator(density, degree=degree).evaluate(pts)

    def energy_hessian(self, evaluation, density=None, **options):
        """The exact Hessian (Iri / Asami): :func:`sphcvt.tessellation.planar_hessian.
        polygon_energy_hessian`."""
        from ..tessellation.planar_hessian import polygon_energy_hessian

        return polygon_energy_hessian(evaluation, density, **options)

    def refine(self, points: np.ndarray, evaluation) -> np.ndarray:
        """About four times the generators: the old ones, the midpoint of every pair of
        adjacent cells, and for every cell edge on the polygon's boundary the point halfway
        between the generator and that edge's midpoint (without these the layer between the
        boundary cells' generators and the boundary would get no new generators -- the
        defect Hateley, Wei & Chen's §6 repair by extending the domain)."""
        e = evaluation.edges
        mid = 0.5 * (points[e[:, 0]] + points[e[:, 1]])
        d = evaluation.diagram
        on = np.flatnonzero(d.cell_neighbors < 0)
        if len(on):
            from ..tessellation.planar import _next_position

            nxt = _next_position(d.cell_ptr)
            owner = np.repeat(np.arange(d.n_cells), d.cell_sizes)
            edge_mid = 0.5 * (d.vertices[on] + d.vertices[nxt[on]])
            length = np.linalg.norm(d.vertices[nxt[on]] - d.vertices[on], axis=1)
            keep = length > 1e-3 * self.spacing(len(points))
            near = 0.5 * (points[owner[on[keep]]] + edge_mid[keep])
            mid = np.vstack([mid, near])
        return np.concatenate([points, self.project(mid)])

    def refined_count(self, n: int) -> int:
        """About ``4 n - 3``: Delaunay edges (``3 n - 3 - h`` for h hull points) plus one
        point per boundary edge (about h)."""
        return 4 * int(n) - 3

    def signature(self) -> dict:
        return {"surface": "polygon", "vertices": self.vertices.tolist()}

    def __repr__(self) -> str:
        if len(self.vertices) <= 6:
            return f"Polygon({self.vertices.tolist()})"
        return f"Polygon(<{len(self.vertices)} vertices>)"
