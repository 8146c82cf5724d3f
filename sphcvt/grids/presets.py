"""Named resolution functions of E3SM/MPAS meshes and the other width inputs MPAS users have.

Presets (:func:`preset`), from the published formulas of MPAS-Tools'
``mpas_tools.mesh.creation.mesh_definition_tools`` (E3SM's ocean and sea-ice meshes):

``QU<km>``          quasi-uniform, e.g. ``QU240``, ``QU120``, ``QU30``;
``EC<a>to<b>``      eddy-closure: ``max(a, b)`` km at mid-latitudes, ``min(a, b)`` at the equator
                    and ``7/6 min(a, b)`` at the poles (EC60to30: 60, 30 and 35 km), blended in
                    density ``(h_min/h)^4`` by ``tanh`` steps centred at 15 degrees (width 6)
                    and 73 degrees (width 9), switching at 40 degrees;
``RRS<a>to<b>``     Rossby-radius scaling: ``h = h_p / ((1 - γ) sin^4|φ| + γ)^(1/4)`` with
                    ``γ = (h_p / h_e)^4``, ``h_e = max(a, b)`` at the equator and
                    ``h_p = min(a, b)`` at the poles (RRS18to6);

and the width modifiers:

* :func:`coast_refined` -- ``--coast-refine FINE_KM,WIDTH_KM``: the width falls to ``FINE_KM``
  at the built-in coastline (:mod:`sphcvt.grids.land`), rising back to the base width over
  ``WIDTH_KM`` (the ``tanh`` profile of :func:`sphcvt.grids.resolution.refined_circle`),
  never above the base;
* :func:`region_width` -- fine inside any region of :mod:`sphcvt.grids.regions`, coarse away
  from it (for :func:`sphcvt.grids.region.regional_scvt`);
* :func:`from_function` -- ``--cell-width module:function``: ``function(lon, lat) -> km``
  (degrees, vectorised), or MPAS-Tools' ``cellWidthVsLatLon()`` returning
  ``(cellWidth, lon, lat)``;
* :func:`width_from_spec` -- the ``--cell-width`` argument: a NetCDF file (MPAS-Tools'
  ``cellWidth(lat, lon)``, as :func:`sphcvt.grids.resolution.from_netcdf` reads it) or
  ``module:function``.

Fields that are expensive to evaluate (distance to a coastline or a polygon) are tabulated
once on a lon/lat grid fine enough for the refinement and interpolated bilinearly.
"""

from __future__ import annotations

import inspect
import os
import re

import numpy as np

from .._validate import positive_float
from ..errors import InputError
from .resolution import (CellWidth, _profile, _transition, from_lonlat_grid, from_netcdf,
                         quasi_uniform, refined_circle)

__all__ = ["preset", "PRESET_PATTERN", "ec_width_km", "rrs_width_km", "coast_refined",
           "region_width", "from_function", "width_from_spec", "tabulate"]

PRESET_PATTERN = re.compile(r"^(QU|EC|RRS)(\d+(?:\.\d+)?)(?:to(\d+(?:\.\d+)?))?(?:km)?$",
                            re.IGNORECASE)


#: the latitude (degrees) where the EC width switches from its equatorial to its polar step
#: (a jump of ~0.1 % in density there)
EC_LAT_SWITCH = 40.0


def ec_width_km(lat, *, eq: float = 30.0, mid: float = 60.0, pole: float = 35.0,
                lat_eq: float = 15.0, lat_pole: float = 73.0, lat_switch: float = EC_LAT_SWITCH,
                width_eq: float = 6.0, width_pole: float = 9.0) -> np.ndarray:
    """The eddy-closure width (km) at latitudes ``lat`` (degrees); E3SM's EC60to30 by default."""
    lat = np.abs(np.asarray(lat, dtype=float))
    h0 = min(eq, mid, pole)
    d_eq, d_mid, d_pole = (h0 / eq) ** 4, (h0 / mid) ** 4, (h0 / pole) ** 4
    eq_to_mid = (d_eq - d_mid) * (1.0 + np.tanh((lat_eq - lat) / width_eq)) / 2.0 + d_mid
    mid_to_pole = (d_mid - d_pole) * (1.0 + np.tanh((lat_pole - lat) / width_pole)) / 2.0 + d_pole
    dens = np.where(lat < lat_switch, eq_to_mid, mid_to_pole)
    return h0 / dens**0.25


def rrs_width_km(lat, *, eq: float = 18.0, pole: float = 6.0) -> np.ndarray:
    """The Rossby-radius-scaling width (km) at latitudes ``lat`` (degrees); RRS18to6 default."""
    gamma = (pole / eq) ** 4
    s = np.sin(np.radians(np.abs(np.asarray(lat, dtype=float))))
    return pole / ((1.0 - gamma) * s**4 + gamma) ** 0.25


def preset(name: str) -> CellWidth:
    """The width of a named preset: ``QU<km>``, ``EC<a>to<b>``, ``RRS<a>to<b>`` (module
    docstring); ``km`` may follow, case is ignored."""
    if not isinstance(name, str):
        raise TypeError(f"preset must be a string, got {type(name).__name__}")
    m = PRESET_PATTERN.match(name.strip())
    if not m:
        raise InputError(f"preset must look like QU120, EC60to30 or RRS18to6, got {name!r}")
    kind = m.group(1).upper()
    a = float(m.group(2))
    b = None if m.group(3) is None else float(m.group(3))
    if kind == "QU":
        if b is not None:
            raise InputError(f"a QU preset has one width (e.g. QU120), got {name!r}")
        return quasi_uniform(positive_float(a, name="preset width"))
    if b is None:
        raise InputError(f"an {kind} preset needs two widths, e.g. {kind}60to30, got {name!r}")
    lo, hi = sorted((positive_float(a, name="preset width"), positive_float(b, name="preset width")))
    label = f"{kind}{m.group(2)}to{m.group(3)}"
    if kind == "EC":
        pole = lo * 35.0 / 30.0
        if lo == hi:
            return quasi_uniform(lo)
        func = lambda lon, lat: ec_width_km(lat, eq=lo, mid=hi, pole=pole)  # noqa: E731
        spec = {"kind": "EC", "eq_km": lo, "midlat_km": hi, "pole_km": pole}
        # a width of latitude only, with its switch at 40 degrees (a jump of 0.1 %):
        # tabulated per hemisphere (sphcvt.grids.width_kernels.zonal_table)
        return CellWidth(func, name=label, spec=spec, h_min=lo,
                         h_max=float(np.max(ec_width_km(np.linspace(-90, 90, 3601), eq=lo,
                                                        mid=hi, pole=pole))),
                         kernel=("zonal", (EC_LAT_SWITCH,)))
    if lo == hi:
        return quasi_uniform(lo)
    func = lambda lon, lat: rrs_width_km(lat, eq=hi, pole=lo)  # noqa: E731
    return CellWidth(func, name=label, spec={"kind": "RRS", "eq_km": hi, "pole_km": lo},
                     h_min=lo, h_max=hi, kernel=("zonal", ()))


def tabulate(func, *, step_deg: float, name: str, spec: dict) -> CellWidth:
    """A width ``func(lon, lat) -> km`` tabulated on a global lon/lat grid of ``step_deg``
    (cell centres) and interpolated bilinearly."""
    step = float(step_deg)
    nlon = int(np.ceil(360.0 / step))
    nlat = int(np.ceil(180.0 / step))
    lon = -180.0 + (np.arange(nlon) + 0.5) * 360.0 / nlon
    lat = -90.0 + (np.arange(nlat) + 0.5) * 180.0 / nlat
    lat = np.concatenate([[-90.0], lat, [90.0]])
    glon, glat = np.meshgrid(lon, lat)
    h = np.asarray(func(glon.ravel(), glat.ravel()), dtype=float).reshape(glon.shape)
    cw = from_lonlat_grid(lon, lat, h, name=name)
    cw.spec = {**spec, "tabulated_step_deg": step, "checksum": float(np.round(h.sum(), 6))}
    return cw


def _table_step(fine_km: float) -> float:
    """Grid step (degrees) of a tabulated refinement: a third of the fine width, within
    [1/12, 1/2] degree."""
    return float(np.clip(fine_km / 3.0 / 111.2, 1.0 / 12.0, 0.5))


def coast_refined(base: CellWidth, fine_km: float, width_km: float) -> CellWidth:
    """``base`` refined to ``fine_km`` at the built-in coastline over ``width_km`` (module
    docstring)."""
    from .land import distance_to_coast_km

    fine = positive_float(fine_km, name="--coast-refine FINE_KM")
    w = positive_float(width_km, name="--coast-refine WIDTH_KM")
    if not isinstance(base, CellWidth):
        raise TypeError(f"base must be a CellWidth, got {type(base).__name__}")
    if fine >= float(base.h_max):
        raise InputError(f"--coast-refine FINE_KM ({fine}) must be below the base width "
                         f"(at most {base.h_max:g} km)")

    def func(lon, lat):
        b = base(lon, lat)
        d = distance_to_coast_km(lon, lat)
        return np.minimum(b, _profile(d, np.minimum(fine, b), b, w))

    return tabulate(func, step_deg=_table_step(fine), name=f"{base.name}+coast{fine:g}km",
                    spec={"kind": "coast-refined", "base": base.describe(), "fine_km": fine,
                          "width_km": w})


def region_width(region, fine_km: float, coarse_km: float, *,
                 transition_km: float | None = None) -> CellWidth:
    """Fine inside ``region`` (:mod:`sphcvt.grids.regions`), coarse outside, with the ``tanh``
    profile over ``transition_km`` (default as :func:`~.resolution.refined_circle`)."""
    from scipy.spatial import cKDTree

    from ..density import lonlat_to_xyz
    from ..sphere.voronoi import chord_angle
    from .regions import EARTH_KM, Circle

    fine = positive_float(fine_km, name="fine_km")
    coarse = positive_float(coarse_km, name="coarse_km")
    if fine > coarse:
        raise InputError(f"fine_km ({fine}) must not exceed coarse_km ({coarse})")
    if isinstance(region, Circle):
        return refined_circle(region.lat, region.lon, region.radius_km, fine, coarse,
                              transition_km=transition_km)
    w = _transition(fine, coarse, transition_km)
    step = _table_step(fine)
    pts = region.boundary_points(np.radians(step) / 2.0)
    tree = cKDTree(pts)

    def func(lon, lat):
        xyz = lonlat_to_xyz(lon, lat)
        chord, _ = tree.query(xyz)
        d = EARTH_KM * chord_angle(chord)
        s = np.where(region.contains(xyz), -d, d)
        return _profile(s, fine, coarse, w)

    return tabulate(func, step_deg=step, name=f"region{fine:g}to{coarse:g}km",
                    spec={"kind": "region", "region": region.describe(), "fine_km": fine,
                          "coarse_km": coarse, "transition_km": w})


def from_function(spec: str) -> CellWidth:
    """A width from a Python function named ``module:function`` (module docstring)."""
    from ..density import user_attribute

    fn = user_attribute(spec, name="--cell-width")
    if not callable(fn):
        raise InputError(f"--cell-width {spec!r}: {spec.rpartition(':')[2]!r} is not callable")
    try:
        nparams = len([p for p in inspect.signature(fn).parameters.values()
                       if p.default is inspect.Parameter.empty
                       and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)])
    except (TypeError, ValueError):
        nparams = 2
    if nparams == 0:  # MPAS-Tools' cellWidthVsLatLon(): (cellWidth, lon, lat)
        try:
            out = fn()
        except Exception as exc:  # noqa: BLE001 - the user's code
            raise InputError(f"--cell-width {spec!r} raised {type(exc).__name__}: {exc}") \
                from None
        if not (isinstance(out, tuple) and len(out) == 3):
            raise InputError(f"--cell-width: {spec}() must return (cellWidth, lon, lat)")
        cw, lon, lat = out
        try:
            return from_lonlat_grid(lon, lat, cw, name=spec)
        except InputError as exc:   # the grid's own message, with the flag that gave it
            raise InputError(f"--cell-width {spec!r}: {exc}") from None
    def width(lon, lat):
        try:
            return fn(lon, lat)
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - the user's code
            raise InputError(f"--cell-width {spec!r} raised {type(exc).__name__}: {exc}") \
                from None

    return CellWidth(width, name=spec, spec={"kind": "function", "function": spec})


def width_from_spec(text: str) -> CellWidth:
    """The ``--cell-width`` argument: a NetCDF ``cellWidth(lat, lon)`` file or
    ``module:function``."""
    if not isinstance(text, str):
        raise TypeError(f"--cell-width must be a string, got {type(text).__name__}")
    if text.lower().endswith((".nc", ".nc4", ".cdf")) or os.path.exists(text):
        return from_netcdf(text)
    if ":" in text:
        return from_function(text)
    raise InputError(f"--cell-width must be a NetCDF file or 'module:function', got {text!r}")

