"""Spherical Delaunay triangulation without a convex-hull solver (compiled, incremental).

The Delaunay triangulation of points on a sphere is their convex hull.  This module builds that
hull directly, incrementally and in compiled code (numba), several times faster than qhull on
points that all lie on the sphere:

* **Insertion order**: a biased randomized insertion order (BRIO, Amenta–Choi–Rote) whose rounds
  grow by a factor of two and are each sorted along a Hilbert curve drawn on the six faces of the
  cube around the sphere.  Consecutive points are close, so point location is a few steps.
* **Point location**: a stochastic visibility walk (Devillers–Pion–Teillaud) along the ray from a
  fixed point ``O`` strictly inside the first tetrahedron (hence inside every later hull) towards
  the new point.  The facet the ray leaves the hull through is visible from the new point.
* **Insertion**: Bowyer–Watson on the hull: the facets strictly visible from the new point (on
  the sphere: whose circumcap contains it) form a disk, found by a search from the located
  facet; they are replaced by a fan from the new point to the disk's boundary (the horizon).
  Facets whose plane passes through the new point (co-circular points) are kept, which gives a
  valid triangulation of every co-circular polygon.  Points in one hemisphere need nothing
  special: the hull's "base" facets are built like any other.
* **Predicates**: every decision is an exact sign of ``orient3d`` (a 4x4 determinant) of input
  coordinates: Shewchuk's floating-point filter, and for the few undecided cases an exact
  evaluation in floating-point expansion arithmetic (Shewchuk 1997).  Decisions are therefore
  consistent and the result is the exact convex hull of the floating-point points.
* **Output order**: the points are renumbered along the Hilbert curve and the triangles sorted by
  their smallest vertex, so that loops over the result (the Voronoi cells) touch memory almost
  in order.

The rows are normalised first (each then lies within an ulp or two of the sphere).  A point
strictly inside the hull of the others (possible only within rounding, i.e. for points closer
than about 1e-8 to a neighbour) cannot be a vertex and is refused (:class:`DelaunayRefused`), as
are duplicates and sets on one circle (:class:`~sphcvt.errors.DegenerateInputError`).

References
----------
J. R. Shewchuk, "Adaptive precision floating-point arithmetic and fast robust geometric
predicates", Discrete Comput. Geom. 18 (1997).  N. Amenta, S. Choi, G. Rote, "Incremental
constructions con BRIO", SoCG 2003.  O. Devillers, S. Pion, M. Teillaud, "Walking in a
triangulation", IJFCS 13 (2002).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import DegenerateInputError, InputError, duplicate_pairs_error
from ..tessellation.kernels import facet_normal, two_sum as _two_sum
from ..tolerances import tol

__all__ = ["spherical_delaunay", "triangulate_unit", "insertion_order", "hilbert_keys",
           "orient3d", "DelaunayRefused"]


class DelaunayRefused(DegenerateInputError):
    """The incremental construction cannot triangulate these points as given (a point lies
    inside the hull of the others, within rounding of the sphere); a convex-hull solver with
    joggling may still do so."""


# --------------------------------------------------------------------------- exact arithmetic
_EPS = 2.0 ** -53
_SPLITTER = 134217729.0  # 2^27 + 1
#: Shewchuk's static error bound of orient3d evaluated on differences
_O3D_BOUND = (7.0 + 56.0 * _EPS) * _EPS


@njit(cache=True, inline="always")
def _fast_two_sum(a, b):  # pragma: no cover - compiled  (|a| >= |b|)
    x = a + b
    return x, b - (x - a)


@njit(cache=True, inline="always")
def _split(a):  # pragma: no cover - compiled
    c = _SPLITTER * a
    hi = c - (c - a)
    return hi, a - hi


@njit(cache=True, inline="always")
def _two_product(a, b):  # pragma: no cover - compiled
    x = a * b
    ahi, alo = _split(a)
    bhi, blo = _split(b)
    err = x - ahi * bhi
    err -= alo * bhi
    err -= ahi * blo
    return x, alo * blo - err


@njit(cache=True)
def _expansion_sum(e, elen, f, flen, h):  # pragma: no cover - compiled
    """h = e + f for nonoverlapping expansions (increasing magnitude), zero components removed
    (Shewchuk's fast_expansion_sum_zeroelim).  Returns the length of h (>= 1)."""
    ei = 0
    fi = 0
    hl = 0
    if abs(f[0]) > abs(e[0]):
        q = e[0]
        ei = 1
    else:
        q = f[0]
        fi = 1
    first = True
    while ei < elen and fi < flen:
        if abs(f[fi]) > abs(e[ei]):
            g = e[ei]
            ei += 1
        else:
            g = f[fi]
            fi += 1
        if first:
            q, hh = _fast_two_sum(g, q)
            first = False
        else:
            q, hh = _two_sum(q, g)
        if hh != 0.0:
            h[hl] = hh
            hl += 1
    # the rest of whichever expansion is left (one of the two ranges is empty)
    for j in range(ei + fi, elen + flen):
        g = e[j - fi] if ei < elen else f[j - ei]
        q, hh = _two_sum(q, g)
        if hh != 0.0:
            h[hl] = hh
            hl += 1
    if q != 0.0 or hl == 0:
        h[hl] = q
        hl += 1
    return hl


@njit(cache=True)
def _scale_expansion(e, elen, b, h):  # pragma: no cover - compiled
    """h = b * e, zero components removed (Shewchuk's scale_expansion_zeroelim)."""
    q, hh = _two_product(e[0], b)
    hl = 0
    if hh != 0.0:
        h[hl] = hh
        hl += 1
    for i in range(1, elen):
        p1, p0 = _two_product(e[i], b)
        s, hh = _two_sum(q, p0)
        if hh != 0.0:
            h[hl] = hh
            hl += 1
        q, hh = _fast_two_sum(p1, s)
        if hh != 0.0:
            h[hl] = hh
            hl += 1
    if q != 0.0 or hl == 0:
        h[hl] = q
        hl += 1
    return hl


@njit(cache=True, inline="always")
def _minor(px, py, qx, qy, out, k):  # pragma: no cover - compiled
    """out[k, :4] = px qy - qx py exactly, as a 4-component expansion."""
    x1, x0 = _two_product(px, qy)
    y1, y0 = _two_product(qx, py)
    # [x0, x1] - [y0, y1] (Shewchuk's Two_Two_Diff)
    i, r0 = _two_sum(x0, -y0)
    j, r1 = _two_sum(x1, i)
    i, r1b = _two_sum(r1, -y1)
    r3, r2 = _two_sum(j, i)
    out[k, 0] = r0
    out[k, 1] = r1b
    out[k, 2] = r2
    out[k, 3] = r3


@njit(cache=True)
def _orient_exact(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz):  # pragma: no cover
    """Exact sign of det[a - d, b - d, c - d] (= det[[a, 1], [b, 1], [c, 1], [d, 1]])."""
    m = np.empty((6, 4))
    _minor(ax, ay, bx, by, m, 0)  # ab
    _minor(ax, ay, cx, cy, m, 1)  # ac
    _minor(ax, ay, dx, dy, m, 2)  # ad
    _minor(bx, by, cx, cy, m, 3)  # bc
    _minor(bx, by, dx, dy, m, 4)  # bd
    _minor(cx, cy, dx, dy, m, 5)  # cd
    neg = -m
    t8 = np.empty(8)
    s12 = np.empty(12)
    z24 = np.empty(24)
    w24 = np.empty(24)
    h48a = np.empty(48)
    h48b = np.empty(48)
    out = np.empty(96)
    # S0 = bc + cd - bd;  S1 = ac + cd - ad;  S2 = ab + bd - ad;  S3 = ab + bc - ac
    # D = az S0 - bz S1 + cz S2 - dz S3
    ln = _expansion_sum(m[3], 4, m[5], 4, t8)
    ln = _expansion_sum(t8, ln, neg[4], 4, s12)
    la = _scale_expansion(s12, ln, az, z24)
    ln = _expansion_sum(m[1], 4, m[5], 4, t8)
    ln = _expansion_sum(t8, ln, neg[2], 4, s12)
    lb = _scale_expansion(s12, ln, -bz, w24)
    lab = _expansion_sum(z24, la, w24, lb, h48a)
    ln = _expansion_sum(m[0], 4, m[4], 4, t8)
    ln = _expansion_sum(t8, ln, neg[2], 4, s12)
    la = _scale_expansion(s12, ln, cz, z24)
    ln = _expansion_sum(m[0], 4, m[3], 4, t8)
    ln = _expansion_sum(t8, ln, neg[1], 4, s12)
    lb = _scale_expansion(s12, ln, -dz, w24)
    lcd = _expansion_sum(z24, la, w24, lb, h48b)
    lt = _expansion_sum(h48a, lab, h48b, lcd, out)
    top = out[lt - 1]
    if top > 0.0:
        return 1
    if top < 0.0:
        return -1
    return 0


@njit(cache=True, inline="always")
def _orient(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz):  # pragma: no cover - compiled
    """Exact sign of ``det[a - d, b - d, c - d]``: positive when ``d`` lies on the side of the
    plane ``abc`` opposite to its normal ``(b - a) x (c - a)`` (Shewchuk's orient3d)."""
    adx = ax - dx
    ady = ay - dy
    adz = az - dz
    bdx = bx - dx
    bdy = by - dy
    bdz = bz - dz
    cdx = cx - dx
    cdy = cy - dy
    cdz = cz - dz
    bdxcdy = bdx * cdy
    cdxbdy = cdx * bdy
    cdxady = cdx * ady
    adxcdy = adx * cdy
    adxbdy = adx * bdy
    bdxady = bdx * ady
    det = adz * (bdxcdy - cdxbdy) + bdz * (cdxady - adxcdy) + cdz * (adxbdy - bdxady)
    perm = ((abs(bdxcdy) + abs(cdxbdy)) * abs(adz) + (abs(cdxady) + abs(adxcdy)) * abs(bdz)
            + (abs(adxbdy) + abs(bdxady)) * abs(cdz))
    err = _O3D_BOUND * perm
    if det > err:
        return 1
    if -det > err:
        return -1
    return _orient_exact(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz)


@njit(cache=True, inline="always")
def _orient_pts(P, i, j, k, l):  # pragma: no cover - compiled
    return _orient(P[i, 0], P[i, 1], P[i, 2], P[j, 0], P[j, 1], P[j, 2],
                   P[k, 0], P[k, 1], P[k, 2], P[l, 0], P[l, 1], P[l, 2])


def orient3d(a, b, c, d) -> int:
    """Exact sign of ``det[a - d, b - d, c - d]`` for four points ``(3,)`` of float64.

    Positive when ``d`` lies on the side of the plane through ``a, b, c`` opposite to the normal
    ``(b - a) x (c - a)``; zero only when the four points are exactly coplanar.  On the sphere
    this is the in-circle test: for a triangle ``abc`` counter-clockwise seen from outside,
    ``orient3d(a, b, c, d) < 0`` exactly when ``d`` lies inside the triangle's circumcap.
    """
    a, b, c, d = (np.asarray(v, dtype=np.float64).reshape(3) for v in (a, b, c, d))
    return int(_orient(a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2],
                       d[0], d[1], d[2]))


# --------------------------------------------------------------------------- insertion order
@njit(cache=True)
def _hilbert_keys(u, bits):  # pragma: no cover - compiled
    """Keys along a Hilbert curve on the six faces of the cube around the sphere.

    The face is the coordinate of largest magnitude (with its sign); on it the two other
    coordinates, divided by that one (gnomonic), are quantised to ``2**bits`` cells and ordered
    along a Hilbert curve.  Faces come in the order +x, +y, -x, -y, +z, -z.
    """
    n = u.shape[0]
    keys = np.empty(n, np.int64)
    side = 1 << bits
    half = 0.5 * (side - 1)
    for i in range(n):
        x = u[i, 0]
        y = u[i, 1]
        z = u[i, 2]
        ax = abs(x)
        ay = abs(y)
        az = abs(z)
        if ax >= ay and ax >= az:
            face = 0 if x > 0 else 2
            s = y / ax
            t = z / ax
            if x < 0:
                s = -s
        elif ay >= az:
            face = 1 if y > 0 else 3
            s = -x / ay
            t = z / ay
            if y < 0:
                s = -s
        else:
            face = 4 if z > 0 else 5
            s = x / az if az > 0 else 0.0
            t = y / az if az > 0 else 0.0
            if z < 0:
                s = -s
        qx = int((s + 1.0) * half + 0.5)
        qy = int((t + 1.0) * half + 0.5)
        qx = min(max(qx, 0), side - 1)
        qy = min(max(qy, 0), side - 1)
        # Hilbert index of (qx, qy): the curve's state is a swap and a complement of the
        # remaining lower bits, both updated per level without branches
        d = 0
        cmp = 0
        swp = 0
        for lev in range(bits - 1, -1, -1):
            bx = (qx >> lev) & 1
            by = (qy >> lev) & 1
            sw = (bx ^ by) & swp
            rx = bx ^ sw ^ cmp
            ry = by ^ sw ^ cmp
            d = (d << 2) | ((3 * rx) ^ ry)
            f = 1 - ry
            cmp ^= f & rx
            swp ^= f
        keys[i] = (face << (2 * bits)) | d
    return keys


def hilbert_keys(unit: np.ndarray) -> tuple[np.ndarray, int]:
    """Keys ``(n,)`` int64 of points on the sphere along a Hilbert curve drawn on the six faces
    of the cube around it, with about 16 grid cells per point, and the bits per coordinate."""
    n = len(unit)
    bits = int(min(20, max(4, np.ceil(np.log2(max(n, 2)) / 2) + 1)))
    return _hilbert_keys(np.ascontiguousarray(unit, dtype=np.float64), bits), bits


@njit(cache=True)
def _rounds_along_curve(curve, rounds, top):  # pragma: no cover - compiled
    """The BRIO order: round ``top`` first, ..., round 0 last; inside each round the order of
    ``curve``, backwards in odd rounds (a counting sort by round)."""
    n = curve.shape[0]
    count = np.zeros(top + 1, np.int64)
    for i in range(n):
        count[rounds[i]] += 1
    head = np.empty(top + 1, np.int64)
    acc = 0
    for r in range(top, -1, -1):
        head[r] = acc + (count[r] - 1 if r % 2 == 1 else 0)
        acc += count[r]
    out = np.empty(n, np.int64)
    for j in range(n):
        row = curve[j]
        r = rounds[row]
        out[head[r]] = row
        head[r] += -1 if r % 2 == 1 else 1
    return out


def insertion_order(unit: np.ndarray, *, seed: int = 0, curve: np.ndarray | None = None
                    ) -> np.ndarray:
    """Biased randomized insertion order of points on the sphere, ``(n,)`` int64.

    Rounds of sizes about ``n / 2, n / 4, ...`` (each point joins the last round with
    probability 1/2, the one before with 1/4, ...), inserted smallest round first; inside a round
    points follow a Hilbert curve on the cube's faces, alternately forwards and backwards so that
    each round starts near where the previous one ended.  Deterministic for a given ``seed``.
    ``curve`` is the Hilbert order (``argsort`` of :func:`hilbert_keys`) when already known.
    """
    n = len(unit)
    if curve is None:
        curve = np.argsort(hilbert_keys(unit)[0])
    if n < 64:
        return np.asarray(curve, dtype=np.int64)
    rng = np.random.default_rng(seed)
    # round index: 0 = last (largest) round; geometric with p = 1/2
    rounds = np.minimum(rng.geometric(0.5, size=n) - 1, 20).astype(np.int64)
    # the first round is never smaller than 16 points
    top = 0
    counts = np.bincount(rounds)
    acc = 0
    for r in range(len(counts) - 1, -1, -1):
        acc += counts[r]
        if acc >= 16:
            top = r
            break
    rounds = np.minimum(rounds, top)
    return _rounds_along_curve(np.asarray(curve, dtype=np.int64), rounds, int(top))


# --------------------------------------------------------------------------- the construction
# status codes returned by the kernel
_OK = 0
_COPLANAR = 1       # all points on one plane (one circle)
_NOT_VISIBLE = 2    # a point sees no facet: a duplicate, or inside the hull (within rounding)
_INCONSISTENT = 3   # the cavity is not a disk (cannot happen with exact predicates)
_BAD_CENTRE = 4     # the interior reference point is not strictly inside the first tetrahedron


@njit(cache=True)
def _start_tetrahedron(P):  # pragma: no cover - compiled
    """Indices of four points of P (insertion order) spanning a tetrahedron, or -1s."""
    n = P.shape[0]
    i0 = 0
    i1 = -1
    for j in range(1, n):
        if P[j, 0] != P[0, 0] or P[j, 1] != P[0, 1] or P[j, 2] != P[0, 2]:
            i1 = j
            break
    if i1 < 0:
        return -1, -1, -1, -1
    # third point: largest |(p1 - p0) x (p - p0)| among a sample
    best = -1.0
    i2 = -1
    m = min(n, 256)
    for j in range(1, m):
        c0, c1, c2, _ = facet_normal(P, i0, i1, j)
        s = c0 * c0 + c1 * c1 + c2 * c2
        if s > best:
            best = s
            i2 = j
    if best <= 0.0:
        return -1, -1, -1, -1
    # fourth point: the first off the plane (largest |orient| among a sample, exact sign != 0)
    i3 = -1
    bestv = 0.0
    for j in range(1, m):
        if j == i1 or j == i2:
            continue
        s = _orient_pts(P, i0, i1, i2, j)
        if s != 0:
            # prefer a large volume among the sample
            c0, c1, c2, _ = facet_normal(P, i0, i1, i2)
            v = abs(c0 * (P[j, 0] - P[i0, 0]) + c1 * (P[j, 1] - P[i0, 1])
                    + c2 * (P[j, 2] - P[i0, 2]))
            if i3 < 0 or v > bestv:
                i3 = j
                bestv = v
    if i3 < 0:
        for j in range(m, n):
            if _orient_pts(P, i0, i1, i2, j) != 0:
                i3 = j
                break
    if i3 < 0:
        return -1, -1, -1, -1
    return i0, i1, i2, i3


@njit(cache=True)
def _triangulate(P, T, N, stamp, vstart, cav, hor):  # pragma: no cover - compiled
    """Convex hull of points on the sphere, by incremental insertion in the order of P.

    Fills ``T`` (2n - 4, 3) int32 with counter-clockwise triangles (indices into P) and ``N``
    with their neighbours (``N[t, k]`` across the edge opposite ``T[t, k]``); the other arrays
    are work space (``stamp`` (2n - 4,), ``vstart`` (n,), ``cav`` (2n - 4,) and ``hor``
    (5, 2n - 4), all int32).  Returns ``(status, info, nt)``: ``info`` is the index (into P) of
    the offending point when ``status`` is not ``_OK``.
    """
    n = P.shape[0]
    cap = 2 * n - 4
    i0, i1, i2, i3 = _start_tetrahedron(P)
    if i0 < 0:
        return _COPLANAR, 0, 0
    if _orient_pts(P, i0, i1, i2, i3) < 0:
        i1, i2 = i2, i1
    # interior reference point: the centroid, checked to be strictly inside
    ox = 0.25 * (P[i0, 0] + P[i1, 0] + P[i2, 0] + P[i3, 0])
    oy = 0.25 * (P[i0, 1] + P[i1, 1] + P[i2, 1] + P[i3, 1])
    oz = 0.25 * (P[i0, 2] + P[i1, 2] + P[i2, 2] + P[i3, 2])
    # facets (a, b, c) with orient(a, b, c, inside) > 0: counter-clockwise seen from outside
    a, b, c, d = i0, i1, i2, i3
    T[0, 0] = a
    T[0, 1] = b
    T[0, 2] = c
    T[1, 0] = b
    T[1, 1] = a
    T[1, 2] = d
    T[2, 0] = a
    T[2, 1] = c
    T[2, 2] = d
    T[3, 0] = c
    T[3, 1] = b
    T[3, 2] = d
    for t in range(4):
        s = _orient(P[T[t, 0], 0], P[T[t, 0], 1], P[T[t, 0], 2],
                    P[T[t, 1], 0], P[T[t, 1], 1], P[T[t, 1], 2],
                    P[T[t, 2], 0], P[T[t, 2], 1], P[T[t, 2], 2], ox, oy, oz)
        if s <= 0:
            return _BAD_CENTRE, 0, 0
    # adjacency of the tetrahedron: match directed edges
    for t in range(4):
        for k in range(3):
            p = T[t, (k + 1) % 3]
            q = T[t, (k + 2) % 3]
            for u in range(4):
                if u == t:
                    continue
                for j in range(3):
                    if T[u, (j + 1) % 3] == q and T[u, (j + 2) % 3] == p:
                        N[t, k] = u
    nt = 4
    stamp[:] = -1  # 2 i: visible from point i, 2 i + 1: not visible
    # vstart[v]: the new triangle whose horizon edge starts at vertex v
    hor_t = hor[0]
    hor_a = hor[1]
    hor_b = hor[2]
    hor_u = hor[3]
    hor_j = hor[4]
    t = 0
    seed = 12345
    walk_limit = 64 + 4 * int(np.sqrt(n))
    for i in range(n):
        if i == i0 or i == i1 or i == i2 or i == i3:
            continue
        px = P[i, 0]
        py = P[i, 1]
        pz = P[i, 2]
        # ---- locate: walk towards p along the ray from the inner point
        steps = 0
        came = -1
        while True:
            moved = False
            seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
            r0 = (seed >> 16) % 3
            for jj in range(3):
                k = r0 + jj
                if k >= 3:
                    k -= 3
                u = N[t, k]
                if u == came:
                    continue
                e0 = T[t, (k + 1) % 3]
                e1 = T[t, (k + 2) % 3]
                if _orient(P[e0, 0], P[e0, 1], P[e0, 2], P[e1, 0], P[e1, 1], P[e1, 2],
                           px, py, pz, ox, oy, oz) < 0:
                    came = t
                    t = u
                    moved = True
                    break
            if not moved:
                break
            steps += 1
            if steps > walk_limit:
                break
        va = T[t, 0]
        vb = T[t, 1]
        vc = T[t, 2]
        vis = _orient(P[va, 0], P[va, 1], P[va, 2], P[vb, 0], P[vb, 1], P[vb, 2],
                      P[vc, 0], P[vc, 1], P[vc, 2], px, py, pz) < 0
        if not vis:
            # the walk was cut short, or ended on a degenerate configuration: scan
            found = -1
            for u in range(nt):
                va = T[u, 0]
                vb = T[u, 1]
                vc = T[u, 2]
                if _orient(P[va, 0], P[va, 1], P[va, 2], P[vb, 0], P[vb, 1], P[vb, 2],
                           P[vc, 0], P[vc, 1], P[vc, 2], px, py, pz) < 0:
                    found = u
                    break
            if found < 0:
                return _NOT_VISIBLE, i, nt
            t = found
        # ---- cavity: the facets visible from p, a disk grown from t
        mark_vis = 2 * i
        mark_inv = 2 * i + 1
        stamp[t] = mark_vis
        cav[0] = t
        ncav = 1
        nh = 0
        q = 0
        while q < ncav:
            s = cav[q]
            q += 1
            for k in range(3):
                u = N[s, k]
                su = stamp[u]
                if su == mark_vis:
                    continue
                if su != mark_inv:
                    va = T[u, 0]
                    vb = T[u, 1]
                    vc = T[u, 2]
                    if _orient(P[va, 0], P[va, 1], P[va, 2], P[vb, 0], P[vb, 1], P[vb, 2],
                               P[vc, 0], P[vc, 1], P[vc, 2], px, py, pz) < 0:
                        stamp[u] = mark_vis
                        cav[ncav] = u
                        ncav += 1
                        continue
                    stamp[u] = mark_inv
                hor_t[nh] = s
                hor_a[nh] = T[s, (k + 1) % 3]
                hor_b[nh] = T[s, (k + 2) % 3]
                hor_u[nh] = u
                nh += 1
        if nh != ncav + 2 or nt + 2 > cap:
            return _INCONSISTENT, i, nt
        # slot of the cavity triangle in each outside neighbour, before slots are reused
        for h in range(nh):
            u = hor_u[h]
            s = hor_t[h]
            if N[u, 0] == s:
                hor_j[h] = 0
            elif N[u, 1] == s:
                hor_j[h] = 1
            else:
                hor_j[h] = 2
        # ---- fan from p to the horizon: reuse the cavity's slots, then two new ones
        for h in range(nh):
            if h < ncav:
                s = cav[h]
            else:
                s = nt
                nt += 1
            ea = hor_a[h]
            T[s, 0] = i
            T[s, 1] = ea
            T[s, 2] = hor_b[h]
            u = hor_u[h]
            N[s, 0] = u
            N[u, hor_j[h]] = s
            vstart[ea] = s
            hor_t[h] = s
        for h in range(nh):
            s = hor_t[h]
            s2 = vstart[hor_b[h]]
            N[s, 1] = s2
            N[s2, 2] = s
            stamp[s] = -1
        t = hor_t[nh - 1]
        if i + 1 < n:
            # start the next walk from the new triangle nearest to the next point (its
            # horizon edge's midpoint direction): 2.1 walk steps a point instead of 3.3
            qx = P[i + 1, 0]
            qy = P[i + 1, 1]
            qz = P[i + 1, 2]
            best = -np.inf
            for h in range(nh):
                e = hor_a[h]
                f = hor_b[h]
                dd = (P[e, 0] + P[f, 0]) * qx + (P[e, 1] + P[f, 1]) * qy + (
                    P[e, 2] + P[f, 2]) * qz
                if dd > best:
                    best = dd
                    t = hor_t[h]
    return _OK, 0, nt


# --------------------------------------------------------------------------- Python entry
def _validate_unit(points, name: str) -> np.ndarray:
    from .._validate import as_points

    pts = as_points(points, name=name, min_count=4)
    norms = np.sqrt(np.einsum("ij,ij->i", pts, pts))
    off = np.abs(norms - 1.0) > tol.on_sphere
    if off.any():
        i = int(np.flatnonzero(off)[0])
        raise InputError(
            f"{name} must be unit vectors: {int(off.sum())} rows are off the unit sphere "
            f"(row {i} has norm {norms[i]!r}; relative tolerance {tol.on_sphere})"
        )
    return pts


def _duplicate_error(pts: np.ndarray, name: str) -> DegenerateInputError | None:
    from .voronoi import find_duplicates

    pairs = find_duplicates(pts)
    if len(pairs):
        return duplicate_pairs_error(name, pairs.tolist(), f"{tol.duplicate} * radius")
    return None


def triangulate_unit(unit: np.ndarray, *, name: str = "points"):
    """The construction on validated unit vectors, without the duplicate check.

    Returns ``(T, N, order, P)``: ``P = unit[order]``, ``order`` the Hilbert-curve order of the
    input rows (the construction itself works on the normalised rows); ``T`` (2 n - 4, 3) int32 counter-clockwise triangles
    indexing ``P``, sorted by their smallest vertex and each starting at its largest angle, and
    ``N`` their neighbours (``N[t, k]``
    across the edge opposite ``T[t, k]``).  Compiled loops over this numbering touch memory
    almost in order.

    Raises
    ------
    DegenerateInputError
        All points on one circle, or duplicates (the message names the pairs).
    DelaunayRefused
        What the construction cannot triangulate (a point inside the hull of the others).
    """
    n = len(unit)
    if n >= 2**28:
        raise DelaunayRefused(f"{name}: {n} points exceed the 32-bit indices of the kernel")
    order = np.argsort(hilbert_keys(unit)[0])  # along the curve
    brio = insertion_order(unit, curve=order)
    # triangulate the directions: normalising leaves each point within an ulp or two of the
    # sphere, so only (near-)duplicates can fall inside the hull of the others
    norms = np.sqrt(np.einsum("ij,ij->i", unit, unit))
    P = unit[brio]
    P /= norms[brio, None]
    # numpy allocates (and asks for huge pages): the construction touches them out of order
    cap = 2 * n - 4
    T = np.empty((cap, 3), np.int32)
    N = np.empty((cap, 3), np.int32)
    work = np.empty(cap, np.int32)
    status, info, nt = _triangulate(P, T, N, work, np.empty(n, np.int32),
                                    np.empty(cap, np.int32), np.empty((5, cap), np.int32))
    if status == _COPLANAR:
        raise DegenerateInputError(
            f"all {name} lie on one circle (one plane); the spherical Delaunay triangulation "
            "is not defined"
        )
    if status == _NOT_VISIBLE:
        err = _duplicate_error(unit, name)
        if err is not None:
            raise err
        raise DelaunayRefused(
            f"{name} row {int(brio[info])} lies inside the convex hull of the others (it is "
            "not on the sphere to within rounding) and cannot be a Delaunay vertex"
        )
    if status != _OK or nt != cap:
        raise DelaunayRefused(f"incremental Delaunay failed (status {status}) at {name} row "
                              f"{int(brio[info])}")
    # renumber the points along the Hilbert curve (BRIO rounds interleave them)
    rank = np.empty(n, np.int32)
    rank[order] = np.arange(n, dtype=np.int32)
    rank = rank[brio]
    T2 = np.empty_like(T)
    N2 = np.empty_like(N)
    _renumber(T, N, rank, P, T2, N2, np.empty(n + 1, np.int64), work, np.empty(cap, np.int32))
    del P
    # the points as given (not normalised), so that circumcentres and areas computed from them
    # and these triangles are those anyone computes from the caller's points
    return T2, N2, order, np.ascontiguousarray(unit[order])


@njit(cache=True)
def _to_input_numbering(T, N, order, P):  # pragma: no cover - compiled
    """int64 copies of T (point indices mapped through ``order``) and N; the smallest squared
    chord length of an edge."""
    nt = T.shape[0]
    tri = np.empty((nt, 3), np.int64)
    nbr = np.empty((nt, 3), np.int64)
    m = np.inf
    for t in range(nt):
        for k in range(3):
            a = T[t, k]
            b = T[t, (k + 1) % 3]
            tri[t, k] = order[a]
            nbr[t, k] = N[t, k]
            d0 = P[a, 0] - P[b, 0]
            d1 = P[a, 1] - P[b, 1]
            d2 = P[a, 2] - P[b, 2]
            d = d0 * d0 + d1 * d1 + d2 * d2
            if d < m:
                m = d
    return tri, nbr, m


def spherical_delaunay(unit_points, *, check_duplicates: bool = True,
                       name: str = "unit_points") -> tuple[np.ndarray, np.ndarray]:
    """Delaunay triangulation of points on the unit sphere (their convex hull), without qhull.

    Parameters
    ----------
    unit_points : (n, 3) array_like of float
        Unit vectors (norms within ``tol.on_sphere`` of 1), n >= 4, not all on one circle.
    check_duplicates : bool
        Refuse points closer than ``tol.duplicate`` (chord length) to another: the shortest
        Delaunay edges are checked, which costs little.  Exact duplicates are always refused.
    name : str
        Argument name used in error messages.

    Returns
    -------
    triangles : (2 n - 4, 3) ndarray of int64
        Triangles counter-clockwise seen from outside the hull (for points spread over the
        sphere: ``det(a, b, c) > 0``); every point is a vertex.  Sorted by their first vertex
        along a Hilbert curve (neighbouring triangles are close in memory), each starting at
        its largest angle (where ``(b - a) x (c - a)``, the circumcentre's direction, is best
        conditioned).
    neighbors : (2 n - 4, 3) ndarray of int64
        ``neighbors[t, k]`` is the triangle across the edge opposite ``triangles[t, k]``.

    Raises
    ------
    TypeError, ValueError (:class:`~sphcvt.errors.InputError`)
        Not an (n, 3) finite numeric array, fewer than 4 points, or not unit vectors.
    DegenerateInputError
        Duplicates (the message names the index pairs) or all points on one circle.
    DelaunayRefused
        A subclass of DegenerateInputError: a point lies inside the hull of the others, which
        only happens for points off the sphere by more than rounding near another point.

    Notes
    -----
    The triangulation is the exact convex hull of the rows normalised in floating point (every
    decision is an exact predicate on those coordinates); where four or more points are
    co-circular (exactly coplanar) any triangulation of their polygon may be returned, the same
    for the same input.  Points in one hemisphere give the hull with its
    "base" facets, whose circumcaps (on the outward side) are larger than a hemisphere.
    """
    unit = _validate_unit(unit_points, name)
    T, N, order, P = triangulate_unit(unit, name=name)
    tri, nbr, min_edge2 = _to_input_numbering(T, N, order, P)
    if check_duplicates and min_edge2 < tol.duplicate ** 2:
        err = _duplicate_error(unit, name)
        if err is not None:
            raise err
    return tri, nbr


@njit(cache=True)
def _renumber(T, N, rank, P, T2, N2, start, key, new):  # pragma: no cover - compiled
    """``T2 = rank[T]`` with the triangles sorted by their smallest new vertex (a counting
    sort), ``N2`` the neighbours renumbered alike.  With points numbered along a space-filling
    curve, the triangles around a point end up close in memory.  Each triangle is also rotated
    (orientation kept) to start at its largest angle, opposite its longest edge: there
    ``(b - a) x (c - a)`` loses least to rounding, so circumcentres computed from the triangles
    as given are as accurate as that float formula allows.  Work space: ``start`` (n + 1,)
    int64, ``key`` and ``new`` (nt,) int32."""
    nt = T.shape[0]
    n = rank.shape[0]
    start[:] = 0
    for t in range(nt):
        m = min(rank[T[t, 0]], rank[T[t, 1]], rank[T[t, 2]])
        key[t] = m
        start[m + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    for t in range(nt):
        m = key[t]
        new[t] = start[m]
        start[m] += 1
    for t in range(nt):
        # the corner opposite the longest edge
        best = -1.0
        r = 0
        for k in range(3):
            p = T[t, (k + 1) % 3]
            q = T[t, (k + 2) % 3]
            d0 = P[p, 0] - P[q, 0]
            d1 = P[p, 1] - P[q, 1]
            d2 = P[p, 2] - P[q, 2]
            d = d0 * d0 + d1 * d1 + d2 * d2
            if d > best:
                best = d
                r = k
        s = new[t]
        for k in range(3):
            j = (r + k) % 3
            T2[s, k] = rank[T[t, j]]
            N2[s, k] = new[N[t, j]]
