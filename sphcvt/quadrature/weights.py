"""Interpolatory quadrature on the sphere: weights ``w = G^{-1} e``.

For k = (n+1)^2 unisolvent nodes the interpolatory rule integrates every spherical polynomial of
degree <= n exactly.  Since ``∫_{S^2} G_n(x . y) dy = 1``, exactness on the kernel functions
``G_n(. x_j)`` (a basis of the polynomials when the nodes are unisolvent) reads ``G w = e``
with ``e = (1, ..., 1)`` (Sloan & Womersley 2000; Du, Gunzburger & Ju 2003, Section 5).
The constant 1 is a polynomial, so ``Σ w = 4π``.  The system is solved by Cholesky (G is
symmetric positive definite for unisolvent nodes); near-singular G is reported by
:class:`sphcvt.errors.IllConditionedWarning`.

Figure 5.3 of the paper plots the weights scaled by ``k / (4π)`` (so that equal weights are 1).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .._validate import real_array
from ..errors import InputError
from ..interp.gram import COND_WARN, Interpolator
from ..interp.kernel import _degree

__all__ = ["interpolatory_weights", "Quadrature"]


def interpolatory_weights(points, degree: int, *, interpolator: Interpolator | None = None,
                          cond_warn: float = COND_WARN) -> np.ndarray:
    """Interpolatory quadrature weights of degree n at ``points``: the solution of ``G w = e``.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Nodes on the unit sphere; for exactness ``k = (n+1)^2`` and unisolvent.
    degree : int
        Polynomial degree n.
    interpolator : Interpolator, optional
        Reuse a factorised Gram matrix of these nodes.
    cond_warn : float, optional
        Warning threshold for cond(G).

    Returns
    -------
    (k,) ndarray of float
        Weights (steradians); they sum to 4π.
    """
    ip = (Interpolator.reused(interpolator, points, degree)
          or Interpolator(points, degree, cond_warn=cond_warn))
    ip.require_unisolvent_count("interpolatory quadrature weights")
    return ip.solve(np.ones(ip.k))


class Quadrature:
    """A quadrature rule on the unit sphere: nodes and weights, ``∫ f ≈ Σ_i w_i f(x_i)``.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Nodes on the unit sphere.
    weights : (k,) array_like of float, optional
        Weights (steradians).  If omitted, the interpolatory weights of ``degree`` are computed.
    degree : int, optional
        Polynomial degree the rule is exact for (required when ``weights`` is omitted; with
        ``weights`` it is checked: weights not exact for it are refused).
    cond_warn : float, optional
        Warning threshold for cond(G) when computing weights.

    Attributes
    ----------
    points : (k, 3) ndarray
    weights : (k,) ndarray
    degree : int or None
    interpolator : Interpolator or None
        The factorised Gram matrix, when the weights were computed here.
    """

    def __init__(self, points, weights=None, *, degree: int | None = None,
                 cond_warn: float = COND_WARN) -> None:
        self.degree = None if degree is None else _degree(degree)
        self.interpolator = None
        if weights is None:
            if self.degree is None:
                raise InputError("degree is required when weights are not given")
            self.interpolator = Interpolator(points, self.degree, cond_warn=cond_warn)
            self.points = self.interpolator.points
            self.weights = interpolatory_weights(None, self.degree,
                                                 interpolator=self.interpolator)
        else:
            from ..interp.gram import unit_points

            self.points = unit_points(points, check_duplicates=False)
            w = real_array(weights, name="weights").astype(float)
            if w.shape != (len(self.points),):
                raise InputError(f"weights must have shape ({len(self.points)},), got {w.shape}")
            if not np.isfinite(w).all():
                raise InputError("weights contains NaN or inf")
            self.weights = w.copy()
            if self.degree is not None:
                self._require_exact()

    #: largest ``|Σ_i w_i G_n(x_i . y) - 1|`` of given weights called exact for their degree
    #: (above it they are refused: a wrong label errs by O(0.1-1)); between ``EXACT_WARN``
    #: and it they are accepted with an :class:`~sphcvt.errors.IllConditionedWarning` (the
    #: package's own weights of ill-conditioned sets, cond(G) 1e12, err by ~1e-3)
    EXACT_TOL = 1e-2
    EXACT_WARN = 1e-8
    #: the points y the identity is checked at: a residual polynomial that is not zero is
    #: nonzero at almost every point, so a fixed set of this many finds a wrong label
    EXACT_POINTS = 128

    def _require_exact(self) -> None:
        """Refuse given weights that do not integrate every polynomial of ``degree`` exactly:
        a rule is exact for degree n if and only if ``Σ_i w_i G_n(x_i . y) = 1`` for every y
        (G_n the reproducing kernel of the degree-n polynomials, whose integral is 1).
        Checked at :data:`EXACT_POINTS` Fibonacci points (O(k n) work per point)."""
        from ..errors import IllConditionedWarning
        from ..interp.gram import kernel_matrix
        from ..sphere.pointsets import fibonacci

        n = self.degree
        r = self.weights @ kernel_matrix(self.points, fibonacci(self.EXACT_POINTS), n) - 1.0
        err = float(np.abs(r).max())
        scale = max(float(np.abs(self.weights).sum()) / (4.0 * math.pi), 1.0)
        if not err <= self.EXACT_TOL * scale:
            raise InputError(f"weights are not exact for degree {n}: sum_i w_i G_n(x_i . y) "
                             f"differs from 1 by up to {err:.3g} (the weights sum to "
                             f"{float(self.weights.sum()):.10g}, 4 pi = {4 * math.pi:.10g}); "
                             "leave degree out for a rule of unknown degree")
        if err > self.EXACT_WARN * scale:
            import warnings

            warnings.warn(f"weights are exact for degree {n} only to {err:.2g} (sum_i w_i "
                          "G_n(x_i . y) - 1): an ill-conditioned rule", IllConditionedWarning,
                          stacklevel=3)

    @classmethod
    def interpolatory(cls, points, degree: int, **kw) -> "Quadrature":
        """The interpolatory rule of degree n at ``points`` (``w = G^{-1} e``)."""
        return cls(points, degree=degree, **kw)

    @property
    def k(self) -> int:
        """Number of nodes."""
        return len(self.points)

    @property
    def scaled_weights(self) -> np.ndarray:
        """(k,) float: ``w k / (4π)`` (1 for equal weights; the paper's Fig. 5.3 scaling)."""
        return self.weights * (self.k / (4.0 * math.pi))

    @property
    def positive(self) -> bool:
        """Whether every weight is > 0."""
        return bool((self.weights > 0).all())

    def integrate(self, values) -> np.ndarray | float:
        """``Σ_i w_i f_i`` for node values ``values`` of shape (k,) or (k, q).

        Returns
        -------
        float or (q,) ndarray
        """
        if callable(values):
            raise TypeError("values must be the node values, got a callable: call the rule "
                            "itself (quadrature(f)) to integrate a function")
        v = real_array(values, name="values").astype(float)
        if v.shape[:1] != (self.k,) or v.ndim > 2:
            raise InputError(f"values must have shape ({self.k},) or ({self.k}, q), got {v.shape}")
        out = self.weights @ v
        return float(out) if out.ndim == 0 else out

    def __call__(self, f: Callable) -> np.ndarray | float:
        """Integrate a callable ``f(points (k, 3)) -> (k,) or (k, q)`` over the unit sphere."""
        if not callable(f):
            raise TypeError(f"f must be callable, got {type(f).__name__}")
        try:
            values = real_array(f(self.points), name="f(points)")
        except TypeError as exc:
            raise TypeError(f"{exc} (f must return real values at the nodes)") from None
        return self.integrate(values)

    def summary(self) -> dict:
        """k, degree, w_sum, w_min, w_max (scaled by k/(4π)), positive."""
        s = self.scaled_weights
        return {"k": self.k, "degree": self.degree, "w_sum": float(self.weights.sum()),
                "w_min": float(s.min()), "w_max": float(s.max()), "positive": self.positive}

    def __repr__(self) -> str:
        return f"Quadrature(k={self.k}, degree={self.degree})"
