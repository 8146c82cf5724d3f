"""Regions on the sphere: circles, ellipses, great-circle polygons, lon/lat (GeoJSON) polygons.

A region answers ``contains(xyz)`` for unit vectors and, for the fast selection of mesh cells
(:func:`select_cells`), gives points along its boundary.  Every simple polygon is accepted,
convex or not, over a pole or across the dateline:

* :class:`SphericalPolygon` -- vertices joined by great-circle arcs (MPAS-Limited-Area's
  ``.pts`` polygons).  Inside is decided by the parity of the crossings of the arc from a
  reference point known to be inside (the ``.pts`` file's ``Point``, or a point just left of
  the first edge of a counter-clockwise ring), so no hemisphere or convexity assumption is
  made.
* :class:`LonLatPolygons` -- GeoJSON (Multi)Polygons, whose edges are straight in
  longitude/latitude (RFC 7946; MPAS-Tools' ``geometric_features`` and mask tools treat them
  so too), with holes.  A ring that crosses the antimeridian is unwrapped; a ring whose
  unwrapped longitude turns by ±360 degrees encloses a pole and is closed through it (north
  for an eastward, counter-clockwise ring).
* :class:`Circle`, :class:`Ellipse`, :class:`LatitudeBand` -- closed-form tests.  Distances are
  angles on MPAS's Earth (radius 6,371.229 km), whatever the mesh's radius (as
  MPAS-Limited-Area), so the same region cuts a unit-sphere grid and a metre grid alike.

:func:`read_region` parses MPAS-Limited-Area's points files (``Name:``, ``Type:``
``custom|circle|ellipse|channel``, ``Point: lat, lon``, ``Radius:`` km, ``Semi-major-axis:``,
``Semi-minor-axis:`` m, ``Orientation-angle:`` degrees clockwise from north, ``ulat``/``llat``,
then ``lat, lon`` lines counter-clockwise) and GeoJSON files.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from .._vectors import unit_rows
from ..density import lonlat_to_xyz, xyz_to_lonlat
from ..errors import InputError
from ..sphere.voronoi import great_circle_angle
from .mpas_fields import east_north
from .resolution import EARTH_RADIUS_KM

__all__ = ["Region", "Circle", "Ellipse", "LatitudeBand", "SphericalPolygon", "LonLatPolygons",
           "read_region", "read_pts", "read_geojson", "select_cells", "EARTH_KM"]

#: MPAS's Earth radius in km: region sizes in km are angles on this sphere
EARTH_KM = EARTH_RADIUS_KM


def _check_latlon(lat, lon, what: str) -> tuple[float, float]:
    try:
        lat, lon = float(lat), float(lon)
    except (TypeError, ValueError):
        raise InputError(f"{what}: latitude and longitude must be numbers, got {lat!r}, {lon!r}") from None
    if not (np.isfinite(lat) and np.isfinite(lon)) or not -90.0 <= lat <= 90.0:
        raise InputError(f"{what}: latitude must lie in [-90, 90] degrees, got {lat}")
    if not -360.0 <= lon <= 360.0:   # either convention, east or west: beyond is a typo
        raise InputError(f"{what}: longitude must lie in [-360, 360] degrees, got {lon}")
    return lat, lon


class Region:
    """A region of the sphere (abstract).  ``name`` names output files."""

    name: str = "region"
    analytic: bool = True

    def contains(self, xyz: np.ndarray) -> np.ndarray:
        """Whether unit vectors ``xyz`` ``(m, 3)`` lie inside, ``(m,)`` bool."""
        raise NotImplementedError

    def boundary_points(self, spacing: float) -> np.ndarray:
        """Unit vectors along the boundary, at most ``spacing`` (radians) apart."""
        raise NotImplementedError

    def describe(self) -> dict:
        return {"type": type(self).__name__, "name": self.name}


class Circle(Region):
    """Points within ``radius_km`` (great-circle distance on MPAS's Earth) of a centre."""

    def __init__(self, lat: float, lon: float, radius_km: float, *, name: str = "circle"):
        self.lat, self.lon = _check_latlon(lat, lon, "circle centre")
        r = float(radius_km)
        if not np.isfinite(r) or r <= 0:
            raise InputError(f"circle radius must be > 0 km, got {radius_km}")
        if r >= np.pi * EARTH_KM:
            raise InputError(f"circle radius {r} km covers the whole sphere (max "
                             f"{np.pi * EARTH_KM:.0f} km)")
        self.radius_km = r
        self.name = name
        self.centre = lonlat_to_xyz(np.array([self.lon]), np.array([self.lat]))[0]

    def contains(self, xyz):
        return np.asarray(xyz) @ self.centre >= np.cos(self.radius_km / EARTH_KM)

    def boundary_points(self, spacing):
        ang = self.radius_km / EARTH_KM
        m = max(16, int(np.ceil(2 * np.pi * np.sin(ang) / spacing)))
        e, nrt = _east_north(self.centre)
        t = np.linspace(0, 2 * np.pi, m, endpoint=False)
        d = np.cos(t)[:, None] * nrt + np.sin(t)[:, None] * e
        return np.cos(ang) * self.centre + np.sin(ang) * d

    def describe(self):
        return {**super().describe(), "lat": self.lat, "lon": self.lon,
                "radius_km": self.radius_km}


def _east_north(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local east and north (3,) at the unit vector ``c`` (:func:`~.mpas_fields.east_north`;
    at a pole the limit along the meridian lon = 0)."""
    e, n = east_north(np.asarray(c, dtype=float)[None, :])
    return e[0], n[0]


class Ellipse(Region):
    """An ellipse in azimuthal-equidistant coordinates about its centre (MPAS-Limited-Area).

    ``semi_major_km`` along the azimuth ``orientation_deg`` (clockwise from north),
    ``semi_minor_km`` across it.
    """

    def __init__(self, lat: float, lon: float, semi_major_km: float, semi_minor_km: float,
                 orientation_deg: float = 0.0, *, name: str = "ellipse"):
        self.lat, self.lon = _check_latlon(lat, lon, "ellipse centre")
        a, b = float(semi_major_km), float(semi_minor_km)
        if not (np.isfinite(a) and np.isfinite(b)) or a <= 0 or b <= 0:
            raise InputError(f"ellipse semi-axes must be > 0 km, got {a}, {b}")
        if max(a, b) >= np.pi * EARTH_KM:
            raise InputError("ellipse semi-axes must be shorter than half the Earth's "
                             "circumference")
        self.a, self.b = a, b
        self.theta = float(orientation_deg)
        if not np.isfinite(self.theta):
            raise InputError(f"ellipse orientation must be finite, got {orientation_deg}")
        self.name = name
        self.centre = lonlat_to_xyz(np.array([self.lon]), np.array([self.lat]))[0]

    def _polar(self, xyz):
        xyz = np.asarray(xyz)
        e, nrt = _east_north(self.centre)
        d = great_circle_angle(np.atleast_2d(xyz), self.centre).reshape(np.shape(xyz)[:-1])
        az = np.arctan2(xyz @ e, xyz @ nrt)  # clockwise from north
        return d, az

    def contains(self, xyz):
        d, az = self._polar(xyz)
        u = d * np.cos(az - np.radians(self.theta)) / (self.a / EARTH_KM)
        v = d * np.sin(az - np.radians(self.theta)) / (self.b / EARTH_KM)
        return u * u + v * v <= 1.0

    def boundary_points(self, spacing):
        m = max(32, int(np.ceil(2 * np.pi * max(self.a, self.b) / EARTH_KM / spacing)))
        t = np.linspace(0, 2 * np.pi, m, endpoint=False)
        x, y = self.a * np.cos(t) / EARTH_KM, self.b * np.sin(t) / EARTH_KM
        d, az = np.hypot(x, y), np.arctan2(y, x) + np.radians(self.theta)
        e, nrt = _east_north(self.centre)
        dirs = np.cos(az)[:, None] * nrt + np.sin(az)[:, None] * e
        return np.cos(d)[:, None] * self.centre + np.sin(d)[:, None] * dirs

    def describe(self):
        return {**super().describe(), "lat": self.lat, "lon": self.lon,
                "semi_major_km": self.a, "semi_minor_km": self.b,
                "orientation_deg": self.theta}


class LatitudeBand(Region):
    """``llat <= lat <= ulat`` (MPAS-Limited-Area's ``channel``)."""

    def __init__(self, llat: float, ulat: float, *, name: str = "channel"):
        self.llat, _ = _check_latlon(llat, 0.0, "channel lower latitude")
        self.ulat, _ = _check_latlon(ulat, 0.0, "channel upper latitude")
        if not self.llat < self.ulat:
            raise InputError(f"channel: lower latitude ({llat}) must be below the upper one "
                             f"({ulat})")
        self.name = name

    def contains(self, xyz):
        z = np.asarray(xyz)[:, 2]
        return (z >= np.sin(np.radians(self.llat))) & (z <= np.sin(np.radians(self.ulat)))


# ------------------------------------------------------------------------- spherical polygon
def _arcs_cross(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether minor arcs p_i q_i cross arcs a_j b_j, ``(len(p), len(a))`` bool."""
    n_ab = np.cross(a, b)  # (N, 3)
    n_pq = np.cross(p, q)  # (M, 3)
    s_p = p @ n_ab.T
    s_q = q @ n_ab.T
    s_a = n_pq @ a.T
    s_b = n_pq @ b.T
    straddle = (s_p * s_q < 0) & (s_a * s_b < 0)
    # the planes meet on a line; the arcs must cross at the same one of its two points
    x = np.cross(n_pq[:, None, :], n_ab[None, :, :])
    same = (np.einsum("mnk,mk->mn", x, p + q) * np.einsum("mnk,nk->mn", x, a + b)) > 0
    return straddle & same


class SphericalPolygon(Region):
    """A simple polygon whose sides are great-circle arcs.

    Parameters
    ----------
    lats, lons : (n,) array_like of float
        Vertices (degrees), counter-clockwise seen from outside (the interior on the left),
        without repeating the first one.
    inside : (lat, lon), optional
        A point inside (MPAS-Limited-Area's ``Point``); default: just left of the first side.
    name : str, optional
    """

    analytic = False

    def __init__(self, lats, lons, *, inside=None, name: str = "polygon"):
        lats = np.asarray(lats, dtype=float).ravel()
        lons = np.asarray(lons, dtype=float).ravel()
        if lats.shape != lons.shape or len(lats) < 3:
            raise InputError(f"a polygon needs at least 3 (lat, lon) vertices, got {len(lats)}")
        if not (np.isfinite(lats).all() and np.isfinite(lons).all()) or np.abs(lats).max() > 90:
            raise InputError("polygon vertices must be finite, latitudes within [-90, 90]")
        v = lonlat_to_xyz(lons, lats)
        keep = np.linalg.norm(v - np.roll(v, 1, axis=0), axis=1) > 1e-12
        v = v[keep]
        if len(v) < 3:
            raise InputError("a polygon needs at least 3 distinct vertices")
        if (np.einsum("ij,ij->i", v, np.roll(v, -1, axis=0)) < -1 + 1e-12).any():
            raise InputError("two consecutive polygon vertices are antipodal: the side "
                             "between them is undefined")
        self.vertices = v
        self.name = name
        self._check_simple()
        if inside is None:
            a, b = v[0], v[1]
            mid = unit_rows(a + b)
            left = unit_rows(np.cross(a, b))
            step = 1e-6 * float(great_circle_angle(a[None], b[None])[0])
            self.reference = unit_rows(mid + step * left)
        else:
            lat, lon = _check_latlon(inside[0], inside[1], "polygon inside point")
            self.reference = lonlat_to_xyz(np.array([lon]), np.array([lat]))[0]
        self._ref_inside = True

    def _check_simple(self) -> None:
        v = self.vertices
        n = len(v)
        a, b = v, np.roll(v, -1, axis=0)
        for lo in range(0, n, 512):
            hi = min(n, lo + 512)
            cross = _arcs_cross(a[lo:hi], b[lo:hi], a, b)
            i = np.arange(lo, hi)[:, None]
            j = np.arange(n)[None, :]
            adjacent = (j == i) | (j == (i + 1) % n) | (j == (i - 1) % n)
            bad = cross & ~adjacent
            if bad.any():
                k = np.argwhere(bad)[0]
                raise InputError(f"the polygon intersects itself (sides {int(k[0]) + lo + 1} "
                                 f"and {int(k[1]) + 1} cross)")

    def contains(self, xyz, chunk: int | None = None):
        xyz = np.asarray(xyz, dtype=float)
        a, b = self.vertices, np.roll(self.vertices, -1, axis=0)
        if chunk is None:  # ~ 2**21 point-side pairs at a time (a few tens of MB)
            chunk = max(256, 2**21 // len(a))
        out = np.empty(len(xyz), dtype=bool)
        ref = self.reference
        for lo in range(0, len(xyz), chunk):
            p = xyz[lo:lo + chunk]
            q = np.broadcast_to(ref, p.shape)
            k = _arcs_cross(p, q, a, b).sum(axis=1)
            out[lo:lo + chunk] = (k % 2 == 0) == self._ref_inside
        # the arc to the reference is undefined for its antipode: decide by a detour
        anti = xyz @ ref < -1 + 1e-9
        if anti.any():
            out[anti] = self._contains_via(xyz[anti])
        return out

    def _contains_via(self, xyz):
        a, b = self.vertices, np.roll(self.vertices, -1, axis=0)
        mid = unit_rows(np.cross(self.reference, np.array([0.3, 0.5, 0.81])))
        inside_mid = self.contains(mid[None, :])[0]
        k = _arcs_cross(xyz, np.broadcast_to(mid, xyz.shape), a, b).sum(axis=1)
        return (k % 2 == 0) == inside_mid

    def boundary_points(self, spacing):
        a, b = self.vertices, np.roll(self.vertices, -1, axis=0)
        out = []
        for p, q in zip(a, b):
            ang = float(great_circle_angle(p[None], q[None])[0])
            m = max(2, int(np.ceil(ang / spacing)) + 1)
            t = np.linspace(0, 1, m)[:, None]
            out.append(_slerp(p, q, ang, t))
        return np.concatenate(out)

    def describe(self):
        lon, lat = xyz_to_lonlat(self.vertices)
        return {**super().describe(), "n_vertices": int(len(self.vertices))}


def _slerp(p, q, ang, t):
    if ang < 1e-12:
        return np.repeat(p[None, :], len(t), axis=0)
    s = np.sin(ang)
    return (np.sin((1 - t) * ang) * p + np.sin(t * ang) * q) / s


# ------------------------------------------------------------------------- lon/lat polygons
def _ring_prepare(ring: np.ndarray) -> np.ndarray:
    """Unwrap a (lon, lat) ring across the antimeridian and close it through a pole if it
    encloses one; returns the closed ring (k, 2), the first vertex repeated at the end."""
    ring = np.asarray(ring, dtype=float)
    if ring.ndim != 2 or ring.shape[1] < 2 or len(ring) < 3:
        raise InputError("a GeoJSON ring needs at least 3 [lon, lat] positions")
    ring = ring[:, :2]
    if not np.isfinite(ring).all() or np.abs(ring[:, 1]).max() > 90:
        raise InputError("GeoJSON positions must be finite, latitudes within [-90, 90]")
    if np.allclose(ring[0], ring[-1]):
        ring = ring[:-1]
    lon = ring[:, 0].copy()
    step = np.diff(np.concatenate([lon, lon[:1]]))
    wrapped = (step + 180.0) % 360.0 - 180.0
    # a side from -180 to 180 (or back) runs along the map's edge, as RFC 7946 reads a ring
    # in the lon/lat plane (Natural Earth's Antarctica, a polar cap box): the ring is taken as
    # given; any other jump of more than 180 degrees is a crossing of the antimeridian
    full = np.abs(np.abs(step) - 360.0) < 1e-9
    if np.abs(step).max() > 180.0 and not full.any():  # across the antimeridian: unwrap
        lon = lon[0] + np.concatenate([[0.0], np.cumsum(wrapped[:-1])])
        turn = wrapped.sum()
    else:
        turn = step.sum()
    ring = np.stack([lon, ring[:, 1]], axis=1)
    if abs(abs(turn) - 360.0) < 1e-6:  # encircles a pole: close through it
        pole = 90.0 if turn > 0 else -90.0
        end = ring[-1, 0] + wrapped[-1]
        ring = np.concatenate([ring, [[end, ring[0, 1]], [end, pole], [ring[0, 0], pole]]])
    return np.concatenate([ring, ring[:1]])


def _segments_intersect_any(rings: list[np.ndarray]) -> tuple[int, int] | None:
    """A pair of crossing, non-adjacent segments of the closed rings (as global indices)."""
    segs, ring_id, local, sizes = [], [], [], []
    for r_i, r in enumerate(rings):
        s = np.concatenate([r[:-1], r[1:]], axis=1)
        segs.append(s)
        ring_id.append(np.full(len(s), r_i))
        local.append(np.arange(len(s)))
        sizes.append(np.full(len(s), len(s)))
    s = np.concatenate(segs)
    rid, loc, size = np.concatenate(ring_id), np.concatenate(local), np.concatenate(sizes)
    from ._region_kernels import first_crossing

    return first_crossing(s, rid, loc, size)


class LonLatPolygons(Region):
    """The union of polygons (with holes) whose sides are straight in longitude/latitude.

    Parameters
    ----------
    polygons : list of list of (k, 2) array_like
        ``[[exterior, hole, ...], ...]`` rings of ``[lon, lat]`` degrees (GeoJSON order).
    name : str, optional
    """

    analytic = False

    def __init__(self, polygons, *, name: str = "region"):
        if not polygons:
            raise InputError("no polygon given")
        self.polygons = [[_ring_prepare(r) for r in poly] for poly in polygons]
        self.name = name
        for poly in self.polygons:
            bad = _segments_intersect_any(poly)
            if bad is not None:
                raise InputError(f"a GeoJSON polygon intersects itself (segments {bad[0]} "
                                 f"and {bad[1]} cross)")

    def contains(self, xyz):
        lon, lat = xyz_to_lonlat(np.asarray(xyz, dtype=float))
        from ._region_kernels import points_in_rings

        out = np.zeros(len(lon), dtype=bool)
        for poly in self.polygons:
            lo = min(r[:, 0].min() for r in poly)
            hi = max(r[:, 0].max() for r in poly)
            la0 = min(r[:, 1].min() for r in poly)
            la1 = max(r[:, 1].max() for r in poly)
            hit = np.zeros(len(lon), dtype=bool)
            for shift in (-360.0, 0.0, 360.0):
                x = lon + shift
                cand = (x >= lo) & (x <= hi) & (lat >= la0) & (lat <= la1) & ~hit
                if not cand.any():
                    continue
                idx = np.flatnonzero(cand)
                ins = points_in_rings(x[idx], lat[idx], poly)
                hit[idx[ins]] = True
            out |= hit
        return out

    def boundary_points(self, spacing):
        out = []
        deg = np.degrees(spacing)
        for poly in self.polygons:
            for r in poly:
                for p, q in zip(r[:-1], r[1:]):
                    coslat = max(np.cos(np.radians(max(abs(p[1]), abs(q[1])))), 1e-3)
                    length = np.hypot((q[0] - p[0]) * coslat, q[1] - p[1])
                    m = max(2, int(np.ceil(length / deg)) + 1)
                    t = np.linspace(0, 1, m)[:, None]
                    pts = p + t * (q - p)
                    out.append(lonlat_to_xyz(pts[:, 0], pts[:, 1]))
        return np.concatenate(out)

    def describe(self):
        return {**super().describe(), "n_polygons": len(self.polygons),
                "n_vertices": int(sum(len(r) - 1 for p in self.polygons for r in p))}


# ------------------------------------------------------------------------------ readers
def read_pts(path: str | os.PathLike) -> Region:
    """Read an MPAS-Limited-Area points file (see the module docstring)."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"points file {path!r} does not exist")
    keys, points = {}, []
    try:
        with open(path, encoding="utf-8-sig") as fh:   # a byte-order mark is no key
            lines = fh.readlines()
    except UnicodeDecodeError:
        raise InputError(f"points file {path!r} is not a text file") from None
    for lineno, line in enumerate(lines, 1):
        line = line.split("#")[0].strip()
        if not line:
            continue
        if ":" in line:
            k, v = line.split(":", 1)
            keys[k.strip().lower()] = v.strip()
        elif "," in line:
            try:
                lat, lon = (float(t) for t in line.split(",")[:2])
            except ValueError:
                raise InputError(f"{path}:{lineno}: expected 'lat, lon', got {line!r}") from None
            points.append((lat, lon))
        else:
            raise InputError(f"{path}:{lineno}: cannot read {line!r}")
    kind = keys.get("type", "").lower()
    name = keys.get("name") or os.path.splitext(os.path.basename(path))[0].split(".")[0]

    def num(key, unit=""):
        if key not in keys:
            raise InputError(f"{path}: Type {kind} needs '{key}:'")
        text = re.sub(r"\s*(km|m)$", "", keys[key].strip(), flags=re.I)
        try:
            return float(text)
        except ValueError:
            raise InputError(f"{path}: '{key}:' must be a number, got {keys[key]!r}") from None

    def km(key, bare: str) -> float:
        """A length in km: an explicit unit (``1580 km``, ``385500m``) wins, a bare number
        is in ``bare`` units (MPAS-Limited-Area's: km for a radius, m for semi-axes)."""
        value = num(key)
        unit = re.search(r"(km|m)$", keys[key].strip(), flags=re.I)
        unit = unit.group(1).lower() if unit else bare
        return value if unit == "km" else value / 1000.0

    def point():
        if "point" not in keys:
            raise InputError(f"{path}: Type {kind} needs 'Point: lat, lon'")
        try:
            lat, lon = (float(t) for t in keys["point"].split(",")[:2])
        except ValueError:
            raise InputError(f"{path}: 'Point:' must be 'lat, lon', got {keys['point']!r}") from None
        return lat, lon

    if kind == "circle":
        if "point" not in keys and "center" in keys:
            keys["point"] = keys["center"]
        lat, lon = point()
        return Circle(lat, lon, km("radius", "km"), name=name)
    if kind == "ellipse":
        lat, lon = point()
        return Ellipse(lat, lon, km("semi-major-axis", "m"), km("semi-minor-axis", "m"),
                       num("orientation-angle") if "orientation-angle" in keys else 0.0,
                       name=name)
    if kind == "channel":
        up = next((k for k in ("ulat", "upper-lat") if k in keys), None)
        lo = next((k for k in ("llat", "lower-lat") if k in keys), None)
        if up is None or lo is None:
            raise InputError(f"{path}: Type channel needs 'ulat:' and 'llat:'")
        return LatitudeBand(num(lo), num(up), name=name)
    if kind == "custom":
        if len(points) < 3:
            raise InputError(f"{path}: a custom polygon needs at least 3 'lat, lon' lines")
        pts = np.array(points)
        return SphericalPolygon(pts[:, 0], pts[:, 1], inside=point() if "point" in keys else None,
                                name=name)
    raise InputError(f"{path}: 'Type:' must be custom, circle, ellipse or channel, got "
                     f"{keys.get('type')!r}")


def read_geojson(path: str | os.PathLike, *, name: str | None = None) -> LonLatPolygons:
    """Read the (Multi)Polygons of a GeoJSON file (FeatureCollection, Feature or geometry)."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"GeoJSON file {path!r} does not exist")
    try:
        with open(path, encoding="utf-8-sig") as fh:   # a byte-order mark is dropped
            data = json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise InputError(f"{path!r} is not a JSON file ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path!r} is not GeoJSON: the top level is a "
                         f"{type(data).__name__}, not an object")
    polys = []

    def geometry(g):
        if not isinstance(g, dict):
            return
        t = g.get("type")
        if t == "Polygon":
            polys.append(g["coordinates"])
        elif t == "MultiPolygon":
            polys.extend(g["coordinates"])
        elif t == "GeometryCollection":
            for h in g.get("geometries", []):
                geometry(h)

    try:
        if data.get("type") == "FeatureCollection":
            feats = [f for f in data.get("features") or [] if isinstance(f, dict)]
            for feat in feats:
                geometry(feat.get("geometry"))
            if name is None and feats:
                props = feats[0].get("properties")
                name = props.get("name") if isinstance(props, dict) else None
        elif data.get("type") == "Feature":
            geometry(data.get("geometry"))
            props = data.get("properties")
            name = name or (props.get("name") if isinstance(props, dict) else None)
        else:
            geometry(data)
    except (KeyError, TypeError, AttributeError, RecursionError) as exc:
        raise InputError(f"{path!r} is not valid GeoJSON ({type(exc).__name__}: {exc})") from None
    if not polys:
        raise InputError(f"{path!r} holds no Polygon or MultiPolygon")
    name = name or os.path.splitext(os.path.basename(path))[0]
    try:
        return LonLatPolygons(polys, name=str(name).replace(" ", "_"))
    except InputError as exc:
        raise InputError(f"{path!r}: {exc}") from None
    except (ValueError, TypeError, IndexError) as exc:
        raise InputError(f"{path!r}: coordinates are not lists of [lon, lat] numbers "
                         f"({type(exc).__name__}: {exc})") from None


def read_region(path: str | os.PathLike) -> Region:
    """A region from a ``.geojson``/``.json`` file or an MPAS-Limited-Area points file."""
    p = os.fspath(path)
    if p.lower().endswith((".geojson", ".json")):
        return read_geojson(p)
    return read_pts(p)


# ------------------------------------------------------------------------------ selection
def select_cells(mesh, region: Region) -> np.ndarray:
    """Cells of ``mesh`` whose centre lies in ``region``, ``(nCells,)`` bool.

    Closed-form regions test every centre.  Polygons test only the cells near their boundary
    (within the largest ``dcEdge`` of points along it, found with a KD-tree of those points)
    one by one;
    the other cells form connected groups that lie wholly on one side (two neighbours on
    opposite sides have a centre within ``dcEdge / 2`` of the boundary), and one cell decides
    each group.  The work is about linear in the number of cells, whatever the polygon.
    """
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    X = mesh.cell_xyz
    U = unit_rows(X)
    if region.analytic:
        return np.asarray(region.contains(U), dtype=bool)
    R = float(np.linalg.norm(X[0]))
    coe = mesh.fields["cellsOnEdge"]
    ok = (coe >= 0).all(axis=1)
    h = float(mesh.fields["dcEdge"][ok].max()) / R if ok.any() else 0.1
    pts = region.boundary_points(h)
    # the band: cells within 1.2 h (chord) of a boundary point (points <= h apart, so every
    # cell within h of the boundary, and the cell holding each boundary point, are in it);
    # the tree is built on the boundary points, so the cost is one cheap query per cell
    tree = cKDTree(pts)
    dist, _ = tree.query(U, distance_upper_bound=1.2 * h)
    band = np.isfinite(dist)
    out = np.zeros(mesh.n_cells, dtype=bool)
    bi = np.flatnonzero(band)
    if len(bi):
        out[bi] = region.contains(U[bi])
    rest = ~band
    if rest.any():
        from scipy.sparse import csr_matrix

        # the cell graph without the band: band cells become isolated (their own component)
        a, b = coe[ok, 0].astype(np.int64), coe[ok, 1].astype(np.int64)
        keep = rest[a] & rest[b]
        a, b = a[keep], b[keep]
        n = mesh.n_cells
        g = csr_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(n, n))
        ncomp, labels = connected_components(g, directed=False)
        ri = np.flatnonzero(rest)
        lab = labels[ri]
        uniq, first = np.unique(lab, return_index=True)  # one cell of each component
        inside = np.zeros(ncomp, dtype=bool)
        inside[uniq] = region.contains(U[ri[first]])
        out[ri] = inside[lab]
    return out
