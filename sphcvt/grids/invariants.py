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
                        conservation); zero relative to max |w|
``area_cells_ellipsoid`` (when WGS84 metrics are present) Σ areaCellEllipsoid = the WGS84 area
``trisk_geostrophic``   the weights map a discretely divergence-free velocity (from a vertex
                        streamfunction ψ, u = Δψ / dvEdge) to a discrete gradient: its
                        circulation around every triangle vanishes (Thuburn et al. 2009,
                        stationary geostrophic modes); checked for three fixed ψ

Tolerances are relative to the natural scale of each quantity (default ``1e-9``).
"""

from __future__ import annotations

import numpy as np

from ..errors import SphcvtError

__all__ = ["MeshInvariantError", "check_invariants", "check_before_write", "circulation",
           "reconstruct_tangential"]


class MeshInvariantError(SphcvtError, ValueError):
    """A mesh violates an invariant (see :func:`check_invariants`)."""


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


def check_invariants(mesh, *, rtol: float = 1e-9, raise_on_failure: bool = False) -> dict:
    """Check the mesh invariants listed in the module docstring.

    Parameters
    ----------
    mesh : MPASMesh
        The mesh, 0-based (as built or as read back by :func:`sphcvt.grids.mpas.read_mpas`).
    rtol : float, optional
        Relative tolerance of the metric checks.
    raise_on_failure : bool, optional
        Raise :class:`MeshInvariantError` naming every failed check.

    Returns
    -------
    dict
        ``name -> {"value", "tol", "ok"}`` plus ``"all_ok"``.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return _check_invariants(mesh, rtol=rtol, raise_on_failure=raise_on_failure)


def _check_invariants(mesh, *, rtol: float, raise_on_failure: bool) -> dict:
    f = mesh.fields
    R = float(mesh.radius)
    n, ne, nv = mesh.n_cells, mesh.n_edges, mesh.n_vertices
    total = 4.0 * np.pi * R * R
    rep: dict = {}
    _check(rep, "area_cells", abs(f["areaCell"].sum() / total - 1.0), rtol)
    _check(rep, "area_triangles", abs(f["areaTriangle"].sum() / total - 1.0), rtol)

    kite = f["kiteAreasOnVertex"]
    cov = f["cellsOnVertex"]
    scale_t = float(np.mean(np.abs(f["areaTriangle"])))
    _check(rep, "kites_triangle",
           float(np.max(np.abs(kite.sum(axis=1) - f["areaTriangle"]))) / scale_t, rtol)
    idx_ok = bool(((cov >= 0) & (cov < n)).all())
    if idx_ok:
        per_cell = np.bincount(cov.ravel(), weights=kite.ravel(), minlength=n)
        _check(rep, "kites_cell",
               float(np.max(np.abs(per_cell - f["areaCell"]))) / float(np.mean(f["areaCell"])),
               rtol)
    else:
        _check(rep, "kites_cell", np.inf, rtol, "cellsOnVertex out of range")

    _check(rep, "euler", abs(nv - ne + n - 2), 0)

    # ------------------------------------------------------------------ indices and topology
    neoc = f["nEdgesOnCell"]
    maxe = f["edgesOnCell"].shape[1]
    slot = np.arange(maxe)[None, :]
    used = slot < neoc[:, None]
    bad = 0
    for name, limit in (("edgesOnCell", ne), ("verticesOnCell", nv), ("cellsOnCell", n)):
        a = f[name]
        bad += int((used & ((a < 0) | (a >= limit))).sum()) + int((~used & (a != -1)).sum())
    for name, limit in (("cellsOnEdge", n), ("verticesOnEdge", nv), ("edgesOnVertex", ne),
                        ("cellsOnVertex", n)):
        a = f[name]
        bad += int(((a < 0) | (a >= limit)).sum())
    eoe = f["edgesOnEdge"]
    neoe = f["nEdgesOnEdge"]
    used2 = np.arange(eoe.shape[1])[None, :] < neoe[:, None]
    bad += int((used2 & ((eoe < 0) | (eoe >= ne))).sum()) + int((~used2 & (eoe != -1)).sum())
    _check(rep, "index_ranges", bad, 0, "count of out-of-range or misplaced indices")
    if bad:
        rep["all_ok"] = False
        if raise_on_failure:
            raise MeshInvariantError(f"mesh invariants failed: index_ranges {rep['index_ranges']}")
        return rep

    eoc = f["edgesOnCell"]
    cells = np.repeat(np.arange(n), neoc)
    edges = eoc[used]
    count = np.bincount(edges, minlength=ne)
    coe = f["cellsOnEdge"]
    first = np.bincount(edges[coe[edges, 0] == cells], minlength=ne)
    second = np.bincount(edges[coe[edges, 1] == cells], minlength=ne)
    nbad = int(((count != 2) | (first != 1) | (second != 1) | (coe[:, 0] == coe[:, 1])).sum())
    coc = f["cellsOnCell"][used]
    across = np.where(coe[edges, 0] == cells, coe[edges, 1], coe[edges, 0])
    nbad += int((coc != across).sum())
    _check(rep, "edge_two_cells", nbad, 0, "edges not shared by exactly two cells, or "
                                           "cellsOnCell not across edgesOnCell")

    dc, dv = f["dcEdge"], f["dvEdge"]
    _check(rep, "lengths_positive", int((dc <= 0).sum() + (dv <= 0).sum()), 0)

    # ------------------------------------------------------------------ orientation
    X, V, XE = mesh.cell_xyz, mesh.vertex_xyz, mesh.edge_xyz
    voe = f["verticesOnEdge"]
    o = np.einsum("ij,ij->i", np.cross(X[coe[:, 1]] - X[coe[:, 0]], V[voe[:, 1]] - V[voe[:, 0]]),
                  XE)
    nbad = int((o <= 0).sum())
    voc = f["verticesOnCell"][used]
    ccw_end = np.where(coe[edges, 0] == cells, voe[edges, 1], voe[edges, 0])
    nbad += int((voc != ccw_end).sum())
    _check(rep, "orientation", nbad, 0, "edges with n x t . k <= 0, or verticesOnCell(j) not "
                                        "the counter-clockwise end of edgesOnCell(j)")
    eov = f["edgesOnVertex"]
    t = np.arange(nv)[:, None]
    after = np.where(voe[eov, 0] == t, coe[eov, 0], coe[eov, 1])
    nbad = int((after != cov).sum())
    nxt = eov[:, [1, 2, 0]]
    shares = (coe[nxt, 0] == cov) | (coe[nxt, 1] == cov)
    nbad += int((~shares).sum())
    _check(rep, "vertex_order", nbad, 0,
           "cellsOnVertex(j) not between edgesOnVertex(j) and edgesOnVertex(j+1)")

    # ------------------------------------------------------------------ TRiSK
    w = f["weightsOnEdge"]
    valid = eoe >= 0
    rows = np.repeat(np.arange(ne), eoe.shape[1])[valid.ravel()]
    cols = eoe[valid]
    vals = w[valid]
    m = vals * dc[rows] / dv[cols]  # Thuburn's antisymmetric W
    key = rows * ne + cols
    key_t = cols * ne + rows
    order = np.argsort(key)
    pos = np.searchsorted(key[order], key_t)
    pos = np.clip(pos, 0, len(key) - 1)
    found = key[order][pos] == key_t
    partner = np.where(found, m[order][pos], np.inf)
    _check(rep, "trisk_antisymmetry",
           float(np.max(np.abs(m + partner))) / max(float(np.max(np.abs(m))), 1e-300), rtol * 10)

    worst = 0.0
    for psi in (V[:, 2] / R, (V[:, 0] * V[:, 1]) / R**2,
                np.sin(3.0 * V[:, 0] / R) * np.cos(2.0 * V[:, 1] / R)):
        vel = (psi[voe[:, 1]] - psi[voe[:, 0]]) / dv
        x = reconstruct_tangential(mesh, vel)
        circ = circulation(mesh, x)
        scale = float(np.max(np.abs(x))) * float(np.mean(dc)) * 3.0
        worst = max(worst, float(np.max(np.abs(circ))) / max(scale, 1e-300))
    _check(rep, "trisk_geostrophic", worst, rtol * 10)

    if "areaCellEllipsoid" in f:
        from .ellipsoid import ellipsoid_area

        _check(rep, "area_cells_ellipsoid",
               abs(float(np.sum(f["areaCellEllipsoid"])) / ellipsoid_area() - 1.0), rtol)
        nbad = sum(int((f[k] <= 0).sum()) for k in ("dcEdgeEllipsoid", "dvEdgeEllipsoid")
                   if k in f)
        _check(rep, "lengths_positive_ellipsoid", nbad, 0)

    rep["all_ok"] = all(v["ok"] for k, v in rep.items() if isinstance(v, dict))
    if raise_on_failure and not rep["all_ok"]:
        failed = {k: v for k, v in rep.items() if isinstance(v, dict) and not v["ok"]}
        raise MeshInvariantError(f"mesh invariants failed: {failed}")
    return rep


def check_before_write(mesh, check: bool) -> dict:
    """Check a mesh before writing it (raising on failure) when ``check``; the report, else ``{}``.

    A global spherical mesh gets :func:`check_invariants`; a culled, regional or planar mesh
    (whose areas do not add up to the sphere's) gets the errors of
    :func:`sphcvt.grids.check.check_mesh`.
    """
    if not check:
        return {}
    if getattr(mesh, "is_global", True):
        return check_invariants(mesh, raise_on_failure=True)
    from .check import check_mesh

    rep = check_mesh(mesh)
    if not rep["ok"]:
        failed = {k: rep["checks"][k] for k in rep["errors"]}
        raise MeshInvariantError(f"mesh checks failed: {failed}")
    return {"all_ok": True, **{k: v for k, v in rep["checks"].items()}}
