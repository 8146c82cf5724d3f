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

Example: for the regular tetrahedron the Voronoi vertices are the face centres ``-x_opp``, at
angle ``arccos(1/3) ≈ 1.2310`` rad (70.53°) from the three vertices of their face; so
``h = arccos(1/3)`` (``arccos(-1/3) ≈ 109.47°`` is the angle between two vertices).

A hexagonal-like uniform tessellation has ``h sqrt(k) -> sqrt(8 sqrt(3) π / 9) ≈ 2.199``, so
the paper plots ``h (n + 1)`` for ``k = (n + 1)^2``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ._validate import positive_int, sphere_radius
from .errors import InputError
from .sphere.pointsets import fibonacci
from .sphere.voronoi import SphereVoronoi, on_sphere

__all__ = ["mesh_norm", "mesh_norm_sampled", "HEXAGONAL_CONSTANT", "DEFAULT_SAMPLES"]

#: ``sqrt(8 sqrt(3) π / 9)``: the limit of ``h sqrt(k)`` for a hexagonal tessellation.
HEXAGONAL_CONSTANT = float(np.sqrt(8.0 * np.sqrt(3.0) * np.pi / 9.0))

#: The paper's number of sample points.
DEFAULT_SAMPLES = 40_000


def _angles_to_nearest(tree: cKDTree, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    chord, idx = tree.query(q, k=1)
    return 2.0 * np.arcsin(np.clip(chord / 2.0, 0.0, 1.0)), idx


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
    unit = _unit(points, radius, "points", 1)
    if isinstance(samples, (int, np.integer)) and not isinstance(samples, bool):
        y = fibonacci(positive_int(samples, name="samples"))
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
        Points on the sphere of ``radius``, k >= 4, not all on one circle, no duplicates.
    radius : float, optional
        Sphere radius.
    diagram : SphereVoronoi, optional
        The Voronoi diagram of ``points`` if already built.
    return_point : bool, optional
        Also return the farthest point (a unit vector).

    Returns
    -------
    float
        h in radians (multiply by ``radius`` for a length).
    (3,) ndarray, only with ``return_point``
    """
    radius = sphere_radius(radius)
    if diagram is None:
        diagram = SphereVoronoi(points, radius=radius)
    elif not isinstance(diagram, SphereVoronoi):
        raise TypeError(f"diagram must be a SphereVoronoi, got {type(diagram).__name__}")
    unit = diagram.points / diagram.radius
    tree = cKDTree(unit)
    cands = [diagram.unit_vertices]
    ang_v, _ = _angles_to_nearest(tree, diagram.unit_vertices)
    if ang_v.max() >= np.pi / 2 - 1e-12:
        # points in a closed hemisphere: antipodes and long-arc midpoints of neighbours too
        s = unit[diagram.edge_cells[:, 0]] + unit[diagram.edge_cells[:, 1]]
        ns = np.linalg.norm(s, axis=1)
        mids = -s[ns > 0] / ns[ns > 0][:, None]
        cands += [-unit, mids]
    q = np.concatenate(cands)
    ang, _ = _angles_to_nearest(tree, q)
    i = int(np.argmax(ang))
    h = float(ang[i])
    return (h, q[i].copy()) if return_point else h
