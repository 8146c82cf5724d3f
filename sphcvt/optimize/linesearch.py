"""Line search on a product of surfaces: strong Wolfe, robust to energy rounding.

Points move along the surface's retraction ``z(α) = retract(z, d, α)`` (on the sphere
``R (z + α d) / |z + α d|`` row-wise), the tangent direction ``d`` is transported by the
surface's tangent projection.  The directional derivative is ``φ'(α) = Σ_i g_i(α) · ż_i(α)``
with the velocity ``ż`` the retraction returns; on the sphere it is exact,
``φ'(α) = Σ_i (R / |z_i + α d_i|) g_i(α) · d_i``, because ``dz_i/dα = (R / |w_i|) P_i d_i``
and the gradient ``g_i(α)`` is tangent at ``z_i(α)``.

Near convergence the energy decreases by less than its own rounding error (the constant-density
closed form ``E_i = 2 R^2 m_i - 2 z_i·M_i`` cancels; at a million cells the per-step decrease is
far below ``eps R^2 Σ m_i``), so a test on energy values alone stalls.  Like Hager & Zhang's
*approximate Wolfe* conditions, a trial step is accepted when its energy is within the rounding
noise of the start and the derivative conditions hold; the bracket is updated from the sign of
φ' (a secant on the derivative), and energy values are used only when they differ by more than
the noise.  The accepted step satisfies

* sufficient decrease ``φ(α) ≤ φ(0) + c1 α φ'(0)``, or ``|φ(α) - φ(0)| ≤ noise``, and
* the strong curvature condition ``|φ'(α)| ≤ c2 |φ'(0)|``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .._vectors import power_of_two_scale
from ..errors import DegenerateInputError

__all__ = ["retract", "transport", "LineSearchResult", "strong_wolfe", "inner"]


def inner(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean inner product of two (n, 3) fields (the metric of the product of spheres)."""
    # einsum, not np.dot: on a busy 2-core machine OpenBLAS's threaded dot took 17 ms for
    # 3 x 10^4 numbers (0.05 ms here) -- half of an L-BFGS run's time at 10^4 generators
    return float(np.einsum("i,i->", np.ravel(a), np.ravel(b)))


def retract(points: np.ndarray, direction: np.ndarray, alpha: float, radius: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """The sphere's retraction ``R (z + α d) / |z + α d|`` row-wise and the velocity
    ``(R / |z + α d|) d`` (:meth:`sphcvt.Sphere.retract`)."""
    from ..surfaces import Sphere

    return Sphere(radius).retract(points, direction, alpha)


def transport(points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Vector transport on the sphere by projection onto the tangent planes at ``points``
    (:meth:`sphcvt.Sphere.tangent`)."""
    from ..surfaces import Sphere

    return Sphere().tangent(points, vectors)


@dataclass
class LineSearchResult:
    """Outcome of :func:`strong_wolfe`.

    Attributes
    ----------
    ok : bool
        A step with decrease (within noise) was found.
    alpha : float
        The step (0 when not ok).
    evaluation : object or None
        The evaluation at the accepted step.
    dphi : float
        φ'(α) at the accepted step.
    evaluations : int
        Evaluations spent.
    status : str
        ``"wolfe"``, ``"approximate"`` (accepted within the energy noise), ``"budget"`` (the
        best point with decrease when the evaluation budget ran out), ``"interval"`` (bracket
        collapsed; best point with decrease) or ``"failed"``.
    """

    ok: bool
    alpha: float
    evaluation: object
    dphi: float
    evaluations: int
    status: str


def strong_wolfe(evaluate: Callable, points: np.ndarray, direction: np.ndarray, f0: float,
                 dphi0: float, *, retract: Callable | None = None, radius: float = 1.0,
                 alpha0: float = 1.0, c1: float = 1e-4, c2: float = 0.9, noise: float = 0.0,
                 max_evals: int = 20, alpha_max: float = 1e10) -> LineSearchResult:
    """Find a step along the retraction that satisfies the strong Wolfe conditions.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(points) -> evaluation`` with ``.energy`` and ``.gradient`` (tangent).
        A :class:`~sphcvt.errors.DegenerateInputError` counts as a step that is too long.
    points : (n, dim) ndarray
        Current generators z.
    direction : (n, dim) ndarray
        Tangent search direction d (``φ'(0) = <g, d> < 0``).
    f0, dphi0 : float
        φ(0) and φ'(0).
    retract : callable, optional
        ``retract(points, direction, alpha) -> (points, velocity)``, a surface's
        :meth:`~sphcvt.surfaces.Surface.retract`; default the sphere of ``radius``'s.
    radius : float
        Sphere radius (when ``retract`` is not given).
    alpha0 : float
        First trial step.
    c1, c2 : float
        Wolfe constants, ``0 < c1 < c2 < 1``.
    noise : float
        Absolute rounding error of the energy: differences below it are not trusted.
    max_evals : int
        Most evaluations to spend.
    alpha_max : float
        Largest step tried.

    Returns
    -------
    LineSearchResult
    """
    if not dphi0 < 0:
        return LineSearchResult(False, 0.0, None, dphi0, 0, "failed")
    if retract is None:
        from ..surfaces import Sphere

        retract = Sphere(radius).retract
    lo_a, lo_f, lo_d, lo_ev = 0.0, f0, dphi0, None
    hi_a, hi_f, hi_d = None, np.inf, np.inf
    prev_a, prev_d = 0.0, dphi0
    alpha = float(min(alpha0, alpha_max))
    used = 0
    status = "failed"
    while used < max_evals:
        pts, velocity = retract(points, direction, alpha)
        used += 1
        ev = None  # the last trial (unless it is lo_ev) is not held through the next one
        try:
            ev = evaluate(pts)
        except DegenerateInputError:
            ev = None
        if ev is None or not np.isfinite(ev.energy):
            hi_a, hi_f, hi_d = alpha, np.inf, np.inf
            alpha = lo_a + 0.25 * (alpha - lo_a)
            continue
        f = float(ev.energy)
        d = float(np.einsum("ij,ij->", ev.gradient, velocity))
        df = f - f0
        armijo = df <= c1 * alpha * dphi0
        within = abs(df) <= noise
        curvature = abs(d) <= c2 * abs(dphi0)
        if curvature and (armijo or within):
            return LineSearchResult(True, alpha, ev, d, used, "wolfe" if armijo else "approximate")
        if not (armijo or within) or f - lo_f > noise or d >= 0:
            hi_a, hi_f, hi_d = alpha, f, d
        else:
            prev_a, prev_d = lo_a, lo_d
            lo_a, lo_f, lo_d, lo_ev = alpha, f, d, ev
        # next trial
        if hi_a is None:
            # extrapolate with a secant on φ' (exact for a quadratic)
            new = 4.0 * alpha
            if lo_d > prev_d:
                sec = lo_a - lo_d * (lo_a - prev_a) / (lo_d - prev_d)
                new = min(max(sec, 1.25 * lo_a), 10.0 * lo_a)
            alpha = min(new, alpha_max)
            if lo_a >= alpha_max:
                status = "interval"
                break
        else:
            width = hi_a - lo_a
            if width <= 1e-14 * max(hi_a, 1e-300):
                status = "interval"
                break
            new = None
            if np.isfinite(hi_d) and hi_d >= 0 and hi_d > lo_d:
                new = lo_a - lo_d * width / (hi_d - lo_d)  # secant on the derivative
            elif np.isfinite(hi_f) and hi_f - lo_f > noise:
                # energy went up with φ' < 0 at hi: minimiser of the cubic through both ends,
                # the slopes divided by a power of two of their size first (the step is a
                # ratio of them: a density times 1e±200 must not over- or underflow d1²)
                slope = 3.0 * (hi_f - lo_f) / width
                unit = power_of_two_scale(max(abs(lo_d), abs(hi_d), abs(slope)))
                ld, hd = lo_d * unit, hi_d * unit
                d1 = ld + hd - slope * unit
                disc = d1 * d1 - ld * hd
                if disc >= 0:
                    d2 = np.sqrt(disc)
                    new = hi_a - width * (hd + d2 - d1) / (hd - ld + 2.0 * d2)
            if new is None or not np.isfinite(new) or not (
                    lo_a + 0.1 * width <= new <= hi_a - 0.1 * width):
                new = lo_a + 0.5 * width
            alpha = new
    if lo_ev is not None and (lo_f - f0 <= c1 * lo_a * dphi0 or abs(lo_f - f0) <= noise):
        return LineSearchResult(True, lo_a, lo_ev, lo_d, used,
                                "budget" if status == "failed" else status)
    return LineSearchResult(False, 0.0, None, dphi0, used, "failed")
