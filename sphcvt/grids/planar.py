"""Planar MPAS meshes for idealised test cases: hexagonal meshes and SCVTs of rectangles.

* :func:`planar_hex_mesh` -- what MPAS-Tools' ``make_planar_hex_mesh`` makes: ``nx`` by ``ny``
  regular hexagons ``dc`` apart (cell ``row * nx + col`` at ``x = dc (col + 1/2)`` on even rows,
  ``dc (col + 1)`` on odd rows, ``y = dc (row + 1) √3 / 2``), periodic in x and/or y; a
  non-periodic direction gets one extra row/column on each side that is then culled, as
  MPAS-Tools does (so ``x_period`` / ``y_period`` are 0 there);
* :func:`planar_scvt` -- a centroidal Voronoi tessellation of a doubly periodic rectangle with a
  density (Lloyd iterations, centroids by a 6-point triangle rule on the cell fans);
* :func:`periodic_planar_mesh` -- the MPAS mesh fields of any generators in a periodic
  rectangle: the Delaunay triangulation of the 3 x 3 tiled copies (scipy's qhull), one image of
  each periodic triangle, then the same connectivity conventions as the spherical meshes
  (:mod:`sphcvt.grids.mpas`): counter-clockwise cells and vertices, ``verticesOnCell(j)`` the
  counter-clockwise end of ``edgesOnCell(j)``, ``n × t · k > 0``, kites, TRiSK weights.

The files carry ``on_a_sphere = "NO"``, ``sphere_radius = 0``, ``is_periodic``, ``x_period``,
``y_period`` (m) and ``latCell`` ... ``lonVertex`` = 0, as MPAS-Tools writes them; they are
written by :func:`sphcvt.grids.mpas.write_mpas` and pass ``sphcvt check``.
"""

from __future__ import annotations

import hashlib

import numpy as np

from .. import __version__
from .._validate import as_flag, as_generator, check_memory, positive_float, positive_int
from ..errors import InputError
from ..tessellation.triangle_rules import triangle_rule
from .mpas import MESH_SPEC, MPASMesh
from .quality import cell_quality, is_obtuse
from .trisk import trisk_weights

__all__ = ["planar_hex_mesh", "periodic_planar_mesh", "planar_scvt", "hex_generators"]

_SQ3 = np.sqrt(3.0)

#: the least memory a planar mesh takes per cell (bytes): the triangulation of the 3 x 3 tiled
#: copies and the MPAS fields (measured peak: 8.6 kB a cell for a 300 x 300 hex mesh; this
#: bound refuses only what cannot fit)
CELL_BYTES = 2048


def _check_cells(n: int, *, name: str) -> None:
    """Refuse a planar mesh of ``n`` cells that cannot fit in memory, naming ``name``."""
    check_memory(CELL_BYTES * n, name=name, what=f"a planar mesh of {n:,} cells")


#: the bytes :func:`hex_generators` takes per cell: the (n, 2) result and its row, column and
#: coordinate temporaries (float64 / int64)
HEX_GENERATOR_BYTES = 64


def hex_generators(nx: int, ny: int, dc: float) -> np.ndarray:
    """Cell centres of MPAS-Tools' planar hex layout (module docstring).

    Parameters
    ----------
    nx, ny : int
        Cells in x and y (>= 1).
    dc : float
        Distance between neighbouring cell centres (finite, > 0, and small enough that the
        farthest centre, about ``dc * max(nx, ny)``, is a finite double).

    Returns
    -------
    (nx * ny, 2) ndarray of float
        Cell ``row * nx + col`` at ``x = dc (col + 1/2)`` on even rows, ``dc (col + 1)`` on odd
        rows, ``y = dc (row + 1) √3 / 2``.

    Raises
    ------
    TypeError
        ``nx`` or ``ny`` not an integer, ``dc`` not a real number.
    sphcvt.errors.InputError
        A count below 1, ``dc`` not finite and positive, coordinates beyond the doubles, or
        more cells than the memory available holds (before anything is allocated).
    """
    nx = positive_int(nx, name="nx")
    ny = positive_int(ny, name="ny")
    dc = positive_float(dc, name="dc")
    if not np.isfinite(dc * (max(nx, ny) + 1)):
        raise InputError(f"dc = {dc:g} is too large for {nx} x {ny} cells: the farthest centre "
                         f"(about dc x {max(nx, ny) + 1}) is not a finite double")
    check_memory(HEX_GENERATOR_BYTES * nx * ny, name="nx and ny",
                 what=f"{nx:,} x {ny:,} = {nx * ny:,} hex cell centres")
    row, col = np.divmod(np.arange(nx * ny), nx)
    x = np.where(row % 2 == 0, dc * (col + 0.5), dc * (col + 1.0))
    y = dc * (row + 1) * _SQ3 / 2.0
    return np.stack([x, y], axis=1)


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _periodic_delaunay(P: np.ndarray, L: np.ndarray):
    """Triangles of the periodic Delaunay triangulation: original indices ``(m, 3)``
    (counter-clockwise) and tile offsets ``(m, 3, 2)`` of their corners."""
    from scipy.spatial import Delaunay

    n = len(P)
    shifts = np.array([(i, j) for j in (-1, 0, 1) for i in (-1, 0, 1)], dtype=np.int64)
    tiled = (P[None, :, :] + shifts[:, None, :] * L[None, None, :]).reshape(-1, 2)
    tri = Delaunay(tiled, qhull_options="Qbb Qc Qz Q12").simplices
    orig = tri % n
    off = shifts[tri // n]  # (m, 3, 2)
    central = (off == 0).all(axis=2).any(axis=1)
    orig, off, tri = orig[central], off[central], tri[central]
    # orient counter-clockwise
    pos = tiled[tri]
    flip = _cross2(pos[:, 1] - pos[:, 0], pos[:, 2] - pos[:, 0]) < 0
    orig[flip] = orig[flip][:, ::-1]
    off[flip] = off[flip][:, ::-1]
    # one image per periodic triangle: rotate so the smallest index comes first and shift it
    # to the central tile; the key is the indices with the others' relative offsets
    k = np.argmin(orig, axis=1)
    rot = (k[:, None] + np.arange(3)[None, :]) % 3
    orig = np.take_along_axis(orig, rot, axis=1)
    off = np.take_along_axis(off, rot[:, :, None], axis=1)
    off = off - off[:, :1, :]
    key = np.concatenate([orig, off[:, 1:, :].reshape(-1, 4)], axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    first = np.sort(first)
    return orig[first], off[first]


def periodic_planar_mesh(points, lx: float, ly: float, *, density=None,
                         history: str | None = None) -> MPASMesh:
    """The MPAS mesh of generators ``points`` ``(n, 2)`` in the periodic rectangle
    ``[0, lx) x [0, ly)`` (m).

    Parameters
    ----------
    points : (n, 2) array_like of float
        Generators (m); wrapped into the rectangle.
    lx, ly : float
        Periods (m).  Every cell must be smaller than half a period.
    density : callable, optional
        ``density(x, y)`` for ``meshDensity`` (normalised to maximum 1); default 1.
    history : str, optional
    """
    lx = positive_float(lx, name="lx")
    ly = positive_float(ly, name="ly")
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 2 or len(P) < 3 or not np.isfinite(P).all():
        raise InputError(f"points must be a finite (n >= 3, 2) array, got shape {P.shape}")
    _check_cells(len(P), name="points")
    L = np.array([lx, ly])
    # cell centres on the closed rectangle are stored as given (MPAS-Tools' hex meshes put the
    # last staggered column at x = lx); the triangulation uses them wrapped into [0, l)
    stored = np.where((P >= 0) & (P <= L), P, np.mod(P, L))
    P = np.mod(P, L)
    n = len(P)
    tri, off = _periodic_delaunay(P, L)
    nt = len(tri)
    cpos = P[tri] + off * L  # (nt, 3, 2) corner positions, consistent images
    # circumcentres
    a, b, c = cpos[:, 0], cpos[:, 1], cpos[:, 2]
    d = 2.0 * _cross2(b - a, c - a)
    ba2 = np.einsum("ij,ij->i", b - a, b - a)
    ca2 = np.einsum("ij,ij->i", c - a, c - a)
    bx, by = (b - a)[:, 0], (b - a)[:, 1]
    cx, cy = (c - a)[:, 0], (c - a)[:, 1]
    ux = (cy * ba2 - by * ca2) / d
    uy = (bx * ca2 - cx * ba2) / d
    V = a + np.stack([ux, uy], axis=1)  # near the triangle, not wrapped

    # ---------------------------------------------------------------- edges
    # side j of triangle t runs from corner j to corner j+1; key (lo, hi, rel. offset)
    sa = tri
    sb = tri[:, [1, 2, 0]]
    oa = off
    ob = off[:, [1, 2, 0]]
    swap = sa > sb
    lo = np.where(swap, sb, sa)
    hi = np.where(swap, sa, sb)
    rel = np.where(swap[..., None], oa - ob, ob - oa)
    if (sa == sb).any():
        raise InputError("the periodic rectangle is too small for these generators (a cell "
                         "meets its own image); use more cells or a larger period")
    key = np.stack([lo, hi, rel[..., 0], rel[..., 1]], axis=2).reshape(-1, 4)
    uniq, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    if (counts != 2).any():
        raise InputError("could not build a periodic triangulation (an edge is not shared by "
                         "two triangles); the generators may be degenerate")
    ne = len(uniq)
    side_edge = inv.reshape(nt, 3)  # edge of side j of each triangle
    # the first appearance defines the orientation: cells (a, b) with the triangle on the left
    order = np.argsort(inv, kind="stable")
    first, second = order[0::2], order[1::2]
    t1, j1 = np.divmod(first, 3)
    t2, _ = np.divmod(second, 3)
    c1, c2 = sa[t1, j1], sb[t1, j1]
    x1 = cpos[t1, j1]
    x2 = cpos[t1, (j1 + 1) % 3]
    edge_cells = np.stack([c1, c2], axis=1)
    # vertex t1 is on the left of c1 -> c2: it is verticesOnEdge(2)
    edge_vertices = np.stack([t2, t1], axis=1)
    # vertex positions of both ends in the image of c1
    shift1 = x1 - P[c1]
    v_left = V[t1] - shift1
    # the image of V[t2] next to edge: t2 contains c1 and c2 too; find c1's corner in t2
    # the corner of t2 that is c1 (the nearest image, should c1 appear twice)
    cand = cpos[t2]  # (ne, 3, 2)
    best = np.zeros(ne, dtype=np.int64)
    bestd = np.full(ne, np.inf)
    for k in range(3):
        is_c1 = tri[t2, k] == c1
        dvec = cand[:, k] - x1
        dist = np.einsum("ij,ij->i", dvec - np.round(dvec / L) * L, dvec - np.round(dvec / L) * L)
        better = is_c1 & (dist < bestd)
        best = np.where(better, k, best)
        bestd = np.where(better, dist, bestd)
    shift2 = cand[np.arange(ne), best] - P[c1]
    v_right = V[t2] - shift2
    xe = 0.5 * (x1 + x2) - shift1
    nvec = (x2 - x1)
    tvec = v_left - v_right
    if (_cross2(nvec, tvec) <= 0).any():
        raise InputError("degenerate periodic triangulation (an edge of zero length)")
    dc = np.linalg.norm(nvec, axis=1)
    dv = np.linalg.norm(tvec, axis=1)

    # ---------------------------------------------------------------- cells
    cells_of = tri.ravel()
    corner = np.tile(np.arange(3), nt)
    t_of = np.repeat(np.arange(nt), 3)
    rel_v = V[t_of] - cpos[t_of, corner]
    ang = np.arctan2(rel_v[:, 1], rel_v[:, 0])
    o = np.lexsort((ang, cells_of))
    cell_sorted = cells_of[o]
    sizes = np.bincount(cells_of, minlength=n)
    if (sizes < 3).any():
        raise InputError("a cell has fewer than 3 vertices; the generators are degenerate")
    ptr = np.concatenate([[0], np.cumsum(sizes)])
    max_edges = int(sizes.max())
    col = np.arange(len(o)) - ptr[cell_sorted]
    tt, kk = t_of[o], corner[o]
    voc = np.full((n, max_edges), -1, dtype=np.int64)
    voc[cell_sorted, col] = tt
    # edge j lies between vertices j-1 and j: side (c, next corner) of triangle t_j
    eoc = np.full((n, max_edges), -1, dtype=np.int64)
    eoc[cell_sorted, col] = side_edge[tt, kk]
    coc = np.full((n, max_edges), -1, dtype=np.int64)
    coc[cell_sorted, col] = tri[tt, (kk + 1) % 3]
    # ---------------------------------------------------------------- vertices
    cov = tri[:, [1, 2, 0]]
    eov = side_edge  # edge j = side (corner j, corner j+1); cell j = corner j+1 between j, j+1
    # kites: (vertex, x_e(j), cell j, x_e(j+1)) in the triangle's images
    corners_next = cpos[:, [1, 2, 0]]
    mids = 0.5 * (cpos + corners_next)  # midpoint of side j (corner j, j+1)
    kites = np.empty((nt, 3))
    for j in range(3):
        cj = corners_next[:, j]  # cell j = corner j+1
        e_j = mids[:, j]
        e_n = mids[:, (j + 1) % 3]
        q = np.stack([V, e_j, cj, e_n], axis=1)
        kites[:, j] = 0.5 * (_cross2(q[:, 0], q[:, 1]) + _cross2(q[:, 1], q[:, 2])
                             + _cross2(q[:, 2], q[:, 3]) + _cross2(q[:, 3], q[:, 0]))
    area_tri = 0.5 * _cross2(cpos[:, 1] - cpos[:, 0], cpos[:, 2] - cpos[:, 0])
    area_cell = np.bincount(cov.ravel(), weights=kites.ravel(), minlength=n)

    f: dict[str, np.ndarray] = {}
    zc, ze, zv = np.zeros(n), np.zeros(ne), np.zeros(nt)
    f["latCell"], f["lonCell"] = zc.copy(), zc.copy()
    f["xCell"], f["yCell"], f["zCell"] = stored[:, 0].copy(), stored[:, 1].copy(), zc.copy()
    f["indexToCellID"] = np.arange(n, dtype=np.int64)
    xe = np.mod(xe, L)
    f["latEdge"], f["lonEdge"] = ze.copy(), ze.copy()
    f["xEdge"], f["yEdge"], f["zEdge"] = xe[:, 0], xe[:, 1], ze.copy()
    f["indexToEdgeID"] = np.arange(ne, dtype=np.int64)
    Vw = np.mod(V, L)
    f["latVertex"], f["lonVertex"] = zv.copy(), zv.copy()
    f["xVertex"], f["yVertex"], f["zVertex"] = Vw[:, 0], Vw[:, 1], zv.copy()
    f["indexToVertexID"] = np.arange(nt, dtype=np.int64)
    f["nEdgesOnCell"] = sizes.astype(np.int64)
    f["edgesOnCell"], f["verticesOnCell"], f["cellsOnCell"] = eoc, voc, coc
    f["cellsOnEdge"], f["verticesOnEdge"] = edge_cells.astype(np.int64), edge_vertices
    f["dcEdge"], f["dvEdge"] = dc, dv
    f["angleEdge"] = np.arctan2(nvec[:, 1], nvec[:, 0])
    f["cellsOnVertex"], f["edgesOnVertex"] = cov.astype(np.int64), eov.astype(np.int64)
    f["kiteAreasOnVertex"], f["areaTriangle"], f["areaCell"] = kites, area_tri, area_cell
    eoe, woe, neoe = trisk_weights(f)
    f["edgesOnEdge"], f["weightsOnEdge"], f["nEdgesOnEdge"] = eoe, woe, neoe
    if density is None:
        f["meshDensity"] = np.ones(n)
    else:
        rho = np.asarray(density(P[:, 0], P[:, 1]), dtype=float)
        f["meshDensity"] = rho / rho.max()
    f["boundaryVertex"] = np.zeros(nt, dtype=np.int64)
    f.update(_planar_quality(f))
    digest = hashlib.sha1(np.ascontiguousarray(P).tobytes()).hexdigest()[:10]
    attrs = {"on_a_sphere": "NO", "sphere_radius": 0.0, "is_periodic": "YES",
             "x_period": float(lx), "y_period": float(ly), "mesh_spec": MESH_SPEC,
             "Conventions": "MPAS", "source": f"sphcvt {__version__}", "file_id": digest,
             "history": history or f"sphcvt periodic planar mesh ({n} cells)"}
    return MPASMesh(radius=0.0, fields=f, attrs=attrs)


def _side_angles(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The angles ``(m, 3)`` opposite the sides ``a``, ``b``, ``c`` of planar triangles, by the
    half-angle formula ``tan(A / 2) = sqrt((s - b)(s - c) / (s (s - a)))`` (accurate near 0
    and π, where the law of cosines' arccos loses half the digits)."""
    s = 0.5 * (a + b + c)

    def one(x, y, z):
        return 2.0 * np.arctan2(np.sqrt(np.maximum((s - y) * (s - z), 0.0)),
                                np.sqrt(np.maximum(s * (s - x), 0.0)))

    return np.stack([one(a, b, c), one(b, c, a), one(c, a, b)], axis=1)


def _planar_quality(f) -> dict:
    cell_q, spacing = cell_quality(f["nEdgesOnCell"], f["edgesOnCell"], f["dvEdge"], f["dcEdge"])
    dct = f["dcEdge"][f["edgesOnVertex"]]
    angles = _side_angles(dct[:, 0], dct[:, 1], dct[:, 2])
    return {"cellQuality": cell_q, "gridSpacing": spacing,
            "triangleQuality": dct.min(axis=1) / dct.max(axis=1),
            "triangleAngleQuality": angles.min(axis=1) / angles.max(axis=1),
            "obtuseTriangle": is_obtuse(angles.max(axis=1)).astype(np.int64)}


def planar_hex_mesh(nx: int, ny: int, dc: float, *, periodic_x: bool = True,
                    periodic_y: bool = True) -> MPASMesh:
    """MPAS-Tools' planar hexagonal mesh (module docstring).

    Parameters
    ----------
    nx, ny : int
        Cells in x and y (``ny`` even, as MPAS-Tools requires for the staggered rows to
        match across the y period; at least 4 and 3 so no cell meets its own image).
    dc : float
        Distance between neighbouring cell centres (m).
    periodic_x, periodic_y : bool, optional
        Periodic directions; a non-periodic one is bounded by culling a row of cells on each
        side.
    """
    nx = positive_int(nx, name="nx", minimum=3)
    ny = positive_int(ny, name="ny", minimum=4)
    if ny % 2:
        raise InputError(f"ny must be even (the hex rows stagger), got {ny}")
    dc = positive_float(dc, name="dc")
    periodic_x = as_flag(periodic_x, name="periodic_x")
    periodic_y = as_flag(periodic_y, name="periodic_y")
    NX = nx if periodic_x else nx + 2
    NY = ny if periodic_y else ny + 2
    _check_cells(NX * NY, name="nx and ny")
    P = hex_generators(NX, NY, dc)
    lx, ly = NX * dc, NY * dc * _SQ3 / 2.0
    mesh = periodic_planar_mesh(P, lx, ly, history=f"sphcvt planar hex mesh nx={nx} ny={ny} "
                                f"dc={dc:g}")
    # exact regular-hexagon metrics (the triangulation's floating-point values agree to 1e-15)
    mesh.attrs.update({"nx": np.int32(nx), "ny": np.int32(ny), "dc": float(dc)})
    if periodic_x and periodic_y:
        return mesh
    from .subset import subset_mesh

    row, col = np.divmod(np.arange(NX * NY), NX)
    cull = np.zeros(NX * NY, dtype=bool)
    if not periodic_x:
        cull |= (col == 0) | (col == NX - 1)
    if not periodic_y:
        cull |= (row == 0) | (row == NY - 1)
    sub, _ = subset_mesh(mesh, ~cull, history="culled the extra boundary rows (non-periodic)",
                         source=mesh.attrs["source"])
    sub.attrs["is_periodic"] = "YES" if (periodic_x or periodic_y) else "NO"
    sub.attrs["x_period"] = float(lx) if periodic_x else 0.0
    sub.attrs["y_period"] = float(ly) if periodic_y else 0.0
    return sub


# ------------------------------------------------------------------------------------ SCVT
def _centroids(mesh: MPASMesh, density, L) -> np.ndarray:
    """Density-weighted centroids of the cells (fans of (centre, v_j, v_j+1)), ``(n, 2)``."""
    f = mesh.fields
    n = mesh.n_cells
    P = np.stack([f["xCell"], f["yCell"]], axis=1)
    V = np.stack([f["xVertex"], f["yVertex"]], axis=1)
    voc = f["verticesOnCell"]
    sizes = f["nEdgesOnCell"]
    used = np.arange(voc.shape[1])[None, :] < sizes[:, None]
    nxt = np.arange(voc.shape[1])[None, :] + 1
    nxt = np.where(nxt >= sizes[:, None], 0, nxt)
    vn = np.take_along_axis(voc, nxt, axis=1)
    cc = np.repeat(np.arange(n)[:, None], voc.shape[1], axis=1)[used]
    c = P[cc]

    def img(x):  # the image of x nearest to the cell centre
        d = x - c
        return c + d - np.round(d / L) * L

    a, b = img(V[voc[used]]), img(V[vn[used]])
    area = 0.5 * _cross2(a - c, b - c)
    mass = np.zeros(n)
    mom = np.zeros((n, 2))
    rule, weights = triangle_rule(4)   # Dunavant's 6 points; weights summing to 1/2
    for bary, w in zip(rule, 2.0 * weights):
        q = bary[0] * c + bary[1] * a + bary[2] * b
        rho = np.ones(len(q)) if density is None else np.asarray(
            density(np.mod(q[:, 0], L[0]), np.mod(q[:, 1], L[1])), dtype=float)
        wm = w * area * rho
        mass += np.bincount(cc, weights=wm, minlength=n)
        mom += np.stack([np.bincount(cc, weights=wm * q[:, k], minlength=n) for k in (0, 1)], 1)
    return mom / mass[:, None]


def planar_scvt(n: int, lx: float, ly: float, *, density=None, iterations: int = 60,
                tol: float = 1e-6, rng=0) -> tuple[MPASMesh, dict]:
    """An SCVT of the doubly periodic rectangle ``[0, lx) x [0, ly)`` (m) with ``n`` cells.

    Lloyd iterations from random generators (drawn with density ``density(x, y)`` by
    rejection); stops after ``iterations`` or when the largest move is below ``tol`` times the
    mean cell width.

    Returns
    -------
    mesh : MPASMesh
        The periodic planar mesh (:func:`periodic_planar_mesh`).
    report : dict
        Iterations, final largest move (relative to the mean width).
    """
    n = positive_int(n, name="n", minimum=16)
    _check_cells(n, name="n")
    lx = positive_float(lx, name="lx")
    ly = positive_float(ly, name="ly")
    iterations = positive_int(iterations, name="iterations", minimum=0)
    tol = float(tol)
    if not (np.isfinite(tol) and tol >= 0):
        raise InputError(f"tol must be a finite number >= 0, got {tol}")
    width = float(np.sqrt(lx) * np.sqrt(ly / n))   # the mean cell width
    if min(lx, ly) < width:
        # a side shorter than a cell: cells would neighbour their own periodic images (a
        # 1 x 1e-300 box had reached qhull's 'initial simplex is flat')
        raise InputError(f"lx = {lx:g} and ly = {ly:g} with n = {n}: the shorter side is less "
                         f"than the mean cell width {width:.3g}; ask for more cells or a "
                         "squarer rectangle")
    rng = as_generator(rng)
    L = np.array([lx, ly])
    if density is not None and not callable(density):
        raise TypeError("density must be callable density(x, y)")
    # rejection sampling of the start
    pts = np.empty((0, 2))
    top = None
    while len(pts) < n:
        cand = rng.random((4 * n, 2)) * L
        if density is None:
            pts = np.concatenate([pts, cand])
            continue
        rho = np.asarray(density(cand[:, 0], cand[:, 1]), dtype=float)
        if not np.isfinite(rho).all() or (rho < 0).any():
            raise InputError("density must return finite values >= 0")
        top = max(top or 0.0, float(rho.max()) * 1.05)
        pts = np.concatenate([pts, cand[rng.random(len(cand)) * top < rho]])
    P = pts[:n]
    h = np.sqrt(lx * ly / n)
    move = np.inf
    it = 0
    for it in range(1, iterations + 1):
        mesh = periodic_planar_mesh(P, lx, ly, density=density)
        new = np.mod(_centroids(mesh, density, L), L)
        d = new - P
        d -= np.round(d / L) * L
        move = float(np.sqrt((d * d).sum(axis=1)).max()) / h
        P = new
        if move < tol:
            break
    mesh = periodic_planar_mesh(P, lx, ly, density=density,
                                history=f"sphcvt planar SCVT ({n} cells, {it} Lloyd iterations)")
    return mesh, {"n_cells": n, "iterations": it, "max_move_relative": move}
