"""The torus of Du, Gunzburger & Ju (2003, §4.3): centre circle of radius R in the xy-plane,
tube radius r, axis z."""

from __future__ import annotations

import numpy as np

from .._validate import check_memory, positive_float
from .._vectors import reject_normal
from ..errors import InputError
from ._embedded import AnalyticSurface, grid_triangles

__all__ = ["Torus", "DEFAULT_RESOLUTION"]

#: mesh edge length of the default triangulation, relative to the smallest radius of
#: curvature min(r, R - r) (energies right to about 4e-7 relative: 3.7e-7 for 1,024 sites
#: against a triangulation twice as fine, a measurement the README reports)
DEFAULT_RESOLUTION = 0.14

#: the most triangles a torus's inscribed triangulation may have (a thin tube, or one whose
#: radius nears R, needs a fine one: Torus(1, 0.99) would need 40 million)
MAX_TRIANGLES = 5_000_000

#: the least memory a triangle of the torus's triangulation takes once the diagram's mesh is
#: built (vertices, triangles, adjacency, normals, areas; measured peak: 435 bytes a triangle
#: for 662,336 triangles at resolution 0.02)
TRIANGLE_BYTES = 400


class Torus(AnalyticSurface):
    """The torus ``(sqrt(x^2 + y^2) - R)^2 + z^2 = r^2`` (axis z, centred at the origin).

    Parameters
    ----------
    R : float
        Radius of the centre circle (the paper: 1).
    r : float
        Tube radius, ``0 < r < R`` (the paper: 0.3).
    resolution : float, optional
        Edge length of the triangulation the diagram is clipped on, relative to the smallest
        radius of curvature ``min(r, R - r)`` (default :data:`DEFAULT_RESOLUTION`).

    Raises
    ------
    sphcvt.errors.InputError
        At construction, before anything is allocated: a triangulation of more than
        :data:`MAX_TRIANGLES` triangles (about ``8 π² r R / h²`` for edges ``h``), or one
        that needs more memory than is available (:data:`TRIANGLE_BYTES` a triangle,
        :func:`sphcvt._validate.check_memory`).

    Notes
    -----
    Points are ``X(u, v) = ((R + r cos u) cos v, (R + r cos u) sin v, r sin u)``, u the angle
    around the tube (0 on the outer equator), v the angle around the axis; the area element is
    ``r (R + r cos u) du dv`` and the area ``4 π^2 R r``.

    ``project`` is the paper's ``proj``: the closest point ``c + r (x - c) / |x - c|`` with
    ``c = R (x, y, 0) / |(x, y)|`` the closest point of the centre circle.  It is undefined
    (NaN) on the axis ``x = y = 0`` -- the origin included, where the paper's "except for the
    origin" stops short: every point of the axis is equally far from the whole centre circle --
    and on the centre circle itself.  A constrained centroid there keeps its generator.

    The cells are the restricted Voronoi diagram on a fine inscribed triangulation with the
    quadrature nodes mapped to the torus (:mod:`sphcvt.tessellation.rvd`).  Sampling is exact
    (``"uniform"``: u by rejection against ``R + r cos u``, v uniform); the paper's Procedure 3
    is selectable (``method="procedure3"``) but does not sample the area measure: it
    over-samples the outer half (see :meth:`uniform`).
    """

    default_degree = 4
    noun = "the torus"
    sampling_methods = ("auto", "uniform", "procedure3")

    def __init__(self, R: float = 1.0, r: float = 0.3, *,
                 resolution: float = DEFAULT_RESOLUTION) -> None:
        from .._validate import surface_length

        self.R = surface_length(R, name="R")
        self.r = surface_length(r, name="r")
        if not self.r < self.R:
            raise InputError(f"the torus needs r < R (a ring torus), got R = {self.R}, "
                             f"r = {self.r}")
        self.resolution = positive_float(resolution, name="resolution")
        if self.resolution > 0.5:
            raise InputError(f"resolution must be <= 0.5 (mesh edge / radius of curvature), "
                             f"got {self.resolution}")
        # refused before anything is allocated; the count is first estimated from the
        # radii's ratios to the edge, 8 π² r R / h², whose length h = resolution x
        # min(r, R - r) can underflow to 0 (a ZeroDivisionError had come out of _grid)
        curvature = min(self.r, self.R - self.r)
        estimate = (8.0 * np.pi**2 * (self.r / curvature / self.resolution)
                    * (self.R / curvature / self.resolution))   # inf past the doubles
        triangles = None if not estimate <= 1e15 else 2 * int(np.prod(self._grid()))
        if triangles is None or triangles > MAX_TRIANGLES:
            count = (f"{triangles:,}" if triangles is not None else f"about {estimate:.3g}"
                     if np.isfinite(estimate) else "more than 1e308")
            raise InputError(
                f"the torus R = {self.R:g}, r = {self.r:g} at resolution {self.resolution:g} "
                f"needs {count} triangles (edges of {self.resolution:g} x min(r, R - r) = "
                f"{self.resolution * curvature:.3g}), more than {MAX_TRIANGLES:,}: ask for a "
                "tube neither thin against R nor close to it, or a coarser resolution")
        check_memory(TRIANGLE_BYTES * int(triangles), name="resolution",
                     what=f"the torus's triangulation of {int(triangles):,} triangles")
        self.name = ("torus" if (self.R, self.r) == (1.0, 0.3)
                     else f"torus({self.R:g},{self.r:g})")
        self._mesh = None

    # ------------------------------------------------------------------ geometry
    @property
    def area(self) -> float:
        """``4 π^2 R r``."""
        return 4.0 * np.pi**2 * self.R * self.r

    @property
    def length_scale(self) -> float:
        """R + r (the largest distance from the centre)."""
        return self.R + self.r

    @property
    def euler_characteristic(self) -> int:
        return 0

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        a = self.R + self.r
        return np.array([-a, -a, -self.r]), np.array([a, a, self.r])

    def point(self, u, v) -> np.ndarray:
        """``X(u, v)`` ``(m, 3)`` for tube angles u and axis angles v (radians)."""
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        rho = self.R + self.r * np.cos(u)
        return np.stack([rho * np.cos(v), rho * np.sin(v), self.r * np.sin(u)], axis=-1)

    def angles(self, x) -> tuple[np.ndarray, np.ndarray]:
        """The tube angle u and axis angle v (radians, in (-π, π]) of points on the torus."""
        x = np.asarray(x, dtype=float)
        rho = np.hypot(x[:, 0], x[:, 1])
        return np.arctan2(x[:, 2], rho - self.R), np.arctan2(x[:, 1], x[:, 0])

    def _centre(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = np.hypot(x[:, 0], x[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            s = self.R / d
        c = np.stack([x[:, 0] * s, x[:, 1] * s, np.zeros(len(x))], axis=1)
        return c, d

    def project(self, x: np.ndarray) -> np.ndarray:
        """The paper's ``proj``: closest points ``(m, 3)``; NaN on the axis and on the centre
        circle (no unique closest point)."""
        from ._analytic import torus_project

        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        return torus_project(x, self.R, self.r)

    def distance(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float).reshape(-1, 3)
        d = np.hypot(x[:, 0], x[:, 1])
        return np.abs(np.hypot(d - self.R, x[:, 2]) - self.r)

    def normal(self, y: np.ndarray) -> np.ndarray:
        """Outward unit normals ``(y - c) / r`` at points ``y`` of the torus."""
        c, _ = self._centre(np.asarray(y, dtype=float))
        return (y - c) / self.r

    def curvatures(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Principal curvatures at points of the torus (outward normal, positive where the
        torus bends away from it): ``1 / r`` around the tube and ``cos u / (R + r cos u)``
        around the axis."""
        rho = np.hypot(y[:, 0], y[:, 1])
        return np.full(len(y), 1.0 / self.r), (rho - self.R) / (self.r * rho)

    def tangent(self, points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
        """``v - (v·n) n`` with n the torus's normal at each point."""
        return reject_normal(vectors, self.normal(points))

    def retract(self, points: np.ndarray, direction: np.ndarray, alpha: float
                ) -> tuple[np.ndarray, np.ndarray]:
        """``proj(z + α d)`` and its exact velocity ``(I + t S)^{-1} P d`` (t the distance of
        ``z + α d`` from the torus along the normal, S the shape operator)."""
        w = points + alpha * direction
        y = self.project(w)
        n = self.normal(y)
        t = np.einsum("ij,ij->i", w - y, n)
        k1, k2 = self.curvatures(y)
        e2 = np.stack([-y[:, 1], y[:, 0], np.zeros(len(y))], axis=1)
        e2 /= np.linalg.norm(e2, axis=1)[:, None]
        e1 = np.cross(n, e2)
        d = np.asarray(direction, dtype=float)
        vel = (np.einsum("ij,ij->i", d, e1) / (1.0 + t * k1))[:, None] * e1 + (
            np.einsum("ij,ij->i", d, e2) / (1.0 + t * k2))[:, None] * e2
        return y, vel

    # ------------------------------------------------------------------ the triangulation
    def _grid(self) -> tuple[int, int]:
        """``(nu, nv)`` of :meth:`mesh_arrays`' grid."""
        h = self.resolution * min(self.r, self.R - self.r)
        nu = 4 * max(2, int(np.ceil(2 * np.pi * self.r / h / 4)))
        nv = 4 * max(2, int(np.ceil(2 * np.pi * self.R / h / 4)))
        return nu, nv

    def mesh_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The inscribed triangulation: an ``nu x nv`` grid in (u, v) (vertices on the
        torus, edge lengths about ``resolution * min(r, R - r)``), each cell split in two
        along alternating diagonals.  ``nu`` and ``nv`` are multiples of 4, so the grid lines
        include the torus's intersections with the planes x = 0, y = 0 and z = 0: densities
        with a kink there (the paper's ``exp(-5 |y|)``) are integrated at full order, no flat
        triangle straddling the kink."""
        nu, nv = self._grid()
        i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
        V = self.point((2 * np.pi * i / nu).ravel(), (2 * np.pi * j / nv).ravel())
        return V, grid_triangles(nu, nv, wrap=True)

    def map_nodes(self, x: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest points ``y`` on the torus of points ``x`` ``(m, 3)`` or ``(m, q, 3)`` of
        triangles with normals ``(m, 3)`` and the area Jacobian ``|n_T · n| / ((1 + t κ1)(1 + t κ2))`` of ``x -> y`` (``n_T`` the triangles'
        normals, t the signed distance of x along the normal n at y)."""
        from ._analytic import torus_map

        x = np.ascontiguousarray(x, dtype=np.float64)
        nrm = np.ascontiguousarray(normals, dtype=np.float64)
        if x.ndim == 2:
            y, J = torus_map(x[:, None, :], nrm, self.R, self.r)
            return y[:, 0], J[:, 0]
        return torus_map(x, nrm, self.R, self.r)

    # ------------------------------------------------------------------ sampling
    def uniform(self, m: int, rng: np.random.Generator, *, method: str = "uniform"
                ) -> np.ndarray:
        """About ``m`` points uniform by area (``"uniform"``: exactly m), or the proposals of
        the paper's Procedure 3, steps 1-3 (``"procedure3"``: fewer than m).

        Procedure 3 draws points uniformly in the solid torus (box rejection), projects them
        radially in the tube's cross-section and keeps them with probability ``D / (R + r)``,
        ``D = |x|`` the distance from the origin.  The solid torus already weights the tube
        angle u by ``R + (2 r / 3) cos u`` and ``D = sqrt(R^2 + r^2 + 2 R r cos u)`` weights it
        again, so the density of u is proportional to ``(R + 2 r cos u / 3) D`` instead of the
        area element's ``R + r cos u``: the outer half is over-sampled (the measured bias is
        in the notes of issue 12).
        """
        R, r = self.R, self.r
        if method == "procedure3":
            a = R + r
            X = a * (2 * rng.random(m) - 1)
            Y = a * (2 * rng.random(m) - 1)
            Z = r * (2 * rng.random(m) - 1)
            P = np.stack([X, Y, Z], axis=1)
            c, d = self._centre(P)
            V = np.linalg.norm(P - c, axis=1)
            keep = (d > 0) & (V > 0) & (V <= r)
            x = self.project(P[keep])
            D = np.linalg.norm(x, axis=1)
            return x[rng.random(len(x)) < D / a]
        if method != "uniform":
            raise InputError(f"method must be one of {self.sampling_methods}, got {method!r}")
        u = np.empty(0)
        while len(u) < m:
            need = m - len(u)
            cand = 2 * np.pi * rng.random(int(need * (R + r) / R * 1.1) + 16)
            acc = cand[rng.random(len(cand)) * (R + r) < R + r * np.cos(cand)]
            u = np.concatenate([u, acc[:need]])
        v = 2 * np.pi * rng.random(m)
        return self.point(u, v)

    # ------------------------------------------------------------------ bookkeeping
    def refined_count(self, n: int) -> int:
        """``4 n`` (χ = 0)."""
        return 4 * int(n)

    def signature(self) -> dict:
        return {"surface": "torus", "R": float(self.R), "r": float(self.r),
                "resolution": float(self.resolution)}

    def __repr__(self) -> str:
        extra = "" if self.resolution == DEFAULT_RESOLUTION else \
            f", resolution={self.resolution}"
        return f"Torus(R={self.R}, r={self.r}{extra})"
