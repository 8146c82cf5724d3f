"""UGRID-1.0 file of a Voronoi mesh (for uxarray, xugrid, MDAL, ParaView ...).

A 2-d ``mesh_topology`` variable ``mesh`` with node (Voronoi vertex) and face (cell centre)
coordinates in degrees, ``face_node_connectivity`` counter-clockwise and padded with the fill
value ``-1``, ``edge_node_connectivity``, ``face_edge_connectivity``, ``face_face_connectivity``
and ``edge_face_connectivity`` (0-based, ``start_index = 0``), and the data variable
``mesh_face_area`` (m², exact spherical areas).
"""

from __future__ import annotations

import os

import numpy as np

from .._io import atomic_path

__all__ = ["write_ugrid", "FILL", "UGRID_FIELDS"]

#: the MPAS mesh variables a UGRID file is made from (what
#: :func:`sphcvt.grids.mpas.collect_mesh` keeps for :func:`write_ugrid`)
UGRID_FIELDS = ("latCell", "lonCell", "latVertex", "lonVertex", "latEdge", "lonEdge",
                "verticesOnCell", "edgesOnCell", "cellsOnCell", "verticesOnEdge",
                "cellsOnEdge", "areaCell")

#: fill value of the connectivity arrays
FILL = -1


def write_ugrid(mesh, path: str | os.PathLike, *, check: bool = True,
                format: str = "NETCDF4") -> dict:
    """Write a UGRID file (netCDF4), atomically, after checking the mesh invariants.

    ``mesh`` needs the variables :data:`UGRID_FIELDS` only, unless ``check`` (see
    :func:`sphcvt.grids.scrip.write_scrip`).

    Returns
    -------
    dict
        The invariant report (empty when ``check`` is false).
    """
    import netCDF4

    from .invariants import check_before_write

    from .scrip import require_lonlat_fields

    require_lonlat_fields(mesh, "UGRID", UGRID_FIELDS)
    from .mpas import netcdf_format

    format = netcdf_format(format, auto=False)
    report = check_before_write(mesh, check)
    f = mesh.fields
    with atomic_path(path, suffix=".nc") as tmp:
        with netCDF4.Dataset(tmp, "w", format=format) as ds:
            ds.Conventions = "CF-1.8 UGRID-1.0"
            ds.title = "sphcvt spherical centroidal Voronoi grid"
            ds.source = mesh.attrs.get("source", "sphcvt")
            ds.sphere_radius = float(mesh.radius)
            ds.createDimension("n_node", mesh.n_vertices)
            ds.createDimension("n_face", mesh.n_cells)
            ds.createDimension("n_edge", mesh.n_edges)
            ds.createDimension("n_max_face_nodes", mesh.max_edges)
            ds.createDimension("two", 2)
            topo = ds.createVariable("mesh", "i4")
            topo.cf_role = "mesh_topology"
            topo.long_name = "Topology of the spherical Voronoi mesh"
            topo.topology_dimension = np.int32(2)
            topo.node_coordinates = "node_lon node_lat"
            topo.face_coordinates = "face_lon face_lat"
            topo.edge_coordinates = "edge_lon edge_lat"
            topo.face_node_connectivity = "face_node_connectivity"
            topo.edge_node_connectivity = "edge_node_connectivity"
            topo.face_edge_connectivity = "face_edge_connectivity"
            topo.face_face_connectivity = "face_face_connectivity"
            topo.edge_face_connectivity = "edge_face_connectivity"
            topo.node_dimension = "n_node"
            topo.face_dimension = "n_face"
            topo.edge_dimension = "n_edge"
            topo.units = "1"

            def coord(name, dim, values, standard_name, units, long_name):
                var = ds.createVariable(name, "f8", (dim,))
                var[:] = values
                var.standard_name = standard_name
                var.units = units
                var.long_name = long_name

            lon = lambda a: (np.degrees(a) + 180.0) % 360.0 - 180.0  # noqa: E731
            coord("node_lon", "n_node", lon(f["lonVertex"]), "longitude", "degrees_east",
                  "longitude of the Voronoi vertices")
            coord("node_lat", "n_node", np.degrees(f["latVertex"]), "latitude", "degrees_north",
                  "latitude of the Voronoi vertices")
            coord("face_lon", "n_face", lon(f["lonCell"]), "longitude", "degrees_east",
                  "longitude of the cell centres (generators)")
            coord("face_lat", "n_face", np.degrees(f["latCell"]), "latitude", "degrees_north",
                  "latitude of the cell centres (generators)")
            coord("edge_lon", "n_edge", lon(f["lonEdge"]), "longitude", "degrees_east",
                  "longitude of the edge points")
            coord("edge_lat", "n_edge", np.degrees(f["latEdge"]), "latitude", "degrees_north",
                  "latitude of the edge points")

            def conn(name, dims, values, role, long_name):
                var = ds.createVariable(name, "i4", dims, fill_value=np.int32(FILL))
                var[:] = np.asarray(values).astype(np.int32)
                var.cf_role = role
                var.start_index = np.int32(0)
                var.units = "1"
                var.long_name = long_name

            conn("face_node_connectivity", ("n_face", "n_max_face_nodes"), f["verticesOnCell"],
                 "face_node_connectivity", "nodes of each face, counter-clockwise")
            conn("edge_node_connectivity", ("n_edge", "two"), f["verticesOnEdge"],
                 "edge_node_connectivity", "nodes of each edge")
            conn("face_edge_connectivity", ("n_face", "n_max_face_nodes"), f["edgesOnCell"],
                 "face_edge_connectivity", "edges of each face, counter-clockwise")
            conn("face_face_connectivity", ("n_face", "n_max_face_nodes"), f["cellsOnCell"],
                 "face_face_connectivity", "faces across each face edge")
            conn("edge_face_connectivity", ("n_edge", "two"), f["cellsOnEdge"],
                 "edge_face_connectivity", "the two faces of each edge")
            area = ds.createVariable("mesh_face_area", "f8", ("n_face",))
            area[:] = f["areaCell"]
            area.units = "m2"
            area.standard_name = "cell_area"
            area.long_name = "spherical area of each cell"
            area.mesh = "mesh"
            area.location = "face"
    return report
