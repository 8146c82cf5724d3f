"""Regional (limited-area) MPAS meshes, as MPAS-Limited-Area's ``create_region`` makes them.

:func:`regional_mesh` cuts a global (or larger regional) mesh to a region
(:mod:`sphcvt.grids.regions`) plus ``layers`` rows of boundary cells, with the masks MPAS-A's
limited-area runs read (MPAS-Limited-Area's definitions):

``bdyMaskCell``    0 for the cells inside the region; ``k`` (1..7) for the cells ``k`` steps
                   (through ``cellsOnCell``) outside it: 1-5 the relaxation zone, 6-7 the
                   specified zone; cells further out are dropped;
``bdyMaskEdge``    the least ``bdyMaskCell`` of the edge's cells in the region mesh;
``bdyMaskVertex``  the least ``bdyMaskCell`` of the vertex's cells in the region mesh.

So the layers run outward: neighbouring cells differ by at most one, every cell of layer
``k > 0`` has a neighbour in layer ``k - 1``, and the cells at the mesh's boundary (a
``cellsOnEdge`` missing) are all in the outermost layer; :func:`boundary_mask_problems` says
where a mesh breaks these rules (``sphcvt check`` reports it).

The cut itself is :func:`sphcvt.grids.subset.subset_mesh` (reindexed connectivity, boundary
fields).  :func:`regional_scvt` generates a limited-area mesh directly: an SCVT refined inside
the region and coarsening outward, then cut.

How this differs from MPAS-Limited-Area: the inside cells are those whose *centre* lies in the
region (MPAS-Limited-Area walks from the cell nearest to each boundary point to the next by
the neighbour closest to the great circle, marks those cells and flood-fills from the inside
point, so cells cut by the boundary are in, and a region must be convex and away from the
poles for the walk to close); every region kind is tested exactly, cells near the boundary one
by one and the rest by connected groups (linear in the number of cells; the upstream walk and
fill are Python loops).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .mpas import MPASMesh
from .regions import Region, select_cells
from .subset import cell_adjacency, graph_layers, subset_mesh

__all__ = ["regional_mesh", "regional_scvt", "boundary_masks", "boundary_mask_problems",
           "MAX_LAYERS", "SPECIFIED_LAYERS"]

#: MPAS-A's boundary rows: 5 relaxation + 2 specified
MAX_LAYERS = 7
#: the specified zone (bdyMaskCell 6 and 7 when there are 7 layers)
SPECIFIED_LAYERS = 2


def boundary_masks(mesh: MPASMesh, bdy_cell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``bdyMaskEdge``, ``bdyMaskVertex`` from ``bdyMaskCell`` of a (region) mesh: the least
    value over the element's cells present in the mesh."""
    f = mesh.fields
    big = np.iinfo(np.int64).max
    coe, cov = f["cellsOnEdge"], f["cellsOnVertex"]
    ve = np.where(coe >= 0, bdy_cell[np.where(coe >= 0, coe, 0)], big).min(axis=1)
    vv = np.where(cov >= 0, bdy_cell[np.where(cov >= 0, cov, 0)], big).min(axis=1)
    return ve.astype(np.int64), vv.astype(np.int64)


def boundary_mask_problems(mesh: MPASMesh) -> list[str]:
    """Where a mesh's ``bdyMaskCell`` (and ``bdyMaskEdge``/``bdyMaskVertex``, when present)
    break the layering :func:`regional_mesh` writes (module docstring); ``[]`` when none.

    Parameters
    ----------
    mesh : MPASMesh
        A mesh with ``bdyMaskCell`` (0-based, ``-1`` padding beyond ``nEdgesOnCell``).

    Returns
    -------
    list of str
        One clause per rule broken, with the number of cells, edges or vertices.
    """
    f = mesh.fields
    b = np.asarray(f["bdyMaskCell"])
    if b.ndim == 2 and b.shape[0] == 1:   # bdyMaskCell(Time, nCells)
        b = b[0]
    if b.shape != (mesh.n_cells,):
        return [f"bdyMaskCell has shape {b.shape}, not ({mesh.n_cells},)"]
    if b.dtype.kind == "f":
        if not (np.isfinite(b).all() and (b == np.round(b)).all()):
            return ["bdyMaskCell holds values that are not integers"]
    b = b.astype(np.int64)
    out = []
    bad = (b < 0) | (b > MAX_LAYERS)
    if bad.any():
        return [f"{int(bad.sum())} cells whose bdyMaskCell is outside 0..{MAX_LAYERS}"]
    coe = f["cellsOnEdge"]
    inner = (coe >= 0).all(axis=1)
    a, c = coe[inner, 0], coe[inner, 1]
    edge_cells = coe[~inner].max(axis=1)
    at_boundary = np.zeros(mesh.n_cells, dtype=bool)
    at_boundary[edge_cells[edge_cells >= 0]] = True
    top = int(b.max(initial=0))
    if at_boundary.any():
        wrong = at_boundary & (b != top)
        if top == 0:
            out.append(f"bdyMaskCell is 0 everywhere, also on the {int(at_boundary.sum())} "
                       "cells at the mesh's boundary: a limited-area mesh's boundary cells "
                       "are in its outermost layer (1..7)")
        elif wrong.any():
            out.append(f"{int(wrong.sum())} cells at the mesh's boundary whose bdyMaskCell is "
                       f"not the outermost layer {top} (e.g. cell {int(np.flatnonzero(wrong)[0])}"
                       f", layer {int(b[np.flatnonzero(wrong)[0]])}, 0-based)")
    elif top > 0:
        out.append(f"bdyMaskCell reaches {top} on a mesh without a boundary (the layers run "
                   "out to a limited-area mesh's edge)")
    jump = np.abs(b[a] - b[c]) > 1
    if jump.any():
        out.append(f"{int(jump.sum())} edges between cells whose bdyMaskCell differ by more "
                   "than one layer")
    big = np.iinfo(np.int64).max
    lowest = np.full(mesh.n_cells, big, dtype=np.int64)
    np.minimum.at(lowest, a, b[c])
    np.minimum.at(lowest, c, b[a])
    orphan = (b > 0) & (lowest >= b)
    if orphan.any():
        out.append(f"{int(orphan.sum())} cells of a layer k > 0 with no neighbour in layer "
                   "k - 1 (the layers must run outward from bdyMaskCell 0)")
    if not out:
        be, bv = boundary_masks(mesh, b)
        for name, want, what in (("bdyMaskEdge", be, "edges"), ("bdyMaskVertex", bv,
                                                                "vertices")):
            if name in f:
                got = np.asarray(f[name]).reshape(-1)
                k = int((got != want).sum()) if got.shape == want.shape else len(want)
                if k:
                    out.append(f"{k} {what} whose {name} is not the least bdyMaskCell of "
                               "their cells")
    return out


def regional_mesh(mesh: MPASMesh, region: Region, *, layers: int = MAX_LAYERS,
                  inside: np.ndarray | None = None, name: str = "the mesh"
                  ) -> tuple[MPASMesh, dict]:
    """Cut ``mesh`` to ``region`` plus ``layers`` boundary rows (module docstring).

    A mesh with a boundary of its own (culled, or regional: a ``cellsOnEdge`` missing) is cut
    only where the region and its first ``layers - 1`` rows stay clear of that boundary: a
    cell there would miss a neighbour without being in the outermost layer, which MPAS-A's
    limited-area runs take for interior.  Only the outermost row may touch it.

    Parameters
    ----------
    mesh : MPASMesh
        The global mesh (any MPAS mesh on the sphere), or a culled or regional one (above).
    region : Region
        The region (:func:`sphcvt.grids.regions.read_region`, :class:`~.regions.Circle` ...).
    layers : int, optional
        Boundary rows, 1..7 (MPAS-A's limited-area runs need 7: 5 relaxation + 2 specified).
    inside : (nCells,) bool, optional
        The inside cells, when already known (skips the region test).
    name : str, optional
        How errors name ``mesh`` (the command line: ``GRID 'file.nc'``).

    Raises
    ------
    InputError
        No cell centre in the region; the region keeps every cell; the region reaches the
        boundary of a mesh that has one (above).

    Returns
    -------
    mesh : MPASMesh
        The regional mesh with ``bdyMaskCell/Edge/Vertex`` and the boundary fields.
    info : dict
        Counts per mask value, the region, the maps to the global mesh.
    """
    if not mesh.on_sphere:
        raise InputError("regional meshes are cut from spherical meshes")
    if isinstance(layers, bool) or not isinstance(layers, (int, np.integer)) \
            or not 1 <= int(layers) <= MAX_LAYERS:
        raise InputError(f"layers must be an integer in [1, {MAX_LAYERS}], got {layers!r}")
    layers = int(layers)
    if inside is None:
        inside = select_cells(mesh, region)
    inside = np.asarray(inside, dtype=bool)
    n_in = int(inside.sum())
    if n_in == 0:
        raise InputError(f"the region {region.name!r} holds no cell centre of the mesh")
    dist = graph_layers(cell_adjacency(mesh), inside, layers)
    keep = dist >= 0
    coe = mesh.fields["cellsOnEdge"]
    cut = (coe < 0).any(axis=1)
    if cut.any():   # a culled or regional mesh: its boundary must lie in the outermost row
        on_boundary = np.zeros(mesh.n_cells, dtype=bool)
        c = coe[cut].max(axis=1)
        on_boundary[c[c >= 0]] = True
        near = on_boundary & keep & (dist < layers)
        if near.any():
            raise InputError(
                f"{name} is not a global mesh (it has {int(cut.sum())} boundary edges) and "
                f"the region {region.name!r} with its {layers} boundary layers reaches that "
                f"boundary at {int(near.sum())} cells inside the outermost layer, which would "
                f"get bdyMaskCell < {layers} at a missing neighbour; cut the region from a "
                "global mesh, or choose one that stays clear of the mesh's boundary")
    if keep.all():
        hint = ""
        if n_in > 0.5 * mesh.n_cells:   # a polygon read the wrong way round
            hint = (f"; it holds {n_in} of the {mesh.n_cells} cell centres: if its points run "
                    "clockwise, reverse them (the interior is on the left of a "
                    "counter-clockwise ring) or give an inside point (Point: in a .pts file)")
        raise InputError(f"the region {region.name!r} with {layers} boundary layers keeps "
                         f"every cell of the mesh; a regional mesh must leave some out{hint}")
    sub, maps = subset_mesh(mesh, keep, history=f"sphcvt region ({region.name}, "
                            f"{layers} layers)", source="sphcvt region")
    bdy = dist[maps["cells"]]
    be, bv = boundary_masks(sub, bdy)
    sub.fields["bdyMaskCell"] = bdy
    sub.fields["bdyMaskEdge"] = be
    sub.fields["bdyMaskVertex"] = bv
    from scipy.sparse.csgraph import connected_components

    ncomp = int(connected_components(cell_adjacency(sub), directed=False)[0])
    info = {"region": region.describe(), "layers": layers, "nCells": sub.n_cells,
            "nEdges": sub.n_edges, "nVertices": sub.n_vertices, "inside_cells": n_in,
            "bdyMaskCell_counts": {str(k): int(v) for k, v in enumerate(np.bincount(bdy))},
            "connected_parts": ncomp, "maps": maps}
    return sub, info


def regional_scvt(region: Region, fine_km: float, coarse_km: float, *,
                  transition_km: float | None = None, layers: int = MAX_LAYERS,
                  radius: float | None = None, n_cells: int | None = None, stop=None, rng=0,
                  progress=None, method: str = "auto", relax: bool = True,
                  settle: bool = True, width=None):
    """A limited-area mesh generated directly: an SCVT refined in ``region``, then cut.

    The target width is ``fine_km`` inside the region and rises (tanh profile of
    :func:`sphcvt.grids.resolution.refined_circle`) to ``coarse_km`` over ``transition_km``
    outside; the global SCVT of that width (:func:`sphcvt.grids.generate.generate_grid`) is
    then cut by :func:`regional_mesh`, so the boundary rows are fine cells too.  ``relax``,
    ``settle``: see :func:`~sphcvt.grids.generate.generate_grid`.  ``width``: the
    :class:`~sphcvt.grids.resolution.CellWidth` those arguments make, when the caller built it
    already (``sphcvt region`` does, for its size estimate).

    Returns
    -------
    mesh : MPASMesh
    info : dict
        As :func:`regional_mesh`, plus the generation report.
    grid : Grid
        The global grid it was cut from.
    """
    from .generate import generate_grid
    from .mpas import build_mesh
    from .resolution import MPAS_EARTH_RADIUS
    from .presets import region_width

    radius = MPAS_EARTH_RADIUS if radius is None else float(radius)
    if width is None:
        width = region_width(region, fine_km, coarse_km, transition_km=transition_km)
    grid = generate_grid(width, radius=radius, n_cells=n_cells, stop=stop, rng=rng,
                         progress=progress, method=method, relax=relax, settle=settle)
    mesh = build_mesh(grid.diagram, width=width,
                      history=f"sphcvt region --scvt ({width.name}, {grid.report['method']})")
    sub, info = regional_mesh(mesh, region, layers=layers)
    info["generation"] = grid.report
    return sub, info, grid
