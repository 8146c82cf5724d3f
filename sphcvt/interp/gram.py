"""Gram matrices of the Jacobi reproducing kernel and polynomial interpolation on the sphere.

For nodes ``x_1..x_k`` on the unit sphere and degree n, the Gram matrix is
``G_ij = G_n(x_i . x_j)`` (:func:`sphcvt.interp.kernel.jacobi_kernel`).  With
``k = (n+1)^2`` nodes that are *unisolvent* for the polynomials of degree <= n, G is symmetric
positive definite (``G = Y Y^T`` with Y the matrix of an orthonormal basis at the nodes), and
the interpolant of data ``f`` is ``p(x) = Σ_j c_j G_n(x . x_j)`` with ``G c = f``.  The Lagrange
functions are ``ℓ(x) = G^{-1} g(x)``, ``g(x) = (G_n(x . x_j))_j``, and the Lebesgue function is
``λ(x) = ||ℓ(x)||_1`` (Sloan & Womersley 2000; Du, Gunzburger & Ju 2003, Section 5).

With fewer than ``(n+1)^2`` nodes the same formulas give the minimum-norm interpolant in the
kernel's span; more than ``(n+1)^2`` nodes make G singular and are refused.

Near-singular G (unisolvence lost, or nearly so) is reported with
:class:`sphcvt.errors.IllConditionedWarning` carrying the condition number; it is never silent.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import scipy.linalg as sla

from .._validate import check_memory, real_array
from ..errors import DegenerateInputError, IllConditionedWarning, InputError
from ..tolerances import tol
from ._threads import blas_threads
from .kernel import _degree, dimension, jacobi_kernel, jacobi_kernel_derivatives

__all__ = ["gram_matrix", "kernel_matrix", "Interpolator", "Interpolant", "unit_points",
           "COND_WARN", "CHUNK_BYTES"]

#: Condition number of G above which :class:`IllConditionedWarning` is issued (results then carry
#: relative errors of about ``cond * 1e-16``).
COND_WARN = 1e10

#: Bytes of one ``(k, m)`` work array in chunked evaluations (bounds the memory of Lebesgue
#: sampling and interpolant evaluation: about three such arrays are alive at a time).
CHUNK_BYTES = 48 * 2**20


def unit_points(points, *, name: str = "points", normalize: bool = False,
                check_duplicates: bool = True) -> np.ndarray:
    """Validate points on the unit sphere; return them as a C-contiguous ``(k, 3)`` float64 array.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Cartesian coordinates.
    name : str
        Argument name used in messages.
    normalize : bool
        Project the points radially to the unit sphere instead of requiring ``|x| = 1``.
    check_duplicates : bool
        Refuse (near-)duplicate points (they make every Gram matrix exactly singular).

    Raises
    ------
    TypeError, ValueError
        Non-numeric input, wrong shape, NaN/inf, points off the sphere, duplicates.
    """
    from ..sphere.voronoi import on_sphere

    pts = on_sphere(points, radius=1.0, normalize=normalize, name=name, min_count=1,
                    stacklevel=4)
    pts = pts / np.sqrt(np.einsum("ij,ij->i", pts, pts))[:, None]  # unit to rounding
    if check_duplicates and len(pts) > 1:
        from .._pairs import close_pairs

        pairs = close_pairs(pts, tol.duplicate)   # copies paired with their first only
        if len(pairs):
            a, b = pairs[0].tolist()
            raise DegenerateInputError(
                f"{name} contains {len(pairs)} duplicate pairs (e.g. rows {a} and {b}); the Gram "
                "matrix would be singular")
    return np.ascontiguousarray(pts)


def kernel_matrix(nodes, targets, degree: int, *, backend: str = "auto") -> np.ndarray:
    """``K[i, s] = G_n(nodes_i . targets_s)``, shape ``(k, m)`` (one column ``g(y_s)`` per target).

    Parameters
    ----------
    nodes : (k, 3) array_like of float
        Unit vectors.
    targets : (m, 3) array_like of float
        Unit vectors.
    degree : int
        n >= 0.
    backend : {"auto", "numba", "numpy"}
        Kernel evaluation backend.
    """
    n = _degree(degree)
    # G_n(x . y) means nothing off the unit sphere; repeated rows are fine here
    x = unit_points(nodes, name="nodes", check_duplicates=False)
    y = unit_points(targets, name="targets", check_duplicates=False)
    check_memory(8 * len(x) * len(y), name="nodes and targets",
                 what=f"the ({len(x):,}, {len(y):,}) kernel matrix")
    t = x @ y.T
    np.clip(t, -1.0, 1.0, out=t)
    return jacobi_kernel(t, n, out=t, backend=backend)


def gram_matrix(points, degree: int, *, backend: str = "auto") -> np.ndarray:
    """The Gram matrix ``G_ij = G_n(x_i . x_j)`` of the reproducing kernel, ``(k, k)``.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Nodes on the unit sphere.
    degree : int
        Polynomial degree n >= 0.
    backend : {"auto", "numba", "numpy"}
        Kernel evaluation backend.

    Returns
    -------
    (k, k) ndarray of float64
        Symmetric; diagonal ``(n+1)^2 / (4π)``.
    """
    n = _degree(degree)
    x = unit_points(points)
    k = len(x)
    # the matrix, its symmetrised sum and the half of that returned
    check_memory(24 * k * k, name="points", what=f"the ({k:,}, {k:,}) Gram matrix of {k:,} nodes")
    t = x @ x.T
    np.clip(t, -1.0, 1.0, out=t)
    np.fill_diagonal(t, 1.0)
    g = jacobi_kernel(t, n, out=t, backend=backend)
    return 0.5 * (g + g.T)


def _chunk_size(k: int) -> int:
    return int(max(64, CHUNK_BYTES // (8 * max(k, 1))))


class Interpolator:
    """Polynomial interpolation of degree n at k nodes on the unit sphere (kernel form).

    The Gram matrix is factorised once (Cholesky; LU with a warning if Cholesky fails) and its
    inverse kept, so that Lagrange values for many targets are one matrix product per chunk.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Nodes on the unit sphere, ``k <= (n+1)^2``, no duplicates.
    degree : int
        Polynomial degree n >= 0.
    normalize : bool, optional
        Project the nodes radially to the sphere first.
    cond_warn : float, optional
        Warn (:class:`IllConditionedWarning`) when the condition number of G exceeds this.
    backend : {"auto", "numba", "numpy"}, optional
        Kernel evaluation backend.

    Attributes
    ----------
    points : (k, 3) ndarray of float
        The nodes.
    degree : int
        n.
    k : int
        Number of nodes.
    gram : (k, k) ndarray of float
        G.
    factorization : {"cholesky", "lu"}
        How G was factorised.
    cond_estimate : float
        LAPACK's cheap 1-norm estimate of cond(G) from the factorisation.
    """

    def require_unisolvent_count(self, what: str) -> None:
        """Refuse fewer than ``(n+1)^2`` points for ``what`` (a Lebesgue constant, quadrature
        weights), which mean nothing then: a Lebesgue constant below 1, weights that do not
        sum to 4π (the interpolant itself is the minimum-norm one, and allowed)."""
        dim = dimension(self.degree)
        if self.k != dim:
            raise InputError(f"{what} needs k = (n+1)^2 = {dim} points for degree "
                             f"{self.degree}, got {self.k}: with fewer, a Lebesgue constant "
                             "falls below 1 and the weights do not sum to 4 pi")

    def __init__(self, points, degree: int, *, normalize: bool = False,
                 cond_warn: float = COND_WARN, backend: str = "auto") -> None:
        self.degree = _degree(degree)
        self.points = unit_points(points, normalize=normalize)
        self.k = len(self.points)
        dim = dimension(self.degree)
        if self.k > dim:
            raise InputError(
                f"points has {self.k} rows but the polynomials of degree {self.degree} have "
                f"dimension {dim}: with more nodes than that the Gram matrix is singular")
        if not (isinstance(cond_warn, (int, float)) and cond_warn > 1):
            raise InputError(f"cond_warn must be a number > 1, got {cond_warn!r}")
        self.cond_warn = float(cond_warn)
        self.backend = backend
        self.gram = gram_matrix(self.points, self.degree, backend=backend)
        self._cond: float | None = None
        self._eigvals: np.ndarray | None = None
        with blas_threads(self.k):
            self._factorize()

    # ------------------------------------------------------------------ factorisation
    def _factorize(self) -> None:
        g = self.gram
        anorm = float(np.abs(g).sum(axis=0).max())
        try:
            c, lower = sla.cho_factor(g, lower=False, check_finite=False)
            rcond, info = sla.lapack.dpocon(c, anorm, uplo="U")
            self.factorization = "cholesky"
            self._factor = (c, lower)
            self.cond_estimate = float(1.0 / rcond) if rcond > 0 else math.inf
            inv = sla.cho_solve((c, lower), np.eye(self.k), check_finite=False)
            # a factor can exist for a matrix singular to working precision (a node 1e-9 from
            # another): the same rule as LU's below (helper-60: weights 99.99 % wrong)
            self._refuse_singular(rcond, inv)
        except np.linalg.LinAlgError:
            lu, piv = sla.lu_factor(g, check_finite=False)
            self.factorization = "lu"
            self._factor = (lu, piv)
            rcond, info = sla.lapack.dgecon(lu, anorm, norm="1")
            self.cond_estimate = float(1.0 / rcond) if rcond > 0 else math.inf
            inv = sla.lu_solve((lu, piv), np.eye(self.k), check_finite=False)
            self._refuse_singular(rcond, inv)
            warnings.warn(
                f"Gram matrix of {self.k} points at degree {self.degree} is not numerically "
                f"positive definite (cond(G) = {self.cond:.3e}): the points are (nearly) not "
                "unisolvent; interpolation, Lebesgue constant and weights are unreliable",
                IllConditionedWarning, stacklevel=3)
            self._inv = 0.5 * (inv + inv.T)
            return
        self._inv = 0.5 * (inv + inv.T)
        if self.cond_estimate > self.cond_warn:
            warnings.warn(
                f"Gram matrix of {self.k} points at degree {self.degree} is ill-conditioned: "
                f"cond(G) = {self.cond:.3e} (> {self.cond_warn:.1e}); expect relative errors "
                f"near {self.cond * 2.2e-16:.1e}", IllConditionedWarning, stacklevel=3)

    def _refuse_singular(self, rcond: float, inv: np.ndarray) -> None:
        """Refuse G singular to working precision (LAPACK's reciprocal condition estimate
        below the machine epsilon, or an inverse that is not finite): every result would be
        NaN or noise."""
        if not rcond >= np.finfo(float).eps or not np.isfinite(inv).all():
            raise DegenerateInputError(
                f"the {self.k} points are not unisolvent at degree {self.degree}: their "
                f"Gram matrix is singular to working precision (cond(G) ≈ "
                f"{self.cond_estimate:.1e}; e.g. two points closer than the degree resolves, "
                f"or {self.k} points on one circle or in one plane for a degree that needs "
                "them spread)")

    @classmethod
    def reused(cls, interpolator, points, degree: int) -> "Interpolator | None":
        """``interpolator`` (None: None) checked to be an Interpolator of ``points`` (None: not
        compared) and ``degree`` -- the one check of every ``interpolator=`` keyword."""
        if interpolator is None:
            return None
        if not isinstance(interpolator, cls):
            raise TypeError(f"interpolator must be an Interpolator, got "
                            f"{type(interpolator).__name__}")
        interpolator.require_same(points, degree)
        return interpolator

    def require_same(self, points, degree: int, *, name: str = "interpolator") -> None:
        """Refuse reuse for other nodes or another degree (``points`` None: the degree only).

        Raises
        ------
        TypeError
            Not an :class:`Interpolator`.
        InputError
            ``degree`` is not this one's, or ``points`` (as unit vectors) are not its nodes.
        """
        n = _degree(degree)
        if n != self.degree:
            raise InputError(f"{name} was built for degree {self.degree}, not {n}")
        if points is not None:
            x = unit_points(points, normalize=True, check_duplicates=False)  # directions
            if x.shape != self.points.shape or not np.allclose(x, self.points, rtol=0,
                                                               atol=4 * np.finfo(float).eps):
                raise InputError(f"{name} was built for other nodes than points ({self.k} "
                                 f"nodes; points has {len(x)} rows)")

    @property
    def eigenvalues(self) -> np.ndarray:
        """(k,) float: eigenvalues of G, ascending (computed once, O(k^3))."""
        if self._eigvals is None:
            with blas_threads(self.k):
                self._eigvals = np.linalg.eigvalsh(self.gram)
        return self._eigvals

    @property
    def cond(self) -> float:
        """The 2-norm condition number ``λ_max(G) / λ_min(G)`` (inf if G is not positive definite)."""
        if self._cond is None:
            ev = self.eigenvalues
            self._cond = float(ev[-1] / ev[0]) if ev[0] > 0 else math.inf
        return self._cond

    @property
    def log_det(self) -> float:
        """``log det G`` (from the Cholesky factor; -inf when G is not positive definite)."""
        if self.factorization != "cholesky":
            return -math.inf
        return float(2.0 * np.log(np.abs(np.diag(self._factor[0]))).sum())

    @property
    def inverse(self) -> np.ndarray:
        """(k, k) float: G^{-1} (symmetrised)."""
        return self._inv

    def solve(self, rhs) -> np.ndarray:
        """``G^{-1} rhs`` for ``rhs`` of shape ``(k,)`` or ``(k, m)`` (triangular solves)."""
        b = np.asarray(rhs, dtype=float)
        if b.shape[:1] != (self.k,):
            raise InputError(f"rhs must have {self.k} rows, got shape {b.shape}")
        if not np.isfinite(b).all():
            raise InputError("rhs contains NaN or inf")
        if self.factorization == "cholesky":
            return sla.cho_solve(self._factor, b, check_finite=False)
        return sla.lu_solve(self._factor, b, check_finite=False)

    # ------------------------------------------------------------------ evaluation
    def _targets(self, x, name: str = "x") -> np.ndarray:
        x = np.asarray(x, dtype=float) if not isinstance(x, np.ndarray) else x
        single = x.ndim == 1
        y = unit_points(np.atleast_2d(x), name=name, normalize=True, check_duplicates=False)
        return y, single

    def kernel_columns(self, y: np.ndarray) -> np.ndarray:
        """``g(y_s)`` as the columns of a ``(k, m)`` array for unit targets ``y`` (m, 3)."""
        t = self.points @ y.T
        return jacobi_kernel(t, self.degree, out=t, backend=self.backend)

    def lagrange(self, x) -> np.ndarray:
        """Lagrange functions at ``x``: ``(m, k)`` array (row s is ``G^{-1} g(x_s)``).

        Parameters
        ----------
        x : (3,) or (m, 3) array_like of float
            Points (projected to the sphere).
        """
        y, single = self._targets(x)
        out = np.empty((len(y), self.k))
        step = _chunk_size(self.k)
        for s in range(0, len(y), step):
            out[s:s + step] = (self._inv @ self.kernel_columns(y[s:s + step])).T
        return out[0] if single else out

    def lebesgue_function(self, x, *, chunk: int | None = None) -> np.ndarray:
        """``λ(x) = ||G^{-1} g(x)||_1`` at each point, ``(m,)`` (chunked: memory O(k * chunk)).

        Parameters
        ----------
        x : (m, 3) array_like of float
            Points (projected to the sphere).
        chunk : int, optional
            Targets per chunk (default: ``CHUNK_BYTES / (8 k)``).
        """
        y, single = self._targets(x)
        step = _chunk_size(self.k) if chunk is None else max(1, int(chunk))
        out = np.empty(len(y))
        for s in range(0, len(y), step):
            lag = self._inv @ self.kernel_columns(y[s:s + step])
            out[s:s + step] = np.abs(lag).sum(axis=0)
        return out[:1][0] if single else out

    def lebesgue_gradient(self, y: np.ndarray, *, order: int = 1):
        """λ and its tangent gradient (and Riemannian Hessian for ``order=2``) at unit ``y`` (m, 3).

        Where no Lagrange function vanishes, ``λ(x) = s^T G^{-1} g(x)`` with the locally constant
        signs ``s = sign(ℓ(x))``, so with ``u = G^{-1} s`` the Euclidean gradient is
        ``Σ_j u_j G_n'(x . x_j) x_j`` and the Euclidean Hessian ``Σ_j u_j G_n''(x . x_j) x_j x_j^T``.
        On the sphere: ``grad = P ∇``, ``Hess = P (∇² - (x . ∇) I) P`` with ``P = I - x x^T``.

        Returns
        -------
        lam : (m,) ndarray
        grad : (m, 3) ndarray
            Tangent gradients.
        hess : (m, 3, 3) ndarray, only for ``order=2``
        """
        t = self.points @ y.T  # (k, m)
        derivs = jacobi_kernel_derivatives(t, self.degree, order=order, backend=self.backend)
        lag = self._inv @ derivs[0]
        lam = np.abs(lag).sum(axis=0)
        u = self._inv @ np.sign(lag)  # (k, m)
        w1 = u * derivs[1]
        egrad = w1.T @ self.points  # (m, 3)
        radial = np.einsum("ij,ij->i", egrad, y)
        grad = egrad - radial[:, None] * y
        if order == 1:
            return lam, grad
        w2 = u * derivs[2]
        eh = np.einsum("js,ja,jb->sab", w2, self.points, self.points)
        proj = np.eye(3)[None] - y[:, :, None] * y[:, None, :]
        hess = proj @ (eh - radial[:, None, None] * np.eye(3)[None]) @ proj
        return lam, grad, hess

    def fit(self, values) -> "Interpolant":
        """The interpolant of ``values`` (k,) or (k, q) at the nodes.

        Parameters
        ----------
        values : (k,) or (k, q) array_like of float
            Data at the nodes.
        """
        if callable(values):
            raise TypeError("values must be the data at the nodes, got a callable: fit "
                            "f(interpolator.points)")
        v = real_array(values, name="values").astype(float)
        if v.shape[:1] != (self.k,) or v.ndim > 2:
            raise InputError(f"values must have shape ({self.k},) or ({self.k}, q), got {v.shape}")
        if not np.isfinite(v).all():
            raise InputError("values contains NaN or inf")
        return Interpolant(self, self._inv @ v)

    def __repr__(self) -> str:
        return (f"Interpolator(k={self.k}, degree={self.degree}, factorization="
                f"{self.factorization!r}, cond_estimate={self.cond_estimate:.3g})")


class Interpolant:
    """A polynomial ``p(x) = Σ_j c_j G_n(x . x_j)`` built by :meth:`Interpolator.fit`.

    Attributes
    ----------
    interpolator : Interpolator
    coefficients : (k,) or (k, q) ndarray of float
        ``c = G^{-1} f``.
    """

    def __init__(self, interpolator: Interpolator, coefficients: np.ndarray) -> None:
        self.interpolator = interpolator
        self.coefficients = coefficients

    def __call__(self, x) -> np.ndarray:
        """Evaluate at ``x`` (3,) or (m, 3) (projected to the sphere): (m,) or (m, q) values."""
        ip = self.interpolator
        y, single = ip._targets(x)
        step = _chunk_size(ip.k)
        q = self.coefficients.shape[1:] if self.coefficients.ndim == 2 else ()
        out = np.empty((len(y),) + q)
        for s in range(0, len(y), step):
            out[s:s + step] = ip.kernel_columns(y[s:s + step]).T @ self.coefficients
        return out[0] if single else out
