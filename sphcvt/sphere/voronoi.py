"""Voronoi diagram of points on a sphere, built from the convex hull (STRIPACK-style).

The Delaunay triangulation of points on a sphere is the convex hull of the points.  It is built
by :func:`sphcvt.sphere.delaunay.spherical_delaunay`'s compiled incremental construction (exact
predicates); scipy's qhull (joggled if need be) is the fallback for the rare inputs that
construction refuses.  The Voronoi vertex of a Delaunay triangle is the pole of the triangle's
plane on the *outward* side of the hull, i.e. the circumcentre of the triangle projected to the
sphere.  Using the outward facet normal (and not the normalised circumcentre) keeps the
construction correct when all points lie in one hemisphere: the hull then does not contain the
centre, and the "base" facets of the hull have their (large, but empty) circumcircles on the far
side.

Topology is stored in flat CSR arrays and built without any Python loop over cells: one compiled
walk around every generator's fan of triangles (in the construction's Hilbert-curve point
order, with the triangles sorted by their first vertex along it) gives each cell's cyclic
vertex order, its neighbours, edges and area, so no angular sort is needed and memory is
touched almost in order.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from .._vectors import reject_normal
from .._validate import as_flag, as_points, sphere_radius
from ..errors import DegenerateInputError, InputError, duplicate_pairs_error
from ..tolerances import tol
from ._kernels import empty_circle_violations, orient_triangles, voronoi_cells
from .delaunay import DelaunayRefused, triangulate_unit

__all__ = ["SphereVoronoi", "validate_sphere_points", "on_sphere", "find_duplicates",
           "one_circle_normal", "diagram_of",
           "spherical_triangle_area", "great_circle_angle", "chord_angle"]


def on_sphere(points, *, radius: float = 1.0, normalize: bool = False, name: str = "points",
              min_count: int = 1, stacklevel: int = 3) -> np.ndarray:
    """The package's one on-sphere test: points ``(n, 3)`` on the sphere of ``radius``, a copy.

    Relative norm errors up to ``tol.on_surface`` pass as they are; up to
    ``tol.on_surface_project`` (scipy's ``SphericalVoronoi`` threshold, 1e-6) the points are
    projected with one :class:`~sphcvt.errors.ProjectionWarning`; beyond it they are refused
    unless ``normalize`` (project every point; the origin is refused).  Diagrams, optimizers,
    mesh norms and interpolation all use it, so one point set is accepted by all or none.

    Raises
    ------
    TypeError
        Non-numeric input.
    ValueError
        Wrong shape, too few points, NaN/inf, points off the sphere.
    """
    radius = sphere_radius(radius)
    normalize = as_flag(normalize, name="normalize")
    pts = as_points(points, name=name, min_count=min_count)
    from .._vectors import row_norms

    norms = row_norms(pts)   # points at 1e200 or 1e-200 are no origin
    if normalize:
        # near the origin relative to the set's size (a set scaled by 1e-200 is no origin)
        zero = (norms == 0) | (norms <= tol.zero * float(norms.max()))
        if zero.any():
            raise InputError(
                f"{name} rows {np.flatnonzero(zero)[:5].tolist()} are (near) the origin and "
                "cannot be projected to the sphere"
            )
        return radius * (pts / norms[:, None])
    err = np.abs(norms - radius)
    off = err > tol.on_surface_project * radius
    where = "the unit sphere" if radius == 1.0 else f"the sphere of radius {radius}"
    if off.any():
        i = int(np.flatnonzero(off)[0])
        raise InputError(
            f"{name} must lie on {where}: {int(off.sum())} rows are off "
            f"it (row {i} has norm {float(norms[i])!r}; relative tolerance "
            f"{tol.on_surface_project}); project them first (x * radius / |x|; "
            "SphereVoronoi(normalize=True) and the command line's --normalize do it)"
        )
    near = err > tol.on_surface * radius
    if near.any():  # within scipy's SphericalVoronoi threshold: project, say so once
        import warnings

        from ..errors import ProjectionWarning

        warnings.warn(
            f"{name}: {int(near.sum())} rows are off {where} by up to "
            f"{float(err.max()) / radius:.1e} (relative); projected onto it",
            ProjectionWarning, stacklevel=stacklevel)
        return pts * (radius / norms)[:, None]
    return pts.copy()


def validate_sphere_points(
    points, *, radius: float = 1.0, normalize: bool = False, name: str = "points",
    min_count: int = 4, check_duplicates: bool = True,
) -> np.ndarray:
    """Validate generators on the sphere of radius ``radius`` and return them as float64.

    Parameters
    ----------
    points : (n, 3) array_like of float
        Cartesian coordinates.
    radius : float
        Sphere radius (any length unit; results carry the same unit).
    normalize : bool
        If true, project the points radially onto the sphere instead of requiring them on it.
    name : str
        Argument name used in error messages.
    min_count : int
        Least number of points accepted.
    check_duplicates : bool
        Look for points closer than ``tol.duplicate * radius`` (a KD-tree query).

    Returns
    -------
    (n, 3) ndarray of float64
        The points, on the sphere.

    Raises
    ------
    TypeError
        Non-numeric input.
    ValueError
        Wrong shape, too few points, NaN/inf, points off the sphere (relative norm error above
        ``tol.on_surface_project``), duplicates, or all points on one circle.

    Warns
    -----
    ProjectionWarning
        Points off by more than ``tol.on_sphere`` but at most ``tol.on_surface_project`` (as
        scipy's ``SphericalVoronoi`` accepts) are projected onto the sphere, with one warning.
    """
    radius = sphere_radius(radius)
    pts = on_sphere(points, radius=radius, normalize=normalize, name=name,
                    min_count=min_count)
    if check_duplicates:
        _raise_close_pairs(pts, radius, name)
    normal = one_circle_normal(pts, radius=radius)
    if normal is not None:
        # copies of a few points lie on one circle too: the copies are the clearer diagnosis
        # (ten copies of one point had been "all points lie on one circle")
        _raise_duplicates(find_duplicates(pts, radius=radius), name)
        offset = abs(float(pts.mean(axis=0) @ normal))
        kind = "one great circle" if offset <= tol.on_surface_project * radius else "one circle (a plane)"
        spread = float(np.std((pts - pts.mean(axis=0)) @ normal)) / radius
        raise DegenerateInputError(
            f"all {name} lie on {kind} (within {spread:.1e} of its plane, relative to the "
            "radius); the spherical Delaunay triangulation is not defined"
        )
    return pts


#: Point clouds thinner than this fraction of their extent count as flat (on one circle).
THIN_RELATIVE = 1e-9


def one_circle_normal(pts: np.ndarray, *, radius: float = 1.0) -> np.ndarray | None:
    """The unit normal of the plane of ``pts`` ``(n, 3)`` if they all lie on one circle (one
    plane, to ``tol.coplanar`` relative to ``radius``), else ``None``.

    Points on one plane <=> on one circle: the hull is flat and there is no 2-sphere
    triangulation.  The test is on the smallest principal axis of the cloud.
    """
    centred = pts - pts.mean(axis=0)
    cov = centred.T @ centred / len(pts)
    evals, evecs = np.linalg.eigh(cov)
    normal = evecs[:, 0]
    # the thickness measured along the normal (an eigenvalue is only good to ~eps of the
    # largest, a thickness of ~1e-8): flat to tol.coplanar of the radius, or thinner than
    # THIN_RELATIVE of the cloud's extent (the test on the variances had been a thickness of
    # 1e-6 of it: a band 3e-7 either side of the equator was called "one circle", which
    # scipy and the hull resolve; the diagram's own vertex check refuses what they cannot)
    thickness = float(np.abs(centred @ normal).max())
    extent = float(np.sqrt(max(evals[2], 0.0)))
    if thickness <= tol.coplanar * radius or thickness <= THIN_RELATIVE * extent:
        return normal
    return None


def find_duplicates(points: np.ndarray, *, radius: float = 1.0) -> np.ndarray:
    """Pairs ``(i, j)``, ``i < j``, of points closer than ``tol.duplicate * radius`` (KD-tree).

    Returns
    -------
    (m, 2) ndarray of int64
        Sorted rows, sorted lexicographically.
    """
    from .._pairs import close_pairs

    # copies of one point each paired with its first copy only (close_pairs: 20,000 copies
    # of a row had listed 2e8 pairs, 10 GB)
    return close_pairs(points, tol.duplicate * radius)


def _raise_close_pairs(pts: np.ndarray, radius: float, name: str) -> None:
    """Refuse duplicates (closer than ``tol.duplicate``) and pairs closer than
    ``tol.hull_resolution`` (relative), which no spherical diagram of sphcvt resolves."""
    limit = max(tol.duplicate, tol.hull_resolution)
    from .._pairs import close_pairs

    pairs = close_pairs(pts / radius, limit)
    if not len(pairs):
        return
    _raise_duplicates(find_duplicates(pts, radius=radius), name)
    d = np.linalg.norm(pts[pairs[:, 0]] - pts[pairs[:, 1]], axis=1) / radius
    k = int(np.argmin(d))
    i, j = sorted(int(x) for x in pairs[k])
    raise DegenerateInputError(
        f"{name} rows {i} and {j} are {d[k]:.1e} apart (relative to the radius): closer than "
        f"the convex hull resolves in double precision (sphcvt.tol.hull_resolution = "
        f"{tol.hull_resolution:g}; {len(pairs)} such pairs). Merge or separate such "
        "near-duplicates")


def _raise_duplicates(pairs: np.ndarray, name: str = "points") -> None:
    if len(pairs):
        raise duplicate_pairs_error(name, pairs.tolist(), f"{tol.duplicate} * radius")


def spherical_triangle_area(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Signed area of spherical triangles on the unit sphere (positive when counter-clockwise).

    Uses ``tan(E/2) = det(a, b, c) / (1 + a.b + b.c + c.a)`` (Van Oosterom & Strackee), with
    the determinant evaluated on differences for accuracy on small triangles.

    Parameters
    ----------
    a, b, c : (m, 3) ndarray of float
        Unit vectors, the triangles' corners.

    Returns
    -------
    (m,) ndarray of float
        Signed areas (steradians), in (-2 pi, 2 pi).
    """
    from ..tessellation.engine import sph_tri_areas

    f = np.ascontiguousarray
    return sph_tri_areas(f(a, dtype=float), f(b, dtype=float), f(c, dtype=float))


def triangle_angles(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Spherical angles ``(m, 3)`` (radians) at corners a, b, c of triangles of unit vectors
    ``(m, 3)`` (the angles between the great circles, atan2 of the tangents' cross and dot
    products)."""

    def angle(p, q, r):
        tq, tr = reject_normal(q, p), reject_normal(r, p)
        cr = np.cross(tq, tr)
        return np.arctan2(np.sqrt(np.einsum("ij,ij->i", cr, cr)), np.einsum("ij,ij->i", tq, tr))

    return np.stack([angle(a, b, c), angle(b, c, a), angle(c, a, b)], axis=1)


_NO_NORMALS = np.empty((0, 3))

#: Diagrams whose shortest Delaunay edge is below this multiple of ``tol.hull_resolution``
#: (or that come from qhull's joggled fallback) have their empty-circle property verified.
VERIFY_FACTOR = 100.0

#: Rings of cells around a short edge's ends whose Voronoi vertices are checked against every
#: generator; the candidates are the cells within twice as many rings.
VERIFY_RINGS = 2


def _hull(pts: np.ndarray, options: str | None) -> ConvexHull:
    try:
        return ConvexHull(pts, qhull_options=options)
    except QhullError as exc:
        raise DegenerateInputError(f"qhull could not triangulate the points: {exc}") from exc


class SphereVoronoi:
    """Voronoi diagram of generators on a sphere, with its Delaunay dual.

    Parameters
    ----------
    points : (n, 3) array_like of float
        Generators on the sphere, n >= 4, not all on one circle, no duplicates.
    radius : float, optional
        Sphere radius; every length and area has this unit (areas in unit^2).
    normalize : bool, optional
        Project ``points`` radially to the sphere instead of requiring them on it.
    check_duplicates : bool, optional
        Look for (near-)duplicate generators first (a KD-tree query).  Optimizers that know their
        points are distinct may skip it.

    Attributes
    ----------
    points : (n, 3) ndarray of float
        The generators (projected if ``normalize``).
    radius : float
        Sphere radius.
    triangles : (nt, 3) ndarray of int64
        Delaunay triangles, counter-clockwise seen from outside the sphere.
    vertices : (nt, 3) ndarray of float
        Voronoi vertices on the sphere; vertex ``j`` is the circumcentre of ``triangles[j]``.
    cell_ptr : (n + 1,) ndarray of int64
        CSR offsets: cell ``i`` owns positions ``cell_ptr[i]:cell_ptr[i+1]`` of the arrays below.
    cell_vertices : (nc,) ndarray of int64
        Voronoi vertices of each cell, counter-clockwise seen from outside.
    cell_neighbors : (nc,) ndarray of int64
        ``cell_neighbors[k]`` is the cell across the Voronoi edge from ``cell_vertices[k]`` to
        the next vertex of the same cell (cyclically).
    cell_edges : (nc,) ndarray of int64
        The Voronoi edge index of that same edge.
    edge_cells : (ne, 2) ndarray of int64
        The two cells of each Voronoi edge (= the Delaunay edge), ``edge_cells[:, 0] <
        edge_cells[:, 1]``.
    edge_vertices : (ne, 2) ndarray of int64
        The two Voronoi vertices of each edge, in counter-clockwise order around
        ``edge_cells[:, 0]``.
    areas : (n,) ndarray of float
        Exact spherical areas of the cells (unit^2).

    Notes
    -----
    Co-circular generators (cube, octahedron, lat-lon grids) give several Delaunay triangles
    with the same circumcentre, hence coincident Voronoi vertices and zero-length Voronoi edges;
    the topology stays that of a triangulation (every Voronoi vertex has degree 3).  Areas and
    moments are unaffected.
    """

    def __init__(self, points, *, radius: float = 1.0, normalize: bool = False,
                 check_duplicates: bool = True) -> None:
        self.radius = sphere_radius(radius)
        check_duplicates = as_flag(check_duplicates, name="check_duplicates")
        self.points = validate_sphere_points(
            points, radius=self.radius, normalize=normalize, check_duplicates=False
        )
        try:
            self._build()
        except DegenerateInputError:
            if check_duplicates:  # a clearer diagnosis than a broken triangulation
                _raise_duplicates(find_duplicates(self.points, radius=self.radius))
            raise
        # The nearest neighbour of every generator is a Delaunay neighbour, so duplicates and
        # near-duplicates show up as short Delaunay edges: no KD-tree on the common path.
        if check_duplicates and self._min_edge2 < tol.duplicate**2:
            _raise_duplicates(find_duplicates(self.points, radius=self.radius))
        if self._min_edge2 < tol.hull_resolution**2:
            self._refuse_close()
        if self._joggled or self._min_edge2 < (VERIFY_FACTOR * tol.hull_resolution) ** 2:
            self._verify_delaunay()

    # ------------------------------------------------------------------ construction
    def _edge_lengths_unit(self) -> np.ndarray:
        u = self.points / self.radius
        return np.linalg.norm(u[self.edge_cells[:, 0]] - u[self.edge_cells[:, 1]], axis=1)

    def _verify_delaunay(self) -> None:
        """Check the empty-circle property where the construction may not resolve it.

        Generators closer than ``VERIFY_FACTOR * tol.hull_resolution`` (relative) rise less
        than d²/2 above their neighbours' plane, near the rounding of the points themselves,
        and qhull's joggled fallback is the hull of moved points: a Voronoi vertex could then
        have a generator closer than its own three and cells would overlap.  Two tests, each
        refusing a violation beyond the rounding of the circumcentre (~eps / shortest side),
        naming the closest pair, instead of returning a wrong diagram:

        * every Voronoi vertex against the far corners of its triangle's three neighbours
          (compiled; this local test everywhere is the global one by Delaunay's lemma);
        * against every generator (a KD-tree query) the Voronoi vertices of the cells within
          :data:`VERIFY_RINGS` rings of a short edge's ends, where rounding could leave the
          diagram wrong without a local violation above the slack — every vertex after
          qhull's joggle.
        """
        u = self.points / self.radius
        tri, V = self.triangles, self._unit_vertices
        extra = 1e-9 if self._joggled else 0.0  # qhull's joggle moves points by up to ~1e-10
        short = np.zeros(len(tri), dtype=np.bool_)
        bad = int(empty_circle_violations(tri, self._triangle_nbr, V, u, extra,
                                          VERIFY_FACTOR * tol.hull_resolution, short))
        if self._joggled:
            rows, cand = slice(None), None
        else:
            ends = tri[short].ravel()  # the short edges' ends (and their triangles' third corners)
            near_cells = self._ring_mask(ends, VERIFY_RINGS)
            rows = np.unique(self.cell_vertices[self._csr_positions(np.flatnonzero(near_cells))])
            cand = np.flatnonzero(self._ring_mask(ends, 2 * VERIFY_RINGS))
        T = np.asarray(tri[rows], dtype=np.int64)
        Vr = V[rows]
        own = np.linalg.norm(Vr - u[T[:, 0]], axis=1)
        side = np.minimum.reduce([np.linalg.norm(u[T[:, a]] - u[T[:, b]], axis=1)
                                  for a, b in ((0, 1), (1, 2), (2, 0))])
        # a circumcentre moves by ~ (radial rounding of the corners, ~eps) / (shortest side)
        slack = 1e-13 + 8 * np.finfo(float).eps / np.maximum(side, 1e-300) + extra
        near, _ = cKDTree(u if cand is None else u[cand]).query(Vr, k=1)
        bad += int((own - near > slack).sum())
        if bad:
            self._refuse_close(f"; {bad} Voronoi vertices would be wrong")

    def _csr_positions(self, cells: np.ndarray) -> np.ndarray:
        """CSR positions (into ``cell_vertices`` / ``cell_neighbors``) of ``cells``' rows."""
        starts = self.cell_ptr[cells]
        sizes = self.cell_ptr[cells + 1] - starts
        first = np.cumsum(sizes) - sizes
        return np.repeat(starts - first, sizes) + np.arange(int(sizes.sum()))

    def _ring_mask(self, cells: np.ndarray, rings: int) -> np.ndarray:
        """(n,) bool: ``cells`` and every cell within ``rings`` Delaunay edges of them."""
        mask = np.zeros(self.n_cells, dtype=bool)
        mask[cells] = True
        front = np.unique(cells)
        for _ in range(rings):
            nb = self.cell_neighbors[self._csr_positions(front)]
            front = np.unique(nb[~mask[nb]])
            mask[front] = True
        return mask

    def _refuse_close(self, why: str = "") -> None:
        edge_len = self._edge_lengths_unit()
        k = int(np.argmin(edge_len))
        i, j = (int(x) for x in self.edge_cells[k])
        raise DegenerateInputError(
            f"points {i} and {j} are {edge_len[k]:.1e} apart (relative to the radius): "
            f"closer than the convex hull resolves in double precision (sphcvt.tol."
            f"hull_resolution = {tol.hull_resolution:g}){why}. Merge or separate such "
            "near-duplicates")

    def _build(self) -> None:
        pts = self.points
        self._joggled = False
        unit = pts if self.radius == 1.0 else pts / self.radius
        try:
            tri, nbr, order, upts = triangulate_unit(unit)
            outward = _NO_NORMALS
        except DelaunayRefused:
            # a point inside the hull of the others within rounding: qhull, which joggles
            tri, nbr, outward = self._qhull(unit)
            order = np.arange(len(unit), dtype=np.int64)
            upts = unit
        self._topology(tri, nbr, order, upts, outward)

    def _qhull(self, unit: np.ndarray):
        hull = _hull(unit, None)
        tri, nbr, outward, counts = self._orient(hull, unit)
        if (counts < 3).any():
            # Some generators were dropped from the hull: duplicates, or points that are
            # "coplanar" in qhull's sense (near co-circular).  Duplicates are reported by the
            # caller; otherwise joggle, which keeps every input point a vertex.
            if len(find_duplicates(self.points, radius=self.radius)):
                raise DegenerateInputError("duplicate generators")
            hull = _hull(unit, "QJ")
            self._joggled = True
            tri, nbr, outward, counts = self._orient(hull, unit)
            if (counts < 3).any():
                missing = np.flatnonzero(counts < 3)[:5].tolist()
                dist, _ = cKDTree(unit).query(unit[missing], k=2)
                raise DegenerateInputError(
                    f"points {missing} are not vertices of the Delaunay triangulation: the "
                    f"nearest other generator is {float(dist[:, 1].min()):.1e} away (relative "
                    f"to the radius), too close for the convex hull to resolve in double "
                    f"precision. Merge or separate such near-duplicates"
                )
        return tri, nbr, outward

    @staticmethod
    def _orient(hull: ConvexHull, unit: np.ndarray):
        tri = np.array(hull.simplices, dtype=np.int64, order="C")
        nbr = np.array(hull.neighbors, dtype=np.int64, order="C")
        outward = np.ascontiguousarray(hull.equations[:, :3])
        counts = orient_triangles(tri, nbr, unit, outward)
        return tri, nbr, outward, counts

    def _topology(self, tri: np.ndarray, nbr: np.ndarray, order: np.ndarray,
                  upts: np.ndarray, outward: np.ndarray) -> None:
        (ok, triangles, centres, cell_ptr, cv, cn, ce, ec, ev, areas,
         min_edge2) = voronoi_cells(tri, nbr, order, upts, outward)
        if not ok:
            raise DegenerateInputError("the hull is not a closed triangulated surface")
        self.triangles = triangles
        self._triangle_nbr = nbr  # int32 from the construction: int64 only when asked for
        self._unit_vertices = centres
        self.vertices = centres if self.radius == 1.0 else centres * self.radius
        self.cell_ptr = cell_ptr
        self.cell_vertices = cv
        self.cell_neighbors = cn
        self.cell_edges = ce
        self.edge_cells = ec
        self.edge_vertices = ev
        self._cell_of_pos = None
        self._next_pos = None
        self._min_edge2 = float(min_edge2)
        if self.radius != 1.0:
            areas *= self.radius**2
        self.areas = areas

    # ------------------------------------------------------------------ properties
    @property
    def n_cells(self) -> int:
        """Number of cells (= generators)."""
        return len(self.points)

    @property
    def n_vertices(self) -> int:
        """Number of Voronoi vertices (= Delaunay triangles)."""
        return len(self.triangles)

    @property
    def n_edges(self) -> int:
        """Number of Voronoi edges (= Delaunay edges)."""
        return len(self.edge_cells)

    @property
    def triangle_neighbors(self) -> np.ndarray:
        """(nt, 3) int64: ``triangle_neighbors[t, k]`` is the triangle across the edge opposite
        ``triangles[t, k]`` (the Delaunay adjacency; the convention of
        :class:`sphcvt.sphere.repair.Triangulation`)."""
        if self._triangle_nbr.dtype != np.int64:
            self._triangle_nbr = self._triangle_nbr.astype(np.int64)
        return self._triangle_nbr

    @property
    def cell_sizes(self) -> np.ndarray:
        """(n,) int64: number of vertices (= edges = neighbours) of each cell."""
        return np.diff(self.cell_ptr)

    @property
    def cell_index(self) -> np.ndarray:
        """(nc,) int64: the cell owning each CSR position (``np.repeat`` of the cell ids)."""
        if self._cell_of_pos is None:
            self._cell_of_pos = np.repeat(np.arange(self.n_cells, dtype=np.int64),
                                          self.cell_sizes)
        return self._cell_of_pos

    @property
    def next_position(self) -> np.ndarray:
        """(nc,) int64: CSR position of the next vertex of the same cell, cyclically."""
        if self._next_pos is None:
            nextpos = np.arange(1, len(self.cell_vertices) + 1, dtype=np.int64)
            nextpos[self.cell_ptr[1:] - 1] = self.cell_ptr[:-1]
            self._next_pos = nextpos
        return self._next_pos

    @property
    def unit_vertices(self) -> np.ndarray:
        """(nt, 3) float: Voronoi vertices on the unit sphere."""
        return self._unit_vertices

    def cell(self, i: int) -> np.ndarray:
        """Return the vertex coordinates of cell ``i``, ``(m, 3)``, counter-clockwise."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"cell index must be an integer, got {type(i).__name__}")
        if not 0 <= i < self.n_cells:
            raise IndexError(f"cell index {i} out of range [0, {self.n_cells})")
        return self.vertices[self.cell_vertices[self.cell_ptr[i]:self.cell_ptr[i + 1]]]

    def regions(self) -> list[np.ndarray]:
        """Cells as a list of vertex-index arrays (for interoperability; slow for large n)."""
        return np.split(self.cell_vertices, self.cell_ptr[1:-1])

    def edge_lengths(self) -> np.ndarray:
        """(ne,) float: great-circle lengths of the Voronoi edges (unit of ``radius``)."""
        a = self._unit_vertices[self.edge_vertices[:, 0]]
        b = self._unit_vertices[self.edge_vertices[:, 1]]
        return self.radius * great_circle_angle(a, b)

    def dual_edge_lengths(self) -> np.ndarray:
        """(ne,) float: great-circle distances between the two generators of each edge."""
        u = self.points / self.radius
        return self.radius * great_circle_angle(u[self.edge_cells[:, 0]],
                                                u[self.edge_cells[:, 1]])

    def summary(self) -> dict:
        """Counts and area statistics as a JSON-friendly dict."""
        return {
            "n_cells": self.n_cells,
            "n_vertices": self.n_vertices,
            "n_edges": self.n_edges,
            "radius": self.radius,
            "area_total": float(self.areas.sum()),
            "area_min": float(self.areas.min()),
            "area_max": float(self.areas.max()),
        }

    def __repr__(self) -> str:
        return (f"SphereVoronoi(n_cells={self.n_cells}, n_vertices={self.n_vertices}, "
                f"n_edges={self.n_edges}, radius={self.radius})")


def diagram_of(diagram, points, radius: float, *, name: str = "diagram") -> "SphereVoronoi":
    """``diagram`` if it is a :class:`SphereVoronoi` of ``points`` on the sphere of ``radius``
    (the same rows, to the on-sphere projection tolerance); else a TypeError or InputError
    naming ``name`` (a diagram of other points was used silently, its answers given for
    ``points``)."""
    if not isinstance(diagram, SphereVoronoi):
        raise TypeError(f"{name} must be a SphereVoronoi, got {type(diagram).__name__}")
    radius = sphere_radius(radius)
    if abs(diagram.radius - radius) > 1e-12 * radius:
        raise InputError(f"{name} is on the sphere of radius {diagram.radius!r}, not {radius!r}")
    pts = as_points(points, name="points", min_count=1)
    same = pts.shape == diagram.points.shape and np.allclose(
        pts, diagram.points, rtol=0.0, atol=tol.on_surface_project * radius)
    if not same and pts.shape == diagram.points.shape:   # built with normalize=True from them
        norms = np.linalg.norm(pts, axis=1)
        same = bool((norms > 0).all()) and np.allclose(
            pts * (radius / norms)[:, None], diagram.points, rtol=0.0, atol=1e-12 * radius)
    if not same:
        raise InputError(f"{name} is not the diagram of these points ({len(pts)} given, its "
                         f"{diagram.n_cells} generators differ)")
    return diagram


def great_circle_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Great-circle angle between rows of unit vectors.

    Parameters
    ----------
    a, b : (m, 3) float
        Unit vectors (broadcast against each other).

    Returns
    -------
    (m,) float64
        Radians in [0, π]: ``atan2(|a x (b - a)|, a · b)``, accurate for tiny angles (the cross
        product of the difference keeps its relative accuracy where ``a x b`` cancels) and
        for angles near π.
    """
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    cr = np.cross(a, b - a)
    return np.arctan2(np.sqrt(np.einsum("ij,ij->i", cr, cr)), np.einsum("ij,ij->i", a, b))


def chord_angle(chord) -> np.ndarray:
    """The great-circle angle subtended by a chord of the unit sphere.

    Parameters
    ----------
    chord : float or array of float
        Chord lengths (a KD-tree's distances between unit vectors), clipped to [0, 2].

    Returns
    -------
    float64 array of chord's shape
        Radians, ``2 asin(c / 2)``.
    """
    return 2.0 * np.arcsin(np.clip(np.asarray(chord, dtype=float) / 2.0, 0.0, 1.0))
