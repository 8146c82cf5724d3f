"""The MPAS mesh fields of a spherical Voronoi diagram, computed group by group, in row pieces.

:class:`DiagramFields` yields the variables of :data:`sphcvt.grids.mpas.FIELDS` as
:class:`Piece` s: rows ``start:stop`` of one element set, in four groups that each need only
what the groups before them kept:

``edges``     coordinates, ``cellsOnEdge``, ``verticesOnEdge``, ``dcEdge``, ``dvEdge``,
              ``angleEdge`` (``dcEdge`` and ``dvEdge`` are kept: the later groups use them)
``cells``     coordinates, ``nEdgesOnCell``, ``edgesOnCell``, ``verticesOnCell``,
              ``cellsOnCell``, ``areaCell``, ``meshDensity``, ``cellQuality``, ``gridSpacing``
``vertices``  coordinates, ``edgesOnVertex``, ``cellsOnVertex``, ``kiteAreasOnVertex``,
              ``areaTriangle``, ``boundaryVertex``, the triangle quality fields
``trisk``     ``edgesOnEdge``, ``weightsOnEdge``, ``nEdgesOnEdge``

:func:`sphcvt.grids.mpas.build_mesh` collects every piece into an
:class:`~sphcvt.grids.mpas.MPASMesh`; :func:`sphcvt.grids.mpas.export_mpas` writes each piece
into the NetCDF file and drops it, so a large mesh is written holding only what the groups keep
(~0.2 kB per cell besides the diagram) instead of every field (~1.3 kB per cell in the file's
types, ~5 kB per cell with the temporaries of whole-array formulas).  Every formula is
evaluated element by element, so the numbers do not depend on the pieces: a file written piece
by piece is, byte for byte, the one written from the whole mesh.

Indices are 0-based with ``-1`` padding, int32 while every count fits (``< 2**31``; int64
beyond, which only CDF-5 or NetCDF-4 files can hold).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from .._validate import as_flag, positive_int
from ..density import as_density
from ..errors import DegenerateInputError
from ..sphere.voronoi import SphereVoronoi, great_circle_angle, spherical_triangle_area
from .quality import cell_quality, triangle_quality
from .trisk import TriskCells, kite_prefix_sums, trisk_rows

__all__ = ["DiagramFields", "Piece", "index_dtype", "east_north", "CHUNK"]

#: rows of cells, edges or vertices per piece (the TRiSK rows go by a quarter of it)
CHUNK = 1 << 16


def index_dtype(*counts: int):
    """int32 when every count (hence every index, 1-based in the file) fits, else int64."""
    return np.int32 if max(int(c) for c in counts) <= 2**31 - 1 else np.int64


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.sqrt(np.einsum("ij,ij->i", x, x))[:, None]


def _latlon(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lat = np.arctan2(u[:, 2], np.hypot(u[:, 0], u[:, 1]))
    lon = np.mod(np.arctan2(u[:, 1], u[:, 0]), 2.0 * np.pi)
    lon = np.where(lon >= 2.0 * np.pi, 0.0, lon)
    return lat, lon


def east_north(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local unit east and north vectors ``(m, 3)`` at unit points ``u``.

    At a pole (where they are undefined) the limit along the meridian ``lon = atan2(y, x)``
    is used, i.e. the convention of ``lonEdge``.
    """
    lat, lon = _latlon(u)
    sl, cl = np.sin(lon), np.cos(lon)
    sp, cp = np.sin(lat), np.cos(lat)
    east = np.stack([-sl, cl, np.zeros_like(sl)], axis=1)
    north = np.stack([-sp * cl, -sp * sl, cp], axis=1)
    return east, north


def _pad(ptr: np.ndarray, values: np.ndarray, width: int, dtype=np.int64) -> np.ndarray:
    """CSR rows -> dense (rows, width) array padded with -1 (integers) or 0 (floats)."""
    rows = len(ptr) - 1
    if values.dtype.kind == "f":
        out = np.zeros((rows, width), dtype=float)
    else:
        out = np.full((rows, width), -1, dtype=dtype)
    sizes = np.diff(ptr)
    r = np.repeat(np.arange(rows), sizes)
    c = np.arange(len(values)) - ptr[r]
    out[r, c] = values
    return out


@dataclass
class Piece:
    """Rows ``start:stop`` of the element set ``dim`` (``nCells``, ``nEdges``, ``nVertices``)
    of the variables in ``fields``, from group ``group``; keys starting with ``_`` are not file
    variables (extras for the checks and the quality report)."""

    group: str
    dim: str
    start: int
    stop: int
    fields: dict = field(default_factory=dict)


class DiagramFields:
    """The MPAS fields of a :class:`~sphcvt.sphere.voronoi.SphereVoronoi`, piece by piece.

    Parameters
    ----------
    diagram : SphereVoronoi
        The grid; its radius is the sphere radius (m for Earth grids).
    density : optional
        SCVT density for ``meshDensity`` (anything :func:`sphcvt.density.as_density` takes).
    width : CellWidth, optional
        Target width; its density is used when ``density`` is None.
    quality : bool
        Add MPAS-Tools' quality fields.
    chunk : int
        Rows per piece.

    Notes
    -----
    :meth:`pieces` runs once (the groups keep state for the next ones); what it keeps between
    groups is ``dcEdge``, ``dvEdge`` (16 B per edge), ``edgesOnVertex`` (12-24 B per vertex),
    the kites (24 B per vertex, until the TRiSK prefix sums of 8 B per cell edge replace them)
    and the unit cell centres (24 B per cell).
    """

    GROUPS = ("edges", "cells", "vertices", "trisk")

    def __init__(self, diagram: SphereVoronoi, *, density=None, width=None,
                 quality: bool = True, chunk: int = CHUNK) -> None:
        if not isinstance(diagram, SphereVoronoi):
            raise TypeError(f"diagram must be a SphereVoronoi, got {type(diagram).__name__}")
        self.diagram = diagram
        self.radius = float(diagram.radius)
        self.n_cells, self.n_edges = diagram.n_cells, diagram.n_edges
        self.n_vertices = diagram.n_vertices
        self.sizes = diagram.cell_sizes
        self.max_edges = int(self.sizes.max())
        self.itype = index_dtype(self.n_cells, self.n_edges, self.n_vertices)
        self.quality = as_flag(quality, name="quality")
        self.chunk = positive_int(chunk, name="chunk")
        if density is None and width is not None:
            density = width.density()
        self.density = density
        self.X = diagram.points / diagram.radius  # unit cell centres
        self.dc, self.dv = np.empty(self.n_edges), np.empty(self.n_edges)  # filled by "edges"
        self._refuse_degenerate()  # fills dv
        self._eov = np.empty((self.n_vertices, 3), dtype=self.itype)  # filled by "cells"
        self._kites = None
        self._used = False

    # ------------------------------------------------------------------ description
    @property
    def dims(self) -> dict[str, int]:
        return {"nCells": self.n_cells, "nEdges": self.n_edges, "nVertices": self.n_vertices,
                "maxEdges": self.max_edges, "maxEdges2": 2 * self.max_edges, "TWO": 2,
                "vertexDegree": 3}

    @property
    def names(self) -> set[str]:
        """The variables the pieces hold."""
        out = {"latCell", "lonCell", "xCell", "yCell", "zCell", "indexToCellID", "latEdge",
               "lonEdge", "xEdge", "yEdge", "zEdge", "indexToEdgeID", "latVertex", "lonVertex",
               "xVertex", "yVertex", "zVertex", "indexToVertexID", "nEdgesOnCell",
               "cellsOnCell", "edgesOnCell", "verticesOnCell", "cellsOnEdge", "verticesOnEdge",
               "nEdgesOnEdge", "edgesOnEdge", "weightsOnEdge", "cellsOnVertex",
               "edgesOnVertex", "areaCell", "areaTriangle", "kiteAreasOnVertex", "dcEdge",
               "dvEdge", "angleEdge", "meshDensity", "boundaryVertex"}
        if self.quality:
            out |= {"cellQuality", "gridSpacing", "triangleQuality", "triangleAngleQuality",
                    "obtuseTriangle"}
        return out

    def _ranges(self, total: int, chunk: int | None = None):
        step = self.chunk if chunk is None else max(int(chunk), 1)
        for a in range(0, total, step):
            yield a, min(a + step, total)

    @property
    def edges_on_vertex(self) -> np.ndarray:
        """``edgesOnVertex`` of the whole mesh (complete once the ``cells`` group has run)."""
        return self._eov

    def edge_points(self, edges: np.ndarray) -> np.ndarray:
        """Unit edge points ``(k, 3)``: the normalised midpoints of the two cell centres."""
        ec = self.diagram.edge_cells
        X = self.X
        return _unit(X[ec[edges, 0]] + X[ec[edges, 1]])

    def _refuse_degenerate(self) -> None:
        """Refuse diagrams an MPAS mesh cannot hold (raises
        :class:`~sphcvt.errors.DegenerateInputError`): a Delaunay triangle wider than a
        hemisphere, or Voronoi edges shorter than the rounding of their two vertices.

        Co-circular generators (a cube, a dodecahedron, a lat/lon grid) give Voronoi vertices
        of degree 4 or more, which the triangulation splits into coincident vertices joined by
        edges of zero length; MPAS needs ``dvEdge > 0``, a definite orientation of every edge
        and ``vertexDegree = 3``.  A vertex of a triangle with shortest side s is placed to
        about ``16 eps / s`` (unit sphere), so an edge shorter than its two vertices' errors
        has no orientation.  Done in row pieces before any field (``dvEdge`` is kept);
        8 bytes per vertex while it runs.
        """
        d, u, R = self.diagram, self.X, self.radius
        V, tri = d.unit_vertices, d.triangles
        nv = self.n_vertices
        err = np.empty(nv)
        far_count, far_first = 0, -1
        for t0, t1 in self._ranges(nv):
            tc = tri[t0:t1]
            # a Delaunay triangle whose circumcircle is wider than a hemisphere (generators
            # leaving an empty cap of more than 90 degrees) is the complement of the minor-arc
            # triangle that MPAS's areaTriangle, kites and edge orientation assume
            far = np.einsum("ij,ij->i", V[t0:t1], u[tc[:, 0]]) <= 1e-12
            if far.any():
                if far_first < 0:
                    far_first = t0 + int(np.flatnonzero(far)[0])
                far_count += int(far.sum())
            side = np.minimum.reduce([np.linalg.norm(u[tc[:, a]] - u[tc[:, b]], axis=1)
                                      for a, b in ((0, 1), (1, 2), (2, 0))])
            err[t0:t1] = 16 * np.finfo(float).eps / np.maximum(side, 1e-300)
        if far_count:
            raise DegenerateInputError(
                f"the generators leave an empty cap wider than a hemisphere: Voronoi vertex "
                f"{far_first} is more than 90 degrees from its cells {tri[far_first].tolist()} "
                f"({far_count} such vertices); an MPAS mesh needs Delaunay triangles smaller "
                "than a hemisphere (spread the points over the sphere, or add points in the "
                "empty region)")
        bad_count, bad_first = 0, -1
        for e0, e1 in self._ranges(self.n_edges):
            ev = d.edge_vertices[e0:e1]
            self.dv[e0:e1] = R * great_circle_angle(V[ev[:, 0]], V[ev[:, 1]])
            bad = self.dv[e0:e1] / R <= 1e-13 + err[ev[:, 0]] + err[ev[:, 1]]
            if bad.any():
                if bad_first < 0:
                    bad_first = e0 + int(np.flatnonzero(bad)[0])
                bad_count += int(bad.sum())
        if bad_count:
            c1, c2 = d.edge_cells[bad_first]
            raise DegenerateInputError(
                f"{bad_count} Voronoi edges have (near) zero length, e.g. between cells "
                f"{int(c1)} and {int(c2)} ({self.dv[bad_first] / R:.1e} relative to the "
                "radius): four or more generators are co-circular there (a cube, a lat/lon "
                "grid, ...), which MPAS meshes cannot hold (dvEdge > 0, vertexDegree = 3); "
                "perturb or optimize the points first")

    # ------------------------------------------------------------------ the groups
    def pieces(self, *, partner: bool = False) -> Iterator[Piece]:
        """Every piece, group after group (see the module docstring); ``partner`` adds
        ``_partner`` to the TRiSK pieces (the transposed antisymmetric weights, see
        :func:`sphcvt.grids.trisk.trisk_rows`)."""
        if self._used:
            raise RuntimeError("DiagramFields.pieces runs once; make a new DiagramFields")
        self._used = True
        yield from self._edges()
        yield from self._cells()
        yield from self._vertices()
        yield from self._trisk(partner=partner)

    def _edges(self) -> Iterator[Piece]:
        d, R, X, it = self.diagram, self.radius, self.X, self.itype
        ne = self.n_edges
        for e0, e1 in self._ranges(ne):
            ec, ev = d.edge_cells[e0:e1], d.edge_vertices[e0:e1]
            c1, c2 = ec[:, 0], ec[:, 1]
            XE = _unit(X[c1] + X[c2])
            f: dict[str, np.ndarray] = {}
            f["latEdge"], f["lonEdge"] = _latlon(XE)
            f["xEdge"], f["yEdge"], f["zEdge"] = (R * XE[:, i] for i in range(3))
            f["indexToEdgeID"] = np.arange(e0, e1, dtype=it)
            f["cellsOnEdge"] = ec.astype(it)
            f["verticesOnEdge"] = ev.astype(it)
            # dvEdge: computed by _refuse_degenerate
            self.dc[e0:e1] = R * great_circle_angle(X[c1], X[c2])
            f["dcEdge"], f["dvEdge"] = self.dc[e0:e1], self.dv[e0:e1]
            normal = _unit(X[c2] - X[c1])  # tangent at XE (XE lies on the bisector plane)
            east, north = east_north(XE)
            f["angleEdge"] = np.arctan2(np.einsum("ij,ij->i", normal, north),
                                        np.einsum("ij,ij->i", normal, east))
            yield Piece("edges", "nEdges", e0, e1, f)

    def _mesh_density(self) -> tuple[np.ndarray | None, float]:
        if self.density is None:
            return None, 0.0
        rho = np.asarray(as_density(self.density)(self.diagram.points), dtype=float)
        return rho, float(rho.max())

    def _cells(self) -> Iterator[Piece]:
        d, X, it, me = self.diagram, self.X, self.itype, self.max_edges
        ptr, sizes = d.cell_ptr, self.sizes
        rho, top = self._mesh_density()
        # edgesOnVertex, scattered from the cells' CSR lists: the edge of corner k of triangle
        # t and corner k - 1 is edge (k + 2) mod 3 around the vertex, counter-clockwise
        tri = d.triangles
        for c0, c1 in self._ranges(self.n_cells):
            k0, k1 = int(ptr[c0]), int(ptr[c1])
            lptr = ptr[c0:c1 + 1] - k0
            n_c = sizes[c0:c1]
            cv = d.cell_vertices[k0:k1]
            ce = d.cell_edges[k0:k1]
            cidx = np.repeat(np.arange(c0, c1), n_c)
            corner = np.argmax(tri[cv] == cidx[:, None], axis=1)
            self._eov[cv, (corner + 2) % 3] = ce
            nxt = np.arange(1, k1 - k0 + 1)
            nxt[lptr[1:] - 1] = lptr[:-1]
            f: dict[str, np.ndarray] = {}
            f["latCell"], f["lonCell"] = _latlon(X[c0:c1])
            f["xCell"], f["yCell"], f["zCell"] = (d.points[c0:c1, i].copy() for i in range(3))
            f["indexToCellID"] = np.arange(c0, c1, dtype=it)
            f["nEdgesOnCell"] = n_c.astype(it)
            f["edgesOnCell"] = _pad(lptr, ce, me, it)
            f["verticesOnCell"] = _pad(lptr, cv[nxt], me, it)  # counter-clockwise edge ends
            f["cellsOnCell"] = _pad(lptr, d.cell_neighbors[k0:k1], me, it)
            f["areaCell"] = d.areas[c0:c1].copy()
            if rho is None:
                f["meshDensity"] = np.ones(c1 - c0)
            else:
                f["meshDensity"] = rho[c0:c1] / top if top > 0 else np.ones(c1 - c0)
            if self.quality:
                f["cellQuality"], f["gridSpacing"] = cell_quality(
                    f["nEdgesOnCell"], f["edgesOnCell"], self.dv, self.dc)
            yield Piece("cells", "nCells", c0, c1, f)

    def _vertices(self) -> Iterator[Piece]:
        d, R, X, it = self.diagram, self.radius, self.X, self.itype
        V, tri = d.unit_vertices, d.triangles
        nt = self.n_vertices
        self._kites = np.empty((nt, 3))
        for t0, t1 in self._ranges(nt):
            Vc = V[t0:t1]
            k = t1 - t0
            eov = self._eov[t0:t1]
            cov = tri[t0:t1][:, [1, 2, 0]]  # the cell after each edge, counter-clockwise
            f: dict[str, np.ndarray] = {}
            f["latVertex"], f["lonVertex"] = _latlon(Vc)
            f["xVertex"], f["yVertex"], f["zVertex"] = (R * Vc[:, i] for i in range(3))
            f["indexToVertexID"] = np.arange(t0, t1, dtype=it)
            f["edgesOnVertex"], f["cellsOnVertex"] = eov, cov.astype(it)
            vt = np.repeat(Vc, 3, axis=0)
            xc = X[cov.ravel()]
            xe_j = self.edge_points(eov.ravel())
            xe_next = self.edge_points(eov[:, [1, 2, 0]].ravel())
            kites = (spherical_triangle_area(vt, xe_j, xc)
                     + spherical_triangle_area(vt, xc, xe_next))
            del vt, xc, xe_j, xe_next
            self._kites[t0:t1] = (R * R) * kites.reshape(k, 3)
            f["kiteAreasOnVertex"] = self._kites[t0:t1]
            tc = tri[t0:t1]
            f["areaTriangle"] = (R * R) * spherical_triangle_area(X[tc[:, 0]], X[tc[:, 1]],
                                                                  X[tc[:, 2]])
            f["boundaryVertex"] = np.zeros(k, dtype=np.int32)
            if self.quality:
                (f["triangleQuality"], f["triangleAngleQuality"], f["obtuseTriangle"],
                 f["_angles"]) = triangle_quality(eov, cov, self.dc, X)
            yield Piece("vertices", "nVertices", t0, t1, f)

    def _trisk_cells(self) -> TriskCells:
        """The CSR cells with the kite prefix sums (then the kites are dropped)."""
        d = self.diagram
        ptr, sizes, tri = d.cell_ptr, self.sizes, d.triangles
        G = np.empty(len(d.cell_edges) + 1)
        G[0] = 0.0
        for c0, c1 in self._ranges(self.n_cells):
            k0, k1 = int(ptr[c0]), int(ptr[c1])
            lptr = ptr[c0:c1 + 1] - k0
            cv = d.cell_vertices[k0:k1]
            nxt = np.arange(1, k1 - k0 + 1)
            nxt[lptr[1:] - 1] = lptr[:-1]
            vert = cv[nxt]  # counter-clockwise end of each edge
            cidx = np.repeat(np.arange(c0, c1), sizes[c0:c1])
            slot = np.argmax(tri[vert][:, [1, 2, 0]] == cidx[:, None], axis=1)
            kite_prefix_sums(self._kites[vert, slot], out=G, start=k0)
        self._kites = None
        return TriskCells(sizes=sizes, ptr=ptr, cell_edges=d.cell_edges, G=G, area=d.areas,
                          edge_cells=d.edge_cells, dc=self.dc, dv=self.dv)

    def _trisk(self, *, partner: bool) -> Iterator[Piece]:
        t = self._trisk_cells()
        for e0, e1 in self._ranges(self.n_edges, max(self.chunk // 4, 1)):
            out = trisk_rows(t, np.arange(e0, e1), dtype=self.itype, partner=partner)
            f = {"edgesOnEdge": out[0], "weightsOnEdge": out[1], "nEdgesOnEdge": out[2]}
            if partner:
                f["_partner"] = out[3]
            yield Piece("trisk", "nEdges", e0, e1, f)
