"""Reading grid files that store cells as polygons of nodes: UGRID, SCRIP and ESMF meshes.

Other tools hand climate modellers their grids in these formats (uxarray, xugrid, MDAL write
UGRID; ESMF, TempestRemap, CDO and NCL write SCRIP; ``ESMF_Scrip2Unstruct`` writes the ESMF
unstructured format).  :func:`read_cell_polygons` reads any of them into one
:class:`CellPolygons` -- node positions and the nodes of every cell, 0-based, padded with
``-1`` -- for :func:`sphcvt.grids.check_cells.check_cell_polygons`.  What the file does not
follow (a missing ``units`` attribute, 1-based indices without ``start_index``, ...) is read as
the format's documented default and noted in ``notes``; what makes the grid unreadable (no
coordinates, an unknown angle unit, a connectivity of the wrong shape) raises
:class:`~sphcvt.errors.InputError` naming the variable.

Conventions read
----------------
UGRID-1.0
    the first variable with ``cf_role = "mesh_topology"`` and ``topology_dimension = 2``;
    ``node_coordinates`` (longitude/latitude by ``standard_name``, ``units`` or name; x/y in
    metres: a planar mesh); ``face_node_connectivity`` with ``start_index`` (default 0) and
    ``_FillValue``, transposed when its first dimension is not the face dimension; optional
    ``face_coordinates``, ``edge_node_connectivity``, ``face_edge_connectivity``,
    ``face_face_connectivity``, ``edge_face_connectivity``; a face variable whose
    ``standard_name`` is ``cell_area`` or whose name ends in ``area`` as the stored areas.
SCRIP
    ``grid_corner_lat/lon (grid_size, grid_corners)`` with ``units`` degrees or radians
    (default degrees); corners are merged into nodes by position (bitwise equal, then within
    :data:`MERGE_RADIUS` of the file's precision); repeated consecutive corners (the SCRIP
    padding, a cell's corners at a pole) count once; ``grid_center_lat/lon``, ``grid_area``
    (radian², or m² with ``units``), ``grid_imask``, ``grid_dims``.
ESMF unstructured
    ``nodeCoords (nodeCount, coordDim)`` in degrees (``units``), ``elementConn`` with
    ``start_index`` (default 1, the format's) and ``numElementConn``; optional
    ``centerCoords``, ``elementArea``, ``elementMask``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..density import _lonlat_to_xyz
from ..errors import InputError

__all__ = ["CellPolygons", "read_cell_polygons", "grid_file_format", "MERGE_RADIUS",
           "BAD_INDEX"]

#: variables only an MPAS mesh has (with some missing, the file is still read as one)
MPAS_MARKERS = frozenset({"nEdgesOnCell", "xCell", "latCell", "cellsOnCell", "verticesOnCell"})

#: a node index in the file that is neither a node nor the fill value (kept for the check)
BAD_INDEX = -2

#: SCRIP corners closer than this many roundings of their stored angles are one node
MERGE_RADIUS = 4.0


@dataclass
class CellPolygons:
    """Cells as polygons of nodes, read from a grid file.

    Attributes
    ----------
    format : str
        ``"UGRID"``, ``"SCRIP"`` or ``"ESMF"``.
    nodes : (n_node, 3) float
        Unit vectors on the sphere, or ``(x, y, 0)`` in the file's length unit on a plane.
    faces : (n_face, k) int64
        The nodes of every cell in the file's order, 0-based, padded with ``-1``;
        :data:`BAD_INDEX` where the file holds an index that is no node.
    on_sphere : bool
        Longitude/latitude coordinates (else planar x/y).
    radius : float or None
        The sphere radius the file states (metres), if it states one.
    centers : (n_face, 3) float or None
        The cell centres the file stores (unit vectors, or planar points).
    area : (n_face,) float or None
        The cell areas the file stores, in ``area_units``.
    area_units : str
        ``"sr"`` (radian², unit sphere), ``"m2"`` or ``"km2"``; planar: the file's unit².
    mask : (n_face,) int or None
        SCRIP ``grid_imask`` / ESMF ``elementMask``.
    connectivity : dict of str to (m, k) int64
        UGRID's other connectivities, 0-based, ``-1`` fill (``BAD_INDEX`` as above).
    notes : list of str
        Conventions the file does not follow, read as the format's defaults.
    precision : str
        ``"float32"`` when the node coordinates are stored in single precision.
    n_grid_cells : int
        SCRIP's ``grid_dims`` product (``-1`` when absent).
    grid_rank : int
        SCRIP's ``grid_rank`` dimension (``-1`` when absent).
    rounding : float
        The rounding of the stored node coordinates (radians on the unit sphere, the file's
        unit on a plane): the scale of the tolerances.
    """

    format: str
    nodes: np.ndarray
    faces: np.ndarray
    on_sphere: bool = True
    radius: float | None = None
    centers: np.ndarray | None = None
    area: np.ndarray | None = None
    area_units: str = "sr"
    mask: np.ndarray | None = None
    connectivity: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    precision: str = "float64"
    n_grid_cells: int = -1
    grid_rank: int = -1
    rounding: float = 0.0


# ======================================================================================= helpers
def _attr(var, name: str, default=None):
    try:
        return var.getncattr(name) if name in var.ncattrs() else default
    except (UnicodeDecodeError, OSError, RuntimeError):
        return default


def _text(value) -> str:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    return str(value).strip() if value is not None else ""


def _read(ds, path: str, name: str, *, ndim: int | None = None) -> np.ndarray:
    if name not in ds.variables:
        raise InputError(f"{path!r}: variable {name!r} is missing")
    var = ds.variables[name]
    if var.dtype.kind not in "iuf":
        raise InputError(f"{path!r}: variable {name} has type {var.dtype}, expected numbers")
    if ndim is not None and var.ndim != ndim:
        raise InputError(f"{path!r}: variable {name} has {var.ndim} dimension(s) "
                         f"{var.dimensions}, expected {ndim}")
    var.set_auto_maskandscale(False)
    return np.asarray(var[:])


def _angle_factor(var, name: str, notes: list, path: str) -> float:
    """Radians per stored unit of an angle variable (its ``units``; degrees if none)."""
    units = _text(_attr(var, "units")).lower()
    if not units:
        notes.append(f"{name} has no units attribute: read as degrees")
        return np.pi / 180.0
    if units.startswith("degree") or units in ("deg", "degrees_east", "degrees_north"):
        return np.pi / 180.0
    if units.startswith("radian") or units == "rad":
        return 1.0
    raise InputError(f"{path!r}: variable {name} has units {units!r}; expected degrees or "
                     "radians")


def _eps(a) -> float:
    a = np.asarray(a)
    return float(np.finfo(a.dtype).eps) if a.dtype.kind == "f" else float(np.finfo(float).eps)


def _lonlat_xyz(lon: np.ndarray, lat: np.ndarray, f_lon: float, f_lat: float) -> np.ndarray:
    """Unit vectors of longitudes/latitudes stored in units of ``f`` radians; NaN rows where a
    coordinate is not finite or the latitude lies beyond +-90 degrees by more than the
    rounding of its stored type (a float32 pi/2 is 1.5707964, above pi/2: clamped)."""
    la = np.asarray(lat, dtype=float) * f_lat
    slack = 8.0 * _eps(lat) * (np.pi / 2)
    beyond = np.abs(la) > np.pi / 2 + slack
    xyz = _lonlat_to_xyz(np.degrees(np.asarray(lon, dtype=float) * f_lon),
                        np.degrees(np.clip(la, -np.pi / 2, np.pi / 2)))
    xyz[beyond] = np.nan
    return xyz


def _indices(raw: np.ndarray, *, start: int, fill, n: int) -> np.ndarray:
    """0-based int64 indices of ``raw``: ``-1`` for the fill value (and any negative value
    below ``start`` that equals a common fill), :data:`BAD_INDEX` for values that are no
    index in ``[0, n)``."""
    raw = np.asarray(raw)
    if raw.dtype.kind == "f":
        ok = np.isfinite(raw) & (raw == np.round(raw)) & (np.abs(raw) < 2.0 ** 62)
        vals = np.where(ok, raw, 2 ** 62).astype(np.int64)     # a non-integer: no index
        is_fill = ~np.isfinite(raw)
    else:
        vals = raw.astype(np.int64)
        is_fill = np.zeros(raw.shape, dtype=bool)
    if fill is not None:
        try:
            is_fill |= raw == np.asarray(fill).astype(raw.dtype).item()
        except (TypeError, ValueError, OverflowError):
            pass
    # below start_index: the usual fills (-1, -999, the netCDF default fill) read as padding
    is_fill |= (vals < start) & ((vals == -1) | (vals == start - 1) | (vals < -2 ** 30))
    idx = vals - start
    out = np.where((idx >= 0) & (idx < n), idx, BAD_INDEX)
    out[is_fill] = -1
    return out.astype(np.int64)


def _precision(*arrays) -> str:
    return "float32" if any(np.asarray(a).dtype == np.float32 for a in arrays) else "float64"


def grid_file_format(path: str | os.PathLike) -> str:
    """``"MPAS"``, ``"UGRID"``, ``"SCRIP"``, ``"ESMF"`` or ``""`` for a NetCDF file (a file
    with the MPAS mesh variables, or with some of them and none of the other formats, is
    ``"MPAS"``).

    Raises
    ------
    FileNotFoundError, InputError
        No such file; not a readable NetCDF file.
    """
    ds = _open(path)
    with ds:
        return _format_of(ds)


def _format_of(ds) -> str:
    from .mpas import REQUIRED

    names = set(ds.variables)
    if all(v in names for v in REQUIRED):
        return "MPAS"
    if {"grid_corner_lat", "grid_corner_lon"} <= names:
        return "SCRIP"
    if {"nodeCoords", "elementConn"} <= names:
        return "ESMF"
    for var in ds.variables.values():
        if _text(_attr(var, "cf_role")) == "mesh_topology":
            return "UGRID"
    if MPAS_MARKERS & names:   # an MPAS mesh with variables missing: its check names them
        return "MPAS"
    return ""


def _open(path):
    import netCDF4

    from .netcdf_guard import probe_open

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"grid file {path!r} does not exist")
    if os.path.isdir(path):
        raise InputError(f"{path!r} is a folder, not a grid file")
    probe_open(path, what="grid file")
    try:
        return netCDF4.Dataset(path, "r")
    except (OSError, RuntimeError, ValueError, KeyError, IndexError, OverflowError) as exc:
        raise InputError(f"{path!r} is not a readable NetCDF file ({exc})") from None


def read_cell_polygons(path: str | os.PathLike) -> CellPolygons:
    """Read a UGRID, SCRIP or ESMF unstructured grid file into :class:`CellPolygons`.

    Parameters
    ----------
    path : str or path
        The NetCDF file.

    Raises
    ------
    FileNotFoundError
        No such file.
    InputError
        Not a readable NetCDF file, none of the three formats (an MPAS mesh is named as
        such), or a variable the format needs missing or malformed.
    """
    path = os.fspath(path)
    ds = _open(path)
    try:
        with ds:
            kind = _format_of(ds)
            if kind == "MPAS":
                raise InputError(f"{path!r} is an MPAS mesh (check it with "
                                 "sphcvt.grids.check.check_mesh)")
            reader = {"UGRID": _read_ugrid, "SCRIP": _read_scrip, "ESMF": _read_esmf}.get(kind)
            if reader is None:
                raise InputError(f"{path!r} is none of MPAS mesh, UGRID, SCRIP or ESMF mesh "
                                 "(no mesh_topology variable, grid_corner_lat/lon or "
                                 "nodeCoords/elementConn)")
            from .netcdf_guard import check_netcdf_sizes

            check_netcdf_sizes(ds, path, list(ds.variables))
            return reader(ds, path)
    except (RuntimeError, OSError, UnicodeDecodeError, KeyError) as exc:
        raise InputError(f"{path!r} cannot be read ({type(exc).__name__}: {exc})") from None


# ========================================================================================= UGRID
def _ugrid_topology(ds, path: str):
    tops = [(n, v) for n, v in ds.variables.items()
            if _text(_attr(v, "cf_role")) == "mesh_topology"]
    two = []
    for name, var in tops:
        try:
            dim = int(np.asarray(_attr(var, "topology_dimension", -1)).ravel()[0])
        except (TypeError, ValueError, IndexError):
            dim = -1
        if dim == 2:
            two.append((name, var))
    if not two:
        raise InputError(f"{path!r}: no 2-D UGRID mesh topology (mesh_topology variables "
                         f"{[n for n, _ in tops]} have no topology_dimension = 2)")
    return two


def _split_names(value, what: str, path: str, ds) -> list[str]:
    names = _text(value).split()
    missing = [n for n in names if n not in ds.variables]
    if not names or missing:
        raise InputError(f"{path!r}: the mesh topology's {what} names {names or 'nothing'}"
                         + (f"; missing: {missing}" if missing else ""))
    return names


def _lonlat_pair(ds, names: list[str], path: str, what: str):
    """(lon name, lat name) of a coordinate pair, or None when it is planar x/y."""
    lon = lat = None
    angular = []
    for n in names:
        v = ds.variables[n]
        sn = _text(_attr(v, "standard_name")).lower()
        units = _text(_attr(v, "units")).lower()
        if sn in ("longitude", "grid_longitude") or units in ("degrees_east", "degree_east",
                                                               "degrees_e") \
                or (not sn and n.lower().split("_")[-1].startswith("lon")):
            lon = n
        elif sn in ("latitude", "grid_latitude") or units in ("degrees_north", "degree_north",
                                                               "degrees_n") \
                or (not sn and n.lower().split("_")[-1].startswith("lat")):
            lat = n
        if units.startswith(("degree", "radian")) or units in ("deg", "rad"):
            angular.append(n)
    if lon and lat:
        return lon, lat
    if len(angular) >= 2 and len(names) >= 2:   # angles without names: UGRID's x, y order
        return angular[0], angular[1]
    if len(names) >= 2:
        return None
    raise InputError(f"{path!r}: the mesh topology's {what} {names} are not a coordinate pair")


def _ugrid_connectivity(ds, path: str, topo, attr: str, first_dim: str | None, n_index: int,
                        notes: list, *, required: bool = False):
    name = _text(_attr(topo, attr))
    if not name:
        if required:
            raise InputError(f"{path!r}: the mesh topology has no {attr}")
        return None
    if name not in ds.variables:
        raise InputError(f"{path!r}: {attr} names {name!r}, which is not in the file")
    var = ds.variables[name]
    raw = _read(ds, path, name, ndim=2)
    if first_dim and var.dimensions[0] != first_dim and var.dimensions[1] == first_dim:
        raw = raw.T
    start = _attr(var, "start_index", 0)
    try:
        start = int(np.asarray(start).ravel()[0])
    except (TypeError, ValueError, IndexError):
        raise InputError(f"{path!r}: {name}:start_index is {start!r}, not 0 or 1") from None
    if start not in (0, 1):
        raise InputError(f"{path!r}: {name}:start_index is {start}, not 0 or 1")
    fill = _attr(var, "_FillValue", _attr(var, "missing_value"))
    return _indices(raw, start=start, fill=fill, n=n_index)


def _read_ugrid(ds, path: str) -> CellPolygons:
    two = _ugrid_topology(ds, path)
    notes = []
    if len(two) > 1:
        notes.append(f"{len(two)} 2-D mesh topologies; checked the first, {two[0][0]!r}")
    tname, topo = two[0]
    node_names = _split_names(_attr(topo, "node_coordinates"), "node_coordinates", path, ds)
    pair = _lonlat_pair(ds, node_names, path, "node_coordinates")
    on_sphere = pair is not None
    if on_sphere:
        lonv, latv = (ds.variables[n] for n in pair)
        lon, lat = _read(ds, path, pair[0], ndim=1), _read(ds, path, pair[1], ndim=1)
        f_lon = _angle_factor(lonv, pair[0], notes, path)
        f_lat = _angle_factor(latv, pair[1], notes, path)
        if len(lon) != len(lat):
            raise InputError(f"{path!r}: {pair[0]} and {pair[1]} have different lengths")
        nodes = _lonlat_xyz(lon, lat, f_lon, f_lat)
        precision = _precision(lon, lat)
        fin = np.abs(lon[np.isfinite(lon)]) if len(lon) else np.zeros(1)
        rounding = _eps(lon) * float(max(fin.max(initial=0.0), 1.0)) * f_lon
    else:
        x, y = (_read(ds, path, n, ndim=1) for n in node_names[:2])
        nodes = np.stack([x, y, np.zeros_like(x, dtype=float)], axis=1).astype(float)
        precision = _precision(x, y)
        fin = np.abs(np.concatenate([x, y]).astype(float))
        fin = fin[np.isfinite(fin)]
        rounding = _eps(x) * float(max(fin.max(initial=0.0), 1e-300))
    n_node = len(nodes)
    face_dim = _text(_attr(topo, "face_dimension")) or None
    faces = _ugrid_connectivity(ds, path, topo, "face_node_connectivity", face_dim, n_node,
                                notes, required=True)
    n_face = len(faces)
    conn = {}
    edge_dim = _text(_attr(topo, "edge_dimension")) or None
    en = _ugrid_connectivity(ds, path, topo, "edge_node_connectivity", edge_dim, n_node, notes)
    if en is not None:
        if en.shape[1] != 2:
            raise InputError(f"{path!r}: edge_node_connectivity has {en.shape[1]} columns, "
                             "expected 2")
        conn["edge_node"] = en
        n_edge = len(en)
        for key, attr, dim, n_index in (("face_edge", "face_edge_connectivity", face_dim, n_edge),
                                        ("face_face", "face_face_connectivity", face_dim, n_face),
                                        ("edge_face", "edge_face_connectivity", edge_dim, n_face)):
            c = _ugrid_connectivity(ds, path, topo, attr, dim, n_index, notes)
            if c is not None:
                conn[key] = c
    else:
        c = _ugrid_connectivity(ds, path, topo, "face_face_connectivity", face_dim, n_face,
                                notes)
        if c is not None:
            conn["face_face"] = c
    centers = None
    fc = _text(_attr(topo, "face_coordinates"))
    if fc:
        names = _split_names(fc, "face_coordinates", path, ds)
        fpair = _lonlat_pair(ds, names, path, "face_coordinates") if on_sphere else None
        if on_sphere and fpair:
            clon, clat = (_read(ds, path, n, ndim=1) for n in fpair)
            centers = _lonlat_xyz(clon, clat,
                                  _angle_factor(ds.variables[fpair[0]], fpair[0], notes, path),
                                  _angle_factor(ds.variables[fpair[1]], fpair[1], notes, path))
        elif not on_sphere:
            cx, cy = (_read(ds, path, n, ndim=1) for n in names[:2])
            centers = np.stack([cx, cy, np.zeros(len(cx))], axis=1).astype(float)
        if centers is not None and len(centers) != n_face:
            raise InputError(f"{path!r}: face_coordinates have {len(centers)} values for "
                             f"{n_face} faces")
    area, units = _ugrid_area(ds, path, tname, topo, n_face, on_sphere)
    radius = None
    for holder in (topo, ds):
        r = _attr(holder, "sphere_radius")
        if r is not None:
            try:
                radius = float(np.asarray(r).ravel()[0])
            except (TypeError, ValueError, IndexError):
                radius = None
            break
    return CellPolygons("UGRID", nodes, faces, on_sphere=on_sphere, radius=radius,
                        centers=centers, area=area, area_units=units, connectivity=conn,
                        notes=notes, precision=precision, rounding=rounding)


def _area_units(units: str, on_sphere: bool) -> str | None:
    u = units.lower().replace(" ", "").replace("^", "").replace("**", "")
    if not on_sphere:
        return u or "1"
    if u in ("m2", "meter2", "metre2", "meters2", "metres2", "squaremeters", "squaremetres"):
        return "m2"
    if u in ("km2", "squarekilometers", "squarekilometres"):
        return "km2"
    if u in ("", "1", "sr", "steradian", "steradians", "radians2", "radian2", "rad2",
             "squareradians", "squareradian"):
        return "sr"
    return None


def _ugrid_area(ds, path, tname, topo, n_face, on_sphere):
    """The cell areas of the faces: a face variable of this mesh with ``standard_name =
    cell_area``, or the one a face variable's ``cell_measures = "area: NAME"`` names (other
    variables whose names merely end in "area" are data, e.g. a sea-ice area fraction)."""
    face_dim = _text(_attr(topo, "face_dimension"))
    names = []
    for name, var in ds.variables.items():
        named = _text(_attr(var, "cell_measures")).partition("area:")[2].split()
        names += named[:1]
        if _text(_attr(var, "standard_name")) == "cell_area":
            names.append(name)
    for name in dict.fromkeys(n for n in names if n in ds.variables):
        var = ds.variables[name]
        if _text(_attr(var, "mesh")) not in ("", tname) or var.ndim != 1 or (
                face_dim and var.dimensions[0] != face_dim):
            continue
        units = _area_units(_text(_attr(var, "units")), on_sphere)
        if units is None:
            continue
        a = _read(ds, path, name, ndim=1).astype(float)
        if len(a) == n_face:
            return a, units
    return None, "sr"


# ========================================================================================= SCRIP
def _merge_nodes(xyz: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Unique positions of ``xyz (m, 3)`` and each row's node: bitwise-equal rows first, then
    rows within ``radius`` of each other (a KD-tree over the unique rows)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    finite = np.all(np.isfinite(xyz), axis=1)
    inverse = np.full(len(xyz), BAD_INDEX, dtype=np.int64)
    uniq, inv = np.unique(xyz[finite], axis=0, return_inverse=True)
    inv = inv.ravel()
    pairs = cKDTree(uniq).query_pairs(radius, output_type="ndarray") if len(uniq) else \
        np.empty((0, 2), dtype=np.int64)
    if len(pairs):
        g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(uniq), len(uniq)))
        _, label = connected_components(g, directed=False)
        first = np.full(label.max() + 1, -1, dtype=np.int64)
        order = np.arange(len(uniq))[::-1]
        first[label[order]] = order
        # a chain of close corners is no node: points farther than twice the radius from
        # their cluster's first point keep their own node
        far = np.linalg.norm(uniq - uniq[first[label]], axis=1) > 2 * radius
        if far.any():
            label = label.copy()
            label[far] = label.max() + 1 + np.arange(int(far.sum()))
            first = np.concatenate([first, np.flatnonzero(far)])
        nodes = uniq[np.sort(first)]
        renum = np.empty(len(first), dtype=np.int64)
        renum[np.argsort(first)] = np.arange(len(first))
        inv = renum[label[inv]]
        uniq = nodes
    inverse[finite] = inv
    return uniq, inverse


def _collapse_repeats(faces: np.ndarray) -> np.ndarray:
    """Drop each corner that repeats the previous one (and trailing ones that repeat the
    first): SCRIP's padding and a cell's coincident corners, shifted to the front."""
    m, k = faces.shape
    prev = np.concatenate([np.full((m, 1), -3, dtype=faces.dtype), faces[:, :-1]], axis=1)
    keep = (faces != prev) & (faces != -1)
    # the trailing corners that equal the first corner close the ring again
    keep_first = faces[:, :1]
    tail = np.zeros_like(keep)
    for j in range(k - 1, 0, -1):
        tail[:, j] = (faces[:, j] == keep_first[:, 0]) & ((j == k - 1) | tail[:, min(j + 1,
                                                                                    k - 1)])
    keep &= ~tail
    keep[:, 0] = faces[:, 0] != -1
    order = np.argsort(~keep, axis=1, kind="stable")
    out = np.take_along_axis(faces, order, axis=1)
    out[~np.take_along_axis(keep, order, axis=1)] = -1
    width = int(keep.sum(axis=1).max(initial=0))
    return out[:, :max(width, 1)]


def _read_scrip(ds, path: str) -> CellPolygons:
    notes = []
    clat = _read(ds, path, "grid_corner_lat")
    clon = _read(ds, path, "grid_corner_lon")
    if clat.shape != clon.shape or clat.ndim != 2:
        raise InputError(f"{path!r}: grid_corner_lat {clat.shape} and grid_corner_lon "
                         f"{clon.shape} must be the same (grid_size, grid_corners) shape")
    f_lat = _angle_factor(ds.variables["grid_corner_lat"], "grid_corner_lat", notes, path)
    f_lon = _angle_factor(ds.variables["grid_corner_lon"], "grid_corner_lon", notes, path)
    precision = _precision(clat, clon)
    lat_raw, lon_raw = clat.ravel(), clon.ravel()
    # padding: non-finite corners (uxarray's NaN) or the variables' declared fill values
    missing = ~(np.isfinite(lat_raw) & np.isfinite(lon_raw))
    for name, raw in (("grid_corner_lat", lat_raw), ("grid_corner_lon", lon_raw)):
        var = ds.variables[name]
        for key in ("_FillValue", "missing_value"):
            fill = _attr(var, key)
            if fill is not None:
                try:
                    missing |= raw == np.asarray(fill).astype(raw.dtype).ravel()[0]
                except (TypeError, ValueError, OverflowError, IndexError):
                    pass
    if missing.any():
        notes.append(f"{int(missing.sum())} non-finite or fill-value corners read as padding")
    xyz = _lonlat_xyz(np.where(missing, 0, lon_raw), np.where(missing, 0, lat_raw), f_lon,
                      f_lat)
    finite_lon = np.abs(lon_raw[~missing]) if (~missing).any() else np.zeros(1)
    rounding = _eps(clon) * float(max(finite_lon.max(initial=0.0), 1.0)) * f_lon
    # a stored angle's rounding (at the largest longitude) times the merge factor
    # only the corners given: a padding corner's placeholder (0, 0) is no node
    nodes, given = _merge_nodes(xyz[~missing], max(MERGE_RADIUS * rounding, 1e-14))
    inverse = np.full(len(xyz), -1, dtype=given.dtype if len(given) else np.int64)
    inverse[~missing] = given
    grid = inverse.reshape(clat.shape)
    inner = missing.reshape(clat.shape) & (np.cumsum(~missing.reshape(clat.shape)[:, ::-1],
                                                     axis=1)[:, ::-1] > 0)
    grid[inner] = BAD_INDEX                              # a non-finite corner between corners
    faces = _collapse_repeats(grid)
    n = len(faces)
    centers = None
    if {"grid_center_lat", "grid_center_lon"} <= set(ds.variables):
        la = _read(ds, path, "grid_center_lat", ndim=1)
        lo = _read(ds, path, "grid_center_lon", ndim=1)
        if len(la) != n or len(lo) != n:
            raise InputError(f"{path!r}: grid_center_lat/lon have {len(la)}/{len(lo)} values "
                             f"for {n} cells")
        centers = _lonlat_xyz(lo, la,
                              _angle_factor(ds.variables["grid_center_lon"], "grid_center_lon",
                                            notes, path),
                              _angle_factor(ds.variables["grid_center_lat"], "grid_center_lat",
                                            notes, path))
    else:
        notes.append("no grid_center_lat/lon")
    area, units = None, "sr"
    if "grid_area" in ds.variables:
        units = _area_units(_text(_attr(ds.variables["grid_area"], "units")), True)
        if units is None:
            notes.append("grid_area has units "
                         f"{_text(_attr(ds.variables['grid_area'], 'units'))!r}: not checked")
        else:
            area = _read(ds, path, "grid_area", ndim=1).astype(float)
            if len(area) != n:
                raise InputError(f"{path!r}: grid_area has {len(area)} values for {n} cells")
    mask = None
    if "grid_imask" in ds.variables:
        mask = _read(ds, path, "grid_imask", ndim=1)
        if len(mask) != n:
            raise InputError(f"{path!r}: grid_imask has {len(mask)} values for {n} cells")
    else:
        notes.append("no grid_imask")
    dims = -1
    if "grid_dims" in ds.variables:
        d = _read(ds, path, "grid_dims").ravel()
        dims = int(np.prod(d.astype(np.int64))) if len(d) else -1
    rank = -1
    if "grid_rank" in ds.dimensions:
        rank = len(ds.dimensions["grid_rank"])
    return CellPolygons("SCRIP", nodes, faces, centers=centers, area=area, area_units=units,
                        mask=mask, notes=notes, precision=precision, n_grid_cells=dims,
                        grid_rank=rank, rounding=rounding)


# ========================================================================================== ESMF
def _read_esmf(ds, path: str) -> CellPolygons:
    notes = []
    nc = _read(ds, path, "nodeCoords", ndim=2)
    var = ds.variables["nodeCoords"]
    if nc.shape[1] != 2:
        raise InputError(f"{path!r}: nodeCoords has {nc.shape[1]} coordinates per node; "
                         "only coordDim = 2 (longitude, latitude or x, y) is read")
    units = _text(_attr(var, "units")).lower()
    on_sphere = not units or units.startswith(("degree", "radian")) or units in ("deg", "rad")
    precision = _precision(nc)
    fin = np.abs(nc[np.isfinite(nc)]).astype(float) if nc.size else np.zeros(1)
    if on_sphere:
        f = _angle_factor(var, "nodeCoords", notes, path)
        nodes = _lonlat_xyz(nc[:, 0], nc[:, 1], f, f)
        rounding = _eps(nc) * float(max(fin.max(initial=0.0), 1.0)) * f
    else:
        nodes = np.stack([nc[:, 0], nc[:, 1], np.zeros(len(nc))], axis=1).astype(float)
        rounding = _eps(nc) * float(max(fin.max(initial=0.0), 1e-300))
    conn = ds.variables["elementConn"]
    raw = _read(ds, path, "elementConn")
    if raw.ndim == 1:
        raise InputError(f"{path!r}: elementConn is 1-D (the ESMF 'packed' layout is not read)")
    start = _attr(conn, "start_index")
    if start is None:
        start = 1
        notes.append("elementConn has no start_index: read as 1-based (the format's default)")
    try:
        start = int(np.asarray(start).ravel()[0])
    except (TypeError, ValueError, IndexError):
        raise InputError(f"{path!r}: elementConn:start_index is {start!r}") from None
    faces = _indices(raw, start=start, fill=_attr(conn, "_FillValue"), n=len(nodes))
    if "numElementConn" in ds.variables:
        k = _read(ds, path, "numElementConn", ndim=1).astype(np.int64)
        if len(k) != len(faces):
            raise InputError(f"{path!r}: numElementConn has {len(k)} values for "
                             f"{len(faces)} elements")
        beyond = np.arange(faces.shape[1])[None, :] >= k[:, None]
        faces[beyond] = -1
    centers = area = mask = None
    if "centerCoords" in ds.variables:
        cc = _read(ds, path, "centerCoords", ndim=2)
        if len(cc) != len(faces) or cc.shape[1] != 2:
            raise InputError(f"{path!r}: centerCoords has shape {cc.shape} for {len(faces)} "
                             "elements")
        if on_sphere:
            f = _angle_factor(ds.variables["centerCoords"], "centerCoords", notes, path)
            centers = _lonlat_xyz(cc[:, 0], cc[:, 1], f, f)
        else:
            centers = np.stack([cc[:, 0], cc[:, 1], np.zeros(len(cc))], 1).astype(float)
    area_units = "sr"
    if "elementArea" in ds.variables:
        area_units = _area_units(_text(_attr(ds.variables["elementArea"], "units")),
                                 on_sphere)
        if area_units is None:
            area_units = "sr"
            notes.append("elementArea has an unknown unit: not checked")
        else:
            area = _read(ds, path, "elementArea", ndim=1).astype(float)
            if len(area) != len(faces):
                raise InputError(f"{path!r}: elementArea has {len(area)} values for "
                                 f"{len(faces)} elements")
    if "elementMask" in ds.variables:
        mask = _read(ds, path, "elementMask", ndim=1)
        if len(mask) != len(faces):
            raise InputError(f"{path!r}: elementMask has {len(mask)} values for "
                             f"{len(faces)} elements")
    return CellPolygons("ESMF", nodes, faces, on_sphere=on_sphere, centers=centers, area=area,
                        area_units=area_units, mask=mask, notes=notes, precision=precision,
                        rounding=rounding)
