"""Small grids shared by the tests/test_grids_*.py files (built once per process)."""

from functools import lru_cache

import numpy as np

from sphcvt.grids import build_mesh, generate_grid, quasi_uniform
from sphcvt.grids.resolution import MPAS_EARTH_RADIUS
from sphcvt.optimize import StopRule
from sphcvt.sphere.voronoi import SphereVoronoi

R = MPAS_EARTH_RADIUS


@lru_cache(maxsize=None)
def small_grid(level: int = 2, evals: int = 4):
    """Icosahedral level-``level`` start after a few Lloyd iterations, on the Earth's sphere."""
    n = 10 * 4**level + 2
    width = quasi_uniform(2000.0)
    return generate_grid(width, n_cells=n, start="icosahedral", method="lloyd",
                         stop=StopRule(tol=0.0, max_evals=evals))


@lru_cache(maxsize=None)
def small_mesh(level: int = 2):
    g = small_grid(level)
    return build_mesh(g.diagram, width=g.width)


@lru_cache(maxsize=None)
def random_mesh(n: int = 400, seed: int = 3):
    """A mesh of random generators: many obtuse Delaunay triangles and negative kites."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, 3))
    x = R * x / np.linalg.norm(x, axis=1)[:, None]
    return build_mesh(SphereVoronoi(x, radius=R))


def mesh_files(folder):
    """``small_mesh(2)`` written as MPAS, SCRIP and UGRID files in ``folder``: (mesh, paths)."""
    from sphcvt.grids import write_mpas, write_scrip, write_ugrid

    m = small_mesh(2)
    paths = {"mpas": folder / "mesh.nc", "scrip": folder / "scrip.nc",
             "ugrid": folder / "ugrid.nc"}
    write_mpas(m, paths["mpas"])
    write_scrip(m, paths["scrip"])
    write_ugrid(m, paths["ugrid"])
    return m, paths


def write_lonlat(path, lat, lon, name: str, values, dtype: str = "f8") -> None:
    """A NetCDF lon/lat field ``name`` (lat, lon) with its two axes, as other tools write
    cell-width and mask files."""
    import netCDF4

    lat, lon = np.asarray(lat, float), np.asarray(lon, float)
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("lat", len(lat))
        ds.createDimension("lon", len(lon))
        ds.createVariable("lat", "f8", ("lat",))[:] = lat
        ds.createVariable("lon", "f8", ("lon",))[:] = lon
        ds.createVariable(name, dtype, ("lat", "lon"))[:] = values
