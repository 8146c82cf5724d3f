"""Target cell widths for climate-model grids, their densities, cell counts and achieved widths.

A *cell width* ``h(lon, lat)`` (km) is the intended distance between neighbouring cell centres
(MPAS's ``dcEdge``).  An SCVT with density ``ρ`` has local cell size ``∝ ρ^{-1/4}``, so the
density is ``ρ = (h_min / h)^4`` (:class:`sphcvt.density.CellWidthDensity`, reused here).  The
number of cells follows from the width: a regular hexagon whose centres are ``h`` apart has area
``(√3 / 2) h²``, so ``N ≈ ∫ dA / ((√3 / 2) h²)``.

Builders (all return a :class:`CellWidth`):

* :func:`quasi_uniform` -- constant width (240, 120, 60, 30 km ...);
* :func:`refined_circle` -- a fine region within ``radius_km`` of a centre, with a ``tanh``
  transition to the coarse background;
* :func:`refined_box` -- the same around a lon/lat box;
* :func:`from_lonlat_grid` / :func:`from_netcdf` -- a lon/lat tensor grid of widths (the form
  MPAS-Tools' ``build_spherical_mesh`` takes: ``cellWidth(lat, lon)`` in km, ``lon``, ``lat`` in
  degrees).

:func:`estimate_cell_count` integrates ``1 / ((√3/2) h²)`` over the sphere; :func:`resolution_report`
compares the widths a grid reached with the target.
"""

from __future__ import annotations

import numbers
import os
import re
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .._validate import check_memory, positive_float, positive_int, real_array
from ..density import (CellWidthDensity, _lonlat_to_xyz, interp_lonlat, lonlat_to_xyz,
                       require_whole_sphere, xyz_to_lonlat)
from ..errors import InputError
from ..sphere.pointsets import fibonacci
from ..sphere.voronoi import great_circle_angle

__all__ = [
    "MPAS_EARTH_RADIUS",
    "CellWidth",
    "quasi_uniform",
    "refined_circle",
    "refined_box",
    "from_lonlat_grid",
    "from_netcdf",
    "parse_length_km",
    "hexagon_area",
    "estimate_cell_count",
    "achieved_width_km",
    "resolution_report",
]

#: Earth radius used by MPAS (m)
MPAS_EARTH_RADIUS = 6371229.0
#: the same in km
EARTH_RADIUS_KM = MPAS_EARTH_RADIUS / 1000.0

_HEX = np.sqrt(3.0) / 2.0


def hexagon_area(width_km) -> np.ndarray:
    """Area (km²) of a regular hexagon whose centre is ``width_km`` from its neighbours' centres."""
    w = np.asarray(width_km, dtype=float)
    return _HEX * w * w


@dataclass
class CellWidth:
    """A target cell width ``h(lon, lat)`` in km.

    Parameters
    ----------
    func : callable
        ``func(lon_deg, lat_deg) -> km``, vectorised over equally shaped arrays.
    name : str
        Short name for reports and file attributes.
    spec : dict
        JSON-friendly description (kind and parameters), used to recognise checkpoints.
    h_min, h_max : float, optional
        Known bounds (km); estimated on a 0.25-degree grid when not given.
    constant : bool
        True when the width is the same everywhere (exact closed-form moments are then used).
    kernel : tuple, optional
        A description of ``func`` that :mod:`sphcvt.grids.width_kernels` evaluates compiled
        (the built-in widths set it; the density then evaluates fast).

    Attributes
    ----------
    h_min, h_max : float
        Smallest and largest width (km).
    """

    func: Callable[[np.ndarray, np.ndarray], np.ndarray]
    name: str
    spec: dict = field(default_factory=dict)
    h_min: float | None = None
    h_max: float | None = None
    constant: bool = False
    kernel: tuple | None = None

    def __post_init__(self) -> None:
        if not callable(self.func):
            raise TypeError(f"func must be callable, got {type(self.func).__name__}")
        estimated = self.h_min is None or self.h_max is None
        if estimated:
            lon, lat = np.meshgrid(np.arange(-180.0, 180.0, 0.25), np.arange(-90.0, 90.001, 0.25))
            h = self(lon.ravel(), lat.ravel())
            if self.h_min is None:
                self.h_min = float(h.min())
            if self.h_max is None:
                self.h_max = float(h.max())
        self.h_min = positive_float(self.h_min, name="h_min")
        self.h_max = positive_float(self.h_max, name="h_max")
        if not estimated and self.h_max - self.h_min <= 1e-12 * self.h_max:
            # one width everywhere, by the builder's own bounds (a refinement with fine =
            # coarse, a uniform cellWidth file; never from the 0.25-degree estimate, which can
            # miss a small feature): the constant width's exact moments and icosahedral start (the density
            # path, 1 - 1e-15 here and there, gave 131 pentagons for 12 and cellQuality 0.16
            # for the 0.60 of --resolution)
            self.constant = True

    def __call__(self, lon, lat) -> np.ndarray:
        """Width (km) at longitudes/latitudes in degrees; validated finite and > 0."""
        lon = np.asarray(lon, dtype=float)
        lat = np.asarray(lat, dtype=float)
        if lon.shape != lat.shape:
            raise InputError(f"lon and lat must have the same shape, got {lon.shape} and {lat.shape}")
        h = real_array(self.func(lon, lat), name=f"the values of width function {self.name!r}"
                       ).astype(float, copy=False)
        if h.shape == () and lon.shape != ():
            h = np.full(lon.shape, float(h))
        if h.shape != lon.shape:
            raise InputError(f"width function {self.name!r} must return shape {lon.shape}, "
                             f"got {h.shape}")
        if not np.isfinite(h).all() or (h <= 0).any():
            raise InputError(f"width function {self.name!r} must return finite widths > 0 km")
        return h

    def at_points(self, points) -> np.ndarray:
        """Width (km) at Cartesian points ``(m, 3)`` (any radius)."""
        lon, lat = xyz_to_lonlat(np.asarray(points, dtype=float))
        return self(lon, lat)

    def density(self) -> CellWidthDensity:
        """The SCVT density ``ρ = (h_min / h)^4`` (maximum 1)."""
        if self.constant:
            return CellWidthDensity(float(self.h_min), h_min=float(self.h_min), name=self.name)
        dens = CellWidthDensity(self.func, h_min=float(self.h_min), name=self.name)
        if self.kernel is not None:
            from .width_kernels import fast_density

            dens.fast = fast_density(self.kernel, float(self.h_min), dens.evaluate)
        return dens

    def describe(self) -> dict:
        """JSON-friendly description: name, spec, h_min, h_max (km)."""
        return {"name": self.name, **self.spec, "h_min_km": self.h_min, "h_max_km": self.h_max}


# ---------------------------------------------------------------------------------- builders
def parse_length_km(text) -> float:
    """Parse a length such as ``"120km"``, ``"120 km"`` or ``"60000m"`` into km (> 0).

    A string needs its unit (``km`` or ``m``, any case): ``"480"`` is refused rather than
    guessed, since ``480m`` and ``480km`` differ by 10^6 cells.  A number is taken in km.
    """
    if isinstance(text, numbers.Real) and not isinstance(text, bool):
        return positive_float(text, name="resolution")
    if not isinstance(text, str):
        raise TypeError(f"resolution must be a number or a string like '120km', got "
                        f"{type(text).__name__}")
    m = re.fullmatch(r"\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(km|m)?\s*", text,
                     re.IGNORECASE)
    if not m:
        raise InputError(f"resolution must look like '120km', '120 km' or '60000m', got {text!r}")
    if m.group(2) is None:
        raise InputError(f"resolution needs a unit, km or m: '{m.group(1)}km' or "
                         f"'{m.group(1)}m', got {text!r}")
    value = float(m.group(1)) / (1000.0 if m.group(2).lower() == "m" else 1.0)
    if not value > 0:
        raise InputError(f"resolution must be > 0, got {text!r}")
    return positive_float(value, name="resolution")


def quasi_uniform(width_km: float) -> CellWidth:
    """Constant cell width ``width_km`` (km) everywhere."""
    w = positive_float(width_km, name="width_km")
    return CellWidth(lambda lon, lat: np.full(np.shape(lon), w), name=f"QU{w:g}km",
                     spec={"kind": "quasi-uniform", "width_km": w}, h_min=w, h_max=w,
                     constant=True)


def _check_lat(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
        raise InputError(f"{name} must be a finite number of degrees, got {value!r}")
    if not -90.0 <= float(value) <= 90.0:
        raise InputError(f"{name} must lie in [-90, 90] degrees, got {value}")
    return float(value)


def _check_lon(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
        raise InputError(f"{name} must be a finite number of degrees, got {value!r}")
    if not -360.0 <= float(value) <= 360.0:   # either convention, east or west
        raise InputError(f"{name} must lie in [-360, 360] degrees, got {value}")
    return float(value)


def _transition(fine: float, coarse: float, transition_km: float | None) -> float:
    if transition_km is None:
        # the profile's steepest slope is 2 (coarse - fine) / w; w = 10 (coarse - fine) keeps
        # the width gradient |dh/dx| <= 0.2
        return max(10.0 * (coarse - fine), coarse)
    return positive_float(transition_km, name="transition_km")


def _profile(s: np.ndarray, fine: float, coarse: float, w: float) -> np.ndarray:
    """Width at signed distance ``s`` (km, negative inside) from a refined region's boundary.

    ``fine + (coarse - fine) (1 + tanh(4 s / w - 2)) / 2``: within 1.8 % of the jump of
    ``fine`` on the boundary and of ``coarse`` at ``w`` beyond it.  (Compiled for the refined
    circle in :func:`sphcvt.grids.width_kernels.circle_density`, whose table spans the
    ``s`` in ``[-5 w, 6 w]`` where ``tanh`` is not ±1: keep the three together.)
    """
    return fine + (coarse - fine) * 0.5 * (1.0 + np.tanh(4.0 * s / w - 2.0))


def _great_circle_km(lon1, lat1, lon2, lat2, radius_km: float) -> np.ndarray:
    # the unchecked conversion: a density's hot path, its angles made by the package
    a = _lonlat_to_xyz(np.ravel(lon1), np.ravel(lat1))
    b = _lonlat_to_xyz(np.ravel(lon2), np.ravel(lat2))
    return (radius_km * great_circle_angle(a, b)).reshape(np.shape(lon1))


def refined_circle(lat: float, lon: float, radius_km: float, fine_km: float, coarse_km: float,
                   *, transition_km: float | None = None,
                   earth_radius_m: float = MPAS_EARTH_RADIUS) -> CellWidth:
    """Fine width inside a circle, ``tanh`` transition to a coarse background outside it.

    ``h = fine + (coarse - fine) (1 + tanh(4 s / w - 2)) / 2`` with ``s = d - radius_km``, ``d``
    the great-circle distance (km) to the centre on the sphere of ``earth_radius_m`` and
    ``w = transition_km``: the width is ``fine`` inside the circle (within 1.8 % of the jump on
    its edge) and rises to ``coarse`` (within 1.8 %) over ``transition_km`` beyond it.

    Parameters
    ----------
    lat, lon : float
        Centre of the refined region (degrees).
    radius_km : float
        Radius of the refined region (km).
    fine_km, coarse_km : float
        Widths (km) inside and far outside; ``fine_km <= coarse_km``.
    transition_km : float, optional
        Width of the transition zone (km); default ``max(10 (coarse - fine), coarse)``, which
        keeps the width gradient ``|dh/dx|`` below 0.2.
    earth_radius_m : float, optional
        Sphere radius (m) used for the distance.
    """
    lat = _check_lat(lat, "lat")
    lon = _check_lon(lon, "lon")
    r = positive_float(radius_km, name="radius_km")
    fine = positive_float(fine_km, name="fine_km")
    coarse = positive_float(coarse_km, name="coarse_km")
    if fine > coarse:
        raise InputError(f"fine_km ({fine}) must not exceed coarse_km ({coarse})")
    w = _transition(fine, coarse, transition_km)
    rkm = positive_float(earth_radius_m, name="earth_radius_m") / 1000.0
    if r >= np.pi * rkm:
        raise InputError(f"radius_km {r:g} covers the whole sphere (max {np.pi * rkm:.0f} km, "
                         "half its circumference): the grid would be uniform; ask for "
                         "--resolution instead")

    def width(lo, la):
        d = _great_circle_km(lo, la, np.full(np.shape(lo), lon), np.full(np.shape(lo), lat), rkm)
        return _profile(d - r, fine, coarse, w)

    spec = {"kind": "refined-circle", "lat": lat, "lon": lon, "radius_km": r,
            "fine_km": fine, "coarse_km": coarse, "transition_km": w}
    name = f"RRM{fine:g}to{coarse:g}km"
    # the minimum is at the centre, the maximum at the antipode
    h_min = float(width(np.array([lon]), np.array([lat]))[0])
    h_max = float(width(np.array([lon + 180.0]), np.array([-lat]))[0])
    centre = lonlat_to_xyz(np.array([lon]), np.array([lat]))[0]
    return CellWidth(width, name=name, spec=spec, h_min=h_min, h_max=h_max,
                     kernel=("circle", centre, r, fine, coarse, w, rkm))


def refined_box(lat_min: float, lat_max: float, lon_min: float, lon_max: float,
                fine_km: float, coarse_km: float, *, transition_km: float | None = None,
                earth_radius_m: float = MPAS_EARTH_RADIUS) -> CellWidth:
    """Fine width inside a lon/lat box, ``tanh`` transition to a coarse background.

    ``h = fine + (coarse - fine) (1 + tanh(4 s / w - 2)) / 2`` with ``s`` the signed distance
    (km) to the box boundary, negative inside, and ``w = transition_km`` (as
    :func:`refined_circle`: fine inside, coarse ``transition_km`` beyond the box).  Outside, ``s`` is the great-circle
    distance to the nearest lon/lat-clamped point of the box (exact across the latitude sides,
    a close upper bound across the meridian sides); inside, the distance to the nearest side
    measured along the parallel or the meridian.

    Parameters
    ----------
    lat_min, lat_max : float
        Latitude range (degrees), ``lat_min < lat_max``.
    lon_min, lon_max : float
        Longitude range (degrees), ``lon_min < lon_max <= lon_min + 360``; may cross the
        antimeridian (e.g. 150 to 240).
    fine_km, coarse_km : float
        Widths (km) inside and far outside.
    transition_km : float, optional
        Width of the tanh transition (km); default as in :func:`refined_circle`.
    earth_radius_m : float, optional
        Sphere radius (m) used for distances.
    """
    la0 = _check_lat(lat_min, "lat_min")
    la1 = _check_lat(lat_max, "lat_max")
    lo0 = _check_lon(lon_min, "lon_min")
    lo1 = _check_lon(lon_max, "lon_max")
    if not la0 < la1:
        raise InputError(f"lat_min ({la0}) must be < lat_max ({la1})")
    if not lo0 < lo1 <= lo0 + 360.0:
        raise InputError(f"need lon_min < lon_max <= lon_min + 360, got {lo0}, {lo1}")
    fine = positive_float(fine_km, name="fine_km")
    coarse = positive_float(coarse_km, name="coarse_km")
    if fine > coarse:
        raise InputError(f"fine_km ({fine}) must not exceed coarse_km ({coarse})")
    w = _transition(fine, coarse, transition_km)
    rkm = positive_float(earth_radius_m, name="earth_radius_m") / 1000.0
    centre = 0.5 * (lo0 + lo1)
    half = 0.5 * (lo1 - lo0)
    deg = np.pi / 180.0 * rkm

    def signed_distance(lo, la):
        dlon = (lo - centre + 180.0) % 360.0 - 180.0
        inside = (np.abs(dlon) <= half) & (la >= la0) & (la <= la1)
        lat_c = np.clip(la, la0, la1)
        lon_c = centre + np.clip(dlon, -half, half)
        outside = _great_circle_km(lo, la, lon_c, lat_c, rkm)
        to_lat = np.minimum(la - la0, la1 - la) * deg
        to_lon = (half - np.abs(dlon)) * deg * np.cos(np.radians(la))
        inner = np.minimum(to_lat, to_lon) if half < 180.0 else to_lat
        return np.where(inside, -inner, outside)

    def width(lo, la):
        return _profile(signed_distance(lo, la), fine, coarse, w)

    spec = {"kind": "refined-box", "lat_min": la0, "lat_max": la1, "lon_min": lo0,
            "lon_max": lo1, "fine_km": fine, "coarse_km": coarse, "transition_km": w}
    return CellWidth(width, name=f"RRMbox{fine:g}to{coarse:g}km", spec=spec)


def from_lonlat_grid(lon, lat, width_km, *, name: str = "lonlat-width") -> CellWidth:
    """Cell width (km) on a lon/lat tensor grid, interpolated bilinearly.

    Parameters
    ----------
    lon : (nlon,) array_like of float
        Increasing longitudes (degrees).  A last column repeating the first one 360 degrees on
        (the MPAS-Tools layout ``linspace(-180, 180, nlon)``) is dropped after checking that
        its widths agree.
    lat : (nlat,) array_like of float
        Latitudes (degrees), increasing or decreasing, within [-90, 90].
    width_km : (nlat, nlon) array_like of float
        Widths > 0 (km).
    name : str, optional
        Name in reports.
    """
    lon = np.asarray(lon, dtype=float)
    lat = np.asarray(lat, dtype=float)
    w = np.asarray(width_km, dtype=float)
    if lon.ndim != 1 or lat.ndim != 1:
        raise InputError(f"lon and lat must be 1-d, got shapes {lon.shape} and {lat.shape}")
    if w.shape != (len(lat), len(lon)):
        raise InputError(f"width_km must have shape (nlat, nlon) = {(len(lat), len(lon))}, "
                         f"got {w.shape}")
    if not np.isfinite(w).all() or (w <= 0).any():
        raise InputError("width_km must be finite and > 0 everywhere")
    d = np.diff(lat)
    if len(lat) >= 2 and not ((d > 0).all() or (d < 0).all()):
        raise InputError("lat must be strictly monotonic (increasing or decreasing), "
                         f"got {lat[:6].tolist()}{' ...' if len(lat) > 6 else ''}")
    if len(lat) >= 2 and lat[0] > lat[-1]:
        lat = lat[::-1]
        w = w[::-1]
    given_lon = lon    # for the coverage message: the range as the file gives it
    if len(lon) >= 3 and abs(lon[-1] - lon[0] - 360.0) <= 1e-9:
        if not np.allclose(w[:, -1], w[:, 0], rtol=1e-6):
            raise InputError("the last longitude repeats the first one (+360) but its widths "
                             "differ from the first column")
        lon = lon[:-1]
        w = w[:, :-1]
    # the coverage with the file's own range in the message (CellWidthDensity.from_grid makes
    # the same check of the grid without its periodic column), then the core checks
    require_whole_sphere(given_lon, lat, what="the cell-width grid")
    dens = CellWidthDensity.from_grid(lon, lat, w)
    glon, glat, gw = dens.grid
    spec = {"kind": "lonlat-grid", "nlon": int(len(glon)), "nlat": int(len(glat)),
            "checksum": float(np.round(gw.sum(), 6))}
    return CellWidth(lambda lo, la: interp_lonlat(glon, glat, gw, lo, la), name=name,
                     spec=spec, h_min=float(gw.min()), h_max=float(gw.max()),
                     kernel=("grid", glon, glat, gw))


def from_netcdf(path: str | os.PathLike, *, variable: str = "cellWidth", lon: str = "lon",
                lat: str = "lat") -> CellWidth:
    """Read a lon/lat tensor grid of cell widths (km) from a NetCDF file (netCDF4).

    Parameters
    ----------
    path : str or path
        The file, holding ``variable(lat, lon)`` (or ``(lon, lat)``) in km (``units`` "km" or
        "m"; none means km) and 1-d ``lon``, ``lat`` in degrees or radians (the MPAS-Tools
        names by default; the axes are read by :func:`sphcvt.grids.lonlat_netcdf.lonlat_axes`,
        as a lon/lat mask's are).
    variable, lon, lat : str, optional
        Variable names; ``lon``/``lat`` left at their defaults also find ``longitude``/
        ``latitude`` (and the other names of :data:`~sphcvt.grids.lonlat_netcdf.LON_NAMES`).
    """
    import netCDF4

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"cell-width file {path!r} does not exist")
    from .lonlat_netcdf import as_lat_lon, lonlat_axes, read_complete
    from .netcdf_guard import check_netcdf_sizes, probe_open

    probe_open(path, what="cell-width file")
    try:
        ds = netCDF4.Dataset(path, "r")
    # a corrupt header: OSError, RuntimeError, ValueError (undecodable names, bad types)
    except (OSError, RuntimeError, ValueError, KeyError, IndexError, OverflowError) as exc:
        raise InputError(f"cell-width file {path!r} is not a readable NetCDF file "
                         f"({getattr(exc, 'strerror', None) or exc})") from None
    with ds:
        # the MPAS-Tools names by default, else the CF ones (longitude, ...); the axes' units
        # and ranges checked as for a lon/lat mask
        lon_name, lat_name, glon, glat = lonlat_axes(
            ds, path, what="cell-width file", lon=None if lon == "lon" else lon,
            lat=None if lat == "lat" else lat)
        if variable not in ds.variables:
            raise InputError(f"cell-width file {path!r} has no variable {variable!r} "
                             f"(variables: {sorted(ds.variables)})")
        var = ds.variables[variable]
        if var.dtype.kind not in "iuf":
            raise InputError(f"cell-width file {path!r}: {variable} has type {var.dtype}, "
                             "expected numbers")
        check_netcdf_sizes(ds, path, (variable,))
        try:
            given_units = getattr(var, "units", None)
            units = str("km" if given_units is None else given_units).strip().lower()
        except (OSError, RuntimeError, ValueError, UnicodeDecodeError) as exc:
            raise InputError(f"cell-width file {path!r}: {variable}'s units cannot be read "
                             f"({exc}); corrupt") from None
        raw = read_complete(var, path=path, what="cell-width file", name=variable,
                            why="; a width is needed everywhere")
        data = as_lat_lon(ds, np.asarray(raw, dtype=float), var.dimensions,
                          lon_name, lat_name, path=path, what="cell-width file",
                          variable=variable)
    scale = {"km": 1.0, "kilometer": 1.0, "kilometre": 1.0, "kilometers": 1.0,
             "kilometres": 1.0, "m": 1e-3, "meter": 1e-3, "metre": 1e-3, "meters": 1e-3,
             "metres": 1e-3}.get(units)
    if scale is None:
        raise InputError(f"{variable} units must be km or m, got {units!r}")
    finite = data[np.isfinite(data)]
    if given_units is None and finite.size and float(finite.max()) > 20_000.0:
        raise InputError(f"cell-width file {path!r}: {variable} has no units and widths up to "
                         f"{float(finite.max()):.4g}, more than half the Earth's circumference "
                         "in km: if they are metres (as JIGSAW writes them), set its units "
                         "attribute to \"m\"")
    cw = from_lonlat_grid(glon, glat, data * scale, name=os.path.basename(path))
    cw.spec["path"] = os.path.abspath(path)
    return cw


# ---------------------------------------------------------------------------------- counts
def estimate_cell_count(width: CellWidth, *, radius: float = MPAS_EARTH_RADIUS,
                        samples: int | None = None) -> int:
    """Number of cells an SCVT with this width field has: ``∫ dA / ((√3/2) h²)``.

    The integral uses the equal-area Fibonacci points as a quadrature rule (equal weights).

    Parameters
    ----------
    width : CellWidth
        Target width (km).
    radius : float, optional
        Sphere radius (m).
    samples : int, optional
        Number of quadrature points; default ``max(200_000, 20 × (4πR² / min cell area))``
        capped at 4 million, so that the fine region is resolved.
    """
    if not isinstance(width, CellWidth):
        raise TypeError(f"width must be a CellWidth, got {type(width).__name__}")
    rkm = positive_float(radius, name="radius") / 1000.0
    total = 4.0 * np.pi * rkm * rkm
    if samples is not None:   # checked for a constant width too, which needs none
        samples = positive_int(samples, name="samples", minimum=100)
    if width.constant:
        return max(4, int(round(total / float(hexagon_area(width.h_min)))))
    if samples is None:
        n_fine = total / float(hexagon_area(width.h_min))
        samples = int(min(4_000_000, max(200_000, 0.02 * n_fine)))
    samples = positive_int(samples, name="samples", minimum=100)
    check_memory(24 * samples, name="samples",
                 what=f"{samples:,} quadrature points (an (n, 3) float64 array)")
    acc = 0.0
    chunk = 1 << 18
    pts = fibonacci(samples)
    for lo in range(0, samples, chunk):
        h = width.at_points(pts[lo:lo + chunk])
        acc += float(np.sum(1.0 / hexagon_area(h)))
    return max(4, int(round(acc * total / samples)))


def achieved_width_km(diagram) -> np.ndarray:
    """Achieved cell width per cell (km): the mean distance to the neighbouring generators.

    This is MPAS's ``gridSpacing`` (mean ``dcEdge`` over the cell's edges), from a
    :class:`sphcvt.sphere.voronoi.SphereVoronoi` whose radius is in metres.
    """
    dc = diagram.dual_edge_lengths() / 1000.0
    n = diagram.n_cells
    s = np.bincount(diagram.edge_cells[:, 0], weights=dc, minlength=n)
    s += np.bincount(diagram.edge_cells[:, 1], weights=dc, minlength=n)
    return s / diagram.cell_sizes


def resolution_report(diagram, width: CellWidth) -> dict:
    """Achieved cell width against the target, as a JSON-friendly dict.

    Parameters
    ----------
    diagram : SphereVoronoi
        The grid (radius in metres).
    width : CellWidth
        Target width (km).

    Returns
    -------
    dict
        ``n_cells``, ``n_cells_estimated`` (from the target), achieved width statistics (km),
        and the ratio achieved / target per cell: min, max, mean, std, 5 % and 95 % quantiles and
        the rms relative error.
    """
    if not isinstance(width, CellWidth):
        raise TypeError(f"width must be a CellWidth, got {type(width).__name__}")
    achieved = achieved_width_km(diagram)
    target = width.at_points(diagram.points)
    ratio = achieved / target
    q05, q50, q95 = np.quantile(ratio, [0.05, 0.5, 0.95])
    return {
        "target": width.describe(),
        "n_cells": int(diagram.n_cells),
        "n_cells_estimated": estimate_cell_count(width, radius=diagram.radius),
        "achieved_km": {"min": float(achieved.min()), "max": float(achieved.max()),
                        "mean": float(achieved.mean())},
        "ratio_achieved_to_target": {
            "min": float(ratio.min()), "max": float(ratio.max()), "mean": float(ratio.mean()),
            "std": float(ratio.std()), "q05": float(q05), "median": float(q50),
            "q95": float(q95),
        },
        "rms_relative_error": float(np.sqrt(np.mean((ratio - 1.0) ** 2))),
    }
