"""Lebesgue constants of polynomial interpolation on the sphere, sampled and refined.

``Λ_n = max_{x ∈ S^2} λ(x)``, ``λ(x) = ||G^{-1} g(x)||_1`` (the uniform norm of the
interpolation operator; Sloan & Womersley 2000).  Two estimates are returned:

* **sampled** -- the paper's: the maximum of λ over ``M`` sample points (M = 40,000 by default,
  as in Du, Gunzburger & Ju 2003, Section 5).  The default sample set is the Fibonacci spiral of
  M points (deterministic, quasi-uniform; no seed to choose), or pass your own points.  This is a
  *lower bound*.
* **refined** -- local maximisation of λ on the sphere from the best sampled candidates (local
  maxima of λ over the sample cloud): Riemannian Newton steps on the smooth branch
  ``s^T G^{-1} g(x)`` (s = the signs of the Lagrange functions), safeguarded by gradient steps
  and accepted only when λ increases.  Still a lower bound, but a tighter one: λ has peaks of
  width ~ 1/n, so as n grows 40,000 samples miss part of the peak height (measured: the refined
  value is up to 2% (0.3% on average) above the sampled one for n <= 30, and 3% above it for
  a CCVT at n = 50).

The work is dominated by ``G^{-1} [g(y_1) ... g(y_M)]``, a ``k x k`` by ``k x M`` product done
in chunks (memory O(k * chunk), see :data:`sphcvt.interp.gram.CHUNK_BYTES`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from .._validate import as_flag, check_memory, positive_int
from .._vectors import tangent_frame, unit_rows
from ..sphere.pointsets import fibonacci
from ._threads import blas_threads
from .gram import COND_WARN, Interpolator, _chunk_size, unit_points
from .kernel import _degree

__all__ = ["LebesgueResult", "lebesgue_constant", "lebesgue_function", "sample_points",
           "DEFAULT_SAMPLES"]

#: The paper's number of sample points for maxima over the sphere.
DEFAULT_SAMPLES = 40_000


def sample_points(samples) -> np.ndarray:
    """The sample set for maxima over the sphere: ``int`` M -> Fibonacci spiral, or (M, 3) points."""
    if isinstance(samples, (int, np.integer)) and not isinstance(samples, bool):
        samples = positive_int(samples, name="samples")
        # the samples, their copy beside the nodes, λ there and the k-d tree of the search
        check_memory(72 * samples, name="samples", what=f"{samples:,} Fibonacci sample points")
        return fibonacci(samples)
    if isinstance(samples, (bool, float, np.floating, str)) or np.ndim(samples) < 2:
        raise TypeError(f"samples must be an int (a number of Fibonacci points) or an (M, 3) "
                        f"array of points, got {samples!r}"[:200])
    return unit_points(samples, name="samples", normalize=True, check_duplicates=False)


@dataclass
class LebesgueResult:
    """Lebesgue constant estimates of one node set.

    Attributes
    ----------
    degree : int
        n.
    k : int
        Number of nodes.
    sampled : float
        max of λ over the sample points (the paper's estimate).
    refined : float
        After local maximisation (>= sampled); equals ``sampled`` if refinement was off.
    argmax_sampled, argmax : (3,) ndarray
        Where those maxima are.
    samples : int
        M.
    starts : int
        Number of local maximisations run.
    cond : float
        2-norm condition number of G.
    seconds : float
        Wall-clock time of the whole estimate.
    """

    degree: int
    k: int
    sampled: float
    refined: float
    argmax_sampled: np.ndarray
    argmax: np.ndarray
    samples: int
    starts: int
    cond: float
    seconds: float

    def report(self) -> dict:
        """JSON-friendly dict."""
        d = asdict(self)
        d["argmax_sampled"] = self.argmax_sampled.tolist()
        d["argmax"] = self.argmax.tolist()
        return d


def lebesgue_function(points, degree: int, x, *, interpolator: Interpolator | None = None
                      ) -> np.ndarray:
    """λ(x) for nodes ``points`` (k, 3) and degree n at targets ``x`` (m, 3); returns (m,)."""
    ip = Interpolator.reused(interpolator, points, degree) or Interpolator(points, degree)
    return ip.lebesgue_function(x)


def _candidates(y: np.ndarray, lam: np.ndarray, n_starts: int, neighbours: int = 8) -> np.ndarray:
    """Indices of the best sample points that are local maxima of λ over the sample cloud."""
    order = np.argsort(lam)[::-1]
    top = order[:max(n_starts * 20, 200)]
    nb = min(neighbours + 1, len(y))
    _, idx = cKDTree(y).query(y[top], k=nb)
    local_max = (lam[idx[:, 1:]] <= lam[top][:, None]).all(axis=1) if nb > 1 else np.ones(
        len(top), bool)
    picked = top[local_max][:n_starts]
    if len(picked) == 0 or picked[0] != order[0]:
        picked = np.concatenate([[order[0]], picked])[:n_starts]
    return picked


def _refine(ip: Interpolator, x0: np.ndarray, lam0: np.ndarray, *, step0: float,
            max_iter: int, xtol: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Batched safeguarded Riemannian Newton ascent of λ from the rows of ``x0``."""
    x = x0.copy()
    lam = lam0.copy()
    radius = np.full(len(x), step0)  # trust radius (radians)
    active = np.ones(len(x), bool)
    it = 0
    for it in range(1, max_iter + 1):
        ia = np.flatnonzero(active)
        if len(ia) == 0:
            break
        xa = x[ia]
        lam_a, grad, hess = ip.lebesgue_gradient(xa, order=2)
        lam[ia] = np.maximum(lam[ia], lam_a)
        # Newton direction in the tangent plane (solve with the 2x2 restriction of the Hessian).
        e1, e2 = tangent_frame(xa)
        basis = np.stack([e1, e2], axis=2)  # (m, 3, 2)
        g2 = np.einsum("mai,ma->mi", basis, grad)
        h2 = np.einsum("mai,mab,mbj->mij", basis, hess, basis)
        det = h2[:, 0, 0] * h2[:, 1, 1] - h2[:, 0, 1] ** 2
        neg_def = (h2[:, 0, 0] < 0) & (det > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.stack([np.stack([h2[:, 1, 1], -h2[:, 0, 1]], 1),
                            np.stack([-h2[:, 1, 0], h2[:, 0, 0]], 1)], 1) / det[:, None, None]
            newton = -np.einsum("mij,mj->mi", inv, g2)
        gnorm = np.linalg.norm(g2, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            # a flat λ (degree 0, or a critical point) has no ascent direction: stay put
            steep = np.where(gnorm[:, None] > 0, g2 / gnorm[:, None], 0.0)
        d2 = np.where(neg_def[:, None] & np.isfinite(newton).all(1, keepdims=True), newton,
                      steep * radius[ia][:, None])
        dn = np.linalg.norm(d2, axis=1)
        too_long = dn > radius[ia]
        d2[too_long] *= (radius[ia][too_long] / dn[too_long])[:, None]
        dn = np.minimum(dn, radius[ia])
        d3 = np.einsum("mai,mi->ma", basis, d2)
        # exponential map
        with np.errstate(invalid="ignore", divide="ignore"):
            u = d3 / dn[:, None]
        u = np.where(dn[:, None] > 0, u, 0.0)
        xn = np.cos(dn)[:, None] * xa + np.sin(dn)[:, None] * u
        unit_rows(xn, out=xn)
        lam_n = ip.lebesgue_function(xn)
        better = lam_n > lam[ia]
        x[ia[better]] = xn[better]
        lam[ia[better]] = lam_n[better]
        radius[ia[better]] = np.minimum(2.0 * np.maximum(radius[ia[better]], dn[better]), step0 * 4)
        radius[ia[~better]] = 0.25 * np.minimum(radius[ia[~better]], np.maximum(dn[~better], 1e-16))
        done = (radius[ia] < xtol) | (better & (dn < xtol)) | (gnorm == 0)
        active[ia[done]] = False
    return x, lam, it


def lebesgue_constant(points, degree: int, *, samples=DEFAULT_SAMPLES, refine: bool = True,
                      n_starts: int = 24, max_iter: int = 40,
                      interpolator: Interpolator | None = None,
                      cond_warn: float = COND_WARN) -> LebesgueResult:
    """Lebesgue constant ``Λ_n = max_x ||G^{-1} g(x)||_1`` of nodes ``points``, sampled and refined.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Nodes on the unit sphere, ``k <= (n+1)^2``.
    degree : int
        Polynomial degree n.
    samples : int or (M, 3) array_like of float, optional
        Number of Fibonacci sample points (default 40,000, the paper's) or the sample points.
    refine : bool, optional
        Run the local maximisation (the ``refined`` value); otherwise ``refined = sampled``.
    n_starts : int, optional
        Local maximisations started from the best sample points that are local maxima of λ
        among their 8 nearest samples.
    max_iter : int, optional
        Iteration cap of each local maximisation (Newton converges in a handful).
    interpolator : Interpolator, optional
        Reuse a factorised Gram matrix of the same nodes and degree.
    cond_warn : float, optional
        Condition number above which :class:`sphcvt.errors.IllConditionedWarning` is issued.

    Returns
    -------
    LebesgueResult

    Notes
    -----
    Cost: O(k^2 M) flops for the sampled value (chunked matrix products), O(k^3) for the
    factorisation and cond(G), and O(k^2 n_starts max_iter) for the refinement.
    """
    t0 = time.perf_counter()
    n = _degree(degree)
    n_starts = positive_int(n_starts, name="n_starts")
    max_iter = positive_int(max_iter, name="max_iter")
    refine = as_flag(refine, name="refine")
    sample = sample_points(samples)   # before the factorisation: a bad count fails at once
    ip = (Interpolator.reused(interpolator, points, n)
          or Interpolator(points, n, cond_warn=cond_warn))
    with blas_threads(ip.k):
        # the nodes too, where the Lebesgue function is 1: fewer nodes than the dimension (a
        # minimum-norm interpolant) can have it below 1 everywhere else (16 nodes at degree 40)
        y = np.vstack([sample, ip.points])
        lam = ip.lebesgue_function(y, chunk=_chunk_size(ip.k))
        i_best = int(np.argmax(lam))
        sampled = float(lam[i_best])
        best_x = y[i_best].copy()
        refined = sampled
        starts = 0
        if refine:
            cand = _candidates(y, lam, n_starts)
            starts = len(cand)
            spacing = float(np.sqrt(4.0 * np.pi / len(sample)))
            xr, lr, _ = _refine(ip, y[cand], lam[cand], step0=max(spacing, 0.05 / (n + 1)),
                                max_iter=max_iter, xtol=1e-9)
            j = int(np.argmax(lr))
            if lr[j] > refined:
                refined = float(lr[j])
                best_x = xr[j]
        cond = ip.cond
    return LebesgueResult(degree=n, k=ip.k, sampled=sampled, refined=refined,
                          argmax_sampled=y[i_best].copy(), argmax=np.asarray(best_x),
                          samples=len(sample), starts=starts, cond=cond,
                          seconds=time.perf_counter() - t0)
