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

from ..sphere.voronoi import SphereVoronoi, spherical_triangle_area
from .._io import atomic_write_json

__all__ = ["quality_fields", "triangle_angles", "quality_report", "write_quality_json",
           "mpas_verdict", "MPAS_LIMITS"]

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


def triangle_angles(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Spherical angles ``(m, 3)`` (radians) at corners a, b, c of triangles of unit vectors."""

    def angle(p, q, r):
        tq = q - np.einsum("ij,ij->i", p, q)[:, None] * p
        tr = r - np.einsum("ij,ij->i", p, r)[:, None] * p
        cr = np.cross(tq, tr)
        return np.arctan2(np.sqrt(np.einsum("ij,ij->i", cr, cr)), np.einsum("ij,ij->i", tq, tr))

    return np.stack([angle(a, b, c), angle(b, c, a), angle(c, a, b)], axis=1)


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
    eoc = f["edgesOnCell"]
    used = np.arange(eoc.shape[1])[None, :] < f["nEdgesOnCell"][:, None]
    safe = np.where(used, eoc, 0)
    dv = f["dvEdge"][safe]
    dc = f["dcEdge"][safe]
    dvmax = np.where(used, dv, -np.inf).max(axis=1)
    dvmin = np.where(used, dv, np.inf).min(axis=1)
    cell_q = np.where(dvmax > 0, dvmin / np.where(dvmax > 0, dvmax, 1.0), 0.0)
    spacing = np.where(used, dc, 0.0).sum(axis=1) / f["nEdgesOnCell"]
    dct = f["dcEdge"][f["edgesOnVertex"]]
    tri_q = dct.min(axis=1) / dct.max(axis=1)
    X = mesh.cell_xyz / mesh.radius
    cov = f["cellsOnVertex"]
    ang = triangle_angles(X[cov[:, 0]], X[cov[:, 1]], X[cov[:, 2]])
    return {
        "cellQuality": cell_q,
        "gridSpacing": spacing,
        "triangleQuality": tri_q,
        "triangleAngleQuality": ang.min(axis=1) / ang.max(axis=1),
        "obtuseTriangle": (ang.max(axis=1) > np.pi / 2).astype(np.int64),
    }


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
    f = mesh.fields
    q = {k: f[k] for k in ("cellQuality", "gridSpacing", "triangleQuality",
                           "triangleAngleQuality", "obtuseTriangle") if k in f}
    if len(q) < 5:
        q = quality_fields(mesh)
    sizes = np.asarray(f["nEdgesOnCell"])
    hist = np.bincount(sizes)
    area = f["areaCell"]
    X = mesh.cell_xyz / mesh.radius
    V = mesh.vertex_xyz / mesh.radius
    cov = f["cellsOnVertex"]
    a, b, c = X[cov[:, 0]], X[cov[:, 1]], X[cov[:, 2]]
    inside = np.stack([spherical_triangle_area(V, a, b), spherical_triangle_area(V, b, c),
                       spherical_triangle_area(V, c, a)], axis=1)
    ang = triangle_angles(a, b, c)
    rep = {
        "nCells": mesh.n_cells,
        "nEdges": mesh.n_edges,
        "nVertices": mesh.n_vertices,
        "sphere_radius_m": mesh.radius,
        "cellQuality": _stats(q["cellQuality"]),
        "triangleQuality": _stats(q["triangleQuality"]),
        "triangleAngleQuality": _stats(q["triangleAngleQuality"]),
        "max_triangle_angle_deg": float(np.degrees(ang.max())),
        "min_triangle_angle_deg": float(np.degrees(ang.min())),
        "obtuse_triangles": int(np.sum(q["obtuseTriangle"])),
        "circumcentre_outside_triangles": int((inside.min(axis=1) < 0).sum()),
        "hexagon_share": float(np.mean(sizes == 6)),
        "polygons": {str(k): int(v) for k, v in enumerate(hist) if v},
        "area_ratio_max_min": float(area.max() / area.min()),
        "dcEdge_ratio_max_min": float(f["dcEdge"].max() / f["dcEdge"].min()),
        "gridSpacing_km": {k: v / 1000.0 for k, v in _stats(q["gridSpacing"]).items()},
    }
    ratio = np.asarray(f["dvEdge"], dtype=float) / np.asarray(f["dcEdge"], dtype=float)
    rep["dvEdge_over_dcEdge"] = _stats(ratio)
    rep["short_edges"] = int(np.sum(ratio < MPAS_LIMITS["dvEdge_over_dcEdge_min"]))
    rep["defects"] = int(np.sum(sizes != 6))
    low = np.asarray(q["cellQuality"]) < MPAS_LIMITS["cellQuality_min"]
    defect = sizes != 6
    coc = np.asarray(f["cellsOnCell"])
    near = defect | (np.where(coc >= 0, defect[np.where(coc >= 0, coc, 0)], False)).any(axis=1)
    rep["low_quality_cells"] = int(low.sum())
    rep["low_quality_cells_at_defects"] = int((low & near).sum())
    need_diagram = residuals or width is not None
    if need_diagram and diagram is None:
        diagram = SphereVoronoi(mesh.cell_xyz, radius=mesh.radius, check_duplicates=False)
    if residuals:
        from ..sphere.energy import evaluate

        rho = density if density is not None else (width.density() if width is not None else None)
        ev = evaluate(diagram.points, rho, radius=mesh.radius, diagram=diagram)
        rep["r_max"] = ev.r_max
        rep["r_rms"] = ev.r_rms
    if width is not None:
        from .resolution import resolution_report

        rep["cell_width"] = resolution_report(diagram, width)
        rep["width_gradient_max"] = _width_gradient(mesh, width)
    rep["verdict"] = mpas_verdict(rep, variable=width is not None and not width.constant)
    return rep


def _width_gradient(mesh, width) -> float:
    """Steepest change of the target width between neighbouring cells: max |Δh| / dcEdge."""
    f = mesh.fields
    h = width.at_points(mesh.cell_xyz)
    coe = np.asarray(f["cellsOnEdge"])
    ok = (coe >= 0).all(axis=1)
    dh = np.abs(h[coe[ok, 0]] - h[coe[ok, 1]])
    dc = np.asarray(f["dcEdge"], dtype=float)[ok] / 1000.0
    return float(np.max(dh / dc)) if len(dc) else 0.0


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
        problems.append(f"cellQuality min {rep['cellQuality']['min']:.2f} < "
                        f"{lim['cellQuality_min']}: some cells have a very short edge")
    if not checks["dvEdge_over_dcEdge_min"][2]:
        problems.append(f"dvEdge / dcEdge min {rep['dvEdge_over_dcEdge']['min']:.2f} < "
                        f"{lim['dvEdge_over_dcEdge_min']} ({rep.get('short_edges', 0)} short "
                        "Voronoi edges: nearly degenerate vertices)")
    if not checks["triangleAngleQuality_min"][2]:
        problems.append(f"triangleAngleQuality min {rep['triangleAngleQuality']['min']:.2f} < "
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
