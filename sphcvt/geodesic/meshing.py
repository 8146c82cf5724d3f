"""Meshes of the paper's domains for a target edge length ``dx``.

Planar domains are meshed by Shewchuk's Triangle (the ``triangle`` package on PyPI, extra
``geodesic``) with boundary segments of length <= dx, a maximum area of the equilateral
triangle of side dx and a 30 degree minimum angle.  Periodic parameter rectangles (cylinder,
torus) use a structured equilateral-type lattice, which matches across the seams by
construction; the sphere is a subdivided icosahedron.

``dx`` is the target edge length (so Test 1 at dx = 0.004 has about 2e5 nodes); the paper's
Δx is the maximal triangle *area* -- see the notes of issue 15.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import positive_float
from ..errors import InputError
from ..surfaces.polygon import polygon_area
from .mesh import TriMesh

__all__ = ["polygon_mesh", "disk_mesh", "lshape_mesh", "hole_domain_mesh", "rectangle_mesh",
           "periodic_rectangle_mesh", "icosphere_mesh", "load_mesh", "estimate_nodes",
           "MAX_NODES", "LSHAPE", "hole_domain_boundary", "HOLE_AREA", "NODES_SATURATE",
           "check_dx"]

#: refuse meshes beyond this many nodes (memory: about 0.5 kB a node with all buffers)
MAX_NODES = 20_000_000

#: the area of Test 2's domain with a hole (:func:`hole_domain_boundary`)
HOLE_AREA = 2 + np.pi / 4 - 0.04 * np.pi

#: the L-shape [0,1]^2 ∪ [-1,0]x[-1,1] of Test 3 (counter-clockwise)
LSHAPE = np.array([[-1.0, -1.0], [0.0, -1.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [-1.0, 1.0]])


#: :func:`estimate_nodes` saturates here (a dx so small that the count overflows a float)
NODES_SATURATE = 10 ** 18


def estimate_nodes(area: float, dx: float) -> int:
    """Nodes of a mesh of equilateral triangles of side ``dx`` covering ``area``, at most
    :data:`NODES_SATURATE` (so that a tiny ``dx`` -- 1e-155, whose square underflows -- gives
    a huge count, not an OverflowError or a division by zero)."""
    n = float(area) / (math.sqrt(3) / 2) / float(dx) / float(dx) if dx > 0 else math.inf
    if not n < NODES_SATURATE:   # inf and NaN included
        return NODES_SATURATE
    return int(n) + 1


def check_dx(dx, area: float) -> float:
    """``dx`` as a target edge length: a finite number > 0 whose mesh of ``area`` has at
    most :data:`MAX_NODES` nodes (checked before anything the size of the mesh is built),
    or raise InputError naming dx."""
    dx = positive_float(dx, name="dx")
    n = estimate_nodes(area, dx)
    if n > MAX_NODES:
        many = f"about {n:,}" if n < NODES_SATURATE else f"more than {NODES_SATURATE:.0e}"
        raise InputError(f"dx = {dx:g} would make {many} nodes (limit {MAX_NODES:,}); "
                         "use a larger dx")
    return dx


def _resample(poly: np.ndarray, dx: float, closed: bool = True) -> np.ndarray:
    """Split the edges of a polygon into pieces no longer than ``dx`` (corners kept)."""
    out = []
    m = len(poly)
    for i in range(m if closed else m - 1):
        a, b = poly[i], poly[(i + 1) % m]
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / dx - 1e-9)))
        t = np.arange(n)[:, None] / n
        out.append(a + t * (b - a))
    if not closed:
        out.append(poly[-1:])
    return np.concatenate(out)


def polygon_mesh(outer, dx: float, *, holes=(), hole_points=None, resample: bool = True) -> TriMesh:
    """Mesh a polygon with polygonal holes.

    Parameters
    ----------
    outer : (m, 2) float
        Boundary vertices (either orientation).
    dx : float
        Target edge length.
    holes : sequence of (m_i, 2) float
        Hole boundaries.
    hole_points : (h, 2) float, optional
        A point inside each hole (default: the vertex mean of each hole, right for convex holes).
    resample : bool
        Split boundary edges longer than ``dx`` (default True).
    """
    import triangle

    outer = np.asarray(outer, dtype=float)
    area = abs(polygon_area(outer)) - sum(abs(polygon_area(np.asarray(h, float))) for h in holes)
    if not area > 0:
        raise InputError("the domain has no area")
    dx = check_dx(dx, area)
    rings = [outer] + [np.asarray(h, dtype=float) for h in holes]
    verts, segs = [], []
    off = 0
    for ring in rings:
        r = _resample(ring, dx) if resample else ring
        n = len(r)
        verts.append(r)
        segs.append(off + np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1))
        off += n
    geom = {"vertices": np.concatenate(verts), "segments": np.concatenate(segs)}
    if holes:
        hp = (np.array([np.asarray(h, float).mean(axis=0) for h in holes])
              if hole_points is None else np.asarray(hole_points, dtype=float))
        geom["holes"] = hp
    # Triangle's refinement leaves most triangles well below the area bound: 1.6 x the
    # equilateral area makes the mean edge about dx (and the node count about estimate_nodes)
    max_area = 1.6 * np.sqrt(3) / 4 * dx * dx
    out = triangle.triangulate(geom, f"pq30a{max_area:.14f}Q")
    pts, tri = spatial_order(out["vertices"], out["triangles"])
    return TriMesh(pts, tri, dx=dx)


def spatial_order(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Renumber nodes along a Morton (Z-order) curve and triangles by their first node, so that
    neighbours sit close in memory (the march runs about twice as fast on large meshes)."""
    p = np.asarray(points, float)
    bits = 16
    span = max(float(np.ptp(p, axis=0).max()), 1e-300)
    q = ((p - p.min(axis=0)) / span * (2 ** bits - 1)).astype(np.uint64)
    code = np.zeros(len(p), np.uint64)
    for b in range(bits):
        one = np.uint64(1)
        code |= ((q[:, 0] >> np.uint64(b)) & one) << np.uint64(2 * b)
        code |= ((q[:, 1] >> np.uint64(b)) & one) << np.uint64(2 * b + 1)
    perm = np.argsort(code, kind="stable")
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    tri = inv[np.asarray(triangles)]
    tri = tri[np.argsort(tri.min(axis=1), kind="stable")]
    return p[perm], tri


def disk_mesh(dx: float, *, radius: float = 1.0, center=(0.0, 0.0)) -> TriMesh:
    """The disk B(center, radius) (Test 1, Test 5)."""
    radius = positive_float(radius, name="radius")
    dx = check_dx(dx, np.pi * radius * radius)   # before the boundary's O(radius / dx) points
    n = max(8, int(np.ceil(2 * np.pi * radius / dx)))
    th = 2 * np.pi * np.arange(n) / n
    ring = np.asarray(center, float) + radius * np.stack([np.cos(th), np.sin(th)], axis=1)
    return polygon_mesh(ring, dx, resample=False)


def lshape_mesh(dx: float) -> TriMesh:
    """The L-shape [0,1]² ∪ [-1,0]×[-1,1] of Test 3 (area 3)."""
    return polygon_mesh(LSHAPE, dx)


def hole_domain_boundary(dx: float) -> tuple[np.ndarray, np.ndarray]:
    """Outer boundary and hole of Test 2: [0,1]² ∪ [-1,0]² ∪ (B(0,1) ∩ [-1,0]×[0,1]) minus
    B((-0.4, 0.4), 0.2) (area 2 + π/4 - 0.04 π ≈ 2.66)."""
    dx = check_dx(dx, HOLE_AREA)   # before the boundary's O(1 / dx) points
    n_arc = max(4, int(np.ceil((np.pi / 2) / dx)))
    th = np.pi / 2 + (np.pi / 2) * np.arange(n_arc + 1) / n_arc  # (0,1) -> (-1,0)
    arc = np.stack([np.cos(th), np.sin(th)], axis=1)
    corners = _resample(np.array([[-1.0, 0.0], [-1.0, -1.0], [0.0, -1.0], [0.0, 0.0], [1.0, 0.0],
                                  [1.0, 1.0], [0.0, 1.0]]), dx, closed=False)
    outer = np.concatenate([arc[:-1], corners[:-1]])
    n_h = max(8, int(np.ceil(2 * np.pi * 0.2 / dx)))
    th = 2 * np.pi * np.arange(n_h) / n_h
    hole = np.array([-0.4, 0.4]) + 0.2 * np.stack([np.cos(th), np.sin(th)], axis=1)
    return outer, hole


def hole_domain_mesh(dx: float) -> TriMesh:
    """The domain with a hole of Test 2."""
    outer, hole = hole_domain_boundary(dx)
    return polygon_mesh(outer, dx, holes=[hole], hole_points=[[-0.4, 0.4]], resample=False)


def rectangle_mesh(dx: float, *, bounds=(0.0, 1.0, 0.0, 1.0)) -> TriMesh:
    """The rectangle [x0, x1] × [y0, y1] (unstructured)."""
    x0, x1, y0, y1 = (float(b) for b in bounds)
    if not (x1 > x0 and y1 > y0):
        raise InputError(f"bounds must satisfy x0 < x1 and y0 < y1, got {bounds}")
    return polygon_mesh(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), dx)


def periodic_rectangle_mesh(dx: float, *, bounds, periodic=(True, False)) -> TriMesh:
    """A structured mesh of [x0, x1] × [y0, y1] with periodic identification.

    Rows of nodes every dy ≈ (√3/2) dx, every other row shifted by half a spacing (nearly
    equilateral triangles).  Periodic in x always; in y too when ``periodic[1]`` (then the row
    count is even so that the shifted rows match across the seam).
    """
    x0, x1, y0, y1 = (float(b) for b in bounds)
    px, py = (bool(p) for p in periodic)
    if not px:
        raise InputError("periodic_rectangle_mesh needs periodic x (use rectangle_mesh otherwise)")
    Lx, Ly = x1 - x0, y1 - y0
    dx = check_dx(dx, Lx * Ly)
    nx = max(3, int(round(Lx / dx)))
    ny = max(2, int(round(Ly / (np.sqrt(3) / 2 * dx))))
    if py and ny % 2:
        ny += 1
    hx, hy = Lx / nx, Ly / ny
    rows = ny if py else ny + 1
    j, i = np.meshgrid(np.arange(rows), np.arange(nx), indexing="ij")
    shift = 0.5 * (j % 2)
    X = x0 + (i + shift) * hx
    Y = y0 + j * hy
    pts = np.stack([np.mod(X - x0, Lx) + x0, Y], axis=-1).reshape(-1, 2)

    def node(ii, jj):
        return (jj % rows) * nx + (ii % nx)

    tris, locs = [], []
    I = np.arange(nx)
    for jj in range(ny):
        s0, s1 = 0.5 * (jj % 2), 0.5 * ((jj + 1) % 2)
        ya, yb = y0 + jj * hy, y0 + (jj + 1) * hy
        if jj % 2 == 0:   # row jj unshifted, row jj+1 shifted by +hx/2
            ta = [(I, jj, s0), (I + 1, jj, s0), (I, jj + 1, s1)]
            tb = [(I + 1, jj, s0), (I + 1, jj + 1, s1), (I, jj + 1, s1)]
        else:             # row jj shifted, row jj+1 unshifted
            ta = [(I, jj, s0), (I + 1, jj + 1, s1), (I, jj + 1, s1)]
            tb = [(I, jj, s0), (I + 1, jj, s0), (I + 1, jj + 1, s1)]
        for tt in (ta, tb):
            tris.append(np.stack([node(ii, r) for ii, r, _ in tt], axis=1))
            locs.append(np.stack([np.stack([x0 + (ii + s) * hx,
                                            np.full(nx, ya if r == jj else yb)], axis=1)
                                  for ii, r, s in tt], axis=1))
    period = (Lx, Ly if py else 0.0)
    return TriMesh(pts, np.concatenate(tris), loc=np.concatenate(locs), period=period,
                   origin=(x0, y0), dx=dx)


def icosphere_mesh(level: int, *, radius: float = 1.0) -> TriMesh:
    """The icosahedron subdivided ``level`` times, projected to the sphere (10·4^level + 2
    nodes), as a 3-d surface mesh."""
    from ..sphere.pointsets import icosphere

    v, f = icosphere(level)
    return TriMesh(radius * v, f)


def load_mesh(path) -> TriMesh:
    """A mesh from ``.npz`` (arrays ``points`` (n, 2|3) and ``triangles`` (t, 3)) or a mesh
    file (:func:`sphcvt.surfaces._mesh_io.read_polygons`: meshio, VTK's readers, OFF; its
    triangles, quadrilaterals and polygons, fanned).

    Raises
    ------
    FileNotFoundError
        No such file.
    InputError
        An unreadable file, or a mesh that is not a 2-manifold (an edge of three triangles,
        fans of triangles touching at a vertex), with coincident vertices or repeated or flat
        triangles (:func:`sphcvt.surfaces.mesh.validate_mesh`)."""
    from pathlib import Path

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"mesh file {str(path)!r} does not exist")
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = {"points", "triangles"} - set(z.files)
                if missing:
                    raise InputError(f"mesh file {str(path)!r} lacks arrays {sorted(missing)} "
                                     "(needs 'points' and 'triangles')")
                pts, tri = z["points"], z["triangles"]
                pts = np.asarray(pts, dtype=float)
                tri = np.asarray(tri)
        except InputError:
            raise
        except Exception as exc:  # BadZipFile, pickled arrays, corrupt members, ...
            raise InputError(f"mesh file {str(path)!r} is not a readable .npz archive "
                             f"({type(exc).__name__}: {exc})") from None
    else:
        from ..surfaces._mesh_io import read_triangles

        try:
            pts, tri = read_triangles(path)   # polygons triangulated, STL corners welded
        except ImportError:
            raise InputError(f"reading {path.suffix} meshes needs meshio; or give an .npz with "
                             "'points' and 'triangles'") from None
        used = np.unique(tri)
        if len(used) < len(pts):   # drop nodes of other cell types (e.g. gmsh's geometry points)
            remap = np.full(len(pts), -1, np.int64)
            remap[used] = np.arange(len(used))
            pts, tri = pts[used], remap[tri]
    pts = np.asarray(pts, float)
    if pts.ndim == 2 and pts.shape[1] == 3 and np.ptp(pts[:, 2]) == 0:
        pts = pts[:, :2]
    mesh = TriMesh(pts, tri)   # its shape and type checks first
    _check_manifold(mesh.points, mesh.triangles, path)
    return mesh


def _check_manifold(pts: np.ndarray, tri: np.ndarray, path) -> None:
    """The surface backend's mesh check (:func:`sphcvt.surfaces.mesh.validate_mesh`): an edge
    of three triangles, fans touching at a vertex, coincident vertices, repeated or flat
    triangles are refused here as by ``ccvt --surface mesh:FILE``."""
    from ..surfaces.mesh import validate_mesh

    p = np.asarray(pts, float)
    if p.ndim == 2 and p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    if p.ndim != 2 or p.shape[1] != 3 or np.asarray(tri).ndim != 2:
        return   # left to TriMesh's own shape checks
    validate_mesh(p, tri, name=f"mesh {str(path)!r}")
