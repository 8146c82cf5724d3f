"""``sphcvt check`` for grids stored as cell polygons: UGRID, SCRIP and ESMF mesh files.

:func:`check_cell_polygons` checks :class:`~sphcvt.grids.cell_files.CellPolygons` (read by
:func:`~sphcvt.grids.cell_files.read_cell_polygons`) and returns a report of the same shape as
:func:`sphcvt.grids.check.check_mesh`'s (``ok``, ``errors``, ``warnings``, ``checks``,
``mesh``, ``quality``, ``resolution``), so :func:`~sphcvt.grids.check.format_report` prints
either.  Each check is ``{"ok", "severity", "value", "tol", "detail"}``:

``error``
    node indices that are no node, padding inside a cell, cells of fewer than three distinct
    nodes, repeated nodes, cells that are not counter-clockwise (what UGRID, SCRIP for ESMF /
    TempestRemap and the ESMF format prescribe) or of zero area, an edge of more than two
    cells or of two cells that run it the same way, the Euler characteristic and total area
    of a closed sphere (2 and 4 pi: cells that overlap or leave gaps), stored areas off by
    more than 1 % (a wrong unit or a wrong cell), UGRID's other connectivities against the
    faces' nodes, SCRIP's ``grid_dims`` and ``grid_imask``;
``warning``
    stored areas off by more than the file's precision (cells whose edges are not great
    circles, e.g. latitude circles, differ by that much), centres outside their cells,
    unused or coincident nodes, non-convex cells.

Areas are those of spherical polygons with great-circle edges (the sum of signed triangles
from the cell's mean direction, :func:`sphcvt.sphere.voronoi.spherical_triangle_area`), or of
planar polygons for x/y meshes.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import InputError
from ..sphere.voronoi import spherical_triangle_area
from .cell_files import BAD_INDEX, CellPolygons, read_cell_polygons
from .check import _Report, _stats

__all__ = ["check_cell_polygons", "check_grid_file", "cell_areas"]

#: stored-area tolerance by precision class (relative); beyond AREA_ERROR it is an error
AREA_TOLERANCES = {"float64": 1e-6, "float32": 1e-3}
#: stored areas this far off are an error (a wrong unit or the wrong cells), not cells whose
#: edges are not great circles (a 20-degree latitude-longitude cell's band area: 1.9 %)
AREA_ERROR = 0.1
#: stored areas given in m² without a radius fit one; outside this range (m) it is no planet
PLAUSIBLE_RADIUS = (1e5, 1e9)


def _sides(faces: np.ndarray):
    """(face, a, b) of every side of every cell, ``a -> b`` in the cell's order, for faces
    padded at the end with negatives."""
    m, k = faces.shape
    valid = faces >= 0
    n = valid.sum(axis=1)
    j = np.arange(k)[None, :]
    nxt = np.where(j + 1 < n[:, None], j + 1, 0)
    b = np.take_along_axis(faces, nxt, axis=1)
    face = np.broadcast_to(np.arange(m)[:, None], (m, k))
    return face[valid], faces[valid], b[valid], n


#: cells per piece of the per-cell geometry (the temporaries of a 4M-cell grid stay small)
ROWS = 1 << 18


def _by_rows(func, cp: CellPolygons, *extra) -> np.ndarray:
    """``func`` over pieces of ``ROWS`` cells (``extra`` arrays sliced alongside)."""
    m = len(cp.faces)
    if m <= ROWS:
        return func(cp, *extra)
    parts = []
    for a in range(0, m, ROWS):
        piece = CellPolygons(cp.format, cp.nodes, cp.faces[a:a + ROWS], on_sphere=cp.on_sphere)
        parts.append(func(piece, *(x[a:a + ROWS] for x in extra)))
    return np.concatenate(parts)


def cell_areas(cp: CellPolygons) -> np.ndarray:
    """Signed areas of the cells of ``cp`` (steradians on the sphere, unit² on a plane).

    Parameters
    ----------
    cp : CellPolygons
        Cells whose rows hold valid nodes first, then ``-1``.

    Returns
    -------
    (n_face,) float
        Positive for counter-clockwise cells (seen from outside the sphere / from +z); NaN
        for cells with a missing node.
    """
    face, a, b, n = _sides(np.where(cp.faces == BAD_INDEX, -1, cp.faces))
    P = cp.nodes
    c = _centres(cp)
    if cp.on_sphere:
        t = spherical_triangle_area(c[face], P[a], P[b])
    else:
        pa, pb = P[a] - c[face], P[b] - c[face]
        t = 0.5 * (pa[:, 0] * pb[:, 1] - pa[:, 1] * pb[:, 0])
    out = np.bincount(face, weights=t, minlength=len(cp.faces)).astype(float)
    out[n < 3] = np.nan
    return out


def _centres(cp: CellPolygons) -> np.ndarray:
    """The mean of each cell's nodes (projected to the sphere): the fan point of its area."""
    f = np.where(cp.faces >= 0, cp.faces, 0)
    w = (cp.faces >= 0)[..., None]
    s = np.sum(cp.nodes[f] * w, axis=1)
    if cp.on_sphere:
        norm = np.linalg.norm(s, axis=1)
        s = s / np.where(norm > 0, norm, 1.0)[:, None]
    else:
        s = s / np.maximum(w.sum(axis=1), 1)
    return s


def _winding(cp: CellPolygons, points: np.ndarray) -> np.ndarray:
    """Winding number of each cell about ``points[i]`` (gnomonic projection at the point on
    the sphere; 0 where a node lies a quarter circle or more away)."""
    face, a, b, _ = _sides(np.where(cp.faces < 0, -1, cp.faces))
    p = points[face]
    A, B = cp.nodes[a], cp.nodes[b]
    if cp.on_sphere:
        da = np.einsum("ij,ij->i", A, p)
        db = np.einsum("ij,ij->i", B, p)
        far = (da <= 0) | (db <= 0)
        u = A / np.where(da > 0, da, 1.0)[:, None] - p
        v = B / np.where(db > 0, db, 1.0)[:, None] - p
        ang = np.arctan2(np.einsum("ij,ij->i", np.cross(u, v), p), np.einsum("ij,ij->i", u, v))
        ang[far] = np.nan
    else:
        u, v = A - p, B - p
        ang = np.arctan2(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0], u[:, 0] * v[:, 0]
                         + u[:, 1] * v[:, 1])
    w = np.bincount(face, weights=ang, minlength=len(cp.faces)).astype(float) / (2 * np.pi)
    return np.nan_to_num(np.round(w), nan=0.0).astype(int)


def _count_detail(bad: np.ndarray, what: str, limit: int = 5) -> str:
    idx = np.flatnonzero(bad)
    return f"{len(idx)} {what}" + (f" (e.g. cells {idx[:limit].tolist()}, 0-based)"
                                   if len(idx) else "")


def check_grid_file(path: str | os.PathLike, *, rtol: float | None = None) -> dict:
    """Check any grid file ``sphcvt`` reads: an MPAS mesh (:func:`~sphcvt.grids.check.
    check_mesh`), a UGRID, SCRIP or ESMF mesh file (:func:`check_cell_polygons`).

    Parameters
    ----------
    path : str or path
        The NetCDF file.
    rtol : float, optional
        Tolerance of the metric checks (default: chosen from the file's precision).

    Returns
    -------
    dict
        The report, with ``format`` (``"MPAS"``, ``"UGRID"``, ``"SCRIP"``, ``"ESMF"``) and
        ``file``.
    """
    from .cell_files import grid_file_format
    from .check import check_mesh

    path = os.fspath(path)
    kind = grid_file_format(path)
    if not kind:
        raise InputError(f"{path!r} is none of MPAS mesh, UGRID, SCRIP or ESMF mesh (no "
                         "nEdgesOnCell/xCell, mesh_topology variable, grid_corner_lat/lon or "
                         "nodeCoords/elementConn)")
    if kind == "MPAS":
        rep = check_mesh(path, rtol=rtol)   # names the MPAS variables that are missing
        rep["format"] = "MPAS"
        return rep
    rep = check_cell_polygons(read_cell_polygons(path), rtol=rtol)
    rep["file"] = path
    return rep


def check_cell_polygons(cp: CellPolygons, *, rtol: float | None = None) -> dict:
    """Check cell polygons read from a UGRID, SCRIP or ESMF file; see the module docstring.

    Parameters
    ----------
    cp : CellPolygons
        The cells (:func:`~sphcvt.grids.cell_files.read_cell_polygons`).
    rtol : float, optional
        Tolerance of the stored areas against the polygons' (default 1e-6, 1e-3 for
        single-precision coordinates).

    Returns
    -------
    dict
        ``ok``, ``errors``, ``warnings``, ``checks``, ``mesh``, ``format``, ``conventions``,
        ``precision``, ``tolerance``, ``quality``, ``resolution``.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return _check(cp, rtol)


def _check(cp: CellPolygons, rtol) -> dict:
    R = _Report()
    tol = float(rtol) if rtol is not None else AREA_TOLERANCES[cp.precision]
    faces = cp.faces
    m = len(faces)
    n_node = len(cp.nodes)
    finite = np.all(np.isfinite(cp.nodes), axis=1)
    R.add("node_coordinates", bool(finite.all()), "error",
          f"{int(np.sum(~finite))} nodes with non-finite coordinates or |latitude| > 90 deg"
          if not finite.all() else "")
    if not finite.any() or m == 0:
        R.add("cells_have_three_nodes", False, "error",
              f"{m} cells and {int(finite.sum())} nodes with finite coordinates: nothing to "
              "check")
        zeros = np.zeros(m, dtype=int)
        return _finish(R, cp, m, 0, n_node, 0, False, np.full(m, np.nan), zeros,
                       zeros.astype(bool), tol)
    bad = np.any(faces == BAD_INDEX, axis=1)
    one_based = (cp.format == "UGRID" and bool(bad.any()) and n_node > 0
                 and not bool((faces == 0).any()))
    R.add("node_indices_in_range", not bad.any(), "error",
          _count_detail(bad, "cells with a node index that is no node nor the fill value (SCRIP: "
                        "a corner that is no point)")
          + ("; no cell uses node 0 and indices run past the last node (the max index "
             "equals the node count?): 1-based? set start_index = 1 on the connectivity"
             if one_based else ""))
    valid = faces >= 0
    gap = np.any(~valid[:, :-1] & valid[:, 1:], axis=1) & ~bad
    R.add("padding_at_end", not gap.any(), "error",
          _count_detail(gap, "cells with fill values between their nodes"))
    # the cells as read, nodes first (a gap's nodes kept in order) for the geometry checks
    order = np.argsort(~valid, axis=1, kind="stable")
    F = np.take_along_axis(np.where(valid, faces, -1), order, axis=1)
    dead = ~finite
    if len(dead):
        F = np.where((F >= 0) & dead[np.maximum(F, 0)], -1, F)
    cpF = CellPolygons(cp.format, cp.nodes, F, on_sphere=cp.on_sphere)
    ns = (F >= 0).sum(axis=1)
    srt = np.sort(np.where(F >= 0, F, -1 - np.arange(F.shape[1])[None, :]), axis=1)
    repeated = np.any(srt[:, 1:] == srt[:, :-1], axis=1)
    few = ns < 3
    R.add("cells_have_three_nodes", not few.any(), "error",
          _count_detail(few, "cells with fewer than three nodes"))
    R.add("cell_nodes_distinct", not repeated.any(), "error",
          _count_detail(repeated, "cells that visit a node twice"))
    good = ~few & ~repeated & ~bad
    area = _by_rows(cell_areas, cpF)
    if rtol is None and cp.rounding > 0:
        # areas from coordinates rounded to cp.rounding are that uncertain relative to the
        # cell's size (small float32 cells: a few 1e-3)
        pos = np.abs(area[good & np.isfinite(area)])
        size = float(np.sqrt(np.median(pos))) if len(pos) else 0.0
        if size > 0:
            tol = max(tol, 4.0 * cp.rounding / size)
    neg = good & (area < 0)
    zero = good & (area == 0)
    detail = ""
    if neg.any():
        detail = ("every cell is clockwise: the file's orientation is reversed"
                  if neg.sum() == good.sum() else _count_detail(neg, "clockwise cells"))
    R.add("cells_counterclockwise", not neg.any(), "error", detail)
    R.add("cell_areas_positive", not zero.any(), "error", _count_detail(zero, "cells of zero area"))

    # ---------------------------------------------------------------- edges shared by two cells
    face, a, b, _ = _sides(F)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * n_node + hi
    ukey, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    over = cnt > 2
    R.add("edges_of_at_most_two_cells", not over.any(), "error",
          f"{int(over.sum())} edges shared by more than two cells (not a manifold)"
          if over.any() else "")
    dkey = a * n_node + b
    _, dcnt = np.unique(dkey, return_counts=True)
    same = int(np.sum(dcnt > 1))
    R.add("edges_oriented_oppositely", same == 0, "error",
          f"{same} edges run the same way in both of their cells (mixed orientation or "
          "overlapping cells)" if same else "")
    n_edge = len(ukey)
    boundary = int(np.sum(cnt == 1))
    used = np.zeros(n_node, dtype=bool)
    used[F[F >= 0]] = True
    closed = boundary == 0 and not over.any() and m > 0
    if cp.on_sphere and closed:
        chi = int(used.sum()) - n_edge + m
        R.add("euler_characteristic", chi == 2, "error",
              f"V - E + F = {chi}, a closed sphere has 2" if chi != 2 else "", chi, 2)
        total = float(np.nansum(area))
        rel = abs(total / (4 * np.pi) - 1.0)
        R.metric("total_area", rel, 1e-6,
                 f"cells cover {total / np.pi:.9g} pi sr of the sphere's 4 pi (overlaps or "
                 "gaps)" if rel > 1e-6 else "")
    if cp.on_sphere and not closed and boundary and m:
        total = float(np.nansum(np.where(good, area, 0.0)))
        whole = abs(total / (4 * np.pi) - 1.0) < 0.02
        R.add("boundary_on_a_closed_sphere", not whole, "warning",
              f"the cells cover (nearly) the whole sphere ({total / np.pi:.6g} pi sr) but "
              f"{boundary} "
              "edges belong to one cell only: corners that should be one node differ, or "
              "cells do not meet edge to edge" if whole else "")
    unused = int(np.sum(~used))
    R.add("nodes_used", unused == 0, "warning",
          f"{unused} nodes belong to no cell" if unused else "")
    if finite.any():
        from scipy.spatial import cKDTree

        P = cp.nodes[used & finite]
        # SCRIP's corners were merged within 4 roundings: nodes within 8 are suspect there
        # (and explicit nodes within 4); more would flag small float32 cells themselves
        radius = max((8.0 if cp.format == "SCRIP" else 4.0) * cp.rounding, 1e-300)
        pairs = cKDTree(P).query_pairs(radius, output_type="ndarray") \
            if len(P) > 1 else np.empty((0, 2))
        R.add("nodes_distinct", len(pairs) == 0, "warning",
              f"{len(pairs)} pairs of distinct nodes within {radius:.3g} of each other "
              f"({'radians' if cp.on_sphere else 'length units'}; cells that do not share "
              "them are not joined)" if len(pairs) else "")

    # -------------------------------------------------------------------------- stored values
    if cp.area is not None and len(cp.area) == m:
        stored = np.asarray(cp.area, dtype=float)
        fitted = None
        if cp.on_sphere and cp.area_units != "sr":
            unit = 1e6 if cp.area_units == "km2" else 1.0
            if cp.radius:
                scale = cp.radius ** 2 / unit
            else:   # no radius stated: the one that fits the areas best, reported
                ok = good & np.isfinite(stored) & (area > 0) & (stored > 0)
                scale = float(np.sum(stored[ok]) / np.sum(area[ok])) if ok.any() else 0.0
                fitted = float(np.sqrt(scale * unit)) if scale > 0 else 0.0
                scale = scale if scale > 0 else 1.0
            stored = stored / scale
        ok = good & np.isfinite(area) & (area > 0)
        broken = ok & ~(np.isfinite(stored) & (stored > 0))
        r = np.abs(stored[ok] - area[ok]) / area[ok]
        r = np.where(np.isfinite(r), r, np.inf)
        worst = float(r.max(initial=0.0))
        sev = "error" if worst > max(AREA_ERROR, 4 * tol) or broken.any() else "warning"
        detail = ""
        if broken.any():
            detail = f"{int(broken.sum())} stored areas are zero, negative or not finite; "
        if worst > tol:
            detail += (f"stored areas differ from the polygons' by up to {worst:.3g} (median "
                       f"{float(np.median(r)):.3g}); cells whose edges are not great circles "
                       "(e.g. latitude circles) differ by a little, a wrong unit by a factor")
        R.add("stored_areas", bool(worst <= tol and not broken.any()), sev, detail,
              worst, tol)
        if fitted is not None:
            R.checks["stored_areas"]["fitted_radius_m"] = fitted
            lo, hi = PLAUSIBLE_RADIUS
            R.add("stored_area_radius", lo <= fitted <= hi, "warning",
                  "" if lo <= fitted <= hi else
                  f"the stored areas in {cp.area_units} fit a sphere of radius {fitted:.4g} m "
                  "(the file states none): a wrong unit?", fitted)
    if cp.centers is not None and len(cp.centers) == m:
        c = np.asarray(cp.centers, dtype=float)
        okc = good & np.all(np.isfinite(c), axis=1)
        w = _by_rows(_winding, cpF, np.where(okc[:, None], c, 0.0))
        outside = okc & (w != 1)
        if outside.any():   # a centre on one of its corners (a pole row's) is inside
            Fo = np.where(F[outside] >= 0, F[outside], 0)
            d = np.linalg.norm(cp.nodes[Fo] - c[outside][:, None, :], axis=2)
            at = np.any((F[outside] >= 0) & (d <= max(16 * cp.rounding, 1e-12)), axis=1)
            outside[np.flatnonzero(outside)[at]] = False
        R.add("centers_inside_cells", not outside.any(), "warning",
              _count_detail(outside, "cell centres outside their cells"))
    if cp.mask is not None:
        mk = np.asarray(cp.mask)
        badm = ~np.isin(mk, (0, 1))
        R.add("mask_values", not badm.any(), "error",
              f"{int(badm.sum())} mask values other than 0 and 1" if badm.any() else "")
    if cp.n_grid_cells >= 0:
        # an unstructured grid (grid_rank 1) is read whatever its grid_dims say (TempestRemap
        # has written [1]); a structured one must multiply out
        R.add("grid_dims", cp.n_grid_cells == m, "warning" if cp.grid_rank == 1 else "error",
              f"grid_dims multiply to {cp.n_grid_cells}, the file has {m} cells"
              if cp.n_grid_cells != m else "")
    _connectivity(R, cp, F, face, a, b, key, n_node)

    # ---------------------------------------------------------------------------- convexity
    nonconvex = _by_rows(_nonconvex, cpF) & good
    R.add("cells_convex", not nonconvex.any(), "warning",
          _count_detail(nonconvex, "non-convex cells"))
    hint = _radians_hint(cp, finite)
    for name in ("total_area", "stored_areas") if hint else ():
        c = R.checks.get(name)
        if c is not None and not c["ok"]:
            c["detail"] = (c.get("detail", "") + "; " + hint).lstrip("; ")
    return _finish(R, cp, m, n_edge, n_node, boundary, closed, area, ns, good, tol)


def _radians_hint(cp: CellPolygons, finite: np.ndarray) -> str:
    """A hint for area errors when every node, as read (degrees), lies within latitudes
    [-pi/2, pi/2] and longitudes [-pi, 2 pi]: radians read as degrees (a SCRIP file's
    corners without ``units``); ``""`` otherwise."""
    if not cp.on_sphere or not finite.any():
        return ""
    from ..density import xyz_to_lonlat

    lon, lat = xyz_to_lonlat(cp.nodes[finite])
    slack = 1e-6
    if (np.abs(lat) <= np.pi / 2 + slack).all() and (lon >= -np.pi - slack).all() \
            and (lon <= 2 * np.pi + slack).all():
        return ("every node lies within [-pi/2, pi/2] latitude and [-pi, 2 pi] longitude "
                "read as degrees: radians? give the coordinates units = \"radians\"")
    return ""


def _nonconvex(cp: CellPolygons) -> np.ndarray:
    """Cells with a corner that turns clockwise."""
    F = cp.faces
    m, k = F.shape
    n = (F >= 0).sum(axis=1)
    j = np.arange(k)[None, :]
    valid = j < n[:, None]
    nxt = np.take_along_axis(F, np.where(j + 1 < n[:, None], j + 1, 0), axis=1)
    prv = np.take_along_axis(F, np.where(j > 0, j - 1, np.maximum(n[:, None] - 1, 0)), axis=1)
    P = cp.nodes
    cur = np.where(valid, F, 0)
    A, B, C = P[np.maximum(prv, 0)], P[cur], P[np.maximum(nxt, 0)]
    if cp.on_sphere:
        turn = np.einsum("...i,...i->...", np.cross(B - A, C - B), B)
    else:
        u, v = B - A, C - B
        turn = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    return np.any(valid & (turn < 0), axis=1) & (n >= 3)


def _connectivity(R, cp, F, face, a, b, key, n_node) -> None:
    """UGRID's edge_node / face_edge / face_face / edge_face against the cells' nodes."""
    conn = cp.connectivity
    m = len(F)
    if "edge_node" in conn:
        en = conn["edge_node"]
        okrow = np.all(en >= 0, axis=1)
        ekey = np.minimum(en[:, 0], en[:, 1]) * n_node + np.maximum(en[:, 0], en[:, 1])
        ekey = np.where(okrow, ekey, -1)
        faces_keys = np.unique(key)
        listed = np.unique(ekey[okrow])
        ok = bool(okrow.all() and len(listed) == okrow.sum()
                  and np.array_equal(listed, faces_keys))
        missing = len(np.setdiff1d(faces_keys, listed))
        extra = len(np.setdiff1d(listed, faces_keys))
        R.add("edge_node_connectivity", ok, "error",
              "" if ok else f"{missing} cell sides are no listed edge, {extra} listed edges "
              f"are no cell side, {int((~okrow).sum())} edges lack a node, "
              f"{int(okrow.sum() - len(listed))} edges listed twice")
        # the edge index of each side, for face_edge and edge_face
        s = np.argsort(ekey)
        pos = np.minimum(np.searchsorted(ekey[s], key), len(s) - 1)
        side_edge = np.where(ekey[s][pos] == key, s[pos], -1) if len(s) else \
            np.full(len(key), -1, dtype=np.int64)
        if "face_edge" in conn:
            fe = conn["face_edge"]
            mine = np.sort(np.where(fe == BAD_INDEX, BAD_INDEX, np.where(fe >= 0, fe, -1)),
                           axis=1)
            start = np.searchsorted(face, np.arange(m))
            rank = np.arange(len(face)) - start[face]
            if fe.shape[1] >= F.shape[1] and len(fe) == m:
                want = np.full(fe.shape, -1, dtype=np.int64)
                want[face, rank] = side_edge
                bad = np.any(np.sort(want, axis=1) != mine, axis=1)
            else:
                bad = np.ones(m, dtype=bool)
            R.add("face_edge_connectivity", not bad.any(), "error",
                  _count_detail(bad, "cells whose listed edges are not their sides"))
            if not bad.any():
                _side_order(R, "face_edge_order", fe, face, rank, side_edge, m,
                            "edges")
        if "edge_face" in conn:
            ef = conn["edge_face"]
            if len(ef) != len(en) or ef.shape[1] != 2:
                ef = np.full((len(en), 2), BAD_INDEX, dtype=np.int64)   # every edge wrong
            want = np.full((len(ef), 2), -1, dtype=np.int64)
            e = side_edge
            okk = e >= 0
            order = np.lexsort((face[okk], e[okk]))
            ee, ff = e[okk][order], face[okk][order]
            first = np.ones(len(ee), dtype=bool)
            first[1:] = ee[1:] != ee[:-1]
            want[ee[first], 0] = ff[first]
            want[ee[~first], 1] = ff[~first]
            bad = np.any(np.sort(want, axis=1) != np.sort(np.where(ef >= 0, ef, np.where(
                ef == BAD_INDEX, BAD_INDEX, -1)), axis=1), axis=1)
            R.add("edge_face_connectivity", not bad.any(), "error",
                  f"{int(bad.sum())} edges whose listed cells are not the cells on them"
                  if bad.any() else "")
    if "face_face" in conn:
        ffc = conn["face_face"]
        # neighbours across each side: the other face with the same side key
        order = np.argsort(key, kind="stable")
        ks, fs = key[order], face[order]
        nb = np.full(len(key), -1, dtype=np.int64)
        same_next = np.zeros(len(ks), dtype=bool)
        same_next[:-1] = ks[1:] == ks[:-1]
        same_prev = np.zeros(len(ks), dtype=bool)
        same_prev[1:] = ks[1:] == ks[:-1]
        nb_sorted = np.full(len(key), -1, dtype=np.int64)
        nb_sorted[same_next] = fs[np.flatnonzero(same_next) + 1]
        nb_sorted[same_prev] = fs[np.flatnonzero(same_prev) - 1]
        nb[order] = nb_sorted
        start = np.searchsorted(face, np.arange(m))
        rank = np.arange(len(face)) - start[face]
        width = max(ffc.shape[1], F.shape[1])
        want = np.full((m, width), -1, dtype=np.int64)
        want[face, rank] = nb
        have = np.full((m, width), -1, dtype=np.int64)
        have[:, :ffc.shape[1]] = np.where(ffc >= 0, ffc, np.where(ffc == BAD_INDEX, BAD_INDEX,
                                                                  -1))
        bad = np.any(np.sort(want, axis=1) != np.sort(have, axis=1), axis=1) \
            if len(ffc) == m else np.ones(m, dtype=bool)
        R.add("face_face_connectivity", not bad.any(), "error",
              _count_detail(bad, "cells whose listed neighbours are not the cells across "
                            "their sides"))
        if not bad.any():
            _side_order(R, "face_face_order", have, face, rank, nb, m, "neighbours")


def _side_order(R, name, listed, face, rank, per_side, m, what) -> None:
    """Whether each cell lists its edges (or neighbours) in the order of its sides, with one
    alignment for the whole file: entry ``j`` on the side from node ``j`` to ``j + 1``
    (uxarray's and xugrid's derivation), or from node ``j - 1`` to ``j`` (MPAS's
    ``edgesOnCell``, which sphcvt writes).  UGRID 1.0 fixes neither, so this is a warning:
    a rotated or shuffled row would put edge data on the wrong side."""
    listed = np.where(listed >= 0, listed, -1)
    n_side = np.bincount(face, minlength=m)
    prev = np.where(rank > 0, rank - 1, n_side[face] - 1)
    got = listed[face, rank]
    nxt_ok = np.bincount(face, weights=(got == per_side), minlength=m) == n_side
    # the entry at rank j is the side that ends at node j: the side of rank j - 1
    at = np.full(listed.shape, -1, dtype=np.int64)
    at[face, rank] = per_side
    prev_ok = np.bincount(face, weights=(got == at[face, prev]), minlength=m) == n_side
    if prev_ok.all() or nxt_ok.all():
        R.add(name, True, "warning", "")
        return
    mpas = prev_ok.sum() >= nxt_ok.sum()
    bad = ~(prev_ok if mpas else nxt_ok)
    R.add(name, False, "warning",
          _count_detail(bad, f"cells whose {what} are not listed in the order of their sides "
                        "as the other cells' (entry j on the side from node "
                        + ("j - 1 to j)" if mpas else "j to j + 1)")))


def _finish(R, cp, m, n_edge, n_node, boundary, closed, area, ns, good, tol) -> dict:
    from .resolution import MPAS_EARTH_RADIUS

    errors = [k for k, v in R.checks.items() if not v["ok"] and v["severity"] == "error"]
    warnings = [k for k, v in R.checks.items() if not v["ok"] and v["severity"] == "warning"]
    kind = ("planar" if not cp.on_sphere else
            "global sphere" if closed else "sphere with boundaries (regional or culled)")
    info = {"nCells": int(m), "nEdges": int(n_edge), "nVertices": int(n_node),
            "maxEdges": int(ns.max(initial=0)), "kind": kind, "boundary_edges": boundary}
    if cp.radius:
        info["sphere_radius"] = float(cp.radius)
    hist = np.bincount(ns[good])
    quality = {"polygons": {str(k): int(v) for k, v in enumerate(hist) if v}}
    a = area[good & np.isfinite(area) & (area > 0)]
    rep = {"ok": not errors, "errors": errors, "warnings": warnings, "format": cp.format,
           "mesh": info, "conventions": list(cp.notes), "precision": cp.precision,
           "tolerance": tol, "checks": R.checks, "quality": quality}
    if len(a):
        quality["area_ratio_max_min"] = float(a.max() / a.min())
        if cp.on_sphere:
            radius = cp.radius or MPAS_EARTH_RADIUS
            spacing = np.sqrt(a) * radius / 1000.0
            rep["resolution"] = {
                "cell_size_km": _stats(spacing),
                "note": "sqrt of the cell area on a sphere of radius "
                        f"{radius / 1000.0:.6g} km" + ("" if cp.radius else
                                                       " (MPAS's Earth radius: the file "
                                                       "states none)")}
    return rep
