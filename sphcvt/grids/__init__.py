"""Climate-model grids: resolution-driven SCVTs and their MPAS / SCRIP / UGRID files.

Pipeline: a target cell width (:mod:`~sphcvt.grids.resolution`) -> an SCVT on the Earth's
sphere (:mod:`~sphcvt.grids.generate`) -> the MPAS mesh fields (:mod:`~sphcvt.grids.mpas`) ->
files checked by invariants (:mod:`~sphcvt.grids.invariants`; :mod:`~sphcvt.grids.scrip`,
:mod:`~sphcvt.grids.ugrid`) -> quality report (:mod:`~sphcvt.grids.quality`), optional WGS84
metrics (:mod:`~sphcvt.grids.ellipsoid`).  NetCDF libraries are imported only when writing.

MPAS pipelines: any mesh checked (:mod:`~sphcvt.grids.check`), regional meshes
(:mod:`~sphcvt.grids.regions`, :mod:`~sphcvt.grids.region`), culling (:mod:`~sphcvt.grids.cull`,
:mod:`~sphcvt.grids.subset`), METIS partitions (:mod:`~sphcvt.grids.partition`), named
resolutions (:mod:`~sphcvt.grids.presets`), planar meshes (:mod:`~sphcvt.grids.planar`).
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
from .check import check_mesh
from .cull import cull_mask, cull_mesh
from .partition import write_partitions
from .planar import planar_hex_mesh, planar_scvt
from .presets import preset
from .region import regional_mesh, regional_scvt

__all__ = [
    "MPAS_EARTH_RADIUS", "CellWidth", "quasi_uniform", "refined_circle", "refined_box",
    "from_lonlat_grid", "from_netcdf", "parse_length_km", "estimate_cell_count",
    "resolution_report", "Grid", "generate_grid", "starting_points", "polar_icosahedral",
    "MPASMesh", "build_mesh", "write_mpas", "read_mpas", "write_scrip", "write_ugrid",
    "check_invariants", "MeshInvariantError", "quality_fields", "quality_report",
    "write_quality_json", "check_mesh", "cull_mask", "cull_mesh", "write_partitions",
    "planar_hex_mesh", "planar_scvt", "preset", "regional_mesh", "regional_scvt",
]
