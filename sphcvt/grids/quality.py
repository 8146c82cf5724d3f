"""Mesh quality: MPAS-Tools' per-cell and per-triangle measures and a JSON report.

Per element (the fields MPAS-Tools' converter writes, with the same names):

``cellQuality``           min dvEdge / max dvEdge over a cell's edges (1 for a regular polygon)
``gridSpacing``           mean dcEdge of a cell (m): the achieved cell width
``triangleQuality``       min dcEdge / max dcEdge over a Delaunay triangle's sides
``triangleAngleQuality``  min angle / max angle of a Delaunay triangle; the angles here are the
                          exact spherical angles (MPAS-Tools uses planar angles from the side
                          lengths)
``obtuseTriangle``        1 where a triangle's largest spherical angle exceeds 90 degrees

:func:`quality_report` adds: the number of obtuse triangles and of triangles whose circumcentre
(the Voronoi vertex) lies outside them, the share of hexagons and the polygon histogram, the
area ratio max/min, the centroidal residuals r_max / r_rms of the generators (for the mesh's
density), the achieved cell width against a target, and a ``verdict``: whether the mesh meets
what MPAS users accept (:data:`MPAS_LIMITS`), what falls short, and what to change.
"""

from __future__ import annotations

import os

import numpy as np

from ..sphere.voronoi import SphereVoronoi, spherical_triangle_area, triangle_angles
from .._io import atomic_write_json

__all__ = ["quality_fields", "triangle_angles", "quality_report", "write_quality_json",
           "mpas_verdict", "MPAS_LIMITS", "cell_quality", "triangle_quality", "QualityParts",
           "finish_quality_report", "diagram_quality", "is_obtuse", "OBTUSE_SLACK"]

#: radians by which a triangle's largest angle must exceed pi/2 to count as obtuse: the
#: rounding of angles computed from coordinates or side lengths, so that a right angle (the
#: octahedron's, a square grid's) is not called obtuse by one reader and right by another
OBTUSE_SLACK = 1e-12


def is_obtuse(max_angle):
    """Whether triangles whose largest angle is ``max_angle`` (radians, any shape) are obtuse:
    the one test of the file's ``obtuseTriangle``, :func:`quality_report` and ``sphcvt check``."""
    return np.asarray(max_angle) > np.pi / 2 + OBTUSE_SLACK

#: What an MPAS mesh is expected to meet (rules of thumb of the MPAS community, not a formal
#: specification; quasi-uniform SCVTs meet them with room to spare: cellQuality >= 0.60,
#: dvEdge / dcEdge >= 0.39, triangleAngleQuality >= 0.75, no obtuse triangle, 12 pentagons).
#:
#: ``obtuse_triangles``           TRiSK and MPAS's vertex operators take each Voronoi vertex to
#:                                lie inside its Delaunay triangle: none may be obtuse
#: ``cellQuality_min``            min / max dvEdge of a cell (MPAS-Tools' cellQuality)
#: ``dvEdge_over_dcEdge_min``     a Voronoi edge much shorter than the distance of its two cells
#:                                marks a nearly degenerate vertex (4 cells on one circle)
#: ``triangleAngleQuality_min``   min / max angle of a Delaunay triangle
#: ``defects_share_max``          cells that are not hexagons, beyond the 12 pentagons every
#:                                sphere needs, as a share of the cells (a quasi-uniform SCVT
#:                                has none; a refined grid has pentagon-heptagon pairs in its
#:                                transition zone, reported but not held against it)
#: ``r_rms_max``                  the generators' centroidal residual below which more
#:                                optimisation no longer changes the mesh much
#: ``width_gradient_max``         steepest target-width change per distance |dh/dx| above which
#:                                a transition is called steep
MPAS_LIMITS = {
    "obtuse_triangles": 0,
    "cellQuality_min": 0.5,
    "dvEdge_over_dcEdge_min": 0.25,
    "triangleAngleQuality_min": 0.5,
    "defects_share_max": 0.001,
    "r_rms_max": 1e-5,
    "width_gradient_max": 0.25,
}


def _stats(x: np.ndarray) -> dict:
    x = np.asarray(x, dtype=float)
    q01, q05, q50 = np.quantile(x, [0.01, 0.05, 0.5])
    return {"min": float(x.min()), "q01": float(q01), "q05": float(q05), "median": float(q50),
            "mean": float(x.mean()), "max": float(x.max())}


def cell_quality(n_edges_on_cell, edges_on_cell, dv, dc) -> tuple[np.ndarray, np.ndarray]:
    """``cellQuality`` and ``gridSpacing`` of rows of cells.

    Parameters
    ----------
    n_edges_on_cell : (k,) int
    edges_on_cell : (k, maxEdges) int
        0-based, padding beyond ``n_edges_on_cell``.
    dv, dc : (nEdges,) float
        ``dvEdge`` and ``dcEdge`` of the whole mesh.
    """
    used, dvc = _on_cell_edges(n_edges_on_cell, edges_on_cell, dv)
    dcc = np.asarray(dc)[np.where(used, edges_on_cell, 0)]
    dvmin, dvmax = _min_max(used, dvc)
    cell_q = np.where(dvmax > 0, dvmin / np.where(dvmax > 0, dvmax, 1.0), 0.0)
    spacing = np.where(used, dcc, 0.0).sum(axis=1) / n_edges_on_cell
    return cell_q, spacing


def _on_cell_edges(n_edges_on_cell, edges_on_cell, values):
    """``(used, v)``: which slots of ``edges_on_cell`` ``(k, maxEdges)`` are edges, and the
    per-edge ``values`` gathered into them (padding slots hold edge 0's)."""
    eoc = np.asarray(edges_on_cell)
    used = np.arange(eoc.shape[1])[None, :] < np.asarray(n_edges_on_cell)[:, None]
    return used, np.asarray(values, dtype=float)[np.where(used, eoc, 0)]


def _min_max(used, v):
    """Row-wise smallest and largest of ``v`` over the ``used`` slots."""
    return np.where(used, v, np.inf).min(axis=1), np.where(used, v, -np.inf).max(axis=1)


def neighbour_dc_ratio(n_edges_on_cell, edges_on_cell, dc) -> np.ndarray:
    """Per cell, the largest over the smallest ``dcEdge`` of its edges: how much the distance
    to its neighbours varies across one cell (1 on a regular hexagon; the grading of a
    transition zone, or a defect, raises it).

    Parameters
    ----------
    n_edges_on_cell : (k,) int
    edges_on_cell : (k, maxEdges) int
        0-based, padding beyond ``n_edges_on_cell``.
    dc : (nEdges,) float
        ``dcEdge`` of the whole mesh (m).
    """
    used, d = _on_cell_edges(n_edges_on_cell, edges_on_cell, dc)
    lo, hi = _min_max(used, d)
    return np.where(lo > 0, hi / np.where(lo > 0, lo, 1.0), np.inf)


def triangle_quality(edges_on_vertex, cells_on_vertex, dc, X):
    """``triangleQuality``, ``triangleAngleQuality``, ``obtuseTriangle`` and the spherical
    angles ``(k, 3)`` of rows of Delaunay triangles.

    Parameters
    ----------
    edges_on_vertex, cells_on_vertex : (k, 3) int
    dc : (nEdges,) float
        ``dcEdge`` of the whole mesh.
    X : (nCells, 3) float
        Unit cell centres.
    """
    dct = dc[edges_on_vertex]
    tri_q = dct.min(axis=1) / dct.max(axis=1)
    cov = cells_on_vertex
    ang = triangle_angles(X[cov[:, 0]], X[cov[:, 1]], X[cov[:, 2]])
    amax = ang.max(axis=1)
    return tri_q, ang.min(axis=1) / amax, is_obtuse(amax).astype(np.int32), ang


#: rows per piece of the quality computations on a mesh in memory
_ROWS = 1 << 16


def _ranges(total: int, rows: int = _ROWS):
    for a in range(0, total, rows):
        yield a, min(a + rows, total)


def quality_fields(mesh) -> dict:
    """cellQuality, gridSpacing, triangleQuality, triangleAngleQuality, obtuseTriangle.

    Parameters
    ----------
    mesh : MPASMesh
        The mesh (0-based).

    Returns
    -------
    dict of str -> ndarray
    """
    f = mesh.fields
    n, nv = mesh.n_cells, mesh.n_vertices
    out = {"cellQuality": np.empty(n), "gridSpacing": np.empty(n),
           "triangleQuality": np.empty(nv), "triangleAngleQuality": np.empty(nv),
           "obtuseTriangle": np.empty(nv, dtype=np.int32)}
    dv, dc = f["dvEdge"], f["dcEdge"]
    for a, b in _ranges(n):
        out["cellQuality"][a:b], out["gridSpacing"][a:b] = cell_quality(
            f["nEdgesOnCell"][a:b], f["edgesOnCell"][a:b], dv, dc)
    X = mesh.cell_xyz / mesh.radius
    for a, b in _ranges(nv):
        (out["triangleQuality"][a:b], out["triangleAngleQuality"][a:b],
         out["obtuseTriangle"][a:b], _) = triangle_quality(
            f["edgesOnVertex"][a:b], f["cellsOnVertex"][a:b], dc, X)
    return out


class QualityParts:
    """The per-element parts of :func:`quality_report`, gathered piece by piece.

    :meth:`feed` takes the rows of one group of fields (a
    :class:`~sphcvt.grids.mpas_fields.Piece`: ``edges``, ``cells`` or ``vertices``; every row
    once, in any order); :meth:`report` gives the report's mesh part.  Keeps 8 bytes per cell,
    vertex and edge for the quantiles (cellQuality, gridSpacing, triangleQuality,
    triangleAngleQuality, dvEdge / dcEdge).

    Parameters
    ----------
    sizes : (nCells,) int
        ``nEdgesOnCell``.
    n_edges, n_vertices : int
    radius : float
        Sphere radius (m).
    X : (nCells, 3) float
        Unit cell centres.
    dc, dv : (nEdges,) float
        ``dcEdge`` and ``dvEdge`` (used where a piece lacks the quality fields).
    width_at_cells : (nCells,) float, optional
        Target width (km) at the cell centres, for ``width_gradient_max``.
    """

    def __init__(self, *, sizes, n_edges: int, n_vertices: int, radius: float, X, dc, dv,
                 width_at_cells=None) -> None:
        self.sizes = np.asarray(sizes)
        self.defect = self.sizes != 6
        n = len(self.sizes)
        self.n_edges, self.n_vertices, self.radius, self.X = n_edges, n_vertices, radius, X
        self.dc, self.dv = dc, dv
        self.h = width_at_cells
        self.cq, self.spacing = np.empty(n), np.empty(n)
        self.tq, self.taq = np.empty(n_vertices), np.empty(n_vertices)
        self.ratio = np.empty(n_edges)
        self.dc_nbr = np.empty(n)
        self.area_min, self.area_max = np.inf, -np.inf
        self.dc_min, self.dc_max = np.inf, -np.inf
        self.ang_min, self.ang_max = np.inf, -np.inf
        self.obtuse = self.outside = self.low = self.low_near = 0
        self.gradient: float | None = None

    def feed(self, piece) -> None:
        """Rows ``piece.start:piece.stop`` of a group of fields (other groups are ignored).
        Quality fields the piece holds are taken as they are (a file's may follow MPAS-Tools'
        definitions); missing ones are computed."""
        f, a, b = piece.fields, piece.start, piece.stop
        if piece.group == "cells":
            if "cellQuality" in f and "gridSpacing" in f:
                cq, gs = f["cellQuality"], f["gridSpacing"]
            else:
                cq, gs = cell_quality(f["nEdgesOnCell"], f["edgesOnCell"], self.dv, self.dc)
            self._cells(a, b, cq, gs, f["areaCell"], f["cellsOnCell"])
            self.dc_nbr[a:b] = neighbour_dc_ratio(f["nEdgesOnCell"], f["edgesOnCell"], self.dc)
        elif piece.group == "edges":
            self._edges(a, b, f["dcEdge"], f["dvEdge"], f["cellsOnEdge"])
        elif piece.group == "vertices":
            cov = f["cellsOnVertex"]
            if "_angles" in f:
                tq, taq, ob, ang = (f["triangleQuality"], f["triangleAngleQuality"],
                                    f["obtuseTriangle"], f["_angles"])
            else:
                tq, taq, ob, ang = triangle_quality(f["edgesOnVertex"], cov, self.dc, self.X)
                tq = f.get("triangleQuality", tq)
                taq = f.get("triangleAngleQuality", taq)
                ob = f.get("obtuseTriangle", ob)
            V = np.stack([f["xVertex"], f["yVertex"], f["zVertex"]], axis=1) / self.radius
            self._vertices(a, b, cov, V, tq, taq, ang, ob)

    def _cells(self, a, b, cell_q, spacing, area, cells_on_cell) -> None:
        self.cq[a:b], self.spacing[a:b] = cell_q, spacing
        self.area_min = min(self.area_min, float(np.min(area)))
        self.area_max = max(self.area_max, float(np.max(area)))
        low = np.asarray(cell_q) < MPAS_LIMITS["cellQuality_min"]
        coc = np.asarray(cells_on_cell)
        defect = self.defect
        near = defect[a:b] | (np.where(coc >= 0, defect[np.where(coc >= 0, coc, 0)],
                                       False)).any(axis=1)
        self.low += int(low.sum())
        self.low_near += int((low & near).sum())

    def _edges(self, a, b, dc, dv, cells_on_edge) -> None:
        dc = np.asarray(dc, dtype=float)
        self.ratio[a:b] = np.asarray(dv, dtype=float) / dc
        self.dc_min = min(self.dc_min, float(dc.min()))
        self.dc_max = max(self.dc_max, float(dc.max()))
        if self.h is not None:
            coe = np.asarray(cells_on_edge)
            ok = (coe >= 0).all(axis=1)
            if ok.any():
                dh = np.abs(self.h[coe[ok, 0]] - self.h[coe[ok, 1]])
                g = float(np.max(dh / (dc[ok] / 1000.0)))
                self.gradient = g if self.gradient is None else max(self.gradient, g)

    def _vertices(self, a, b, cov, V, tri_q, tri_angle_q, angles, obtuse) -> None:
        self.tq[a:b] = tri_q
        self.taq[a:b] = tri_angle_q
        self.ang_min = min(self.ang_min, float(angles.min()))
        self.ang_max = max(self.ang_max, float(angles.max()))
        self.obtuse += int(np.sum(obtuse))
        X = self.X
        p, q, r = X[cov[:, 0]], X[cov[:, 1]], X[cov[:, 2]]
        inside = np.stack([spherical_triangle_area(V, p, q), spherical_triangle_area(V, q, r),
                           spherical_triangle_area(V, r, p)], axis=1)
        self.outside += int((inside.min(axis=1) < 0).sum())

    def report(self) -> dict:
        """The mesh part of the report (every row fed)."""
        sizes = self.sizes
        hist = np.bincount(sizes)
        rep = {
            "nCells": int(len(sizes)),
            "nEdges": int(self.n_edges),
            "nVertices": int(self.n_vertices),
            "sphere_radius_m": self.radius,
            "cellQuality": _stats(self.cq),
            "triangleQuality": _stats(self.tq),
            "triangleAngleQuality": _stats(self.taq),
            "max_triangle_angle_deg": float(np.degrees(self.ang_max)),
            "min_triangle_angle_deg": float(np.degrees(self.ang_min)),
            "obtuse_triangles": int(self.obtuse),
            "circumcentre_outside_triangles": int(self.outside),
            "hexagon_share": float(np.mean(sizes == 6)),
            "polygons": {str(k): int(v) for k, v in enumerate(hist) if v},
            "area_ratio_max_min": float(self.area_max / self.area_min),
            "dcEdge_ratio_max_min": float(self.dc_max / self.dc_min),
            "dcEdge_ratio_neighbours": _stats(self.dc_nbr),
            "gridSpacing_km": {k: v / 1000.0 for k, v in _stats(self.spacing).items()},
        }
        rep["dvEdge_over_dcEdge"] = _stats(self.ratio)
        rep["short_edges"] = int(np.sum(self.ratio < MPAS_LIMITS["dvEdge_over_dcEdge_min"]))
        rep["defects"] = int(np.sum(sizes != 6))
        rep["low_quality_cells"] = int(self.low)
        rep["low_quality_cells_at_defects"] = int(self.low_near)
        return rep


def quality_report(mesh, *, width=None, density=None, diagram: SphereVoronoi | None = None,
                   residuals: bool = True) -> dict:
    """Quality of an MPAS mesh as a JSON-friendly dict.

    Parameters
    ----------
    mesh : MPASMesh
        The mesh.
    width : CellWidth, optional
        Target width: adds the achieved-vs-target section, and its density is used for the
        residuals when ``density`` is None.
    density : optional
        Density for the centroidal residuals (default: that of ``width``, else ρ = 1).
    diagram : SphereVoronoi, optional
        The diagram of the mesh's cell centres (rebuilt when needed and not given).
    residuals : bool, optional
        Compute r_max / r_rms (one energy evaluation).
    """
    from .._validate import as_flag
    from .invariants import require_mesh
    from .mpas_fields import Piece

    require_mesh(mesh)
    residuals = as_flag(residuals, name="residuals")
    f = mesh.fields
    n, ne, nv = mesh.n_cells, mesh.n_edges, mesh.n_vertices
    h = width.at_points(mesh.cell_xyz) if width is not None else None
    parts = QualityParts(sizes=f["nEdgesOnCell"], n_edges=ne, n_vertices=nv,
                         radius=mesh.radius, X=mesh.cell_xyz / mesh.radius, dc=f["dcEdge"],
                         dv=f["dvEdge"], width_at_cells=h)
    stored = all(k in f for k in ("cellQuality", "gridSpacing", "triangleQuality",
                                  "triangleAngleQuality", "obtuseTriangle"))
    groups = (("cells", n, ("nEdgesOnCell", "edgesOnCell", "areaCell", "cellsOnCell")
               + (("cellQuality", "gridSpacing") if stored else ())),
              ("edges", ne, ("dcEdge", "dvEdge", "cellsOnEdge")),
              ("vertices", nv, ("edgesOnVertex", "cellsOnVertex", "xVertex", "yVertex",
                                "zVertex") + (("triangleQuality", "triangleAngleQuality",
                                              "obtuseTriangle") if stored else ())))
    for group, total, names in groups:
        for a, b in _ranges(total):
            parts.feed(Piece(group, "", a, b, {k: f[k][a:b] for k in names}))
    return finish_quality_report(parts.report(), mesh_points=mesh.cell_xyz, radius=mesh.radius,
                                 width=width, density=density, diagram=diagram,
                                 residuals=residuals, width_gradient=parts.gradient)


def diagram_quality(diagram: SphereVoronoi, *, width=None, density=None,
                    residuals: bool = True) -> dict:
    """The parts of :func:`quality_report` that come from the diagram itself: the centroidal
    residuals ``r_max``, ``r_rms`` (one energy evaluation) and, with ``width``, the achieved
    vs target width (``cell_width``, :func:`sphcvt.grids.resolution.resolution_report`).

    :func:`sphcvt.grids.mpas.export_mpas` computes them before the mesh's pieces, while only
    the diagram is held, so that their temporaries do not add to the pieces' state.
    """
    out: dict = {}
    if residuals:
        from ..sphere.energy import evaluate

        rho = density if density is not None else (width.density() if width is not None else None)
        # the diagram's own radius (the residuals are relative; a mesh rescaled for MPAS-A
        # keeps the Earth-radius diagram it came from)
        ev = evaluate(diagram.points, rho, diagram=diagram, radius=float(diagram.radius))
        out["r_max"] = ev.r_max
        out["r_rms"] = ev.r_rms
        del ev
    if width is not None:
        from .resolution import resolution_report

        out["cell_width"] = resolution_report(diagram, width)
    return out


def finish_quality_report(rep: dict, *, mesh_points, radius: float, width=None, density=None,
                          diagram: SphereVoronoi | None = None, residuals: bool = True,
                          width_gradient: float | None = None,
                          from_diagram: dict | None = None) -> dict:
    """Add to the mesh part of a report (:meth:`QualityParts.report`) the centroidal
    residuals, the achieved-vs-target width and the verdict (see :func:`quality_report`);
    ``from_diagram``: those parts already computed (:func:`diagram_quality`)."""
    if from_diagram is None:
        need_diagram = residuals or width is not None
        if need_diagram and diagram is None:
            diagram = SphereVoronoi(mesh_points, radius=radius, check_duplicates=False)
        from_diagram = diagram_quality(diagram, width=width, density=density,
                                       residuals=residuals) if need_diagram else {}
    for key in ("r_max", "r_rms"):
        if key in from_diagram:
            rep[key] = from_diagram[key]
    if width is not None:
        rep["cell_width"] = from_diagram["cell_width"]
        rep["width_gradient_max"] = 0.0 if width_gradient is None else float(width_gradient)
    rep["verdict"] = mpas_verdict(rep, variable=width is not None and not width.constant)
    return rep


def _below(value: float, limit: float) -> str:
    """``value`` with two decimals, or as many more as it takes to show it below ``limit``
    (0.4996 against 0.5 reads 0.4996, not 0.50)."""
    for digits in range(2, 10):
        text = f"{value:.{digits}f}"
        if float(text) < limit:
            return text
    return repr(float(value))


def mpas_verdict(rep: dict, *, variable: bool = False, limits: dict | None = None) -> dict:
    """Whether a quality report meets :data:`MPAS_LIMITS`, what falls short, what to change.

    Parameters
    ----------
    rep : dict
        A :func:`quality_report` (its entries ``obtuse_triangles``, ``cellQuality``,
        ``dvEdge_over_dcEdge``, ``triangleAngleQuality``, ``polygons``, ``nCells`` and, when
        present, ``r_rms`` and ``width_gradient_max``).
    variable : bool
        The target width varies (a refined grid): pentagon-heptagon defects are expected in its
        transition zone and are reported without failing the mesh.
    limits : dict, optional
        Replaces entries of :data:`MPAS_LIMITS`.

    Returns
    -------
    dict
        ``acceptable`` (bool), ``checks`` (name -> value, limit, ok), ``problems`` (one sentence
        per failed check) and ``advice`` (what to change, most useful first).
    """
    lim = {**MPAS_LIMITS, **(limits or {})}
    n = int(rep["nCells"])
    polygons = {int(k): int(v) for k, v in rep.get("polygons", {}).items()}
    excess = max(sum(v for k, v in polygons.items() if k != 6) - 12, 0)
    checks = {
        "obtuse_triangles": (rep["obtuse_triangles"], lim["obtuse_triangles"],
                             rep["obtuse_triangles"] <= lim["obtuse_triangles"]),
        "cellQuality_min": (rep["cellQuality"]["min"], lim["cellQuality_min"],
                            rep["cellQuality"]["min"] >= lim["cellQuality_min"]),
        "dvEdge_over_dcEdge_min": (rep["dvEdge_over_dcEdge"]["min"],
                                   lim["dvEdge_over_dcEdge_min"],
                                   rep["dvEdge_over_dcEdge"]["min"]
                                   >= lim["dvEdge_over_dcEdge_min"]),
        "triangleAngleQuality_min": (rep["triangleAngleQuality"]["min"],
                                     lim["triangleAngleQuality_min"],
                                     rep["triangleAngleQuality"]["min"]
                                     >= lim["triangleAngleQuality_min"]),
        "defects_share": (excess / n, lim["defects_share_max"],
                          variable or excess / n <= lim["defects_share_max"]),
    }
    problems = []
    if not checks["obtuse_triangles"][2]:
        problems.append(f"{rep['obtuse_triangles']} obtuse Delaunay triangle(s) (largest angle "
                        f"{rep.get('max_triangle_angle_deg', float('nan')):.1f} degrees): MPAS "
                        "needs every Voronoi vertex inside its triangle")
    if not checks["cellQuality_min"][2]:
        cq = _below(rep["cellQuality"]["min"], lim["cellQuality_min"])
        problems.append(f"cellQuality min {cq} < "
                        f"{lim['cellQuality_min']}: some cells have a very short edge")
    if not checks["dvEdge_over_dcEdge_min"][2]:
        ratio = _below(rep["dvEdge_over_dcEdge"]["min"], lim["dvEdge_over_dcEdge_min"])
        problems.append(f"dvEdge / dcEdge min {ratio} < "
                        f"{lim['dvEdge_over_dcEdge_min']} ({rep.get('short_edges', 0)} short "
                        "Voronoi edges: nearly degenerate vertices)")
    if not checks["triangleAngleQuality_min"][2]:
        taq = _below(rep["triangleAngleQuality"]["min"], lim["triangleAngleQuality_min"])
        problems.append(f"triangleAngleQuality min {taq} < "
                        f"{lim['triangleAngleQuality_min']}: distorted Delaunay triangles")
    if not checks["defects_share"][2]:
        problems.append(f"{excess} cells beyond the 12 pentagons are not hexagons "
                        f"({100 * excess / n:.2g} % of the cells) on a uniform-width grid")
    advice = []
    r_rms = rep.get("r_rms")
    gradient = rep.get("width_gradient_max")
    if problems and r_rms is not None and r_rms > lim["r_rms_max"]:
        advice.append(f"optimise further: the generators are not yet centroidal (r_rms = "
                      f"{r_rms:.1e}); lower --tol (e.g. 1e-6) and raise --max-evals")
    if problems and gradient is not None and gradient > lim["width_gradient_max"]:
        advice.append(f"a gentler transition: the target width changes by up to "
                      f"{gradient:.2f} km per km; widen --transition-km or refine in steps of "
                      "at most 2x")
    low, at_defects = rep.get("low_quality_cells", 0), rep.get("low_quality_cells_at_defects", 0)
    if problems and variable and low and at_defects >= 0.9 * low:
        advice.append(f"{at_defects} of the {low} cells below cellQuality "
                      f"{lim['cellQuality_min']} are pentagon/heptagon defects of the transition "
                      "zone or their neighbours: they come with the change of resolution (more "
                      "evaluations and a wider --transition-km left them in our tests); accept "
                      "them or check the model's time step and stability there")
    if problems and not advice:
        advice.append("the mesh is converged and its transition is gentle: try another --seed "
                      "or a smoother width field")
    notes = []
    if variable and excess:
        notes.append(f"{excess} pentagon/heptagon defects beyond the 12 pentagons "
                     f"({100 * excess / n:.2g} % of the cells), as expected in the transition "
                     "zone of a refined grid")
    return {
        "acceptable": not problems,
        "checks": {k: {"value": float(v), "limit": float(l), "ok": bool(ok)}
                   for k, (v, l, ok) in checks.items()},
        "problems": problems,
        "advice": advice,
        "notes": notes,
    }


def write_quality_json(report: dict, path: str | os.PathLike) -> None:
    """Write a quality report as indented JSON, atomically."""
    atomic_write_json(path, report)
