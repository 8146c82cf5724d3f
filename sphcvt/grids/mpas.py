"""MPAS mesh (mesh_spec 1.0) from a spherical Voronoi diagram, and its NetCDF file.

All fields are built vectorised from the diagram's CSR arrays (no loop over cells).  In memory
indices are 0-based with ``-1`` padding; the file holds MPAS's 1-based indices with ``0``
padding.

Conventions (those of the MPAS mesh specification and MPAS-Tools' mesh converter)
------------------------------------------------------------------------------------
* ``cellsOnEdge(1) -> cellsOnEdge(2)`` is the positive normal direction ``n`` of an edge and
  ``verticesOnEdge(1) -> verticesOnEdge(2)`` its positive tangent ``t = k × n`` (k the outward
  unit normal of the sphere): ``(x_c2 - x_c1) × (x_v2 - x_v1) · k > 0``.
* ``edgesOnCell``, ``verticesOnCell``, ``cellsOnCell`` run counter-clockwise seen from outside;
  ``cellsOnCell(j)`` lies across ``edgesOnCell(j)`` and ``verticesOnCell(j)`` is the
  counter-clockwise end of ``edgesOnCell(j)`` (shared with ``edgesOnCell(j+1)``).
* ``edgesOnVertex`` and ``cellsOnVertex`` run counter-clockwise; ``cellsOnVertex(j)`` lies
  between ``edgesOnVertex(j)`` and ``edgesOnVertex(j+1)``, and ``kiteAreasOnVertex(j)`` is the
  area of the kite (vertex, edge j, cell j, edge j+1).
* The edge point ``x_e`` is where the arc between the two cell centres meets the Voronoi edge's
  great circle, i.e. the midpoint of the two centres.
* ``angleEdge`` is the angle of the positive normal ``n`` from local east, counter-clockwise
  (equivalently of ``t`` from local north), computed from exact tangent vectors at ``x_e``:
  ``atan2(n · north, n · east)``.  This is accurate everywhere, the poles included (MPAS-Tools
  uses the latitude difference of the edge's vertices, which loses accuracy there).
* Areas are exact signed spherical areas: ``areaTriangle`` is the Delaunay triangle of the
  three cell centres, and the kites of a vertex sum to it exactly, while the kites of a cell sum
  to ``areaCell``, also when a Delaunay triangle is obtuse (MPAS-Tools' unsigned l'Huilier
  areas do not).
* ``weightsOnEdge`` are the TRiSK weights of Thuburn et al. (2009, J. Comput. Phys.
  228:8321) with ``R_{i,v}`` = kite area / cell area, in MPAS's layout: for edge ``e`` the edges
  of ``cellsOnEdge(1)`` after ``e`` counter-clockwise, then those of ``cellsOnEdge(2)``;
  ``weightsOnEdge = ±(1/2 - Σ R) dvEdge(e') / dcEdge(e)`` (:mod:`sphcvt.grids.trisk`, shared
  with the planar meshes).
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import os
from dataclasses import dataclass, field

import numpy as np

from .. import __version__
from ..sphere.voronoi import SphereVoronoi
from .._io import atomic_path
from .._validate import as_flag
from ..errors import InputError
from .mpas_fields import CHUNK, DiagramFields, east_north, index_dtype
from .netcdf_guard import check_netcdf_sizes

__all__ = ["MPASMesh", "build_mesh", "write_mpas", "export_mpas", "collect_mesh", "read_mpas", "east_north",
           "FIELDS", "MESH_SPEC", "choose_format", "scale_mesh", "for_target", "default_filename",
           "TARGETS", "CDF5_MIN_CELLS"]

MESH_SPEC = "1.0"

# name -> (dimensions, kind, units, long_name); kind "index" is written 1-based (0 padding)
FIELDS: dict[str, tuple[tuple[str, ...], str, str, str]] = {
    "latCell": (("nCells",), "f8", "radians", "latitude of cell centres"),
    "lonCell": (("nCells",), "f8", "radians", "longitude of cell centres, in [0, 2 pi)"),
    "xCell": (("nCells",), "f8", "m", "Cartesian x of cell centres"),
    "yCell": (("nCells",), "f8", "m", "Cartesian y of cell centres"),
    "zCell": (("nCells",), "f8", "m", "Cartesian z of cell centres"),
    "indexToCellID": (("nCells",), "index", "1", "global cell index (1-based)"),
    "latEdge": (("nEdges",), "f8", "radians", "latitude of edge points"),
    "lonEdge": (("nEdges",), "f8", "radians", "longitude of edge points, in [0, 2 pi)"),
    "xEdge": (("nEdges",), "f8", "m", "Cartesian x of edge points"),
    "yEdge": (("nEdges",), "f8", "m", "Cartesian y of edge points"),
    "zEdge": (("nEdges",), "f8", "m", "Cartesian z of edge points"),
    "indexToEdgeID": (("nEdges",), "index", "1", "global edge index (1-based)"),
    "latVertex": (("nVertices",), "f8", "radians", "latitude of Voronoi vertices"),
    "lonVertex": (("nVertices",), "f8", "radians", "longitude of Voronoi vertices, in [0, 2 pi)"),
    "xVertex": (("nVertices",), "f8", "m", "Cartesian x of Voronoi vertices"),
    "yVertex": (("nVertices",), "f8", "m", "Cartesian y of Voronoi vertices"),
    "zVertex": (("nVertices",), "f8", "m", "Cartesian z of Voronoi vertices"),
    "indexToVertexID": (("nVertices",), "index", "1", "global vertex index (1-based)"),
    "nEdgesOnCell": (("nCells",), "i4", "1", "number of edges of each cell"),
    "cellsOnCell": (("nCells", "maxEdges"), "index", "1",
                    "cells across edgesOnCell, counter-clockwise (1-based, 0 = none)"),
    "edgesOnCell": (("nCells", "maxEdges"), "index", "1",
                    "edges of each cell, counter-clockwise (1-based, 0 = none)"),
    "verticesOnCell": (("nCells", "maxEdges"), "index", "1",
                       "vertices of each cell, counter-clockwise; vertex j ends edge j "
                       "(1-based, 0 = none)"),
    "cellsOnEdge": (("nEdges", "TWO"), "index", "1",
                    "the two cells of each edge; the normal points from the first to the second"),
    "verticesOnEdge": (("nEdges", "TWO"), "index", "1",
                       "the two vertices of each edge; the tangent k x n points from the first "
                       "to the second"),
    "nEdgesOnEdge": (("nEdges",), "i4", "1", "number of edges used in the TRiSK reconstruction"),
    "edgesOnEdge": (("nEdges", "maxEdges2"), "index", "1",
                    "edges of cellsOnEdge(1) then cellsOnEdge(2), counter-clockwise after the "
                    "edge (1-based, 0 = none)"),
    "weightsOnEdge": (("nEdges", "maxEdges2"), "f8", "1",
                      "TRiSK tangential reconstruction weights (Thuburn et al. 2009)"),
    "cellsOnVertex": (("nVertices", "vertexDegree"), "index", "1",
                      "cells around each vertex, counter-clockwise; cell j lies between edges "
                      "j and j+1 (1-based)"),
    "edgesOnVertex": (("nVertices", "vertexDegree"), "index", "1",
                      "edges around each vertex, counter-clockwise (1-based)"),
    "areaCell": (("nCells",), "f8", "m^2", "area of each Voronoi cell (spherical on a sphere)"),
    "areaTriangle": (("nVertices",), "f8", "m^2",
                     "area of the Delaunay triangle of each vertex (spherical on a sphere)"),
    "kiteAreasOnVertex": (("nVertices", "vertexDegree"), "f8", "m^2",
                          "signed area of the kite (vertex, edge j, cell j, edge j+1)"),
    "dcEdge": (("nEdges",), "f8", "m", "distance between the two cell centres (great-circle on a sphere)"),
    "dvEdge": (("nEdges",), "f8", "m", "length of the Voronoi edge (great-circle on a sphere)"),
    "angleEdge": (("nEdges",), "f8", "radians",
                  "angle of the edge normal from local east, counter-clockwise"),
    "meshDensity": (("nCells",), "f8", "1", "SCVT density at cell centres, maximum 1"),
    # quality fields written by MPAS-Tools' converter (filled by sphcvt.grids.quality)
    "cellQuality": (("nCells",), "f8", "1", "min dvEdge / max dvEdge of each cell"),
    "gridSpacing": (("nCells",), "f8", "m", "mean dcEdge of each cell"),
    "triangleQuality": (("nVertices",), "f8", "1", "min dcEdge / max dcEdge of each triangle"),
    "triangleAngleQuality": (("nVertices",), "f8", "1",
                             "min / max angle of each Delaunay triangle (spherical on a sphere)"),
    "obtuseTriangle": (("nVertices",), "i4", "1",
                       "1 where the Delaunay triangle has an angle above 90 degrees"),
    # optional WGS84 metrics (sphcvt.grids.ellipsoid)
    "areaCellEllipsoid": (("nCells",), "f8", "m^2",
                          "geodesic polygon area of each cell on the WGS84 ellipsoid"),
    "dcEdgeEllipsoid": (("nEdges",), "f8", "m", "geodesic distance between cell centres on WGS84"),
    "dvEdgeEllipsoid": (("nEdges",), "f8", "m", "geodesic length of each edge on WGS84"),
    # boundary fields (all 0 on a global mesh; see sphcvt.grids.subset)
    "boundaryVertex": (("nVertices",), "i4", "1",
                       "1 where a vertex touches a missing (culled or outside) cell"),
    "boundaryEdge": (("nEdges",), "i4", "1", "1 where an edge has only one cell"),
    "boundaryCell": (("nCells",), "i4", "1",
                     "1 where a cell has a missing neighbour (lies on the mesh boundary)"),
    # MPAS-Limited-Area's boundary masks of regional meshes (sphcvt.grids.region)
    "bdyMaskCell": (("nCells",), "i4", "1",
                    "0 inside, 1-5 relaxation layers, 6-7 specified layers (MPAS-A LAM)"),
    "bdyMaskEdge": (("nEdges",), "i4", "1",
                    "least bdyMaskCell of the edge's regional cells"),
    "bdyMaskVertex": (("nVertices",), "i4", "1",
                      "least bdyMaskCell of the vertex's regional cells"),
}

#: MPAS's limit of the CDF-2 (64-bit offset) format: MPAS-Limited-Area and MPAS-Tools switch to
#: CDF-5 from this many cells
CDF5_MIN_CELLS = 2_000_000

#: CDF-2 limits: a fixed-size variable holds < 4 GiB, and no dimension may exceed 2**31 - 1
_CDF2_MAX_VAR_BYTES = 2**32 - 4
_CDF2_MAX_DIM = 2**31 - 1


#: the dimensions a carried variable is cut along (at most one of them per variable)
MESH_DIMS = ("nCells", "nEdges", "nVertices")
#: dimensions of the mesh's own index arrays: a variable on them holds indices or per-slot
#: values that a cut would have to renumber, so it is not carried
_SLOT_DIMS = ("maxEdges", "maxEdges2", "vertexDegree", "TWO")


@dataclass
class CarriedVariable:
    """A variable of a mesh file that is not a mesh field, as read (``data`` in the file's
    type, fill values as stored).

    Attributes
    ----------
    dims : tuple of str
    data : ndarray
    attrs : dict
        Its attributes (``_FillValue`` included).
    """

    dims: tuple
    data: np.ndarray
    attrs: dict = field(default_factory=dict)

    def rows(self, keep: dict) -> "CarriedVariable":
        """The variable with, along its mesh dimension, the rows ``keep[dim]`` only."""
        for axis, d in enumerate(self.dims):
            if d in keep:
                return CarriedVariable(self.dims, np.take(self.data, keep[d], axis=axis),
                                       dict(self.attrs))
        return CarriedVariable(self.dims, self.data, dict(self.attrs))


@dataclass
class MPASMesh:
    """An MPAS mesh in memory (0-based indices, ``-1`` padding).

    Attributes
    ----------
    radius : float
        Sphere radius (m).
    fields : dict of str -> ndarray
        The variables of :data:`FIELDS` (those computed), named as in MPAS.
    attrs : dict
        Global attributes.
    read_from : str or None
        The file it was read from (:func:`read_mpas`; None for a mesh built here).  A mesh
        read from a file is checked before writing as ``sphcvt check`` checks files (another
        tool's conventions: NCAR's repeated padding, MPAS-Tools' float32 metrics), a mesh
        built here by its own invariants (:func:`~sphcvt.grids.invariants.check_before_write`).
    carried : dict of str -> CarriedVariable
        The file's other variables (a model's static or initial fields, ``xtime``, masks),
        read with ``read_mpas(..., carry=True)``: cuts keep their rows of the kept cells,
        edges and vertices, and :func:`write_mpas` writes them after the mesh.
    """

    radius: float
    fields: dict = field(default_factory=dict)
    attrs: dict = field(default_factory=dict)
    read_from: str | None = None
    carried: dict = field(default_factory=dict)
    #: the variables ``read_mpas(..., carry=True)`` did not carry, as ``name(dim, ...)``
    #: (per-slot values or indices a cut would have to renumber, strings, empty variables)
    not_carried: tuple = ()

    def __getitem__(self, name: str) -> np.ndarray:
        return self.fields[name]

    def __contains__(self, name: str) -> bool:
        return name in self.fields

    def _rows(self, names: tuple[str, ...]) -> int:
        """Rows of the first of ``names`` held (a mesh may hold a few variables only, see
        :func:`collect_mesh`)."""
        for name in names:
            if name in self.fields:
                return int(len(self.fields[name]))
        raise KeyError(f"the mesh holds none of {names}")

    @property
    def n_cells(self) -> int:
        return self._rows(("areaCell", "nEdgesOnCell", "latCell", "xCell", "verticesOnCell",
                           "cellsOnCell", "edgesOnCell"))

    @property
    def n_edges(self) -> int:
        return self._rows(("dcEdge", "cellsOnEdge", "verticesOnEdge", "latEdge", "xEdge"))

    @property
    def n_vertices(self) -> int:
        return self._rows(("areaTriangle", "cellsOnVertex", "edgesOnVertex", "latVertex",
                           "xVertex"))

    @property
    def on_unit_sphere(self) -> bool:
        """A spherical mesh of radius 1 (to 1e-6): NCAR's ``x1`` grids, MPAS-A's input."""
        return bool(self.on_sphere and abs(float(self.radius) - 1.0) < 1e-6)

    @property
    def max_edges(self) -> int:
        for name in ("edgesOnCell", "verticesOnCell", "cellsOnCell"):
            if name in self.fields:
                return int(self.fields[name].shape[1])
        raise KeyError("the mesh holds none of edgesOnCell, verticesOnCell, cellsOnCell")

    @property
    def cell_xyz(self) -> np.ndarray:
        """(nCells, 3) cell centres (m)."""
        f = self.fields
        return np.stack([f["xCell"], f["yCell"], f["zCell"]], axis=1)

    @property
    def vertex_xyz(self) -> np.ndarray:
        """(nVertices, 3) Voronoi vertices (m)."""
        f = self.fields
        return np.stack([f["xVertex"], f["yVertex"], f["zVertex"]], axis=1)

    @property
    def edge_xyz(self) -> np.ndarray:
        """(nEdges, 3) edge points (m); a file without ``xEdge/yEdge/zEdge`` gets MPAS's
        definition, the midpoint of the two cell centres (on the sphere: projected to it),
        or of the edge's two vertices where it has one cell."""
        f = self.fields
        if all(k in f for k in ("xEdge", "yEdge", "zEdge")):
            return np.stack([f["xEdge"], f["yEdge"], f["zEdge"]], axis=1)
        X, V = self.cell_xyz, self.vertex_xyz
        coe, voe = f["cellsOnEdge"], f["verticesOnEdge"]
        both = (coe >= 0).all(axis=1)
        mid = 0.5 * (V[np.maximum(voe[:, 0], 0)] + V[np.maximum(voe[:, 1], 0)])
        mid[both] = 0.5 * (X[coe[both, 0]] + X[coe[both, 1]])
        if self.on_sphere:
            r = float(np.mean(np.linalg.norm(X, axis=1)))
            mid *= r / np.linalg.norm(mid, axis=1, keepdims=True)
        return mid

    @property
    def on_sphere(self) -> bool:
        """True for a spherical mesh (``on_a_sphere = "YES"``), False for a planar one."""
        return str(self.attrs.get("on_a_sphere", "YES")).strip().upper() != "NO"

    @property
    def is_global(self) -> bool:
        """True when every cell has all its neighbours (no culled or outside cells) and the
        mesh is spherical, i.e. the mesh tiles the whole sphere."""
        if not self.on_sphere:
            return False
        f = self.fields
        return bool((f["cellsOnEdge"] >= 0).all() and (f["cellsOnVertex"] >= 0).all())

    def summary(self) -> dict:
        """Counts and totals."""
        f = self.fields
        return {"nCells": self.n_cells, "nEdges": self.n_edges, "nVertices": self.n_vertices,
                "maxEdges": self.max_edges, "sphere_radius": self.radius,
                "area_total": float(f["areaCell"].sum())}

    def copy(self) -> "MPASMesh":
        """A deep copy (arrays and attributes)."""
        return MPASMesh(radius=self.radius,
                        fields={k: np.array(v, copy=True) for k, v in self.fields.items()},
                        attrs=dict(self.attrs), read_from=self.read_from,
                        carried={k: CarriedVariable(v.dims, np.array(v.data, copy=True),
                                                    dict(v.attrs))
                                 for k, v in self.carried.items()})


def build_mesh(diagram: SphereVoronoi, *, density=None, width=None, quality: bool = True,
               ellipsoid: bool = False, history: str | None = None,
               chunk: int = CHUNK) -> MPASMesh:
    """All MPAS mesh fields of a spherical Voronoi diagram.

    Parameters
    ----------
    diagram : SphereVoronoi
        The grid; its radius is the sphere radius (m for Earth grids).
    density : optional
        The SCVT density (anything :func:`sphcvt.density.as_density` takes) for ``meshDensity``.
    width : CellWidth, optional
        Target width; its density ``(h_min / h)^4`` is used when ``density`` is None.
    quality : bool, optional
        Add MPAS-Tools' quality fields (cellQuality, gridSpacing, triangleQuality,
        triangleAngleQuality, obtuseTriangle).
    ellipsoid : bool, optional
        Add WGS84 geodesic cell areas and edge lengths (``*Ellipsoid``, geographiclib; slow
        for large grids: pure Python per cell and edge).
    history : str, optional
        The ``history`` attribute (default: who made it and when).
    chunk : int, optional
        Rows computed at a time (:class:`~sphcvt.grids.mpas_fields.DiagramFields`); the
        fields do not depend on it.

    Returns
    -------
    MPASMesh
        Indices int32 (int64 beyond ``2**31 - 1`` elements).  To write a large mesh without
        holding it, use :func:`export_mpas`.
    """
    ellipsoid = as_flag(ellipsoid, name="ellipsoid")
    if density is not None and width is not None:
        raise InputError("density and width were both given: give one (the width is used "
                         "only for its density (h_min / h)^4 here)")
    src = DiagramFields(diagram, density=density, width=width, quality=quality, chunk=chunk)
    keep = _Collector(src.dims)
    for piece in src.pieces():
        keep(piece)
    mesh = keep.mesh(src.radius, {})
    f = mesh.fields
    del src, keep
    if ellipsoid:
        from .ellipsoid import ellipsoid_metrics

        f.update(ellipsoid_metrics(mesh))
    mesh.attrs = _mesh_attrs(diagram, history)
    return mesh


def cell_graph_mesh(diagram: SphereVoronoi) -> MPASMesh:
    """An :class:`MPASMesh` holding only the cell graph of a diagram (``nEdgesOnCell``,
    ``cellsOnCell``, ``areaCell``): what :func:`sphcvt.grids.partition.write_partitions` reads,
    at ~40 B per cell instead of the whole mesh."""
    from .mpas_fields import _pad

    itype = index_dtype(diagram.n_cells, diagram.n_edges, diagram.n_vertices)
    sizes = diagram.cell_sizes
    coc = _pad(diagram.cell_ptr, diagram.cell_neighbors, int(sizes.max()), itype)
    return MPASMesh(radius=float(diagram.radius),
                    fields={"nEdgesOnCell": sizes.astype(itype), "cellsOnCell": coc,
                            "areaCell": diagram.areas})


def release_memory() -> None:
    """Hand memory freed by the last large computation back to the operating system
    (glibc's ``malloc_trim``; elsewhere a no-op).  NumPy's row pieces of a few MB come from the
    C heap, whose freed blocks glibc keeps: without this the export's pieces stay resident."""
    import gc

    gc.collect()
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def _rescaled_id(file_id: str, radius: float) -> str:
    """The ``file_id`` of a mesh identified by ``file_id`` written on the sphere of ``radius``:
    another file, so another identifier (the same for the same mesh and radius, however it
    was scaled there)."""
    return hashlib.sha1(f"{file_id}@{float(radius)!r}".encode()).hexdigest()[:10]


def _mesh_attrs(diagram: SphereVoronoi, history: str | None, radius: float | None = None) -> dict:
    digest = hashlib.sha1(np.ascontiguousarray(diagram.points).tobytes()).hexdigest()[:10]
    if radius is not None and float(radius) != float(diagram.radius):
        digest = _rescaled_id(digest, radius)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    return {
        "on_a_sphere": "YES",
        "sphere_radius": float(diagram.radius if radius is None else radius),
        "is_periodic": "NO",
        "mesh_spec": MESH_SPEC,
        "Conventions": "MPAS",
        "source": f"sphcvt {__version__}",
        "file_id": digest,
        "history": history or f"{stamp}: created by sphcvt {__version__} (SCVT, "
                              f"{diagram.n_cells} cells)",
    }


# ==================================================================================== file I/O
def _dims(mesh: MPASMesh) -> dict[str, int]:
    return {"nCells": mesh.n_cells, "nEdges": mesh.n_edges, "nVertices": mesh.n_vertices,
            "maxEdges": mesh.max_edges, "maxEdges2": 2 * mesh.max_edges, "TWO": 2,
            "vertexDegree": 3}


def _index_type(dims: dict[str, int]) -> str:
    """The file type of the index variables: ``i4`` (MPAS's), ``i8`` where a count passes
    ``2**31 - 1`` (CDF-5 or NetCDF-4 only)."""
    big = max(int(dims[k]) for k in ("nCells", "nEdges", "nVertices"))
    return "i4" if index_dtype(big) == np.int32 else "i8"


def _var_bytes(dims: dict[str, int], names) -> dict[str, int]:
    """Bytes of each variable of :data:`FIELDS` named in ``names`` for dimension sizes ``dims``."""
    out = {}
    wide = _index_type(dims) == "i8"
    for name in names:
        vdims, kind, _, _ = FIELDS[name]
        size = 8 if kind == "f8" or (kind == "index" and wide) else 4
        for d in vdims:
            size *= int(dims[d])
        out[name] = size
    return out


def cdf2_fits(dims: dict[str, int], names=None) -> bool:
    """Whether CDF-2 can hold an MPAS mesh of dimension sizes ``dims``: no dimension beyond
    ``2**31 - 1`` and no variable of 4 GiB or more (``names`` as in :func:`choose_format`)."""
    names = list(FIELDS) if names is None else [n for n in names if n in FIELDS]
    if max(int(v) for v in dims.values()) > _CDF2_MAX_DIM:
        return False
    sizes = _var_bytes(dims, names)
    return not (sizes and max(sizes.values()) >= _CDF2_MAX_VAR_BYTES)


#: the netCDF4 format names the writers take (besides ``"auto"``)
NETCDF_FORMATS = ("NETCDF3_CLASSIC", "NETCDF3_64BIT_OFFSET", "NETCDF3_64BIT_DATA", "NETCDF4",
                  "NETCDF4_CLASSIC")


def netcdf_format(format, *, auto: bool = True) -> str:
    """``format`` checked against :data:`NETCDF_FORMATS` (and ``"auto"`` where ``auto``), or
    an :class:`~sphcvt.errors.InputError` naming it."""
    allowed = (("auto",) if auto else ()) + NETCDF_FORMATS
    if not isinstance(format, str) or format not in allowed:
        raise InputError(f"format must be one of {allowed}, got {format!r}")
    return format


def choose_format(dims: dict[str, int], names=None) -> str:
    """The NetCDF format for an MPAS mesh of dimension sizes ``dims``.

    CDF-2 (``"NETCDF3_64BIT_OFFSET"``, what MPAS reads by default) unless the mesh has at least
    :data:`CDF5_MIN_CELLS` cells, a dimension beyond ``2**31 - 1`` or a variable of 4 GiB or
    more (which CDF-2 cannot hold: the limit MPAS-Tools' converter runs into at ~111M edges,
    ``edgesOnEdge`` and ``weightsOnEdge``); then CDF-5 (``"NETCDF3_64BIT_DATA"``).

    Parameters
    ----------
    dims : dict of str -> int
        ``nCells``, ``nEdges``, ``nVertices``, ``maxEdges``, ``maxEdges2``, ``TWO``,
        ``vertexDegree``.
    names : iterable of str, optional
        The variables to be written (default: every variable of :data:`FIELDS`).
    """
    if int(dims["nCells"]) >= CDF5_MIN_CELLS or not cdf2_fits(dims, names):
        return "NETCDF3_64BIT_DATA"
    return "NETCDF3_64BIT_OFFSET"


#: lengths (metres) and areas (m²) rescaled by :func:`scale_mesh`
_LENGTHS = ("xCell", "yCell", "zCell", "xEdge", "yEdge", "zEdge", "xVertex", "yVertex",
            "zVertex", "dcEdge", "dvEdge", "gridSpacing")
_AREAS = ("areaCell", "areaTriangle", "kiteAreasOnVertex")

#: the models sphcvt writes for, and the sphere each expects its grid file on
TARGETS = ("atmosphere", "ocean")


def scale_mesh(mesh: MPASMesh, radius: float) -> MPASMesh:
    """A copy of a spherical mesh on the sphere of ``radius``: lengths × r, areas × r².

    The WGS84 fields (``*Ellipsoid``), which are not lengths on the mesh's sphere, are dropped
    when the radius changes.
    """
    if not mesh.on_sphere:
        raise InputError("scale_mesh needs a spherical mesh (on_a_sphere = YES)")
    from .._validate import sphere_radius

    radius = sphere_radius(radius)
    out = mesh.copy()
    r = radius / float(mesh.radius)
    if r == 1.0:
        return out
    for k in _LENGTHS:
        if k in out.fields:
            out.fields[k] = out.fields[k] * r
    for k in _AREAS:
        if k in out.fields:
            out.fields[k] = out.fields[k] * (r * r)
    for k in ("areaCellEllipsoid", "dcEdgeEllipsoid", "dvEdgeEllipsoid"):
        out.fields.pop(k, None)
    out.radius = radius
    out.attrs["sphere_radius"] = radius
    if "file_id" in out.attrs:
        out.attrs["file_id"] = _rescaled_id(str(out.attrs["file_id"]), radius)
    return out


def for_target(mesh: MPASMesh, target: str | None) -> MPASMesh:
    """The mesh as a model expects it.

    ``"atmosphere"``: MPAS-Atmosphere's ``init_atmosphere`` reads grid files on the **unit
    sphere** (``sphere_radius = 1``, as NCAR's ``x1.N.grid.nc``) and scales them by its own
    ``sphere_radius``; ``"ocean"``: MPAS-Ocean reads the lengths in metres on the Earth's
    sphere, i.e. the mesh as built (default radius 6,371,229 m; give another with ``--radius``),
    and a mesh on the unit sphere scaled to 6,371,229 m.  ``None`` leaves the mesh as it is.
    """
    if target is None:
        return mesh
    if target not in TARGETS:
        raise InputError(f"target must be one of {TARGETS}, got {target!r}")
    if target == "atmosphere" and mesh.on_sphere:
        return scale_mesh(mesh, 1.0)
    if target == "ocean" and mesh.on_unit_sphere:
        # a unit-sphere mesh (NCAR's x1 grids, or one written for the atmosphere): metres
        from .resolution import MPAS_EARTH_RADIUS

        return scale_mesh(mesh, MPAS_EARTH_RADIUS)
    return mesh


def default_filename(mesh: MPASMesh, target: str | None = None) -> str:
    """The file name each model's tools give such a mesh.

    Atmosphere: ``x1.<nCells>.grid.nc`` (NCAR's quasi-uniform and regional-refinement meshes);
    ocean: ``base_mesh.nc`` for a global mesh and ``culled_mesh.nc`` for a culled one (the
    names of MPAS-Tools' and compass's steps); otherwise ``mesh.nc``.
    """
    if target == "atmosphere":
        return f"x1.{mesh.n_cells}.grid.nc"
    if target == "ocean":
        return "base_mesh.nc" if mesh.is_global else "culled_mesh.nc"
    if target is not None:
        raise InputError(f"target must be one of {TARGETS}, got {target!r}")
    return "mesh.nc"


def required_attrs(mesh: MPASMesh) -> dict:
    """The mesh's global attributes with those the MPAS mesh specification requires set from
    the mesh itself: ``on_a_sphere`` and ``sphere_radius`` (0 on a plane) always -- a file
    another tool wrote may lack them or carry a stale radius -- and ``is_periodic`` ("NO") and
    ``mesh_spec`` where missing (MPAS-Tools' readers, e.g. ``scrip_from_mpas``, open them
    first)."""
    attrs = dict(mesh.attrs)
    attrs["on_a_sphere"] = "YES" if mesh.on_sphere else "NO"
    attrs["sphere_radius"] = float(mesh.radius) if mesh.on_sphere else 0.0
    attrs.setdefault("is_periodic", "NO")
    attrs.setdefault("mesh_spec", MESH_SPEC)
    return attrs


def write_mpas(mesh: MPASMesh, path: str | os.PathLike, *, check: bool = True,
               format: str = "auto") -> dict:
    """Write an MPAS mesh NetCDF file (netCDF4), atomically, after checking its invariants.

    The file has MPAS's dimensions plus the unlimited ``Time`` dimension (as MPAS-Tools'
    converter and NCAR's grids), 1-based indices with ``0`` padding, and the global
    attributes ``on_a_sphere``, ``sphere_radius``, ``is_periodic`` (and ``x_period``,
    ``y_period`` on periodic planar meshes), ``mesh_spec``, ``Conventions``, ``source``,
    ``file_id`` and ``history``.  The bytes depend only on the mesh (no time stamp is added),
    so the same mesh always gives the same file.

    Parameters
    ----------
    mesh : MPASMesh
        The mesh (:func:`build_mesh`, or a regional / culled / planar mesh).
    path : str or path
        Output file.
    check : bool, optional
        Check the mesh first and raise on failure: the global invariants of
        :func:`sphcvt.grids.invariants.check_invariants` for a global spherical mesh, the
        errors of :func:`sphcvt.grids.check.check_mesh` for any other mesh.
    format : str, optional
        ``"auto"`` (:func:`choose_format`: CDF-2, or CDF-5 for large meshes) or a netCDF4
        format name.

    Returns
    -------
    dict
        The check report (empty when ``check`` is false).
    """
    if not isinstance(mesh, MPASMesh):
        raise TypeError(f"mesh must be an MPASMesh, got {type(mesh).__name__}")
    from .invariants import check_before_write

    format = netcdf_format(format)
    report = check_before_write(mesh, check)
    dims = _dims(mesh)
    if format == "auto":
        format = choose_format(dims, mesh.fields)
    names = [n for n in FIELDS if n in mesh.fields]
    carried = {k: _for_format(v, format, k) for k, v in mesh.carried.items()}
    with atomic_path(path, suffix=".nc") as tmp:
        with _mesh_file(tmp, format, dims, required_attrs(mesh), names, carried) as variables:
            for name in names:
                _put(variables[name], name, mesh.fields[name])
            for name, cv in carried.items():
                variables[name][:] = cv.data
    return report


def _put(var, name: str, data, start: int | None = None, stop: int | None = None) -> None:
    """Write rows ``start:stop`` (default all) of variable ``name`` in the file's type and
    convention (indices 1-based, ``0`` padding)."""
    kind = FIELDS[name][1]
    data = np.asarray(data)
    if kind == "index":
        values = np.add(data, 1, dtype=var.dtype)  # -1 -> 0
    elif kind == "i4":
        values = data.astype(np.int32, copy=False)
    else:
        values = data.astype(float, copy=False)
    if start is None:
        var[:] = values
    else:
        var[start:stop] = values


def _classic(format: str) -> bool:
    """Whether a netCDF format is CDF-1 or CDF-2 (no 64-bit or unsigned integers)."""
    return format.startswith("NETCDF3") and format != "NETCDF3_64BIT_DATA"


def _carried_type(dtype: np.dtype, format: str):
    """A carried variable's type in the file: its own, or in a classic (CDF-1/2) file the
    next signed type that holds its values (checked by :func:`_in_type` when written)."""
    dtype = np.dtype(dtype)
    if dtype.kind == "S":
        return np.dtype("S1")
    if dtype.kind == "b":
        return np.dtype("i1")
    if _classic(format) and dtype.kind in "iu":
        if dtype.itemsize == 8 or dtype == np.uint32:
            return np.dtype("i4")
        if dtype.kind == "u":
            return np.dtype({1: "i2", 2: "i4"}[dtype.itemsize])
    return dtype


def _in_type(values: np.ndarray, dtype, name: str, what: str) -> np.ndarray:
    """``values`` in ``dtype``; an integer beyond its range is refused naming the variable
    (a fill value wrapped into range would mark good entries missing)."""
    values = np.asarray(values)
    dtype = np.dtype(dtype)
    if dtype.kind == "i" and values.dtype.kind in "iub" and values.size and (
            values.min() < np.iinfo(dtype).min or values.max() > np.iinfo(dtype).max):
        raise InputError(f"carried variable {name}: its {what} ({values.dtype}) holds values "
                         f"beyond {dtype}, which this file format holds; write NETCDF4")
    return values.astype(dtype) if values.dtype != dtype and dtype.kind != "S" else values


def _classic_attr(value, format: str, name: str, key: str):
    """An attribute in a type the format holds (CF's ``flag_values`` are often uint8)."""
    arr = np.asarray(value)
    if _classic(format) and arr.dtype.kind in "iu" and (arr.dtype.itemsize == 8
                                                         or arr.dtype.kind == "u"):
        return _in_type(arr, _carried_type(arr.dtype, format), name, f"attribute {key}")
    return value


def _for_format(cv: "CarriedVariable", format: str, name: str) -> "CarriedVariable":
    """A carried variable with its values, fill value and attributes in types ``format``
    holds.  netCDF's default fill of the variable's own type (xarray writes it) becomes the
    default fill of the new type, in the values too; another fill value or value beyond the
    new type is refused naming the variable."""
    import netCDF4

    dtype = _carried_type(cv.data.dtype, format)
    data = cv.data
    attrs = dict(cv.attrs)
    if dtype != data.dtype and dtype.kind == "i":
        fill = attrs.get("_FillValue")
        default = netCDF4.default_fillvals.get(data.dtype.str[1:])
        if fill is not None and default is not None and np.asarray(fill).ravel()[0] == default:
            new = netCDF4.default_fillvals[dtype.str[1:]]
            data = np.where(data == default, new, data)
            attrs["_FillValue"] = np.asarray(new, dtype=dtype)
        elif fill is not None:
            attrs["_FillValue"] = _in_type(np.asarray(fill).ravel()[:1], dtype, name,
                                           "_FillValue")[0]
    data = _in_type(data, dtype, name, "values")
    attrs = {k: _classic_attr(v, format, name, k) for k, v in attrs.items()}
    return CarriedVariable(cv.dims, data, attrs)


@contextlib.contextmanager
def _mesh_file(tmp: str, format: str, dims: dict[str, int], attrs: dict, names: list[str],
               carried: dict | None = None):
    """A new MPAS mesh file with its dimensions, attributes and variables defined in one
    define phase, fill off; yields ``name -> variable`` (closed on exit).  ``carried``
    variables (:class:`CarriedVariable`) are defined after the mesh's, with their own
    dimensions, type and attributes (:func:`_for_format` gives types the format holds)."""
    nc_int = _index_type(dims)
    ds = _one_define_phase_dataset()(tmp, "w", format=format)
    variables = {}
    try:
        ds.set_fill_off()  # every variable is written whole: no pre-fill pass
        _DEFINING.add(id(ds))  # one define phase (see _one_define_phase_dataset)
        ds._redef()
        for name, size in dims.items():
            ds.createDimension(name, size)
        ds.createDimension("Time", None)
        for key, value in attrs.items():
            ds.setncattr(key, value)
        for name in names:
            vdims, kind, units, long_name = FIELDS[name]
            var = ds.createVariable(name, {"f8": "f8", "i4": "i4"}.get(kind, nc_int), vdims)
            var.units = units
            var.long_name = long_name
            variables[name] = var
        for name, cv in (carried or {}).items():
            for d, size in zip(cv.dims, cv.data.shape):
                if d not in ds.dimensions:
                    ds.createDimension(d, size)
                elif not ds.dimensions[d].isunlimited() and len(ds.dimensions[d]) != size:
                    raise InputError(f"carried variable {name} has {size} entries along {d}, "
                                     f"the mesh {len(ds.dimensions[d])}")
            vattrs = dict(cv.attrs)
            fill = vattrs.pop("_FillValue", None)
            var = ds.createVariable(name, cv.data.dtype, cv.dims, fill_value=fill)
            var.setncatts(vattrs)
            variables[name] = var
        _DEFINING.discard(id(ds))
        ds._enddef()
        yield variables
    finally:
        _DEFINING.discard(id(ds))
        if ds.isopen():
            ds.close()
        variables.clear()
        with _quiet_dealloc():
            del ds


class _FieldStream:
    """The pieces of :class:`~sphcvt.grids.mpas_fields.DiagramFields` with the invariant checks
    and the quality report's parts fed on the way: what :func:`export_mpas` and
    :func:`collect_mesh` share."""

    def __init__(self, diagram: SphereVoronoi, *, density, width, quality: bool, check: bool,
                 report: bool, chunk: int) -> None:
        from .invariants import InvariantChecks
        from .quality import QualityParts

        if not isinstance(diagram, SphereVoronoi):
            raise TypeError(f"diagram must be a SphereVoronoi, got {type(diagram).__name__}")
        self.diagram, self.width, self.density = diagram, width, density
        self.src = src = DiagramFields(diagram, density=density, width=width, quality=quality,
                                       chunk=chunk)
        self.R = float(diagram.radius)
        self.dims = src.dims
        self.names = [n for n in FIELDS if n in src.names]
        self.checks = self.parts = self.from_diagram = None
        if check:
            self.checks = InvariantChecks(n_cells=src.n_cells, n_edges=src.n_edges,
                                          n_vertices=src.n_vertices, radius=self.R,
                                          cells_on_edge=diagram.edge_cells,
                                          vertices_on_edge=diagram.edge_vertices,
                                          cell_xyz=diagram.points, vertex_xyz=diagram.vertices,
                                          dc=src.dc, dv=src.dv, area_cell=diagram.areas)
        if report:
            h = width.at_points(diagram.points) if width is not None else None
            self.parts = QualityParts(sizes=src.sizes, n_edges=src.n_edges,
                                      n_vertices=src.n_vertices, radius=self.R, X=src.X,
                                      dc=src.dc, dv=src.dv, width_at_cells=h)

    def run(self, use) -> dict:
        """Call ``use(piece)`` on every piece, feeding the checks and the report's parts; the
        invariant report (``{}`` without checks).  Raises
        :class:`~sphcvt.grids.invariants.MeshInvariantError` when a check fails (an index out of
        range at once, the others once every piece has been seen)."""
        from .invariants import MeshInvariantError

        checks, parts = self.checks, self.parts
        inv: dict = {}
        with np.errstate(divide="ignore", invalid="ignore"):
            for piece in self.src.pieces(partner=checks is not None):
                use(piece)
                if checks is not None:
                    checks.feed(piece)
                if parts is not None:
                    parts.feed(piece)
            if checks is not None:
                inv = checks.finish(edges_on_vertex=self.src.edges_on_vertex)
        self.checks = None
        if inv and not inv["all_ok"]:
            failed = {k: v for k, v in inv.items() if isinstance(v, dict) and not v["ok"]}
            raise MeshInvariantError(f"mesh invariants failed: {failed}")
        return inv

    def diagram_quality(self, *, residuals: bool) -> None:
        """The report's parts from the diagram (residuals, achieved width), computed first,
        while only the diagram is held (their temporaries, ~0.5-0.8 kB per cell, then do not
        add to the pieces' state)."""
        from .quality import diagram_quality

        if self.parts is not None:
            self.from_diagram = diagram_quality(self.diagram, width=self.width,
                                                density=self.density, residuals=residuals)
            release_memory()

    def quality_report(self) -> dict | None:
        """The quality report (after :meth:`run`; the pieces' state is dropped first)."""
        from .quality import finish_quality_report

        self.src = None
        parts, self.parts = self.parts, None
        if parts is None:
            release_memory()
            return None
        rep, gradient = parts.report(), parts.gradient
        del parts
        release_memory()
        return finish_quality_report(rep, mesh_points=self.diagram.points, radius=self.R,
                                     width=self.width, density=self.density,
                                     diagram=self.diagram, width_gradient=gradient,
                                     from_diagram=self.from_diagram)


class _Collector:
    """Gathers the pieces' fields named in ``names`` (all when None) into whole arrays."""

    def __init__(self, dims: dict[str, int], names=None) -> None:
        self.totals = {k: dims[k] for k in ("nCells", "nEdges", "nVertices")}
        self.names = None if names is None else set(names)
        self.fields: dict[str, np.ndarray] = {}

    def __call__(self, piece) -> None:
        total, f = self.totals[piece.dim], self.fields
        for name, data in piece.fields.items():
            if name.startswith("_") or (self.names is not None and name not in self.names):
                continue
            if piece.start == 0 and piece.stop == total:
                f[name] = data
                continue
            if name not in f:
                f[name] = np.empty((total,) + data.shape[1:], dtype=data.dtype)
            f[name][piece.start:piece.stop] = data

    def mesh(self, radius: float, attrs: dict) -> MPASMesh:
        return MPASMesh(radius=radius, fields={k: self.fields[k] for k in FIELDS
                                               if k in self.fields}, attrs=attrs)


def collect_mesh(diagram: SphereVoronoi, *, names=None, density=None, width=None,
                 quality: bool = True, history: str | None = None, check: bool = True,
                 report: bool = True, residuals: bool = True, chunk: int = CHUNK) -> dict:
    """Some of the MPAS fields of a diagram, computed in pieces, checked on the way.

    The fields are those of :func:`build_mesh` (the same values), but only ``names`` are kept:
    a writer that needs a few variables (SCRIP, UGRID) gets them checked against every mesh
    invariant and with the quality report, holding those variables and ~0.3 kB per cell
    instead of the whole mesh.

    Parameters
    ----------
    diagram : SphereVoronoi
        The grid.
    names : iterable of str, optional
        Variables of :data:`FIELDS` to keep (default: all, i.e. :func:`build_mesh`'s mesh).
    density, width, quality, history :
        As :func:`build_mesh`.
    check : bool, optional
        Check the invariants of the whole mesh (raise
        :class:`~sphcvt.grids.invariants.MeshInvariantError` on failure).
    report, residuals : bool, optional
        Also compute the quality report (with the centroidal residuals).
    chunk : int, optional
        Rows per piece.

    Returns
    -------
    dict
        ``mesh`` (an :class:`MPASMesh` holding the kept fields; its counts come from them),
        ``invariants`` (``{}`` without ``check``) and ``quality`` (or None).
    """
    if names is not None:
        names = list(names)
        unknown = [n for n in names if n not in FIELDS]
        if unknown:
            raise InputError(f"names: not MPAS mesh variables: {unknown}")
    stream = _FieldStream(diagram, density=density, width=width, quality=quality, check=check,
                          report=report, chunk=chunk)
    stream.diagram_quality(residuals=residuals)
    keep = _Collector(stream.dims, names)
    inv = stream.run(keep)
    mesh = keep.mesh(stream.R, _mesh_attrs(diagram, history))
    del keep
    return {"mesh": mesh, "invariants": inv, "quality": stream.quality_report()}


def export_mpas(diagram: SphereVoronoi, path: str | os.PathLike, *, density=None, width=None,
                quality: bool = True, history: str | None = None, check: bool = True,
                format: str = "auto", target: str | None = None, report: bool = True,
                residuals: bool = True, keep=None, chunk: int = CHUNK) -> dict:
    """Compute the MPAS mesh of a diagram and write it, piece by piece, without holding it.

    The file is the one ``write_mpas(for_target(build_mesh(diagram, ...), target), path)``
    writes, byte for byte, but each group of fields is computed in pieces of ``chunk`` rows
    (:class:`~sphcvt.grids.mpas_fields.DiagramFields`), written and dropped: beyond the
    diagram the export holds ~0.3 kB per cell (what the later groups need, the checks' and
    the quality report's parts) instead of the whole mesh (~1.5 kB per cell in memory, more
    with the temporaries).  The invariants of :func:`sphcvt.grids.invariants.check_invariants`
    are checked on the pieces as they are written (an index out of range stops at once) and
    the file is renamed into place only when every check passed; on failure
    :class:`~sphcvt.grids.invariants.MeshInvariantError` is raised and nothing is left at
    ``path``.  With ``target="atmosphere"`` the lengths and areas are scaled to the unit sphere
    as they are written (:func:`scale_mesh`); the checks run on the mesh before scaling.

    Parameters
    ----------
    diagram : SphereVoronoi
        The grid.
    path : str or path
        Output file.
    density, width, quality, history :
        As :func:`build_mesh`.
    check : bool, optional
        Check the invariants (raise on failure).
    format : str, optional
        ``"auto"`` (:func:`choose_format`) or a netCDF4 format name.  NetCDF-4 (HDF5) files
        depend on the order the variables are written in, so for those the mesh is built whole
        and written by :func:`write_mpas` (same file, no memory saving).
    target : {None, "atmosphere", "ocean"}
        As :func:`for_target`.
    report : bool, optional
        Also return the quality report (:func:`sphcvt.grids.quality.quality_report`, computed
        from the same pieces).
    residuals : bool, optional
        Include the centroidal residuals in the quality report (one energy evaluation).
    keep : iterable of str or "all", optional
        Variables to gather while writing, returned as ``mesh`` (an :class:`MPASMesh` as
        :func:`build_mesh` makes it, before any ``target`` scaling): e.g. the mesh a picture
        draws, from the same pieces as the file.
    chunk : int, optional
        Rows per piece (the file does not depend on it).

    Returns
    -------
    dict
        ``out`` (the path), ``format``, ``nCells``, ``sphere_radius`` (as written),
        ``invariants`` (the check report, empty when ``check`` is false), ``quality`` (the
        quality report, or None) and, with ``keep``, ``mesh``.
    """
    if target is not None and target not in TARGETS:
        raise InputError(f"target must be one of {TARGETS}, got {target!r}")
    if not isinstance(diagram, SphereVoronoi):
        raise TypeError(f"diagram must be a SphereVoronoi, got {type(diagram).__name__}")
    format = netcdf_format(format)
    if isinstance(keep, str):
        if keep != "all":
            raise InputError(f"keep must be 'all' or variable names, got {keep!r}")
        keep = list(FIELDS)
    R = float(diagram.radius)
    if format in ("NETCDF4", "NETCDF4_CLASSIC"):
        from .quality import quality_report

        mesh = build_mesh(diagram, density=density, width=width, quality=quality,
                          history=history, chunk=chunk)
        out_mesh = for_target(mesh, target)
        inv = write_mpas(out_mesh, path, check=check, format=format)
        qrep = (quality_report(mesh, width=width, density=density, diagram=diagram,
                               residuals=residuals) if report else None)
        out = {"out": str(path), "format": format, "nCells": mesh.n_cells,
               "sphere_radius": out_mesh.radius, "invariants": inv, "quality": qrep}
        if keep is not None:
            mesh.fields = {k: v for k, v in mesh.fields.items() if k in set(keep)}
            out["mesh"] = mesh
        return out
    stream = _FieldStream(diagram, density=density, width=width, quality=quality, check=check,
                          report=report, chunk=chunk)
    dims, names = stream.dims, stream.names
    if format == "auto":
        format = choose_format(dims, names)
    radius = 1.0 if target == "atmosphere" else R
    r = radius / R
    attrs = _mesh_attrs(diagram, history, radius=radius)
    collect = _Collector(dims, keep) if keep is not None else None
    stream.diagram_quality(residuals=residuals)
    with atomic_path(path, suffix=".nc") as tmp:
        with _mesh_file(tmp, format, dims, attrs, names) as variables:

            def write(piece) -> None:
                for name, data in piece.fields.items():
                    if name in variables:
                        if r != 1.0 and name in _LENGTHS:
                            data = data * r
                        elif r != 1.0 and name in _AREAS:
                            data = data * (r * r)
                        _put(variables[name], name, data, piece.start, piece.stop)
                if collect is not None:
                    collect(piece)

            inv = stream.run(write)
    out = {"out": str(path), "format": format, "nCells": dims["nCells"],
           "sphere_radius": radius, "invariants": inv}
    if collect is not None:
        out["mesh"] = collect.mesh(R, _mesh_attrs(diagram, history))
        del collect
    out["quality"] = stream.quality_report()
    return out


#: ids of datasets in their single define phase
_DEFINING: set = set()
_DATASET_CLASS = []


def _one_define_phase_dataset():
    """A ``netCDF4.Dataset`` whose classic-format files are defined in one phase.

    netCDF4-python leaves define mode after every dimension, variable and attribute it
    creates; for the classic formats each ``nc_enddef`` after the first lays the header out
    anew and moves every variable defined so far (~2.5 s per variable at 600k x 14 doubles,
    quadratic in the file size: minutes for a 2.6M-cell mesh).  While the dataset's id is in
    :data:`_DEFINING` this subclass skips those intermediate ``redef``/``enddef`` calls; the
    file is the same, byte for byte.
    """
    if not _DATASET_CLASS:
        import netCDF4

        class _Dataset(netCDF4.Dataset):
            def _enddef(self):
                if id(self) not in _DEFINING:
                    super()._enddef()

            def _redef(self):
                if id(self) not in _DEFINING:
                    super()._redef()

        _DATASET_CLASS.append(_Dataset)
    return _DATASET_CLASS[0]


@contextlib.contextmanager
def _quiet_dealloc():
    """Silence the ignored ``AttributeError`` that netCDF4-python's ``__dealloc__`` reports
    for a Python subclass of ``Dataset`` (it looks up a cached method the subclass no longer
    has at that point); the file is closed before, so nothing is lost."""
    import gc
    import sys

    old = sys.unraisablehook

    def hook(u):
        if not (isinstance(u.exc_value, AttributeError)
                and "__dealloc__" in str(getattr(u, "err_msg", "") or "")):
            old(u)

    sys.unraisablehook = hook
    try:
        yield
        gc.collect()
    finally:
        sys.unraisablehook = old


#: variables without which a file is not an MPAS mesh
REQUIRED = ("nEdgesOnCell", "cellsOnCell", "edgesOnCell", "verticesOnCell", "cellsOnEdge",
            "verticesOnEdge", "cellsOnVertex", "edgesOnVertex", "xCell", "yCell", "zCell",
            "xVertex", "yVertex", "zVertex", "areaCell", "dcEdge", "dvEdge")


def _integers(var, raw, name: str, path: str) -> np.ndarray:
    """An integer variable ``var`` of a mesh file (read as ``raw``, unmasked) as int32:
    entries equal to its ``_FillValue`` (or netCDF's default fill, never-written data) and
    NaN (xarray writes index arrays back as floats with NaN padding) are 0, MPAS's padding;
    a fractional or out-of-range value is refused naming the variable."""
    import netCDF4

    data = np.asarray(raw)
    fill = (var.getncattr("_FillValue") if "_FillValue" in var.ncattrs()
            else netCDF4.default_fillvals.get(var.dtype.str[1:]))
    if fill is not None:
        try:
            f = np.asarray(fill, dtype=data.dtype).ravel()[0]
        except (TypeError, ValueError, OverflowError, IndexError):
            f = None
        if f is not None and not (data.dtype.kind == "f" and np.isnan(f)):
            hit = data == f
            if hit.any():
                data = np.where(hit, 0, data)
    if data.dtype.kind == "f":
        vals = np.where(np.isnan(data), 0.0, data)
        if not np.isfinite(vals).all() or (vals != np.round(vals)).any():
            raise InputError(f"{path!r}: variable {name} holds values that are not whole "
                             "numbers (an index array must hold integers, NaN or a fill value "
                             "for padding)")
        data = vals
    if data.size and (data.min() < np.iinfo(np.int32).min or data.max() > np.iinfo(np.int32).max):
        raise InputError(f"{path!r}: variable {name} holds values beyond the 32-bit range "
                         f"({data.min()} .. {data.max()})")
    return data.astype(np.int32)


def read_mpas(path: str | os.PathLike, *, extra: tuple[str, ...] = (),
              carry: bool = False) -> MPASMesh:
    """Read an MPAS mesh file (netCDF4) into an :class:`MPASMesh` (0-based, -1 padding).

    Any MPAS mesh is read: ours, MPAS-Tools' converter output (float32-limited metrics) and
    NCAR's older grids (no ``sphere_radius`` attribute: the radius is then the mean norm of
    the cell centres; padding that repeats the last index is kept as it is, for
    :func:`sphcvt.grids.check.check_mesh` to report).

    Parameters
    ----------
    path : str or path
        The file.
    extra : tuple of str, optional
        Further variables to read as they are (e.g. ``("cullCell",)``), into ``fields``.
    carry : bool, optional
        Also read every other variable on at most one of ``nCells`` / ``nEdges`` /
        ``nVertices`` (and any other dimensions, ``Time`` included) into ``carried``, for a
        cut to keep (what MPAS-Limited-Area keeps of a ``static.nc``).  Variables on the
        mesh's slot dimensions (``maxEdges``, ``vertexDegree``, ...) are not carried: their
        entries would need renumbering.

    Raises
    ------
    FileNotFoundError
        No such file.
    InputError
        Not a NetCDF file, or not an MPAS mesh (required variables missing).
    """
    import netCDF4

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"MPAS mesh {path!r} does not exist")
    from .netcdf_guard import probe_open

    probe_open(path, what="MPAS mesh")
    try:
        ds = netCDF4.Dataset(path, "r")
    # a corrupt header: OSError, RuntimeError, ValueError (undecodable names, bad types)
    except (OSError, RuntimeError, ValueError, KeyError, IndexError, OverflowError) as exc:
        raise InputError(f"{path!r} is not a readable NetCDF file ({exc})") from None
    try:
        with ds:
            return _read_dataset(ds, path, extra, carry)
    except (RuntimeError, OSError, UnicodeDecodeError, KeyError) as exc:  # a corrupt file
        raise InputError(f"{path!r} cannot be read as an MPAS mesh ({type(exc).__name__}: "
                         f"{exc})") from None


def _other_grid_format(ds) -> str:
    """What a NetCDF file that is not an MPAS mesh looks like ("a SCRIP grid file", "a UGRID
    mesh (topology 'mesh')", ...), or "" when it resembles neither."""
    names = set(ds.variables)
    scrip = {"grid_center_lat", "grid_center_lon", "grid_corner_lat", "grid_corner_lon"}
    if len(scrip & names) >= 2 or "grid_imask" in names and scrip & names:
        return "a SCRIP grid file (grid_center_lat / grid_corner_lat)"
    for name, var in ds.variables.items():
        try:
            role = var.getncattr("cf_role") if "cf_role" in var.ncattrs() else ""
        except (UnicodeDecodeError, OSError, RuntimeError):
            continue
        if role == "mesh_topology":
            return f"a UGRID mesh (topology variable {name!r})"
    if len({"nodeCoords", "elementConn", "numElementConn", "centerCoords"} & names) >= 2:
        return "an ESMF unstructured grid file (nodeCoords / elementConn)"
    return ""


def _positive_attr(value) -> bool:
    try:
        v = float(np.asarray(value).ravel()[0])
    except (TypeError, ValueError, IndexError):
        return False
    return bool(np.isfinite(v) and v > 0)


def _read_dataset(ds, path: str, extra: tuple[str, ...], carry: bool = False) -> MPASMesh:
    fields = {}
    ds.set_auto_mask(False)
    missing = [v for v in REQUIRED if v not in ds.variables]
    if missing:
        kind = _other_grid_format(ds)
        if kind:
            raise InputError(f"{path!r} is not an MPAS mesh but {kind}; MPAS mesh files "
                             f"need {missing}")
        raise InputError(f"{path!r} is not an MPAS mesh: no variable(s) {missing}")
    try:
        attrs = {k: ds.getncattr(k) for k in ds.ncattrs()}
    except (UnicodeDecodeError, OSError, RuntimeError) as exc:
        raise InputError(f"{path!r} has unreadable global attributes ({exc})") from None
    names = [n for n in FIELDS if n in ds.variables] + [
        n for n in extra if n in ds.variables and n not in FIELDS]
    check_netcdf_sizes(ds, path, names)
    for name, (_, kind, _, _) in FIELDS.items():
        if name not in ds.variables:
            continue
        var = ds.variables[name]
        if var.dtype.kind not in "iuf":
            raise InputError(f"{path!r}: variable {name} has type {var.dtype}, expected "
                             f"{'integers' if kind in ('index', 'i4') else 'numbers'}")
        try:
            raw = var[:]
        except (OSError, RuntimeError, IndexError, ValueError) as exc:
            raise InputError(f"{path!r}: variable {name} cannot be read ({exc}); the file "
                             "is truncated or corrupt") from None
        if kind in ("index", "i4"):
            data = _integers(var, raw, name, path)
            if kind == "index":  # int32 as in the file (half the memory of int64)
                data -= np.int32(1)
        else:
            data = np.asarray(raw).astype(float, copy=False)
        fields[name] = data
    for name in extra:
        if name in ds.variables and name not in fields:
            try:
                fields[name] = np.asarray(ds.variables[name][:])
            except (OSError, RuntimeError, IndexError, ValueError) as exc:
                raise InputError(f"{path!r}: variable {name} cannot be read ({exc})") from None
    carried = {}
    skipped = []
    if carry:
        others = [n for n in ds.variables if n not in FIELDS and n not in fields]
        check_netcdf_sizes(ds, path, others)
        for name in others:
            var = ds.variables[name]
            dims = tuple(var.dimensions)
            if (sum(d in MESH_DIMS for d in dims) > 1 or any(d in _SLOT_DIMS for d in dims)
                    or var.dtype == str or any(len(ds.dimensions[d]) == 0 and d != "Time"
                                               for d in dims)):
                # indices to renumber, a variable-length string, or no entries
                if any(d in MESH_DIMS for d in dims):   # a mesh variable the cut loses
                    skipped.append(f"{name}({', '.join(dims)})")
                continue
            try:
                var.set_auto_chartostring(False)   # characters as stored (xtime's StrLen)
                data = np.asarray(var[:])
                vattrs = {k: var.getncattr(k) for k in var.ncattrs()}
            except (OSError, RuntimeError, IndexError, ValueError, UnicodeDecodeError) as exc:
                raise InputError(f"{path!r}: variable {name} cannot be read ({exc})") from None
            if data.ndim != len(dims):
                continue
            carried[name] = CarriedVariable(dims, data, vattrs)
    planar = str(attrs.get("on_a_sphere", "YES")).strip().upper() == "NO"
    if planar:
        radius = 0.0
    elif "sphere_radius" in attrs and _positive_attr(attrs["sphere_radius"]):
        radius = float(np.asarray(attrs["sphere_radius"]).ravel()[0])
    else:
        xyz = np.stack([fields["xCell"], fields["yCell"], fields["zCell"]], axis=1)
        radius = float(np.mean(np.linalg.norm(xyz, axis=1)))
    return MPASMesh(radius=radius, fields=fields, attrs=attrs, read_from=os.fspath(path),
                    carried=carried, not_carried=tuple(skipped))
