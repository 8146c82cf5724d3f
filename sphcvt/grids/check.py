"""``sphcvt check``: validate any MPAS mesh file -- ours, MPAS-Tools', NCAR's, culled, regional,
planar.

:func:`check_mesh` reads a mesh (or takes an :class:`~sphcvt.grids.mpas.MPASMesh`) and returns
a report of *checks*, each ``{"ok", "severity", "value", "tol", "detail"}`` with severity

``error``    broken topology or geometry: indices out of range, an edge not shared by its two
             cells, cellsOnCell not across edgesOnCell, vertices not at the ends of their
             edges, mixed orientations, non-positive lengths or areas, metrics that disagree
             with the coordinates (or with each other) beyond the tolerance;
``warning``  conventions that differ from the mesh specification but that a model can read:
             padding that repeats indices of the cell (NCAR's older grids) instead of 0,
             ``verticesOnCell(j)`` at the clockwise start of ``edgesOnCell(j)``, every cell
             or edge oriented the other way round, ``lonVertex`` in [-π, π), missing
             attributes, obtuse Delaunay triangles.

The tolerance of the metric checks follows the file's precision: the median relative
discrepancy between the stored ``dcEdge``, ``dvEdge``, ``areaCell`` and those recomputed from
the coordinates tells double-precision files (median <= 1e-12: tolerance 1e-9) from
float32-limited ones such as MPAS-Tools' converter output (median <= 1e-6, or a float32
variable: tolerance 1e-4, i.e. ~1000 float32 roundings); a broken mesh disagrees by O(1) in
some elements and fails either way.

Checked (on the elements present, so culled and regional meshes are checked too):

* topology: ranges, padding, ``edge_two_cells`` (boundary edges once), ``cells_across_edges``,
  ``vertices_on_edges``, ``cells_on_vertices``, ``edges_on_vertices``, Euler characteristic
  (2 for a global sphere, 0 for a doubly periodic plane);
* orientation: cells and vertices counter-clockwise, ``n × t · k > 0`` on every edge,
  ``cellsOnVertex(j)`` between ``edgesOnVertex(j)`` and ``(j+1)``;
* metrics: ``dcEdge``, ``dvEdge``, ``areaCell`` against the coordinates, total areas (global
  sphere), kite sums per vertex and per cell, TRiSK antisymmetry of ``weightsOnEdge``;
* coordinates: ``sphere_radius`` against the cell centres' distance from the origin (an
  error beyond :data:`RADIUS_ERROR`, a warning beyond their rounding, :data:`RADIUS_WARNING`),
  ``latCell/lonCell``, ``latEdge/lonEdge``, ``latVertex/lonVertex`` in range and the
  directions of their x/y/z (:func:`latlon_problems`; cull and region select by x/y/z and
  copy lat/lon); on a plane with ``is_periodic = YES``, ``x_period`` and ``y_period``
  present (else that one error: no distance across a seam can be checked);
* boundary layers: ``bdyMaskCell/Edge/Vertex``, when present, run outward as
  :func:`sphcvt.grids.region.regional_mesh` writes them
  (:func:`~sphcvt.grids.region.boundary_mask_problems`);
* quality: obtuse triangles, cellQuality, triangle angles, polygon histogram and the
  resolution statistics (``gridSpacing``, km).

``--json`` prints the report; the exit status is 0 when no check of severity ``error`` fails.
"""

from __future__ import annotations

import os

import numpy as np

from .._vectors import unit_rows
from ..errors import InputError
from ..sphere.voronoi import great_circle_angle, spherical_triangle_area
from .invariants import describe_failure, relative_tolerance, trisk_cells, trisk_tolerance
from .mpas import MPASMesh, read_mpas
from .trisk import trisk_cells as trisk_csr
from .trisk import trisk_rows

__all__ = ["check_mesh", "canonical_mesh", "mesh_precision", "format_report", "latlon_problems",
           "radius_mismatch", "require_mesh_file", "RADIUS_ERROR", "RADIUS_WARNING"]

#: tolerances of the metric checks by precision class (also of lat/lon against x/y/z, in
#: radians: 1e-9 is 6 mm on the Earth, 1e-4 ~1000 float32 roundings of an angle)
TOLERANCES = {"float64": 1e-9, "float32-limited": 1e-4}

#: relative difference of ``sphere_radius`` from the cell centres' distance from the origin
#: beyond which every length and area check is off: an error
RADIUS_ERROR = 1e-3
#: ... and beyond which it is more than the coordinates' rounding (8 float32 units; a float64
#: file's centres agree to ~1e-16): a warning (6,371,000 against 6,371,229 m is 3.6e-5)
RADIUS_WARNING = 1e-6


# ======================================================================================= helpers
def _used(f) -> np.ndarray:
    return np.arange(f["edgesOnCell"].shape[1])[None, :] < f["nEdgesOnCell"][:, None]


def _periods(mesh: MPASMesh) -> tuple[float, float]:
    a = mesh.attrs
    if str(a.get("is_periodic", "NO")).strip().upper() != "YES":
        return 0.0, 0.0
    return float(a.get("x_period", 0.0) or 0.0), float(a.get("y_period", 0.0) or 0.0)


def _disp(mesh: MPASMesh, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``b - a`` (rows), with the minimum-image convention on a periodic plane."""
    d = b - a
    if not mesh.on_sphere:
        px, py = _periods(mesh)
        if px > 0:
            d[:, 0] -= px * np.round(d[:, 0] / px)
        if py > 0:
            d[:, 1] -= py * np.round(d[:, 1] / py)
    return d


def _normal(mesh: MPASMesh, x: np.ndarray) -> np.ndarray:
    """Outward unit normal ``k`` of the surface at points ``x``."""
    if mesh.on_sphere:
        return unit_rows(x)
    k = np.zeros_like(x)
    k[:, 2] = 1.0
    return k


def _length(mesh: MPASMesh, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic distance between rows of ``a`` and ``b`` (sphere of the mesh, or plane)."""
    if mesh.on_sphere:
        R = mesh.radius
        return R * great_circle_angle(a / R, b / R)
    return np.linalg.norm(_disp(mesh, a, b), axis=1)


def _coordinate_floor(mesh: MPASMesh, coords: np.ndarray) -> float:
    """The absolute uncertainty of a length recomputed from the stored coordinates ``(m, 3)``:
    their rounding (16 units of double precision times the mesh's size), which a short edge's
    length inherits whole -- relative to that length it can exceed any relative tolerance
    (an Earth-radius mesh's 10 m edges: ~1e-9)."""
    size = mesh.radius if mesh.on_sphere else float(np.max(np.abs(coords), initial=0.0))
    # double precision's rounding only: a float32-limited file's coarser rounding is what its
    # looser tolerance is for, and a floor of 16 float32 units (12 m at the Earth's radius)
    # would let a 30 km edge be 4e-4 off unnoticed
    return 16.0 * float(np.finfo(np.float64).eps) * size


def _tri_area(mesh: MPASMesh, a, b, c) -> np.ndarray:
    """Signed area of triangles (a, b, c), positive counter-clockwise seen from outside."""
    if mesh.on_sphere:
        R = mesh.radius
        return R * R * spherical_triangle_area(a / R, b / R, c / R)
    ab = _disp(mesh, a, b)
    ac = _disp(mesh, a, c)
    return 0.5 * (ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])


def _rel_stats(stored: np.ndarray, computed: np.ndarray, floor: float = 0.0
               ) -> tuple[float, float]:
    """(median, max) of ``max(|stored - computed| - floor, 0) / |computed|``: ``floor`` is
    the absolute uncertainty of ``computed`` itself (see :func:`_coordinate_floor`)."""
    if len(stored) == 0:
        return 0.0, 0.0
    scale = np.maximum(np.abs(computed), 1e-300)
    r = np.maximum(np.abs(stored - computed) - floor, 0.0) / scale
    r = r[np.isfinite(r)] if np.isfinite(r).any() else np.array([np.inf])
    return float(np.median(r)), float(np.max(r))


def radius_mismatch(mesh: MPASMesh) -> tuple[float, float]:
    """``(|median |x_cell| / radius - 1|, median |x_cell|)`` of a spherical mesh: how far its
    ``sphere_radius`` is from its coordinates' (compare with :data:`RADIUS_WARNING` and
    :data:`RADIUS_ERROR`); ``(0, 0)`` on a plane or without a radius."""
    if not mesh.on_sphere or not mesh.radius or "xCell" not in mesh.fields:
        return 0.0, 0.0
    norm = float(np.median(np.linalg.norm(mesh.cell_xyz, axis=1)))
    return abs(norm / float(mesh.radius) - 1.0), norm


def _float32_valued(a: np.ndarray) -> bool:
    """Whether an array holds float32 values (stored in single precision, read as double)."""
    a = np.asarray(a)
    if a.dtype == np.float32:
        return True
    with np.errstate(over="ignore", invalid="ignore"):
        return bool(np.array_equal(a.astype(np.float32).astype(a.dtype), a, equal_nan=True))


#: the elements whose ``lat*``/``lon*`` are checked against their ``x*``/``y*``/``z*``
_ELEMENTS = (("Cell", "cells"), ("Edge", "edges"), ("Vertex", "vertices"))


def latlon_problems(mesh: MPASMesh, *, tol: float | None = None
                    ) -> tuple[list[str], list[str], float, float]:
    """What is wrong with a spherical mesh's ``latCell/lonCell``, ``latEdge/lonEdge`` and
    ``latVertex/lonVertex`` (those present, with their ``x/y/z``).

    A latitude must lie in [-π/2, π/2] and a longitude in [-π, 2π] (MPAS's [0, 2π), NCAR's
    older [-π, π)), and the point they give must be the direction of ``(x, y, z)``:
    ``lat = asin(z / |r|)``, ``lon = atan2(y, x)`` modulo 2π.  The two are compared as the
    distance (radians) between the unit vectors, which does not blow up at the poles where
    the longitude is undefined.

    Parameters
    ----------
    mesh : MPASMesh
        A mesh on the sphere (a planar mesh has nothing to check).
    tol : float, optional
        Tolerance (radians) of the comparison; default the mesh's precision class
        (:func:`mesh_precision`: :data:`TOLERANCES`).  Coordinates stored in single precision
        (float32 values, however they were read) raise it to the float32 class's.

    Returns
    -------
    ranges, mismatches : list of str
        One clause per element whose values are out of range, and per element whose values
        disagree with its x/y/z (only for elements whose ranges are right).
    worst, tol : float
        The largest disagreement (radians) and the tolerance used.
    """
    from ..density import lonlat_to_xyz

    f = mesh.fields
    if not mesh.on_sphere:
        return [], [], 0.0, 0.0
    if tol is None:
        try:
            tol = mesh_precision(mesh)[1]
        except (IndexError, ValueError):   # metrics of the wrong lengths (checked elsewhere)
            tol = TOLERANCES["float32-limited"]
    found = [(el, what) for el, what in _ELEMENTS
             if all(f"{c}{el}" in f for c in ("lat", "lon", "x", "y", "z"))]
    ranges = [f"lat{el}/lon{el} and x{el}/y{el}/z{el} have different lengths"
              for el, _ in found
              if len({np.shape(f[f"{c}{el}"]) for c in ("lat", "lon", "x", "y", "z")}) > 1]
    found = [(el, what) for el, what in found
             if len({np.shape(f[f"{c}{el}"]) for c in ("lat", "lon", "x", "y", "z")}) == 1
             and np.ndim(f[f"lat{el}"]) == 1]
    if any(_float32_valued(f[f"{c}{el}"]) for el, _ in found for c in ("lat", "lon", "x", "y",
                                                                       "z")):
        tol = max(float(tol), TOLERANCES["float32-limited"])
    tol = float(tol)
    # float32's pi/2 is 4e-8 above pi/2: the ranges allow a few float32 roundings of 2 pi
    slack = 4.0 * float(np.finfo(np.float32).eps) * 2.0 * np.pi
    mismatches, worst, degrees = [], 0.0, False
    for el, what in found:
        lat = np.asarray(f[f"lat{el}"], dtype=np.float64)
        lon = np.asarray(f[f"lon{el}"], dtype=np.float64)
        bad_lat = ~(np.abs(lat) <= np.pi / 2 + slack)
        bad_lon = ~((lon >= -np.pi - slack) & (lon <= 2 * np.pi + slack))
        if bad_lat.any() or bad_lon.any():
            fin = np.abs(lat[np.isfinite(lat)])
            degrees = degrees or bool(len(fin) and np.pi / 2 < fin.max() <= 90.0)
            ranges.append(f"{int(bad_lat.sum())} lat{el} outside [-pi/2, pi/2] and "
                          f"{int(bad_lon.sum())} lon{el} outside [-pi, 2 pi]")
            continue
        xyz = np.stack([f[f"{c}{el}"] for c in ("x", "y", "z")], axis=1).astype(np.float64)
        r = np.linalg.norm(xyz, axis=1)
        d = np.linalg.norm(lonlat_to_xyz(np.degrees(lon), np.degrees(lat))
                           - xyz / np.where(r > 0, r, np.nan)[:, None], axis=1)
        d = np.where(np.isfinite(d), d, np.inf)
        off = d > tol
        worst = max(worst, float(d.max(initial=0.0)))
        if off.any():
            mismatches.append(f"{int(off.sum())} of {len(d)} {what} whose lat{el}/lon{el} are "
                              f"not the direction of their x{el}/y{el}/z{el}")
    if degrees:
        ranges.append("they look like degrees: MPAS stores radians")
    return ranges, mismatches, worst, tol


def require_mesh_file(path, what: str = "FILE") -> None:
    """Refuse a path that is no file (before a reader's ``[Errno 21]``), naming ``what``.

    Raises
    ------
    FileNotFoundError
        Nothing at ``path``.
    InputError
        ``path`` is a folder.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{what} {path!r} does not exist")
    if os.path.isdir(path):
        raise InputError(f"{what} {path!r} is a folder, not a mesh file")


class _Report:
    def __init__(self) -> None:
        self.checks: dict[str, dict] = {}

    def add(self, name: str, ok: bool, severity: str, detail: str = "", value=None,
            tol=None) -> None:
        entry = {"ok": bool(ok), "severity": severity}
        if value is not None:
            entry["value"] = float(value) if np.isscalar(value) else value
        if tol is not None:
            entry["tol"] = float(tol)
        if detail:
            entry["detail"] = detail
        self.checks[name] = entry

    def metric(self, name: str, value: float, tol: float, detail: str = "") -> None:
        ok = bool(np.isfinite(value) and value <= tol)
        self.add(name, ok, "error", detail, value, tol)


#: the variables an MPAS model reads from its mesh (the MPAS mesh specification 1.0, its
#: required fields; MPAS-Tools' converter writes them all): :func:`check_mesh` warns of those
#: missing
MODEL_FIELDS = ("latCell", "lonCell", "xCell", "yCell", "zCell", "indexToCellID",
                "latEdge", "lonEdge", "xEdge", "yEdge", "zEdge", "indexToEdgeID",
                "latVertex", "lonVertex", "xVertex", "yVertex", "zVertex", "indexToVertexID",
                "nEdgesOnCell", "nEdgesOnEdge", "cellsOnCell", "cellsOnEdge", "cellsOnVertex",
                "edgesOnCell", "edgesOnEdge", "edgesOnVertex", "verticesOnCell",
                "verticesOnEdge", "areaCell", "areaTriangle", "dcEdge", "dvEdge", "angleEdge",
                "kiteAreasOnVertex", "weightsOnEdge", "meshDensity")


def _cleared_padding(mesh: MPASMesh) -> tuple[MPASMesh, set]:
    """A shallow copy of ``mesh`` with the padding beyond ``nEdgesOnCell`` and
    ``nEdgesOnEdge`` set to ``-1`` (weights 0), and the padding styles found (``"zero"``,
    ``"repeat"``, ``"other"``; see :func:`canonical_mesh`)."""
    import dataclasses

    # a shallow copy: only the arrays rewritten below are new (large meshes stay affordable);
    # what else it holds (read_from, the carried variables) kept
    m = dataclasses.replace(mesh, fields=dict(mesh.fields), attrs=dict(mesh.attrs))
    f = m.fields
    used = _used(f)
    styles = set()
    for name in ("edgesOnCell", "verticesOnCell", "cellsOnCell"):
        a = f[name]
        pad = a[~used]
        if pad.size == 0 or (pad == -1).all():
            styles.add("zero")
        else:
            # is every padding value one of the cell's own entries (or -1)?
            own = np.where(used, a, -2)
            rows = np.nonzero(~used)[0]
            inside = (own[rows] == pad[:, None]).any(axis=1) | (pad == -1)
            styles.add("repeat" if inside.all() else "other")
        f[name] = np.where(used, a, -1)
    if "edgesOnEdge" in f and "nEdgesOnEdge" in f:
        used2 = np.arange(f["edgesOnEdge"].shape[1])[None, :] < f["nEdgesOnEdge"][:, None]
        if not (f["edgesOnEdge"][~used2] == -1).all():
            styles.add("other")
        f["edgesOnEdge"] = np.where(used2, f["edgesOnEdge"], -1)
        if "weightsOnEdge" in f:
            f["weightsOnEdge"] = np.where(used2, f["weightsOnEdge"], 0.0)
    return m, styles


def _stale_edges_on_edge(f) -> bool:
    """Whether ``edgesOnEdge`` holds indices beyond ``nEdgesOnEdge`` (0-based: not -1)."""
    if "edgesOnEdge" not in f or "nEdgesOnEdge" not in f:
        return False
    eoe = f["edgesOnEdge"]
    used2 = np.arange(eoe.shape[1])[None, :] < np.asarray(f["nEdgesOnEdge"])[:, None]
    return bool((eoe[~used2] != -1).any())


def without_padding(mesh: MPASMesh) -> MPASMesh:
    """``mesh`` with whatever its padding held beyond ``nEdgesOnCell`` / ``nEdgesOnEdge``
    (0, the cell's own indices, MPAS's older ``nCells + 1``) read as padding (``-1``): how
    :func:`check_mesh` reads it, and what :func:`sphcvt.grids.subset.subset_mesh` cuts.

    Returns
    -------
    MPASMesh
        A shallow copy: only the index arrays rewritten are new.
    """
    return _cleared_padding(mesh)[0]


# =================================================================================== canonical
def canonical_mesh(mesh: MPASMesh) -> tuple[MPASMesh, dict]:
    """A copy of ``mesh`` in the mesh-spec conventions, and the conventions found.

    * padding beyond ``nEdgesOnCell`` (and ``nEdgesOnEdge``) becomes ``-1`` whatever it was
      (NCAR's older grids repeat indices of the cell);
    * ``verticesOnCell`` is rotated by one where it lists the clockwise start of each edge
      (NCAR) rather than its counter-clockwise end (the specification, MPAS-Tools, sphcvt).

    Returns
    -------
    mesh : MPASMesh
    conventions : dict
        ``"padding"``: ``"zero"``, ``"repeat"`` (indices of the cell itself) or ``"other"``; ``"verticesOnCell"``:
        ``"ccw-end"``, ``"cw-start"`` or ``"inconsistent"``.
    """
    m, styles = _cleared_padding(mesh)
    f = m.fields
    used = _used(f)
    conv = {}
    conv["padding"] = ("zero" if styles == {"zero"} else
                       "repeat" if "other" not in styles else "other")

    # boundary edges whose first cell is the missing one (MPAS-Limited-Area leaves them so):
    # turn them round (cells and vertices, so n x t . k keeps its sign)
    coe = f["cellsOnEdge"]
    first_missing = (coe[:, 0] < 0) & (coe[:, 1] >= 0)
    conv["boundary_edges"] = "first-missing" if first_missing.any() else "kept-first"
    if first_missing.any():
        f["cellsOnEdge"] = coe.copy()
        f["cellsOnEdge"][first_missing] = coe[first_missing][:, ::-1]
        voe = f["verticesOnEdge"].copy()
        voe[first_missing] = voe[first_missing][:, ::-1]
        f["verticesOnEdge"] = voe
        if "angleEdge" in f:   # the turned edge's normal points the other way
            ang = np.asarray(f["angleEdge"], dtype=np.float64).copy()
            ang[first_missing] = np.angle(np.exp(1j * (ang[first_missing] + np.pi)))
            f["angleEdge"] = ang

    # verticesOnCell against the ends of edgesOnCell
    eoc, voc = f["edgesOnCell"], f["verticesOnCell"]
    voe = f["verticesOnEdge"]
    n = f["nEdgesOnCell"]
    ok_idx = used & (eoc >= 0) & (eoc < m.n_edges) & (voc >= 0) & (voc < m.n_vertices)
    if ok_idx[used].all():
        ends = voe[np.where(used, eoc, 0)]  # (nCells, maxEdges, 2)
        nxt = np.arange(eoc.shape[1])[None, :] + 1
        nxt = np.where(nxt >= n[:, None], 0, nxt)
        eoc_next = np.take_along_axis(eoc, nxt, axis=1)
        # the vertex shared by edge j and edge j+1 (ccw-end), or by j-1 and j (cw-start)
        ends_next = voe[np.where(used, eoc_next, 0)]
        shared = np.where((ends[..., 0] == ends_next[..., 0]) | (ends[..., 0] == ends_next[..., 1]),
                          ends[..., 0], ends[..., 1])
        if (voc[used] == shared[used]).all():
            conv["verticesOnCell"] = "ccw-end"
        else:
            prv = np.arange(eoc.shape[1])[None, :] - 1
            prv = np.where(prv < 0, n[:, None] - 1, prv)
            shared_prev = np.take_along_axis(shared, prv, axis=1)
            if (voc[used] == shared_prev[used]).all():
                conv["verticesOnCell"] = "cw-start"
                f["verticesOnCell"] = np.where(used, shared, -1)
            else:
                conv["verticesOnCell"] = "inconsistent"
    else:
        conv["verticesOnCell"] = "inconsistent"
    return m, conv


def mesh_precision(mesh: MPASMesh, float32_vars: bool = False) -> tuple[str, float, dict]:
    """Precision class of a mesh's metrics: ``("float64" | "float32-limited", tol, evidence)``.

    The evidence is the median relative discrepancy of ``dcEdge``, ``dvEdge`` and
    ``areaCell`` with the values recomputed from the coordinates (robust to a few broken
    elements, which the checks then report).
    """
    f = mesh.fields
    X, V = mesh.cell_xyz, mesh.vertex_xyz
    coe, voe = f["cellsOnEdge"], f["verticesOnEdge"]
    both = (coe >= 0).all(axis=1) & (coe < mesh.n_cells).all(axis=1)
    ev = {}
    if both.any():
        dc = _length(mesh, X[coe[both, 0]], X[coe[both, 1]])
        ev["dcEdge"] = _rel_stats(f["dcEdge"][both], dc)[0]
    okv = ((voe >= 0) & (voe < mesh.n_vertices)).all(axis=1)
    if okv.any():
        dv = _length(mesh, V[voe[okv, 0]], V[voe[okv, 1]])
        ev["dvEdge"] = _rel_stats(f["dvEdge"][okv], dv)[0]
    worst = max(ev.values()) if ev else 0.0
    if float32_vars or worst > 1e-12:
        return "float32-limited", TOLERANCES["float32-limited"], ev
    return "float64", TOLERANCES["float64"], ev


# ======================================================================================== check
def check_mesh(mesh_or_path, *, rtol: float | None = None) -> dict:
    """Check an MPAS mesh (a path or an :class:`MPASMesh`); see the module docstring.

    Parameters
    ----------
    mesh_or_path : MPASMesh or str or path
        The mesh, or an MPAS mesh file.
    rtol : float, optional
        Tolerance of the metric checks (default: chosen from the file's precision).

    Returns
    -------
    dict
        ``ok`` (no error), ``errors`` / ``warnings`` (names), ``checks``, ``conventions``,
        ``precision``, ``tolerance``, ``mesh`` (counts and kind), ``quality``,
        ``resolution``.
    """
    float32_vars = False
    path = None
    if rtol is not None:
        rtol = relative_tolerance(rtol, name="rtol")
    if isinstance(mesh_or_path, MPASMesh):
        mesh = mesh_or_path
    else:
        if not isinstance(mesh_or_path, (str, os.PathLike)):
            raise TypeError("mesh_or_path must be an MPASMesh or a file path, got "
                            f"{type(mesh_or_path).__name__}")
        path = os.fspath(mesh_or_path)
        mesh = read_mpas(path)
        float32_vars = _has_float32(path)
    with np.errstate(divide="ignore", invalid="ignore"):
        rep = _check(mesh, rtol=rtol, float32_vars=float32_vars)
    if path is not None:
        rep["file"] = path
    return rep


def _has_float32(path: str) -> bool:
    import netCDF4

    with netCDF4.Dataset(path) as ds:
        return any(ds.variables[v].dtype == np.float32 for v in
                   ("dcEdge", "dvEdge", "areaCell", "areaTriangle", "kiteAreasOnVertex")
                   if v in ds.variables)


def _check(mesh: MPASMesh, *, rtol, float32_vars) -> dict:
    R = _Report()
    raw = mesh
    n, ne, nv = raw.n_cells, raw.n_edges, raw.n_vertices
    attrs = raw.attrs
    # ------------------------------------------------------------------ attributes
    missing = [a for a in ("on_a_sphere", "sphere_radius", "mesh_spec", "is_periodic")
               if a not in attrs]
    R.add("attributes", not missing, "warning",
          f"missing global attributes {missing}" if missing else "")
    absent = [v for v in MODEL_FIELDS if v not in raw.fields]
    R.add("model_fields", not absent, "warning",
          f"missing {absent}, which MPAS models read (the mesh specification's variables): "
          "not a model-ready mesh" + ("; sphcvt cull and region need nEdgesOnEdge and "
                                      "edgesOnEdge" if {"nEdgesOnEdge", "edgesOnEdge"} &
                                      set(absent) else "") if absent else "")
    if raw.on_sphere and "sphere_radius" in attrs and raw.radius:
        rel, norm = radius_mismatch(raw)
        gross = not rel < RADIUS_ERROR
        R.add("sphere_radius_vs_coordinates", rel <= RADIUS_WARNING,
              "error" if gross else "warning",
              "" if rel <= RADIUS_WARNING else
              f"the sphere_radius attribute ({raw.radius:.10g}) disagrees with the cell "
              f"centres' distance from the origin ({norm:.10g}; {rel:.2g} relative)"
              + ("; every length and area check below is off by that factor" if gross else
                 ", beyond the coordinates' rounding: lengths and areas computed from the "
                 "attribute and from the coordinates differ by that much"), rel)
    if not raw.on_sphere and str(attrs.get("is_periodic", "NO")).strip().upper() == "YES":
        gone = [a for a in ("x_period", "y_period") if a not in attrs]
        if gone:   # every distance across the seam would be checked without its period
            R.add("periodic_attributes", False, "error",
                  f"is_periodic is YES but x_period/y_period are missing ({', '.join(gone)} "
                  "absent; a direction that is not periodic has period 0): the distances "
                  "across the periodic seams cannot be checked")
            return _finish(R, raw, {}, "unknown", np.nan, {})
    shapes_ok = True
    for name, shape in (("cellsOnCell", (n, None)), ("edgesOnCell", (n, None)),
                        ("verticesOnCell", (n, None)), ("cellsOnEdge", (ne, 2)),
                        ("verticesOnEdge", (ne, 2)), ("cellsOnVertex", (nv, None)),
                        ("edgesOnVertex", (nv, None)), ("dcEdge", (ne,)), ("dvEdge", (ne,))):
        s = raw.fields[name].shape
        if s[0] != shape[0] or (len(shape) > 1 and shape[1] is not None and s[1] != shape[1]):
            shapes_ok = False
    deg = raw.fields["cellsOnVertex"].shape[1]
    ne_cell = raw.fields["nEdgesOnCell"]
    counts_ok = bool(ne_cell.shape == (n,) and len(ne_cell) == n and (
        n == 0 or (ne_cell.min() >= 0 and ne_cell.max() <= raw.fields["edgesOnCell"].shape[1])))
    R.add("dimensions", shapes_ok and counts_ok and n > 0 and ne > 0 and nv > 0
          and deg == raw.fields["edgesOnVertex"].shape[1], "error",
          "" if shapes_ok and counts_ok and n > 0 else
          "nEdgesOnCell outside [0, maxEdges]" if shapes_ok and n > 0 else
          "no cells" if shapes_ok else "variables do not have MPAS's dimensions")
    if not R.checks["dimensions"]["ok"]:
        return _finish(R, raw, {}, "unknown", np.nan, {})

    stale_eoe = _stale_edges_on_edge(raw.fields)
    mesh, conv = canonical_mesh(raw)
    f = mesh.fields
    R.add("boundary_edges", conv["boundary_edges"] == "kept-first", "warning",
          "" if conv["boundary_edges"] == "kept-first" else "boundary edges with "
          "cellsOnEdge(1) = 0 (MPAS-Limited-Area's cut); MPAS-Tools' culler puts the kept cell "
          "first")
    other = ("padding beyond nEdgesOnEdge (edgesOnEdge) holds other values: entries a model "
             "reads only up to nEdgesOnEdge" if stale_eoe else
             "padding beyond nEdgesOnCell holds other values")
    R.add("padding", conv["padding"] == "zero", "warning",
          {"zero": "", "repeat": "padding beyond nEdgesOnCell repeats indices of the cell "
           "(NCAR's older grids); the specification pads with 0",
           "other": other}[conv["padding"]])
    used = _used(f)

    # ------------------------------------------------------------------ index ranges
    bad = 0
    for name, limit in (("edgesOnCell", ne), ("verticesOnCell", nv)):
        a = f[name]
        bad += int((used & ((a < 0) | (a >= limit))).sum())
    coc = f["cellsOnCell"]
    bad += int((used & (coc >= n)).sum())  # -1 allowed on the boundary
    for name, limit, allow_missing in (("cellsOnEdge", n, True), ("verticesOnEdge", nv, False),
                                       ("cellsOnVertex", n, True), ("edgesOnVertex", ne, True)):
        a = f[name]
        bad += int((a >= limit).sum()) + (0 if allow_missing else int((a < 0).sum()))
    coe = f["cellsOnEdge"]
    bad += int((coe[:, 0] < 0).sum())  # the first cell of an edge always exists
    eoe = f.get("edgesOnEdge")
    if eoe is not None and "nEdgesOnEdge" in f:
        used2 = np.arange(eoe.shape[1])[None, :] < f["nEdgesOnEdge"][:, None]
        bad += int((used2 & (eoe >= ne)).sum())
    R.add("index_ranges", bad == 0, "error", f"{bad} indices out of range" if bad else "",
          bad)
    if bad:
        return _finish(R, mesh, conv, "unknown", np.nan, {})

    # ------------------------------------------------------------------ topology
    cells = np.repeat(np.arange(n), f["nEdgesOnCell"])
    edges = f["edgesOnCell"][used]
    count = np.bincount(edges, minlength=ne)
    first = np.bincount(edges[coe[edges, 0] == cells], minlength=ne)
    second = np.bincount(edges[coe[edges, 1] == cells], minlength=ne)
    interior = coe[:, 1] >= 0
    nbad = int((interior & ((count != 2) | (first != 1) | (second != 1)
                            | (coe[:, 0] == coe[:, 1]))).sum())
    nbad += int((~interior & ((count != 1) | (first != 1))).sum())
    R.add("edge_two_cells", nbad == 0, "error",
          f"{nbad} edges not listed by exactly their cells" if nbad else "", nbad)
    across = np.where(coe[edges, 0] == cells, coe[edges, 1], coe[edges, 0])
    nbad = int((coc[used] != across).sum())
    R.add("cells_across_edges", nbad == 0, "error",
          f"{nbad} cellsOnCell entries not across edgesOnCell" if nbad else "", nbad)
    R.add("verticesOnCell_convention", conv["verticesOnCell"] != "inconsistent",
          "error" if conv["verticesOnCell"] == "inconsistent" else "warning",
          {"ccw-end": "", "cw-start": "verticesOnCell(j) is the clockwise start of "
           "edgesOnCell(j) (NCAR's older grids); the specification has its counter-clockwise "
           "end", "inconsistent": "verticesOnCell are not the ends of edgesOnCell"}
          [conv["verticesOnCell"]])
    if conv["verticesOnCell"] == "cw-start":
        R.checks["verticesOnCell_convention"]["ok"] = False
    voe = f["verticesOnEdge"]
    cov, eov = f["cellsOnVertex"], f["edgesOnVertex"]
    t = np.arange(nv)[:, None]
    has = cov >= 0
    # every cell of a vertex lists the vertex
    voc = f["verticesOnCell"]
    hit = np.zeros(cov.shape, dtype=bool)
    for j in range(voc.shape[1]):
        col = voc[:, j]
        ok = used[:, j]
        # vertex col[c] lists cell c in one of its slots
        for s in range(cov.shape[1]):
            m = ok & (cov[np.where(ok, col, 0), s] == np.arange(n))
            hit[col[m], s] = True
    nbad = int((has & ~hit).sum())
    R.add("cells_on_vertices", nbad == 0, "error",
          f"{nbad} cellsOnVertex entries whose cell does not list the vertex" if nbad else "",
          nbad)
    hase = eov >= 0
    safe = np.where(hase, eov, 0)
    nbad = int((hase & (voe[safe, 0] != t) & (voe[safe, 1] != t)).sum())
    R.add("edges_on_vertices", nbad == 0, "error",
          f"{nbad} edgesOnVertex entries not ending at the vertex" if nbad else "", nbad)
    # Euler characteristic
    chi = nv - ne + n
    if mesh.is_global:
        R.add("euler", chi == 2, "error", f"V - E + F = {chi}, not 2" if chi != 2 else "", chi)
    elif not mesh.on_sphere and not (coe < 0).any() and not (cov < 0).any():
        R.add("euler", chi == 0, "error",
              f"V - E + F = {chi}, not 0 (doubly periodic plane)" if chi != 0 else "", chi)
    else:
        R.add("euler", True, "warning", f"V - E + F = {chi} (a mesh with boundaries)", chi)

    # ------------------------------------------------------------------ orientation
    X, V, XE = mesh.cell_xyz, mesh.vertex_xyz, mesh.edge_xyz
    k_e = _normal(mesh, XE if mesh.on_sphere else X[coe[:, 0]])
    v1, v2 = V[voe[:, 0]], V[voe[:, 1]]
    tvec = _disp(mesh, v1, v2)
    mid = v1 + 0.5 * tvec
    c2 = np.where(interior[:, None], X[np.where(interior, coe[:, 1], 0)], 0.0)
    nvec = np.where(interior[:, None], _disp(mesh, X[coe[:, 0]], c2),
                    _disp(mesh, X[coe[:, 0]], mid))
    o = np.einsum("ij,ij->i", np.cross(nvec, tvec), k_e)
    _orientation(R, "edge_orientation", o, "edges with n x t . k <= 0")
    if "angleEdge" in f:
        worst, nbad = _angle_edge(mesh, f["angleEdge"], np.cross(tvec, k_e), k_e)
        R.add("angleEdge", nbad == 0, "warning",
              f"{nbad} edges whose angleEdge is more than {ANGLE_EDGE_TOL:g} rad (up to "
              f"{worst:.3g}) from the angle of their normal (t x k, cellsOnEdge(1) towards "
              "(2)) to local east at xEdge (to the x axis on a plane); MPAS turns winds to "
              "and from the edge normals by it" if nbad else "", worst)
    # cells counter-clockwise: signed area of the vertex polygon around the centre
    k = voc.shape[1]
    nxt = np.arange(k)[None, :] + 1
    nxt = np.where(nxt >= f["nEdgesOnCell"][:, None], 0, nxt)
    vn = np.take_along_axis(voc, nxt, axis=1)
    cc = np.repeat(np.arange(n)[:, None], k, axis=1)[used]
    area_fan = _tri_area(mesh, X[cc], V[voc[used]], V[vn[used]])
    cell_area = np.bincount(cc, weights=area_fan, minlength=n)
    _orientation(R, "cell_orientation", cell_area, "cells whose vertices run clockwise")
    full = has.all(axis=1)
    if full.any() and cov.shape[1] == 3:
        a_tri = _tri_area(mesh, X[cov[full, 0]], X[cov[full, 1]], X[cov[full, 2]])
        _orientation(R, "vertex_orientation", a_tri, "vertices whose cells run clockwise",
                     mixed="warning")
    # cellsOnVertex(j) lies between edgesOnVertex(j) and (j+1)
    deg = cov.shape[1]
    nxte = eov[:, list(range(1, deg)) + [0]]
    okp = has & (eov >= 0) & (nxte >= 0)
    sj = np.where(okp, eov, 0)
    sn = np.where(okp, nxte, 0)
    between = ((coe[sj, 0] == cov) | (coe[sj, 1] == cov)) & ((coe[sn, 0] == cov)
                                                              | (coe[sn, 1] == cov))
    nbad = int((okp & ~between).sum())
    R.add("vertex_order", nbad == 0, "warning",
          f"{nbad} cellsOnVertex(j) not between edgesOnVertex(j) and (j+1)" if nbad else "",
          nbad)

    # ------------------------------------------------------------------ metrics
    precision, tol, evidence = mesh_precision(mesh, float32_vars)
    if rtol is not None:
        tol = float(rtol)
    dc, dv = f["dcEdge"], f["dvEdge"]
    nbad = int((dc[interior] <= 0).sum() + (dv <= 0).sum() + (f["areaCell"] <= 0).sum())
    R.add("lengths_areas_positive", nbad == 0, "error",
          f"{nbad} non-positive dcEdge / dvEdge / areaCell" if nbad else "", nbad)
    if interior.any():
        R.metric("dcEdge_vs_coordinates", _rel_stats(
            dc[interior], _length(mesh, X[coe[interior, 0]], X[coe[interior, 1]]),
            _coordinate_floor(mesh, X))[1], tol,
            "max relative difference of dcEdge from the cell-centre distance (beyond the "
            "coordinates' rounding)")
    R.metric("dvEdge_vs_coordinates", _rel_stats(dv, _length(mesh, v1, v2),
                                                 _coordinate_floor(mesh, V))[1], tol,
             "max relative difference of dvEdge from the vertex distance (beyond the "
             "coordinates' rounding)")
    if mesh.on_sphere and mesh.radius and all(k in f for k in ("xEdge", "yEdge", "zEdge")):
        _edge_points(R, mesh, X, XE, coe, interior, dc, tol)
    rel = np.abs(f["areaCell"] - np.abs(cell_area)) / np.maximum(np.abs(cell_area), 1e-300)
    off = rel > tol
    obtuse_cells = _cells_at_obtuse(mesh, X, cov, has)
    # at a cut mesh's boundary a vertex has lost a cell, and with it the triangle that would
    # say whether it was obtuse: cells there are excepted when the interior shows the
    # convention (some interior cell next to an obtuse triangle differs too)
    cut = np.zeros(mesh.n_cells, dtype=bool)
    partial = ~has.all(axis=1) & has.any(axis=1)
    if partial.any():
        cut[cov[partial][has[partial]]] = True
    convention = bool((off & obtuse_cells & ~cut).any())
    excepted = obtuse_cells | (cut if convention else False)
    if off.any() and not (off & ~excepted).any():
        at_cut = int((off & cut & ~obtuse_cells).sum())
        R.add("areaCell_vs_coordinates", False, "warning",
              f"areaCell differs from its vertex polygon's area (up to {rel.max():.2g}) at "
              f"{int(off.sum())} cells, all next to obtuse Delaunay triangles"
              + (f" ({at_cut} at the cut boundary, where the triangle is gone)" if at_cut
                 else "") + ": the file's "
              "kites are unsigned (l'Huilier) areas, which do not add up to the cell there",
              float(rel.max()), tol)
    else:
        R.metric("areaCell_vs_coordinates", float(np.max(np.where(obtuse_cells & off, 0.0, rel)))
                 if len(rel) else 0.0, tol,
                 "max relative difference of areaCell from the area of its vertex polygon "
                 "(cells next to obtuse triangles excepted)")
    if mesh.is_global:
        total = 4.0 * np.pi * mesh.radius**2
        R.metric("area_cells", abs(f["areaCell"].sum() / total - 1.0), tol,
                 "relative difference of the total cell area from 4 pi R^2")
        if "areaTriangle" in f:
            R.metric("area_triangles", abs(f["areaTriangle"].sum() / total - 1.0), tol,
                     "relative difference of the total triangle area from 4 pi R^2")
    if "kiteAreasOnVertex" in f and "areaTriangle" in f:
        kite = f["kiteAreasOnVertex"]
        scale_t = float(np.mean(np.abs(f["areaTriangle"])))
        R.metric("kites_triangle",
                 float(np.max(np.abs(kite.sum(axis=1) - f["areaTriangle"]))) / scale_t, tol,
                 "max |sum of a vertex's kites - areaTriangle| / mean areaTriangle")
        per_cell = np.bincount(cov[has], weights=kite[has], minlength=n)
        R.metric("kites_cell",
                 float(np.max(np.abs(per_cell - f["areaCell"]))) / float(np.mean(f["areaCell"])),
                 tol, "max |sum of a cell's kites - areaCell| / mean areaCell")
    if eoe is not None and "weightsOnEdge" in f:
        sphere = 4.0 * np.pi * mesh.radius**2 if mesh.on_sphere and mesh.radius else None
        cells = trisk_cells(f["areaCell"], sphere) if "areaCell" in f else n
        R.metric("trisk_antisymmetry", _antisymmetry(f), trisk_tolerance(tol, cells),
                 "max |W(e,e') + W(e',e)| / max |W| with W = weightsOnEdge dcEdge / dvEdge")
    need = ("nEdgesOnEdge", "weightsOnEdge", "kiteAreasOnVertex", "areaCell", "dcEdge",
            "dvEdge", "cellsOnVertex", "verticesOnCell")
    sound = all(c["ok"] or c["severity"] != "error" for c in R.checks.values())
    if eoe is not None and sound and all(k in f for k in need) and interior.any():
        stencils, worst = _trisk_vs_formula(f)
        R.add("trisk_stencils", stencils == 0, "error",
              f"{stencils} edges with two cells whose TRiSK stencil (edgesOnEdge up to "
              "nEdgesOnEdge) is not the other edges of their two cells" if stencils else "",
              stencils)
        sphere = 4.0 * np.pi * mesh.radius**2 if mesh.on_sphere and mesh.radius else None
        cells = trisk_cells(f["areaCell"], sphere)
        R.metric("trisk_weights_formula", worst, max(trisk_tolerance(tol, cells), 1e-8),
                 "max |weightsOnEdge - the TRiSK formula (Thuburn et al. 2009: "
                 "(±)(1/2 - Σ kite / areaCell) dvEdge / dcEdge, from the file's kites)| / "
                 "max |weight|: the antisymmetry alone passes weights negated, scaled or 0")
    if eoe is not None and "nEdgesOnEdge" in f:
        nbad = _foreign_boundary_stencils(f)
        R.add("boundary_stencils", nbad == 0, "warning",
              f"{nbad} boundary edges whose TRiSK stencil (edgesOnEdge) holds edges that are "
              "not their cell's (a culler that keeps the whole row, as MPAS-Tools' does); "
              "sphcvt cull and sphcvt region give such an edge its cell's edges" if nbad
              else "", nbad)

    quality = _quality(mesh, used, X, V, cov, has)
    R.add("obtuse_triangles", quality.get("obtuse_triangles", 0) == 0, "warning",
          f"{quality.get('obtuse_triangles', 0)} Delaunay triangles with an angle above 90 "
          "degrees (their circumcentre, the Voronoi vertex, lies outside them)"
          if quality.get("obtuse_triangles", 0) else "", quality.get("obtuse_triangles", 0))
    _index_ids(R, f, (("indexToCellID", n), ("indexToEdgeID", ne), ("indexToVertexID", nv)))
    if "meshDensity" in f:
        dens = np.asarray(f["meshDensity"], dtype=np.float64)
        nbad = int((~(np.isfinite(dens) & (dens > 0))).sum())
        R.add("meshDensity", nbad == 0, "error",
              f"{nbad} cells whose meshDensity is not positive and finite (MPAS-A scales "
              "its horizontal diffusion by its inverse 4th root)" if nbad else "", nbad)
    if "lonVertex" in f and mesh.on_sphere:
        neg = bool((f["lonVertex"] < 0).any() or (f.get("lonCell", np.zeros(1)) < 0).any())
        R.add("longitude_range", not neg, "warning",
              "longitudes in [-pi, pi) (NCAR's older grids); the specification uses [0, 2 pi)"
              if neg else "")
    if mesh.on_sphere:
        ranges, mismatch, worst, ltol = latlon_problems(mesh, tol=tol)
        R.add("latlon_range", not ranges, "error", "; ".join(ranges))
        R.add("latlon_vs_coordinates", not mismatch, "error",
              "; ".join(mismatch) + (f" (up to {worst:.3g} rad, tolerance {ltol:.3g}): "
                                     "cull and region select by x/y/z and copy lat/lon"
                                     if mismatch else ""))
    if "bdyMaskCell" in f:
        from .region import boundary_mask_problems

        bad = boundary_mask_problems(mesh)
        R.add("bdyMask_layers", not bad, "error", "; ".join(bad))
    return _finish(R, mesh, conv, precision, tol, evidence, quality)


def _orientation(R: _Report, name: str, s: np.ndarray, what: str, *,
                 mixed: str = "error") -> None:
    """All positive: ok; all non-positive: a convention (warning); mixed: ``mixed``.

    ``cellsOnVertex`` order is a convention (the kites are matched by index, MPAS loops over
    ``vertexDegree``), so NCAR's unordered vertices are a warning; mixed cell or edge
    orientations break the discrete operators' signs (error).
    """
    s = np.asarray(s)
    pos, neg = int((s > 0).sum()), int((s <= 0).sum())
    if neg == 0:
        R.add(name, True, mixed, "", 0)
    elif pos == 0:
        R.add(name, False, "warning", f"all {what.split(' ')[0]} oriented clockwise (the "
              "specification is counter-clockwise)", neg)
    else:
        R.add(name, False, mixed, f"{neg} {what}", neg)


#: radians angleEdge may differ from the normal's direction before ``sphcvt check`` warns
#: (sphcvt's and MPAS-Tools' files agree to ~1e-15; NCAR's older x1 grids are 0.02 off near
#: the poles, and its x16 grid up to 2 rad where its coarse cells are large)
ANGLE_EDGE_TOL = 1e-3


def _angle_edge(mesh, angle, n, k) -> tuple[float, int]:
    """The largest difference (radians, wrapped to [0, pi]) between the stored ``angleEdge``
    and the angle from local east (the x axis on a plane) to the normals ``n`` at the edges,
    and how many differ by more than :data:`ANGLE_EDGE_TOL`; edges within 1e-9 of a pole,
    where east is undefined, and of zero length are skipped."""
    if mesh.on_sphere:
        from .mpas_fields import east_north

        east, north = east_north(k)
        ang = np.arctan2(np.einsum("ij,ij->i", n, north), np.einsum("ij,ij->i", n, east))
        ok = np.hypot(k[:, 0], k[:, 1]) > 1e-9
    else:
        ang = np.arctan2(n[:, 1], n[:, 0])
        ok = np.ones(len(n), dtype=bool)
    ok &= np.einsum("ij,ij->i", n, n) > 0
    diff = np.abs(np.angle(np.exp(1j * (ang - np.asarray(angle, dtype=np.float64)))))
    diff = np.where(ok & np.isfinite(diff), diff, np.where(ok, np.pi, 0.0))
    return (float(diff.max()) if len(diff) else 0.0), int((diff > ANGLE_EDGE_TOL).sum())


def _index_ids(R, f, sizes) -> None:
    """``indexToCellID`` / ``indexToEdgeID`` / ``indexToVertexID`` (read 0-based, as every
    index): MPAS reads the connectivity as these global IDs, 1-based in the file; sphcvt's
    readers take the connectivity as positions (as in every file the MPAS tools write, where
    the IDs are 1..n)."""
    for name, n in sizes:
        if name not in f:
            continue
        ids = np.asarray(f[name]).astype(np.int64).ravel()
        if len(ids) == n and np.array_equal(ids, np.arange(n)):
            R.add(name, True, "error", "")
            continue
        if len(ids) == n and np.array_equal(np.sort(ids), np.arange(n)):
            R.add(name, False, "warning", f"{name} is a permutation of 1..{n}, not in order: "
                  "MPAS reads the connectivity as these IDs, sphcvt as positions")
            continue
        hint = " (0-based: MPAS's IDs start at 1)" if len(ids) == n and np.array_equal(
            ids, np.arange(-1, n - 1)) else ""
        R.add(name, False, "error", f"{name} is not the IDs 1..{n}{hint}: "
              f"from {ids.min() + 1 if len(ids) else '-'} to "
              f"{ids.max() + 1 if len(ids) else '-'}, {len(ids) - len(np.unique(ids))} repeated")


def _cells_at_obtuse(mesh, X, cov, has) -> np.ndarray:
    """Cells with a vertex whose Delaunay triangle is obtuse, ``(nCells,)`` bool."""
    out = np.zeros(mesh.n_cells, dtype=bool)
    full = has.all(axis=1)
    if full.any() and cov.shape[1] == 3:
        ang = _angles(mesh, X[cov[full, 0]], X[cov[full, 1]], X[cov[full, 2]])
        ob = ang.max(axis=1) > np.pi / 2 - 1e-9
        out[cov[full][ob].ravel()] = True
    return out


def _edge_points(R: _Report, mesh, X, XE, coe, interior, dc, tol: float) -> None:
    """Edge points on the sphere (an error beyond :data:`RADIUS_ERROR`), and at the midpoint of
    their two cell centres (where the Delaunay arc crosses its Voronoi edge's great circle:
    MPAS-Tools', NCAR's and sphcvt's meshes, to rounding; a warning beyond ``tol`` of dcEdge,
    or 1e-6 of it)."""
    norm = np.linalg.norm(XE, axis=1)
    rel = float(np.max(np.abs(norm / mesh.radius - 1.0))) if len(norm) else 0.0
    R.add("edge_points_on_sphere", rel <= RADIUS_WARNING,
          "error" if not rel < RADIUS_ERROR else "warning",
          "" if rel <= RADIUS_WARNING else f"xEdge/yEdge/zEdge lie up to {rel:.3g} (relative) "
          f"off the sphere of the file's radius {mesh.radius:.10g}", rel)
    if not interior.any():
        return
    mid = X[coe[interior, 0]] + X[coe[interior, 1]]
    with np.errstate(invalid="ignore", divide="ignore"):
        off = great_circle_angle(unit_rows(mid), unit_rows(XE[interior])) * mesh.radius
        rel_e = off / np.where(dc[interior] > 0, dc[interior], np.inf)
    worst = float(np.max(np.where(np.isfinite(rel_e), rel_e, np.inf)))
    limit = max(float(tol), 1e-6)
    nbad = int((~(rel_e <= limit)).sum())
    R.add("edge_points_position", nbad == 0, "warning",
          f"{nbad} edge points away from the midpoint of their two cell centres (up to "
          f"{worst:.3g} of dcEdge; MPAS takes fEdge and its reconstructions from them)"
          if nbad else "", worst)


#: interior edges whose TRiSK stencil is compared with the formula at a time (~100 MB)
_TRISK_ROWS = 1 << 17


def _trisk_vs_formula(f, *, rows: int = _TRISK_ROWS) -> tuple[int, float]:
    """``(stencils, worst)``: the edges with two cells whose stencil (``edgesOnEdge`` up to
    ``nEdgesOnEdge``) is not, as a set, the formula's -- the other edges of their two cells --
    and over the others ``max |w_file - w_formula| / max |w_formula|``, matched by the
    stencil's edge (so any order within a row passes).  The formula is
    :func:`sphcvt.grids.trisk.trisk_rows` on the file's own (canonical) kites and areas."""
    coe = f["cellsOnEdge"]
    inter = np.flatnonzero((coe >= 0).all(axis=1))
    t = trisk_csr(f)
    eoe, woe, neoe = f["edgesOnEdge"], f["weightsOnEdge"], f["nEdgesOnEdge"]
    width = max(eoe.shape[1], 2 * t.max_edges)
    big = np.iinfo(np.int64).max
    stencils, worst, top = 0, 0.0, 0.0
    for lo in range(0, len(inter), rows):
        e = inter[lo:lo + rows]
        ee, we, ne_ = trisk_rows(t, e, width=width)
        got_n = np.asarray(neoe[e], dtype=np.int64)
        slots = np.arange(width)[None, :]
        ge = np.full((len(e), width), -1, dtype=np.int64)
        gw = np.zeros((len(e), width))
        ge[:, :eoe.shape[1]] = eoe[e]
        gw[:, :eoe.shape[1]] = woe[e]
        used = slots < got_n[:, None]
        ge = np.where(used, ge, big)
        gw = np.where(used, gw, 0.0)
        fe = np.where(slots < ne_[:, None], ee, big)
        fw = we
        # rows in the formula's order (sphcvt's, MPAS-Tools', NCAR's) compare as they are;
        # the others are sorted by edge first
        other = np.flatnonzero(~(ge == fe).all(axis=1))
        if len(other):
            o1, o2 = np.argsort(ge[other], axis=1), np.argsort(fe[other], axis=1)
            ge[other] = np.take_along_axis(ge[other], o1, 1)
            gw[other] = np.take_along_axis(gw[other], o1, 1)
            fe[other] = np.take_along_axis(fe[other], o2, 1)
            fw = fw.copy()
            fw[other] = np.take_along_axis(fw[other], o2, 1)
        same = (ge == fe).all(axis=1) & (got_n == ne_)
        stencils += int((~same).sum())
        top = max(top, float(np.max(np.abs(we))) if we.size else 0.0)
        if same.any():
            worst = max(worst, float(np.max(np.abs(gw[same] - fw[same]))))
    return stencils, (worst / top if top > 0 else 0.0)


def _foreign_boundary_stencils(f) -> int:
    """Boundary edges (``cellsOnEdge(2)`` missing) whose stencil entries are not all edges of
    their one cell, or not as many as it has other edges."""
    coe, eoe, neoe = f["cellsOnEdge"], f["edgesOnEdge"], f["nEdgesOnEdge"]
    bnd = np.flatnonzero((coe[:, 1] < 0) & (coe[:, 0] >= 0))
    if not len(bnd):
        return 0
    c = coe[bnd, 0]
    eoc, nec = f["edgesOnCell"], f["nEdgesOnCell"]
    own = np.where(np.arange(eoc.shape[1])[None, :] < nec[c][:, None], eoc[c], -2)
    used = np.arange(eoe.shape[1])[None, :] < neoe[bnd][:, None]
    row = np.where(used, eoe[bnd], -3)
    member = (row[:, :, None] == own[:, None, :]).any(axis=2)
    bad = (used & ~member).any(axis=1) | (neoe[bnd] != nec[c] - 1)
    return int(bad.sum())


def _antisymmetry(f, *, chunk: int = 8_000_000) -> float:
    """max |W(e,e') + W(e',e)| / max |W|, W = weightsOnEdge dcEdge / dvEdge, over the pairs
    present both ways (a boundary stencil cut by a region has no partner and is skipped).

    Pairs are matched by sorting ``(e, e')`` keys, in groups of ``min(e, e') mod K`` so that
    the sort never holds more than ``chunk`` entries (memory stays ~1 GB at 2.6M cells)."""
    eoe, w = f["edgesOnEdge"], f["weightsOnEdge"]
    ne = len(eoe)
    dc, dv = f["dcEdge"], f["dvEdge"]
    valid = eoe >= 0
    total = int(valid.sum())
    if not total:
        return 0.0
    idx_t = np.int32 if ne < 2**31 - 1 else np.int64
    rows = np.repeat(np.arange(ne, dtype=idx_t), valid.sum(axis=1))
    cols = eoe[valid].astype(idx_t)
    m = w[valid] * dc[rows] / dv[cols]
    del valid
    scale = max(float(np.max(np.abs(m))), 1e-300)
    groups = max(1, int(np.ceil(total / chunk)))
    lo = np.minimum(rows, cols)
    worst, found_any = 0.0, False
    for g in range(groups):
        sel = np.flatnonzero(lo % groups == g) if groups > 1 else np.arange(total)
        r, c, v = rows[sel].astype(np.int64), cols[sel].astype(np.int64), m[sel]
        key = r * ne + c
        key_t = c * ne + r
        order = np.argsort(key)
        ks = key[order]
        pos = np.clip(np.searchsorted(ks, key_t), 0, len(ks) - 1)
        found = ks[pos] == key_t
        if found.any():
            found_any = True
            worst = max(worst, float(np.max(np.abs(v[found] + v[order][pos][found]))))
    if not found_any:
        return np.inf
    return worst / scale


def _quality(mesh, used, X, V, cov, has) -> dict:
    f = mesh.fields
    sizes = np.asarray(f["nEdgesOnCell"])
    eoc = np.where(used, f["edgesOnCell"], 0)
    dvc = f["dvEdge"][eoc]
    dvmax = np.where(used, dvc, -np.inf).max(axis=1)
    dvmin = np.where(used, dvc, np.inf).min(axis=1)
    cq = dvmin / dvmax
    coe = f["cellsOnEdge"]
    interior = coe[:, 1] >= 0
    dce = np.where(interior, f["dcEdge"], 0.0)[eoc]
    cnt = (used & interior[eoc]).sum(axis=1)
    spacing = np.where(used, dce, 0.0).sum(axis=1) / np.maximum(cnt, 1)
    full = has.all(axis=1)
    out = {"cellQuality": _stats(cq), "polygons": {str(k): int(v) for k, v in
                                                    enumerate(np.bincount(sizes)) if v},
           "hexagon_share": float(np.mean(sizes == 6))}
    if full.any() and cov.shape[1] == 3:
        a, b, c = X[cov[full, 0]], X[cov[full, 1]], X[cov[full, 2]]
        from .quality import is_obtuse

        ang = _angles(mesh, a, b, c)
        out["obtuse_triangles"] = int(is_obtuse(ang.max(axis=1)).sum())
        out["triangleAngleQuality"] = _stats(ang.min(axis=1) / ang.max(axis=1))
        out["max_triangle_angle_deg"] = float(np.degrees(ang.max()))
        out["min_triangle_angle_deg"] = float(np.degrees(ang.min()))
    out["_spacing"] = spacing[cnt > 0]
    return out


def _angles(mesh, a, b, c) -> np.ndarray:
    if mesh.on_sphere:
        from .quality import triangle_angles

        R = mesh.radius
        return triangle_angles(a / R, b / R, c / R)

    def ang(p, q, r):
        u, w = _disp(mesh, p, q), _disp(mesh, p, r)
        return np.arctan2(np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]),
                          np.einsum("ij,ij->i", u, w))

    return np.stack([ang(a, b, c), ang(b, c, a), ang(c, a, b)], axis=1)


def _stats(x) -> dict:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not len(x):
        return {}
    q = np.quantile(x, [0.01, 0.05, 0.5, 0.95, 0.99])
    return {"min": float(x.min()), "q01": float(q[0]), "q05": float(q[1]),
            "median": float(q[2]), "q95": float(q[3]), "q99": float(q[4]),
            "mean": float(x.mean()), "max": float(x.max())}


def _finish(R: _Report, mesh, conv, precision, tol, evidence, quality=None) -> dict:
    from .resolution import EARTH_RADIUS_KM

    errors = [k for k, v in R.checks.items() if not v["ok"] and v["severity"] == "error"]
    warnings = [k for k, v in R.checks.items() if not v["ok"] and v["severity"] == "warning"]
    kind = ("planar" + (" periodic" if _periods(mesh) != (0.0, 0.0) else "")
            if not mesh.on_sphere else ("global sphere" if mesh.is_global else
                                        "sphere with boundaries (culled or regional)"))
    info = {"nCells": mesh.n_cells, "nEdges": mesh.n_edges, "nVertices": mesh.n_vertices,
            "maxEdges": mesh.max_edges, "kind": kind, "sphere_radius": float(mesh.radius)}
    for name in ("bdyMaskCell",):
        if name in mesh.fields:
            info["bdyMaskCell_counts"] = {str(k): int(v) for k, v in
                                          enumerate(np.bincount(mesh.fields[name])) if v}
    rep = {"ok": not errors, "errors": errors, "warnings": warnings, "mesh": info,
           "conventions": conv, "precision": precision,
           "tolerance": None if not np.isfinite(tol) else float(tol),
           "precision_evidence": evidence, "checks": R.checks}
    if quality:
        spacing = quality.pop("_spacing")
        rep["quality"] = quality
        if len(spacing):
            unit_sphere = mesh.on_unit_sphere
            scale = EARTH_RADIUS_KM if unit_sphere else 1e-3
            rep["resolution"] = {
                "gridSpacing_km": _stats(spacing * scale),
                "note": ("unit-sphere mesh: lengths scaled to MPAS's Earth radius "
                         "6371.229 km" if unit_sphere else "lengths in the file's metres")}
    return rep


def format_report(rep: dict) -> str:
    """A short human-readable summary of a :func:`check_mesh` report."""
    lines = []
    m = rep["mesh"]
    fmt = f"{rep['format']} " if rep.get("format", "MPAS") != "MPAS" else ""
    lines.append(f"{rep.get('file', 'mesh')}: {fmt}{m['kind']}, {m['nCells']} cells, "
                 f"{m['nEdges']} edges, {m['nVertices']} {'nodes' if fmt else 'vertices'}")
    if fmt:
        lines.extend(f"  note: {c}" for c in rep.get("conventions", []))
    if rep.get("tolerance") is not None:
        lines.append(f"precision {rep['precision']}: {'area' if fmt else 'metric'} tolerance "
                     f"{rep['tolerance']:g}")
    for name, c in rep["checks"].items():
        if c["ok"]:
            continue
        tag = "ERROR  " if c["severity"] == "error" else "warning"
        lines.append(f"  {tag} {describe_failure(name, c)}")
    q = rep.get("quality", {})
    if "triangleAngleQuality" in q:
        lines.append(f"  quality: cellQuality min {q['cellQuality']['min']:.3f}, "
                     f"max triangle angle {q['max_triangle_angle_deg']:.1f} deg, "
                     f"{q.get('obtuse_triangles', 0)} obtuse, hexagons "
                     f"{100 * q['hexagon_share']:.1f} %")
    r = rep.get("resolution", {}).get("gridSpacing_km")
    if r:
        lines.append(f"  gridSpacing: {r['min']:.4g} .. {r['max']:.4g} km "
                     f"(median {r['median']:.4g})")
    r = rep.get("resolution", {}).get("cell_size_km")
    if r:
        lines.append(f"  cell size (sqrt area): {r['min']:.4g} .. {r['max']:.4g} km "
                     f"(median {r['median']:.4g})")
    lines.append("PASS" if rep["ok"] else f"FAIL ({len(rep['errors'])} errors)")
    return "\n".join(lines)
