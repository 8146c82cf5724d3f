"""Density functions on a surface embedded in R^3.

A density is any object with ``__call__(x) -> (m,)`` for ``x`` an ``(m, 3)`` (or, on planar surfaces,
``(m, 2)``) float array of points
on the surface.  :func:`as_density` turns numbers, names, callables and grids into
:class:`Density` objects, which validate what the function returns (finite, non-negative, right
shape) so that a bad density fails loudly instead of giving a wrong CVT.

Built-ins (the densities of Du, Gunzburger & Ju 2003, Table 4.1): ``"const"`` (ρ = 1),
``"exp6z2"`` (ρ = exp(-6 z^2)), ``"exp3pole"`` (ρ = exp(-3 (1 - z)^2)).  They are functions of
the direction ``x / |x|`` (its z is ``z / |x|``) on every surface, so that they mean the same on a
sphere of any radius; on another surface that is not the point's own z (at (1, 0, 0.3)
exp6z2 is 0.609, not exp(-6 · 0.09) = 0.583).
Figures 4.2 and 4.3 add ``"exp20x2"`` (ρ = exp(-20 x^2), the developable surface) and
``"exp5y"`` (ρ = exp(-5 |y|), the torus), evaluated at the points as they are.

User code is named ``"module:function"`` (or ``"path/to/file.py:function"``): the module is
imported and its attribute, a :class:`Density` or a vectorised callable, is the density.
Strings are never evaluated as expressions.
"""

from __future__ import annotations

import numbers
from typing import Callable

import numpy as np

from ._validate import as_points, positive_float, real_array, sphere_radius
from .errors import DensityError, InputError, ZeroDensityError

__all__ = [
    "Density",
    "ConstantDensity",
    "FunctionDensity",
    "LonLatGridDensity",
    "CellWidthDensity",
    "as_density",
    "BUILTIN_DENSITIES",
    "density_from_code",
    "xyz_to_lonlat",
    "lonlat_to_xyz",
]


#: how far beyond +-90 degrees :func:`lonlat_to_xyz` takes a latitude (stored angles'
#: rounding: a float32 pi/2 is 90.0000025 degrees); farther is an error, not a wrap-around
LAT_SLACK_DEG = 1e-3


def xyz_to_lonlat(x) -> tuple[np.ndarray, np.ndarray]:
    """Longitude and latitude (degrees) of points ``x`` of shape ``(m, 3)`` (any radius).

    Parameters
    ----------
    x : (m, 3) array_like of float
        Cartesian points (finite).

    Returns
    -------
    lon, lat : (m,) ndarray of float64
        Longitude in [-180, 180], latitude in [-90, 90].

    Raises
    ------
    TypeError
        If ``x`` is not a real numeric array.
    InputError
        If ``x`` is not ``(m, 3)`` or contains NaN or inf.
    """
    return _xyz_to_lonlat(as_points(x, name="x", dim=3, min_count=0))


def _xyz_to_lonlat(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`xyz_to_lonlat` of points already validated ``(m, 3)`` float64."""
    lon = np.degrees(np.arctan2(x[:, 1], x[:, 0]))
    lat = np.degrees(np.arctan2(x[:, 2], np.hypot(x[:, 0], x[:, 1])))
    return lon, lat


def lonlat_to_xyz(lon, lat, *, radius: float = 1.0) -> np.ndarray:
    """Cartesian points of longitudes/latitudes in degrees on a sphere of ``radius``.

    Parameters
    ----------
    lon, lat : array_like of float
        Degrees (not radians: convert with ``numpy.degrees``), finite; the same shape, or
        shapes that broadcast together (one latitude for many longitudes).  Latitudes lie in
        [-90, 90] (up to :data:`LAT_SLACK_DEG` beyond, a stored angle's rounding).
    radius : float, optional
        Sphere radius (a finite number > 0).

    Returns
    -------
    (..., 3) ndarray of float64
        The broadcast shape of ``lon`` and ``lat``, then x, y, z.

    Raises
    ------
    TypeError
        A non-numeric or complex ``lon``/``lat``, a ``radius`` that is not a number.
    InputError
        NaN or inf, a latitude beyond +-90 degrees, shapes that do not broadcast, a radius
        that is not a finite number > 0.
    """
    radius = sphere_radius(radius)
    lon = real_array(lon, name="lon").astype(float, copy=False)
    lat = real_array(lat, name="lat").astype(float, copy=False)
    try:
        lon, lat = np.broadcast_arrays(lon, lat)
    except ValueError:
        raise InputError(f"lon and lat must have the same shape (or shapes that broadcast "
                         f"together), got {lon.shape} and {lat.shape}") from None
    for arr, name in ((lon, "lon"), (lat, "lat")):
        bad = ~np.isfinite(arr)
        if bad.any():
            raise InputError(f"{name} contains NaN or inf ({int(bad.sum())} of {arr.size} "
                             f"values, the first at index {np.argwhere(bad)[0].tolist()})")
    if lat.size and float(np.max(np.abs(lat))) > 90.0 + LAT_SLACK_DEG:
        worst = float(lat.flat[np.argmax(np.abs(lat))])
        raise InputError(f"lat must lie within [-90, 90] degrees, got {worst:g}")
    return _lonlat_to_xyz(lon, lat, radius)


def _lonlat_to_xyz(lon, lat, radius: float = 1.0) -> np.ndarray:
    """:func:`lonlat_to_xyz` unchecked (degrees of equal shapes; the package's own callers
    whose angles are valid by construction)."""
    lon = np.radians(np.asarray(lon, dtype=float))
    lat = np.radians(np.asarray(lat, dtype=float))
    c = np.cos(lat)
    return radius * np.stack([c * np.cos(lon), c * np.sin(lon), np.sin(lat)], axis=-1)


def _lonlat_of(x: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Longitudes and latitudes of a density's validated points ``x``: a density given on
    the sphere's longitudes and latitudes refuses the planar ``(m, 2)`` points that
    :meth:`Density.__call__` admits."""
    if x.shape[1] != 3:
        raise InputError(f"density {name!r} is given on longitudes and latitudes: x must be "
                         f"points on a sphere, shape (m, 3), got {x.shape}")
    return _xyz_to_lonlat(x)


def _call_user(func, args: tuple, what: str):
    """``func(*args)``; an exception in the user's function becomes a
    :class:`~sphcvt.errors.DensityError` naming ``what`` (the original is chained).  The one
    wrapper of user density and width functions."""
    try:
        return func(*args)
    except (InputError, MemoryError):
        raise
    except Exception as exc:
        from .errors import caused_by_interrupt

        if caused_by_interrupt(exc):   # a Ctrl-C inside compiled code: not the density's
            raise
        raise DensityError(f"{what} raised {type(exc).__name__}: {exc}") from exc


class Density:
    """Base class: a non-negative function on the surface.

    Subclasses implement :meth:`evaluate`; ``__call__`` validates the input points and the output.

    Attributes
    ----------
    is_constant : bool
        True when the density is the same everywhere; moments then use closed forms.
    name : str
        Short name used in reports.
    """

    is_constant: bool = False
    name: str = "density"

    def evaluate(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, x) -> np.ndarray:
        x = as_points(x, name="x", dim=(1, 2, 3))
        values = np.asarray(self.evaluate(x))
        return _check_values(values, len(x), self.name)

    def constant_value(self, point) -> float:
        """The one value of a constant density (:attr:`is_constant`), the closed-form
        moments' factor.

        Parameters
        ----------
        point : (d,) or (1, d) float
            A point of the surface (its coordinates, d = 1, 2 or 3), where the value is taken
            and checked as :meth:`__call__` checks values (finite, >= 0).

        Returns
        -------
        float

        Raises
        ------
        ValueError
            The density is not constant.
        DensityError
            Its value is not a finite number >= 0.
        """
        if not self.is_constant:
            raise ValueError(f"density {self.name!r} is not constant")
        return float(self(np.asarray(point, dtype=float).reshape(1, -1))[0])

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


def _real(values, name: str) -> np.ndarray:
    """``values`` as an array of real numbers (any shape), else a DensityError: complex
    before a scalar is cast (numpy would drop its imaginary part), strings and objects
    before numpy's own "could not convert" reaches the user."""
    values = np.asarray(values)
    if np.iscomplexobj(values) or not np.issubdtype(values.dtype, np.number):
        raise DensityError(f"density {name!r} must return real numbers, got {values.dtype}")
    return values


def _check_values(values: np.ndarray, m: int, name: str) -> np.ndarray:
    values = _real(values, name)
    if values.shape == () and m >= 0:   # one value for every point (a constant)
        values = np.full(m, float(values))
    if values.shape != (m,):
        raise DensityError(
            f"density {name!r} must return shape ({m},) for {m} points, got {values.shape}"
        )
    values = values.astype(np.float64, copy=False)
    if not np.isfinite(values).all():
        raise DensityError(f"density {name!r} returned NaN or inf")
    if (values < 0).any():
        raise DensityError(
            f"density {name!r} returned negative values (min {values.min():.3g}); a density "
            "must be >= 0"
        )
    return values


class ConstantDensity(Density):
    """ρ = value everywhere (value > 0)."""

    is_constant = True

    def __init__(self, value: float = 1.0) -> None:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(f"density value must be a real number, got {type(value).__name__}")
        if not np.isfinite(value) or value <= 0:
            raise DensityError(f"constant density must be finite and > 0, got {value}")
        self.value = float(value)
        self.name = "const" if self.value == 1.0 else f"const({self.value:g})"

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        return np.full(len(x), self.value)


class FunctionDensity(Density):
    """A density from a vectorised callable ``f((m, 3)) -> (m,)``.

    Parameters
    ----------
    func : callable
        Vectorised over rows.  Scalars are broadcast.
    name : str, optional
        Name in reports.
    maximum : float, optional
        An upper bound of ``func`` on the surface, if known (used by rejection sampling): a
        finite number > 0.

    Raises
    ------
    TypeError
        If ``func`` is not callable or ``maximum`` is not a number.
    InputError
        If ``maximum`` is not a finite number > 0.
    """

    def __init__(self, func: Callable[[np.ndarray], np.ndarray], *, name: str | None = None,
                 maximum: float | None = None) -> None:
        if not callable(func):
            raise TypeError(f"density must be callable, got {type(func).__name__}")
        self.func = func
        self.name = name or getattr(func, "__name__", "function")
        self.maximum = None if maximum is None else positive_float(maximum, name="maximum")

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        """``func(x)``; an exception in the user's function becomes a
        :class:`~sphcvt.errors.DensityError` naming the density (the original is chained)."""
        return _real(_call_user(self.func, (x,), f"density {self.name!r}"), self.name)


def _unit_z(x: np.ndarray) -> np.ndarray:
    """``z / |x|`` (the sphere densities' variable, any radius); 0 at the origin, which other
    surfaces can contain (the developable patch does; found by the long property profile).
    Planar points (m, 2) have no z: refused (an IndexError had come out)."""
    if x.shape[1] != 3:
        raise InputError("the sphere's densities exp6z2 and exp3pole are functions of z / |x| "
                         f"and need points in 3-D, shape (m, 3), got {x.shape}: on a planar "
                         "surface use exp20x2, exp5y or a function of x and y")
    from ._vectors import row_norms

    norm = row_norms(x)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norm > 0, x[:, 2] / np.where(norm > 0, norm, 1.0), 0.0)


def _exp6z2(x: np.ndarray) -> np.ndarray:
    return np.exp(-6.0 * _unit_z(x) ** 2)


def _exp3pole(x: np.ndarray) -> np.ndarray:
    return np.exp(-3.0 * (1.0 - _unit_z(x)) ** 2)


def _exp20x2(x: np.ndarray) -> np.ndarray:
    return np.exp(-20.0 * x[:, 0] ** 2)


def _exp5y(x: np.ndarray) -> np.ndarray:
    return np.exp(-5.0 * np.abs(x[:, 1]))


BUILTIN_DENSITIES: dict[str, Callable[[], Density]] = {
    "const": ConstantDensity,
    "exp6z2": lambda: FunctionDensity(_exp6z2, name="exp6z2", maximum=1.0),
    "exp3pole": lambda: FunctionDensity(_exp3pole, name="exp3pole", maximum=1.0),
    "exp20x2": lambda: FunctionDensity(_exp20x2, name="exp20x2", maximum=1.0),
    "exp5y": lambda: FunctionDensity(_exp5y, name="exp5y", maximum=1.0),
}


def user_attribute(spec: str, *, name: str, what: str = "function"):
    """The attribute named by ``"module:function"`` or ``"path/to/file.py:function"``: the
    module is imported (a ``.py`` path is loaded from that file; a module name is looked up
    on ``sys.path`` and then in the current directory).  The one loader of user code
    (densities, cell widths).

    Raises
    ------
    InputError
        Naming ``name`` (the argument or flag): a malformed name, a missing file or module, an
        import that fails, or no such attribute.
    """
    import importlib
    import importlib.util
    import os
    import sys

    module, sep, attr = spec.rpartition(":") if isinstance(spec, str) else ("", "", "")
    if not sep or not module or not attr.isidentifier():
        raise InputError(f"{name} {spec!r}: user code is named 'module:{what}' or "
                         f"'file.py:{what}'")
    try:
        if module.endswith(".py"):
            if not os.path.isfile(module):
                raise InputError(f"{name} {spec!r}: file {module!r} does not exist")
            key = "_sphcvt_user_" + os.path.splitext(os.path.basename(module))[0]
            loader = importlib.util.spec_from_file_location(key, module)
            mod = importlib.util.module_from_spec(loader)
            loader.loader.exec_module(mod)
        else:
            try:
                mod = importlib.import_module(module)
            except ModuleNotFoundError:
                if os.getcwd() in sys.path:
                    raise
                sys.path.insert(0, os.getcwd())
                try:
                    mod = importlib.import_module(module)
                finally:
                    sys.path.remove(os.getcwd())
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{name} {spec!r}: cannot import {module!r}: "
                         f"{type(exc).__name__}: {exc}") from None
    obj = getattr(mod, attr, None)
    if obj is None:
        raise InputError(f"{name} {spec!r}: {module!r} has no attribute {attr!r}")
    return obj


def density_from_code(spec: str, *, name: str = "density") -> Density:
    """The density named ``"module:function"`` or ``"path/to/file.py:function"``
    (:func:`user_attribute`): a :class:`Density` instance as it is, any other callable
    wrapped in :class:`FunctionDensity` (its ``maximum`` attribute, if any, is the declared
    bound)."""
    obj = user_attribute(spec, name=name)
    if isinstance(obj, Density):
        return obj
    if not callable(obj):
        raise InputError(f"{name} {spec!r}: {spec.rpartition(':')[2]!r} is not callable")
    return FunctionDensity(obj, name=spec, maximum=getattr(obj, "maximum", None))


class LonLatGridDensity(Density):
    """A density given on a lon/lat tensor grid, interpolated bilinearly.

    Parameters
    ----------
    lon : (nlon,) array_like of float
        Strictly increasing longitudes in degrees spanning less than 360; the grid is treated
        as periodic in longitude.
    lat : (nlat,) array_like of float
        Strictly increasing latitudes in degrees within [-90, 90]; values beyond the first and
        last latitude are held constant.
    values : (nlat, nlon) array_like of float
        Non-negative density values.
    name : str, optional
        Name in reports.
    """

    def __init__(self, lon, lat, values, *, name: str = "lonlat-grid") -> None:
        self.lon, self.lat, self.values = _check_grid(lon, lat, values, what="values",
                                                      grid="the lon/lat density grid")
        if (self.values < 0).any():
            raise DensityError("values of a lon/lat density must be >= 0")
        if not (self.values > 0).any():
            raise DensityError("values of a lon/lat density are all zero")
        self.name = name
        self.maximum = float(self.values.max())

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        lon, lat = _lonlat_of(x, self.name)
        return interp_lonlat(self.lon, self.lat, self.values, lon, lat)


def _check_grid(lon, lat, values, *, what: str, grid: str):
    """The checks of a lon/lat tensor grid (degrees) of ``values`` (named ``what``), its
    coverage of the whole sphere included (:func:`require_whole_sphere`, naming ``grid``)."""
    lon = real_array(lon, name="lon").astype(float)
    lat = real_array(lat, name="lat").astype(float)
    vals = real_array(values, name=what).astype(float)
    if lon.ndim != 1 or len(lon) < 2 or not (np.diff(lon) > 0).all():
        raise InputError("lon must be a strictly increasing 1-d array of at least 2 values")
    if lon[-1] - lon[0] >= 360.0 + 1e-9:
        raise InputError("lon must span less than 360 degrees (the grid is periodic)")
    if lat.ndim != 1 or len(lat) < 2 or not (np.diff(lat) > 0).all():
        raise InputError("lat must be a strictly increasing 1-d array of at least 2 values")
    if lat[0] < -90 - 1e-9 or lat[-1] > 90 + 1e-9:
        raise InputError("lat must lie within [-90, 90] degrees")
    if vals.shape != (len(lat), len(lon)):
        raise InputError(f"{what} must have shape (nlat, nlon) = {(len(lat), len(lon))}, "
                         f"got {vals.shape}")
    if not np.isfinite(vals).all():
        raise InputError(f"{what} contain NaN or inf")
    require_whole_sphere(lon, lat, what=grid)
    return lon, lat, vals


def require_whole_sphere(lon, lat, *, what: str) -> None:
    """Refuse a lon/lat grid (degrees) that does not cover the sphere: one gap between
    longitudes (taken modulo 360, around the circle) wider than twice every other, or a pole
    farther from the last latitude than its largest step.  :func:`interp_lonlat` would
    fill the gap linearly across the seam and hold the last latitude to the pole -- a regional
    file's widths stretched over the globe.

    Raises
    ------
    InputError
        Naming ``what`` and the grid's extent.
    """
    lo = np.unique(np.mod(np.asarray(lon, dtype=float), 360.0))
    la = np.sort(np.asarray(lat, dtype=float))
    if len(lo) < 2 or len(la) < 2:
        raise InputError(f"{what} needs at least 2 longitudes and 2 latitudes")
    gaps = np.sort(np.append(np.diff(lo), lo[0] + 360.0 - lo[-1]))  # around the circle
    dlat = float(np.diff(la).max())
    south, north = la[0] + 90.0, 90.0 - la[-1]
    if gaps[-1] > 2.0 * gaps[-2] + 1e-9 or max(south, north) > dlat + 1e-9:
        radians = (float(np.max(np.abs(lon))) <= 2 * np.pi + 1e-9
                   and float(np.max(np.abs(la))) <= np.pi / 2 + 1e-9)
        hint = (" (these values look like radians: the file's lon/lat need units "
                "\"radians\", or degrees)" if radians else "")
        raise InputError(f"{what}{hint} covers longitudes {float(np.min(lon)):g}..{float(np.max(lon)):g} "
                         f"and latitudes {float(la[0]):g}..{float(la[-1]):g} degrees: it must "
                         "cover the whole sphere (a global lon/lat grid spans -180..180 and "
                         "-90..90, as MPAS-Tools' cellWidthVsLatLon); a regional grid would be "
                         "stretched over the rest of the globe")


def interp_lonlat(glon, glat, gvals, lon, lat) -> np.ndarray:
    """Bilinear interpolation on a lon-periodic, lat-clamped tensor grid (degrees)."""
    # periodic in longitude: append the first column shifted by 360
    lon_ext = np.concatenate([glon, [glon[0] + 360.0]])
    val_ext = np.concatenate([gvals, gvals[:, :1]], axis=1)
    lq = (np.asarray(lon) - glon[0]) % 360.0 + glon[0]
    i = np.clip(np.searchsorted(lon_ext, lq, side="right") - 1, 0, len(lon_ext) - 2)
    fx = (lq - lon_ext[i]) / (lon_ext[i + 1] - lon_ext[i])
    fx = np.clip(fx, 0.0, 1.0)  # points in a gap > last lon: linear across the seam
    latq = np.clip(np.asarray(lat), glat[0], glat[-1])
    j = np.clip(np.searchsorted(glat, latq, side="right") - 1, 0, len(glat) - 2)
    fy = (latq - glat[j]) / (glat[j + 1] - glat[j])
    v00 = val_ext[j, i]
    v01 = val_ext[j, i + 1]
    v10 = val_ext[j + 1, i]
    v11 = val_ext[j + 1, i + 1]
    return (1 - fy) * ((1 - fx) * v00 + fx * v01) + fy * ((1 - fx) * v10 + fx * v11)


class CellWidthDensity(Density):
    """Density from a target cell width: ρ = (h_min / h)^4, as MPAS mesh generation does.

    Parameters
    ----------
    width : callable or float
        Cell width in km, either a callable ``width(lon_deg, lat_deg) -> km`` (vectorised) or a
        constant.  Use :meth:`from_grid` for a lon/lat tensor grid.
    h_min : float, optional
        The reference (smallest) width in km; by default the minimum of the width field,
        estimated on a 0.5-degree grid at construction.  A given one must not exceed the
        widths on a 2-degree grid (checked): ρ's declared ``maximum`` 1 would be wrong.
    name : str, optional
        Name in reports.

    Raises
    ------
    TypeError
        A width that is neither callable nor a number, or a width function returning values
        that are not real numbers.
    InputError
        A width or ``h_min`` that is not > 0, or ``h_min`` above the smallest width.
    DensityError
        A width function that raises (the original chained).
    """

    def __init__(self, width, *, h_min: float | None = None, name: str = "cell-width") -> None:
        if isinstance(width, numbers.Real) and not isinstance(width, bool):
            w = float(width)
            if not np.isfinite(w) or w <= 0:
                raise InputError(f"width must be > 0 km, got {width}")
            self.width = lambda lon, lat, w=w: np.full(np.shape(lon), w)
            self.is_constant = True
        elif callable(width):
            self.width = width
        else:
            raise TypeError(f"width must be a callable or a number (km), got {type(width).__name__}")
        self.name = name
        given = h_min is not None
        if not given:
            glon, glat = np.meshgrid(np.arange(-180, 180, 0.5), np.arange(-90, 90.01, 0.5))
            h_min = float(np.min(self.width_km(glon.ravel(), glat.ravel())))
        elif isinstance(h_min, bool) or not isinstance(h_min, numbers.Real):
            raise TypeError(f"h_min must be a number (km), got {type(h_min).__name__}")
        if not np.isfinite(h_min) or h_min <= 0:
            raise InputError(f"h_min must be > 0 km, got {h_min}")
        self.h_min = float(h_min)
        if given:
            self._check_h_min()
        self.maximum = 1.0

    def _check_h_min(self) -> None:
        """Refuse an ``h_min`` above the width somewhere on a 2-degree grid (a subset of the
        0.25-degree grid that :class:`sphcvt.grids.CellWidth` estimates its ``h_min`` on):
        ρ = (h_min / h)^4 would exceed the declared maximum 1 there."""
        glon, glat = np.meshgrid(np.arange(-180.0, 180.0, 2.0), np.arange(-90.0, 90.01, 2.0))
        glon, glat = glon.ravel(), glat.ravel()
        h = self.width_km(glon, glat)
        k = int(np.argmin(h))
        if self.h_min > float(h[k]) * (1.0 + 1e-9):
            raise InputError(f"h_min ({self.h_min:g} km) must not exceed the smallest cell "
                             f"width, {float(h[k]):g} km at lon {glon[k]:g}, lat {glat[k]:g}: "
                             f"the density (h_min / h)^4 would exceed its declared maximum 1; "
                             f"leave h_min out to have it estimated")

    @classmethod
    def from_grid(cls, lon, lat, width_km, **kwargs) -> "CellWidthDensity":
        """Cell width in km on a lon/lat tensor grid (``width_km`` of shape (nlat, nlon))."""
        glon, glat, gw = _check_grid(lon, lat, width_km, what="width_km",
                                     grid="the cell-width grid")
        if (gw <= 0).any():
            raise InputError("width_km must be > 0 everywhere")
        kwargs.setdefault("h_min", float(gw.min()))
        out = cls(lambda lo, la: interp_lonlat(glon, glat, gw, lo, la), **kwargs)
        out.grid = (glon, glat, gw)
        return out

    def width_km(self, lon, lat) -> np.ndarray:
        """Target cell width (km) at longitudes/latitudes in degrees; validated real, finite
        and > 0 (a width function that raises: a DensityError naming it)."""
        func = getattr(self.width, "__name__", "width")
        what = f"width function {func!r} of density {self.name!r}"
        h = _call_user(self.width, (np.asarray(lon, float), np.asarray(lat, float)), what)
        h = real_array(h, name=f"the values of {what}").astype(float, copy=False)
        if h.shape != np.shape(lon):
            raise InputError(f"width function must return shape {np.shape(lon)}, got {h.shape}")
        if not np.isfinite(h).all() or (h <= 0).any():
            raise InputError("width function must return finite widths > 0 km")
        return h

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        lon, lat = _lonlat_of(x, self.name)
        return (self.h_min / self.width_km(lon, lat)) ** 4


def as_density(density) -> Density:
    """Coerce ``density`` to a :class:`Density`.

    Accepts ``None`` (ρ = 1), a positive number, a built-in name (``"const"``, ``"exp6z2"``,
    ``"exp3pole"``, ``"exp20x2"``, ``"exp5y"``), ``"module:function"`` (user code, see
    :func:`density_from_code`), a :class:`Density`, or a vectorised callable on ``(m, 3)``
    arrays.
    """
    if density is None:
        return ConstantDensity(1.0)
    if isinstance(density, Density):
        return density
    if isinstance(density, str) and ":" in density:
        return density_from_code(density)
    if isinstance(density, str):
        try:
            return BUILTIN_DENSITIES[density]()
        except KeyError:
            raise InputError(
                f"unknown density {density!r}; built-ins are {sorted(BUILTIN_DENSITIES)}"
            ) from None
    if isinstance(density, numbers.Real) and not isinstance(density, bool):
        return ConstantDensity(float(density))
    if callable(density):
        return FunctionDensity(density)
    raise TypeError(
        "density must be None, a number, a name, a Density or a callable, "
        f"got {type(density).__name__}"
    )


def check_not_all_zero(values: np.ndarray, name: str) -> None:
    """Raise if a density is zero on every sample (a CVT is then undefined), or so small
    everywhere that its values are subnormal doubles (below 2.2e-308: they keep fewer than 52
    bits, and centroids formed from them are rounding -- a density of 1e-310 had "converged" at
    its start with every residual 0)."""
    if not (values > 0).any():
        raise ZeroDensityError(f"density {name!r} is zero at every sample point")
    top = float(values.max())
    if top < np.finfo(np.float64).tiny:
        raise DensityError(f"density {name!r} is subnormal wherever it was integrated (largest "
                           f"cell mass {top:.3g} < 2.2e-308): its values have lost their precision; "
                           "multiply it by a constant (the CVT does not change)")
