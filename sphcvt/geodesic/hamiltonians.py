"""Hamiltonians H(x, p) of the eikonal equation H(x, Du) = 1 and their Lagrangian gauges.

The paper (Camilli & Festa 2023, Remark 3) writes every distance as the minimum time of the
differential inclusion X' ∈ C(X); the solver needs, at each node, the *gauge* of the velocity set

    ‖v‖_C(x) = inf { t > 0 : v ∈ t C(x) },

the cost of a straight step v in the semi-Lagrangian scheme (28).  Four families, all lowered to
the same numeric form (a list of *components* that the compiled solver understands):

* :class:`Euclidean` -- ‖v‖ = |v|, H(p) = |p|;
* :class:`Minkowski` -- ‖v‖ = ‖v‖_s for s in [1, ∞], H(p) = ‖p‖_{s'} with 1/s + 1/s' = 1
  (s = 1 Manhattan, s = ∞ Chebyshev);
* :class:`Riemannian` -- a metric tensor g(x) (the first fundamental form of a parametrised
  surface): ‖v‖ = sqrt(vᵀ g(x) v), H(p) = sqrt(pᵀ g(x)⁻¹ p);
* :class:`Maximum` -- H = max_n H_n, whose velocity set is the convex hull of the union of the
  C_n; the scheme uses the gauge of the union, min_n ‖v‖_n (the minimum time over the union
  equals that over its convex hull, so the scheme is consistent with max_n H_n; see notes).
"""

from __future__ import annotations

import numbers
from typing import Callable

import numpy as np

from ..errors import InputError

__all__ = ["Hamiltonian", "Euclidean", "Minkowski", "Riemannian", "Maximum", "as_hamiltonian",
           "KIND_QUADRATIC", "KIND_SNORM", "KIND_MANHATTAN", "KIND_CHEBYSHEV"]

#: component kinds understood by the compiled solver (:mod:`sphcvt.geodesic._fmm`)
KIND_QUADRATIC = 0   # sqrt(v^T g v), g per node (Euclidean: g = I for every node)
KIND_SNORM = 1       # (|v1|^s + |v2|^s)^(1/s), 1 < s < inf
KIND_MANHATTAN = 2   # |v1| + |v2|
KIND_CHEBYSHEV = 3   # max(|v1|, |v2|)


class Hamiltonian:
    """Base class.  Subclasses implement :meth:`components`.

    Attributes
    ----------
    name : str
        Short name used in reports.
    isotropic : bool
        True when the gauge is |v| everywhere (the only case allowed on 3-d surface meshes,
        whose triangles carry no common frame).
    """

    name = "hamiltonian"
    isotropic = False

    def components(self, points: np.ndarray) -> list[tuple[int, float, np.ndarray]]:
        """``[(kind, s, g)]`` with ``g`` of shape (n, 3) (g11, g12, g22) or (1, 3)."""
        raise NotImplementedError

    def gauge(self, v, points=None) -> np.ndarray:
        """‖v‖_C at ``points`` for vectors ``v`` (m, 2) (reference implementation in NumPy)."""
        v = np.asarray(v, dtype=float)
        pts = np.zeros_like(v) if points is None else np.asarray(points, dtype=float)
        out = np.full(len(v), np.inf)
        for kind, s, g in self.components(pts):
            gg = g if len(g) == len(v) else np.broadcast_to(g, (len(v), 3))
            out = np.minimum(out, _gauge_numpy(kind, s, gg, v))
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


def _gauge_numpy(kind, s, g, v):
    if kind == KIND_QUADRATIC:
        q = g[:, 0] * v[:, 0] ** 2 + 2 * g[:, 1] * v[:, 0] * v[:, 1] + g[:, 2] * v[:, 1] ** 2
        return np.sqrt(np.maximum(q, 0.0))
    if kind == KIND_MANHATTAN:
        return np.abs(v).sum(axis=1)
    if kind == KIND_CHEBYSHEV:
        return np.abs(v).max(axis=1)
    return (np.abs(v) ** s).sum(axis=1) ** (1.0 / s)


class Euclidean(Hamiltonian):
    """H(p) = |p|: the Euclidean distance (and, on a surface mesh, the surface distance)."""

    name = "euclid"
    isotropic = True

    def components(self, points):
        return [(KIND_QUADRATIC, 2.0, np.array([[1.0, 0.0, 1.0]]))]


class Minkowski(Hamiltonian):
    """The Minkowski distance ‖x - y‖_s, s in [1, ∞] (``s=np.inf`` or ``"inf"``: Chebyshev).

    Parameters
    ----------
    s : float
        The exponent; 1 is the Manhattan distance, ∞ the Chebyshev distance.  The Hamiltonian
        is the dual norm ‖p‖_{s'} (the paper's Remark 3(i) prints |p|²/‖p‖_s, which is not
        the support function of the s-ball; the distance it names, ‖x - y‖_s, is what we solve).
    """

    def __init__(self, s) -> None:
        if isinstance(s, str) and s.strip().lower() in ("inf", "infinity", "∞"):
            s = np.inf
        if isinstance(s, bool) or not isinstance(s, numbers.Real):
            raise TypeError(f"s must be a real number >= 1 or inf, got {type(s).__name__}")
        s = float(s)
        if not (s >= 1.0) or np.isnan(s):
            raise InputError(f"s must be >= 1 (or inf), got {s}")
        self.s = s
        self.isotropic = s == 2.0
        self.name = "chebyshev" if np.isinf(s) else f"minkowski:{s:g}"

    def components(self, points):
        dummy = np.array([[1.0, 0.0, 1.0]])
        if np.isinf(self.s):
            return [(KIND_CHEBYSHEV, np.inf, dummy)]
        if self.s == 1.0:
            return [(KIND_MANHATTAN, 1.0, dummy)]
        if self.s == 2.0:
            return [(KIND_QUADRATIC, 2.0, dummy)]
        return [(KIND_SNORM, self.s, dummy)]


class Riemannian(Hamiltonian):
    """A Riemannian metric g(x) on the parameter plane: the length of a path is ∫ sqrt(x'ᵀ g x').

    Parameters
    ----------
    metric : callable or (2, 2) array_like
        ``metric(points (m, 2)) -> (m, 2, 2)`` symmetric positive definite tensors, or one
        constant tensor.  This is the *induced metric* g = JᵀJ of a parametrisation (the paper's
        A in (29)-(32)); the Hamiltonian is H(x, p) = sqrt(pᵀ g(x)⁻¹ p).
    name : str, optional
        Name in reports.
    """

    def __init__(self, metric, *, name: str | None = None) -> None:
        if callable(metric):
            self.metric = metric
        else:
            g = np.asarray(metric, dtype=float)
            if g.shape != (2, 2):
                raise InputError("metric must be a callable or a (2, 2) array, got shape "
                                 f"{g.shape}")
            self.metric = lambda x, g=g: np.broadcast_to(g, (len(x), 2, 2))
        self.name = name or ("riemann:" + getattr(metric, "__name__", "metric")
                             if callable(metric) else "riemann:const")

    def tensors(self, points) -> np.ndarray:
        """The validated metric tensors (m, 2, 2) at ``points`` (m, 2)."""
        pts = np.asarray(points, dtype=float)
        try:
            g = np.asarray(self.metric(pts), dtype=float)
        except (InputError, MemoryError):
            raise
        except Exception as exc:   # the user's function: named, the original chained
            from ..errors import caused_by_interrupt

            if caused_by_interrupt(exc):
                raise
            raise InputError(f"metric {self.name!r} raised {type(exc).__name__}: {exc}") \
                from exc
        if g.shape != (len(pts), 2, 2):
            raise InputError(f"metric {self.name!r} must return shape ({len(pts)}, 2, 2), "
                             f"got {g.shape}")
        if not np.isfinite(g).all():
            raise InputError(f"metric {self.name!r} returned NaN or inf")
        if np.abs(g[:, 0, 1] - g[:, 1, 0]).max(initial=0.0) > 1e-12 * (1 + np.abs(g).max()):
            raise InputError(f"metric {self.name!r} is not symmetric")
        det = g[:, 0, 0] * g[:, 1, 1] - g[:, 0, 1] ** 2
        if (g[:, 0, 0] <= 0).any() or (det <= 0).any():
            raise InputError(f"metric {self.name!r} is not positive definite everywhere "
                             f"(min det {det.min():.3g})")
        return g

    def area_element(self, points) -> np.ndarray:
        """sqrt(det g) at ``points``: surface area per unit parameter area."""
        g = self.tensors(points)
        return np.sqrt(g[:, 0, 0] * g[:, 1, 1] - g[:, 0, 1] ** 2)

    def components(self, points):
        g = self.tensors(points)
        return [(KIND_QUADRATIC, 2.0,
                 np.ascontiguousarray(np.stack([g[:, 0, 0], g[:, 0, 1], g[:, 1, 1]], axis=1)))]


class Maximum(Hamiltonian):
    """H = max(H_1, ..., H_n) of Hamiltonians of the kinds above (Remark 3)."""

    def __init__(self, *parts: Hamiltonian) -> None:
        if len(parts) == 1 and isinstance(parts[0], (list, tuple)):
            parts = tuple(parts[0])
        if not parts or not all(isinstance(h, Hamiltonian) for h in parts):
            raise InputError("Maximum needs one or more Hamiltonian objects")
        self.parts = tuple(parts)
        self.isotropic = all(h.isotropic for h in parts) and len(parts) == 1
        self.name = "max(" + ",".join(h.name for h in parts) + ")"

    def components(self, points):
        out = []
        for h in self.parts:
            out.extend(h.components(points))
        return out

    def area_element(self, points):
        for h in self.parts:
            if isinstance(h, Riemannian):
                return h.area_element(points)
        return None


def as_hamiltonian(h) -> Hamiltonian:
    """Coerce a name (``"euclid"``, ``"chebyshev"``, ``"manhattan"``, ``"minkowski:S"``), a
    number s (Minkowski), or a :class:`Hamiltonian` to a :class:`Hamiltonian`."""
    if h is None:
        return Euclidean()
    if isinstance(h, Hamiltonian):
        return h
    if isinstance(h, numbers.Real) and not isinstance(h, bool):
        return Minkowski(h)
    if isinstance(h, str):
        key = h.strip().lower()
        if key in ("euclid", "euclidean"):
            return Euclidean()
        if key in ("chebyshev", "cheb", "linf"):
            return Minkowski(np.inf)
        if key in ("manhattan", "l1"):
            return Minkowski(1.0)
        if key.startswith("minkowski:"):
            try:
                return Minkowski(key.split(":", 1)[1])
            except (TypeError, ValueError):
                s = key.split(":", 1)[1]
                try:
                    return Minkowski(float(s))
                except ValueError:
                    raise InputError(f"minkowski exponent must be a number >= 1 or inf, "
                                     f"got {s!r}") from None
        raise InputError(f"unknown metric {h!r}; use euclid, chebyshev, manhattan, "
                         "minkowski:S or a Hamiltonian object")
    raise TypeError(f"metric must be a name, a number or a Hamiltonian, got {type(h).__name__}")


def lower(h: Hamiltonian, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arrays for the compiled solver: kinds (C,), s (C,), g (C, n or 1, 3)."""
    comps = h.components(points)
    n = len(points)
    per_node = any(len(g) > 1 for _, _, g in comps)
    ng = n if per_node else 1
    kinds = np.array([c[0] for c in comps], dtype=np.int64)
    svals = np.array([c[1] for c in comps], dtype=np.float64)
    gm = np.empty((len(comps), ng, 3))
    for i, (_, _, g) in enumerate(comps):
        gm[i] = g if len(g) == ng else np.broadcast_to(g, (ng, 3))
    return kinds, svals, np.ascontiguousarray(gm)


MetricFunc = Callable[[np.ndarray], np.ndarray]
