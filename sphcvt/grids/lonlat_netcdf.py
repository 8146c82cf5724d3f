"""The lon/lat axes of a NetCDF tensor grid, read by one set of rules.

A cell-width file (:func:`sphcvt.grids.resolution.from_netcdf`) and a lon/lat mask
(:func:`sphcvt.grids.cull.lonlat_mask_from_netcdf`) both hold a 2-d variable on 1-d longitude
and latitude axes.  Both are read here:

* **names**: the ones given, else the first present of ``lon``, ``longitude``, ``x``,
  ``nav_lon`` (and ``lat``, ``latitude``, ``y``, ``nav_lat``), exactly, else compared
  case-insensitively;
* **units**: ``degrees`` (``degree``, ``deg``, ``degrees_east``, ``degrees_north``, any
  ``degree...``) or none, taken as given; ``radians`` (``radian``, ``rad``) converted to
  degrees in the stored precision; anything else (``m``, ``km``: a projected grid) refused,
  naming the variable;
* **missing values** (``_FillValue``, ``missing_value``) in an axis are refused;
* **values**: finite, not masked, within 720 degrees of longitude and 90 of latitude (after
  the conversion), so that an x/y grid in metres without units is refused too;
* **orientation**: a 2-d field is returned as ``(nlat, nlon)``, transposed when its first
  dimension is the longitude's (or its shape says so), after dropping a size-1 leading axis
  (a time axis written by CDO or xarray).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .netcdf_guard import check_netcdf_sizes

__all__ = ["LON_NAMES", "LAT_NAMES", "lonlat_axes", "as_lat_lon", "field_dims", "read_complete"]

#: longitude / latitude variable names tried, in order, when none is given
LON_NAMES = ("lon", "longitude", "x", "nav_lon")
LAT_NAMES = ("lat", "latitude", "y", "nav_lat")

_RADIANS = ("radian", "radians", "rad")
#: the largest |longitude| and |latitude| accepted, in degrees (720: 0..360 grids shifted by
#: one turn; the latitude's 1e-6 allows 90 written in float32)
_BOUNDS = (720.0, 90.0 + 1e-6)


def _find(ds, given: str | None, names: tuple[str, ...]) -> str | None:
    if given is not None:
        return given if given in ds.variables else None
    exact = next((k for k in names if k in ds.variables), None)
    if exact is not None:       # "lon" before "Lon" when a file holds both
        return exact
    lower: dict[str, str] = {}
    for v in ds.variables:
        lower.setdefault(v.lower(), v)
    return next((lower[k] for k in names if k in lower), None)


def _leading_ones(shape) -> int:
    """How many size-1 leading axes a field of ``shape`` has beyond its two lon/lat axes (a
    time axis that CDO or xarray writes)."""
    k = 0
    while len(shape) - k > 2 and shape[k] == 1:
        k += 1
    return k


def field_dims(var) -> tuple[tuple[str, ...], tuple[int, ...]]:
    """A variable's dimensions and shape without its size-1 leading axes."""
    k = _leading_ones(tuple(var.shape))
    return tuple(var.dimensions)[k:], tuple(var.shape)[k:]


def read_complete(var, *, path: str, what: str, name: str, why: str = "") -> np.ndarray:
    """A NetCDF variable's values, refused (naming the file and the variable) when it cannot
    be read or has missing values (``_FillValue`` / ``missing_value``, netCDF's default
    fill); ``why`` is added to the latter message."""
    try:
        raw = var[:]
    except (OSError, RuntimeError, IndexError, ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {path!r}: {name} cannot be read ({exc}); truncated or "
                         "corrupt") from None
    if np.ma.is_masked(raw):
        raise InputError(f"{what} {path!r}: {name} has {int(np.ma.count_masked(raw))} "
                         f"missing values (_FillValue / missing_value){why}")
    return np.asarray(np.ma.getdata(raw))


def lonlat_axes(ds, path: str, *, what: str, lon: str | None = None,
                lat: str | None = None) -> tuple[str, str, np.ndarray, np.ndarray]:
    """The longitude and latitude axes of an open NetCDF file, in degrees.

    Parameters
    ----------
    ds : netCDF4.Dataset
        The open file.
    path : str
        Its path (for messages).
    what : str
        What the file is, for messages (``"cell-width file"``, ``"mask file"``).
    lon, lat : str, optional
        Variable names; by default the first of :data:`LON_NAMES` / :data:`LAT_NAMES` present.

    Returns
    -------
    lon_name, lat_name : str
        The variables read.
    lon, lat : (nlon,) float, (nlat,) float
        Degrees.

    Raises
    ------
    InputError
        A missing or non-numeric axis, one that is not 1-d, has missing values, has units
        other than degrees or radians, or values beyond 720 (longitude) / 90 (latitude)
        degrees.
    """
    names = []
    for given, cands, kind in ((lon, LON_NAMES, "longitude"), (lat, LAT_NAMES, "latitude")):
        name = _find(ds, given, cands)
        if name is None:
            wanted = repr(given) if given is not None else " or ".join(map(repr, cands))
            raise InputError(f"{what} {path!r} has no {kind} variable {wanted} "
                             f"(variables: {sorted(ds.variables)})")
        names.append(name)
    check_netcdf_sizes(ds, path, names)
    out = []
    for name, bound in zip(names, _BOUNDS):
        var = ds.variables[name]
        if var.dtype.kind not in "iuf":
            raise InputError(f"{what} {path!r}: {name} has type {var.dtype}, expected numbers")
        if len(var.dimensions) != 1:
            raise InputError(f"{what} {path!r}: {name} must be 1-d, has dimensions "
                             f"{var.dimensions}")
        try:
            units = str(getattr(var, "units", "")).strip().lower()
        except (OSError, RuntimeError, ValueError, UnicodeDecodeError) as exc:
            raise InputError(f"{what} {path!r}: {name}'s units cannot be read ({exc}); "
                             "corrupt") from None
        values = read_complete(var, path=path, what=what, name=name)
        if units in _RADIANS:
            # in the stored precision: pi/2 in float32 is 90.0000025 degrees in float64, but
            # exactly 90 in float32
            values = np.degrees(values)
        elif units and not (units.startswith("degree") or units == "deg"):
            raise InputError(f"{what} {path!r}: {name} units must be degrees or radians, got "
                             f"{units!r} (a projected x/y grid is not a lon/lat grid)")
        values = np.array(values, dtype=float)
        if not np.all(np.isfinite(values)):
            raise InputError(f"{what} {path!r}: {name} has values that are not finite")
        top = float(np.max(np.abs(values))) if values.size else 0.0
        if top > bound:
            raise InputError(f"{what} {path!r}: {name} must be a longitude/latitude in degrees "
                             f"(units {units or 'none'!r}, values up to {top:.4g}); a projected "
                             "x/y grid (metres) is not a lon/lat grid")
        out.append(values)
    return names[0], names[1], out[0], out[1]


def as_lat_lon(ds, data: np.ndarray, dims: tuple[str, ...], lon_name: str, lat_name: str,
               *, path: str, what: str, variable: str) -> np.ndarray:
    """A field on the lon/lat axes as ``(nlat, nlon)``.

    Parameters
    ----------
    ds : netCDF4.Dataset
        The open file (for the axes' dimension names).
    data : ndarray
        The field as read, 2-d or with size-1 leading axes.
    dims : tuple of str
        Its dimension names.
    lon_name, lat_name : str
        The axes (from :func:`lonlat_axes`).
    path, what, variable : str
        For messages.

    Raises
    ------
    InputError
        When the field is not 2-d on the two axes.
    """
    nlon = len(ds.variables[lon_name])
    nlat = len(ds.variables[lat_name])
    k = _leading_ones(data.shape)
    data, dims = data.reshape(data.shape[k:]), tuple(dims)[k:]
    if data.ndim != 2:
        raise InputError(f"{what} {path!r}: {variable} must be 2-d (lat, lon), got shape "
                         f"{data.shape}")
    lon_dim = ds.variables[lon_name].dimensions[0]
    lat_dim = ds.variables[lat_name].dimensions[0]
    if tuple(dims) == (lon_dim, lat_dim) and lon_dim != lat_dim:
        data = data.T
    elif data.shape == (nlon, nlat) and data.shape != (nlat, nlon):
        data = data.T
    if data.shape != (nlat, nlon):
        raise InputError(f"{what} {path!r}: {variable} has shape {data.shape}, expected "
                         f"(nlat, nlon) = {(nlat, nlon)}")
    return data
