"""The mesh norm (covering radius) of a point set on the sphere: sampled and exact.

``h = max_{x ∈ S^2} min_i arccos(x . x_i)`` (radians; Du, Gunzburger & Ju 2003, Section 5).

* :func:`mesh_norm_sampled` -- the paper's estimate: the maximum over M sample points
  (M = 40,000 by default) of the angular distance to the nearest point.  Always <= h, and
  ``h - h_sampled <= h(samples)`` (the covering radius of the sample set itself) by the
  triangle inequality, so it converges as M grows.
* :func:`mesh_norm` -- the exact value from the Voronoi diagram (:class:`SphereVoronoi`).

Why the farthest point is a Voronoi vertex
------------------------------------------
Let ``d(x) = min_i dist(x, x_i)`` and let x* maximise it; the cap of radius ``h = d(x*)`` about
x* contains no point in its interior and has the nearest points ``I = {i : dist(x*, x_i) = h}``
on its boundary.  Suppose ``h < π/2``.  Moving x* by a small tangent step ``v`` changes
``dist(x*, x_i)`` at the rate ``-v . t_i`` (``t_i`` the unit tangent at x* pointing to x_i).
If the ``t_i`` (i in I) lie in an open half-plane -- always so when I has one member -- some
``v`` increases all these distances at once, contradicting maximality.  With two members the
only other possibility is ``t_i = -t_j``: x* is then the midpoint of the short arc x_i x_j
(both distances < π/2), and moving along their bisector increases both distances.  So x* has
three or more nearest points whose directions are in no open half-plane: x* is equidistant from
three or more generators and closer to no other, i.e. it is a vertex of the Voronoi diagram
(the circumcentre of an empty-circle Delaunay triangle).
Hence ``h = max over Voronoi vertices v of dist(v, generators of v)``.

If all the points lie in a closed hemisphere, ``h >= π/2`` and two other kinds of local maxima
can occur: the antipode ``-x_i`` of a point, and the midpoint ``-(x_i + x_j)/|x_i + x_j|`` of
the long arc of a great circle through two neighbours (on their Voronoi edge).  The exact
routine evaluates the true distance from *every* candidate of the three kinds (k-d tree on
chords) and returns the largest, so it is exact in all cases; when ``h < π/2`` the vertices win.
(Conversely the vertex maximum is ``>= π/2`` whenever the points lie in a closed hemisphere:
the outward pole of a hull facet whose plane passes on the far side of the centre is such a
vertex, so the case split is consistent.)

Sets with no diagram
--------------------
Fewer than four distinct points, or points all on one circle, have no spherical Delaunay
triangulation, but their mesh norm is defined: the bisectors of neighbours along the circle are
great circles through its two poles ``±n``, so the poles are the only Voronoi vertices and the
candidates are ``±n``, the antipodes and the long-arc midpoints of neighbours along the circle
(one point: its antipode, ``h = π``).  Points closer than ``tol.hull_resolution`` are counted
once to find the candidates, and the candidates' distances are taken to the points as given:
``h`` is the distance of the point returned, within that resolution of the exact value.

Example: for the regular tetrahedron the Voronoi vertices are the face centres ``-x_opp``, at
angle ``arccos(1/3) ≈ 1.2310`` rad (70.53°) from the three vertices of their face; so
``h = arccos(1/3)`` (``arccos(-1/3) ≈ 109.47°`` is the angle between two vertices).

A hexagonal-like uniform tessellation has ``h sqrt(k) -> sqrt(8 sqrt(3) π / 9) ≈ 2.199``, so
the paper plots ``h (n + 1)`` for ``k = (n + 1)^2``.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree

from ._vectors import tangent_frame
from ._validate import as_flag, check_memory, positive_int, sphere_radius
from .errors import InputError
from .sphere.pointsets import fibonacci
from .sphere.voronoi import (SphereVoronoi, diagram_of, great_circle_angle, on_sphere,
                             one_circle_normal)
from .tolerances import tol

__all__ = ["mesh_norm", "mesh_norm_sampled", "HEXAGONAL_CONSTANT", "DEFAULT_SAMPLES"]

#: ``sqrt(8 sqrt(3) π / 9)``: the limit of ``h sqrt(k)`` for a hexagonal tessellation.
HEXAGONAL_CONSTANT = float(np.sqrt(8.0 * np.sqrt(3.0) * np.pi / 9.0))

#: Flat sets up to this size take every pair and triple as candidates (exact).
SMALL_SET = 40

#: The paper's number of sample points.
DEFAULT_SAMPLES = 40_000


def _angles_to_nearest(tree: cKDTree, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # The angle as atan2 of |q x p| and q . p, accurate at every angle (2 arcsin(chord/2) loses
    # half the digits near pi, where the mesh norm of a small cluster lies).  Near pi chords
    # differ by less than their rounding, so there the nearest of the 8 nearest chords is taken.
    _, idx = tree.query(q, k=1)
    ang = great_circle_angle(q, tree.data[idx])
    far = np.flatnonzero(ang > np.pi - 1e-4)
    if len(far) and tree.n > 1:
        k = min(8, tree.n)
        _, nbr = tree.query(q[far], k=k)
        a = great_circle_angle(np.repeat(q[far], k, axis=0),
                               tree.data[nbr].reshape(-1, 3)).reshape(-1, k)
        j = np.argmin(a, axis=1)
        rows = np.arange(len(far))
        ang[far], idx[far] = a[rows, j], nbr[rows, j]
    return ang, idx



def _unit(points, radius: float, name: str, min_count: int) -> np.ndarray:
    """Points on the sphere of ``radius`` (the package's one on-sphere test), scaled to the
    unit sphere."""
    return on_sphere(points, radius=radius, name=name, min_count=min_count, stacklevel=4) / radius


def mesh_norm_sampled(points, *, samples=DEFAULT_SAMPLES, radius: float = 1.0,
                      return_point: bool = False):
    """The paper's mesh norm estimate: max over sample points of the angle to the nearest point.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Points on the sphere of ``radius``, k >= 1.
    samples : int or (M, 3) array_like of float, optional
        M Fibonacci sample points (default 40,000, the paper's M) or explicit sample points
        (projected to the sphere).
    radius : float, optional
        Sphere radius of ``points``.
    return_point : bool, optional
        Also return the maximising sample point (unit vector).

    Returns
    -------
    float
        ``h_M`` in radians (multiply by ``radius`` for a length); ``h_M <= h``.
    (3,) ndarray, only with ``return_point``
    """
    radius = sphere_radius(radius)
    return_point = as_flag(return_point, name="return_point")
    counted = isinstance(samples, (int, np.integer)) and not isinstance(samples, bool)
    if counted:
        samples = positive_int(samples, name="samples")
        # the samples, their nearest point's index and distance, and their angles
        check_memory(48 * samples, name="samples", what=f"{samples:,} Fibonacci sample points")
    unit = _unit(points, radius, "points", 1)
    if counted:
        y = fibonacci(samples)
    else:
        from ._validate import as_points

        y = as_points(samples, name="samples")
        norms = np.linalg.norm(y, axis=1)
        if (norms == 0).any():
            raise InputError("samples contains points at the origin")
        y = y / norms[:, None]
    ang, _ = _angles_to_nearest(cKDTree(unit), y)
    i = int(np.argmax(ang))
    h = float(ang[i])
    return (h, y[i].copy()) if return_point else h


def mesh_norm(points, *, radius: float = 1.0, diagram: SphereVoronoi | None = None,
              return_point: bool = False):
    """The exact mesh norm (covering radius) from the Voronoi vertices; see the module notes.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Points on the sphere of ``radius``, k >= 1.  Points closer than
        ``tol.hull_resolution * radius`` count once; fewer than four distinct points, or points all
        on one circle, are handled without a diagram (their cells meet at the circle's poles).
    radius : float, optional
        Sphere radius.
    diagram : SphereVoronoi, optional
        The Voronoi diagram of ``points`` on the sphere of ``radius`` if already built
        (checked).
    return_point : bool, optional
        Also return the farthest point (a unit vector).

    Returns
    -------
    float
        h in radians (multiply by ``radius`` for a length).
    (3,) ndarray, only with ``return_point``
    """
    radius = sphere_radius(radius)
    return_point = as_flag(return_point, name="return_point")
    if diagram is None:
        given = _unit(points, radius, "points", 1)
        unit = _distinct(given)
        normal = one_circle_normal(unit) if len(unit) >= 3 else None
        if len(unit) < 4 or normal is not None:
            # distances to the points as given: h is the distance of the point returned
            return _farthest(cKDTree(given), _one_circle_candidates(unit, normal), return_point)
        diagram = SphereVoronoi(unit)
        if len(unit) < len(given):
            tree = cKDTree(given)
            return _farthest(tree, _diagram_candidates(diagram, tree), return_point)
    else:
        diagram = diagram_of(diagram, points, radius)
    tree = cKDTree(diagram.points / diagram.radius)
    return _farthest(tree, _diagram_candidates(diagram, tree), return_point)


def _diagram_candidates(diagram: SphereVoronoi, tree: cKDTree) -> np.ndarray:
    """The Voronoi vertices, and if they reach pi/2 (points in a closed hemisphere) the
    antipodes and the long-arc midpoints of neighbours too (module notes)."""
    cands = [diagram.unit_vertices]
    ang_v, _ = _angles_to_nearest(tree, diagram.unit_vertices)
    if ang_v.max() >= np.pi / 2 - 1e-12:
        unit = diagram.points / diagram.radius
        cands += [-unit, _long_arc_midpoints(unit, diagram.edge_cells)]
    return np.concatenate(cands)


def _long_arc_midpoints(unit: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """``-(x_i + x_j) / |x_i + x_j|`` for the pairs ``(m, 2)`` that are not antipodal."""
    s = unit[pairs[:, 0]] + unit[pairs[:, 1]]
    ns = np.linalg.norm(s, axis=1)
    return -s[ns > 0] / ns[ns > 0][:, None]


def _distinct(unit: np.ndarray) -> np.ndarray:
    """Unit points without repeats: a point closer than ``tol.hull_resolution`` (or
    ``tol.duplicate``) to an earlier kept one is dropped, which moves the mesh norm by at most
    that."""
    limit = max(tol.duplicate, tol.hull_resolution)
    from ._pairs import close_pairs, exact_copies

    first = exact_copies(unit)
    if first is not None:   # exact copies are the same point: the first kept, once
        unit = unit[first == np.arange(len(unit))]
    pairs = close_pairs(unit, limit)
    if not len(pairs):
        return unit
    pairs = pairs[np.lexsort((pairs[:, 0], pairs[:, 1]))]
    keep = np.ones(len(unit), dtype=bool)
    for i, j in pairs.tolist():   # in order of j: keep[i] is final when j is reached
        if keep[i]:
            keep[j] = False       # dropped only next to a kept point (no chains)
    return unit[keep]


def _one_circle_candidates(unit: np.ndarray, normal: np.ndarray | None) -> np.ndarray:
    """The local maxima of the distance for 1--3 points, or points all on one circle.

    Their Voronoi cells are bounded by the bisectors of neighbours along the circle, great
    circles through its two poles ``±n``: the poles are the only Voronoi vertices, so the
    farthest point is a pole, an antipode ``-x_i`` or the long-arc midpoint of two neighbours
    (module notes).
    """
    k = len(unit)
    if k == 1:
        return -unit
    if normal is None:  # k = 2, or rounding hid the plane of three points
        _, _, vt = np.linalg.svd(unit - unit.mean(axis=0) if k >= 3 else unit)
        normal = vt[-1]
    n = normal / np.linalg.norm(normal)
    if k <= SMALL_SET:
        # a handful of points, flat only to the test's tolerance (a tiny cluster's own bulge
        # passes it): every pair's long-arc midpoint and every triple's two circumcentres,
        # the Voronoi vertices whatever the diagram (exact, where the circle's poles were
        # 1.5e-7 off for a cluster 1e-6 wide)
        i, j = np.triu_indices(k, 1)
        pairs = np.stack([i, j], axis=1)
        a, b, c = np.array(list(itertools.combinations(range(k), 3)),
                           dtype=np.int64).reshape(-1, 3).T
        cc = np.cross(unit[b] - unit[a], unit[c] - unit[a])
        norm = np.linalg.norm(cc, axis=1)
        cc = cc[norm > 0] / norm[norm > 0][:, None]
        return np.concatenate([n[None, :], -n[None, :], cc, -cc, -unit,
                               _long_arc_midpoints(unit, pairs)])
    e0, e1 = tangent_frame(n[None, :])
    ang = np.arctan2(unit @ e1[0], unit @ e0[0])
    order = np.argsort(ang, kind="stable")
    pairs = np.stack([order, np.roll(order, -1)], axis=1)
    return np.concatenate([n[None, :], -n[None, :], -unit, _long_arc_midpoints(unit, pairs)])


def _farthest(tree: cKDTree, q: np.ndarray, return_point: bool):
    ang, _ = _angles_to_nearest(tree, q)
    i = int(np.argmax(ang))
    h = float(ang[i])
    return (h, q[i].copy()) if return_point else h
