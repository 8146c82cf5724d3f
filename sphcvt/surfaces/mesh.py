"""Triangle meshes: any closed or open 2-manifold given as vertices and triangles, or read
from a file (OBJ, PLY, STL, VTK, OFF, ... through meshio)."""

from __future__ import annotations

import os

import numpy as np

from .._validate import as_points
from .._vectors import reject_normal
from ..errors import DegenerateInputError, InputError
from ..tolerances import tol
from ._embedded import EmbeddedSurface
from ._features import along_edges

__all__ = ["TriangleMesh", "validate_mesh"]


def _edge_keys(T: np.ndarray, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per edge occurrence (3 nt, triangle t's edge k at 3 t + k): its key lo * nv + hi and
    end points."""
    a = T.ravel()
    b = np.roll(T, -1, axis=1).ravel()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return lo.astype(np.int64) * nv + hi, lo, hi


def _drop_unused_nonfinite(vertices, triangles):
    """Vertices that no triangle uses are dropped anyway: a NaN among them (a placeholder row
    of an exporter) must not refuse the mesh.  Returns the inputs unchanged unless both are
    well-formed arrays and every non-finite row is unused."""
    try:
        V = np.asarray(vertices, dtype=float)
        T = np.asarray(triangles)
    except (TypeError, ValueError):
        return vertices, triangles
    if (V.ndim != 2 or V.shape[1] != 3 or T.ndim != 2 or T.shape[1] != 3 or not T.size
            or not np.issubdtype(T.dtype, np.integer) or T.min() < 0 or T.max() >= len(V)):
        return vertices, triangles
    bad = ~np.isfinite(V).all(axis=1)
    if not bad.any() or bad[T.ravel()].any():
        return vertices, triangles
    keep = np.flatnonzero(~bad)
    remap = np.full(len(V), -1, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    return V[keep], remap[T.astype(np.int64)]


#: 1 - cos of the dihedral opening below which two triangles across an edge count as folded
#: onto each other (an opening below ~1.4e-5 rad)
FOLD_COSINE = 1e-10


def validate_mesh(vertices, triangles, *, name: str = "mesh"):
    """Check a triangle mesh and return ``(vertices, triangles, info)``.

    Refused, with a message naming the problem and where it is: non-finite or badly shaped
    vertices, triangle indices out of range, triangles with a repeated vertex or zero area,
    two vertices at the same place, edges shared by more than two triangles, and vertices
    where two fans of triangles touch (the mesh is then not a 2-manifold), and two triangles
    folded flat onto each other across their edge.  Vertices that no
    triangle uses are dropped.  The orientation of the triangles does not matter.

    Returns
    -------
    vertices : (nv, 3) float64
    triangles : (nt, 3) int64
    info : dict
        ``boundary_edges`` (k, 2) int64, ``n_edges``, ``euler_characteristic``,
        ``dropped_vertices``, ``components``.
    """
    n_given = np.shape(vertices)[0] if np.ndim(vertices) == 2 else None
    vertices, triangles = _drop_unused_nonfinite(vertices, triangles)
    V = as_points(vertices, name=f"{name} vertices", dim=3, min_count=3)
    nonfinite_dropped = (n_given - len(V)) if n_given is not None else 0
    try:
        Tr = np.asarray(triangles)
    except Exception:  # pragma: no cover - exotic objects
        raise TypeError(f"{name} triangles must be an integer array") from None
    if Tr.ndim != 2 or Tr.shape[1] != 3 or len(Tr) == 0:
        raise InputError(f"{name} triangles must have shape (nt, 3) with nt >= 1, got "
                         f"{Tr.shape}")
    if not np.issubdtype(Tr.dtype, np.integer):
        if np.issubdtype(Tr.dtype, np.floating) and np.isfinite(Tr).all() and (
                Tr == np.round(Tr)).all():
            Tr = Tr.astype(np.int64)
        else:
            raise TypeError(f"{name} triangles must hold integer vertex indices, got dtype "
                            f"{Tr.dtype}")
    T = Tr.astype(np.int64)
    nv = len(V)
    if T.min() < 0 or T.max() >= nv:
        bad = int(np.flatnonzero((T < 0).any(axis=1) | (T >= nv).any(axis=1))[0])
        raise InputError(f"{name} triangle {bad} = {T[bad].tolist()} indexes a vertex outside "
                         f"0..{nv - 1}")
    rep = (T[:, 0] == T[:, 1]) | (T[:, 1] == T[:, 2]) | (T[:, 2] == T[:, 0])
    if rep.any():
        bad = int(np.flatnonzero(rep)[0])
        raise DegenerateInputError(f"{name} triangle {bad} = {T[bad].tolist()} repeats a vertex "
                                   f"({int(rep.sum())} such triangles)")
    used = np.unique(T)
    dropped = nv - len(used) + nonfinite_dropped
    if dropped:
        remap = np.full(nv, -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        V = np.ascontiguousarray(V[used])
        T = remap[T]
        nv = len(V)
    scale = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0))) or 1.0
    from .._validate import RADIUS_RANGE

    lo, hi = RADIUS_RANGE   # its size and place within the lengths the energies can hold
    far = float(np.abs(V).max())
    if not (lo <= scale <= hi and far <= hi):
        raise InputError(f"{name} vertices: the mesh's size (its bounding box's diagonal) is "
                         f"{scale:g} (it must lie in [{lo:g}, {hi:g}]) and its coordinates "
                         f"reach {far:g} (at most {hi:g}): beyond, the energies' powers of "
                         "lengths leave the doubles; scale the mesh")
    e1 = V[T[:, 1]] - V[T[:, 0]]
    e2 = V[T[:, 2]] - V[T[:, 0]]
    cr = np.linalg.norm(np.cross(e1, e2), axis=1)
    flat = cr <= 1e-12 * (np.einsum("ij,ij->i", e1, e1) + np.einsum("ij,ij->i", e2, e2))
    if flat.any():
        bad = int(np.flatnonzero(flat)[0])
        raise DegenerateInputError(f"{name} triangle {bad} = {T[bad].tolist()} has zero area "
                                   f"(its corners are collinear; {int(flat.sum())} such "
                                   "triangles)")
    from .._pairs import close_pairs

    pairs = close_pairs(V, tol.duplicate * scale)
    if len(pairs):
        a, b = pairs[0].tolist()
        raise DegenerateInputError(
            f"{name} vertices {a} and {b} are the same point {V[a].tolist()} ({len(pairs)} "
            "such pairs); merge them (TriangleMesh.read does so by default)")
    st = np.sort(T, axis=1)
    uniq, inv = np.unique(st, axis=0, return_inverse=True)
    if len(uniq) < len(T):   # the same triangle twice (an exporter's duplicated face)
        dup = np.flatnonzero(np.bincount(inv.ravel()) > 1)
        same = np.flatnonzero(inv.ravel() == dup[0])
        raise InputError(f"{name}: triangles {same.tolist()} are the same triangle "
                         f"{T[same[0]].tolist()} ({len(T) - len(uniq)} duplicated); remove the "
                         "copies")
    key, lo, hi = _edge_keys(T, nv)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    counts = np.diff(np.r_[starts, len(ks)])
    if (counts > 2).any():
        g = int(np.flatnonzero(counts > 2)[0])
        occ = order[starts[g]:starts[g] + counts[g]]
        raise InputError(f"{name} is not a 2-manifold: edge ({int(lo[occ[0]])}, "
                         f"{int(hi[occ[0]])}) is shared by {int(counts[g])} triangles "
                         f"{sorted((occ // 3).tolist())}")
    # non-manifold vertices: the corners at a vertex must form one fan (edge-connected)
    pair = counts == 2
    o1 = order[starts[pair]]
    o2 = order[starts[pair] + 1]
    t1, k1 = o1 // 3, o1 % 3
    t2, k2 = o2 // 3, o2 % 3
    a1, b1 = 3 * t1 + k1, 3 * t1 + (k1 + 1) % 3
    same = T[t2, k2] == T[t1, k1]
    a2 = np.where(same, 3 * t2 + k2, 3 * t2 + (k2 + 1) % 3)
    b2 = np.where(same, 3 * t2 + (k2 + 1) % 3, 3 * t2 + k2)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nc = 3 * len(T)
    g = coo_matrix((np.ones(2 * len(a1)), (np.r_[a1, b1], np.r_[a2, b2])), shape=(nc, nc))
    _, label = connected_components(g, directed=False)
    vp = np.unique(np.stack([T.ravel(), label], axis=1), axis=0)
    fans = np.bincount(vp[:, 0], minlength=nv)
    if (fans > 1).any():
        v = int(np.flatnonzero(fans > 1)[0])
        raise InputError(f"{name} is not a 2-manifold: {int(fans[v])} separate fans of "
                         f"triangles meet at vertex {v} = {V[v].tolist()} "
                         f"({int((fans > 1).sum())} such vertices)")
    # two triangles folded flat onto each other across their edge (the surface doubles
    # back; the self-crossing test skips neighbours): their far corners leave the edge in
    # the same direction, whatever the triangles' orientation
    ea, eb = V[T[t1, k1]], V[T[t1, (k1 + 1) % 3]]
    e = eb - ea
    e = e / np.linalg.norm(e, axis=1)[:, None]
    u1 = V[T[t1, (k1 + 2) % 3]] - ea
    u2 = V[T[t2, (k2 + 2) % 3]] - ea
    u1 -= np.einsum("ij,ij->i", u1, e)[:, None] * e
    u2 -= np.einsum("ij,ij->i", u2, e)[:, None] * e
    cos = np.einsum("ij,ij->i", u1, u2) / (np.linalg.norm(u1, axis=1)
                                          * np.linalg.norm(u2, axis=1))
    folded = cos > 1.0 - FOLD_COSINE
    if folded.any():
        g = int(np.flatnonzero(folded)[0])
        raise InputError(f"{name} folds back on itself: triangles {int(t1[g])} and "
                         f"{int(t2[g])} lie on each other across their edge "
                         f"({int(T[t1[g], k1[g]])}, {int(T[t1[g], (k1[g] + 1) % 3])}) "
                         f"({int(folded.sum())} such edges); repair the mesh")
    boundary = np.stack([lo[order[starts[counts == 1]]], hi[order[starts[counts == 1]]]],
                        axis=1).astype(np.int64)
    tg = coo_matrix((np.ones(len(t1)), (t1, t2)), shape=(len(T), len(T)))
    ncomp, _ = connected_components(tg, directed=False)
    n_edges = len(starts)
    info = {"boundary_edges": boundary, "n_edges": int(n_edges),
            "euler_characteristic": int(nv - n_edges + len(T)), "dropped_vertices": int(dropped),
            "components": int(ncomp)}
    return np.ascontiguousarray(V), np.ascontiguousarray(T), info


#: barycentric coordinate below which a point counts as lying on its triangle's edge or vertex
#: (closest-point projections land there to rounding, ~1e-16)
FEATURE_BARYCENTRIC = 1e-9


def local_origin(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The point a mesh with the bounding box ``[lo, hi]`` is held about: the box's centre
    rounded to a multiple of the power of two ``2^k >= max(hi - lo)``.

    The difference of a coordinate and this origin is then exact (both are multiples of the
    coordinate's last digit), so moving points to the mesh's own coordinates and back costs
    one rounding, on the way back only; and a mesh that reaches the origin, or nearly, gets
    the origin 0 -- its numbers are those of the mesh as given.

    Returns
    -------
    (3,) float64
    """
    size = float(np.max(hi - lo))
    step = 2.0 ** np.ceil(np.log2(size)) if size > 0 else 1.0
    return np.round(0.5 * (lo + hi) / step) * step + 0.0   # + 0.0: no -0.0


class TriangleMesh(EmbeddedSurface):
    """A triangulated 2-manifold in R^3, closed or with boundary.

    Parameters
    ----------
    vertices : (nv, 3) array_like of float
        Vertex coordinates (any length unit).
    triangles : (nt, 3) array_like of int
        Vertex indices of the triangles (either orientation).
    name : str, optional
        Name in reports.

    Notes
    -----
    Validated by :func:`validate_mesh`.  Everything is computed in the mesh's own coordinates,
    about :attr:`local_origin` (near the centre of its bounding box, :func:`local_origin`):
    points are moved there and back at each method's boundary, so that a mesh far from the
    origin (georeferenced coordinates) keeps the digits of its own size.  The cells are the
    restricted Voronoi diagram
    (:mod:`sphcvt.tessellation.rvd`): every triangle clipped by the 3-D Voronoi cells of the
    generators, exact polygon integrals (closed forms for a constant density, triangle rules
    otherwise).  ``project`` is the closest point of the mesh (a bounding-volume hierarchy
    over the triangles, :class:`sphcvt.tessellation.bvh.TriangleBVH`); the tangent plane at a
    point is that of the triangle it lies on (Liu et al. 2009, eq. 7, with the mesh's
    piecewise constant normal).  Sampling is uniform by area: a triangle by its area, then a
    uniform point in it.
    """

    noun = "the mesh"

    def __init__(self, vertices, triangles, *, name: str | None = None) -> None:
        V, T, info = validate_mesh(vertices, triangles)
        # held read-only: copies where they are the caller's own arrays (a user's vertex
        # array had been made read-only by building a mesh on it)
        self.vertices = V.copy() if np.may_share_memory(V, vertices) else V
        self.triangles = T.copy() if np.may_share_memory(T, triangles) else T
        self.vertices.setflags(write=False)
        self.triangles.setflags(write=False)
        self.info = info
        self._boundary = info["boundary_edges"] if len(info["boundary_edges"]) else None
        V = self.vertices
        lo, hi = V.min(axis=0), V.max(axis=0)
        self._box = (lo, hi)
        self._origin = local_origin(lo, hi)
        self._origin.setflags(write=False)
        self._local = V - self._origin if self._origin.any() else V   # exact differences
        # the farthest vertex from the vertices' mean: unchanged by rotations (a bounding
        # box's diagonal is not, and the preconditioner's shift and the tolerances scale
        # with it: P-L-BFGS on a turned mesh had ended in another minimum)
        c = self._local.mean(axis=0)
        self._scale = float(np.sqrt(np.max(np.einsum("ij,ij->i", self._local - c,
                                                     self._local - c))))
        self._local.setflags(write=False)
        self.name = name or f"mesh({len(T)})"
        self._mesh = None
        self._bvh = None
        self._cdf = None
        self._creased = None
        self._located: dict = {}
        self._centred = None
        self._check_embedded()

    def _check_embedded(self) -> None:
        """Refuse a mesh that crosses itself: triangles that share no vertex yet meet, or
        come within ``sphcvt.tol.duplicate`` of its size (closest points and the restricted
        diagram are then ambiguous where the sheets meet).  One walk of the BVH per triangle,
        about a second for 6.6e5 triangles; the tree is the one :meth:`project` uses."""
        pairs = self._tree().self_intersections(eps=tol.duplicate * 2.0 * self._scale,
                                               limit=5)
        if len(pairs):
            i, j = (int(k) for k in pairs[0])
            more = (f"{len(pairs)} such pairs found, the search stopped there" if len(pairs) == 5
                    else f"{len(pairs)} such pair{'s' if len(pairs) > 1 else ''}")
            raise InputError(
                f"{self.name} crosses itself: triangles {i} = {self.triangles[i].tolist()} and "
                f"{j} = {self.triangles[j].tolist()} share no vertex but intersect ({more}); "
                "closest points and Voronoi cells are ambiguous there: repair the mesh "
                "(remove the self-intersections)")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def read(cls, path, *, merge_duplicates: bool = True, name: str | None = None
             ) -> "TriangleMesh":
        """Read a surface mesh (OBJ, PLY, STL, VTK/VTP/VTU/VTM, OFF, ...): meshio, then plain OBJ
        and OFF readers or VTK's readers for files meshio refuses (:mod:`._mesh_io`).

        Parameters
        ----------
        path : str or PathLike
            The file; the format follows the extension.
        merge_duplicates : bool
            Merge vertices at the same place first -- STL stores every triangle's corners
            separately -- within ``sphcvt.tol.duplicate`` of the mesh's size, or four float32
            steps of its largest coordinate for single-precision files, and within a fifth of
            the shortest edge at each vertex (:func:`merge_vertices`,
            :func:`sphcvt.surfaces._mesh_io.read_triangles`).
        name : str, optional
            Name in reports (default: the file name).

        Notes
        -----
        Triangles are taken as they are; quadrilaterals are split into two triangles and
        other polygons fanned, or ear-clipped where they are concave.  Planar files with 2
        coordinates get z = 0.
        """
        from ._mesh_io import read_triangles

        p = os.fspath(path)
        pts, T = read_triangles(p, merge_duplicates=merge_duplicates)
        return cls(pts, T, name=name or os.path.basename(p))

    # ------------------------------------------------------------------ geometry
    @property
    def area(self) -> float:
        return self.rvd_mesh().area

    @property
    def length_scale(self) -> float:
        """The largest distance of a vertex from the vertices' mean (invariant under rotations
        and translations of the mesh)."""
        return self._scale

    @property
    def euler_characteristic(self) -> int:
        """V - E + F."""
        return self.info["euler_characteristic"]

    @property
    def boundary(self):
        """(k, 2) int64: the boundary edges (vertex pairs), or None for a closed mesh."""
        return self._boundary

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        return self._box[0].copy(), self._box[1].copy()

    @property
    def local_origin(self) -> np.ndarray:
        """(3,) float: the point the mesh's own coordinates are taken about
        (:func:`local_origin`; zero for a mesh that reaches the origin)."""
        return self._origin

    def rvd_mesh(self):
        """The triangulation (:class:`~sphcvt.tessellation.rvd.MeshData`); the diagram is
        clipped on that of :meth:`centred`, in the mesh's own coordinates."""
        if self._mesh is None:
            from ..tessellation.rvd import MeshData

            self._mesh = MeshData(self.vertices, self.triangles)
        return self._mesh

    def _tree(self):
        """The BVH over the triangles, in the mesh's own coordinates (queries take points
        minus :attr:`local_origin`)."""
        if self._bvh is None:
            from ..tessellation.bvh import TriangleBVH

            self._bvh = TriangleBVH(self._local, self.triangles)
        return self._bvh

    def _inward(self, x) -> np.ndarray:
        """Points ``x`` (m, 3) in the mesh's own coordinates (exact differences)."""
        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        return x - self._origin if self._origin.any() else x

    def _outward(self, x: np.ndarray) -> np.ndarray:
        """Points ``x`` (m, 3) of the mesh's own coordinates in the caller's (one rounding)."""
        return x + self._origin if self._origin.any() else x

    def centred(self) -> "TriangleMesh":
        """This mesh in its own coordinates: the same triangles, vertices minus
        :attr:`local_origin`, sharing the triangulation and the BVH (itself where the origin
        is 0).  The evaluator computes on it, the generators moved once."""
        if not self._origin.any():
            return self
        if self._centred is None:
            import copy

            twin = copy.copy(self)
            twin.vertices = twin._local = self._local
            twin._origin = np.zeros(3)
            twin._box = (self._box[0] - self._origin, self._box[1] - self._origin)
            twin._mesh, twin._bvh = self.rvd_mesh().moved(self._local), self._tree()
            twin._located = {}
            twin._centred = twin
            self._centred = twin
        return self._centred

    def closest(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest points ``(m, 3)`` of the mesh to ``x``, their triangles ``(m,)`` and
        distances ``(m,)``: of triangles equally close (a point on an edge) the one of the
        lowest index (:class:`~sphcvt.tessellation.bvh.TriangleBVH`)."""
        p, tri, dist = self._tree().query(self._inward(x))
        return self._outward(p), tri, dist

    def project(self, x: np.ndarray) -> np.ndarray:
        """The closest points of the mesh ``(m, 3)`` (non-finite rows give NaN)."""
        x = np.asarray(x, dtype=float).reshape(-1, 3)
        ok = np.isfinite(x).all(axis=1)
        out = np.full(x.shape, np.nan)
        if ok.any():
            out[ok] = self.closest(x[ok])[0]
        return out

    def distance(self, x: np.ndarray) -> np.ndarray:
        return self.closest(x)[2]

    def locate(self, points: np.ndarray) -> np.ndarray:
        """(m,) int64: the triangle each point lies on (its closest triangle); the last few
        answers are cached."""
        return self._located_at(points)[0]

    def _located_at(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The closest triangle ``(m,)`` of each point and the barycentric coordinates
        ``(m, 3)`` of its closest point there (the BVH's own, one query); cached for the
        last few point sets."""
        import hashlib

        pts = np.ascontiguousarray(points, dtype=np.float64)
        key = hashlib.blake2b(pts.tobytes(), digest_size=16).digest() + bytes(str(pts.shape),
                                                                              "ascii")
        hit = self._located.get(key)
        if hit is None:
            _, tri, _, bary = self._tree().query(self._inward(pts), barycentric=True)
            hit = (tri, bary)
            if len(self._located) >= 4:
                self._located.pop(next(iter(self._located)))
            self._located[key] = hit
        return hit

    def normals_at(self, points: np.ndarray) -> np.ndarray:
        """(m, 3) float: the unit normal of the triangle each point lies on."""
        return self.rvd_mesh().normals[self.locate(points)]

    @property
    def creased(self) -> bool:
        """Whether some neighbouring triangles are not coplanar (the optimizers' crease
        handling applies: :meth:`crease_gradient`, the line searches' one-sided ``φ'(0)``
        (:meth:`initial_velocity`) and Lloyd recovery,
        :meth:`sphcvt.optimize._descent.LineSearchRun.centroid_jump`)."""
        if self._creased is None:
            mesh = self.rvd_mesh()
            adj = mesh.adjacency
            t, k = np.nonzero(adj >= 0)
            cos = np.einsum("ij,ij->i", mesh.normals[t], mesh.normals[adj[t, k]])
            # |cos|: the triangles' orientation does not matter (validate_mesh)
            self._creased = bool((np.abs(cos) < 1.0 - 1e-12).any())
        return self._creased

    def _feature_of(self, points: np.ndarray):
        """For each point: its triangle, the number of barycentric coordinates below
        :data:`FEATURE_BARYCENTRIC` (1: on an edge, 2: at a vertex) and which."""
        tri, lam = self._located_at(points)
        T = self.triangles[tri]
        small = lam < FEATURE_BARYCENTRIC
        return T, lam, small, small.sum(axis=1)

    def on_features(self, points: np.ndarray) -> np.ndarray:
        """(m,) bool: points on an edge or a vertex of their triangle (a barycentric
        coordinate below :data:`FEATURE_BARYCENTRIC`), where closest-point projections of
        points beyond a crease land."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        return self._feature_of(pts)[3] > 0

    def crease_gradient(self, moments, gradient: np.ndarray) -> np.ndarray:
        """The tangent gradient ``(m, 3)`` of the cells ``moments``
        (:class:`~sphcvt.tessellation.evaluation.CellMoments`) corrected for generators held
        on a crease.

        A generator on an edge (or vertex) whose constrained centroid ``proj(c_i)`` lies on
        the same edge line (is the same vertex) is held there: ``c_i - z_i`` lies in the
        crease's normal cone, and the one triangle's tangent gradient points across the
        crease, where no move along the surface lowers the energy.  Its gradient becomes its
        component along the edge (``2 m_i (z_i - proj(c_i))·e``, exact: ``c_i - proj(c_i)``
        is normal to the edge), or zero at a vertex.  Every other row is returned as given.
        """
        g = np.array(gradient, dtype=float, copy=True)
        if not self.creased:  # no crease: the triangles' common plane is the tangent plane
            return g
        pts = np.ascontiguousarray(moments.points, dtype=np.float64).reshape(-1, 3)
        mass = moments.mass
        T, lam, small, count = self._feature_of(pts)
        feat = np.flatnonzero((count > 0) & (mass > 0))
        if len(feat) == 0:
            return g
        # projected once, shared with the residuals; in the mesh's own coordinates
        pc = self._inward(moments.constrained_centroid[feat])
        tol = 1e-10 * self._scale
        V = self._local
        edge = count[feat] == 1
        if edge.any():
            f = feat[edge]
            j = np.argmax(small[f], axis=1)
            a = V[T[f, (j + 1) % 3]]
            b = V[T[f, (j + 2) % 3]]
            off = pc[edge] - a
            off -= along_edges(off, a, b)                       # distance from the edge line
            held = np.linalg.norm(off, axis=1) < tol
            h = f[held]
            g[h] = along_edges(g[h], a[held], b[held])
        vert = ~edge
        if vert.any():
            f = feat[vert]
            v = V[T[f, np.argmax(lam[f], axis=1)]]
            held = np.linalg.norm(pc[vert] - v, axis=1) < tol
            g[f[held]] = 0.0
        return g

    def retract(self, points: np.ndarray, direction: np.ndarray, alpha: float
                ) -> tuple[np.ndarray, np.ndarray]:
        """Move ``points`` ``(m, 3)`` along ``direction`` ``(m, 3)`` by ``alpha``: the closest
        points of the mesh to ``z + α d`` and their exact velocity ``d/dα``.

        The closest-point map is piecewise linear in ``α``: where the closest point lies
        inside a triangle its velocity is ``d`` projected to that triangle's plane, on an
        edge (a point beyond a convex crease, which the map folds onto it) ``d`` projected
        to the edge's line, at a vertex zero -- the feature the BVH's closest-point test
        reports (exact zero barycentric coordinates).  The line search's ``φ'(α)`` is then
        the true derivative of the energy along the retracted path, also where it folds onto
        a crease.

        The map can fold two points onto one (both beyond a convex corner go to the corner);
        it is left exact, and the evaluator refuses the coincident generators
        (:class:`~sphcvt.errors.DuplicatePointsError`), which the line searches take for a
        step too long: no optimizer accepts them.
        """
        z = np.asarray(points, dtype=float).reshape(-1, 3)
        d = np.asarray(direction, dtype=float).reshape(-1, 3)
        with np.errstate(over="ignore", invalid="ignore"):
            x = self._inward(z) + alpha * d
        ok = np.isfinite(x).all(axis=1)
        if not ok.all():  # a step too long for floating point: NaN rows, as project() gives
            new, vel = np.full(x.shape, np.nan), np.zeros_like(x)
            if ok.any():
                new[ok], vel[ok] = self.retract(z[ok], d[ok], alpha)
            return new, vel
        new, tri, _, bary = self._tree().query(x, barycentric=True)
        new = self._outward(new)
        zero = bary == 0.0
        count = zero.sum(axis=1)
        nrm = self.rvd_mesh().normals[tri]
        vel = reject_normal(d, nrm)
        edge = np.flatnonzero(count == 1)
        if len(edge):
            T = self.triangles[tri[edge]]
            j = np.argmax(zero[edge], axis=1)        # the vertex off the edge
            r = np.arange(len(edge))
            vel[edge] = along_edges(d[edge], self._local[T[r, (j + 1) % 3]],
                                    self._local[T[r, (j + 2) % 3]])
        vel[count >= 2] = 0.0
        return new, vel

    def tangent(self, points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
        """``v - (v·n) n`` with n the normal of the triangle under each point."""
        return reject_normal(vectors, self.normals_at(points))

    # ------------------------------------------------------------------ sampling
    def uniform(self, m: int, rng: np.random.Generator) -> np.ndarray:
        """``m`` points uniform by area."""
        if self._cdf is None:
            c = np.cumsum(self.rvd_mesh().areas)
            self._cdf = c / c[-1]
        t = np.minimum(np.searchsorted(self._cdf, rng.random(m), side="right"),
                       len(self._cdf) - 1)
        r1 = np.sqrt(rng.random(m))
        r2 = rng.random(m)
        V, T = self._local, self.triangles
        return self._outward((1 - r1)[:, None] * V[T[t, 0]] + (r1 * (1 - r2))[:, None]
                             * V[T[t, 1]] + (r1 * r2)[:, None] * V[T[t, 2]])

    # ------------------------------------------------------------------ bookkeeping
    def signature(self) -> dict:
        import hashlib

        h = hashlib.sha1(self.vertices.tobytes())
        h.update(self.triangles.tobytes())
        return {"surface": "mesh", "n_vertices": int(len(self.vertices)),
                "n_triangles": int(len(self.triangles)), "sha1": h.hexdigest()}

    def __repr__(self) -> str:
        return (f"TriangleMesh(<{len(self.vertices)} vertices, {len(self.triangles)} "
                f"triangles>, name={self.name!r})")


def merge_vertices(points: np.ndarray, triangles: np.ndarray, *, rel: float | None = None,
                   ulps: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Merge the corners that stand for one vertex: closer than the weld radius -- ``rel``
    (default ``sphcvt.tol.duplicate``) times the mesh's size (the diagonal of the box around
    the vertices the triangles use) or, with ``ulps > 0``, that many float32 steps of the
    largest coordinate (coordinates stored in single precision: an STL file's corners of one
    vertex may differ in their last bits) -- *and* than a fifth of the shortest edge of every
    triangle they belong to.  Triangles with a repeated vertex (as the file gives them, or
    after the merge) are dropped.

    Welds chain (corners a few float32 steps apart, pair by pair, are one vertex), but a
    corner stays merged only within twice its radius of its group's first corner: no chain
    reaches farther, and no triangle with an edge of positive length can lose it (its
    corners are at least five radii apart).  Float32 coordinates far from the origin have
    steps of a few tenths of a unit at 1e6: four of them had welded a mesh with edges of
    0.4 into nothing.

    Parameters
    ----------
    points : (n, 3) float
    triangles : (t, 3) int
    rel : float, optional
    ulps : int
        Float32 steps (0: ``rel`` only).

    Returns
    -------
    points : (n, 3) float
        Unchanged (merged vertices stay, unreferenced).
    triangles : (t', 3) int64
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    P = np.asarray(points, dtype=float)
    T = np.asarray(triangles, dtype=np.int64)
    if not T.size or T.min() < 0 or T.max() >= len(P):
        return P, T  # the validation names the bad rows
    T = T[(T[:, 0] != T[:, 1]) & (T[:, 1] != T[:, 2]) & (T[:, 2] != T[:, 0])]
    if not np.isfinite(P[np.unique(T)]).all() or not T.size:
        return P, T  # the validation names the bad rows
    idx = np.unique(T)
    used = P[idx]  # a stray vertex far away must not widen the tolerance
    scale = float(np.linalg.norm(used.max(axis=0) - used.min(axis=0))) or 1.0
    r = (tol.duplicate if rel is None else rel) * scale
    if ulps > 0:
        r = max(r, float(ulps) * float(np.finfo(np.float32).eps) * float(np.abs(used).max()))
    from .._pairs import close_pairs

    pairs = idx[close_pairs(used, r)]   # STL's copies joined to their first copy only
    if not len(pairs):
        return P, T
    n = len(P)
    # each corner's radius: r, or a fifth of the shortest edge (of positive length) of its
    # triangles, where that is smaller
    a, b = T.ravel(), np.roll(T, -1, axis=1).ravel()
    length = np.linalg.norm(P[a] - P[b], axis=1)
    pos = length > 0
    edge = np.full(n, np.inf)
    np.minimum.at(edge, a[pos], length[pos])
    np.minimum.at(edge, b[pos], length[pos])
    radius = np.minimum(r, 0.2 * edge)
    d = np.linalg.norm(P[pairs[:, 0]] - P[pairs[:, 1]], axis=1)
    pairs = pairs[d <= np.minimum(radius[pairs[:, 0]], radius[pairs[:, 1]])]
    if not len(pairs):
        return P, T
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    first = np.full(label.max() + 1, n, dtype=np.int64)
    np.minimum.at(first, label, np.arange(n))
    to = first[label]
    # no chain carries a corner farther than twice its radius from its group's first corner
    far = idx[np.linalg.norm(used - P[to[idx]], axis=1)
              > 2.0 * np.minimum(radius[idx], radius[to[idx]])]
    to[far] = far
    T = to[T]
    keep = (T[:, 0] != T[:, 1]) & (T[:, 1] != T[:, 2]) & (T[:, 2] != T[:, 0])
    return P, T[keep]
