"""The developable surface of Du, Gunzburger & Ju (2003, §4.2): ``z = -x^2``, ``|x|, |y| <= 1/2``."""

from __future__ import annotations

import numpy as np

from .._validate import check_memory, positive_float
from .._vectors import reject_normal
from ..errors import InputError
from ._embedded import AnalyticSurface, grid_triangles

__all__ = ["DevelopableSurface", "DEFAULT_RESOLUTION", "solve_projection_cubic", "parabola_arclength",
           "parabola_x_at_arclength"]

#: mesh edge length of the default triangulation, relative to the smallest radius of
#: curvature (1/2, at x = 0)
DEFAULT_RESOLUTION = 0.05

_HALF = 0.5


def solve_projection_cubic(x, z) -> np.ndarray:
    """The real roots of ``X^3 + (2 z + 1)/2 X - x/2 = 0``, row-wise: ``(m, 3)`` with NaN for
    missing roots.

    This is the stationarity condition of ``(X - x)^2 + (X^2 + z)^2`` (the squared distance
    from ``(x, ·, z)`` to the parabola ``z = -X^2``).  The paper's (4.1) prints ``- x`` for
    ``- x/2``; its first equation ``2 X (z - Z) / (x - X) = 1`` with ``Z = -X^2`` gives the
    ``x/2`` written here.  For ``z > -1/2`` (all of the paper's set Q) the cubic is monotone
    and has its one real root (Cardano's formula); below, up to three (trigonometric form).
    Every root is polished by two Newton steps.  Compiled loop over the rows.
    """
    from ._analytic import parabola_roots

    x = np.ascontiguousarray(x, dtype=np.float64).ravel()
    z = np.ascontiguousarray(z, dtype=np.float64).ravel()
    return parabola_roots(x, z)


def parabola_arclength(x) -> np.ndarray:
    """The arc length of ``z = -x^2`` from 0: ``s(x) = ∫_0^x sqrt(1 + 4 t^2) dt`` (closed
    form; the map ``(x, y) -> (s(x), y)`` unrolls the surface isometrically).

    Parameters
    ----------
    x : float or (m,) float

    Returns
    -------
    float64 array of x's shape
    """
    x = np.asarray(x, dtype=float)
    return 0.5 * x * np.sqrt(1.0 + 4.0 * x * x) + 0.25 * np.arcsinh(2.0 * x)


def parabola_x_at_arclength(s) -> np.ndarray:
    """The inverse of :func:`parabola_arclength`: x with ``s(x) = s``, by Newton's method from
    ``s / sqrt(1 + 4 s^2 / 1.3)`` until the steps are rounding (at most 60).

    Parameters
    ----------
    s : float or (m,) float

    Returns
    -------
    float64 array of s's shape
    """
    s = np.asarray(s, dtype=float)
    x = s / np.sqrt(1.0 + 4.0 * s * s / 1.3)
    for _ in range(60):
        step = (parabola_arclength(x) - s) / np.sqrt(1.0 + 4.0 * x * x)
        x = x - step
        if np.all(np.abs(step) <= 1e-15 * (1.0 + np.abs(x))):
            break
    return x


class DevelopableSurface(AnalyticSurface):
    """The parabolic cylinder patch ``z = -x^2``, ``|x| <= 1/2``, ``|y| <= 1/2``.

    Parameters
    ----------
    resolution : float, optional
        Edge length of the triangulation the diagram is clipped on, relative to the smallest
        radius of curvature 1/2 (default :data:`DEFAULT_RESOLUTION`).

    Notes
    -----
    ``project`` is the closest point of the patch: ``y`` clamped to [-1/2, 1/2] and x from
    the cubic (4.1) (see :func:`solve_projection_cubic`), the closest of its real roots in
    [-1/2, 1/2] and the two ends, so that the constrained centroids of boundary cells stay
    on the patch.  The area is ``∫ sqrt(1 + 4 x^2) dx = sqrt(2)/2 + asinh(1)/2``.

    Sampling is exact: ``"uniform"`` draws the arclength of x uniformly and inverts it
    (Newton), y uniformly; ``"procedure2"`` is the paper's Procedure 2 (steps 1-2: x, y
    uniform, kept with probability ``sqrt((1 + 4 x^2) / 2)``), also exact.
    """

    default_degree = 4
    noun = "the developable surface"
    sampling_methods = ("auto", "uniform", "procedure2")

    def __init__(self, *, resolution: float = DEFAULT_RESOLUTION) -> None:
        self.resolution = positive_float(resolution, name="resolution")
        if self.resolution > 0.5:
            raise InputError(f"resolution must be <= 0.5 (mesh edge / radius of curvature), "
                             f"got {self.resolution}")
        nx, ny = self._grid_size()
        # the nodes (x, y, z) and triangles (3 int64 corners, two a grid cell) of mesh_arrays
        check_memory(24 * (nx + 1) * (ny + 1) + 48 * nx * ny, name="resolution",
                     what=f"a triangulation of {nx:,} x {ny:,} grid cells (resolution "
                          f"{self.resolution:g})")
        self.name = "developable"
        self._mesh = None

    # ------------------------------------------------------------------ geometry
    @property
    def area(self) -> float:
        """``sqrt(2)/2 + asinh(1)/2``."""
        return float(2.0 * parabola_arclength(_HALF))

    @property
    def length_scale(self) -> float:
        """Half the diagonal of the bounding box."""
        return 0.5 * float(np.sqrt(1.0 + 1.0 + 0.25**2))

    @property
    def euler_characteristic(self) -> int:
        return 1

    @property
    def boundary(self) -> np.ndarray:
        """(4, 3) float: the corners of the patch; its boundary runs along the rulings
        ``x = ±1/2`` and the parabolas ``y = ±1/2``."""
        return np.array([[-0.5, -0.5, -0.25], [0.5, -0.5, -0.25], [0.5, 0.5, -0.25],
                         [-0.5, 0.5, -0.25]])

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([-0.5, -0.5, -0.25]), np.array([0.5, 0.5, 0.0])

    def project(self, x: np.ndarray) -> np.ndarray:
        """The closest points of the patch ``(m, 3)`` (boundary included; the closest of the
        real roots of the cubic (4.1) in [-1/2, 1/2] and the two ends)."""
        from ._analytic import patch_project

        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        out = np.full(x.shape, np.nan)
        ok = np.isfinite(x).all(axis=1)
        out[ok] = patch_project(np.ascontiguousarray(x[ok]))[0]
        return out

    def distance(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float).reshape(-1, 3)
        return np.linalg.norm(self.project(x) - x, axis=1)

    def normal(self, y: np.ndarray) -> np.ndarray:
        """Unit normals ``(2 x, 0, 1) / sqrt(1 + 4 x^2)`` (pointing up, away from the
        concave side)."""
        X = y[:, 0]
        s = 1.0 / np.sqrt(1.0 + 4.0 * X * X)
        return np.stack([2.0 * X * s, np.zeros(len(y)), s], axis=1)

    def curvature(self, y: np.ndarray) -> np.ndarray:
        """The principal curvature across the rulings, ``2 / (1 + 4 x^2)^{3/2}`` (the other
        is 0)."""
        return 2.0 / (1.0 + 4.0 * y[:, 0] ** 2) ** 1.5

    def tangent(self, points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
        """``v - (v·n) n`` with n the normal at each point."""
        return reject_normal(vectors, self.normal(points))

    def retract(self, points: np.ndarray, direction: np.ndarray, alpha: float
                ) -> tuple[np.ndarray, np.ndarray]:
        """``proj(z + α d)``: points that would leave the patch stop on its boundary.  The
        velocity is the exact ``(I + t S)^{-1} P d`` inside and loses its component across
        the boundary where a point was stopped (0 at a corner)."""
        from ._analytic import patch_project

        w = np.ascontiguousarray(points + alpha * direction, dtype=np.float64)
        y, X_free = patch_project(w)
        X = y[:, 0]
        n = self.normal(y)
        t = np.einsum("ij,ij->i", w - y, n)
        e1 = np.stack([np.ones(len(y)), np.zeros(len(y)), -2.0 * X], axis=1)
        e1 /= np.linalg.norm(e1, axis=1)[:, None]
        d = np.asarray(direction, dtype=float)
        a1 = np.einsum("ij,ij->i", d, e1) / (1.0 + t * self.curvature(y))
        a2 = d[:, 1].copy()
        a1[np.abs(X_free) > _HALF] = 0.0
        a2[np.abs(w[:, 1]) > _HALF] = 0.0
        vel = a1[:, None] * e1
        vel[:, 1] += a2
        return y, vel

    # ------------------------------------------------------------------ the triangulation
    def mesh_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The inscribed triangulation: a grid equally spaced in arclength across the rulings
        and in y (even counts, so that x = 0 and y = 0 are grid lines and densities with a
        kink there are integrated at full order), each cell split in two along alternating
        diagonals."""
        S = self.area  # arclength across = area (the patch is 1 wide)
        nx, ny = self._grid_size()
        s = np.linspace(-0.5 * S, 0.5 * S, nx + 1)
        xs = parabola_x_at_arclength(s)
        xs[0], xs[-1] = -_HALF, _HALF
        ys = np.linspace(-_HALF, _HALF, ny + 1)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        V = np.stack([X.ravel(), Y.ravel(), -X.ravel() ** 2], axis=1)
        return V, grid_triangles(nx, ny, wrap=False)

    def _grid_size(self) -> tuple[int, int]:
        """``(nx, ny)``: the cells of :meth:`mesh_arrays`' grid across the rulings and in y
        (even, so that x = 0 and y = 0 are grid lines)."""
        h = self.resolution * 0.5
        nx = 2 * max(2, int(np.ceil(self.area / h / 2)))  # the arclength across is the area
        ny = 2 * max(2, int(np.ceil(1.0 / h / 2)))
        return nx, ny

    def map_nodes(self, x: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest points ``y`` of the patch to points ``x`` ``(m, 3)`` or ``(m, q, 3)`` of
        triangles with normals ``(m, 3)`` and the area Jacobian ``|n_T · n| / (1 + t κ)`` of
        ``x -> y``."""
        from ._analytic import patch_map

        x = np.ascontiguousarray(x, dtype=np.float64)
        nrm = np.ascontiguousarray(normals, dtype=np.float64)
        if x.ndim == 2:
            y, J = patch_map(x[:, None, :], nrm)
            return y[:, 0], J[:, 0]
        return patch_map(x, nrm)

    # ------------------------------------------------------------------ sampling
    def uniform(self, m: int, rng: np.random.Generator, *, method: str = "uniform"
                ) -> np.ndarray:
        """``m`` points uniform by area (``"uniform"``), or the paper's Procedure 2, steps
        1-2 (``"procedure2"``, about ``0.81 m`` points)."""
        if method == "procedure2":
            X = rng.random(m) - 0.5
            Y = rng.random(m) - 0.5
            keep = rng.random(m) < np.sqrt((1.0 + 4.0 * X * X) / 2.0)
            X, Y = X[keep], Y[keep]
        elif method == "uniform":
            S = self.area
            X = parabola_x_at_arclength(S * (rng.random(m) - 0.5))
            Y = rng.random(m) - 0.5
        else:
            raise InputError(f"method must be one of {self.sampling_methods}, got {method!r}")
        return np.stack([X, Y, -X * X], axis=1)

    # ------------------------------------------------------------------ bookkeeping
    def refined_count(self, n: int) -> int:
        """About ``4 n - 3`` (as a polygon: Delaunay edges plus one point per boundary
        edge)."""
        return 4 * int(n) - 3

    def signature(self) -> dict:
        return {"surface": "developable", "resolution": float(self.resolution)}

    def __repr__(self) -> str:
        extra = "" if self.resolution == DEFAULT_RESOLUTION else f"resolution={self.resolution}"
        return f"DevelopableSurface({extra})"
