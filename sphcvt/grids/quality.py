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
density), and the achieved cell width against a target.
"""

from __future__ import annotations

import os

import numpy as np

from ..sphere.voronoi import SphereVoronoi, spherical_triangle_area
from .._io import atomic_write_json

__all__ = ["quality_fields", "triangle_angles", "quality_report", "write_quality_json"]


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
    return rep


def write_quality_json(report: dict, path: str | os.PathLike) -> None:
    """Write a quality report as indented JSON, atomically."""
    atomic_write_json(path, report)
