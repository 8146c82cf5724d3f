"""The seam between surfaces and optimizers: :class:`Surface`.

Every optimizer takes ``surface=`` and talks to nothing else.  A surface supplies

* geometry: :meth:`~Surface.project` (the closest point), :meth:`~Surface.constrained_centroid`
  (Du, Gunzburger & Ju's Theorem 2.1: the projection of ``M_i / m_i``),
  :meth:`~Surface.retract` and :meth:`~Surface.tangent` (moving along a tangent direction and
  transporting vectors), :attr:`~Surface.area`, :attr:`~Surface.boundary`,
  :attr:`~Surface.euler_characteristic`, :attr:`~Surface.length_scale`;
* :meth:`~Surface.validate_points` (the one on-surface test, with tolerances from
  :data:`sphcvt.tol` relative to :attr:`~Surface.length_scale`);
* :meth:`~Surface.sample` (points by a density, by the exact area measure) and
  :meth:`~Surface.sampler` (repeated draws);
* :meth:`~Surface.evaluator` -- an object whose ``evaluate(points)`` returns one
  :class:`~sphcvt.tessellation.evaluation.Evaluation` (and may keep state between calls: the
  sphere keeps its Delaunay triangulation and repairs it by edge flips);
* :meth:`~Surface.tessellate` -- the full diagram (CSR cells) of a generator set;
* :meth:`~Surface.refine` -- about four times the generators (the multilevel cascade).

Adding a surface
----------------
Subclass :class:`Surface`, implement the abstract members, and return an evaluator built on
the moment engine (:mod:`sphcvt.tessellation.engine`): a tessellation cut into fan
triangles, whose closed forms and quadrature rules the engine already has.  Every optimizer in
:data:`sphcvt.optimize.METHODS` then runs on it unchanged.
"""

from __future__ import annotations

import abc

import numpy as np

from .._validate import positive_int

__all__ = ["Surface", "TIE_RTOL"]

#: Squared distances from a centroid to its projection and to its generator closer than this
#: (relative) are a tie: the generator is a closest point too (``constrained_centroid``).
TIE_RTOL = 4e-15   # ~18 ulps: rounding only (1e-13 let a generator 3e-7 off the tie pass)


class Surface(abc.ABC):
    """A surface on which CVTs are computed (see the module notes).

    Attributes
    ----------
    dim : int
        Coordinates per point: 3 for surfaces embedded in R^3, 2 for planar domains.
    name : str
        Short description used in reports and checkpoints.
    min_points : int
        Fewest generators the tessellation accepts.
    """

    dim: int = 3
    name: str = "surface"
    min_points: int = 1

    # ------------------------------------------------------------------ geometry
    @property
    @abc.abstractmethod
    def area(self) -> float:
        """Total area (length^2)."""

    @property
    @abc.abstractmethod
    def length_scale(self) -> float:
        """A natural length (sphere: its radius); tolerances are relative to it."""

    @property
    @abc.abstractmethod
    def euler_characteristic(self) -> int:
        """χ (2 for the sphere, 1 for a disk-like domain, 0 for the torus)."""

    @property
    def boundary(self):
        """The boundary (e.g. a polygon's ``(k, 2)`` vertices), or None for closed surfaces."""
        return None

    @property
    def has_boundary(self) -> bool:
        """Whether the surface has a boundary."""
        return self.boundary is not None

    @abc.abstractmethod
    def project(self, x: np.ndarray) -> np.ndarray:
        """Closest points of the surface to ``x`` ``(m, dim)``; rows that have no unique
        closest point (the sphere's centre) are returned as NaN."""

    def constrained_centroid(self, first_moment: np.ndarray, mass: np.ndarray, *,
                             fallback: np.ndarray) -> np.ndarray:
        """``proj(M_i / m_i)`` row-wise (Theorem 2.1); rows of zero mass, or whose centroid has
        no projection, take ``fallback`` (the generators); so do rows whose generator is as
        close to the centroid as its projection (squared distances within ``TIE_RTOL``): a
        closest point too, where the closest point is not unique."""
        ok = mass > 0
        c = np.where(ok[:, None], first_moment / np.where(ok, mass, 1.0)[:, None], 0.0)
        out = self.project(c)
        bad = ~ok | ~np.isfinite(out).all(axis=1)
        if bad.any():
            out[bad] = fallback[bad]
        # a centroid on (or within rounding of) the surface's medial axis -- a torus's axis,
        # a cube's centre -- has several closest points, and the one found is arbitrary: where
        # the generator is as close to the centroid as that point (to rounding), it is one of
        # them, and it is the constrained centroid (a lone generator at the minimum had
        # r_rms 0.47 and never converged)
        dz = np.einsum("ij,ij->i", c - fallback, c - fallback)
        dp = np.einsum("ij,ij->i", c - out, c - out)
        tie = ok & ~bad & (dz <= dp * (1.0 + TIE_RTOL))
        if tie.any():
            out[tie] = fallback[tie]
        return out

    @abc.abstractmethod
    def tangent(self, points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
        """``vectors`` ``(m, dim)`` projected to the tangent planes at ``points`` (also the
        vector transport of the optimizers)."""

    def retract(self, points: np.ndarray, direction: np.ndarray, alpha: float
                ) -> tuple[np.ndarray, np.ndarray]:
        """Move ``points`` along the tangent ``direction`` by the step ``alpha``.

        Returns
        -------
        points : (m, dim) float
            ``proj(z + α d)``.
        velocity : (m, dim) float
            ``d/dα`` of the new points (the line search's ``φ'(α) = Σ g_i · velocity_i`` is
            exact where this is).  The default is the tangent projection of ``d`` at the new
            points.
        """
        new = self.project(points + alpha * direction)
        return new, self.tangent(new, direction)

    def initial_velocity(self, points: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """The one-sided velocity ``(m, dim)`` of :meth:`retract` at ``α = 0+`` (the line
        search's ``φ'(0)``).

        Where the retraction folds points onto a feature (a polygon's or an open mesh's
        boundary, a mesh's crease) it depends on the side each row of ``direction`` points
        to, so it is read off a step of ``1e-9 ·`` :attr:`length_scale` along each row's
        unit direction (each row its own step: the region a generator moves into does not
        depend on how long its direction is) and scaled back by ``|d_i|``."""
        d = np.asarray(direction, dtype=float)
        size = np.linalg.norm(d, axis=1)
        moving = size > 0
        out = np.zeros_like(d)
        if moving.any():
            unit = np.zeros_like(d)
            unit[moving] = d[moving] / size[moving, None]
            vel = self.retract(points, unit, 1e-9 * self.length_scale)[1]
            out[moving] = vel[moving] * size[moving, None]
        return out

    @property
    def has_features(self) -> bool:
        """Whether the retraction can fold points onto a feature (a boundary or a crease):
        there line searches take ``φ'(0)`` from :meth:`initial_velocity`."""
        return self.creased or self.has_boundary

    @property
    def creased(self) -> bool:
        """Whether the surface has creases inside (neighbouring faces of a triangle mesh at an
        angle), where the optimizers' crease handling applies
        (:meth:`sphcvt.optimize._descent.LineSearchRun.centroid_jump`, the Lloyd recovery,
        :meth:`initial_velocity`, :meth:`crease_gradient`); False for a smooth surface."""
        return False

    def crease_gradient(self, moments, gradient: np.ndarray) -> np.ndarray:
        """The tangent gradient ``(m, dim)`` of the cells ``moments`` corrected for generators
        held on a crease; on a surface without creases ``gradient`` itself."""
        return gradient

    def spacing(self, n: int) -> float:
        """The mean generator spacing ``sqrt(area / n)`` (length)."""
        return float(np.sqrt(self.area / positive_int(n, name="n")))

    @abc.abstractmethod
    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners ``(dim,)`` of a box holding the surface."""

    # ------------------------------------------------------------------ points
    @abc.abstractmethod
    def validate_points(self, points, *, name: str = "points", normalize: bool = False,
                        check_duplicates: bool = True, min_count: int | None = None
                        ) -> np.ndarray:
        """Validate generators on the surface; returns a ``(n, dim)`` float64 copy.

        Points within :attr:`sphcvt.tol.on_surface` (relative to :attr:`length_scale`) are
        projected onto the surface; points farther off are refused unless ``normalize``.
        """

    def sample(self, n: int, density=None, rng=None) -> np.ndarray:
        """``n`` independent points distributed by ``density`` (by the exact area measure).

        Parameters
        ----------
        n : int
            Number of points.
        density : None, float, str, callable or Density
            ρ >= 0 (``None``: uniform).
        rng : numpy.random.Generator, int or None
            Random generator or seed (``None``: fresh entropy).

        Returns
        -------
        (n, dim) float
        """
        return self.sampler(density).sample(n, rng)

    def sampler(self, density=None, *, method: str = "auto", bound: float | None = None):
        """A :class:`sphcvt.sampling.DensitySampler` for repeated draws on this surface."""
        from ..sampling import DensitySampler

        return DensitySampler(density, surface=self, method=method, bound=bound)

    @abc.abstractmethod
    def uniform(self, m: int, rng: np.random.Generator) -> np.ndarray:
        """``m`` points uniformly distributed by area (the sampler's proposal)."""

    @abc.abstractmethod
    def probe_points(self, k: int) -> np.ndarray:
        """About ``k`` deterministic, evenly spread points (density bounds, size checks)."""

    # ------------------------------------------------------------------ evaluation
    @abc.abstractmethod
    def evaluator(self, density=None, *, degree: int | None = None, **options):
        """An evaluator of the CVT energy of generator sets on this surface.

        Its ``evaluate(points, *, base=None)`` returns an
        :class:`~sphcvt.tessellation.evaluation.Evaluation`; ``checkpoint_arrays(evaluation)``
        and ``restore(points, arrays)`` save and re-create the state it keeps between calls;
        ``stats`` counts what it did.
        """

    def evaluator_defaults(self, density, tol: float) -> dict:
        """Options of :meth:`evaluator` that suit a run to the tolerance ``tol`` with
        ``density`` (the optimizers pass them unless given; none by default)."""
        return {}

    @abc.abstractmethod
    def tessellate(self, points):
        """The Voronoi diagram of ``points`` on this surface (CSR cells, areas)."""

    def energy_hessian(self, evaluation, density=None, **options):
        """The exact Hessian of the CVT energy at ``evaluation`` (a sparse ``(n dim, n dim)``
        matrix, see :mod:`sphcvt.tessellation.hessian`); surfaces without one raise
        :class:`~sphcvt.errors.InputError`."""
        from ..errors import InputError

        raise InputError(f"no exact Hessian is implemented for {self!r}")

    @property
    def has_hessian(self) -> bool:
        """Whether :meth:`energy_hessian` is implemented."""
        return type(self).energy_hessian is not Surface.energy_hessian

    def refine(self, points: np.ndarray, evaluation) -> np.ndarray:
        """About four times the generators: the old ones and the surface projection of the
        midpoint of every pair of adjacent cells (``evaluation`` is an evaluation of
        ``points``)."""
        e = np.sort(np.asarray(evaluation.edges), axis=1)
        # in canonical order (by the cells' numbers): the refined set is then the same array
        # whichever evaluator listed the edges (the serial one in its triangulation's order,
        # the distributed one sorted), so serial and distributed cascades agree bitwise
        e = e[np.lexsort((e[:, 1], e[:, 0]))]
        mid = self.project(0.5 * (points[e[:, 0]] + points[e[:, 1]]))
        bad = ~np.isfinite(mid).all(axis=1)
        if bad.any():
            mid = mid[~bad]
        return np.concatenate([points, mid])

    def refined_count(self, n: int) -> int:
        """The generator count after one :meth:`refine` of ``n`` generators (exact for
        closed triangulated surfaces: ``4 n - 3 χ``; an estimate with a boundary)."""
        return 4 * int(n) - 3 * self.euler_characteristic

    # ------------------------------------------------------------------ bookkeeping
    @abc.abstractmethod
    def signature(self) -> dict:
        """A JSON-able description (checkpoints refuse to resume on another surface)."""

    def __eq__(self, other) -> bool:
        return type(self) is type(other) and self.signature() == other.signature()

    def __hash__(self) -> int:
        import json

        return hash(json.dumps(self.signature(), sort_keys=True))
