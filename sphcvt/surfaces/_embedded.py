"""What the surfaces with a restricted Voronoi diagram share (triangle meshes, torus, developable
patch): point validation, the evaluator, the diagram and refinement.

A subclass supplies the geometry (:meth:`~sphcvt.Surface.project`, ``distance``,
:meth:`~sphcvt.Surface.tangent`, ...) and ``rvd_mesh()`` -- the triangulation the restricted
Voronoi diagram is clipped on (:class:`sphcvt.tessellation.rvd.MeshData`).  Analytic surfaces
set ``mapped = True`` and implement ``map_nodes(x, normals) -> (y, J)``: the closest points of
the exact surface to points ``x`` of the triangulation and the area Jacobian of that map (see
:mod:`sphcvt.tessellation.rvd`).
"""

from __future__ import annotations

import abc

import numpy as np

from .._validate import as_flag, as_points
from ..errors import InputError, duplicate_pairs_error
from ..tolerances import tol
from .base import Surface

__all__ = ["EmbeddedSurface", "AnalyticSurface", "grid_triangles"]


def grid_triangles(rows: int, cols: int, *, wrap: bool) -> np.ndarray:
    """Triangles ``(2 rows cols, 3)`` of a grid of ``rows x cols`` cells whose vertex (i, j) is
    number ``i * nj + j`` (``nj = cols`` when ``wrap``, periodic in both directions, else
    ``cols + 1``), each cell split in two along alternating diagonals."""
    ni, nj = (rows, cols) if wrap else (rows + 1, cols + 1)
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    i, j = i.ravel(), j.ravel()

    def idx(a, b):
        return (a % ni) * nj + (b % nj)

    a, b, a1, b1 = idx(i, j), idx(i + 1, j), idx(i, j + 1), idx(i + 1, j + 1)
    flip = ((i + j) % 2 == 1)[:, None]
    t1 = np.where(flip, np.stack([a, b, b1], 1), np.stack([a, b, a1], 1))
    t2 = np.where(flip, np.stack([a, b1, a1], 1), np.stack([b, b1, a1], 1))
    return np.concatenate([t1, t2]).astype(np.int64)


class EmbeddedSurface(Surface):
    """A surface in R^3 whose cells come from the restricted Voronoi diagram."""

    dim = 3
    min_points = 1
    #: quadrature nodes mapped to an exact surface (analytic surfaces)
    mapped = False
    #: triangle-rule degree of the evaluator when none is given
    default_degree = 4
    #: what to call the surface in error messages
    noun = "the surface"

    @abc.abstractmethod
    def rvd_mesh(self):
        """The triangulation the diagram is clipped on (:class:`~sphcvt.tessellation.rvd.MeshData`)."""

    @abc.abstractmethod
    def distance(self, x: np.ndarray) -> np.ndarray:
        """(m,) float: the distance of each point of ``x`` (m, 3) from the surface."""

    @property
    def local_origin(self) -> np.ndarray:
        """(3,) float: the point the evaluator's coordinates are taken about (zero here; near
        its centre for a triangle mesh far from 0): it clips and integrates on
        :meth:`centred`, the surface moved by ``-local_origin``."""
        return np.zeros(3)

    def centred(self) -> "EmbeddedSurface":
        """This surface moved by ``-local_origin`` (itself where that is zero): what the
        evaluator computes on, with the generators moved the same way once."""
        return self

    # ------------------------------------------------------------------ points
    def validate_points(self, points, *, name: str = "points", normalize: bool = False,
                        check_duplicates: bool = True, min_count: int | None = None
                        ) -> np.ndarray:
        """Validate ``(n, 3)`` generators on the surface (a projected copy).

        Points within ``sphcvt.tol.on_surface`` times :attr:`length_scale` of the surface are
        moved onto it; points up to ``sphcvt.tol.on_surface_project`` times it (float32 or
        8-decimal coordinates) too, with one :class:`~sphcvt.errors.ProjectionWarning`, as on
        the sphere; points farther off are refused (``normalize=True`` projects them to their
        closest points instead).  Points without a unique closest point (e.g. on the torus's
        axis) are refused either way.
        """
        normalize = as_flag(normalize, name="normalize")
        pts = as_points(points, name=name, dim=3,
                        min_count=self.min_points if min_count is None else min_count)
        L = self.length_scale
        if len(pts):
            dist = self.distance(pts)
            # a distance is computed to the rounding of the coordinates: far from the origin
            # (a georeferenced mesh) that is more than the tolerances times the surface's size
            lo, hi = self.bounding_box()
            rounding = 64.0 * np.finfo(float).eps * float(np.abs(np.concatenate([lo, hi])).max())
            far = ~(dist <= max(tol.on_surface_project * L, rounding))
            if far.any() and not normalize:
                i = int(np.flatnonzero(far)[0])
                raise InputError(f"{name} must lie on {self.noun}: {int(far.sum())} rows are "
                                 f"off it (row {i} = {pts[i].tolist()} is "
                                 f"{float(dist[i]):.3g} away; tolerance "
                                 f"{tol.on_surface_project:g} x length scale {L:.4g}); pass "
                                 "normalize=True (the command line: --normalize) to project "
                                 "them")
            near = dist > max(tol.on_surface * L, rounding)
            if near.any() and not normalize:
                import warnings

                from ..errors import ProjectionWarning

                warnings.warn(f"{name}: {int(near.sum())} rows are off {self.noun} by up to "
                              f"{float(dist.max()) / L:.1e} of its length scale; projected "
                              "onto it", ProjectionWarning, stacklevel=3)
        out = self.project(pts)
        bad = ~np.isfinite(out).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"{name}: row {i} = {pts[i].tolist()} has no unique closest point "
                             f"on {self.noun}")
        if check_duplicates and len(out) > 1:
            from .._pairs import close_pairs   # copies paired with their first only

            pairs = close_pairs(out, tol.duplicate * L)
            if len(pairs):
                raise duplicate_pairs_error(name, pairs.tolist(),
                                            f"{tol.duplicate} * length_scale")
        return out

    def probe_points(self, k: int) -> np.ndarray:
        """About ``k`` deterministic points spread over the surface: a fixed-seed uniform
        sample (by area)."""
        return self.uniform(max(int(k), 1), np.random.default_rng(20030401))

    # ------------------------------------------------------------------ evaluation
    def evaluator(self, density=None, *, degree: int | None = None, **options):
        """A :class:`sphcvt.tessellation.rvd.RVDEvaluator` (``neighbours=`` sets the first
        neighbour-list length of the clipping)."""
        from ..tessellation.rvd import RVDEvaluator

        return RVDEvaluator(self, density, degree=degree, **options)

    def evaluate(self, points, density=None, *, degree: int | None = None):
        """One evaluation of ``points`` (validated) -- a convenience for a single call.
        Duplicate generators are refused by the evaluator
        (:class:`~sphcvt.errors.DuplicatePointsError`)."""
        pts = self.validate_points(points, check_duplicates=False)
        return self.evaluator(density, degree=degree).evaluate(pts)

    def tessellate(self, points):
        """The :class:`sphcvt.tessellation.rvd.RestrictedVoronoi` diagram of ``points``."""
        from ..tessellation.rvd import RestrictedVoronoi

        return RestrictedVoronoi(self, points)

    def refine(self, points: np.ndarray, evaluation) -> np.ndarray:
        """About four times the generators: the old ones, the projected midpoint of every pair
        of adjacent cells and, on a surface with a boundary, for every cell edge on the
        boundary the projected point halfway between the generator and that edge's midpoint
        (as :meth:`sphcvt.Polygon.refine`)."""
        e = evaluation.edges
        mid = [0.5 * (points[e[:, 0]] + points[e[:, 1]])]
        if self.has_boundary:
            from ..tessellation.rvd import _edge_rows

            d = evaluation.diagram
            p = d.pieces
            rows = _edge_rows(p.ptr, p.labels, p.triangle, self.rvd_mesh().adjacency, 1)
            if len(rows):
                a = p.vertices[rows[:, 1]]
                b = p.vertices[rows[:, 2]]
                cell = p.cell[rows[:, 0]]
                # one point per cell and boundary stretch: the longest boundary edge of the
                # cell's pieces stands for it
                length = np.linalg.norm(b - a, axis=1)
                order = np.lexsort((-length, cell))
                first = order[np.r_[True, cell[order][1:] != cell[order][:-1]]]
                keep = first[length[first] > 1e-3 * self.spacing(len(points))]
                mid.append(0.5 * (points[cell[keep]] + 0.5 * (a[keep] + b[keep])))
        new = self.project(np.vstack(mid))
        new = new[np.isfinite(new).all(axis=1)]
        return np.concatenate([points, new])


class AnalyticSurface(EmbeddedSurface):
    """An exact surface evaluated on its own inscribed triangulation with mapped nodes
    (``mesh_arrays()`` gives the triangulation, ``map_nodes`` the map)."""

    mapped = True
    _mesh = None

    @abc.abstractmethod
    def mesh_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Vertices (on the surface) and triangles of the inscribed triangulation."""

    @abc.abstractmethod
    def map_nodes(self, x: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest points of the surface to nodes ``x`` of triangles with ``normals`` and the
        area Jacobians of that map."""

    def rvd_mesh(self):
        if self._mesh is None:
            from ..tessellation.rvd import MeshData

            self._mesh = MeshData(*self.mesh_arrays())
        return self._mesh
