"""Reading surface-mesh files: meshio first, then plain OBJ and OFF readers or VTK's readers
(through pyvista) for the files meshio refuses.

meshio reads most files, but refuses some that other tools write every day: legacy VTK
``POLYDATA`` (what VTK, ParaView and pyvista write for a surface), OBJ files whose normals or
texture coordinates are indexed separately from the vertices (``vn`` count ≠ ``v`` count), and
OFF files with faces of more than three corners, XML ``.vtp``.  Those -- only when meshio's
message names that limitation, so that a damaged file stays refused -- go to plain OBJ and OFF
readers (:func:`read_obj`, :func:`read_off`) or to VTK's own readers (``pyvista.read``, a core
dependency) in a child process: VTK can crash on a damaged file (the fuzzer found a legacy
VTK file that does), and that must not end the caller's process.  Used by
:meth:`sphcvt.TriangleMesh.read` and :func:`sphcvt.geodesic.meshing.load_mesh`.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import warnings

import numpy as np

from ..errors import InputError

__all__ = ["read_polygons", "read_triangles", "read_off", "read_obj",
           "triangulate_polygons"]



class _Unreadable(Exception):
    """One reader's failure (its message goes into the final error)."""


def triangulate_polygons(blocks: list[np.ndarray], points: np.ndarray | None = None
                         ) -> np.ndarray:
    """Triangles of polygon blocks: a fan from the first corner, or, given the ``points``,
    ear clipping for a polygon the fan would fold over -- a concave face seen from a corner
    that does not see all of it (an L-shaped cap, as CAD and Blender write n-gons).

    Parameters
    ----------
    blocks : list of (m_k, k) int arrays
        Faces of ``k >= 3`` corners each.
    points : (n, 3) float, optional
        The vertices (without them every polygon is fanned).

    Returns
    -------
    (t, 3) int64
        Triangles with the polygons' winding: a polygon whose fan covers it (every fan
        triangle turning its way, flat ones included) keeps the fan ``(c0, c_j, c_{j+1})``.

    Raises
    ------
    InputError
        A polygon the fan folds over that has no ear (it crosses itself).
    """
    tris = []
    for b in blocks:
        b = np.asarray(b, dtype=np.int64)
        if b.ndim != 2 or b.shape[1] < 3 or not len(b):
            continue
        k = b.shape[1]
        folded = (_fan_folds(points, b) if points is not None and k > 3
                  else np.zeros(len(b), dtype=bool))
        fan = b[~folded]
        parts = [fan[:, [0, j, j + 1]] for j in range(1, k - 1)]
        parts += [_ear_clip(points, row) for row in b[folded]]
        t = np.concatenate(parts) if parts else np.zeros((0, 3), np.int64)
        if k > 3:  # a polygon's repeated corner (a triangle written as "1 2 3 3") adds nothing
            t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 2] != t[:, 0])]
        tris.append(t)
    return np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)


def _plane_coords(P: np.ndarray) -> np.ndarray:
    """Polygons ``P (m, k, 2|3)`` in coordinates of their own plane, ``(m, k, 2)``: the
    plane of Newell's normal (twice the vector area), about which the winding is
    counter-clockwise."""
    if P.shape[-1] == 2:
        P = np.concatenate([P, np.zeros(P.shape[:-1] + (1,))], axis=-1)
    c = P.mean(axis=1, keepdims=True)
    n = np.cross(P - c, np.roll(P, -1, axis=1) - c).sum(axis=1)
    nn = np.linalg.norm(n, axis=1, keepdims=True)
    nu = np.divide(n, nn, out=np.zeros_like(n), where=nn > 0)
    helper = np.where(np.abs(nu[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(nu, helper)
    e1 /= np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-300)
    e2 = np.cross(nu, e1)
    Q = P - c
    return np.stack([np.einsum("mkc,mc->mk", Q, e1), np.einsum("mkc,mc->mk", Q, e2)], axis=-1)


def _turn(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The turn of ``o -> a -> b`` in the plane (``(..., 2)`` points): ``(a - o) x (b - o)``
    over ``|a - o| |b - o|`` (the sine of the angle at ``o``; 0 where a side has no length).
    The one orientation test of the polygon code."""
    u, v = a - o, b - o
    cr = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    size = np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1)
    return np.divide(cr, size, out=np.zeros_like(cr), where=size > 0)


#: a turn whose sine is below minus this is the other way round (straight corners, flat
#: fan triangles and rounding in the polygon's plane are not)
_REFLEX = 1e-9


def _fan_folds(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Which polygons ``faces (m, k)`` a fan from their first corner folds over (a fan
    triangle turning against the polygon), ``(m,)``."""
    Q = _plane_coords(np.asarray(points, dtype=float)[faces])
    turns = _turn(Q[:, :1], Q[:, 1:-1], Q[:, 2:])
    return (turns < -_REFLEX).any(axis=1)


def _ear_clip(points: np.ndarray, row: np.ndarray) -> np.ndarray:
    """Ear clipping of one simple polygon (corner indices ``row`` into ``points``):
    ``(k' - 2, 3)`` triangles of its vertex indices, wound as the polygon; repeated corners
    (the same index, or the same place, one after the other) are dropped first."""
    P = np.asarray(points, dtype=float)[row]
    Q = _plane_coords(P[None])[0]
    keep = [0]
    for i in range(1, len(row)):
        if row[i] != row[keep[-1]] and not np.array_equal(Q[i], Q[keep[-1]]):
            keep.append(i)
    while len(keep) > 1 and (row[keep[-1]] == row[keep[0]]
                             or np.array_equal(Q[keep[-1]], Q[keep[0]])):
        keep.pop()
    idx = list(keep)
    out = []
    while len(idx) > 3:
        m = len(idx)
        for j in range(m):
            i0, i1, i2 = idx[j - 1], idx[j], idx[(j + 1) % m]
            a, b, c = Q[i0], Q[i1], Q[i2]
            if _turn(b, c, a) <= _REFLEX:
                continue  # a reflex or straight corner is no ear
            # no other corner inside the ear or on its sides (within the plane's rounding):
            # a corner on the closing diagonal would leave a flat triangle behind
            rest = np.array([r for r in idx if r not in (i0, i1, i2)])
            if len(rest):
                q = Q[rest]
                if ((_turn(a, b, q) >= -_REFLEX) & (_turn(b, c, q) >= -_REFLEX)
                        & (_turn(c, a, q) >= -_REFLEX)).any():
                    continue
            out.append((i0, i1, i2))
            del idx[j]
            break
        else:
            raise InputError(f"a polygonal face {row.tolist()[:12]} turns against itself "
                             "and has no ear: it crosses itself (not a simple polygon)")
    if len(idx) == 3:
        out.append(tuple(idx))
    return row[np.array(out, dtype=np.int64).reshape(-1, 3)]


def _meshio(p: str) -> tuple[np.ndarray, list[np.ndarray], list[str]]:
    import meshio

    said = io.StringIO()  # meshio prints its complaints; they go into our message
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(said), \
                contextlib.redirect_stderr(said):
            warnings.simplefilter("ignore", RuntimeWarning)  # STL sniffing of ASCII files
            m = meshio.read(p)
    except (Exception, SystemExit) as exc:  # meshio raises many types for unreadable
        # files, and calls sys.exit for some (a PLY or VTK file it cannot parse)
        why = " ".join(said.getvalue().split())
        if not isinstance(exc, SystemExit):
            why = f"{why} {exc}".strip()
        raise _Unreadable(why or type(exc).__name__) from None
    if said.getvalue().strip():  # what meshio said about a file it did read
        warnings.warn(f"meshio reading {p!r}: {' '.join(said.getvalue().split())}",
                      stacklevel=4)
    blocks, kinds = [], []
    for block in m.cells:
        kinds.append(block.type)
        data = np.asarray(block.data, dtype=np.int64)
        if (block.type in ("triangle", "quad") or block.type.startswith("polygon")) \
                and data.ndim == 2 and data.shape[1] >= 3:
            blocks.append(data)
    pts = np.asarray(m.points)
    return (pts if pts.dtype == np.float32 else pts.astype(float)), blocks, kinds


#: run in a child process: VTK's readers can crash (a segmentation fault) on damaged files,
#: which must not end the caller's process
_VTK_CHILD = """
import sys, warnings
import numpy as np
import pyvista as pv
warnings.simplefilter("ignore")
mesh = pv.read(sys.argv[1])
if isinstance(mesh, pv.MultiBlock):
    mesh = mesh.combine()
if not isinstance(mesh, pv.PolyData):
    mesh = mesh.extract_surface()
mesh = mesh.triangulate()
pts = np.asarray(mesh.points)
np.savez(sys.argv[2], points=pts if pts.dtype == np.float32 else pts.astype(float),
         faces=np.asarray(mesh.faces, np.int64))
"""

#: seconds VTK's reader may take in the child process
VTK_TIMEOUT = 120.0


def _pyvista(p: str) -> tuple[np.ndarray, list[np.ndarray], list[str]]:
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory(prefix="sphcvt-vtk-") as tmp:
        out = os.path.join(tmp, "mesh.npz")
        try:
            proc = subprocess.run([sys.executable, "-c", _VTK_CHILD, os.path.abspath(p), out],
                                  capture_output=True, text=True, errors="replace",
                                  timeout=VTK_TIMEOUT)
        except subprocess.TimeoutExpired:
            raise _Unreadable(f"VTK's reader took more than {VTK_TIMEOUT:g} s") from None
        except OSError as exc:
            raise _Unreadable(f"VTK's reader could not be started ({exc})") from None
        if proc.returncode != 0 or not os.path.exists(out):
            last = re.sub(r"\x1b\[[0-9;]*m", "", proc.stderr).strip()   # VTK's colours
            last = (last.splitlines() or [""])[-1][:300]
            how = (f"crashed (signal {-proc.returncode})" if proc.returncode < 0
                   else f"failed ({last or f'exit {proc.returncode}'})")
            raise _Unreadable(f"VTK's reader {how}")
        with np.load(out) as z:
            pts, faces = z["points"], z["faces"]
    if len(faces) % 4 or (len(faces) and (faces[::4] != 3).any()):
        raise _Unreadable("VTK's triangulation left faces that are not triangles")
    return (pts, [faces.reshape(-1, 4)[:, 1:]], ["triangle"] if len(faces) else [])


def read_obj(p: str) -> tuple[np.ndarray, list[np.ndarray], list[str]]:
    """A Wavefront OBJ file's vertices (``v``) and faces (``f``, any number of corners,
    ``i``, ``i/t``, ``i/t/n``, ``i//n`` and negative, relative indices); everything else
    (normals, texture coordinates, groups, materials, lines) ignored.

    Returns
    -------
    points : (n, 3) float
    blocks : list of (m_k, k) int64
        The faces grouped by their number of corners, 0-based.
    kinds : list of str
    """
    try:
        with open(p, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise _Unreadable(f"cannot read the OBJ file ({exc})") from None
    if b"\0" in raw:
        raise _Unreadable("not a text OBJ file (NUL bytes)")
    # a byte-order mark is dropped; bytes that are not UTF-8 (a Latin-1 group or material
    # name) can only be in names, which are ignored
    text = raw.decode("utf-8-sig", errors="replace")
    text = re.sub(r"\\[ \t]*\r?\n", " ", text)     # a backslash continues the line
    verts: list[list[float]] = []
    groups: dict[int, list[list[int]]] = {}
    try:
        for number, line in enumerate(text.splitlines(), 1):
            parts = line.split("#", 1)[0].split()
            if not parts:
                continue
            if parts[0] == "v":
                if len(parts) < 4:
                    raise ValueError(f"line {number}: a vertex needs 3 coordinates")
                verts.append([float(x) for x in parts[1:4]])
            elif parts[0] == "f":
                face = []
                for tok in parts[1:]:
                    i = int(tok.split("/", 1)[0])
                    if i == 0:
                        raise ValueError(f"line {number}: OBJ indices start at 1")
                    face.append(i - 1 if i > 0 else len(verts) + i)
                if len(face) < 3:
                    raise ValueError(f"line {number}: a face needs 3 corners")
                groups.setdefault(len(face), []).append(face)
    except ValueError as exc:
        raise _Unreadable(f"malformed OBJ file ({exc})") from None
    pts = np.array(verts, dtype=float).reshape(-1, 3)
    blocks = [np.array(v, dtype=np.int64) for _, v in sorted(groups.items())]
    return pts, blocks, [f"polygon{k}" for k in sorted(groups)]


def read_off(p: str) -> tuple[np.ndarray, list[np.ndarray], list[str]]:
    """An OFF file: header ``OFF`` (any case) with the optional prefixes ``ST``, ``C``,
    ``N``, ``4`` (texture coordinates, colours and normals per vertex are skipped; ``4OFF``'s
    homogeneous coordinates are divided by w), the counts on the header line or the next,
    then one vertex per line and one face per line (any number of corners, a colour after
    them ignored), or vertices and faces as a free-format token stream; ``#`` comments.
    ``nOFF`` (other dimensions than 3) and binary OFF are refused.

    Returns
    -------
    points : (n, 3) float
    blocks : list of (m_k, k) int64
        The faces grouped by their number of corners.
    kinds : list of str
    """
    try:
        with open(p, "rb") as fh:
            text = fh.read().decode("utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise _Unreadable(f"not an ASCII OFF file ({exc})") from None
    lines = [ln.split("#", 1)[0].split() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    if not lines:
        raise _Unreadable("an empty OFF file")
    match = re.fullmatch(r"(ST)?(C)?(N)?(4)?(n)?(?i:off)", lines[0][0])
    if match is None or "BINARY" in (x.upper() for x in lines[0][1:]):
        raise _Unreadable(f"no (ASCII, 3-D) OFF header: {lines[0][0]!r}")
    if match.group(5):
        raise _Unreadable("nOFF files (vertices of another dimension than 3) are not read")
    homogeneous = bool(match.group(4))
    first = 4 if homogeneous else 3              # the coordinates of each vertex
    try:
        if len(lines[0]) >= 3:                   # the counts on the header line
            counts, body = lines[0][1:], lines[1:]
        else:
            counts, body = lines[1], lines[2:]
        nv, nf = int(counts[0]), int(counts[1])
        if nv < 0 or nf < 0:
            raise ValueError("negative counts")
        if len(body) >= nv + nf and all(len(ln) >= first for ln in body[:nv]):
            # one vertex per line (what writers do): colours / normals after it skipped
            vals = np.array([ln[:first] for ln in body[:nv]], dtype=float).reshape(nv, first)
            faces = body[nv:nv + nf]
        else:                                    # free format: vertices as a token stream
            per_vertex = (first + (3 if match.group(3) else 0) + (4 if match.group(2) else 0)
                          + (2 if match.group(1) else 0))
            flat = [t for ln in body for t in ln]
            vals = np.array(flat[:nv * per_vertex], dtype=float)
            if len(vals) != nv * per_vertex:
                raise ValueError(f"{nv} vertices announced, {len(vals) // per_vertex} given")
            vals = vals.reshape(nv, per_vertex)[:, :first]
            rest = flat[nv * per_vertex:]
            faces = []
            while rest and len(faces) < nf:      # a face's corners (no colours here)
                c = int(rest[0])
                faces.append(rest[:1 + c])
                rest = rest[1 + c:]
        pts = vals[:, :3].copy()
        if homogeneous:
            w = vals[:, 3]
            if not (np.abs(w) > 0).all():
                raise ValueError("a homogeneous coordinate w = 0")
            pts /= w[:, None]
        if len(faces) != nf:
            raise ValueError(f"{nf} faces announced, {len(faces)} given")
        groups: dict[int, list[list[int]]] = {}
        for ln in faces:                         # "c i_1 ... i_c [colour]"
            c = int(ln[0])
            if c < 3 or len(ln) < c + 1:
                raise ValueError(f"a face {' '.join(ln[:8])!r} with fewer than 3 corners or "
                                 "fewer corners than it announces")
            groups.setdefault(c, []).append([int(x) for x in ln[1:c + 1]])
    except (ValueError, IndexError) as exc:
        raise _Unreadable(f"malformed OFF file ({exc})") from None
    blocks = [np.array(v, dtype=np.int64) for _, v in sorted(groups.items())]
    return pts, blocks, [f"polygon{c}" for c in sorted(groups)]


def _ply_header(p: str) -> list[list[str]] | None:
    """The lines of a PLY file's header (split into words), or None when the file does not
    start with ``ply`` or has no ``end_header`` in its first 64 KiB."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(65536)
    except OSError:
        return None
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return None
    return [ln.split() for ln in head[:end].decode("ascii", "replace").splitlines()]


def _ply_header_ok(p: str) -> bool:
    """Whether ``p`` has a complete PLY header (``ply``, a known ``format`` line, ``element
    vertex`` and ``element face`` declarations, ``end_header``) -- a file meshio refuses for a
    layout it does not read (per-face properties in a binary file, a face list named
    ``vertex_index``), not a damaged one."""
    lines = _ply_header(p)
    if lines is None:
        return False
    formats = {"ascii", "binary_little_endian", "binary_big_endian"}
    return (any(ln[:1] == ["format"] and len(ln) > 1 and ln[1] in formats for ln in lines)
            and any(ln[:2] == ["element", "vertex"] for ln in lines)
            and any(ln[:2] == ["element", "face"] for ln in lines))


#: extension -> (does meshio's message name the limitation?, the other reader's name, reader)
_FALLBACKS = {
    ".vtk": (lambda why, p: "POLYDATA" in why, "VTK (pyvista)", _pyvista),
    ".vtp": (lambda why, p: "deduce file format" in why, "VTK (pyvista)", _pyvista),
    # the OBJ reader is plain Python (a damaged file is refused, it cannot crash): always
    ".obj": (lambda why, p: True, "the OBJ reader", read_obj),
    ".off": (lambda why, p: ("triangular faces" in why or "first line" in why
                             or "unmatched data" in why), "the OFF reader", read_off),
    ".ply": (lambda why, p: _ply_header_ok(p), "VTK (pyvista)", _pyvista),
}


def read_polygons(path) -> tuple[np.ndarray, list[np.ndarray], list[str]]:
    """The vertices and polygon faces of a surface-mesh file.

    Parameters
    ----------
    path : str or PathLike

    Returns
    -------
    points : (n, 2 or 3) float
    blocks : list of (m_k, k) int64
        Faces (triangles, quadrilaterals, polygons), 0-based.
    kinds : list of str
        The cell types the file holds (for messages).

    Raises
    ------
    FileNotFoundError
    InputError
        No reader could read it (each reader's reason is in the message).
    """
    try:
        import meshio  # noqa: F401
    except ImportError:  # pragma: no cover - meshio is in the "mesh" extra
        raise ImportError("reading meshes needs meshio: pip install 'sphcvt[mesh]'") from None
    p = os.fspath(path)
    if not os.path.exists(p):
        raise FileNotFoundError(f"mesh file {p!r} does not exist")
    ext = os.path.splitext(p)[1].lower()
    if ext == ".ply" and _ply_header(p) is None:
        # meshio reads a PLY header line by line until "end_header": without one it never
        # returns (a truncated or damaged file)
        raise InputError(f"mesh file {p!r} could not be read (no PLY header ending in "
                         "'end_header' in its first 64 KiB: damaged or not a PLY file)")
    try:
        got = _meshio(p)
    except _Unreadable as exc:
        first = str(exc)
    else:
        # meshio passes an OBJ's negative (relative) indices through as they are, and a
        # vertex's colour or weight (``v x y z r g b``, ``v x y z w``) as more coordinates
        if ext == ".obj" and (any(len(b) and b.min() < 0 for b in got[1])
                              or (got[0].ndim == 2 and got[0].shape[1] > 3)):
            try:
                return read_obj(p)
            except _Unreadable as exc:
                raise InputError(f"mesh file {p!r} could not be read (the OBJ reader: "
                                 f"{exc})") from None
        return got
    # only the files meshio refuses for a known limitation of its own go on to another
    # reader (a damaged file stays meshio's refusal: VTK's readers are lenient)
    fallback = _FALLBACKS.get(ext)
    reasons = [f"meshio: {first}"]
    if fallback is not None and fallback[0](first, p):
        try:
            return fallback[2](p)
        except _Unreadable as exc:
            reasons.append(f"{fallback[1]}: {exc}")
    raise InputError(f"mesh file {p!r} could not be read ({'; '.join(reasons)})")


def read_triangles(path, *, merge_duplicates: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The vertices and triangles of a surface-mesh file, checked and welded.

    Polygons are triangulated (:func:`triangulate_polygons`); with ``merge_duplicates``
    vertices at the same place are merged (:func:`sphcvt.surfaces.mesh.merge_vertices`) --
    STL stores every triangle's corners separately -- within the precision of the file's
    numbers: ``sphcvt.tol.duplicate`` of the mesh's size, or four float32 steps of its
    largest coordinate for single-precision coordinates (STL always; PLY, VTK or OBJ where
    the file stores float32).

    Parameters
    ----------
    path : str or PathLike
    merge_duplicates : bool

    Returns
    -------
    points : (n, 3) float64
        Planar files (2 coordinates) get z = 0.
    triangles : (t, 3) int64

    Raises
    ------
    FileNotFoundError
    InputError
        Unreadable, no vertices, no triangles, or faces referring to missing vertices.
    """
    from .mesh import merge_vertices

    p = os.fspath(path)
    pts, blocks, kinds = read_polygons(p)
    single = pts.dtype == np.float32 or os.path.splitext(p)[1].lower() == ".stl"
    pts = np.asarray(pts, dtype=float)
    if pts.size == 0:
        raise InputError(f"mesh file {p!r} has no vertices")
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise InputError(f"mesh file {p!r}: points must have 2 or 3 coordinates, got "
                         f"shape {pts.shape}")
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(len(pts))])
    for b in blocks:  # before anything indexes with them (found by the long fuzz run)
        bad = np.flatnonzero(((b < 0) | (b >= len(pts))).any(axis=1)) if b.ndim == 2 else []
        if len(bad):
            raise InputError(f"mesh file {p!r}: face {b[bad[0]].tolist()[:12]} refers to a "
                             f"vertex outside 0..{len(pts) - 1} ({len(bad)} such faces)")
    T = triangulate_polygons(blocks, pts)
    if not len(T):
        kinds = ", ".join(sorted(set(kinds))) or "none"
        raise InputError(f"mesh file {p!r} has no triangles (cell types: {kinds})")
    if merge_duplicates:
        pts, T = merge_vertices(pts, T, ulps=4 if single else 0)
    return pts, T
