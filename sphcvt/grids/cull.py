"""Culling MPAS meshes (``sphcvt cull``): remove the cells a mask marks, MPAS-Tools' way.

Masks (``True`` = remove the cell), from :func:`cull_mask`:

``"land"`` / ``"ocean"``  the built-in land mask (:mod:`sphcvt.grids.land`) at the cell
                          centres: ``land`` removes land cells (an ocean mesh), ``ocean``
                          removes ocean cells;
``"cullCell"``            the mesh file's own ``cullCell`` field (1 = remove), as MPAS-Tools'
                          ``MpasCellCuller.x`` reads it (a NaN keeps its cell, with a
                          warning that counts them);
``FILE.nc``               a lon/lat mask: 1-d ``lon``/``lat`` (degrees or radians; also
                          ``longitude``/``latitude``, ``x``/``y`` when they hold degrees; read
                          by :mod:`sphcvt.grids.lonlat_netcdf`) and a 2-d variable
                          (``--mask-var``; default the only 2-d variable on them, or the one
                          whose name holds "mask"; a size-1 leading time axis is dropped),
                          nonzero = remove, missing values (fill value, NaN) = keep, looked up
                          at the nearest grid point to each cell centre;
``FILE.geojson``          (Multi)Polygons: the cells whose centre lies inside are removed
                          (:class:`sphcvt.grids.regions.LonLatPolygons`).

``invert=True`` keeps the marked cells and removes the others.  The culled mesh is
:func:`sphcvt.grids.subset.subset_mesh` (MPAS-Tools' culled-mesh conventions, with the
differences listed there) and passes ``sphcvt check``.
"""

from __future__ import annotations

import os

import numpy as np

from .._vectors import unit_rows
from ..density import require_whole_sphere, xyz_to_lonlat
from ..errors import InputError
from .lonlat_netcdf import as_lat_lon, field_dims, lonlat_axes
from .mpas import MPASMesh
from .subset import cell_adjacency, subset_mesh

__all__ = ["cull_mask", "cull_mesh", "lonlat_mask_from_netcdf", "BUILTIN_MASKS"]

BUILTIN_MASKS = ("land", "ocean", "cullCell")


def _cell_lonlat(mesh: MPASMesh) -> tuple[np.ndarray, np.ndarray]:
    X = mesh.cell_xyz
    return xyz_to_lonlat(unit_rows(X))


def lonlat_mask_from_netcdf(path: str | os.PathLike, lon, lat, *,
                            variable: str | None = None) -> np.ndarray:
    """A lon/lat mask NetCDF looked up at points (degrees): nonzero -> True, ``(m,)`` bool."""
    import netCDF4

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"mask file {path!r} does not exist")
    from .netcdf_guard import probe_open

    probe_open(path, what="mask file")
    try:
        ds = netCDF4.Dataset(path)
    except (OSError, RuntimeError, ValueError, KeyError, IndexError, OverflowError) as exc:
        raise InputError(f"mask file {path!r} is not a NetCDF file ({exc})") from None
    with ds:
        # the axes with their missing values masked (refused), as a cell-width file's
        lon_name, lat_name, glon, glat = lonlat_axes(ds, path, what="mask file")
        ds.set_auto_mask(False)
        grid_dims = {ds.variables[lon_name].dimensions[0], ds.variables[lat_name].dimensions[0]}

        def on_grid(var) -> bool:   # (lat, lon), (lon, lat), after size-1 leading axes
            dims, _ = field_dims(var)
            return len(dims) == 2 and set(dims) == grid_dims

        if variable is None:
            cands = [v for v, var in ds.variables.items() if on_grid(var)]
            if not cands:
                raise InputError(f"mask file {path!r} has no 2-d variable on ({lat_name}, "
                                 f"{lon_name}); name it with --mask-var")
            named = [v for v in cands if "mask" in v.lower()]
            if len(cands) > 1 and len(named) != 1:
                raise InputError(f"mask file {path!r} has several 2-d variables on "
                                 f"({lat_name}, {lon_name}): {cands}; name one with --mask-var")
            variable = named[0] if len(cands) > 1 else cands[0]
        if variable not in ds.variables:
            raise InputError(f"mask file {path!r} has no variable {variable!r}")
        var = ds.variables[variable]
        from .netcdf_guard import check_netcdf_sizes

        check_netcdf_sizes(ds, path, (lon_name, lat_name, variable))
        var.set_auto_maskandscale(True)   # netCDF4 masks _FillValue, missing_value and the
        data = np.ma.asarray(var[:])      # default fill of never-written data, and unpacks
        # missing values (masked by netCDF4, NaN) count as 0: keep
        data = np.ma.filled(data.astype(float), 0.0)
        data[~np.isfinite(data)] = 0.0
        data = as_lat_lon(ds, data, var.dimensions, lon_name, lat_name, path=path,
                          what="mask file", variable=variable)
    # nearest-neighbour lookup would extend a regional mask over the whole globe
    require_whole_sphere(glon, glat, what=f"mask file {path!r}")
    lon = np.asarray(lon, dtype=float)
    lat = np.asarray(lat, dtype=float)
    order_lat = np.argsort(glat)
    glat_s = glat[order_lat]
    i = np.clip(np.searchsorted(glat_s, lat), 1, len(glat_s) - 1)
    i = np.where(np.abs(glat_s[i - 1] - lat) <= np.abs(glat_s[i] - lat), i - 1, i)
    row = order_lat[i]
    base = float(glon.min())
    glon_w = (glon - base) % 360.0
    order_lon = np.argsort(glon_w)
    glw = glon_w[order_lon]
    x = (lon - base) % 360.0
    ext = np.concatenate([glw - 360.0, glw, glw + 360.0])
    idx = np.concatenate([order_lon] * 3)
    j = np.clip(np.searchsorted(ext, x), 1, len(ext) - 1)
    j = np.where(np.abs(ext[j - 1] - x) <= np.abs(ext[j] - x), j - 1, j)
    col = idx[j]
    vals = data[row, col]
    return np.asarray(vals != 0)


def cull_mask(mesh: MPASMesh, mask: str, *, mask_var: str | None = None,
              invert: bool = False) -> np.ndarray:
    """Cells to remove, ``(nCells,)`` bool (see the module docstring for ``mask``)."""
    if not isinstance(mask, str):
        raise TypeError(f"mask must be a string, got {type(mask).__name__}")
    if not mesh.on_sphere and mask != "cullCell":
        raise InputError(f"mask {mask!r} selects cells by longitude and latitude, which a "
                         "planar mesh does not have: cull it by its cullCell field")
    lon, lat = _cell_lonlat(mesh) if mesh.on_sphere else (None, None)
    if mask in ("land", "ocean"):
        from .land import is_land

        land = is_land(lon, lat)
        out = land if mask == "land" else ~land
    elif mask == "cullCell":
        if "cullCell" not in mesh.fields:
            raise InputError("the mesh has no cullCell field")
        field = np.asarray(mesh.fields["cullCell"])
        if field.ndim == 2 and field.shape[0] == 1:   # cullCell(Time, nCells), one time
            field = field[0]
        if field.dtype.kind == "f":   # NaN (or inf) cannot be cast; it keeps the cell
            blank = ~np.isfinite(field)
            if blank.any():
                import warnings

                from ..errors import MeshFileWarning

                warnings.warn(f"cullCell has {int(blank.sum())} NaN or infinite values of "
                              f"{field.size}: those cells are kept (as cullCell 0)",
                              MeshFileWarning, stacklevel=2)
                field = np.where(blank, 0.0, field)
        out = field.astype(np.int64) == 1
        if out.shape != (mesh.n_cells,):
            raise InputError(f"cullCell must have shape ({mesh.n_cells},)")
    elif mask.lower().endswith((".geojson", ".json")):
        from .regions import read_geojson, select_cells

        out = select_cells(mesh, read_geojson(mask))
    elif mask.lower().endswith((".nc", ".nc4", ".cdf")):
        out = lonlat_mask_from_netcdf(mask, lon, lat, variable=mask_var)
    else:
        raise InputError(f"mask must be 'land', 'ocean', 'cullCell', a .nc lon/lat mask or a "
                         f".geojson file, got {mask!r}")
    return ~out if invert else out


def cull_mesh(mesh: MPASMesh, cull, *, history: str | None = None) -> tuple[MPASMesh, dict]:
    """Remove the cells ``cull`` (``(nCells,)`` bool) from the mesh.

    Raises
    ------
    InputError
        The mask removes no cell or every cell, or the mesh is a limited-area one
        (``bdyMaskCell`` not all 0).

    Returns
    -------
    mesh : MPASMesh
    info : dict
        Counts, the number of connected parts left, the maps to the input mesh.
    """
    cull = np.asarray(cull, dtype=bool)
    if cull.shape != (mesh.n_cells,):
        raise InputError(f"the cull mask must have shape ({mesh.n_cells},), got {cull.shape}")
    if not cull.any():
        raise InputError("the mask removes no cell: nothing to cull")
    if cull.all():
        raise InputError("the mask removes every cell of the mesh")
    bdy = mesh.fields.get("bdyMaskCell")
    if bdy is not None and np.any(np.asarray(bdy) != 0):
        # the cut's new boundary would have no specified / relaxation rows (sphcvt check's
        # bdyMask_layers would refuse the output after all the work)
        raise InputError(f"the mesh is a limited-area mesh (bdyMaskCell up to "
                         f"{int(np.max(bdy))}): culling it leaves cells at the new boundary "
                         "without boundary layers; cull the global mesh first, then cut the "
                         "region from it (sphcvt region)")
    sub, maps = subset_mesh(mesh, ~cull, history=history or "sphcvt cull",
                            source="sphcvt cull")
    from scipy.sparse.csgraph import connected_components

    ncomp, labels = connected_components(cell_adjacency(sub), directed=False)
    sizes = np.bincount(labels)
    info = {"nCells": sub.n_cells, "nEdges": sub.n_edges, "nVertices": sub.n_vertices,
            "removed_cells": int(cull.sum()), "connected_parts": int(ncomp),
            "largest_part_cells": int(sizes.max()), "maps": maps}
    return sub, info
