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

from .._vectors import tangent_frame
from ..errors import InputError, MeshFileWarning

__all__ = ["read_polygons", "read_triangles", "read_off", "read_obj", "read_stl",
           "read_vtk_legacy", "triangulate_polygons"]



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
        A polygon whose sides cross, or whose vector area is zero (a symmetric bow tie), or
        one the fan folds over that has no ear.
    """
    tris = []
    for b in blocks:
        b = np.asarray(b, dtype=np.int64)
        if b.ndim != 2 or b.shape[1] < 3 or not len(b):
            continue
        k = b.shape[1]
        if points is not None and k > 3:
            folded = _fan_folds(_refuse_crossing(points, b))
        else:
            folded = np.zeros(len(b), dtype=bool)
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
    e1, e2 = tangent_frame(nu)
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


def _refuse_crossing(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Refuse polygons ``faces (m, k)`` whose sides cross (a bow tie, a pentagram), in the
    polygon's own plane -- Newell's, or for a polygon of zero vector area (a symmetric bow tie)
    the plane its corners span; touching is not crossing, and corners on one line (a sliver)
    are left to the triangles' own checks.  Convex polygons (every turn one way, one turn in
    all) are passed in O(k); the others compare every pair of sides, in pieces of bounded
    memory.  Returns the polygons in their planes' coordinates ``(m, k, 2)`` (Newell's plane,
    where the fold test of :func:`_fan_folds` reads them)."""
    P = np.asarray(points, dtype=float)[faces]
    m, k = faces.shape
    c = P.mean(axis=1, keepdims=True)
    newell = np.linalg.norm(np.cross(P - c, np.roll(P, -1, axis=1) - c).sum(axis=1), axis=1)
    side2 = ((np.roll(P, -1, axis=1) - P) ** 2).sum(axis=(1, 2))
    flat = newell <= 1e-12 * side2
    newell_q = _plane_coords(P)
    Q = newell_q.copy()
    if flat.any():   # the plane of the two largest principal directions
        R = P[flat] - c[flat]
        _, _, vt = np.linalg.svd(R, full_matrices=False)
        Q[flat] = np.einsum("mkc,mdc->mkd", R, vt[:, :2])
    e = np.roll(Q, -1, axis=1) - Q
    cr = e[..., 0] * np.roll(e, -1, axis=1)[..., 1] - e[..., 1] * np.roll(e, -1, axis=1)[..., 0]
    dot = (e * np.roll(e, -1, axis=1)).sum(axis=-1)
    turning = np.abs(np.arctan2(cr, dot).sum(axis=1))
    convex = ~flat & ((_turn(Q, np.roll(Q, -1, axis=1), np.roll(Q, -2, axis=1)) >= -_REFLEX)
                      .all(axis=1)) & (turning < 3.0 * np.pi)
    rows = np.flatnonzero(~convex)
    if not len(rows):
        return newell_q
    i, j = np.triu_indices(k, 2)
    keep = ~((i == 0) & (j == k - 1))
    i, j = i[keep], j[keep]
    bad = np.zeros(m, dtype=bool)
    Qr = Q[rows]
    step = max(1, 250_000 // len(rows))   # ~40 MB of work arrays per piece
    for lo in range(0, len(i), step):
        a, b = Qr[:, i[lo:lo + step]], Qr[:, (i[lo:lo + step] + 1) % k]
        c2, d = Qr[:, j[lo:lo + step]], Qr[:, (j[lo:lo + step] + 1) % k]
        t1, t2 = _turn(a, b, c2), _turn(a, b, d)
        t3, t4 = _turn(c2, d, a), _turn(c2, d, b)
        cross = (((t1 > _REFLEX) & (t2 < -_REFLEX)) | ((t1 < -_REFLEX) & (t2 > _REFLEX))) \
            & (((t3 > _REFLEX) & (t4 < -_REFLEX)) | ((t3 < -_REFLEX) & (t4 > _REFLEX)))
        bad[rows] |= cross.any(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise InputError(f"a polygonal face {faces[first].tolist()[:12]} is not a simple "
                         f"polygon: it crosses itself (two of its sides cross; "
                         f"{int(bad.sum())} such faces of {k} corners)")
    return newell_q


def _fan_folds(Q: np.ndarray) -> np.ndarray:
    """Which polygons ``Q (m, k, 2)`` (in their own planes, :func:`_plane_coords`) a fan from
    their first corner folds over (a fan triangle turning against the polygon), ``(m,)``."""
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


def _meshio(p: str) -> tuple[np.ndarray, list[np.ndarray], list[str], int]:
    """meshio's points, polygon blocks, cell types, and the number of cells of every type."""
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
    cells = sum(len(block.data) for block in m.cells)   # faces of any size (a PLY's count)
    return (pts if pts.dtype == np.float32 else pts.astype(float)), blocks, kinds, cells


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
cells = mesh.n_cells
mesh = mesh.triangulate()
pts = np.asarray(mesh.points)
np.savez(sys.argv[2], points=pts if pts.dtype == np.float32 else pts.astype(float),
         faces=np.asarray(mesh.faces, np.int64), cells=cells)
"""

#: seconds VTK's reader may take in the child process
VTK_TIMEOUT = 120.0


def _pyvista(p: str) -> tuple[np.ndarray, list[np.ndarray], list[str], int]:
    """VTK's reader in a child process: points, triangles, cell types and the number of cells
    before triangulation."""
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
        errors = [ln for ln in re.sub(r"\x1b\[[0-9;]*m", "", proc.stderr).splitlines()
                  if "ERR|" in ln or ln.startswith("ERROR")]
        if errors:   # VTK reports a damaged file and returns what it read
            raise _Unreadable(f"VTK's reader reported an error ({errors[0].strip()[:300]})")
        with np.load(out) as z:
            pts, faces, cells = z["points"], z["faces"], int(z["cells"])
    if len(faces) % 4 or (len(faces) and (faces[::4] != 3).any()):
        raise _Unreadable("VTK's triangulation left faces that are not triangles")
    return (pts, [faces.reshape(-1, 4)[:, 1:]], ["triangle"] if len(faces) else [], cells)


def _read_bytes(p: str, kind: str) -> bytes:
    """The whole file, or the plain readers' refusal naming its ``kind`` (OBJ, VTK, STL)."""
    try:
        with open(p, "rb") as fh:
            return fh.read()
    except OSError as exc:
        raise _Unreadable(f"cannot read the {kind} file ({exc})") from None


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
    raw = _read_bytes(p, "OBJ")
    if b"\0" in raw:
        raise _Unreadable("not a text OBJ file (NUL bytes)")
    # a byte-order mark is dropped; bytes that are not UTF-8 (a Latin-1 group or material
    # name) can only be in names, which are ignored
    text = raw.decode("utf-8-sig", errors="replace")
    text = re.sub(r"\\[ \t]*\r?\n", " ", text)     # a backslash continues the line
    verts: list[list[float]] = []
    groups: dict[int, list[list[int]]] = {}
    lines_of: dict[int, list[int]] = {}   # the line number of every face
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
                if min(face) < 0:   # a relative index before the vertex it counts back to
                    raise ValueError(f"line {number}: face {line.strip()[:80]!r} counts back "
                                     f"past the first vertex ({len(verts)} read so far)")
                groups.setdefault(len(face), []).append(face)
                lines_of.setdefault(len(face), []).append(number)
    except ValueError as exc:
        raise _Unreadable(f"malformed OBJ file ({exc})") from None
    for k, faces in groups.items():   # the indices as written in the file, 1-based
        high = np.flatnonzero(np.array(faces).max(axis=1) >= len(verts))
        if len(high):
            number = lines_of[k][high[0]]
            line = text.splitlines()[number - 1].strip()
            raise _Unreadable(f"malformed OBJ file (line {number}: face {line[:80]!r} refers "
                              f"to a vertex beyond the file's {len(verts)} (OBJ indices "
                              f"1..{len(verts)}); {len(high)} such faces)")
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


#: legacy VTK data types -> numpy (binary legacy files are big-endian)
_VTK_TYPES = {"bit": None, "unsigned_char": "u1", "char": "i1", "short": "i2",
              "unsigned_short": "u2", "int": "i4", "unsigned_int": "u4", "long": "i8",
              "unsigned_long": "u8", "vtktypeint64": "i8", "vtktypeuint64": "u8",
              "vtkidtype": "i4", "float": "f4", "double": "f8"}

#: VTK cell types kept (their corners as a polygon; the pixel's are in lexicographic order)
_VTK_CELLS = {5: "triangle", 6: "triangle_strip", 7: "polygon", 8: "pixel", 9: "quad"}


class _LegacyVTK:
    """A cursor over a legacy VTK file's body: keyword lines and counted values, in ASCII (a
    token stream) or BINARY (big-endian raw values after each keyword line)."""

    def __init__(self, raw: bytes, start: int, binary: bool) -> None:
        self.raw, self.pos, self.binary = raw, start, binary
        if not binary:
            self.tokens = raw[start:].split()
            self.k = 0

    def keyword(self, nargs: int) -> list[str] | None:
        """The next keyword and its ``nargs`` arguments (None at the end of the file)."""
        if not self.binary:
            if self.k >= len(self.tokens):
                return None
            words = [t.decode("ascii", "replace") for t in self.tokens[self.k:self.k + 1]]
            n = {"POINTS": 2, "POLYGONS": 2, "TRIANGLE_STRIPS": 2, "VERTICES": 2, "LINES": 2,
                 "CELLS": 2, "CELL_TYPES": 1, "OFFSETS": 1, "CONNECTIVITY": 1,
                 "POINT_DATA": 1, "CELL_DATA": 1, "FIELD": 2}.get(words[0].upper(), 0)
            words = [t.decode("ascii", "replace") for t in self.tokens[self.k:self.k + 1 + n]]
            self.k += 1 + n
            return words
        while self.pos < len(self.raw):
            end = self.raw.find(b"\n", self.pos)
            end = len(self.raw) if end < 0 else end
            line = self.raw[self.pos:end].decode("ascii", "replace").split()
            self.pos = end + 1
            if line:
                return line
        return None

    def peek(self) -> str | None:
        """The next keyword without taking it."""
        if not self.binary:
            return (self.tokens[self.k].decode("ascii", "replace").upper()
                    if self.k < len(self.tokens) else None)
        pos = self.pos
        words = self.keyword(0)
        self.pos = pos
        return words[0].upper() if words else None

    def values(self, count: int, dtype: str, what: str) -> np.ndarray:
        """``count`` values of the legacy type ``dtype``."""
        code = _VTK_TYPES.get(dtype.lower())
        if code is None:
            raise _Unreadable(f"legacy VTK: {what} of type {dtype!r} are not read")
        if count < 0:
            raise _Unreadable(f"legacy VTK: {what}: a negative count {count}")
        if not self.binary:
            got = self.tokens[self.k:self.k + count]
            if len(got) < count:
                raise _Unreadable(f"legacy VTK file truncated: {what} announces {count} "
                                  f"values, the file holds {len(got)}")
            self.k += count
            try:
                return np.array(got, dtype=float if code[0] == "f" else np.int64)
            except ValueError as exc:
                raise _Unreadable(f"legacy VTK: {what}: {exc}") from None
        size = count * int(code[1:])
        if self.pos + size > len(self.raw):
            raise _Unreadable(f"legacy VTK file truncated: {what} announces {count} values "
                              f"({size} bytes), the file holds "
                              f"{max(len(self.raw) - self.pos, 0)} bytes")
        out = np.frombuffer(self.raw, dtype=">" + code, count=count, offset=self.pos)
        self.pos += size
        if self.pos < len(self.raw) and self.raw[self.pos:self.pos + 1] == b"\n":
            self.pos += 1
        return out.astype(float if code[0] == "f" else np.int64)

    def cells(self, n: int, size: int, what: str) -> list[np.ndarray]:
        """``n`` cells as index arrays: the classic ``count i_1 .. i_count`` list of ``size``
        values, or VTK 5's ``OFFSETS`` / ``CONNECTIVITY`` arrays (``n`` offsets)."""
        if self.peek() == "OFFSETS":
            kw = self.keyword(1)
            offsets = self.values(n, kw[1] if len(kw) > 1 else "vtktypeint64", f"{what} OFFSETS")
            kw = self.keyword(1)
            if not kw or kw[0].upper() != "CONNECTIVITY":
                raise _Unreadable(f"legacy VTK: {what} OFFSETS without CONNECTIVITY")
            conn = self.values(size, kw[1] if len(kw) > 1 else "vtktypeint64",
                               f"{what} CONNECTIVITY")
            if n == 0:
                return []
            if offsets[0] != 0 or (np.diff(offsets) < 0).any() or offsets[-1] > len(conn):
                raise _Unreadable(f"legacy VTK: {what} OFFSETS are not increasing from 0")
            return [conn[a:b] for a, b in zip(offsets[:-1], offsets[1:])]
        flat = self.values(size, "int", what)
        out, i = [], 0
        for _ in range(n):
            if i >= len(flat) or flat[i] < 0 or i + 1 + flat[i] > len(flat):
                raise _Unreadable(f"legacy VTK: {what}: {n} cells announced in {size} values, "
                                  "the counts do not add up")
            out.append(flat[i + 1:i + 1 + flat[i]])
            i += 1 + flat[i]
        if i != size:
            raise _Unreadable(f"legacy VTK: {what}: {size} values announced, the cells use {i}")
        return out


def _strip_triangles(strip: np.ndarray) -> list[list[int]]:
    """The triangles of a triangle strip, wound alike (every other one turned)."""
    s = [int(v) for v in strip]
    return [[s[i], s[i + 1], s[i + 2]] if i % 2 == 0 else [s[i + 1], s[i], s[i + 2]]
            for i in range(len(s) - 2)]


def read_vtk_legacy(p: str) -> tuple[np.ndarray, list[np.ndarray], list[str]]:
    """A legacy VTK file's points and surface cells (``DATASET POLYDATA``: ``POLYGONS`` and
    ``TRIANGLE_STRIPS``; ``DATASET UNSTRUCTURED_GRID``: triangles, quads, polygons, pixels and
    triangle strips), ASCII or BINARY, classic cell lists or VTK 5's offsets and
    connectivity; point and cell data, fields and metadata skipped.  Every section is read to
    its announced length: a truncated file is refused (VTK's own reader fills the missing
    values with zeros).  Other datasets (structured grids) raise ``_Unreadable`` with
    "DATASET" in the message.

    Returns
    -------
    points : (n, 3) float
    blocks : list of (m_k, k) int64
        The faces grouped by their number of corners.
    kinds : list of str
        The cell types found (kept or not).
    """
    raw = _read_bytes(p, "VTK")
    pos, head = 0, []
    while len(head) < 4 and pos < len(raw):      # version, title, ASCII|BINARY, DATASET
        end = raw.find(b"\n", pos)
        end = len(raw) if end < 0 else end
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if line or len(head) == 1:               # the title may be empty
            head.append(line)
    if len(head) < 4 or not head[0].lower().startswith("# vtk datafile"):
        raise _Unreadable("no legacy VTK header ('# vtk DataFile Version')")
    mode = head[2].upper()
    if mode not in ("ASCII", "BINARY"):
        raise _Unreadable(f"legacy VTK: the third line must be ASCII or BINARY, got {head[2]!r}")
    dataset = head[3].split()
    kind = dataset[1].upper() if len(dataset) > 1 and dataset[0].upper() == "DATASET" else None
    if kind not in ("POLYDATA", "UNSTRUCTURED_GRID"):
        raise _Unreadable(f"legacy VTK DATASET {kind or head[3]!r} is not read here")
    cur = _LegacyVTK(raw, pos, mode == "BINARY")
    pts = None
    polys: list[np.ndarray] = []
    strips: list[np.ndarray] = []
    ug_cells: list[np.ndarray] | None = None
    kinds: set[str] = set()
    while True:
        kw = cur.keyword(0)
        if kw is None:
            break
        key = kw[0].upper()
        try:
            if key == "POINTS":
                n, dtype = int(kw[1]), kw[2]
                pts = cur.values(3 * n, dtype, "POINTS").reshape(n, 3)
            elif key in ("POLYGONS", "TRIANGLE_STRIPS", "VERTICES", "LINES", "CELLS"):
                got = cur.cells(int(kw[1]), int(kw[2]), key)
                kinds.add(key.lower())
                if key == "POLYGONS":
                    polys += got
                elif key == "TRIANGLE_STRIPS":
                    strips += got
                elif key == "CELLS":
                    ug_cells = got
            elif key == "CELL_TYPES":
                types = cur.values(int(kw[1]), "int", "CELL_TYPES")
                if ug_cells is None or len(types) != len(ug_cells):
                    raise _Unreadable("legacy VTK: CELL_TYPES does not match CELLS")
                kinds.discard("cells")
                for t, c in zip(types.tolist(), ug_cells):
                    name = _VTK_CELLS.get(t, f"vtk cell type {t}")
                    kinds.add(name)
                    if t == 6:
                        strips.append(c)
                    elif t == 8 and len(c) == 4:
                        polys.append(c[[0, 1, 3, 2]])
                    elif t in (5, 7, 9):
                        polys.append(c)
            elif key == "FIELD":
                for _ in range(int(kw[2])):
                    arr = cur.keyword(0) if cur.binary else None
                    if not cur.binary:   # "name ncomp ntuples type" as four tokens
                        arr = [t.decode("ascii", "replace") for t in cur.tokens[cur.k:cur.k + 4]]
                        cur.k += 4
                    if arr is None or len(arr) < 4:
                        raise _Unreadable("legacy VTK file truncated in a FIELD")
                    cur.values(int(arr[1]) * int(arr[2]), arr[3], f"FIELD array {arr[0]!r}")
            elif key == "METADATA":   # VTK 9 writes it after an array; it ends at a blank line
                if cur.binary:
                    while cur.pos < len(cur.raw):
                        end = cur.raw.find(b"\n", cur.pos)
                        end = len(cur.raw) if end < 0 else end
                        line = cur.raw[cur.pos:end].strip()
                        cur.pos = end + 1
                        if not line:
                            break
                else:                 # in ASCII its lines are skipped up to the next keyword
                    known = {b"POINTS", b"POLYGONS", b"TRIANGLE_STRIPS", b"VERTICES",
                             b"LINES", b"CELLS", b"CELL_TYPES", b"POINT_DATA", b"CELL_DATA",
                             b"FIELD"}
                    while cur.k < len(cur.tokens) and cur.tokens[cur.k].upper() not in known:
                        cur.k += 1
            elif key in ("POINT_DATA", "CELL_DATA"):
                break                 # the geometry is complete: data is not needed
            else:
                raise _Unreadable(f"legacy VTK: unknown section {kw[0]!r}")
        except (ValueError, IndexError):
            raise _Unreadable(f"legacy VTK: a malformed {key} line {' '.join(kw)!r}") from None
    if pts is None:
        raise _Unreadable("legacy VTK file without POINTS")
    groups: dict[int, list] = {}
    for c in polys:
        if len(c) >= 3:
            groups.setdefault(len(c), []).append(c)
    for s in strips:
        for t in _strip_triangles(s):
            groups.setdefault(3, []).append(np.array(t))
    blocks = [np.array(v, dtype=np.int64).reshape(len(v), k) for k, v in sorted(groups.items())]
    return pts, blocks, sorted(kinds)


def _stl_is_ascii(head: bytes) -> bool:
    """Whether an STL file starting with ``head`` (its first 4 KiB) is ASCII: ``solid`` first
    (after a byte-order mark and blanks) and no NUL byte -- a binary file's floats and
    attribute words hold zeros; its 80-byte header may begin with "solid" too."""
    body = head[3:] if head.startswith(b"\xef\xbb\xbf") else head
    return body.lstrip()[:5].lower() == b"solid" and b"\0" not in head


def _binary_stl_count_wrong(p: str) -> bool:
    """Whether ``p`` is a binary STL file (not UTF-8 text) whose header's triangle count is
    not the one its size holds, or whose size is no binary STL's (truncated): meshio trusts
    the count, or reads such a file beginning with "solid" as an empty ASCII one."""
    try:
        size = os.path.getsize(p)
        with open(p, "rb") as fh:
            head = fh.read(min(size, 4096))
    except OSError:
        return False
    if _stl_is_ascii(head):
        return False
    if size < 84 or (size - 84) % 50:
        return True
    return int(np.frombuffer(head, "<u4", count=1, offset=80)[0]) != (size - 84) // 50


def read_stl(p: str) -> tuple[np.ndarray, list[np.ndarray], list[str]]:
    """An STL file meshio refuses: ASCII with keywords in any case (``SOLID``, ``FACET``,
    ``VERTEX``), or binary whose triangle count in the header disagrees with its size (CAD
    writers leave it 0).  A binary file whose size is not 84 + 50 t bytes is refused as
    truncated.

    Returns
    -------
    points : (3 t, 3) float32
        Every triangle's corners (merged later, as for any STL file).
    blocks : list of one (t, 3) int64
    kinds : list of str
    """
    raw = _read_bytes(p, "STL")
    size = len(raw)
    text = _stl_is_ascii(raw[:4096])
    if text:
        body = raw.decode("latin-1")   # a solid's name may be in any 8-bit encoding
        num = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf)"
        found = re.findall(rf"(?im)^\s*vertex\s+({num})\s+({num})\s+({num})\s*$", body)
        facets = len(re.findall(r"(?im)^\s*endfacet\b", body))
        if not found:
            raise _Unreadable("an ASCII STL file without vertex lines")
        if len(found) != 3 * facets:
            raise _Unreadable(f"ASCII STL: {len(found)} vertex lines for {facets} facets "
                              "(3 each): truncated or damaged")
        pts = np.array(found, dtype=np.float32).reshape(-1, 3)
    else:
        if size < 84:
            raise _Unreadable(f"a binary STL file needs at least 84 bytes, it has {size}")
        said = int(np.frombuffer(raw, "<u4", count=1, offset=80)[0])
        if (size - 84) % 50 and 84 + 50 * said < size:   # bytes after the announced triangles
            warnings.warn(f"binary STL {p!r}: {size - 84 - 50 * said} bytes after its {said} "
                          "triangles are ignored", MeshFileWarning, stacklevel=4)
            raw, size = raw[:84 + 50 * said], 84 + 50 * said
        if (size - 84) % 50:
            raise _Unreadable(f"binary STL: its header says {said} triangles ({84 + 50 * said} "
                              f"bytes), the file has {size} bytes, not 84 + 50 t: truncated "
                              "or damaged")
        t = (size - 84) // 50
        if said != t:
            warnings.warn(f"binary STL {p!r}: its header says {said} triangles, its size "
                          f"holds {t}; reading {t}", MeshFileWarning, stacklevel=4)
        rec = np.frombuffer(raw, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)),
                                                 ("a", "<u2")]), count=t, offset=84)
        pts = rec["v"].reshape(-1, 3).copy()
    n = len(pts) // 3
    return pts, [np.arange(3 * n, dtype=np.int64).reshape(n, 3)], ["triangle"]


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


def _lz4_xml(p: str) -> bool:
    """Whether a VTK XML file's header names LZ4 compression (which meshio does not read)."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return b'compressor="vtkLZ4DataCompressor"' in head


#: extension -> the readers tried, in turn, after meshio refused a file: (is this reader for
#: it?, given meshio's and the previous readers' reasons; its name; the reader).  The plain
#: Python readers are strict and cannot crash, so they take any file meshio refuses; VTK's
#: (lenient: it reads a damaged file) only what the others name as beyond them
_FALLBACKS = {
    # VTK takes what the strict reader does not read (a string FIELD, metadata it does not
    # know, structured grids), not what it found truncated (VTK would fill it with zeros)
    ".vtk": [(lambda why, p: True, "the legacy VTK reader", read_vtk_legacy),
             (lambda why, p: "truncated" not in why[-1], "VTK (pyvista)", _pyvista)],
    # VTK's XML files: what meshio cannot take (LZ4 compression, ParaView's save option;
    # multiblock files), not what it found damaged
    ".vtp": [(lambda why, p: "deduce file format" in why[0] or _lz4_xml(p), "VTK (pyvista)",
              _pyvista)],
    ".vtu": [(lambda why, p: "deduce file format" in why[0] or _lz4_xml(p), "VTK (pyvista)",
              _pyvista)],
    ".vtm": [(lambda why, p: True, "VTK (pyvista)", _pyvista)],
    ".obj": [(lambda why, p: True, "the OBJ reader", read_obj)],
    ".off": [(lambda why, p: True, "the OFF reader", read_off)],
    ".stl": [(lambda why, p: True, "the STL reader", read_stl)],
    ".ply": [(lambda why, p: _ply_header_ok(p), "VTK (pyvista)", _pyvista)],
}


def _refuse_special(p: str) -> None:
    """Refuse a path that is not a regular file once its links are followed: a folder, or a
    FIFO, socket or device, which the readers would wait on for ever (a FIFO) or read
    without end (``/dev/zero``)."""
    import stat

    mode = os.stat(p).st_mode   # follows symbolic links
    if stat.S_ISREG(mode):
        return
    if stat.S_ISDIR(mode):
        raise InputError(f"mesh file {p!r} is a folder, not a mesh file")
    kind = ("a named pipe (FIFO)" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode)
            else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a file")
    real = os.path.realpath(p)
    via = f" (a link to {real!r})" if real != os.path.abspath(p) else ""
    raise InputError(f"mesh file {p!r}{via} is {kind}, not a regular file: refused (a "
                     "reader would wait on it, or read it, without end)")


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
        No reader could read it (each reader's reason is in the message), or it is not a
        regular file once symbolic links are followed (a folder, a FIFO, a device).
    """
    try:
        import meshio  # noqa: F401
    except ImportError:  # pragma: no cover - meshio is in the "mesh" extra
        raise ImportError("reading meshes needs meshio: pip install 'sphcvt[mesh]'") from None
    p = os.fspath(path)
    if not os.path.exists(p):
        raise FileNotFoundError(f"mesh file {p!r} does not exist")
    ext = os.path.splitext(p)[1].lower()
    _refuse_special(p)
    if os.path.getsize(p) == 0:
        raise InputError(f"mesh file {p!r} is empty: it has no vertices")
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
        if ext == ".obj" and (any(len(b) and (b.min() < 0 or b.max() >= len(got[0]))
                                  for b in got[1])
                              or (got[0].ndim == 2 and got[0].shape[1] > 3)):
            try:
                return read_obj(p)
            except _Unreadable as exc:
                raise InputError(f"mesh file {p!r} could not be read (the OBJ reader: "
                                 f"{exc})") from None
        if ext == ".ply":
            _check_ply_counts(p, len(got[0]), got[3])
        if ext == ".stl" and _binary_stl_count_wrong(p):   # meshio trusts the header's count
            try:
                return read_stl(p)
            except _Unreadable as exc:
                raise InputError(f"mesh file {p!r} could not be read (the STL reader: "
                                 f"{exc})") from None
        return got[:3]
    # only the files meshio refuses for a known limitation of its own go on to VTK's readers
    # (a damaged file stays refused: VTK's readers are lenient)
    reasons = [f"meshio: {first}"]
    why = [first]
    for applies, name, reader in _FALLBACKS.get(ext, []):
        if not applies(why, p):
            break
        try:
            got = reader(p)
        except _Unreadable as exc:
            reasons.append(f"{name}: {exc}")
            why.append(str(exc))
            continue
        if ext == ".ply":
            got = _ply_rejoin(p, got)
            _check_ply_counts(p, len(got[0]), got[3])
        return got[:3]
    raise InputError(f"mesh file {p!r} could not be read ({'; '.join(reasons)})")


def _ply_counts(p: str) -> dict:
    """The element counts of a PLY header (``{"vertex": nv, "face": nf, ...}``)."""
    return {ln[1]: int(ln[2]) for ln in (_ply_header(p) or [])
            if len(ln) >= 3 and ln[0] == "element" and ln[2].isdigit()}


def _ply_rejoin(p: str, got: tuple) -> tuple:
    """VTK's PLY reader splits a vertex wherever the faces around it give it different
    per-face texture coordinates (MeshLab's ``property list uchar float texcoord``), keeping
    the file's vertices first and appending the copies: the copies are joined back to the
    file's vertex at the same place (exact coordinates) when every one of them has one, so
    that the header's count holds again.  Anything else is returned as it is."""
    counts = _ply_counts(p)
    pts, blocks = got[0], got[1]
    nv = counts.get("vertex")
    if nv is None or not 0 < nv < len(pts) or counts.get("face") != got[3]:
        return got
    P = np.ascontiguousarray(pts)
    keys = P.view(np.dtype((np.void, P.dtype.itemsize * P.shape[1]))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    target = first[inverse.ravel()]   # each point's first point at the same place
    if not (target[nv:] < nv).all():
        return got
    blocks = [np.where(b >= nv, target[b], b) for b in blocks]
    return (P[:nv], blocks, *got[2:])


def _check_ply_counts(p: str, n_pts: int, n_faces: int) -> None:
    """meshio's and VTK's PLY readers return what they could read of a truncated binary file:
    the vertices and faces read must be the header's counts."""
    counts = _ply_counts(p)
    if counts.get("vertex", n_pts) != n_pts or counts.get("face", n_faces) != n_faces:
        raise InputError(f"mesh file {p!r} could not be read (truncated or damaged: its PLY "
                         f"header announces {counts.get('vertex')} vertices and "
                         f"{counts.get('face')} faces, the file holds {n_pts} and {n_faces})")


def read_triangles(path, *, merge_duplicates: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The vertices and triangles of a surface-mesh file, checked and welded.

    Polygons are triangulated (:func:`triangulate_polygons`); with ``merge_duplicates``
    vertices at the same place are merged (:func:`sphcvt.surfaces.mesh.merge_vertices`) --
    STL stores every triangle's corners separately -- within the precision of the file's
    numbers: ``sphcvt.tol.duplicate`` of the mesh's size, or four float32 steps of its
    largest coordinate for single-precision coordinates (STL always; PLY, VTK or OBJ where
    the file stores float32), and never more than a fifth of the shortest edge at a vertex
    (float32 steps at 1e6 are 0.06: a mesh with 0.4 edges had welded into nothing).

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
        Unreadable, not a regular file, no vertices, no triangles (also none left once the
        corners at one place are merged), or faces referring to missing vertices.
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
        n_tri = len(T)
        pts, T = merge_vertices(pts, T, ulps=4 if single else 0)
        if not len(T):
            raise InputError(f"mesh file {p!r}: each of its {n_tri} triangles has two corners "
                             "at the same place (to the precision of its coordinates, once "
                             "the corners of each vertex are merged): no triangle is left")
    return pts, T
