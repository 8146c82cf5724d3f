"""The graph-Laplacian preconditioner of Hateley, Wei & Chen (2015, eq. 8) on any surface.

For a Voronoi edge ``e_ij`` with end points ``v, v'`` let ``τ_ij`` be the fan triangle
``(z_i, v, v')`` of cell i and ``τ_ji = (z_j, v', v)`` that of cell j (their union is the kite
``z_i v z_j v'``).  The graph Laplacian is ::

    a_ij = -∫_{τ_ij ∪ τ_ji} ρ dA  (i ~ j),     a_ii = Σ_j |a_ij|,     0 otherwise,

symmetric and diagonally dominant (for a hexagonal cell ``a_ii ≈ 2 m_i``, the diagonal of the
Hessian).  Its rows sum to zero, so ``A 1 = 0``: constant fields are in its kernel.  The
preconditioner acts on each Cartesian component of a tangent field and is made definite by a
small relative shift, ``A_σ = A + σ diag(A)`` with ``σ = shift * mean cell area / L^2`` (L the
surface's length scale, the radius on the sphere: the smallest non-zero eigenvalue of A
relative to its diagonal scales like the cell area), then the result is projected to the
tangent planes: ``x = P A_σ^{-1} P g`` (P the surface's tangent projection; the identity in
the plane).  On a surface with a boundary eq. (8) adds twice the mass of each cell's fan
triangles against the boundary to its diagonal (the reflection of Hateley et al.'s Fig. 2),
which keeps ``a_ii`` near the Hessian's ``2 m_i`` for boundary cells too and makes A
definite, so no shift is added there (σ = 0, as Hateley et al. factor it).  This is symmetric
positive
definite on the tangent space, whatever the accuracy of the inner solve, as long as the solve is
a fixed symmetric positive definite operator (an exact factorisation or a fixed number of
symmetric AMG V-cycles).

Solvers: ``"amg"`` -- pyamg smoothed aggregation, ``cycles`` symmetric V-cycles (default when
pyamg is installed; linear cost); ``"splu"`` -- scipy's sparse LU (SuperLU, exact; fine up to a
few 10^5 cells); ``"ic0"`` -- the zero-fill incomplete Cholesky factorisation ``L L^T`` of
``A_σ`` in the cells' natural order (MATLAB's ``ichol`` default, the "ICF" Hateley et al.
report their PNLCG and PLBFGS rows with; against one AMG V-cycle it changes their Tables 3-5's
PNLCG counts by -29 % to +11 %, ``validation/hateley_tables.py``); ``"jacobi"`` --
``diag(A_σ)^{-1}``, a baseline.  IC(0) exists for a symmetric M-matrix that is strictly
diagonally dominant (Meijerink & van der Vorst 1977), as ``A_σ`` is after the shift; on a
surface with a boundary σ = 0 only where every connected group of cells touches the boundary
(a group that does not would make A singular: then the closed surface's shift is used); a
factorisation that still fails falls back to the diagonal.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit

from .._threads import parts_here, run_parts, run_ranges
from .._validate import positive_float, positive_int
from ..errors import InputError

__all__ = ["graph_laplacian", "LaplacianPreconditioner", "HessianPreconditioner", "SOLVERS",
           "default_solver", "VCycle3", "incomplete_cholesky", "ic0_solve", "modified_cholesky",
           "PreconditionerCache", "KINDS"]

SOLVERS = ("amg", "splu", "jacobi", "ic0")


def default_solver() -> str:
    """``"amg"`` when pyamg is importable, else ``"splu"``."""
    try:
        import pyamg  # noqa: F401
    except ImportError:  # pragma: no cover - pyamg is an optional dependency
        return "splu"
    return "amg"


@njit(cache=True)
def _ic0_factor(indptr, indices, data):  # pragma: no cover - compiled
    """IC(0) in place: ``data`` holds the lower triangle of a symmetric matrix in CSC layout
    (row indices sorted, the diagonal first in each column) and becomes L with ``A ≈ L L^T``
    on A's own pattern.  Returns False at a non-positive pivot."""
    n = indptr.shape[0] - 1
    for k in range(n):
        p0 = indptr[k]
        d = data[p0]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        data[p0] = d
        for p in range(p0 + 1, indptr[k + 1]):
            data[p] /= d
        for pj in range(p0 + 1, indptr[k + 1]):  # column j > k: a_ij -= l_ik l_jk, i >= j
            j = indices[pj]
            ljk = data[pj]
            q = indptr[j]
            end = indptr[j + 1]
            for pi in range(pj, indptr[k + 1]):
                i = indices[pi]
                while q < end and indices[q] < i:
                    q += 1
                if q < end and indices[q] == i:
                    data[q] -= data[pi] * ljk
    return True


@njit(cache=True)
def _ic0_solve(indptr, indices, data, b):  # pragma: no cover - compiled
    """``(L L^T)^{-1} b`` for every column of b (n, k), L from :func:`_ic0_factor`."""
    n = indptr.shape[0] - 1
    x = b.copy()
    k = x.shape[1]
    for j in range(n):  # L y = b, by columns of L
        p0 = indptr[j]
        for c in range(k):
            x[j, c] /= data[p0]
        for p in range(p0 + 1, indptr[j + 1]):
            i = indices[p]
            for c in range(k):
                x[i, c] -= data[p] * x[j, c]
    for j in range(n - 1, -1, -1):  # L^T x = y
        p0 = indptr[j]
        for p in range(p0 + 1, indptr[j + 1]):
            i = indices[p]
            for c in range(k):
                x[j, c] -= data[p] * x[i, c]
        for c in range(k):
            x[j, c] /= data[p0]
    return x


def incomplete_cholesky(A: sp.spmatrix):
    """Zero-fill incomplete Cholesky factor of a symmetric matrix, natural order.

    Parameters
    ----------
    A : (n, n) sparse matrix
        Symmetric with a positive diagonal (only its lower triangle is read).

    Returns
    -------
    indptr : (n + 1,) int64
    indices : (nnz,) int64
    data : (nnz,) float
        The lower-triangular factor L (``A ≈ L L^T``, L on A's lower pattern) in CSC layout,
        the diagonal first in each column, for :func:`ic0_solve`.

    Raises
    ------
    InputError
        If ``A`` is not square, lacks a stored diagonal entry, or meets a non-positive pivot
        (it is not positive definite enough for IC(0)).
    """
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise InputError(f"A must be a square matrix, got shape {A.shape}")
    L = sp.tril(sp.csc_matrix(A), format="csc")
    L.sum_duplicates()
    L.sort_indices()
    indptr = L.indptr.astype(np.int64)
    indices = L.indices.astype(np.int64)
    n = A.shape[0]
    nonempty = np.diff(indptr) > 0
    if not nonempty.all() or not np.array_equal(indices[indptr[:-1]], np.arange(n)):
        raise InputError("A must have every diagonal entry stored for incomplete Cholesky")
    data = L.data.astype(float)
    if not _ic0_factor(indptr, indices, data):
        raise InputError("A: incomplete Cholesky met a non-positive pivot")
    return indptr, indices, data


def ic0_solve(factor, b: np.ndarray) -> np.ndarray:
    """Apply the inverse of an incomplete Cholesky factorisation.

    Parameters
    ----------
    factor : tuple
        ``(indptr, indices, data)`` from :func:`incomplete_cholesky` for an (n, n) matrix.
    b : (n,) or (n, k) array_like of float
        Right-hand side(s).

    Returns
    -------
    (n,) or (n, k) float
        ``(L L^T)^{-1} b``, column by column.
    """
    b = np.asarray(b, dtype=float)
    n = len(factor[0]) - 1
    if b.ndim not in (1, 2) or b.shape[0] != n:
        raise InputError(f"b must have shape ({n},) or ({n}, k), got {b.shape}")
    x = _ic0_solve(*factor, np.ascontiguousarray(b.reshape(n, -1)))
    return x.reshape(b.shape)


@njit(cache=True)
def _gs_all(indptr, indices, data, x, b, forward):  # pragma: no cover - compiled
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


@njit(cache=True, nogil=True)
def _gs_column(indptr, indices, data, x, b, forward):  # pragma: no cover - compiled
    """:func:`_gs_all` of one column (contiguous ``x (n,)``, ``b (n,)``): the same
    arithmetic, so the same values.  For a thread per column only: one thread sweeping the
    three columns one by one reads the matrix three times (0.021 against 0.011 s a sweep at
    472k rows), so :func:`_gs_all` stays the sweep of a thread with several columns."""
    n = x.shape[0]
    for step in range(n):
        i = step if forward else n - 1 - step
        diag = 0.0
        acc = b[i]
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            if j == i:
                diag += data[p]
            else:
                acc -= data[p] * x[j]
        if diag != 0.0:
            x[i] = acc / diag


def _gs(indptr, indices, data, x, b, forward) -> None:
    """One Gauss-Seidel sweep on every column of x (n, k) for A x = b (CSR A); with a thread
    for every column, one column each (copied apart: columns of one array share cache lines).

    Fewer threads than columns sweep all columns in one thread: a thread with two columns
    reads the matrix twice, which costs more than one three-column sweep (the 60-15 km
    preconditioner, 471,618 rows, 2 threads: 94-98 ms a V-cycle against 106-109 ms with the
    columns split 2 + 1, the same values)."""
    k = x.shape[1]
    parts = parts_here() if x.shape[0] >= _PARALLEL_MIN_ROWS else 1
    if parts < k or k == 1:
        _gs_all(indptr, indices, data, x, b, forward)
        return
    xt = np.ascontiguousarray(x.T)
    bt = np.ascontiguousarray(b.T)

    def sweep(part: int, parts: int) -> None:
        _gs_column(indptr, indices, data, xt[part], bt[part], forward)

    run_parts(sweep, k)
    x[:] = xt.T


@njit(cache=True, nogil=True)
def _residual_rows(indptr, indices, data, x, b, r, lo, hi):  # pragma: no cover - compiled
    k = x.shape[1]
    for i in range(lo, hi):
        for c in range(k):
            r[i, c] = b[i, c]
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            a = data[p]
            for c in range(k):
                r[i, c] -= a * x[j, c]


def _residual(indptr, indices, data, x, b) -> np.ndarray:
    """``b - A x`` (CSR A), rows shared among the kernels' threads."""
    r = np.empty(x.shape)
    run_ranges(lambda lo, hi: _residual_rows(indptr, indices, data, x, b, r, lo, hi),
               x.shape[0], min_items=_PARALLEL_MIN_ROWS)
    return r


@njit(cache=True, nogil=True)
def _matmul_rows(indptr, indices, data, x, out, lo, hi):  # pragma: no cover - compiled
    k = x.shape[1]
    for i in range(lo, hi):
        for c in range(k):
            out[i, c] = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            a = data[p]
            for c in range(k):
                out[i, c] += a * x[j, c]


def _matmul(indptr, indices, data, x, m) -> np.ndarray:
    """``A x`` for a CSR A of ``m`` rows, rows shared among the kernels' threads."""
    out = np.empty((m, x.shape[1]))
    run_ranges(lambda lo, hi: _matmul_rows(indptr, indices, data, x, out, lo, hi), m,
               min_items=_PARALLEL_MIN_ROWS)
    return out


#: smoothing sweeps and products on fewer rows run in one thread
_PARALLEL_MIN_ROWS = 20000


def _index(a: np.ndarray) -> np.ndarray:
    """CSR index arrays as int32 where they fit (the compiled cycles take either)."""
    dtype = np.int32 if len(a) == 0 or a.max() < 2**31 - 1 else np.int64
    return np.ascontiguousarray(a, dtype=dtype)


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
            self.levels.append(tuple((_index(M.indptr), _index(M.indices),
                                      np.ascontiguousarray(M.data, dtype=np.float64), M.shape[0])
                                     for M in (A, P, R)))
        Ac = sp.csc_matrix(ml.levels[-1].A)
        try:
            self._coarse = splu(Ac).solve
        except RuntimeError:  # "Factor is exactly singular": kite masses spanning ~1e16
            # (generators 1e-9 apart) round the coarsest matrix to a singular one; its
            # pseudo-inverse (at most max_coarse rows; scipy's, eigenvalues below n eps of the
            # largest dropped) keeps the cycle symmetric semi-definite
            from scipy.linalg import pinvh

            self._coarse = pinvh(Ac.toarray()).__matmul__

    def __call__(self, b: np.ndarray) -> np.ndarray:
        return self._cycle(0, np.ascontiguousarray(b, dtype=np.float64))

    def _cycle(self, lvl: int, b: np.ndarray) -> np.ndarray:
        if lvl == len(self.levels):
            return self._coarse(b)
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


def _every_component_touches(edges: np.ndarray, n: int, marked: np.ndarray) -> bool:
    """Whether every connected component of the cell graph holds a ``marked`` cell (a cell
    against the boundary: then eq. (8)'s boundary term makes A definite there; a component
    without one has zero row sums, singular -- to rounding only, with non-unit weights, where
    IC(0) meets a pivot of 1e-8 instead of 0 and its solves blow up)."""
    if not marked.any():
        return False
    from scipy.sparse.csgraph import connected_components

    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    count, label = connected_components(g, directed=False)
    return bool(np.isin(np.arange(count), label[marked]).all())


@njit(cache=True)
def _laplacian_rows(edges, n):  # pragma: no cover - compiled
    """Entries per row of the graph Laplacian (the diagonal included) for ``edges``; all -1
    at the first loop (an edge from a cell to itself: the general assembly takes those)."""
    count = np.ones(n, dtype=np.int64)
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        if i == j:
            count[:] = -1
            return count
        count[i] += 1
        count[j] += 1
    return count


@njit(cache=True)
def _laplacian_fill(edges, w, extra, has_extra, indptr, indices, data,
                    diag_at):  # pragma: no cover - compiled
    """Fill the CSR arrays of ``diag(W 1 [+ extra]) - W`` in canonical order (columns sorted
    in each row, the diagonal in its place), the diagonal summed along each row in that
    order as ``W @ ones`` sums it; every row has an edge (the caller checks).  Returns False
    (arrays unusable) for a repeated edge or a weight that is not positive: the general
    assembly handles those exactly as scipy's sparse arithmetic does (duplicates summed,
    zeros dropped)."""
    n = indptr.shape[0] - 1
    fill = np.empty(n, dtype=np.int64)
    for r in range(n):
        fill[r] = indptr[r] + 1  # the first slot of each row is the diagonal's, for now
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        if not w[e] > 0.0:
            return False
        indices[fill[i]] = j
        data[fill[i]] = w[e]
        fill[i] += 1
        indices[fill[j]] = i
        data[fill[j]] = w[e]
        fill[j] += 1
    for r in range(n):
        lo, hi = indptr[r] + 1, indptr[r + 1]
        for a in range(lo + 1, hi):  # insertion sort: a handful of neighbours a row
            c, v = indices[a], data[a]
            b = a - 1
            while b >= lo and indices[b] > c:
                indices[b + 1] = indices[b]
                data[b + 1] = data[b]
                b -= 1
            indices[b + 1] = c
            data[b + 1] = v
        s = 0.0
        for a in range(lo, hi):
            if a > lo and indices[a] == indices[a - 1]:
                return False
            s += data[a] * 1.0
        if has_extra:
            s = s + extra[r]
        # shift the columns below r one slot left, the diagonal into its place, negate the rest
        a = lo
        while a < hi and indices[a] < r:
            indices[a - 1] = indices[a]
            data[a - 1] = 0.0 - data[a]
            a += 1
        indices[a - 1] = r
        data[a - 1] = s
        diag_at[r] = a - 1
        while a < hi:
            data[a] = 0.0 - data[a]
            a += 1
    return True


#: rows with more neighbours than this go through scipy's assembly (its sort is O(d log d), the
#: in-place one's insertion sort O(d^2); a Voronoi cell has ~6)
LEAN_MAX_DEGREE = 64


def _laplacian(edges: np.ndarray, w: np.ndarray, n: int, extra: np.ndarray | None):
    """``(A, diag_at)``: the graph Laplacian assembled in place (about a third of scipy's
    temporary memory at 10^6 cells) and the positions of its diagonal in ``A.data``; None
    where the input needs the general assembly (see :func:`_laplacian_fill`)."""
    count = _laplacian_rows(edges, n)
    if count.min() < 2 or count.max() > LEAN_MAX_DEGREE + 1:
        return None  # a loop, a row without edges, or a hub the per-row sort would crawl on
    nnz = int(count.sum())
    dtype = np.int32 if max(nnz, n) < 2**31 - 1 else np.int64  # as scipy chooses
    indptr = np.zeros(n + 1, dtype=dtype)
    np.cumsum(count, out=indptr[1:])
    del count
    indices = np.empty(nnz, dtype=dtype)
    data = np.empty(nnz)
    diag_at = np.empty(n, dtype=np.int64)
    has_extra = extra is not None
    if not _laplacian_fill(edges, w, extra if has_extra else np.zeros(1), has_extra,
                           indptr, indices, data, diag_at):
        return None
    A = sp.csr_matrix((data, indices, indptr), shape=(n, n), copy=False)
    A.has_sorted_indices = True
    A.has_canonical_format = True
    return A, diag_at


def graph_laplacian(edges: np.ndarray, kite_mass: np.ndarray, n: int,
                    boundary_mass: np.ndarray | None = None) -> sp.csr_matrix:
    """The graph Laplacian ``A`` of eq. (8) as an (n, n) CSR matrix.

    Parameters
    ----------
    edges : (ne, 2) array_like of int
        Pairs of adjacent cells (each Voronoi edge once).
    kite_mass : (ne,) array_like of float
        ``∫_{τ_ij ∪ τ_ji} ρ dA`` for each edge (mass units: R^2 times density).
    n : int
        Number of cells.
    boundary_mass : (n,) array_like of float, optional
        Per cell, the mass of its fan triangles against the domain's boundary; twice it is
        added to the diagonal (eq. 8).

    Returns
    -------
    scipy.sparse.csr_matrix
        Symmetric, non-positive off-diagonal entries, zero row sums on a closed surface.
    """
    return _assemble_laplacian(edges, kite_mass, n, boundary_mass)[0]


def _assemble_laplacian(edges, kite_mass, n, boundary_mass):
    """:func:`graph_laplacian` and the positions of its diagonal in its data (None when the
    general assembly made it)."""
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
    w = np.abs(w)
    b = None if boundary_mass is None else np.asarray(boundary_mass, dtype=float)
    if b is not None and (b.shape != (n,) or not np.isfinite(b).all()):
        raise InputError(f"boundary_mass must be {n} finite numbers")
    extra = None if b is None else 2.0 * np.abs(b)
    if edges.dtype.kind == "i" and edges.dtype.isnative and len(edges):
        lean = _laplacian(np.ascontiguousarray(edges), np.ascontiguousarray(w), n, extra)
        if lean is not None:
            return lean
    i = edges[:, 0].astype(np.int64)
    j = edges[:, 1].astype(np.int64)
    # the weights in canonical CSR order (rows, then columns sorted) and the diagonal summed
    # along those rows: the matrix, and the AMG hierarchy built on it, are the same bitwise
    # whatever the order of ``edges`` (the distributed evaluator lists them sorted, the
    # serial one in its triangulation's order -- issue 16: same answers)
    W = sp.csr_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                      shape=(n, n))
    W.sum_duplicates()  # sorts the indices
    diag = W @ np.ones(n)
    if extra is not None:
        diag = diag + extra
    return (sp.diags(diag, format="csr") - W).tocsr(), None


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
        The surface's length scale L (the sphere's radius).
    shift : float
        Relative shift factor (σ = shift * areas_mean / L^2; no shift when ``boundary_mass``
        has a positive entry, which makes A definite).
    solver : {"amg", "splu", "jacobi", "ic0"}, optional
        Inner solver (default :func:`default_solver`).
    cycles : int
        AMG V-cycles per application.
    surface : Surface, optional
        Gives the tangent projection (default: the sphere's).
    mass : (n,) array_like, optional
        Cell masses: a cell with no neighbours (zero row) gets ``2 m_i`` on the diagonal.
    boundary_mass : (n,) array_like, optional
        See :func:`graph_laplacian`.

    Attributes
    ----------
    matrix : scipy.sparse.csr_matrix
        The shifted Laplacian ``A_σ``.
    setup_seconds : float
        Time spent building the solver.
    """

    def __init__(self, edges, kite_mass, n: int, *, areas_mean: float, radius: float = 1.0,
                 shift: float = 1.0, solver: str | None = None, cycles: int = 1,
                 surface=None, mass=None, boundary_mass=None) -> None:
        import time

        t0 = time.perf_counter()
        # a length scale (the sphere's radius, another surface's length_scale): any finite
        # positive size, as the surfaces accept (a torus of R = 1e30 had been refused here)
        radius = positive_float(radius, name="radius")
        shift = positive_float(shift, name="shift")
        areas_mean = positive_float(areas_mean, name="areas_mean")
        self.cycles = positive_int(cycles, name="cycles")
        solver = default_solver() if solver is None else solver
        if solver not in SOLVERS:
            raise InputError(f"solver must be one of {SOLVERS}, got {solver!r}")
        self.solver = solver
        from ..surfaces import Sphere

        self._tangent = (surface if surface is not None else Sphere()).tangent
        A, diag_at = _assemble_laplacian(edges, kite_mass, n, boundary_mass)
        # with a boundary in every component, eq. (8)'s boundary term makes A irreducibly
        # diagonally dominant, hence definite: no shift (Hateley et al. factor it as it is; a shift would slow the
        # smoothest modes, by 1 - O(1/n) per iteration on an interval)
        definite = boundary_mass is not None and _every_component_touches(
            edges, n, np.asarray(boundary_mass) > 0)
        self.sigma = 0.0 if definite else shift * (areas_mean / radius) / radius
        d = A.diagonal()
        if mass is not None and not (d > 0).all():
            zero = d <= 0
            A = A + sp.diags(np.where(zero, 2.0 * np.asarray(mass, dtype=float), 0.0))
            d = A.diagonal()
            diag_at = None
        if not (d > 0).all() and (d > 0).any():
            # cells where the density vanishes on the cell and around it (ρ = 0 on part of the
            # surface): no kites, no mass, a zero gradient; the mean diagonal keeps the row
            # definite (it only ever divides a zero)
            A = A + sp.diags(np.where(d > 0, 0.0, float(d[d > 0].mean())))
            d = A.diagonal()
            diag_at = None
        if not (d > 0).all():
            raise InputError("the graph Laplacian has a zero row (a cell of zero mass)")
        if diag_at is not None:  # in place: A + diag(σ d) entry by entry, as scipy adds them
            A.data[diag_at] = d + self.sigma * d
            self.matrix = A
        else:
            self.matrix = (A + sp.diags(self.sigma * d)).tocsr()
        del A, diag_at
        self._diag = self.matrix.diagonal()
        if solver == "amg":
            import pyamg

            # 'local' Jacobi weighting: pyamg's default estimates a spectral radius from a
            # random vector (global RNG), which would make runs (and resumes) irreproducible
            ml = pyamg.smoothed_aggregation_solver(
                self.matrix, symmetry="symmetric", max_coarse=100, coarse_solver="splu",
                smooth=("jacobi", {"weighting": "local"}))
            self._vcycle = VCycle3(ml)  # pyamg's own hierarchy is not kept: the cycle has it
            del ml
        elif solver == "splu":
            from scipy.sparse.linalg import splu

            try:
                self._lu = splu(self.matrix.tocsc(), permc_spec="MMD_AT_PLUS_A")
            except RuntimeError:  # singular to rounding (see VCycle3): the diagonal instead
                self.solver = "jacobi"
        elif solver == "ic0":
            try:
                self._ic0 = incomplete_cholesky(self.matrix)
            except InputError:  # singular (see the module notes): the diagonal instead
                self.solver = "jacobi"
        self.setup_seconds = time.perf_counter() - t0

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``A_σ^{-1} b`` column-wise for ``b`` of shape (n, 3) (approximate for AMG)."""
        if self.solver == "jacobi":
            return b / self._diag[:, None]
        if self.solver == "splu":
            return self._lu.solve(np.asarray(b, dtype=float))
        if self.solver == "ic0":
            return ic0_solve(self._ic0, b)
        x = self._vcycle(b)
        for _ in range(self.cycles - 1):  # further V-cycles on the residual
            x = x + self._vcycle(b - self.matrix @ x)
        return x

    def apply(self, points: np.ndarray, g: np.ndarray) -> np.ndarray:
        """``P A_σ^{-1} P g``: the preconditioned tangent field at ``points``."""
        return self._tangent(points, self.solve(self._tangent(points, g)))

    @classmethod
    def from_evaluation(cls, evaluation, **kwargs) -> "LaplacianPreconditioner":
        """Build from an :class:`~sphcvt.tessellation.evaluation.Evaluation` (its adjacency
        and kite masses)."""
        surface = evaluation.surface
        return cls(evaluation.edges, evaluation.kite_mass, len(evaluation.points),
                   areas_mean=float(np.mean(evaluation.areas)), radius=surface.length_scale,
                   surface=surface, mass=evaluation.moments.mass,
                   boundary_mass=evaluation.boundary_mass, **kwargs)


def modified_cholesky(K: sp.spmatrix, D: np.ndarray, *, tau: float, max_tries: int = 12,
                      exact_first: bool = False, start: float | None = None):
    """Factor ``K + τ diag(D)`` for the smallest ``τ`` of ``tau, 10 tau, 100 tau, ...`` that
    makes it positive definite (Nocedal & Wright, Algorithm 3.3, "Cholesky with added
    multiple of the identity", with the diagonal scaling ``D``); with ``exact_first``,
    ``τ = 0`` is tried before (K itself when it is positive definite, as Algorithm 3.3 does
    when the diagonal is positive).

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
    exact_first : bool
        Try ``τ = 0`` first.
    start : float, optional
        Begin the ladder here instead of at ``tau`` (a warm start from the previous shift).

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
    shifts = [0.0] if exact_first else []
    first = tau if start is None else positive_float(start, name="start")
    shifts += [first * 10.0**k for k in range(positive_int(max_tries, name="max_tries"))]
    for tau in shifts:
        A = (K + sp.diags(tau * D)).tocsc()
        try:
            lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True})
        except RuntimeError:  # exactly singular
            continue
        if np.array_equal(lu.perm_r, lu.perm_c) and (lu.U.diagonal() > 0).all():
            return lu, tau
    tau *= 10.0
    raise InputError(f"no positive definite shift found up to tau = {tau:.3e}")


#: The smallest shift of the Hessian on a closed surface, relative to the first (``τ_0``).
TAU_FLOOR = 1e-8


class HessianPreconditioner:
    """``g -> P (H + N + τ D)^{-1} P g`` with the exact Hessian H of the energy, on any surface
    that has one (:meth:`sphcvt.surfaces.Surface.energy_hessian`).

    H is symmetric on the tangent spaces and indefinite away from a minimum.  On a curved
    surface it is zero on the normals: ``N = Σ_i 2 m_i (I - P_i)`` (P_i the tangent projection
    at z_i; ``2 m_i z_i z_i^T`` on the unit sphere, nothing in the plane) fills them.  The
    smallest ``τ = shift × mean cell area / L^2 × 10^k`` that makes the sum definite is found by
    :func:`modified_cholesky` (``D = 2 m_i`` per component).  On a closed surface (the sphere)
    the rigid rotations are singular at a CVT, so the search starts at ``k = 0``; on a surface
    with a boundary (a polygon, an interval) nothing is singular at a stable CVT and ``τ = 0``
    -- the exact Newton step -- is tried first.  Rebuilt along an optimisation
    (``previous_tau``), the ladder starts a tenth below the previous shift (it may fall by 10
    per rebuild; with a boundary τ = 0 is tried once it has fallen to the first shift, on a
    closed surface it goes on falling to ``TAU_FLOOR τ_0``: the gradient is orthogonal to the
    rotations, so ``(H + τ D)^{-1} g`` tends to the Newton step on their complement and the
    convergence is superlinear, where a shift held at ``τ_0`` made it linear): on a Monte Carlo
    start the shift found is large (10^2 D for 2000 generators in the octagon) and climbing
    to it from the first shift took a dozen factorisations per Newton step.

    Parameters
    ----------
    hessian : (n dim, n dim) sparse matrix
        The Hessian at ``points``.
    points : (n, dim) array_like of float
        Generators.
    mass : (n,) array_like of float
        Cell masses.
    areas_mean : float
        Mean cell area (unit^2).
    radius : float
        The surface's length scale L (the sphere's radius).
    shift : float
        Relative first shift.
    surface : Surface, optional
        The surface (default: the unit sphere's tangent projection).
    previous_tau : float, optional
        The shift of the previous build (a warm start).

    Attributes
    ----------
    tau : float
        The shift used.
    setup_seconds : float
    """

    def __init__(self, hessian, points, mass, *, areas_mean: float, radius: float = 1.0,
                 shift: float = 1.0, surface=None, previous_tau: float | None = None
                 ) -> None:
        import time

        from ..surfaces import Sphere

        t0 = time.perf_counter()
        # a length scale (the sphere's radius, another surface's length_scale): any finite
        # positive size, as the surfaces accept (a torus of R = 1e30 had been refused here)
        radius = positive_float(radius, name="radius")
        shift = positive_float(shift, name="shift")
        areas_mean = positive_float(areas_mean, name="areas_mean")
        self.surface = Sphere() if surface is None else surface
        z = np.asarray(points, dtype=float)
        m = np.asarray(mass, dtype=float)
        n, dim = z.shape
        if hessian.shape != (dim * n, dim * n):
            raise InputError(f"hessian must have shape ({dim * n}, {dim * n}), "
                             f"got {hessian.shape}")
        if not (m >= 0).all() or not (m > 0).any():
            raise InputError("every cell needs a mass >= 0, and some a positive one")
        # cells of zero mass (ρ = 0 on them): zero Hessian rows and a zero gradient; the mean
        # mass scales their shift, which then keeps them definite (it only divides a zero)
        m_shift = np.where(m > 0, m, float(m[m > 0].mean()))
        K = sp.csr_matrix(hessian)
        normal = _normal_projectors(self.surface, z)
        if normal is not None:
            K = K + _block_diag((2.0 * m_shift)[:, None, None] * normal)
        D = np.repeat(2.0 * m_shift, dim)
        tau0 = shift * (areas_mean / radius) / radius
        exact_first, start, tries = self.surface.has_boundary, None, 12
        if previous_tau is not None:
            if previous_tau / 10.0 > tau0:
                exact_first, start = False, previous_tau / 10.0
            elif not self.surface.has_boundary:
                # closed: tau = 0 is singular (the rotations), so the shift goes on falling
                # by 10 per build towards TAU_FLOOR tau_0 while H + tau D stays definite --
                # near a CVT the step tends to Newton's on the complement of the rotations
                # (the gradient is orthogonal to them), and convergence is superlinear
                start = max(previous_tau / 10.0, TAU_FLOOR * tau0)
                tries += int(round(np.log10(tau0 / start)))
        self.factor, self.tau = modified_cholesky(K, D, tau=tau0, exact_first=exact_first,
                                                  start=start, max_tries=tries)
        self.setup_seconds = time.perf_counter() - t0

    def apply(self, points: np.ndarray, g: np.ndarray) -> np.ndarray:
        """The preconditioned tangent field at ``points``."""
        tangent = self.surface.tangent
        pg = tangent(points, g)
        x = self.factor.solve(np.ascontiguousarray(pg).reshape(-1)).reshape(pg.shape)
        return tangent(points, x)


def _normal_projectors(surface, z: np.ndarray):
    """``I - P_i`` per generator, ``(n, dim, dim)``, or None where the tangent projection is
    the identity (planar surfaces)."""
    n, dim = z.shape
    cols = [surface.tangent(z, np.broadcast_to(e, z.shape).copy()) for e in np.eye(dim)]
    P = np.stack(cols, axis=2)                                           # P[:, :, k] = P e_k
    Q = np.eye(dim)[None] - P
    if not np.abs(Q).max(initial=0.0) > 0:
        return None
    return 0.5 * (Q + np.transpose(Q, (0, 2, 1)))


def _block_diag(blocks: np.ndarray) -> sp.csr_matrix:
    """Block-diagonal CSR matrix of (n, dim, dim) blocks."""
    n, dim, _ = blocks.shape
    return sp.bsr_matrix((blocks, np.arange(n), np.arange(n + 1)),
                         shape=(dim * n, dim * n)).tocsr()


#: preconditioners :class:`PreconditionerCache` can build
KINDS = ("laplacian", "hessian")


class PreconditionerCache:
    """The graph-Laplacian (or exact-Hessian) preconditioner, rebuilt every ``every`` iterations.

    Parameters
    ----------
    every : int
        Rebuild period T (iterations).
    shift, solver, cycles :
        See :class:`LaplacianPreconditioner`.
    kind : {"laplacian", "hessian"}
        The graph Laplacian of Hateley et al. or the exact Hessian with a modified Cholesky
        factorisation (:class:`HessianPreconditioner`, on surfaces with
        :meth:`~sphcvt.surfaces.Surface.energy_hessian`: the sphere, polygons, intervals;
        ``solver`` and ``cycles`` do not apply: it is factored exactly).
    density : Density, optional
        ρ, needed by ``kind="hessian"``.
    surface : Surface, optional
        The surface (default: a sphere).
    """

    def __init__(self, *, every: int = 20, shift: float = 1.0, solver: str | None = None,
                 cycles: int = 1, kind: str = "laplacian", density=None, surface=None) -> None:
        from ..surfaces import Sphere

        if kind not in KINDS:
            raise InputError(f"preconditioner must be one of {KINDS}, got {kind!r}")
        self.surface = Sphere() if surface is None else surface
        if kind == "hessian" and not self.surface.has_hessian:
            raise InputError(f"preconditioner='hessian' needs a surface with an exact Hessian "
                             f"(sphere, polygon, interval), got {self.surface!r}; use "
                             f"'laplacian'")
        self.kind = kind
        self.density = density
        self.every = positive_int(every, name="update_every")
        self.shift = positive_float(shift, name="shift")
        self.solver = default_solver() if solver is None else solver
        if self.solver not in SOLVERS:
            raise InputError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        self.cycles = positive_int(cycles, name="cycles")
        self.built_at = None
        self.builds = 0
        self.setup_seconds = 0.0
        self.apply_seconds = 0.0
        self._pre = None
        self._data = None  # what the current build was made from (saved in checkpoints)

    def _build(self, edges, kite, n, areas_mean, scale, mass, boundary) -> None:
        # a surface may say where its preconditioner lives (the distributed sphere: per block
        # on the workers); it takes LaplacianPreconditioner's arguments
        factory = getattr(self.surface, "laplacian_preconditioner", LaplacianPreconditioner)
        self._pre = factory(edges, kite, n, areas_mean=areas_mean,
                                            radius=scale, shift=self.shift,
                                            solver=self.solver, cycles=self.cycles,
                                            surface=self.surface, mass=mass,
                                            boundary_mass=boundary)
        self._data = (np.asarray(edges), np.asarray(kite), float(areas_mean), float(scale),
                      np.asarray(mass), None if boundary is None else np.asarray(boundary))
        self.builds += 1
        self.setup_seconds += self._pre.setup_seconds

    def _build_hessian(self, H, points, mass, areas_mean, radius, previous_tau=None) -> None:
        self._pre = HessianPreconditioner(H, points, mass, areas_mean=areas_mean,
                                          radius=radius, shift=self.shift,
                                          surface=self.surface, previous_tau=previous_tau)
        self._data = (sp.csr_matrix(H), np.array(points), np.array(mass), float(areas_mean),
                      float(radius), previous_tau)
        self.builds += 1
        self.setup_seconds += self._pre.setup_seconds
        self.tau = self._pre.tau

    def refresh(self, evaluation, iteration: int, *, force: bool = False) -> None:
        """Rebuild from ``evaluation`` when ``every`` iterations have passed (or ``force``)."""
        if not (force or self._pre is None or iteration - self.built_at >= self.every):
            return
        areas_mean = float(np.mean(evaluation.areas))
        scale = self.surface.length_scale
        # the old solver goes before the new one is built: at 4.7e5 cells its hierarchy is
        # ~80 MB, held through a build that itself peaks at ~200 MB above its input
        self._pre = self._data = None
        if self.kind == "hessian":
            self._build_hessian(self.surface.energy_hessian(evaluation, self.density),
                                evaluation.points,
                                evaluation.moments.mass, areas_mean, scale,
                                getattr(self, "tau", None))
        else:
            self._build(evaluation.edges, evaluation.kite_mass, len(evaluation.points),
                        areas_mean, scale, evaluation.moments.mass, evaluation.boundary_mass)
        self.built_at = int(iteration)

    def apply(self, points: np.ndarray, g: np.ndarray) -> np.ndarray:
        """``P A_σ^{-1} P g``."""
        import time

        t0 = time.perf_counter()
        out = self._pre.apply(points, g)
        self.apply_seconds += time.perf_counter() - t0
        return out

    def state(self) -> tuple[dict, dict]:
        """Checkpoint data: the build iteration and what the build was made from."""
        if self._pre is None:
            return {"built_at": None}, {}
        if self.kind == "hessian":
            H, z, m, am, radius, previous_tau = self._data
            return ({"built_at": self.built_at, "areas_mean": am, "radius": radius,
                     "previous_tau": previous_tau},
                    {"pre_h_data": H.data, "pre_h_indices": H.indices,
                     "pre_h_indptr": H.indptr, "pre_points": z, "pre_mass": m})
        edges, kite, am, scale, mass, boundary = self._data
        arrays = {"pre_edges": edges, "pre_kite": kite, "pre_mass": mass}
        if boundary is not None:
            arrays["pre_boundary"] = boundary
        return {"built_at": self.built_at, "areas_mean": am, "radius": scale}, arrays

    def restore(self, state: dict, arrays: dict, n: int) -> None:
        """Rebuild exactly the preconditioner that was in use when the checkpoint was written."""
        if state.get("built_at") is None:
            return
        if self.kind == "hessian":
            k = len(arrays["pre_h_indptr"]) - 1
            H = sp.csr_matrix((arrays["pre_h_data"], arrays["pre_h_indices"],
                               arrays["pre_h_indptr"]), shape=(k, k))
            self._build_hessian(H, arrays["pre_points"], arrays["pre_mass"],
                                state["areas_mean"], state["radius"],
                                state.get("previous_tau"))
        else:
            self._build(arrays["pre_edges"], arrays["pre_kite"], n, state["areas_mean"],
                        state["radius"], arrays["pre_mass"], arrays.get("pre_boundary"))
        self.built_at = int(state["built_at"])

    def info(self) -> dict:
        if self.kind == "hessian":
            return {"kind": "hessian", "shift": self.shift, "update_every": self.every,
                    "builds": self.builds, "tau": getattr(self, "tau", None),
                    "setup_seconds": self.setup_seconds, "apply_seconds": self.apply_seconds}
        return {"solver": self.solver, "shift": self.shift, "update_every": self.every,
                "cycles": self.cycles, "builds": self.builds,
                "setup_seconds": self.setup_seconds, "apply_seconds": self.apply_seconds}
