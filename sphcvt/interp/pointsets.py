"""Point-set families for polynomial interpolation and quadrature on the sphere (Section 5).

For degree n every family gives ``k = (n+1)^2`` points on the unit sphere:

``"ccvt"``
    A uniform-density constrained CVT (Lloyd's method, or a faster registered optimizer, from a
    uniform random start) -- the paper's point sets.
``"random"``, ``"fibonacci"``
    :func:`sphcvt.sphere.pointsets.uniform_random` and :func:`~sphcvt.sphere.pointsets.fibonacci`.
``"icosahedral"``
    The bisected icosahedron where ``10 * 4^L + 2 == k``.  This never happens for
    ``k = (n+1)^2`` (a square is never 2 mod 10), so the family is empty in the degree sweep;
    :func:`icosahedral_points` serves other k.
``"coulomb"``
    Minimum Coulomb (Riesz s = 1) energy points, ``Σ_{i<j} 1/|x_i - x_j|`` minimised by L-BFGS
    from a random start.
``"maxdet"``
    Maximum determinant ("extremal", Sloan & Womersley) points computed here: ``log det G``
    maximised by L-BFGS on the sphere (:func:`maximize_logdet`) from a random start -- a local
    maximum; compare with ``"maxdet_file"``.
``"maxdet_file"``
    R. S. Womersley's published maximum-determinant sets (n = 1..40, shipped in
    ``sphcvt/data/maxdet`` with their source and licence), see :func:`load_maxdet`.
``"ccvt_selected"``
    Multi-start CCVT: several CCVTs from independent random starts, the one with the smallest
    sampled Lebesgue constant (or cond(G)) kept (:func:`select_ccvt`).  CVTs are local minima
    and some of them are nearly singular for interpolation; selection avoids the worst.
``"ccvt_maxdet"``
    A CCVT polished by local maximisation of ``log det G`` started from it
    (:func:`maximize_logdet`).  Together with the Λ polishing below the points move by about a
    quarter of their spacing on average (measured for n <= 30), more where the CCVT was nearly
    singular.  Alone it gives Λ within about 1.35x of the max-det sets', not always below.
``"ccvt_lebesgue"``
    ``"ccvt_maxdet"`` polished further by direct local minimisation of the Lebesgue constant
    (:func:`minimize_lebesgue`): the peaks of λ are located and pushed down with a smoothed
    maximum and a trust region, accepted only when the refined Lebesgue constant decreases.

All random choices take an explicit ``numpy.random.Generator`` or seed.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg as sla
from scipy.optimize import minimize

from .._vectors import reject_normal
from .._validate import as_generator, positive_int
from ..errors import InputError
from ..sphere.pointsets import fibonacci, icosahedral, icosahedral_level, uniform_random
from ._threads import blas_threads
from .gram import Interpolator, unit_points
from .kernel import _degree, dimension, jacobi_kernel, jacobi_kernel_derivatives
from .lebesgue import _candidates, _refine, lebesgue_constant

__all__ = [
    "FAMILIES",
    "family_points",
    "ccvt_points",
    "icosahedral_points",
    "coulomb_points",
    "coulomb_energy",
    "logdet",
    "maximize_logdet",
    "select_ccvt",
    "minimize_lebesgue",
    "maxdet_directory",
    "load_maxdet",
    "available_maxdet_degrees",
    "PolishResult",
]

#: Family names accepted by :func:`family_points`.
FAMILIES = ("ccvt", "ccvt_selected", "ccvt_maxdet", "ccvt_lebesgue", "random", "fibonacci",
            "icosahedral", "coulomb", "maxdet", "maxdet_file")


# --------------------------------------------------------------------------- helpers
def _normalize_rows(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = np.sqrt(np.einsum("ij,ij->i", y, y))
    return y / r[:, None], r


def _pullback(x: np.ndarray, r: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Gradient w.r.t. y of f(y / |y|) given the gradient g w.r.t. x = y / |y|."""
    return reject_normal(g, x) / r[:, None]


@dataclass
class PolishResult:
    """Outcome of a point-set optimisation (:func:`maximize_logdet`, :func:`minimize_lebesgue`).

    Attributes
    ----------
    points : (k, 3) ndarray
        Final points (unit vectors).
    value : float
        Final objective (log det G, or the refined Lebesgue constant).
    start_value : float
        The objective at the start.
    iterations : int
    seconds : float
    message : str
    history : list of float
        Objective after every accepted step (where recorded).
    """

    points: np.ndarray
    value: float
    start_value: float
    iterations: int
    seconds: float
    message: str = ""
    history: list = field(default_factory=list)


# --------------------------------------------------------------------------- CCVT
def ccvt_points(k: int, rng, *, method: str = "auto", tol: float = 1e-4,
                max_evals: int = 3000, start=None):
    """A uniform-density CCVT of ``k`` points on the unit sphere (the paper's point sets).

    Parameters
    ----------
    k : int
        Number of points, >= 4.
    rng : numpy.random.Generator or int
        Random generator or seed for the uniform random start.
    method : str, optional
        A registered optimizer name (:data:`sphcvt.optimize.METHODS`), or "auto": "lbfgs" if it
        is available, else "lloyd".
    tol : float, optional
        Tolerance on the rms centroidal residual ``r_rms`` (dimensionless).
    max_evals : int, optional
        Cap on Voronoi evaluations.
    start : (k, 3) array_like, optional
        Starting points instead of a random start.

    Returns
    -------
    sphcvt.optimize.CCVTResult
        ``.points`` are the generators.
    """
    from ..optimize import StopRule, get_method

    k = positive_int(k, name="k", minimum=4)
    rng = as_generator(rng)
    z0 = uniform_random(k, rng) if start is None else unit_points(start, name="start")
    func = get_method("lbfgs" if method == "auto" else method)
    return func(z0, None, stop=StopRule(tol=tol, max_evals=max_evals), rng=rng)


def icosahedral_points(k: int) -> np.ndarray | None:
    """The bisected icosahedron with ``k`` vertices, or ``None`` if ``k != 10 * 4^L + 2``."""
    k = positive_int(k, name="k")
    level = icosahedral_level(k)
    return None if level is None else icosahedral(level)


# --------------------------------------------------------------------------- Coulomb
def coulomb_energy(points) -> float:
    """The Coulomb (Riesz s = 1) energy ``Σ_{i<j} 1 / |x_i - x_j|`` of unit vectors."""
    x = unit_points(points)
    d = np.sqrt(np.maximum(2.0 - 2.0 * (x @ x.T), 0.0))
    iu = np.triu_indices(len(x), 1)
    return float((1.0 / d[iu]).sum())


def _coulomb_fg(yflat: np.ndarray, k: int):
    x, r = _normalize_rows(yflat.reshape(k, 3))
    diff = x[:, None, :] - x[None, :, :]
    d2 = np.einsum("ijc,ijc->ij", diff, diff)
    np.fill_diagonal(d2, 1.0)
    inv = 1.0 / np.sqrt(d2)
    np.fill_diagonal(inv, 0.0)
    e = 0.5 * inv.sum()
    inv3 = inv ** 3
    g = -np.einsum("ij,ijc->ic", inv3, diff)
    return e, _pullback(x, r, g).ravel()


def coulomb_points(k: int, rng, *, max_iter: int = 2000, start=None) -> np.ndarray:
    """Minimum Coulomb energy points: ``Σ_{i<j} 1/|x_i - x_j|`` minimised by L-BFGS.

    Parameters
    ----------
    k : int
        Number of points >= 2.
    rng : numpy.random.Generator or int
        Seed of the uniform random start.
    max_iter : int
        L-BFGS iteration cap.
    start : (k, 3) array_like, optional
        Starting points.

    Returns
    -------
    (k, 3) ndarray
        A local minimiser (unit vectors).  Memory O(k^2).
    """
    k = positive_int(k, name="k", minimum=2)
    max_iter = positive_int(max_iter, name="max_iter")
    y0 = uniform_random(k, rng) if start is None else unit_points(start, name="start")
    with blas_threads(k):
        res = minimize(_coulomb_fg, y0.ravel(), args=(k,), jac=True, method="L-BFGS-B",
                       options={"maxiter": max_iter, "gtol": 1e-10, "ftol": 1e-15})
    return _normalize_rows(res.x.reshape(k, 3))[0]


# --------------------------------------------------------------------------- log det G
def logdet(points, degree: int) -> float:
    """``log det G`` of the Gram matrix (-inf if G is not numerically positive definite)."""
    x = unit_points(points)
    n = _degree(degree)
    g = jacobi_kernel(np.clip(x @ x.T, -1.0, 1.0), n)
    np.fill_diagonal(g, (n + 1) ** 2 / (4 * math.pi))
    try:
        c = sla.cholesky(g, lower=False, check_finite=False)
    except np.linalg.LinAlgError:
        return -math.inf
    return float(2.0 * np.log(np.diag(c)).sum())


def _shifted_cholesky(g: np.ndarray, scale: float) -> np.ndarray:
    """Upper Cholesky factor of G, or of ``G + δ I`` with the smallest δ in
    ``scale * (1e-12, 1e-10, ..., 1e-2)`` that makes it positive definite.

    Near-singular starts (e.g. random points at n >= 20, cond(G) ~ 1e13) then still give a
    finite objective whose gradient pushes the small eigenvalues up; for positive definite G
    nothing changes.
    """
    try:
        return sla.cholesky(g, lower=False, check_finite=False)
    except np.linalg.LinAlgError:
        pass
    for e in range(-12, 0, 2):
        try:
            return sla.cholesky(g + (scale * 10.0 ** e) * np.eye(len(g)), lower=False,
                                check_finite=False)
        except np.linalg.LinAlgError:
            continue
    return sla.cholesky(g + scale * np.eye(len(g)), lower=False, check_finite=False)


def _logdet_fg(yflat: np.ndarray, k: int, n: int):
    """(-log det G, -gradient) for L-BFGS; x = y / |y| (G shifted if not positive definite)."""
    x, r = _normalize_rows(yflat.reshape(k, 3))
    t = np.clip(x @ x.T, -1.0, 1.0)
    np.fill_diagonal(t, 1.0)
    g, dg = jacobi_kernel_derivatives(t, n, order=1)
    c = _shifted_cholesky(g, (n + 1) ** 2 / (4 * math.pi))
    ld = 2.0 * np.log(np.diag(c)).sum()
    ginv = sla.cho_solve((c, False), np.eye(k), check_finite=False)
    w = ginv * dg
    np.fill_diagonal(w, 0.0)
    grad = 2.0 * (w @ x)  # d logdet / dx_i = 2 Σ_j (G^{-1})_ij G'(x_i.x_j) x_j
    return -ld, -_pullback(x, r, grad).ravel()


def maximize_logdet(points, degree: int, *, max_iter: int = 500, gtol: float = 1e-8
                    ) -> PolishResult:
    """Locally maximise ``log det G`` over points on the sphere (L-BFGS), from ``points``.

    The global maximisers are Sloan & Womersley's extremal (maximum-determinant) points; from a
    CCVT start this gives a nearby local maximum.  For a global maximum every Lagrange function
    satisfies ``|ℓ_i| <= 1``, hence ``Λ <= k``; local maxima behave similarly in practice.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Starting points on the unit sphere, ``k = (n+1)^2``.
    degree : int
        n.
    max_iter : int
        L-BFGS iteration cap.
    gtol : float
        Projected-gradient tolerance.

    Returns
    -------
    PolishResult
        ``value`` is the final log det G.  Cost per iteration O(k^3) (Cholesky and inverse).
    """
    t0 = time.perf_counter()
    n = _degree(degree)
    x0 = unit_points(points)
    k = len(x0)
    if k != dimension(n):
        raise InputError(f"points must have (degree+1)^2 = {dimension(n)} rows, got {k}")
    max_iter = positive_int(max_iter, name="max_iter")
    with blas_threads(k):
        f0, _ = _logdet_fg(x0.ravel(), k, n)
        res = minimize(_logdet_fg, x0.ravel(), args=(k, n), jac=True, method="L-BFGS-B",
                       options={"maxiter": max_iter, "gtol": gtol, "ftol": 1e-15, "maxcor": 20})
    x = _normalize_rows(res.x.reshape(k, 3))[0]
    return PolishResult(points=x, value=float(-res.fun), start_value=float(-f0),
                        iterations=int(res.nit), seconds=time.perf_counter() - t0,
                        message=str(res.message))


# --------------------------------------------------------------------------- Lebesgue
def _lebesgue_peaks_fg(yflat: np.ndarray, k: int, n: int, z: np.ndarray, p: float,
                       scale: float):
    """Smoothed max ``(Σ_s (λ(z_s)/scale)^p)^(1/p) * scale`` over fixed points z and its gradient.

    With L = G^{-1} K (K_is = G_n(x_i . z_s)), W = φ'(λ) sign(L), B = G^{-1} W, C = B L^T:
    ``dF/dx_i = Σ_s B_is K'_is z_s - Σ_j G'(x_i . x_j) (C_ij + C_ji) x_j``.
    """
    x, r = _normalize_rows(yflat.reshape(k, 3))
    t = np.clip(x @ x.T, -1.0, 1.0)
    np.fill_diagonal(t, 1.0)
    g, dg = jacobi_kernel_derivatives(t, n, order=1)
    try:
        c = sla.cho_factor(g, lower=False, check_finite=False)
    except np.linalg.LinAlgError:
        return 1e300, np.zeros_like(yflat)
    kz, dkz = jacobi_kernel_derivatives(x @ z.T, n, order=1)
    lag = sla.cho_solve(c, kz, check_finite=False)
    lam = np.abs(lag).sum(axis=0) / scale
    lam_max = lam.max()
    q = (lam / lam_max) ** p
    sq = q.sum()
    f = lam_max * sq ** (1.0 / p)
    phi1 = sq ** (1.0 / p - 1.0) * (lam / lam_max) ** (p - 1.0)  # dF/dλ_s (λ scaled)
    wmat = np.sign(lag) * phi1[None, :]
    b = sla.cho_solve(c, wmat, check_finite=False)
    grad = (b * dkz) @ z
    cm = b @ lag.T
    cm = cm + cm.T
    cm *= dg
    np.fill_diagonal(cm, 0.0)
    grad -= cm @ x
    return f * scale, _pullback(x, r, grad * 1.0).ravel()


def _peaks(ip: Interpolator, y: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray, float]:
    lam = ip.lebesgue_function(y)
    cand = _candidates(y, lam, count)
    spacing = float(np.sqrt(4.0 * np.pi / len(y)))
    z, lz, _ = _refine(ip, y[cand], lam[cand], step0=max(spacing, 0.05 / (ip.degree + 1)),
                       max_iter=30, xtol=1e-8)
    return z, lz, float(lam.max())


def minimize_lebesgue(points, degree: int, *, samples: int | None = None, peaks: int = 64,
                      outer: int = 20, inner: int = 15, p: float = 32.0,
                      max_move: float = 0.1, rng=0, verbose: bool = False) -> PolishResult:
    """Locally minimise the Lebesgue constant of ``points`` (k = (n+1)^2 nodes on the sphere).

    Each outer iteration samples λ (``samples`` points on a randomly rotated Fibonacci spiral),
    refines its ``peaks`` largest local maxima (Newton ascent), then takes at most ``inner``
    L-BFGS steps on the smoothed maximum ``(Σ_s λ(z_s)^p)^(1/p)`` of λ over those peak
    locations (fixed during the inner solve -- the peaks of λ are stationary points, so to first
    order their values change only through the nodes).  Nodes move by at most ``max_move``
    times the mean spacing ``sqrt(4π/k)`` per outer iteration; a step is kept only if the
    sampled-and-refined Lebesgue constant decreases, else the move limit is halved.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Start (e.g. a CCVT, or a CCVT after :func:`maximize_logdet`).
    degree : int
        n.
    samples : int, optional
        Sample points per outer iteration (default ``max(4000, 12 k)``).
    peaks : int
        Local maxima of λ tracked.
    outer, inner : int
        Iteration caps.
    p : float
        Exponent of the smoothed maximum.
    max_move : float
        Initial move limit, in units of the mean point spacing.
    rng : numpy.random.Generator or int
        Seed of the random rotations of the sample spiral.
    verbose : bool
        Print progress.

    Returns
    -------
    PolishResult
        ``value`` is the final Lebesgue constant estimated on the last sample set (refined).
        Check it with :func:`sphcvt.interp.lebesgue.lebesgue_constant` (40,000 samples).
    """
    n = _degree(degree)
    x = unit_points(points)
    k = len(x)
    if k != dimension(n):
        raise InputError(f"points must have (degree+1)^2 = {dimension(n)} rows, got {k}")
    rng = as_generator(rng)
    peaks = positive_int(peaks, name="peaks")
    outer = positive_int(outer, name="outer")
    inner = positive_int(inner, name="inner")
    m = positive_int(samples, name="samples") if samples is not None else max(4000, 12 * k)
    with blas_threads(k):
        return _minimize_lebesgue(x, n, m, peaks, outer, inner, float(p), float(max_move), rng,
                                  verbose)


def _minimize_lebesgue(x, n, m, peaks, outer, inner, p, max_move, rng, verbose):
    t0 = time.perf_counter()
    k = len(x)
    base = fibonacci(m)
    spacing = math.sqrt(4 * math.pi / k)

    def rotated():
        q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
        return base @ q

    y = rotated()
    ip = Interpolator(x, n, cond_warn=math.inf)
    z, lz, _ = _peaks(ip, y, peaks)
    best = float(lz.max())
    start_value = best
    history = [best]
    move = max_move
    it = 0
    for it in range(1, outer + 1):
        scale = best
        x0 = x.copy()

        def clipped_fg(yflat, z=z, scale=scale):
            return _lebesgue_peaks_fg(yflat, k, n, z, p, scale)

        res = minimize(clipped_fg, x.ravel(), jac=True, method="L-BFGS-B",
                       options={"maxiter": inner, "gtol": 1e-12, "ftol": 1e-14})
        xn = _normalize_rows(res.x.reshape(k, 3))[0]
        # trust region: limit the largest displacement
        disp = np.arccos(np.clip(np.einsum("ij,ij->i", xn, x0), -1.0, 1.0))
        lim = move * spacing
        if disp.max() > lim:
            s = lim / disp.max()
            xn = _normalize_rows(x0 + s * (xn - x0))[0]
        try:
            ipn = Interpolator(xn, n, cond_warn=math.inf)
        except InputError:
            move *= 0.5
            continue
        y = rotated()
        zn, lzn, _ = _peaks(ipn, y, peaks)
        val = float(lzn.max())
        if verbose:  # pragma: no cover
            print(f"  outer {it}: Λ {best:.4f} -> {val:.4f} (move {move:.3g})", flush=True)
        if val < best:
            x, ip, z, best = xn, ipn, zn, val
            history.append(val)
            move = min(2.0 * move, max_move * 4)
        else:
            # keep the old nodes; track the new peaks too (the step exposed them)
            z = np.concatenate([z, zn])[-4 * peaks:]
            move *= 0.5
            if move < 1e-3:
                break
    return PolishResult(points=x, value=best, start_value=start_value, iterations=it,
                        seconds=time.perf_counter() - t0, message="", history=history)


# --------------------------------------------------------------------------- selection
def select_ccvt(degree: int, rng, *, starts: int = 4, criterion: str = "lebesgue",
                samples: int = 10_000, method: str = "auto", tol: float = 1e-4,
                mapper=None) -> tuple[np.ndarray, dict]:
    """Multi-start CCVT: keep the best of ``starts`` CCVTs by the sampled Λ or by cond(G).

    Parameters
    ----------
    degree : int
        n (k = (n+1)^2).
    rng : numpy.random.Generator or int
        Seed; each start uses an independent child generator.
    starts : int
        Number of CCVTs computed.
    criterion : {"lebesgue", "cond"}
        Selection criterion (smaller is better).
    samples : int
        Sample points for the Lebesgue criterion (no refinement).
    method, tol
        Passed to :func:`ccvt_points`.
    mapper : callable, optional
        ``mapper(func, items) -> list`` (e.g. :func:`sphcvt.distributed.client_mapper` of a
        Dask client): the starts' CCVTs are computed as one task each; the selection is the
        same as the serial one (each start has its own child generator).

    Returns
    -------
    points : (k, 3) ndarray
    info : dict
        ``values`` (criterion of each start), ``chosen`` (index).
    """
    import warnings

    from ..errors import IllConditionedWarning

    n = _degree(degree)
    starts = positive_int(starts, name="starts")
    if criterion not in ("lebesgue", "cond"):
        raise InputError(f"criterion must be 'lebesgue' or 'cond', got {criterion!r}")
    rng = as_generator(rng)
    k = dimension(n)
    best, values = None, []
    children = rng.spawn(starts)
    if mapper is None:
        sets = (ccvt_points(k, child, method=method, tol=tol).points for child in children)
    else:
        sets = mapper(_ccvt_start, [(k, child, method, tol) for child in children])
    for pts in sets:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            ip = Interpolator(pts, n)
            if criterion == "cond":
                v = ip.cond
            else:
                v = lebesgue_constant(pts, n, samples=samples, refine=False,
                                      interpolator=ip).sampled
        values.append(float(v))
        if best is None or v < best[0]:
            best = (v, pts)
    return best[1], {"values": values, "chosen": int(np.argmin(values)), "criterion": criterion}


def _ccvt_start(item) -> np.ndarray:
    """One start of :func:`select_ccvt` (a task of its ``mapper``)."""
    k, rng, method, tol = item
    return ccvt_points(k, rng, method=method, tol=tol).points


# --------------------------------------------------------------------------- maxdet files
def maxdet_directory() -> Path:
    """The folder of Womersley's maximum-determinant files shipped with the package
    (``sphcvt/data/maxdet``, see its README for source and licence)."""
    return Path(__file__).resolve().parents[1] / "data" / "maxdet"


def _maxdet_file(directory: Path, n: int) -> Path | None:
    k = dimension(n)
    for name in (f"md_n{n:02d}_k{k:05d}.txt.gz", f"md_n{n:02d}_k{k:05d}.txt"):
        if (directory / name).exists():
            return directory / name
    return None


def available_maxdet_degrees(directory=None) -> list[int]:
    """Degrees n for which a maximum-determinant file exists."""
    d = Path(directory) if directory is not None else maxdet_directory()
    if not d.is_dir():
        return []
    out = set()
    for f in d.glob("md_n*_k*.txt*"):
        try:
            out.add(int(f.name[4:6]))
        except ValueError:
            continue
    return sorted(out)


def load_maxdet(degree: int, *, directory=None) -> tuple[np.ndarray, np.ndarray]:
    """Womersley's maximum-determinant points for degree n and their stored weights.

    Parameters
    ----------
    degree : int
        n in 1..40.
    directory : path, optional
        Folder of the ``md_nNN_kKKKKK.txt[.gz]`` files (default: the shipped ones,
        :func:`maxdet_directory`).

    Returns
    -------
    points : (k, 3) ndarray
        Unit vectors (re-normalised), k = (n+1)^2.
    weights : (k,) ndarray
        The stored interpolatory weights (sum 4π).

    Raises
    ------
    FileNotFoundError
        If the file is not there.
    """
    n = positive_int(degree, name="degree")
    d = Path(directory) if directory is not None else maxdet_directory()
    k = dimension(n)
    path = _maxdet_file(d, n)
    if path is None:
        raise FileNotFoundError(f"no maximum-determinant file for degree {n} in {str(d)!r} "
                                f"(degrees available: 1..40)")
    arr = np.loadtxt(path, ndmin=2)
    if arr.shape != (k, 4):
        raise InputError(f"{path} must hold a ({k}, 4) table, got {arr.shape}")
    pts = arr[:, :3] / np.linalg.norm(arr[:, :3], axis=1)[:, None]
    return pts, arr[:, 3].copy()


# --------------------------------------------------------------------------- registry
def family_points(family: str, degree: int, rng=0, *, method: str = "auto",
                  ccvt: np.ndarray | None = None, **options) -> np.ndarray | None:
    """``(n+1)^2`` points of a family (see the module notes), or None where it has no such set.

    Parameters
    ----------
    family : str
        One of :data:`FAMILIES`.
    degree : int
        n >= 1.
    rng : numpy.random.Generator or int
        Seed for the random families and starts.
    method : str
        CVT optimizer for the CCVT families.
    ccvt : (k, 3) ndarray, optional
        A CCVT to start the ``ccvt_maxdet`` / ``ccvt_lebesgue`` polishing from (else one is
        computed with ``rng``).
    **options
        Passed to the family's function (e.g. ``starts`` for ``ccvt_selected``).
    """
    if family not in FAMILIES:
        raise InputError(f"family must be one of {FAMILIES}, got {family!r}")
    n = positive_int(degree, name="degree")
    k = dimension(n)
    rng = as_generator(rng)
    if family == "ccvt":
        return ccvt_points(k, rng, method=method, **options).points
    if family == "random":
        return uniform_random(k, rng)
    if family == "fibonacci":
        return fibonacci(k)
    if family == "icosahedral":
        return icosahedral_points(k)
    if family == "coulomb":
        return coulomb_points(k, rng, **options)
    if family == "maxdet":
        return maximize_logdet(uniform_random(k, rng), n, **options).points
    if family == "maxdet_file":
        try:
            return load_maxdet(n)[0]
        except FileNotFoundError:
            return None
    if family == "ccvt_selected":
        return select_ccvt(n, rng, method=method, **options)[0]
    start = ccvt if ccvt is not None else ccvt_points(k, rng, method=method).points
    polished = maximize_logdet(start, n).points
    if family == "ccvt_maxdet":
        return polished
    return minimize_lebesgue(polished, n, rng=rng, **options).points
