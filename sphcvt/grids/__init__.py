"""Climate-model grids: resolution-driven SCVTs and their MPAS / SCRIP / UGRID files.

Pipeline: a target cell width (:mod:`~sphcvt.grids.resolution`) -> an SCVT on the Earth's
sphere (:mod:`~sphcvt.grids.generate`) -> the MPAS mesh fields (:mod:`~sphcvt.grids.mpas`) ->
files checked by invariants (:mod:`~sphcvt.grids.invariants`; :mod:`~sphcvt.grids.scrip`,
:mod:`~sphcvt.grids.ugrid`) -> quality report (:mod:`~sphcvt.grids.quality`), optional WGS84
metrics (:mod:`~sphcvt.grids.ellipsoid`).  NetCDF libraries are imported only when writing.
"""

from .generate import Grid, generate_grid, polar_icosahedral, starting_points
from .invariants import MeshInvariantError, check_invariants
from .mpas import MPASMesh, build_mesh, read_mpas, write_mpas
from .quality import quality_fields, quality_report, write_quality_json
from .resolution import (
    MPAS_EARTH_RADIUS,
    CellWidth,
    estimate_cell_count,
    from_lonlat_grid,
    from_netcdf,
    parse_length_km,
    quasi_uniform,
    refined_box,
    refined_circle,
    resolution_report,
)
from .scrip import write_scrip
from .ugrid import write_ugrid

__all__ = [
    "MPAS_EARTH_RADIUS", "CellWidth", "quasi_uniform", "refined_circle", "refined_box",
    "from_lonlat_grid", "from_netcdf", "parse_length_km", "estimate_cell_count",
    "resolution_report", "Grid", "generate_grid", "starting_points", "polar_icosahedral",
    "MPASMesh", "build_mesh", "write_mpas", "read_mpas", "write_scrip", "write_ugrid",
    "check_invariants", "MeshInvariantError", "quality_fields", "quality_report",
    "write_quality_json",
]
