"""SCRIP grid file of a Voronoi mesh (for ESMF / TempestRemap / CDO remapping).

An unstructured SCRIP file (``grid_rank = 1``): ``grid_center_lat/lon`` (cell centres),
``grid_corner_lat/lon`` (the Voronoi vertices, counter-clockwise; cells with fewer corners than
``grid_corners`` repeat their last corner, the SCRIP convention), ``grid_area`` in radian² (the
exact spherical cell area on the unit sphere), ``grid_imask`` (all 1) and ``grid_dims``.
Angles are written in degrees with ``units = "degrees"``.
"""

from __future__ import annotations

import os

import numpy as np

from .._io import atomic_path

__all__ = ["scrip_arrays", "write_scrip", "SCRIP_FIELDS"]

#: the MPAS mesh variables a SCRIP file is made from (what
#: :func:`sphcvt.grids.mpas.collect_mesh` keeps for :func:`write_scrip`)
SCRIP_FIELDS = ("latCell", "lonCell", "latVertex", "lonVertex", "nEdgesOnCell",
                "verticesOnCell", "areaCell")


def scrip_arrays(mesh) -> dict[str, np.ndarray]:
    """The SCRIP variables of an :class:`~sphcvt.grids.mpas.MPASMesh` (degrees, radian²)."""
    f = mesh.fields
    voc = f["verticesOnCell"]
    n_sides = f["nEdgesOnCell"]
    k = np.arange(voc.shape[1])[None, :]
    last = voc[np.arange(len(voc)), n_sides - 1]
    corners = np.where(k < n_sides[:, None], voc, last[:, None])
    lat_v = np.degrees(f["latVertex"])
    lon_v = np.degrees(f["lonVertex"])
    return {
        "grid_dims": np.array([mesh.n_cells], dtype=np.int32),
        "grid_center_lat": np.degrees(f["latCell"]),
        "grid_center_lon": np.degrees(f["lonCell"]),
        "grid_corner_lat": lat_v[corners],
        "grid_corner_lon": lon_v[corners],
        "grid_area": f["areaCell"] / mesh.radius**2,
        "grid_imask": np.ones(mesh.n_cells, dtype=np.int32),
    }


def require_lonlat_fields(mesh, what: str, fields: tuple[str, ...]) -> None:
    """Refuse, naming ``what``, a mesh a lon/lat cell file cannot describe: a planar one, or
    one without the variables ``fields``."""
    from ..errors import InputError

    if not getattr(mesh, "on_sphere", True):
        raise InputError(f"a {what} file gives cells in longitude and latitude: a planar mesh "
                         "has none (write it as an MPAS mesh)")
    missing = [n for n in fields if n not in mesh.fields]
    if missing:
        raise InputError(f"a {what} file needs the mesh variables {missing}, which this mesh "
                         "lacks")


def write_scrip(mesh, path: str | os.PathLike, *, check: bool = True,
                format: str = "NETCDF3_64BIT_OFFSET") -> dict:
    """Write a SCRIP file (NetCDF, CDF-2 unless ``format`` says otherwise), atomically, after
    checking the mesh invariants.

    ``mesh`` needs the variables :data:`SCRIP_FIELDS` only, unless ``check`` (which checks the
    whole mesh: a mesh of those variables alone, from :func:`sphcvt.grids.mpas.collect_mesh`,
    was checked there and is written with ``check=False``).

    Returns
    -------
    dict
        The invariant report (empty when ``check`` is false).
    """
    import netCDF4

    from .invariants import check_before_write

    require_lonlat_fields(mesh, "SCRIP", SCRIP_FIELDS)
    from .mpas import netcdf_format

    format = netcdf_format(format, auto=False)
    report = check_before_write(mesh, check)
    a = scrip_arrays(mesh)
    meta = {
        "grid_dims": (("grid_rank",), "i4", "1", "grid dimensions"),
        "grid_center_lat": (("grid_size",), "f8", "degrees", "latitude of cell centres"),
        "grid_center_lon": (("grid_size",), "f8", "degrees", "longitude of cell centres"),
        "grid_corner_lat": (("grid_size", "grid_corners"), "f8", "degrees",
                            "latitude of cell corners, counter-clockwise"),
        "grid_corner_lon": (("grid_size", "grid_corners"), "f8", "degrees",
                            "longitude of cell corners, counter-clockwise"),
        "grid_area": (("grid_size",), "f8", "radians^2", "cell area on the unit sphere"),
        "grid_imask": (("grid_size",), "i4", "unitless", "cell mask (1 = active)"),
    }
    with atomic_path(path, suffix=".nc") as tmp:
        with netCDF4.Dataset(tmp, "w", format=format) as ds:
            ds.createDimension("grid_size", mesh.n_cells)
            ds.createDimension("grid_corners", mesh.max_edges)
            ds.createDimension("grid_rank", 1)
            ds.title = "sphcvt spherical centroidal Voronoi grid"
            ds.source = mesh.attrs.get("source", "sphcvt")
            ds.sphere_radius = float(mesh.radius)
            for name, (dims, kind, units, long_name) in meta.items():
                var = ds.createVariable(name, kind, dims)
                var[:] = a[name]
                var.units = units
                var.long_name = long_name
    return report
