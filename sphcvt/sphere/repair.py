"""Fast repeated CVT evaluations on the sphere: repair the previous Delaunay triangulation.

An optimizer evaluates the energy and gradient of generator sets that differ little from the
previous one.  Instead of a fresh convex hull every time (qhull is most of the cost of
:func:`sphcvt.sphere.energy.evaluate` at a million generators) an :class:`Evaluator` keeps the
Delaunay triangulation of the last evaluated set and repairs it for the new points:

1. every triangle must still be counter-clockwise seen from outside (``det(a, b, c) > 0``);
   otherwise a point has jumped over a neighbour and the repair falls back to the hull;
2. Lawson edge flips: an edge ``bc`` shared by triangles ``abc`` and ``dcb`` is flipped to
   ``ad`` while ``d`` lies strictly outside the plane of ``abc`` (the hull is locally
   non-convex there; on the sphere this is the empty-circumcircle test).  Each flip adds the
   tetrahedron ``abcd`` to the enclosed volume, so the process terminates, and a closed,
   positively oriented, locally convex triangulation of points on the sphere is their convex
   hull, i.e. the spherical Delaunay triangulation;
3. the total cell area must equal ``4 pi R^2`` (the triangulation covers the sphere once).

The moments are then computed by compiled loops over the Delaunay edges, each edge giving the
two fan triangles ``(z_i, v, v')`` and ``(z_j, v', v)`` of its Voronoi edge ``v v'`` -- the same
fan triangles, closed forms and quadrature rules as :mod:`sphcvt.sphere.moments`, so the results
agree with :func:`sphcvt.sphere.energy.evaluate` to rounding.  The CSR cell topology of
:class:`~sphcvt.sphere.voronoi.SphereVoronoi` is never built on this path (it is built on
demand by :attr:`FastEvaluation.diagram`).

Point sets the fast path cannot handle (all points in one hemisphere, points that qhull
drops as coplanar, zero-area hull facets) are evaluated by the core
:func:`~sphcvt.sphere.energy.evaluate`, so results are always those of the exact diagram.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial import ConvexHull, QhullError

from ..density import Density, as_density, check_not_all_zero
from .._validate import positive_float, positive_int
from .energy import ResidualMeasures
from .energy import evaluate as core_evaluate
from .moments import DEFAULT_DEGREE, CellMoments
from ._kernels import arc_moment, facet_normal
from .triangle_rules import triangle_rule

__all__ = ["Evaluator", "FastEvaluation", "Triangulation", "lawson_flip", "spatial_order"]

_EPS = np.finfo(float).eps
#: relative threshold of the flip test: ``orient3d > FLIP_TOL * |b-a| |c-a| |d-a|``
FLIP_TOL = 1e-12
_QCHUNK = 1 << 16  # Delaunay edges per quadrature block (two fan triangles each)


# --------------------------------------------------------------------------- compiled kernels
@njit(cache=True, inline="always")
def _det3(a0, a1, a2, b0, b1, b2, c0, c1, c2):  # pragma: no cover - compiled
    return a0 * (b1 * c2 - b2 * c1) + a1 * (b2 * c0 - b0 * c2) + a2 * (b0 * c1 - b1 * c0)


@njit(cache=True)
def _orientation_ok(u, tri):  # pragma: no cover - compiled
    """True when every triangle is counter-clockwise seen from outside (det(a, b, c) > 0)."""
    for t in range(tri.shape[0]):
        a = tri[t, 0]
        b = tri[t, 1]
        c = tri[t, 2]
        d = _det3(u[a, 0], u[a, 1], u[a, 2],
                  u[b, 0] - u[a, 0], u[b, 1] - u[a, 1], u[b, 2] - u[a, 2],
                  u[c, 0] - u[a, 0], u[c, 1] - u[a, 1], u[c, 2] - u[a, 2])
        if not d > 0.0:
            return False
    return True


@njit(cache=True)
def _slot(nbr, t, value):  # pragma: no cover - compiled
    if nbr[t, 0] == value:
        return 0
    if nbr[t, 1] == value:
        return 1
    if nbr[t, 2] == value:
        return 2
    return -1


@njit(cache=True)
def lawson_flip(u, tri, nbr, max_flips, rel_tol):  # pragma: no cover - compiled
    """Flip locally non-convex edges of a closed triangulation of unit vectors, in place.

    Parameters
    ----------
    u : (n, 3) float64
        Unit vectors.
    tri : (nt, 3) int64
        Counter-clockwise triangles; modified in place.
    nbr : (nt, 3) int64
        ``nbr[t, k]`` is the triangle across the edge opposite ``tri[t, k]``; modified in place.
    max_flips : int
        Give up (return -1) after this many flips.
    rel_tol : float
        Flip only when ``orient3d(a, b, c, d) > rel_tol * |b-a| |c-a| |d-a|``.

    Returns
    -------
    int
        The number of flips, or -1 when the triangulation is inconsistent, a flip would create
        a degenerate or inverted triangle, or ``max_flips`` is exceeded.
    """
    nt = tri.shape[0]
    stack = np.empty(3 * nt + 4 * max_flips + 8, np.int64)
    top = 0
    for t in range(nt):
        for k in range(3):
            if t < nbr[t, k]:
                stack[top] = 3 * t + k
                top += 1
    flips = 0
    while top > 0:
        top -= 1
        e = stack[top]
        t = e // 3
        k = e % 3
        t2 = nbr[t, k]
        k2 = _slot(nbr, t2, t)
        if k2 < 0:
            return -1
        a = tri[t, k]
        b = tri[t, (k + 1) % 3]
        c = tri[t, (k + 2) % 3]
        d = tri[t2, k2]
        if tri[t2, (k2 + 1) % 3] != c or tri[t2, (k2 + 2) % 3] != b:
            return -1
        ba0 = u[b, 0] - u[a, 0]
        ba1 = u[b, 1] - u[a, 1]
        ba2 = u[b, 2] - u[a, 2]
        ca0 = u[c, 0] - u[a, 0]
        ca1 = u[c, 1] - u[a, 1]
        ca2 = u[c, 2] - u[a, 2]
        da0 = u[d, 0] - u[a, 0]
        da1 = u[d, 1] - u[a, 1]
        da2 = u[d, 2] - u[a, 2]
        det = _det3(da0, da1, da2, ba0, ba1, ba2, ca0, ca1, ca2)
        if det <= 0.0:
            continue
        scale = np.sqrt((ba0 * ba0 + ba1 * ba1 + ba2 * ba2) * (ca0 * ca0 + ca1 * ca1 + ca2 * ca2)
                        * (da0 * da0 + da1 * da1 + da2 * da2))
        if det <= rel_tol * scale:
            continue
        if flips >= max_flips:
            return -1
        n_ab = nbr[t, (k + 2) % 3]
        n_ca = nbr[t, (k + 1) % 3]
        n_dc = nbr[t2, (k2 + 2) % 3]
        n_bd = nbr[t2, (k2 + 1) % 3]
        if n_ab == n_bd or n_ca == n_dc or a == d:
            return -1  # a vertex of degree 3 would drop to 2: not a hull configuration
        # new triangles (a, b, d) and (a, d, c) must be counter-clockwise
        o1 = _det3(u[a, 0], u[a, 1], u[a, 2], ba0, ba1, ba2, da0, da1, da2)
        o2 = _det3(u[a, 0], u[a, 1], u[a, 2], da0, da1, da2, ca0, ca1, ca2)
        if not (o1 > 0.0 and o2 > 0.0):
            return -1
        tri[t, 0] = a
        tri[t, 1] = b
        tri[t, 2] = d
        nbr[t, 0] = n_bd
        nbr[t, 1] = t2
        nbr[t, 2] = n_ab
        tri[t2, 0] = a
        tri[t2, 1] = d
        tri[t2, 2] = c
        nbr[t2, 0] = n_dc
        nbr[t2, 1] = n_ca
        nbr[t2, 2] = t
        s = _slot(nbr, n_bd, t2)
        if s < 0:
            return -1
        nbr[n_bd, s] = t
        s = _slot(nbr, n_ca, t)
        if s < 0:
            return -1
        nbr[n_ca, s] = t2
        stack[top] = 3 * t
        stack[top + 1] = 3 * t + 2
        stack[top + 2] = 3 * t2
        stack[top + 3] = 3 * t2 + 1
        top += 4
        flips += 1
    return flips


@njit(cache=True)
def _circumcentres(u, tri):  # pragma: no cover - compiled
    nt = tri.shape[0]
    v = np.empty((nt, 3))
    ok = True
    for t in range(nt):
        c0, c1, c2, scale = facet_normal(u, tri[t, 0], tri[t, 1], tri[t, 2])
        norm = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if norm <= 1e-14 * scale:
            ok = False
            norm = 1.0
        v[t, 0] = c0 / norm
        v[t, 1] = c1 / norm
        v[t, 2] = c2 / norm
    return v, ok


@njit(cache=True, inline="always")
def _tri_area(z0, z1, z2, a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    # signed spherical excess of (z, a, b), unit vectors (Van Oosterom & Strackee)
    det = _det3(z0, z1, z2, a0 - z0, a1 - z1, a2 - z2, b0 - z0, b1 - z1, b2 - z2)
    den = 1.0 + (z0 * a0 + z1 * a1 + z2 * a2) + (a0 * b0 + a1 * b1 + a2 * b2) + (
        b0 * z0 + b1 * z1 + b2 * z2)
    return 2.0 * np.arctan2(det, den)


@njit(cache=True)
def _edges(tri, nbr):  # pragma: no cover - compiled
    """Delaunay edges once each: (t, t2, p1, p2) with t < t2, p1 -> p2 the edge in t."""
    nt = tri.shape[0]
    ne = 0
    for t in range(nt):
        for k in range(3):
            if t < nbr[t, k]:
                ne += 1
    out = np.empty((ne, 4), np.int64)
    e = 0
    for t in range(nt):
        for k in range(3):
            t2 = nbr[t, k]
            if t < t2:
                out[e, 0] = t
                out[e, 1] = t2
                out[e, 2] = tri[t, (k + 1) % 3]
                out[e, 3] = tri[t, (k + 2) % 3]
                e += 1
    return out


@njit(cache=True, inline="always")
def _edge_moments(u, v, t, t2, p1, p2, area, fm):  # pragma: no cover - compiled
    """Add the Voronoi edge ``v[t2] -> v[t]`` between cells ``p1`` (left) and ``p2``: the two
    fan-triangle areas and the arc's first moment; returns the kite area."""
    A0 = v[t2, 0]
    A1 = v[t2, 1]
    A2 = v[t2, 2]
    B0 = v[t, 0]
    B1 = v[t, 1]
    B2 = v[t, 2]
    m0, m1, m2 = arc_moment(A0, A1, A2, B0, B1, B2)
    a1 = _tri_area(u[p1, 0], u[p1, 1], u[p1, 2], A0, A1, A2, B0, B1, B2)
    a2 = _tri_area(u[p2, 0], u[p2, 1], u[p2, 2], B0, B1, B2, A0, A1, A2)
    area[p1] += a1
    area[p2] += a2
    fm[p1, 0] += m0
    fm[p1, 1] += m1
    fm[p1, 2] += m2
    fm[p2, 0] -= m0
    fm[p2, 1] -= m1
    fm[p2, 2] -= m2
    return a1 + a2


@njit(cache=True)
def _constant_moments(u, v, edges, kite):  # pragma: no cover - compiled
    """Unit-sphere cell areas and first moments (closed forms), and the kite areas per edge.

    Cell ``p1`` owns the fan triangle ``(z_p1, v[t2], v[t])`` and the directed Voronoi arc
    ``v[t2] -> v[t]``; cell ``p2`` the reverse.  ``∫ x dA = ½ Σ θ_e n_e`` over the arcs.
    """
    n = u.shape[0]
    area = np.zeros(n)
    fm = np.zeros((n, 3))
    for e in range(edges.shape[0]):
        kite[e] = _edge_moments(u, v, edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3],
                                area, fm)
    return area, fm


@njit(cache=True)
def _constant_moments_tri(u, v, tri, nbr):  # pragma: no cover - compiled
    """As :func:`_constant_moments`, looping over the triangles' edges directly (no edge
    list, no kites): the hot path of the constant-density evaluation."""
    n = u.shape[0]
    area = np.zeros(n)
    fm = np.zeros((n, 3))
    for t in range(tri.shape[0]):
        for k in range(3):
            t2 = nbr[t, k]
            if t2 <= t:
                continue
            _edge_moments(u, v, t, t2, tri[t, (k + 1) % 3], tri[t, (k + 2) % 3], area, fm)
    return area, fm


@njit(cache=True)
def _fan_nodes(u, v, edges, lo, hi, bary, w):  # pragma: no cover - compiled
    """Quadrature nodes (2m, q, 3) and area weights (2m, q) of the two fans of edges lo:hi.

    Same mapping as :func:`sphcvt.sphere.triangle_rules.spherical_triangle_rule`: the flat
    triangle ``(z, a, b)`` is projected radially, weights carry ``det(z, a, b) / |y|^3``.
    Row ``2j`` is the fan of ``p1`` on edge ``lo + j``, row ``2j + 1`` that of ``p2``.
    """
    m = hi - lo
    q = w.shape[0]
    nodes = np.empty((2 * m, q, 3))
    wts = np.empty((2 * m, q))
    for j in range(m):
        e = lo + j
        t = edges[e, 0]
        t2 = edges[e, 1]
        for side in range(2):
            if side == 0:
                p = edges[e, 2]
                ia = t2
                ib = t
            else:
                p = edges[e, 3]
                ia = t
                ib = t2
            z0 = u[p, 0]
            z1 = u[p, 1]
            z2 = u[p, 2]
            a0 = v[ia, 0]
            a1 = v[ia, 1]
            a2 = v[ia, 2]
            b0 = v[ib, 0]
            b1 = v[ib, 1]
            b2 = v[ib, 2]
            det = _det3(z0, z1, z2, a0 - z0, a1 - z1, a2 - z2, b0 - z0, b1 - z1, b2 - z2)
            r = 2 * j + side
            for i in range(q):
                y0 = bary[i, 0] * z0 + bary[i, 1] * a0 + bary[i, 2] * b0
                y1 = bary[i, 0] * z1 + bary[i, 1] * a1 + bary[i, 2] * b1
                y2 = bary[i, 0] * z2 + bary[i, 1] * a2 + bary[i, 2] * b2
                ny = np.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
                nodes[r, i, 0] = y0 / ny
                nodes[r, i, 1] = y1 / ny
                nodes[r, i, 2] = y2 / ny
                wts[r, i] = w[i] * det / (ny * ny * ny)
    return nodes, wts


@njit(cache=True)
def _fan_accumulate(u, edges, lo, nodes, vals, mass, fm, energy, kite):  # pragma: no cover
    """Add ``Σ vals``, ``Σ vals x`` and ``Σ vals |x - z|^2`` of each fan to its cell."""
    m = nodes.shape[0] // 2
    q = nodes.shape[1]
    for j in range(m):
        e = lo + j
        ksum = 0.0
        for side in range(2):
            p = edges[e, 2 + side]
            r = 2 * j + side
            s = 0.0
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            se = 0.0
            for i in range(q):
                val = vals[r, i]
                x0 = nodes[r, i, 0]
                x1 = nodes[r, i, 1]
                x2 = nodes[r, i, 2]
                d0 = x0 - u[p, 0]
                d1 = x1 - u[p, 1]
                d2 = x2 - u[p, 2]
                s += val
                s0 += val * x0
                s1 += val * x1
                s2 += val * x2
                se += val * (d0 * d0 + d1 * d1 + d2 * d2)
            mass[p] += s
            fm[p, 0] += s0
            fm[p, 1] += s1
            fm[p, 2] += s2
            energy[p] += se
            ksum += s
        kite[e] = ksum


@njit(cache=True)
def _triangle_neighbors(tri, n):  # pragma: no cover - compiled
    """``nbr[t, k]``: the triangle across the edge opposite ``tri[t, k]`` (closed surface)."""
    nt = tri.shape[0]
    # directed edge (p -> q) of triangle t opposite corner k, bucketed by p
    count = np.zeros(n + 1, np.int64)
    for t in range(nt):
        for k in range(3):
            count[tri[t, (k + 1) % 3] + 1] += 1
    for i in range(n):
        count[i + 1] += count[i]
    head = count.copy()
    dst = np.empty(3 * nt, np.int64)
    code = np.empty(3 * nt, np.int64)
    for t in range(nt):
        for k in range(3):
            p = tri[t, (k + 1) % 3]
            pos = head[p]
            head[p] += 1
            dst[pos] = tri[t, (k + 2) % 3]
            code[pos] = 3 * t + k
    nbr = np.full((nt, 3), -1, np.int64)
    ok = True
    for t in range(nt):
        for k in range(3):
            p = tri[t, (k + 1) % 3]
            q = tri[t, (k + 2) % 3]
            found = -1
            for pos in range(count[q], count[q + 1]):
                if dst[pos] == p:
                    found = code[pos] // 3
                    break
            if found < 0:
                ok = False
            nbr[t, k] = found
    return nbr, ok


@njit(cache=True)
def _morton_keys(u):  # pragma: no cover - compiled
    """63-bit Morton (Z-order) keys of unit vectors, 21 bits per coordinate."""
    n = u.shape[0]
    keys = np.empty(n, np.int64)
    scale = float((1 << 21) - 1)
    for i in range(n):
        key = 0
        q0 = int((u[i, 0] + 1.0) * 0.5 * scale)
        q1 = int((u[i, 1] + 1.0) * 0.5 * scale)
        q2 = int((u[i, 2] + 1.0) * 0.5 * scale)
        for b in range(20, -1, -1):
            key = (key << 3) | (((q0 >> b) & 1) << 2) | (((q1 >> b) & 1) << 1) | ((q2 >> b) & 1)
        keys[i] = key
    return keys


def spatial_order(points: np.ndarray) -> np.ndarray:
    """A permutation putting nearby points next to each other (Morton order), ``(n,)``.

    Compiled loops over triangles and edges gather point and vertex data; in a spatially
    coherent order these gathers hit the cache (about 3x faster moments at a million cells).
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    u = pts / np.sqrt(np.einsum("ij,ij->i", pts, pts))[:, None]
    return np.argsort(_morton_keys(u), kind="stable")


def _sort_triangles(tri: np.ndarray, nbr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Renumber triangles by their smallest vertex (locality of the per-edge loops)."""
    order = np.argsort(tri.min(axis=1), kind="stable")
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    return np.ascontiguousarray(tri[order]), np.ascontiguousarray(inv[nbr[order]])


# --------------------------------------------------------------------------- Python layer
class Triangulation:
    """A spherical Delaunay triangulation: oriented triangles and their adjacency.

    Attributes
    ----------
    triangles : (nt, 3) ndarray of int64
        Counter-clockwise seen from outside.
    neighbors : (nt, 3) ndarray of int64
        ``neighbors[t, k]`` is the triangle across the edge opposite ``triangles[t, k]``.
    """

    __slots__ = ("triangles", "neighbors")

    def __init__(self, triangles: np.ndarray, neighbors: np.ndarray) -> None:
        self.triangles = triangles
        self.neighbors = neighbors

    def copy(self) -> "Triangulation":
        return Triangulation(self.triangles.copy(), self.neighbors.copy())


class FastEvaluation(ResidualMeasures):
    """Energy, tangent gradient and cell moments of a generator set (fast path).

    Offers the interface of :class:`sphcvt.sphere.energy.Evaluation` that optimizers use:
    ``points``, ``energy``, ``gradient``, ``moments``, ``residuals``, ``r_max``, ``r_rms``,
    ``grad_scaled``; ``diagram`` builds the full :class:`~sphcvt.sphere.voronoi.SphereVoronoi`
    on first access (slow for large n).

    Attributes
    ----------
    points : (n, 3) ndarray of float
        Generators on the sphere of radius ``moments.radius``.
    energy : float
        Σ_i ∫_{V_i} ρ |x - z_i|^2 dA.
    gradient : (n, 3) ndarray of float
        Tangent gradient ``2 P_i (m_i z_i - M_i)``.
    moments : CellMoments
        Masses, first moments, energies.
    areas : (n,) ndarray of float
        Cell areas (unit^2).
    triangulation : Triangulation or None
        The Delaunay triangulation (None when the core path was used).
    edges : (ne, 2) ndarray of int64 or None
        Delaunay edges ``(i, j)``.
    kite_mass : (ne,) ndarray of float or None
        ``∫_{τ_ij ∪ τ_ji} ρ dA``: the mass of the two fan triangles of each Voronoi edge
        (Hateley, Wei & Chen 2015, eq. 8).
    flips : int
        Edge flips used by the repair (-1: a fresh hull was computed; -2: core path).
    """

    def __init__(self, points, energy, gradient, moments, areas, triangulation, edges,
                 kite_mass, flips, noise, diagram=None, kites=None) -> None:
        self.points = points
        self.energy = float(energy)
        self.gradient = gradient
        self.moments = moments
        self.areas = areas
        self.triangulation = triangulation
        self._edges = edges
        self._kite_mass = kite_mass
        self._kites = kites  # computes (edges, kite_mass) on demand
        self.flips = int(flips)
        self.energy_noise = float(noise)
        self._diagram = diagram
        self._residuals = None

    def _load_kites(self) -> None:
        if self._edges is None and self._kites is not None:
            self._edges, self._kite_mass = self._kites()
            self._kites = None

    @property
    def edges(self):
        """(ne, 2) int64: the Delaunay edges (cell pairs), each once (None on the core path
        until the diagram is built)."""
        self._load_kites()
        return self._edges

    @property
    def kite_mass(self):
        """(ne,) float: ``∫_{τ_ij ∪ τ_ji} ρ dA`` of each edge (Hateley et al., eq. 8)."""
        self._load_kites()
        return self._kite_mass

    @property
    def diagram(self):
        """The full :class:`~sphcvt.sphere.voronoi.SphereVoronoi` (built on first access)."""
        if self._diagram is None:
            from .voronoi import SphereVoronoi

            self._diagram = SphereVoronoi(self.points, radius=self.moments.radius,
                                          check_duplicates=False)
        return self._diagram

    @property
    def cell_areas(self) -> np.ndarray:
        """(n,) float: the cell areas."""
        return self.areas


class Evaluator:
    """Evaluate the CVT energy of successive generator sets, reusing the last triangulation.

    Parameters
    ----------
    density : optional
        ρ (see :func:`sphcvt.density.as_density`); constant densities use closed forms.
    radius : float
        Sphere radius R.
    degree : int, optional
        Quadrature degree for non-constant densities (default 4, as the core).
    repair : bool
        Repair the previous triangulation by edge flips (default); False recomputes the hull
        every time.
    max_flip_fraction : float
        Give up the repair (and compute the hull) after ``max_flip_fraction * n`` flips.

    Notes
    -----
    ``evaluate(points)`` uses the triangulation of the last evaluated set as the starting point
    of the repair; pass ``base=`` to repair from another evaluation's triangulation.  Counts of
    repairs, hulls and flips are in :attr:`stats`.
    """

    def __init__(self, density=None, *, radius: float = 1.0, degree: int | None = None,
                 repair: bool = True, max_flip_fraction: float = 0.25) -> None:
        self.density: Density = as_density(density)
        self.radius = positive_float(radius, name="radius")
        self.degree = DEFAULT_DEGREE if degree is None else positive_int(degree, name="degree")
        self.repair = bool(repair)
        self.max_flip_fraction = positive_float(max_flip_fraction, name="max_flip_fraction")
        self._last: Triangulation | None = None
        self._bary, self._w = triangle_rule(self.degree)
        self._bary = np.ascontiguousarray(self._bary)
        self.stats = {"evaluations": 0, "repairs": 0, "hulls": 0, "core": 0, "flips": 0,
                      "failed_repairs": 0}
        if self.density.is_constant:
            self._value = float(self.density(np.array([[0.0, 0.0, self.radius]]))[0])

    # ----------------------------------------------------------------- triangulations
    def _hull(self, u: np.ndarray) -> Triangulation | None:
        try:
            hull = ConvexHull(u)
        except QhullError:
            return None
        tri = np.ascontiguousarray(hull.simplices, dtype=np.int64)
        nbr = np.ascontiguousarray(hull.neighbors, dtype=np.int64)
        normal = hull.equations[:, :3]
        a, b, c = u[tri[:, 0]], u[tri[:, 1]], u[tri[:, 2]]
        flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), normal) < 0
        tri[flip, 1], tri[flip, 2] = tri[flip, 2].copy(), tri[flip, 1].copy()
        nbr[flip, 1], nbr[flip, 2] = nbr[flip, 2].copy(), nbr[flip, 1].copy()
        counts = np.bincount(tri.ravel(), minlength=len(u))
        if (counts < 3).any() or len(tri) != 2 * len(u) - 4:
            return None
        if not _orientation_ok(u, tri):
            return None  # e.g. points within one hemisphere: the core handles those
        return Triangulation(*_sort_triangles(tri, nbr))

    def _triangulate(self, u: np.ndarray, base: Triangulation | None):
        if self.repair and base is not None and len(base.triangles) == 2 * len(u) - 4:
            if _orientation_ok(u, base.triangles):
                tri = base.copy()
                flips = lawson_flip(u, tri.triangles, tri.neighbors,
                                    int(self.max_flip_fraction * len(u)) + 16, FLIP_TOL)
                if flips >= 0:
                    return tri, flips
            self.stats["failed_repairs"] += 1
        return self._hull(u), -1

    # ----------------------------------------------------------------- evaluation
    def evaluate(self, points: np.ndarray, *,
                 base: FastEvaluation | Triangulation | None = None) -> FastEvaluation:
        """Energy, gradient and moments of ``points`` ((n, 3) on the sphere of ``radius``).

        Parameters
        ----------
        points : (n, 3) ndarray of float
            Generators, already on the sphere (not re-validated: this is the optimizer's
            inner loop).
        base : FastEvaluation or Triangulation, optional
            Repair this triangulation (or this evaluation's) instead of the last one.
        """
        pts = np.ascontiguousarray(points, dtype=np.float64)
        R = self.radius
        u = pts / R
        if isinstance(base, Triangulation):
            start = base
        elif base is not None:
            start = base.triangulation
        else:
            start = self._last
        if start is not None and len(start.triangles) != 2 * len(u) - 4:
            start = None
        self.stats["evaluations"] += 1
        for attempt in range(2):
            triang, flips = self._triangulate(u, start)
            if triang is None:
                break
            out = self._moments(pts, u, triang, flips)
            if out is not None:
                self._last = triang
                if flips >= 0:
                    self.stats["repairs"] += 1
                    self.stats["flips"] += flips
                else:
                    self.stats["hulls"] += 1
                return out
            if flips < 0:
                break
            start = None  # a repaired triangulation that does not cover the sphere once
            self.stats["failed_repairs"] += 1
        return self._core(pts)

    def _core(self, pts: np.ndarray) -> FastEvaluation:
        self.stats["core"] += 1
        self._last = None
        ev = core_evaluate(pts, self.density, radius=self.radius, degree=self.degree)
        vor = ev.diagram
        return FastEvaluation(ev.points, ev.energy, ev.gradient, ev.moments, vor.areas, None,
                              vor.edge_cells, None, -2, self._noise(ev.moments.mass, ev.energy),
                              diagram=vor)

    def _rho(self, x: np.ndarray) -> np.ndarray:
        """ρ at quadrature nodes.  The nodes are finite points on the sphere by construction,
        so only the values are checked (``Density.__call__`` would re-validate the points)."""
        values = np.asarray(self.density.evaluate(x))
        if values.shape != (len(x),):
            return self.density(x)  # let the core produce its error message (or broadcast)
        values = values.astype(np.float64, copy=False)
        lo = values.min() if len(values) else 0.0
        if not np.isfinite(lo) or lo < 0 or not np.isfinite(values.max()):
            return self.density(x)  # raises DensityError with the core's message
        return values

    def _noise(self, mass: np.ndarray, energy: float) -> float:
        """An estimate of the rounding error of the energy (absolute)."""
        R = self.radius
        if self.density.is_constant:  # E = 2 R^2 m - 2 z.M cancels: error ~ eps * 2 R^2 m
            return float(64.0 * _EPS * 2.0 * R * R * np.sum(np.abs(mass)))
        return float(64.0 * _EPS * abs(energy))

    def _moments(self, pts, u, triang: Triangulation, flips: int) -> FastEvaluation | None:
        R = self.radius
        n = len(u)
        v, ok = _circumcentres(u, triang.triangles)
        if not ok:
            return None
        if self.density.is_constant:
            area, fm = _constant_moments_tri(u, v, triang.triangles, triang.neighbors)
            if abs(area.sum() - 4.0 * np.pi) > 1e-8 * 4.0 * np.pi:
                return None
            value = self._value
            mass = value * R * R * area
            M = fm * (value * R**3)
            E = 2.0 * R * R * mass - 2.0 * np.einsum("ij,ij->i", pts, M)
            np.maximum(E, 0.0, out=E)
            areas = area * (R * R)
            edges = kite = None

            def kites():
                uu = pts / R
                e4 = _edges(triang.triangles, triang.neighbors)
                k = np.empty(len(e4))
                _constant_moments(uu, _circumcentres(uu, triang.triangles)[0], e4, k)
                return np.ascontiguousarray(e4[:, 2:4]), k * (value * R * R)
        else:
            edges = _edges(triang.triangles, triang.neighbors)
            kite = np.empty(len(edges))
            mass = np.zeros(n)
            fm = np.zeros((n, 3))
            en = np.zeros(n)
            area = np.zeros(n)
            for lo in range(0, len(edges), _QCHUNK):
                hi = min(lo + _QCHUNK, len(edges))
                nodes, wts = _fan_nodes(u, v, edges, lo, hi, self._bary, self._w)
                m_, q = wts.shape
                rho = self._rho(nodes.reshape(-1, 3) * R).reshape(m_, q)
                _fan_accumulate(u, edges, lo, nodes, rho * wts, mass, fm, en, kite)
            area, _ = _constant_moments(u, v, edges, np.empty(len(edges)))
            if abs(area.sum() - 4.0 * np.pi) > 1e-8 * 4.0 * np.pi:
                return None
            check_not_all_zero(mass, self.density.name)
            mass *= R * R
            M = fm * R**3
            E = en * R**4
            kite *= R * R
            areas = area * (R * R)
            edges = np.ascontiguousarray(edges[:, 2:4])
            kites = None
        grad = 2.0 * (mass[:, None] * pts - M)
        grad -= np.einsum("ij,ij->i", grad, u)[:, None] * u
        mom = CellMoments(mass=mass, first_moment=M, energy=E, points=pts, radius=R)
        energy = float(E.sum())
        return FastEvaluation(pts, energy, grad, mom, areas, triang, edges, kite, flips,
                              self._noise(mass, energy), kites=kites)

    __call__ = evaluate
