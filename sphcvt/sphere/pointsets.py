"""Deterministic and random point sets on the sphere (starting sets and comparison families)."""

from __future__ import annotations

import numpy as np

from .._validate import as_generator, check_memory, positive_int, sphere_radius
from .._vectors import unit_rows
from ..errors import InputError

__all__ = ["uniform_random", "fibonacci", "icosahedral", "icosahedral_level", "icosahedron",
           "geodesic_icosahedral",
           "icosphere"]


def uniform_random(n: int, rng, *, radius: float = 1.0) -> np.ndarray:
    """``n`` independent uniform points on the sphere (normalised Gaussians), ``(n, 3)``.

    Parameters
    ----------
    n : int
        Number of points.
    rng : numpy.random.Generator or int
        Random generator or seed.
    radius : float
        Sphere radius.
    """
    n = positive_int(n, name="n")
    rng = as_generator(rng)
    radius = sphere_radius(radius)
    # the Gaussians and the scaled copy returned
    check_memory(48 * n, name="n", what=f"{n:,} random points (two (n, 3) float64 arrays)")
    x = rng.standard_normal((n, 3))
    x /= np.sqrt(np.einsum("ij,ij->i", x, x))[:, None]
    return radius * x


def fibonacci(n: int, *, radius: float = 1.0, start: int = 0, stop: int | None = None
              ) -> np.ndarray:
    """The Fibonacci (golden-angle) spiral of ``n`` points, ``(n, 3)``, equal-area in z.

    Parameters
    ----------
    n : int
        Points of the whole spiral (>= 1).
    radius : float, optional
        Sphere radius.
    start, stop : int, optional
        Rows ``start:stop`` of the same spiral only (to build a large one in pieces), with
        ``0 <= start <= stop <= n``; ``stop`` defaults to ``n``.

    Returns
    -------
    (stop - start, 3) ndarray of float64

    Raises
    ------
    TypeError
        A count that is not an integer.
    InputError
        ``start``/``stop`` outside ``0 <= start <= stop <= n``, or more rows than fit in
        memory.
    """
    n = positive_int(n, name="n")
    radius = sphere_radius(radius)
    start = positive_int(start, name="start", minimum=0)
    stop = n if stop is None else positive_int(stop, name="stop", minimum=0)
    if not start <= stop <= n:
        raise InputError(f"start and stop must satisfy 0 <= start <= stop <= n = {n}, got "
                         f"start={start}, stop={stop}")
    rows = stop - start
    # the result and the row index, z, phi, s and the cosines/sines it is made from
    check_memory(72 * rows, name="n" if rows == n else "start and stop",
                 what=f"{rows:,} Fibonacci points ((n, 3) float64 and its temporaries)")
    i = np.arange(start, stop, dtype=float)
    z = 1.0 - (2.0 * i + 1.0) / n
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    s = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return radius * np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(12, 3)`` (unit) and counter-clockwise faces ``(20, 3)`` of the icosahedron."""
    g = (1.0 + np.sqrt(5.0)) / 2.0
    v = np.array([[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0],
                  [0, -1, g], [0, 1, g], [0, -1, -g], [0, 1, -g],
                  [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]], dtype=float)
    unit_rows(v, out=v)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
                  [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
                  [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
                  [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    return v, f


def icosahedral(level: int, *, radius: float = 1.0) -> np.ndarray:
    """Vertices of the ``level``-times bisected icosahedron: ``10 * 4**level + 2`` points.

    Level 0 is the icosahedron (12), then 42, 162, 642, 2562, 10242, 40962, 163842, ...
    (the usual MPAS sizes).  Each level inserts the projected midpoint of every edge.
    """
    radius = sphere_radius(radius)
    return radius * icosphere(level)[0]


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """The icosahedron bisected ``level`` times: unit vertices ``(10 4^level + 2, 3)`` (those
    of :func:`icosahedral`, in its order) and counter-clockwise faces ``(20 4^level, 3)``."""
    level = positive_int(level, name="level", minimum=0)
    n = 10 * 4**level + 2
    # at least the vertices (n, 3) float64 and faces (2 (n - 2), 3) int64 returned
    check_memory(72 * n, name="level", what=f"level {level}'s {n:,} vertices and their faces")
    v, f = icosahedron()
    for _ in range(level):
        v, f = _bisect(v, f)
    return v, f


def geodesic_icosahedral(frequency: int, *, radius: float = 1.0) -> np.ndarray:
    """The class-I geodesic grid of ``frequency`` ν: ``10 ν^2 + 2`` points, ``(n, 3)``.

    Every icosahedron face is divided into ν^2 triangles (ν - 1 points inside every edge,
    ``(ν - 1)(ν - 2) / 2`` inside every face) and the points are projected to the sphere:
    12 pentagons and hexagons elsewhere for any ν, not only ν = 2^L as bisection gives
    (:func:`icosahedral`), so a quasi-uniform start exists near any count (ν = 38: 14,442).
    Edge points are made from the edge's two ends in one order, so faces sharing an edge
    share its points exactly.
    """
    nu = positive_int(frequency, name="frequency")
    radius = sphere_radius(radius)
    n = 10 * nu * nu + 2
    # the pieces and their concatenation, (n, 3) float64 each
    check_memory(48 * n, name="frequency", what=f"frequency {nu}'s {n:,} points")
    v, f = icosahedron()
    pieces = [v]
    if nu > 1:
        t = np.arange(1, nu, dtype=float) / nu
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        e = np.unique(e, axis=0)                                               # 30 edges
        a, b = v[e[:, 0]], v[e[:, 1]]
        pieces.append((a[:, None, :] * (1 - t)[None, :, None]
                       + b[:, None, :] * t[None, :, None]).reshape(-1, 3))
    if nu > 2:
        i, j = np.meshgrid(np.arange(1, nu), np.arange(1, nu), indexing="ij")
        inside = (i + j) < nu
        wi, wj = i[inside] / nu, j[inside] / nu
        wk = 1.0 - wi - wj
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        pieces.append((a[:, None, :] * wk[None, :, None] + b[:, None, :] * wi[None, :, None]
                       + c[:, None, :] * wj[None, :, None]).reshape(-1, 3))
    x = np.concatenate(pieces)
    unit_rows(x, out=x)
    return radius * x


def icosahedral_level(n: int) -> int | None:
    """The level ``L`` with ``10 * 4**L + 2 == n``, or ``None`` if ``n`` is not icosahedral."""
    m = n - 2
    if m < 10 or m % 10:
        return None
    q, level = m // 10, 0
    while q > 1 and q % 4 == 0:
        q //= 4
        level += 1
    return level if q == 1 else None


def _bisect(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.ravel()
    mid = v[uniq[:, 0]] + v[uniq[:, 1]]
    unit_rows(mid, out=mid)
    nv = len(v)
    nf = len(f)
    m01, m12, m20 = (inv[:nf] + nv, inv[nf:2 * nf] + nv, inv[2 * nf:] + nv)
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    nfaces = np.concatenate([
        np.stack([a, m01, m20], 1), np.stack([b, m12, m01], 1),
        np.stack([c, m20, m12], 1), np.stack([m01, m12, m20], 1)])
    return np.concatenate([v, mid]), nfaces
