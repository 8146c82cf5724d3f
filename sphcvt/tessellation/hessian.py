"""The exact Hessian of the CVT energy, once for every surface (Iri, Murota & Ohya 1984; Asami
1991; Liu et al. 2009 §4.3; Hateley, Wei & Chen 2015 §3 and eq. 9).

For generators z_i with cells ``V_i`` and the gradient ``g_i = 2 ∫_{V_i} ρ (z_i - x) dx``,
moving ``z_j`` by δ moves the face ``e_ij`` between cells i and j along its normal by
``(z_j - x)·δ / d_ij`` and moving ``z_i`` by ``(x - z_i)·δ / d_ij`` (``d_ij = |z_i - z_j|``);
faces on the domain's boundary stay put.  Differentiating the gradient gives the Euclidean
blocks ::

    H_ij = (2 / d_ij) ∫_{e_ij} ρ (x - z_i)(x - z_j)^T dσ                    (i ~ j)
    H_ii = 2 m_i I - Σ_j (2 / d_ij) ∫_{e_ij} ρ (x - z_i)(x - z_i)^T dσ

in any dimension: ``e_ij`` is a Voronoi edge (a segment, dσ its length) in the plane and a
point (dσ the counting measure) on the line, where they reduce to Hateley et al.'s eq. (9).
Written with the face moments ``T0 = ∫ρ dσ``, ``T1 = ∫ρ x dσ``, ``T2 = ∫ρ x x^T dσ`` they are
:func:`euclidean_blocks`.  The sphere's Riemannian Hessian (:mod:`sphcvt.sphere.hessian`) is
these blocks on its great-circle arcs, projected to the tangent planes, plus the sphere's
curvature term.

This module holds the shared pieces: the face moments of straight segments by Gauss-Legendre
(:func:`segment_moments`), the blocks, their assembly into one sparse matrix
(:func:`assemble_blocks`), and :func:`energy_hessian`, which asks the evaluation's surface for
its Hessian (:meth:`sphcvt.surfaces.Surface.energy_hessian`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .triangle_rules import gauss_legendre  # noqa: F401 (re-exported)

__all__ = ["energy_hessian", "euclidean_blocks", "assemble_blocks", "segment_moments",
           "gauss_legendre", "hessian_density"]


def hessian_density(evaluation, density):
    """The density of a Hessian at ``evaluation``: ``density``, or the evaluation's own
    (``Evaluation.density``) when None (ρ = 1 where it records none); both given must agree
    at the generators (an :class:`~sphcvt.errors.InputError` otherwise)."""
    from ..density import as_density
    from ..errors import InputError

    own = getattr(evaluation, "density", None)
    if density is None:
        return as_density(own)
    rho = as_density(density)
    if own is not None and rho is not own:
        z = np.asarray(evaluation.points, dtype=float)
        a, b = np.asarray(rho(z), dtype=float), np.asarray(own(z), dtype=float)
        if not np.allclose(a, b, rtol=1e-12, atol=0.0):
            k = int(np.argmax(np.abs(a - b)))
            raise InputError(
                f"density differs from the one the evaluation was made with (at generator "
                f"{k}: {a[k]:.6g} against {b[k]:.6g}); evaluate with this density, or leave "
                "density out to use the evaluation's")
    return rho


def energy_hessian(evaluation, density=None, **options) -> sp.csr_matrix:
    """The exact Hessian of the CVT energy at an evaluated generator set, on its surface.

    Parameters
    ----------
    evaluation : Evaluation
        An evaluation of the generators (the optimizers' evaluator or
        ``surface.evaluate(points, density)``).
    density : None, float, str, callable or Density, optional
        ρ (``None``: the evaluation's own, :func:`hessian_density`).
    **options :
        Passed to the surface's Hessian (e.g. ``nodes``: quadrature points per face).

    Returns
    -------
    scipy.sparse.csr_matrix, shape (n dim, n dim)
        Symmetric; acts on fields flattened row-wise (``v.reshape(-1)`` for ``v`` of shape
        (n, dim)).  Units: density × length^dim.

    Raises
    ------
    InputError
        When the surface has no exact Hessian.
    TypeError
        When ``evaluation`` is not an evaluation (no ``surface``).
    """
    surface = getattr(evaluation, "surface", None)
    if surface is None or not hasattr(surface, "energy_hessian"):
        raise TypeError("evaluation must be an Evaluation (surface.evaluate(points, density) "
                        f"or an optimizer's), got {type(evaluation).__name__}")
    return surface.energy_hessian(evaluation, density, **options)


def segment_moments(a: np.ndarray, b: np.ndarray, density, *, nodes: int):
    """``∫ ρ dσ``, ``∫ ρ y dσ`` and ``∫ ρ y y^T dσ`` over straight segments ``a -> b``, with
    ``y = x - o`` measured from each segment's midpoint o (no cancellation in the blocks).

    Parameters
    ----------
    a, b : (ne, dim) float
        End points.
    density : Density
        ρ (a constant density is evaluated once; 2 points then integrate exactly).
    nodes : int
        Gauss-Legendre points per segment for a non-constant density.

    Returns
    -------
    T0 : (ne,) float
    T1 : (ne, dim) float
    T2 : (ne, dim, dim) float
    origin : (ne, dim) float
        The midpoints o.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    q = 2 if density.is_constant else int(nodes)
    s, w = gauss_legendre(q)
    x = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]           # (ne, q, dim)
    length = np.sqrt(np.einsum("ij,ij->i", b - a, b - a))
    wts = length[:, None] * w[None, :]                                    # (ne, q)
    if density.is_constant:
        wts = wts * density.constant_value(a[:1]) if len(a) else wts
    else:
        from .engine import DensityValues

        dim = a.shape[1]
        wts = wts * DensityValues(density)(x.reshape(-1, dim)).reshape(wts.shape)
    origin = 0.5 * (a + b)
    return (*moments_from_nodes(x - origin[:, None, :], wts), origin)


def moments_from_nodes(x: np.ndarray, wts: np.ndarray):
    """``(T0, T1, T2)`` of faces from quadrature nodes ``x (ne, q, dim)`` and weights
    ``wts (ne, q)`` (ρ included)."""
    T0 = wts.sum(axis=1)
    T1 = np.einsum("eq,eqa->ea", wts, x)
    T2 = np.einsum("eq,eqa,eqb->eab", wts, x, x)
    return T0, T1, T2


def euclidean_blocks(points: np.ndarray, mass: np.ndarray, i: np.ndarray, j: np.ndarray,
                     T0: np.ndarray, T1: np.ndarray, T2: np.ndarray, origin=None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The Euclidean Hessian blocks (see the module notes) from the face moments.

    Parameters
    ----------
    points : (n, dim) float
        Generators.
    mass : (n,) float
        Cell masses ``m_i``.
    i, j : (ne,) int
        The two cells of each face.
    T0, T1, T2 : (ne,), (ne, dim), (ne, dim, dim) float
        Face moments ``∫ρ``, ``∫ρ y``, ``∫ρ y y^T`` with ``y = x - o`` (:func:`segment_moments`).
    origin : (ne, dim) float, optional
        The points o the moments are measured from (default 0: ``y = x``).

    Returns
    -------
    diag : (n, dim, dim) float
        ``H_ii``.
    off : (ne, dim, dim) float
        ``H_ij`` (row block i, column block j; ``H_ji = H_ij^T``).
    """
    z = np.asarray(points, dtype=float)
    n, dim = z.shape
    zi, zj = z[i], z[j]
    d = np.sqrt(np.einsum("ij,ij->i", zi - zj, zi - zj))
    if origin is not None:
        zi, zj = zi - origin, zj - origin
    c = np.where(d > 0, 2.0 / np.where(d > 0, d, 1.0), 0.0)

    def second(p, q):
        """``∫ ρ (y - p)(y - q)^T`` per face."""
        return (T2 - T1[:, :, None] * q[:, None, :] - p[:, :, None] * T1[:, None, :]
                + T0[:, None, None] * (p[:, :, None] * q[:, None, :]))

    off = c[:, None, None] * second(zi, zj)
    diag = (2.0 * np.asarray(mass, dtype=float))[:, None, None] * np.eye(dim)[None]
    for cells, p in ((i, zi), (j, zj)):
        w = -c[:, None, None] * second(p, p)
        for a in range(dim):
            for b in range(dim):
                diag[:, a, b] += np.bincount(cells, weights=w[:, a, b], minlength=n)
    return diag, off


def assemble_blocks(diag: np.ndarray, off: np.ndarray, i: np.ndarray, j: np.ndarray
                    ) -> sp.csr_matrix:
    """The symmetric sparse matrix with diagonal blocks ``diag (n, dim, dim)`` and blocks
    ``off (ne, dim, dim)`` at (i, j) and their transposes at (j, i)."""
    n, dim, _ = diag.shape
    k = np.arange(dim)

    def coo(rows_blk, cols_blk, blocks):
        r = np.broadcast_to(dim * rows_blk[:, None, None] + k[None, :, None],
                            blocks.shape)
        cc = np.broadcast_to(dim * cols_blk[:, None, None] + k[None, None, :],
                             blocks.shape)
        return r.ravel(), cc.ravel(), blocks.ravel()

    idx = np.arange(n)
    parts = [coo(idx, idx, diag), coo(i, j, off), coo(j, i, np.transpose(off, (0, 2, 1)))]
    rows = np.concatenate([p[0] for p in parts])
    cols = np.concatenate([p[1] for p in parts])
    vals = np.concatenate([p[2] for p in parts])
    return sp.csr_matrix((vals, (rows, cols)), shape=(dim * n, dim * n))
