"""Cell areas and edge lengths on the WGS84 ellipsoid (GeographicLib), beside the sphere values.

The sphere grid is carried to the ellipsoid by reading its latitudes and longitudes as geodetic
coordinates; cells become geodesic polygons through their vertices and edges become geodesics.
Areas use geographiclib's :class:`~geographiclib.polygonarea.PolygonArea` (Karney 2013,
*Algorithms for geodesics*, J. Geodesy 87:43), lengths its inverse problem.  The cells tile the
ellipsoid, so their areas sum to its area ``4π c²`` (510 065 621 724 088.5 m² for WGS84).

GeographicLib is pure Python: the cost is about 0.3 ms per cell and 40 µs per edge (a 40 962-cell
mesh takes some 20 s), which is why these metrics are optional in the exports.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["wgs84", "ellipsoid_area", "geodesic_polygon_areas", "geodesic_distances",
           "ellipsoid_metrics"]


def wgs84():
    """geographiclib's WGS84 :class:`~geographiclib.geodesic.Geodesic`."""
    from geographiclib.geodesic import Geodesic

    return Geodesic.WGS84


def ellipsoid_area(geod=None) -> float:
    """Total area (m²) of the ellipsoid of ``geod`` (default WGS84): ``4π c²``, c the authalic radius."""
    geod = wgs84() if geod is None else geod
    a, f = geod.a, geod.f
    if f == 0:
        return 4.0 * math.pi * a * a
    e2 = f * (2.0 - f)
    e = math.sqrt(abs(e2))
    b2 = (a * (1.0 - f)) ** 2
    if e2 > 0:
        c2 = 0.5 * (a * a + b2 * math.atanh(e) / e)
    else:
        c2 = 0.5 * (a * a + b2 * math.atan(e) / e)
    return 4.0 * math.pi * c2


def geodesic_polygon_areas(lat, lon, ptr, *, geod=None) -> np.ndarray:
    """Signed areas (m², counter-clockwise positive) of geodesic polygons given in CSR form.

    Parameters
    ----------
    lat, lon : (m,) array_like of float
        Vertex latitudes and longitudes (degrees), polygon after polygon.
    ptr : (k + 1,) array_like of int
        Polygon ``i`` owns vertices ``ptr[i]:ptr[i+1]`` (at least 3).
    geod : geographiclib Geodesic, optional
        The ellipsoid (default WGS84).

    Returns
    -------
    (k,) ndarray of float
    """
    from geographiclib.polygonarea import PolygonArea

    geod = wgs84() if geod is None else geod
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    ptr = np.asarray(ptr, dtype=np.int64)
    if lat.shape != lon.shape or lat.ndim != 1:
        raise ValueError(f"lat and lon must be equal 1-d arrays, got {lat.shape}, {lon.shape}")
    if ptr.ndim != 1 or len(ptr) < 1 or ptr[0] != 0 or ptr[-1] != len(lat) or (np.diff(ptr) < 3).any():
        raise ValueError("ptr must be CSR offsets from 0 to len(lat) with >= 3 vertices each")
    if not (np.isfinite(lat).all() and np.isfinite(lon).all()) or (np.abs(lat) > 90).any():
        raise ValueError("lat must be finite within [-90, 90] and lon finite")
    out = np.empty(len(ptr) - 1)
    la, lo, p = lat.tolist(), lon.tolist(), ptr.tolist()
    for i in range(len(out)):
        poly = PolygonArea(geod)
        for j in range(p[i], p[i + 1]):
            poly.AddPoint(la[j], lo[j])
        out[i] = poly.Compute(False, True)[2]
    return out


def geodesic_distances(lat1, lon1, lat2, lon2, *, geod=None) -> np.ndarray:
    """Geodesic distances (m) between point pairs (degrees), from the inverse problem."""
    geod = wgs84() if geod is None else geod
    arrays = [np.asarray(x, dtype=float).ravel() for x in (lat1, lon1, lat2, lon2)]
    if len({a.shape for a in arrays}) != 1:
        raise ValueError("lat1, lon1, lat2, lon2 must have the same shape")
    mask = geod.DISTANCE
    out = np.empty(len(arrays[0]))
    for i, (a, b, c, d) in enumerate(zip(*(a.tolist() for a in arrays))):
        out[i] = geod.Inverse(a, b, c, d, mask)["s12"]
    return out.reshape(np.shape(lat1))


def ellipsoid_metrics(mesh, *, geod=None) -> dict[str, np.ndarray]:
    """``areaCellEllipsoid`` (m²), ``dcEdgeEllipsoid`` and ``dvEdgeEllipsoid`` (m) of a mesh.

    Parameters
    ----------
    mesh : MPASMesh
        The mesh (its latitudes/longitudes are read as geodetic coordinates).
    geod : geographiclib Geodesic, optional
        The ellipsoid (default WGS84).
    """
    f = mesh.fields
    lat_c, lon_c = np.degrees(f["latCell"]), np.degrees(f["lonCell"])
    lat_v, lon_v = np.degrees(f["latVertex"]), np.degrees(f["lonVertex"])
    n_sides = f["nEdgesOnCell"]
    voc = f["verticesOnCell"]
    used = np.arange(voc.shape[1])[None, :] < n_sides[:, None]
    ring = voc[used]
    ptr = np.concatenate([[0], np.cumsum(n_sides)])
    areas = geodesic_polygon_areas(lat_v[ring], lon_v[ring], ptr, geod=geod)
    coe, voe = f["cellsOnEdge"], f["verticesOnEdge"]
    dc = geodesic_distances(lat_c[coe[:, 0]], lon_c[coe[:, 0]], lat_c[coe[:, 1]],
                            lon_c[coe[:, 1]], geod=geod)
    dv = geodesic_distances(lat_v[voe[:, 0]], lon_v[voe[:, 0]], lat_v[voe[:, 1]],
                            lon_v[voe[:, 1]], geod=geod)
    return {"areaCellEllipsoid": areas, "dcEdgeEllipsoid": dc, "dvEdgeEllipsoid": dv}
