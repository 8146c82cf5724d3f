"""The built-in land/ocean mask and coastlines (``sphcvt/grids/data``, see its README: derived
from the GLOBE data set through ``global-land-mask``, MIT; nothing is downloaded).

* :func:`is_land` -- nearest 5-arc-minute cell of the mask;
* :func:`coastlines` -- lon/lat polylines for pictures;
* :func:`coast_points` / :func:`distance_to_coast_km` -- the coastal cells of the mask (land
  cells with an ocean neighbour) and the great-circle distance to the nearest one, for coastal
  refinement.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from ..density import lonlat_to_xyz, xyz_to_lonlat
from ..sphere.voronoi import chord_angle
from .resolution import EARTH_RADIUS_KM

__all__ = ["land_mask", "is_land", "coastlines", "coast_points", "distance_to_coast_km",
           "MASK_STEP_DEG", "DATA_DIR"]

DATA_DIR = os.path.join(os.path.dirname(__file__), "data")
#: cell size of the built-in mask (degrees)
MASK_STEP_DEG = 1.0 / 12.0


@functools.lru_cache(maxsize=1)
def land_mask() -> np.ndarray:
    """The built-in land mask, ``(2160, 4320)`` bool, rows from north to south, columns from
    180 W eastward (5-arc-minute cells)."""
    with np.load(os.path.join(DATA_DIR, "land_mask_5min.npz")) as d:
        shape = tuple(int(v) for v in d["shape"])
        return np.unpackbits(d["bits"], axis=1, count=shape[1]).astype(bool)


def is_land(lon, lat) -> np.ndarray:
    """Whether points (degrees) are on land by the built-in mask (lakes count as land)."""
    lon = np.asarray(lon, dtype=float)
    lat = np.asarray(lat, dtype=float)
    m = land_mask()
    i = np.clip(((90.0 - lat) / MASK_STEP_DEG).astype(np.int64), 0, m.shape[0] - 1)
    j = np.clip((((lon + 180.0) % 360.0) / MASK_STEP_DEG).astype(np.int64), 0, m.shape[1] - 1)
    return m[i, j]


@functools.lru_cache(maxsize=1)
def coastlines() -> np.ndarray:
    """Coastlines as ``(m, 2)`` lon/lat degrees (float32), NaN rows between polylines."""
    with np.load(os.path.join(DATA_DIR, "coastlines_15min.npz")) as d:
        return np.array(d["lonlat"])


@functools.lru_cache(maxsize=1)
def coast_points() -> np.ndarray:
    """Unit vectors ``(k, 3)`` of the mask's coastal cells (land with an ocean 4-neighbour)."""
    m = land_mask()
    ocean = ~m
    nb = np.zeros_like(m)
    nb[1:] |= ocean[:-1]
    nb[:-1] |= ocean[1:]
    nb |= np.roll(ocean, 1, axis=1) | np.roll(ocean, -1, axis=1)
    i, j = np.nonzero(m & nb)
    lat = 90.0 - (i + 0.5) * MASK_STEP_DEG
    lon = -180.0 + (j + 0.5) * MASK_STEP_DEG
    return lonlat_to_xyz(lon, lat)


@functools.lru_cache(maxsize=1)
def _coast_tree():
    from scipy.spatial import cKDTree

    return cKDTree(coast_points())


def distance_to_coast_km(lon, lat, *, earth_radius_km: float = EARTH_RADIUS_KM) -> np.ndarray:
    """Great-circle distance (km) from points (degrees) to the nearest coastal mask cell."""
    lon = np.asarray(lon, dtype=float)
    lat = np.asarray(lat, dtype=float)
    xyz = lonlat_to_xyz(lon.ravel(), lat.ravel())
    chord, _ = _coast_tree().query(xyz)
    return (earth_radius_km * chord_angle(chord)).reshape(lon.shape)


def _lonlat(xyz):
    return xyz_to_lonlat(np.asarray(xyz, dtype=float))
