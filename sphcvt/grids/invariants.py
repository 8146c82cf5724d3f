"""Invariants every exported mesh must satisfy; run by every writer before it writes.

:func:`check_invariants` evaluates, on an :class:`sphcvt.grids.mpas.MPASMesh` (from memory or
read back from a file):

``area_cells``          Σ areaCell = 4πR²
``area_triangles``      Σ areaTriangle = 4πR²
``kites_triangle``      Σ_j kiteAreasOnVertex(j, v) = areaTriangle(v) for every vertex
``kites_cell``          Σ over a cell's kites = areaCell(i) for every cell
``euler``               nVertices − nEdges + nCells = 2
``edge_two_cells``      every edge appears in exactly two cells' edgesOnCell, once as the first
                        and once as the second cell of cellsOnEdge, and the cells are distinct
``index_ranges``        every index is in range (or padding exactly beyond nEdgesOnCell)
``lengths_positive``    dcEdge > 0 and dvEdge > 0
``orientation``         (x_c2 − x_c1) × (x_v2 − x_v1) · x_e > 0 on every edge, and
                        verticesOnCell(j) is the counter-clockwise end of edgesOnCell(j)
``vertex_order``        cellsOnVertex(j) is the cell between edgesOnVertex(j) and (j+1)
``trisk_antisymmetry``  dcEdge(e) w(e,e') / dvEdge(e') = −dcEdge(e') w(e',e) / dvEdge(e):
                        the Coriolis term does no work (Thuburn et al. 2009, energy
                        conservation); zero relative to max |w| (tolerance
                        :func:`trisk_tolerance`: 10 rtol, or the weights' rounding floor
                        ∝ 4πR² / min areaCell beyond ~565,000 such cells, at most 1e-5)
``area_cells_ellipsoid`` (when WGS84 metrics are present) Σ areaCellEllipsoid = the WGS84 area
``trisk_geostrophic``   the weights map a discretely divergence-free velocity (from a vertex
                        streamfunction ψ, u = Δψ / dvEdge) to a discrete gradient: its
                        circulation around every triangle vanishes (Thuburn et al. 2009,
                        stationary geostrophic modes); checked for three fixed ψ

Tolerances are relative to the natural scale of each quantity (default ``1e-9``).
"""

from __future__ import annotations

import numpy as np

from .._validate import as_flag, positive_float, positive_int
from ..errors import InputError, SphcvtError

__all__ = ["MeshInvariantError", "check_invariants", "check_before_write", "circulation",
           "reconstruct_tangential", "InvariantChecks", "index_errors", "trisk_tolerance",
           "trisk_cells", "TRISK_ROUNDING_PER_CELL", "TRISK_FLOOR_MAX"]


class MeshInvariantError(SphcvtError, ValueError):
    """A mesh violates an invariant (see :func:`check_invariants`)."""


#: rounding floor of ``trisk_antisymmetry`` per cell.  The weights are ratios of kite and cell
#: areas, which for cells of width h on a sphere of radius R carry a relative rounding of about
#: ε (R/h)^2 ∝ ε n; measured on icosahedral SCVTs: 2.76e-9 at 2,621,442 cells and 1.10e-8 at
#: 10,485,762 (1.05e-15 n, both correct meshes), so a fixed 1e-8 refused every mesh beyond ~9.5
#: million cells.  The floor, 1000 ε / (4π) per cell, is 17x the measured rounding and still
#: ~1e-7 at 10^7 cells, far below what a wrong weight gives (1e-3 and more)
TRISK_ROUNDING_PER_CELL = 1000.0 * float(np.finfo(float).eps) / (4.0 * np.pi)


#: the largest rounding floor ``trisk_antisymmetry`` is ever given: a wrong weight shows at
#: 1e-3 and more, so the check can always fail, however small a mesh's smallest cell
TRISK_FLOOR_MAX = 1e-5


def trisk_tolerance(rtol: float, n_cells: float) -> float:
    """Tolerance of ``trisk_antisymmetry`` for a mesh of ``n_cells`` cells -- for a
    variable-resolution mesh its :func:`trisk_cells`, the count of a quasi-uniform mesh of its
    smallest cells: ``max(10 rtol, min(TRISK_ROUNDING_PER_CELL * n_cells, TRISK_FLOOR_MAX))``
    (the floor exceeds 10 rtol only beyond ~565,000 such cells at the default ``rtol`` 1e-9)."""
    return max(10.0 * float(rtol),
               min(TRISK_ROUNDING_PER_CELL * float(n_cells), TRISK_FLOOR_MAX))


def trisk_cells(area_cell, sphere_area: float | None = None) -> float:
    """``A / min areaCell``: the cell count of a quasi-uniform mesh on the whole surface whose
    cells are as small as this mesh's smallest (about nCells for a quasi-uniform global mesh).

    ``A`` is the sphere's area ``4 π R^2`` when given (a regional mesh rounds like the global
    mesh its coordinates come from), else ``Σ areaCell``.  The weights' rounding is ε (R/h)^2
    at the *smallest* cells, so a refined mesh needs the floor of its finest width: a 60-3 km
    mesh of 835,586 cells (smallest cell 5.44 km²) rounds like a 9.4e7-cell quasi-uniform mesh
    (measured 5.52e-8, against the nCells floor 1.48e-8 that refused it; its floor is now
    1.66e-6).  :data:`TRISK_FLOOR_MAX` caps what one tiny cell can do."""
    a = np.asarray(area_cell, dtype=float)
    if a.size == 0:
        return 0.0
    lo = float(np.min(a))
    total = float(sphere_area) if sphere_area else float(np.sum(a))
    return total / lo if lo > 0 and np.isfinite(lo) else float(a.size)


def reconstruct_tangential(mesh, u: np.ndarray) -> np.ndarray:
    """TRiSK tangential velocity ``v_e = Σ_j weightsOnEdge(j, e) u(edgesOnEdge(j, e))``, ``(nEdges,)``."""
    f = mesh.fields
    eoe = f["edgesOnEdge"]
    w = f["weightsOnEdge"]
    valid = eoe >= 0
    return np.where(valid, w * np.asarray(u)[np.where(valid, eoe, 0)], 0.0).sum(axis=1)


def circulation(mesh, x: np.ndarray) -> np.ndarray:
    """Counter-clockwise circulation ``Σ ±dcEdge x_e`` of an edge field around each triangle.

    ``x`` holds components along ``cellsOnEdge(1) → cellsOnEdge(2)``; going counter-clockwise
    around a vertex that is ``verticesOnEdge(1)`` of an edge runs against that direction.
    """
    f = mesh.fields
    eov = f["edgesOnVertex"]
    t = np.arange(len(eov))[:, None]
    sign = np.where(f["verticesOnEdge"][eov, 0] == t, -1.0, 1.0)
    return (sign * f["dcEdge"][eov] * np.asarray(x)[eov]).sum(axis=1)


def _check(report: dict, name: str, value: float, tol: float, detail: str = "") -> None:
    ok = bool(np.isfinite(value) and value <= tol)
    report[name] = {"value": float(value), "tol": float(tol), "ok": ok}
    if detail:
        report[name]["detail"] = detail


#: rows per piece when the checks run on a mesh in memory (the TRiSK rows go by a quarter)
ROWS = 1 << 16


def _ranges(total: int, rows: int):
    for a in range(0, total, rows):
        yield a, min(a + rows, total)


def _bad_padded(a: np.ndarray, used: np.ndarray, limit: int) -> int:
    return int((used & ((a < 0) | (a >= limit))).sum()) + int((~used & (a != -1)).sum())


def _bad_full(a: np.ndarray, limit: int) -> int:
    return int(((a < 0) | (a >= limit)).sum())


def index_errors(group: str, f: dict, n: int, ne: int, nv: int) -> int:
    """Out-of-range or misplaced indices in rows of one group of fields (``"edges"``,
    ``"cells"``, ``"vertices"``, ``"trisk"``, see :mod:`sphcvt.grids.mpas_fields`)."""
    if group == "edges":
        return _bad_full(f["cellsOnEdge"], n) + _bad_full(f["verticesOnEdge"], nv)
    if group == "cells":
        neoc = f["nEdgesOnCell"]
        used = np.arange(f["edgesOnCell"].shape[1])[None, :] < neoc[:, None]
        return (_bad_padded(f["edgesOnCell"], used, ne)
                + _bad_padded(f["verticesOnCell"], used, nv)
                + _bad_padded(f["cellsOnCell"], used, n))
    if group == "vertices":
        return _bad_full(f["edgesOnVertex"], ne) + _bad_full(f["cellsOnVertex"], n)
    if group == "trisk":
        eoe = f["edgesOnEdge"]
        used = np.arange(eoe.shape[1])[None, :] < f["nEdgesOnEdge"][:, None]
        return _bad_padded(eoe, used, ne)
    raise ValueError(f"unknown group {group!r}")


def _add_saturated(acc: np.ndarray, idx: np.ndarray) -> None:
    """``acc[i] += (occurrences of i in idx)``, saturating at 3 (uint8 counters)."""
    if len(idx):
        u, c = np.unique(idx, return_counts=True)
        acc[u] = np.minimum(acc[u].astype(np.int64) + c, 3)


class InvariantChecks:
    """The checks of :func:`check_invariants`, fed with rows of the mesh piece by piece.

    A mesh in memory is checked by :func:`check_invariants`; the streaming writer
    :func:`sphcvt.grids.mpas.export_mpas` feeds each piece it writes (:meth:`feed`) and calls
    :meth:`finish` before the file is renamed into place.  Besides references to whole-mesh
    arrays it is given, it keeps ~0.1 kB per cell: three tangential reconstructions for the
    geostrophic check (24 B per edge), one-byte edge counters, per-cell kite sums.

    Parameters
    ----------
    n_cells, n_edges, n_vertices : int
    radius : float
    cells_on_edge, vertices_on_edge : (nEdges, 2) int
        0-based.
    cell_xyz, vertex_xyz : (nCells, 3), (nVertices, 3) float
        Cartesian cell centres and vertices (m).
    dc, dv : (nEdges,) float
        ``dcEdge`` and ``dvEdge``.
    area_cell : (nCells,) float
    rtol : float
    trisk_rows : tuple of (nEdges, w) arrays, optional
        ``(edgesOnEdge, weightsOnEdge)`` of the whole mesh, where the transposed TRiSK entries
        are looked up; without it every TRiSK piece carries them (``_partner``).
    """

    def __init__(self, *, n_cells: int, n_edges: int, n_vertices: int, radius: float,
                 cells_on_edge, vertices_on_edge, cell_xyz, vertex_xyz, dc, dv, area_cell,
                 rtol: float = 1e-9, trisk_rows=None) -> None:
        self.n, self.ne, self.nv = int(n_cells), int(n_edges), int(n_vertices)
        self.R = float(radius)
        self.coe, self.voe = cells_on_edge, vertices_on_edge
        self.X, self.V = cell_xyz, vertex_xyz
        self.dc, self.dv, self.area = dc, dv, area_cell
        self.rtol = rtol
        self.lookup = trisk_rows
        self.tri_sum = self.tri_abs = self.kite_tri = 0.0
        self.per_cell = np.zeros(self.n)
        self.cov_ok = True
        self.count = np.zeros(self.ne, dtype=np.uint8)
        self.first = np.zeros(self.ne, dtype=np.uint8)
        self.second = np.zeros(self.ne, dtype=np.uint8)
        self.coc_bad = self.lengths_bad = self.orient_bad = 0
        self.order_bad = 0
        self.m_max = self.anti = 0.0
        self.x = np.zeros((3, self.ne))
        self.index_bad = 0

    # ------------------------------------------------------------------ streaming
    def feed(self, piece) -> None:
        """Check one :class:`~sphcvt.grids.mpas_fields.Piece`; raises
        :class:`MeshInvariantError` at once on an index out of range (nothing after could be
        trusted)."""
        f, a, b = piece.fields, piece.start, piece.stop
        bad = index_errors(piece.group, f, self.n, self.ne, self.nv)
        if bad:
            self.index_bad += bad
            raise MeshInvariantError(f"mesh invariants failed: index_ranges ({bad} out-of-range "
                                     f"or misplaced indices in the {piece.group} rows "
                                     f"{a}:{b})")
        if piece.group == "edges":
            self.edges(a, b, f)
        elif piece.group == "cells":
            self.cells(a, b, f)
        elif piece.group == "vertices":
            self.vertex_metrics(a, b, f)
            self.vertex_topology(a, b, f)
        elif piece.group == "trisk":
            self.trisk(a, b, f)

    # ------------------------------------------------------------------ rows
    def vertex_metrics(self, a: int, b: int, f: dict) -> None:
        """Kites against areaTriangle and (summed per cell) areaCell."""
        kite, tri = f["kiteAreasOnVertex"], f["areaTriangle"]
        self.tri_sum += float(tri.sum())
        self.tri_abs += float(np.abs(tri).sum())
        self.kite_tri = max(self.kite_tri, float(np.max(np.abs(kite.sum(axis=1) - tri))))
        cov = f["cellsOnVertex"]
        if bool(((cov >= 0) & (cov < self.n)).all()):
            self.per_cell += np.bincount(cov.ravel(), weights=kite.ravel(), minlength=self.n)
        else:
            self.cov_ok = False

    def edges(self, a: int, b: int, f: dict) -> None:
        coe, voe = f["cellsOnEdge"], f["verticesOnEdge"]
        dc, dv = f["dcEdge"], f["dvEdge"]
        self.count[a + np.flatnonzero(coe[:, 0] == coe[:, 1])] = 3  # counted as a bad edge
        self.lengths_bad += int((dc <= 0).sum() + (dv <= 0).sum())
        X, V = self.X, self.V
        XE = np.stack([f["xEdge"], f["yEdge"], f["zEdge"]], axis=1)
        o = np.einsum("ij,ij->i", np.cross(X[coe[:, 1]] - X[coe[:, 0]],
                                           V[voe[:, 1]] - V[voe[:, 0]]), XE)
        self.orient_bad += int((o <= 0).sum())

    def cells(self, a: int, b: int, f: dict) -> None:
        neoc, eoc = f["nEdgesOnCell"], f["edgesOnCell"]
        used = np.arange(eoc.shape[1])[None, :] < neoc[:, None]
        cells = np.repeat(np.arange(a, b), neoc)
        edges = eoc[used]
        coe, voe = self.coe, self.voe
        is_first = coe[edges, 0] == cells
        _add_saturated(self.count, edges)
        _add_saturated(self.first, edges[is_first])
        _add_saturated(self.second, edges[coe[edges, 1] == cells])
        across = np.where(is_first, coe[edges, 1], coe[edges, 0])
        self.coc_bad += int((f["cellsOnCell"][used] != across).sum())
        ccw_end = np.where(is_first, voe[edges, 1], voe[edges, 0])
        self.orient_bad += int((f["verticesOnCell"][used] != ccw_end).sum())

    def vertex_topology(self, a: int, b: int, f: dict) -> None:
        eov, cov = f["edgesOnVertex"], f["cellsOnVertex"]
        coe, voe = self.coe, self.voe
        t = np.arange(a, b)[:, None]
        after = np.where(voe[eov, 0] == t, coe[eov, 0], coe[eov, 1])
        bad = int((after != cov).sum())
        nxt = eov[:, [1, 2, 0]]
        shares = (coe[nxt, 0] == cov) | (coe[nxt, 1] == cov)
        self.order_bad += bad + int((~shares).sum())

    def _psi(self, i: int, P: np.ndarray) -> np.ndarray:
        """The three vertex streamfunctions of the geostrophic check at vertices ``P``."""
        R = self.R
        if i == 0:
            return P[..., 2] / R
        if i == 1:
            return (P[..., 0] * P[..., 1]) / R**2
        return np.sin(3.0 * P[..., 0] / R) * np.cos(2.0 * P[..., 1] / R)

    def trisk(self, a: int, b: int, f: dict) -> None:
        """Antisymmetry of dcEdge w / dvEdge, and the tangential reconstructions of three
        discretely divergence-free velocities (for the geostrophic check in :meth:`finish`)."""
        eoe, w = f["edgesOnEdge"], f["weightsOnEdge"]
        dc, dv = self.dc, self.dv
        valid = eoe >= 0
        rows = np.repeat(np.arange(a, b), valid.sum(axis=1))
        cols = eoe[valid]
        m = w[valid] * dc[rows] / dv[cols]
        if len(m):
            self.m_max = max(self.m_max, float(np.max(np.abs(m))))
        if "_partner" in f:
            partner = f["_partner"][valid]
        else:
            eoe_all, w_all = self.lookup
            match = eoe_all[cols] == rows[:, None]
            found = match.any(axis=1)
            j = np.argmax(match, axis=1)
            partner = np.where(found, w_all[cols, j] * dc[cols] / dv[rows], np.inf)
        if len(m):
            self.anti = max(self.anti, float(np.max(np.abs(m + partner))))
        del rows, cols, m, partner
        safe = np.where(valid, eoe, 0)
        voe, V = self.voe, self.V
        P1, P0 = V[voe[safe, 1]], V[voe[safe, 0]]
        dvs = dv[safe]
        for i in range(3):
            vel = (self._psi(i, P1) - self._psi(i, P0)) / dvs
            self.x[i, a:b] = np.where(valid, w * vel, 0.0).sum(axis=1)

    # ------------------------------------------------------------------ report
    def finish(self, *, edges_on_vertex=None, index_bad: int | None = None,
               rows: int = ROWS) -> dict:
        """The report (see :func:`check_invariants`).  ``edges_on_vertex`` (the whole array)
        is needed unless the indices were bad (``index_bad``: the report stops there)."""
        rtol, R, n, ne, nv = self.rtol, self.R, self.n, self.ne, self.nv
        total = 4.0 * np.pi * R * R
        rep: dict = {}
        _check(rep, "area_cells", abs(self.area.sum() / total - 1.0), rtol)
        _check(rep, "area_triangles", abs(self.tri_sum / total - 1.0), rtol)
        _check(rep, "kites_triangle", self.kite_tri / (self.tri_abs / nv), rtol)
        if self.cov_ok:
            _check(rep, "kites_cell", float(np.max(np.abs(self.per_cell - self.area)))
                   / float(np.mean(self.area)), rtol)
        else:
            _check(rep, "kites_cell", np.inf, rtol, "cellsOnVertex out of range")
        _check(rep, "euler", abs(nv - ne + n - 2), 0)
        bad = self.index_bad if index_bad is None else index_bad
        _check(rep, "index_ranges", bad, 0, "count of out-of-range or misplaced indices")
        if bad:
            rep["all_ok"] = False
            return rep
        nbad = int(((self.count != 2) | (self.first != 1) | (self.second != 1)).sum())
        _check(rep, "edge_two_cells", nbad + self.coc_bad, 0,
               "edges not shared by exactly two cells, or cellsOnCell not across edgesOnCell")
        _check(rep, "lengths_positive", self.lengths_bad, 0)
        _check(rep, "orientation", self.orient_bad, 0, "edges with n x t . k <= 0, or "
               "verticesOnCell(j) not the counter-clockwise end of edgesOnCell(j)")
        _check(rep, "vertex_order", self.order_bad, 0,
               "cellsOnVertex(j) not between edgesOnVertex(j) and edgesOnVertex(j+1)")
        _check(rep, "trisk_antisymmetry", self.anti / max(self.m_max, 1e-300),
               trisk_tolerance(rtol, trisk_cells(self.area, total)))
        worst = 0.0
        dc, voe, x = self.dc, self.voe, self.x
        scales = [float(np.max(np.abs(x[i]))) * float(np.mean(dc)) * 3.0 for i in range(3)]
        for t0, t1 in _ranges(nv, rows):
            eov = edges_on_vertex[t0:t1]
            t = np.arange(t0, t1)[:, None]
            sdc = np.where(voe[eov, 0] == t, -1.0, 1.0) * dc[eov]
            for i in range(3):
                circ = (sdc * x[i][eov]).sum(axis=1)
                worst = max(worst, float(np.max(np.abs(circ))) / max(scales[i], 1e-300))
        _check(rep, "trisk_geostrophic", worst, rtol * 10)
        rep["all_ok"] = all(v["ok"] for k, v in rep.items() if isinstance(v, dict))
        return rep


def _mesh_groups(mesh, rows: int):
    """The mesh's fields as (group, a, b, rows of the fields) pieces (views)."""
    from .mpas_fields import Piece

    f = mesh.fields
    groups = (
        ("edges", mesh.n_edges, rows, ("cellsOnEdge", "verticesOnEdge", "dcEdge", "dvEdge",
                                       "xEdge", "yEdge", "zEdge")),
        ("cells", mesh.n_cells, rows, ("nEdgesOnCell", "edgesOnCell", "verticesOnCell",
                                       "cellsOnCell")),
        ("vertices", mesh.n_vertices, rows, ("edgesOnVertex", "cellsOnVertex",
                                             "kiteAreasOnVertex", "areaTriangle")),
        ("trisk", mesh.n_edges, max(rows // 4, 1), ("edgesOnEdge", "weightsOnEdge",
                                                    "nEdgesOnEdge")),
    )
    for group, total, step, names in groups:
        for a, b in _ranges(total, step):
            yield Piece(group, "", a, b, {k: f[k][a:b] for k in names})


def require_mesh(mesh, name: str = "mesh") -> None:
    """A ``TypeError`` naming ``name`` unless ``mesh`` is a mesh (an
    :class:`~sphcvt.grids.mpas.MPASMesh` or anything with its ``fields``)."""
    if not hasattr(mesh, "fields"):
        raise TypeError(f"{name} must be an MPASMesh (sphcvt.grids.build_mesh or read_mpas), "
                        f"got {type(mesh).__name__}")


def relative_tolerance(value, *, name: str) -> float:
    """``value`` as a relative tolerance: a real number in (0, 1), or raise naming ``name``."""
    value = positive_float(value, name=name)
    if not value < 1.0:
        raise InputError(f"{name} must be below 1 (a relative tolerance), got {value}")
    return value


def check_invariants(mesh, *, rtol: float = 1e-9, raise_on_failure: bool = False,
                     rows: int = ROWS) -> dict:
    """Check the mesh invariants listed in the module docstring.

    Parameters
    ----------
    mesh : MPASMesh
        The mesh, 0-based (as built or as read back by :func:`sphcvt.grids.mpas.read_mpas`).
    rtol : float, optional
        Relative tolerance of the metric checks.
    raise_on_failure : bool, optional
        Raise :class:`MeshInvariantError` naming every failed check.
    rows : int, optional
        Rows checked at a time (the memory of the checks beyond the mesh is ~0.1 kB per cell
        plus what these rows need).

    Returns
    -------
    dict
        ``name -> {"value", "tol", "ok"}`` plus ``"all_ok"``.
    """
    require_mesh(mesh)
    rtol = relative_tolerance(rtol, name="rtol")
    rows = positive_int(rows, name="rows")
    raise_on_failure = as_flag(raise_on_failure, name="raise_on_failure")
    with np.errstate(divide="ignore", invalid="ignore"):
        rep = _check_invariants(mesh, rtol=rtol, rows=rows)
    if raise_on_failure and not rep["all_ok"]:
        if not rep["index_ranges"]["ok"]:
            raise MeshInvariantError(f"mesh invariants failed: index_ranges {rep['index_ranges']}")
        failed = {k: v for k, v in rep.items() if isinstance(v, dict) and not v["ok"]}
        raise MeshInvariantError(f"mesh invariants failed: {failed}")
    return rep


def _check_invariants(mesh, *, rtol: float, rows: int) -> dict:
    f = mesh.fields
    n, ne, nv = mesh.n_cells, mesh.n_edges, mesh.n_vertices
    checks = InvariantChecks(n_cells=n, n_edges=ne, n_vertices=nv, radius=mesh.radius,
                             cells_on_edge=f["cellsOnEdge"], vertices_on_edge=f["verticesOnEdge"],
                             cell_xyz=mesh.cell_xyz, vertex_xyz=mesh.vertex_xyz,
                             dc=f["dcEdge"], dv=f["dvEdge"], area_cell=f["areaCell"], rtol=rtol,
                             trisk_rows=(f["edgesOnEdge"], f["weightsOnEdge"]))
    pieces = list(_mesh_groups(mesh, rows))
    bad = 0
    for p in pieces:
        bad += index_errors(p.group, p.fields, n, ne, nv)
        if p.group == "vertices":
            checks.vertex_metrics(p.start, p.stop, p.fields)
    if bad:
        return checks.finish(index_bad=bad)
    for p in pieces:
        if p.group == "edges":
            checks.edges(p.start, p.stop, p.fields)
        elif p.group == "cells":
            checks.cells(p.start, p.stop, p.fields)
        elif p.group == "vertices":
            checks.vertex_topology(p.start, p.stop, p.fields)
        else:
            checks.trisk(p.start, p.stop, p.fields)
    rep = checks.finish(edges_on_vertex=f["edgesOnVertex"], index_bad=0, rows=rows)
    if "areaCellEllipsoid" in f:
        from .ellipsoid import ellipsoid_area

        rep.pop("all_ok")
        _check(rep, "area_cells_ellipsoid",
               abs(float(np.sum(f["areaCellEllipsoid"])) / ellipsoid_area() - 1.0), rtol)
        nbad = sum(int((f[k] <= 0).sum()) for k in ("dcEdgeEllipsoid", "dvEdgeEllipsoid")
                   if k in f)
        _check(rep, "lengths_positive_ellipsoid", nbad, 0)
        rep["all_ok"] = all(v["ok"] for k, v in rep.items() if isinstance(v, dict))
    return rep


def describe_failure(name: str, check: dict) -> str:
    """One readable clause for a failed check of :func:`sphcvt.grids.check.check_mesh`:
    ``name: detail (value v, tolerance t)``; the value only beside a tolerance (a count is
    in the detail already)."""
    detail = str(check.get("detail", "")).strip()
    value, tol_ = check.get("value"), check.get("tol")
    out = f"{name}: {detail}" if detail else name
    if isinstance(value, (int, float)) and isinstance(tol_, (int, float)):
        out += f" (value {value:.3g}, tolerance {tol_:.3g})"
    return out


def check_before_write(mesh, check: bool) -> dict:
    """Check a mesh before writing it (raising on failure) when ``check``; the report, else ``{}``.

    A global spherical mesh built here gets :func:`check_invariants` (sphcvt's conventions,
    to rounding); a culled, regional or planar mesh (whose areas do not add up to the
    sphere's) and a mesh read from a file (another tool's: NCAR's grids pad with repeated
    indices, MPAS-Tools' converter rounds its metrics to float32) get the errors of
    :func:`sphcvt.grids.check.check_mesh`, the checks ``sphcvt check`` runs on any file.
    """
    if not check:
        return {}
    if getattr(mesh, "is_global", True) and getattr(mesh, "read_from", None) is None:
        return check_invariants(mesh, raise_on_failure=True)
    from .check import check_mesh

    rep = check_mesh(mesh)
    if not rep["ok"]:
        raise MeshInvariantError("mesh checks failed: " + "; ".join(
            describe_failure(k, rep["checks"][k]) for k in rep["errors"]))
    return {"all_ok": True, **{k: v for k, v in rep["checks"].items()}}
