"""Random sampling on a surface according to a density ρ (Monte Carlo point sets).

Rejection sampling of the probability density ``ρ(x) / ∫ρ dA`` on any
:class:`~sphcvt.surfaces.Surface`: proposals uniform by area from the surface
(:meth:`~sphcvt.surfaces.Surface.uniform`), each accepted with probability ``ρ(x) / ρ̂``.  On
the sphere of radius R two proposals are offered:

``"procedure1"``
    Du, Gunzburger & Ju (2003), Procedure 1: draw (X, Y, Z) uniformly in the cube [-1, 1]^3,
    keep it if 0 < |(X, Y, Z)| <= 1 and project it radially to the sphere (this gives a uniform
    point on the sphere), then accept it with probability ``ρ(x) / ρ̂`` (the rejection method),
    ρ̂ an upper bound of ρ.
``"uniform"``
    The same rejection step on an exactly uniform proposal made by normalising Gaussian vectors
    (:func:`sphcvt.sphere.pointsets.uniform_random`).  No cube rejection is needed, and for a
    constant density no density rejection either.  This is the default (``"auto"``).

Both run vectorised, in batches sized from the running acceptance rate.

The upper bound ρ̂
-----------------
Rejection sampling is exact only when ρ̂ >= sup ρ.  The bound is taken, in this order, from the
``bound`` argument, from the density's ``maximum`` attribute (the built-ins, lon/lat grids and
cell-width densities declare one), or else *estimated*: the maximum of ρ over a deterministic
Fibonacci set of ``probe`` points times a safety factor (1.25 by default).  An estimate can be
too low for a density with a narrow peak between the probe points; every proposal is checked,
and a value above an estimated bound raises the bound to ``safety`` times the value seen and
restarts the whole draw (discarding the points accepted so far), so that the returned set is
always drawn with one bound that dominated every density value seen.  A declared or given bound
that is exceeded raises :class:`sphcvt.errors.DensityError` instead (it is a wrong declaration).
"""

from __future__ import annotations

import numbers

import numpy as np

from ._validate import as_generator, check_memory, positive_float, positive_int
from .density import Density, as_density
from .errors import DensityError, InputError

__all__ = ["DensitySampler", "sample", "monte_carlo_points", "SAMPLING_METHODS"]

#: accepted values of ``method`` on the sphere (other surfaces: "auto" and "uniform")
SAMPLING_METHODS = ("auto", "uniform", "procedure1")

_MAX_BATCH = 1 << 18  # proposals per batch (bounds memory: ~6 MB of float64 coordinates)
_MIN_BATCH = 256
#: evenly spread points at which a density is probed (its bound, and whether it is zero
#: everywhere); ``sphcvt ccvt --density`` is checked at the same points
PROBE_POINTS = 4096
_DEFAULT_SAFETY = 1.25


def check_sampling_method(surface, method, *, name: str = "method") -> str:
    """``method`` if the surface's sampler has it, else an InputError naming ``name``."""
    methods = tuple(getattr(surface, "sampling_methods", ("auto", "uniform")))
    if not isinstance(method, str) or method not in methods:
        raise InputError(f"{name} must be one of {methods}, got {method!r}")
    return method


class DensitySampler:
    """Draws points on a surface distributed with probability density proportional to ρ.

    The upper bound ρ̂ is determined once, at construction (see the module notes), so repeated
    draws (probabilistic Lloyd, MacQueen) do not pay for it again.

    Parameters
    ----------
    density : None, float, str, callable or Density, optional
        ρ >= 0 (see :func:`sphcvt.density.as_density`); ``None`` means ρ = 1.
    radius : float, optional
        Shorthand for ``surface=Sphere(radius)`` (when ``surface`` is not given).
    method : {"auto", "uniform", "procedure1"}, optional
        Proposal: exact uniform by area (``"uniform"``; ``"auto"`` is the same) or, on the
        sphere, the cube rejection of the paper's Procedure 1.
    bound : float, optional
        An upper bound ρ̂ of ρ on the sphere.  Default: the density's ``maximum`` attribute if
        it has one, else an estimate (see the module notes).
    safety : float, optional
        Factor (> 1) applied to an estimated bound.
    probe : int, optional
        Number of evenly spread points (:meth:`~sphcvt.surfaces.Surface.probe_points`) used to
        estimate the bound (and the acceptance rate).
    surface : Surface, optional
        Where to sample (default the sphere of ``radius``).

    Attributes
    ----------
    density : Density
        The density.
    bound : float
        The bound ρ̂ in use (may grow during a draw when it was estimated).
    bound_source : {"constant", "given", "maximum", "estimated"}
        Where ρ̂ came from.
    proposals, accepted : int
        Running counts over all draws (for the acceptance rate).
    restarts : int
        Draws restarted because an estimated bound was exceeded.
    """

    def __init__(self, density=None, *, radius: float = 1.0, method: str = "auto",
                 bound: float | None = None, safety: float = _DEFAULT_SAFETY,
                 probe: int = PROBE_POINTS, surface=None) -> None:
        from .surfaces import resolve_surface

        self.density: Density = as_density(density)
        self.surface = resolve_surface(surface, radius)
        check_sampling_method(self.surface, method)
        self.method = "uniform" if method == "auto" else method
        self.safety = positive_float(safety, name="safety")
        if self.safety <= 1.0:
            raise InputError(f"safety must be > 1, got {self.safety}")
        probe = positive_int(probe, name="probe", minimum=16)
        # the probe points and the density's values there
        check_memory(8 * (self.surface.dim + 1) * probe, name="probe",
                     what=f"{probe:,} probe points")
        self.proposals = 0
        self.accepted = 0
        self.restarts = 0

        probe_points = self.surface.probe_points(probe)
        if self.density.is_constant:
            self.bound = self.density.constant_value(probe_points[:1])
            self.bound_source = "constant"
            self._rate = 1.0
            return
        probe_values = self.density(probe_points)
        if bound is not None:
            self.bound = positive_float(bound, name="bound")
            self.bound_source = "given"
        elif getattr(self.density, "maximum", None) is not None:
            self.bound = positive_float(self.density.maximum, name="density.maximum")
            self.bound_source = "maximum"
        else:
            top = float(probe_values.max())
            if top <= 0:
                raise DensityError(
                    f"density {self.density.name!r} is zero at all {probe} probe points; pass "
                    "bound= (an upper bound of the density) to sample it"
                )
            self.bound = self._raised(top)
            self.bound_source = "estimated"
        self._check_bound(probe_values)
        # the mean of the ratios: the values' own mean overflows near the largest double
        rate = float(np.mean(probe_values / self.bound))
        self._rate = rate if rate > 1e-6 else 1e-6   # (builtin max would pass a NaN through)

    def _raised(self, top: float) -> float:
        """``safety × top``, at most the largest double (itself an upper bound of any finite
        value: densities near 1.5e308 had made the bound inf and the sampler fail)."""
        return float(min(self.safety * top, np.finfo(np.float64).max))

    # ------------------------------------------------------------------ helpers
    def _check_bound(self, values: np.ndarray) -> bool:
        """True when ``values`` exceed the bound and the bound was raised (estimated bounds)."""
        top = float(values.max()) if len(values) else 0.0
        if top <= self.bound:
            return False
        if self.bound_source == "estimated":
            self.bound = self._raised(top)
            return True
        what = ("the bound= argument" if self.bound_source == "given"
                else "its declared maximum (density.maximum)")
        raise DensityError(
            f"density {self.density.name!r} takes the value {top!r} above {what} "
            f"{self.bound!r}; rejection sampling needs a true upper bound"
        )

    @property
    def radius(self) -> float:
        """The sphere radius (spheres only)."""
        return self.surface.radius

    def _proposal(self, m: int, rng: np.random.Generator) -> np.ndarray:
        """About ``m`` uniform points on the surface (fewer for Procedure 1's cube step)."""
        if self.method == "uniform":
            return self.surface.uniform(m, rng)
        return self.surface.uniform(m, rng, method=self.method)

    # ------------------------------------------------------------------ drawing
    def sample(self, n: int, rng) -> np.ndarray:
        """``n`` independent points distributed by ρ on the surface, ``(n, dim)``.

        Parameters
        ----------
        n : int
            Number of points (>= 0).
        rng : numpy.random.Generator, int or None
            Random generator or seed (None: fresh entropy).

        Returns
        -------
        (n, dim) ndarray of float64
        """
        n = positive_int(n, name="n", minimum=0)
        rng = as_generator(rng)
        check_memory(8 * self.surface.dim * n, name="n",
                     what=f"{n:,} sample points (an (n, {self.surface.dim}) float64 array)")
        out = np.empty((n, self.surface.dim))
        if n == 0:
            return out
        filled = 0
        tried = 0
        max_tries = max(10_000_000, 1000 * n)
        cube = (6.0 / np.pi) if self.method == "procedure1" else 1.0
        while filled < n:
            need = n - filled
            m = int(np.clip(np.ceil(1.2 * need * cube / self._rate) + 64, _MIN_BATCH, _MAX_BATCH))
            unit = self._proposal(m, rng)
            tried += m
            self.proposals += len(unit)
            if self.density.is_constant:
                acc = unit
            else:
                values = self.density(unit)
                if self._check_bound(values):
                    # an estimated bound was too low: restart with the raised bound
                    self.restarts += 1
                    filled = 0
                    continue
                u = rng.random(len(unit))
                acc = unit[u * self.bound < values]
                self._rate = max(0.5 * self._rate + 0.5 * len(acc) / max(len(unit), 1), 1e-6)
            take = min(len(acc), need)
            out[filled:filled + take] = acc[:take]
            filled += take
            self.accepted += len(acc)
            if tried > max_tries and filled < n:
                raise DensityError(
                    f"rejection sampling of density {self.density.name!r} accepted only "
                    f"{filled} of {tried} proposals (bound {self.bound:.3g}); the density is "
                    "(nearly) zero almost everywhere or the bound is far too large"
                )
        return out

    def state(self) -> dict:
        """What a later draw depends on besides the random generator (for checkpoints)."""
        return {"bound": self.bound, "bound_source": self.bound_source, "rate": self._rate,
                "proposals": self.proposals, "accepted": self.accepted,
                "restarts": self.restarts}

    def restore(self, state: dict) -> None:
        """Put back a :meth:`state`."""
        self.bound = float(state["bound"])
        self.bound_source = state["bound_source"]
        self._rate = float(state["rate"])
        self.proposals = int(state["proposals"])
        self.accepted = int(state["accepted"])
        self.restarts = int(state["restarts"])

    @property
    def acceptance_rate(self) -> float:
        """Accepted / proposed points over all draws so far (NaN before the first draw)."""
        return self.accepted / self.proposals if self.proposals else float("nan")

    def __repr__(self) -> str:
        return (f"DensitySampler({self.density.name!r}, method={self.method!r}, "
                f"bound={self.bound:.4g} [{self.bound_source}], surface={self.surface!r})")


def sample(n: int, density, rng, *, radius: float = 1.0, method: str = "auto",
           bound: float | None = None, surface=None) -> np.ndarray:
    """``n`` random points on a surface distributed with density proportional to ρ.

    Parameters
    ----------
    n : int
        Number of points (>= 0).
    density : None, float, str, callable or Density
        ρ >= 0; ``None`` means uniform.
    rng : numpy.random.Generator or int
        Random generator or seed.
    radius : float, optional
        Sphere radius (when ``surface`` is not given).
    method : {"auto", "uniform", "procedure1"}, optional
        See :class:`DensitySampler`.
    bound : float, optional
        Upper bound of ρ (default: ``density.maximum`` or an estimate with a safety factor).
    surface : Surface, optional
        Where to sample (default the sphere of ``radius``).

    Returns
    -------
    (n, dim) ndarray of float64
        Points on the surface.
    """
    return DensitySampler(density, radius=radius, method=method, bound=bound,
                          surface=surface).sample(n, rng)


def monte_carlo_points(n: int, density, rng, *, radius: float = 1.0, surface=None
                       ) -> np.ndarray:
    """A Monte Carlo generator set: ``n`` points drawn by ρ (the paper's initial sets).

    Parameters
    ----------
    n : int
        Number of generators (at least the surface's ``min_points``: 4 on the sphere).
    density, rng, radius, surface
        As for :func:`sample`.

    Returns
    -------
    (n, dim) ndarray of float64
    """
    from .surfaces import resolve_surface

    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise TypeError(f"n must be an integer, got {type(n).__name__}")
    surface = resolve_surface(surface, radius)
    n = positive_int(n, name="n", minimum=surface.min_points)
    return sample(n, density, rng, surface=surface)
