"""The graph-Laplacian preconditioner of Hateley, Wei & Chen (2015, eq. 8) on the sphere.

For a Voronoi edge ``e_ij`` with end points ``v, v'`` let ``τ_ij`` be the fan triangle
``(z_i, v, v')`` of cell i and ``τ_ji = (z_j, v', v)`` that of cell j (their union is the kite
``z_i v z_j v'``).  The graph Laplacian is ::

    a_ij = -∫_{τ_ij ∪ τ_ji} ρ dA  (i ~ j),     a_ii = Σ_j |a_ij|,     0 otherwise,

symmetric and diagonally dominant (for a hexagonal cell ``a_ii ≈ 2 m_i``, the diagonal of the
Hessian).  The sphere has no boundary, so ``A 1 = 0``: constant fields are in its kernel.  The
preconditioner acts on each Cartesian component of a tangent field and is made definite by a
small relative shift, ``A_σ = A + σ diag(A)`` with ``σ = shift * mean cell area / R^2`` (the
smallest non-zero eigenvalue of A relative to its diagonal scales like the cell area), then the
result is projected to the tangent planes: ``x = P A_σ^{-1} P g``.  This is symmetric positive
definite on the tangent space, whatever the accuracy of the inner solve, as long as the solve is
a fixed symmetric positive definite operator (an exact factorisation or a fixed number of
symmetric AMG V-cycles).

Solvers: ``"amg"`` -- pyamg smoothed aggregation, ``cycles`` symmetric V-cycles (default when
pyamg is installed; linear cost); ``"splu"`` -- scipy's sparse LU (SuperLU, exact; fine up to a
few 10^5 cells); ``"jacobi"`` -- ``diag(A_σ)^{-1}``, a baseline.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit

from .._validate import positive_float, positive_int
from ..errors import InputError

__all__ = ["graph_laplacian", "LaplacianPreconditioner", "HessianPreconditioner", "SOLVERS",
           "default_solver", "VCycle3", "modified_cholesky"]

SOLVERS = ("amg", "splu", "jacobi")


def default_solver() -> str:
    """``"amg"`` when pyamg is importable, else ``"splu"``."""
    try:
        import pyamg  # noqa: F401
    except ImportError:  # pragma: no cover - pyamg is an optional dependency
        return "splu"
    return "amg"


@njit(cache=True)
def _gs(indptr, indices, data, x, b, forward):  # pragma: no cover - compiled
    """One Gauss-Seidel sweep on every column of x (n, k) for A x = b (CSR A)."""
    n = x.shape[0]
    k = x.shape[1]
    acc = np.empty(k)
    for step in range(n):
        i = step if forward else n - 1 - step
        diag = 0.0
        for c in range(k):
            acc[c] = b[i, c]
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            if j == i:
                diag += data[p]
            else:
                a = data[p]
                for c in range(k):
                    acc[c] -= a * x[j, c]
        if diag != 0.0:
            for c in range(k):
                x[i, c] = acc[c] / diag


@njit(cache=True)
def _residual(indptr, indices, data, x, b):  # pragma: no cover - compiled
    n, k = x.shape
    r = np.empty((n, k))
    for i in range(n):
        for c in range(k):
            r[i, c] = b[i, c]
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            a = data[p]
            for c in range(k):
                r[i, c] -= a * x[j, c]
    return r


@njit(cache=True)
def _matmul(indptr, indices, data, x, m):  # pragma: no cover - compiled
    k = x.shape[1]
    out = np.zeros((m, k))
    for i in range(m):
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            a = data[p]
            for c in range(k):
                out[i, c] += a * x[j, c]
    return out


class VCycle3:
    """One symmetric V-cycle of a pyamg hierarchy applied to several right-hand sides at once.

    pyamg cycles one vector at a time; the preconditioner needs three (the Cartesian
    components of a tangent field).  This compiled cycle visits each matrix once per sweep for
    all columns (symmetric Gauss-Seidel pre- and post-smoothing, ``R = P^T``, exact coarse
    solve), so it is a fixed symmetric positive definite operator, like pyamg's.
    """

    def __init__(self, ml) -> None:
        from scipy.sparse.linalg import splu

        self.levels = []
        for lev in ml.levels[:-1]:
            A = sp.csr_matrix(lev.A)
            P = sp.csr_matrix(lev.P)
            R = sp.csr_matrix(P.T)
            self.levels.append(tuple((M.indptr.astype(np.int64), M.indices.astype(np.int64),
                                      M.data.astype(np.float64), M.shape[0])
                                     for M in (A, P, R)))
        self._coarse = splu(sp.csc_matrix(ml.levels[-1].A))

    def __call__(self, b: np.ndarray) -> np.ndarray:
        return self._cycle(0, np.ascontiguousarray(b, dtype=np.float64))

    def _cycle(self, lvl: int, b: np.ndarray) -> np.ndarray:
        if lvl == len(self.levels):
            return self._coarse.solve(b)
        (ai, aj, ad, n), (pi, pj, pd, _), (ri, rj, rd, nc) = self.levels[lvl]
        x = np.zeros_like(b)
        _gs(ai, aj, ad, x, b, True)
        _gs(ai, aj, ad, x, b, False)
        r = _residual(ai, aj, ad, x, b)
        xc = self._cycle(lvl + 1, _matmul(ri, rj, rd, r, nc))
        x += _matmul(pi, pj, pd, xc, n)
        _gs(ai, aj, ad, x, b, True)
        _gs(ai, aj, ad, x, b, False)
        return x


def graph_laplacian(edges: np.ndarray, kite_mass: np.ndarray, n: int) -> sp.csr_matrix:
    """The graph Laplacian ``A`` of eq. (8) as an (n, n) CSR matrix.

    Parameters
    ----------
    edges : (ne, 2) array_like of int
        Pairs of adjacent cells (each Voronoi edge once).
    kite_mass : (ne,) array_like of float
        ``∫_{τ_ij ∪ τ_ji} ρ dA`` for each edge (mass units: R^2 times density).
    n : int
        Number of cells.

    Returns
    -------
    scipy.sparse.csr_matrix
        Symmetric, zero row sums, non-positive off-diagonal entries.
    """
    n = positive_int(n, name="n")
    edges = np.asarray(edges)
    w = np.asarray(kite_mass, dtype=float)
    if edges.ndim != 2 or edges.shape[1] != 2:
        raise InputError(f"edges must have shape (ne, 2), got {edges.shape}")
    if w.shape != (len(edges),):
        raise InputError(f"kite_mass must have shape ({len(edges)},), got {w.shape}")
    if not np.isfinite(w).all():
        raise InputError("kite_mass contains NaN or inf")
    if len(edges) and (edges.min() < 0 or edges.max() >= n):
        raise InputError(f"edges must index cells 0..{n - 1}")
    i = edges[:, 0].astype(np.int64)
    j = edges[:, 1].astype(np.int64)
    w = np.abs(w)
    diag = np.bincount(i, weights=w, minlength=n) + np.bincount(j, weights=w, minlength=n)
    rows = np.concatenate([i, j, np.arange(n)])
    cols = np.concatenate([j, i, np.arange(n)])
    vals = np.concatenate([-w, -w, diag])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


class LaplacianPreconditioner:
    """``g -> P A_σ^{-1} P g`` for tangent fields g on the sphere (see the module notes).

    Parameters
    ----------
    edges, kite_mass :
        As for :func:`graph_laplacian`; an evaluation's ``edges`` and ``kite_mass``.
    n : int
        Number of cells.
    areas_mean : float
        Mean cell area (unit^2); sets the shift with ``radius``.
    radius : float
        Sphere radius.
    shift : float
        Relative shift factor (σ = shift * areas_mean / R^2).
    solver : {"amg", "splu", "jacobi"}, optional
        Inner solver (default :func:`default_solver`).
    cycles : int
        AMG V-cycles per application.

    Attributes
    ----------
    matrix : scipy.sparse.csr_matrix
        The shifted Laplacian ``A_σ``.
    setup_seconds : float
        Time spent building the solver.
    """

    def __init__(self, edges, kite_mass, n: int, *, areas_mean: float, radius: float = 1.0,
                 shift: float = 1.0, solver: str | None = None, cycles: int = 1) -> None:
        import time

        t0 = time.perf_counter()
        radius = positive_float(radius, name="radius")
        shift = positive_float(shift, name="shift")
        areas_mean = positive_float(areas_mean, name="areas_mean")
        self.cycles = positive_int(cycles, name="cycles")
        solver = default_solver() if solver is None else solver
        if solver not in SOLVERS:
            raise InputError(f"solver must be one of {SOLVERS}, got {solver!r}")
        self.solver = solver
        A = graph_laplacian(edges, kite_mass, n)
        self.sigma = shift * areas_mean / radius**2
        d = A.diagonal()
        if not (d > 0).all():
            raise InputError("the graph Laplacian has a zero row (a cell of zero mass)")
        self.matrix = (A + sp.diags(self.sigma * d)).tocsr()
        self._diag = self.matrix.diagonal()
        if solver == "amg":
            import pyamg

            # 'local' Jacobi weighting: pyamg's default estimates a spectral radius from a
            # random vector (global RNG), which would make runs (and resumes) irreproducible
            ml = pyamg.smoothed_aggregation_solver(
                self.matrix, symmetry="symmetric", max_coarse=100, coarse_solver="splu",
                smooth=("jacobi", {"weighting": "local"}))
            self._ml = ml
            self._vcycle = VCycle3(ml)
        elif solver == "splu":
            from scipy.sparse.linalg import splu

            self._lu = splu(self.matrix.tocsc(), permc_spec="MMD_AT_PLUS_A")
        self.setup_seconds = time.perf_counter() - t0

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``A_σ^{-1} b`` column-wise for ``b`` of shape (n, 3) (approximate for AMG)."""
        if self.solver == "jacobi":
            return b / self._diag[:, None]
        if self.solver == "splu":
            return self._lu.solve(np.asarray(b, dtype=float))
        x = self._vcycle(b)
        for _ in range(self.cycles - 1):  # further V-cycles on the residual
            x = x + self._vcycle(b - self.matrix @ x)
        return x

    def apply(self, points: np.ndarray, g: np.ndarray) -> np.ndarray:
        """``P A_σ^{-1} P g``: the preconditioned tangent field at ``points``."""
        u = points / np.sqrt(np.einsum("ij,ij->i", points, points))[:, None]
        pg = g - np.einsum("ij,ij->i", g, u)[:, None] * u
        x = self.solve(pg)
        return x - np.einsum("ij,ij->i", x, u)[:, None] * u

    @classmethod
    def from_evaluation(cls, evaluation, **kwargs) -> "LaplacianPreconditioner":
        """Build from a :class:`~sphcvt.sphere.repair.FastEvaluation` (edges and kite masses)."""
        edges, kite = kite_data(evaluation)
        n = len(evaluation.points)
        return cls(edges, kite, n, areas_mean=float(np.mean(evaluation.areas)),
                   radius=evaluation.moments.radius, **kwargs)


def kite_data(evaluation) -> tuple[np.ndarray, np.ndarray]:
    """Edges and kite masses of an evaluation (computed from the diagram if it lacks them)."""
    kite = getattr(evaluation, "kite_mass", None)
    edges = getattr(evaluation, "edges", None)
    if kite is not None and edges is not None:
        return edges, kite
    # a core Evaluation: fan-triangle masses from the diagram, constant-density approximation
    from ..sphere.voronoi import spherical_triangle_area

    vor = evaluation.diagram
    R = vor.radius
    u = vor.points / R
    v = vor.unit_vertices
    e = vor.edge_cells
    a = v[vor.edge_vertices[:, 0]]
    b = v[vor.edge_vertices[:, 1]]
    fan = np.abs(spherical_triangle_area(u[e[:, 0]], a, b)) + np.abs(
        spherical_triangle_area(u[e[:, 1]], b, a))
    m = evaluation.moments.mass
    dens = np.where(vor.areas > 0, m / np.where(vor.areas > 0, vor.areas, 1.0), 0.0)
    return e, fan * R * R * 0.5 * (dens[e[:, 0]] + dens[e[:, 1]])


def modified_cholesky(K: sp.spmatrix, D: np.ndarray, *, tau: float, max_tries: int = 12):
    """Factor ``K + τ diag(D)`` for the smallest ``τ`` of ``tau, 10 tau, 100 tau, ...`` that
    makes it positive definite (Nocedal & Wright, Algorithm 3.3, "Cholesky with added
    multiple of the identity", with the diagonal scaling ``D``).

    The sparse factorisation is SuperLU's in symmetric mode (a symmetric fill-reducing
    ordering, diagonal pivots): ``Π A Π^T = L U`` with unit lower ``L``, so ``U = Δ L^T`` and,
    by Sylvester's law of inertia, A is positive definite exactly when ``diag(U) > 0``.

    Parameters
    ----------
    K : (m, m) sparse matrix
        Symmetric.
    D : (m,) array_like of float
        Positive scaling of the shift.
    tau : float
        First shift (> 0).
    max_tries : int
        Number of shifts tried.

    Returns
    -------
    (factor, tau)
        ``scipy.sparse.linalg.SuperLU`` of the shifted matrix and the shift used.
    """
    from scipy.sparse.linalg import splu

    tau = positive_float(tau, name="tau")
    D = np.asarray(D, dtype=float)
    if D.shape != (K.shape[0],) or not (D > 0).all():
        raise InputError(f"D must be {K.shape[0]} positive numbers")
    K = sp.csc_matrix(K)
    for _ in range(positive_int(max_tries, name="max_tries")):
        A = (K + sp.diags(tau * D)).tocsc()
        try:
            lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True})
        except RuntimeError:  # exactly singular
            tau *= 10.0
            continue
        if np.array_equal(lu.perm_r, lu.perm_c) and (lu.U.diagonal() > 0).all():
            return lu, tau
        tau *= 10.0
    raise InputError(f"no positive definite shift found up to tau = {tau:.3e}")


class HessianPreconditioner:
    """``g -> P (H + N + τ D)^{-1} P g`` with the exact Hessian H of the energy.

    H (:func:`sphcvt.sphere.hessian.energy_hessian`) is symmetric on the tangent space, zero
    on the normals and indefinite away from a minimum; ``N = Σ_i 2 m_i z_i z_i^T`` fills the
    normal directions and the smallest ``τ = shift × mean cell area / R^2 × 10^k`` that makes
    the sum definite is found by :func:`modified_cholesky` (``D = 2 m_i`` per component; at a
    CVT only the three rotations are singular, and the gradient never has a component along
    them).

    Parameters
    ----------
    hessian : (3n, 3n) sparse matrix
        The Hessian at ``points``.
    points : (n, 3) array_like of float
        Generators.
    mass : (n,) array_like of float
        Cell masses.
    areas_mean : float
        Mean cell area (unit^2).
    radius : float
        Sphere radius.
    shift : float
        Relative first shift.

    Attributes
    ----------
    tau : float
        The shift used.
    setup_seconds : float
    """

    def __init__(self, hessian, points, mass, *, areas_mean: float, radius: float = 1.0,
                 shift: float = 1.0) -> None:
        import time

        t0 = time.perf_counter()
        radius = positive_float(radius, name="radius")
        shift = positive_float(shift, name="shift")
        areas_mean = positive_float(areas_mean, name="areas_mean")
        z = np.asarray(points, dtype=float)
        u = z / np.linalg.norm(z, axis=1)[:, None]
        m = np.asarray(mass, dtype=float)
        n = len(z)
        if hessian.shape != (3 * n, 3 * n):
            raise InputError(f"hessian must have shape ({3 * n}, {3 * n}), got {hessian.shape}")
        if not (m > 0).all():
            raise InputError("every cell needs a positive mass")
        blocks = (2.0 * m)[:, None, None] * (u[:, :, None] * u[:, None, :])
        N = _block_diag(blocks)
        D = np.repeat(2.0 * m, 3)
        self.factor, self.tau = modified_cholesky(sp.csr_matrix(hessian) + N, D,
                                                  tau=shift * areas_mean / radius**2)
        self.setup_seconds = time.perf_counter() - t0

    def apply(self, points: np.ndarray, g: np.ndarray) -> np.ndarray:
        """The preconditioned tangent field at ``points``."""
        u = points / np.sqrt(np.einsum("ij,ij->i", points, points))[:, None]
        pg = g - np.einsum("ij,ij->i", g, u)[:, None] * u
        x = self.factor.solve(np.ascontiguousarray(pg).reshape(-1)).reshape(-1, 3)
        return x - np.einsum("ij,ij->i", x, u)[:, None] * u


def _block_diag(blocks: np.ndarray) -> sp.csr_matrix:
    """Block-diagonal CSR matrix of (n, 3, 3) blocks."""
    n = len(blocks)
    return sp.bsr_matrix((blocks, np.arange(n), np.arange(n + 1)), shape=(3 * n, 3 * n)).tocsr()
