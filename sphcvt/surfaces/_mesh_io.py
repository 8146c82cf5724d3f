"""Reading surface-mesh files: meshio first, then the readers of VTK (through pyvista) and a
plain OFF reader for the files meshio refuses.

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
import warnings

import numpy as np

from ..errors import InputError

__all__ = ["read_polygons", "read_off", "read_obj", "triangulate_polygons"]



class _Unreadable(Exception):
    """One reader's failure (its message goes into the final error)."""


def triangulate_polygons(blocks: list[np.ndarray]) -> np.ndarray:
    """Fan triangulation of polygon blocks.

    Parameters
    ----------
    blocks : list of (m_k, k) int arrays
        Faces of ``k >= 3`` corners each.

    Returns
    -------
    (t, 3) int64
        Triangles ``(c0, c_j, c_{j+1})`` (a quadrilateral gives two).
    """
    tris = [np.asarray(b, dtype=np.int64)[:, [0, j, j + 1]]
            for b in blocks if b.ndim == 2 and b.shape[1] >= 3 and len(b)
            for j in range(1, b.shape[1] - 1)]
    return np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)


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
    return np.asarray(m.points, dtype=float), blocks, kinds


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
np.savez(sys.argv[2], points=np.asarray(mesh.points, float),
         faces=np.asarray(mesh.faces, np.int64))
"""

#: seconds VTK's reader may take in the child process
VTK_TIMEOUT = 600.0


def _pyvista(p: str) -> tuple[np.ndarray, list[np.ndarray], list[str]]:
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory(prefix="sphcvt-vtk-") as tmp:
        out = os.path.join(tmp, "mesh.npz")
        try:
            proc = subprocess.run([sys.executable, "-c", _VTK_CHILD, os.path.abspath(p), out],
                                  capture_output=True, text=True, timeout=VTK_TIMEOUT)
        except subprocess.TimeoutExpired:
            raise _Unreadable(f"VTK's reader took more than {VTK_TIMEOUT:g} s") from None
        except OSError as exc:
            raise _Unreadable(f"VTK's reader could not be started ({exc})") from None
        if proc.returncode != 0 or not os.path.exists(out):
            last = (proc.stderr.strip().splitlines() or [""])[-1][:300]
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
            text = fh.read().decode("utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise _Unreadable(f"not a text OBJ file ({exc})") from None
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
    """An OFF file (``OFF``/``COFF``/``NOFF``/``CNOFF`` header, counts, vertices, faces of any
    number of corners; ``#`` comments; per-vertex or per-face colours ignored).

    Returns
    -------
    points : (n, 3) float
    blocks : list of (m_k, k) int64
        The faces grouped by their number of corners.
    kinds : list of str
    """
    try:
        with open(p, "rb") as fh:
            raw = fh.read()
        text = raw.decode("ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise _Unreadable(f"not an ASCII OFF file ({exc})") from None
    tokens = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            tokens.append(line.split())
    if not tokens or not tokens[0][0].upper().endswith("OFF"):
        raise _Unreadable("no OFF header")
    head = tokens[0][1:] or (tokens[1] if len(tokens) > 1 else [])
    body = tokens[1:] if tokens[0][1:] else tokens[2:]
    try:
        nv, nf = int(head[0]), int(head[1])
        if nv < 0 or nf < 0 or len(body) < nv + nf:
            raise ValueError(f"{nv} vertices and {nf} faces announced, {len(body)} lines given")
        pts = np.array([[float(x) for x in row[:3]] for row in body[:nv]], dtype=float)
        groups: dict[int, list[list[int]]] = {}
        for row in body[nv:nv + nf]:
            k = int(row[0])
            if k < 3 or len(row) < k + 1:
                raise ValueError(f"face {row!r} has fewer than 3 corners")
            groups.setdefault(k, []).append([int(x) for x in row[1:k + 1]])
    except (ValueError, IndexError) as exc:
        raise _Unreadable(f"malformed OFF file ({exc})") from None
    if pts.shape != (nv, 3):
        raise _Unreadable("malformed OFF file (vertices need 3 coordinates)")
    blocks = [np.array(v, dtype=np.int64) for _, v in sorted(groups.items())]
    return pts, blocks, [f"polygon{k}" for k in sorted(groups)]


#: extension -> (does meshio's message name the limitation?, the other reader's name, reader)
_FALLBACKS = {
    ".vtk": (lambda why: "POLYDATA" in why, "VTK (pyvista)", _pyvista),
    ".vtp": (lambda why: "deduce file format" in why, "VTK (pyvista)", _pyvista),
    ".obj": (lambda why: "point_data" in why, "the OBJ reader", read_obj),
    ".off": (lambda why: "triangular faces" in why, "the OFF reader", read_off),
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
    try:
        return _meshio(p)
    except _Unreadable as exc:
        first = str(exc)
    # only the files meshio refuses for a known limitation of its own go on to another
    # reader (a damaged file stays meshio's refusal: VTK's readers are lenient)
    fallback = _FALLBACKS.get(ext)
    reasons = [f"meshio: {first}"]
    if fallback is not None and fallback[0](first):
        try:
            return fallback[2](p)
        except _Unreadable as exc:
            reasons.append(f"{fallback[1]}: {exc}")
    raise InputError(f"mesh file {p!r} could not be read ({'; '.join(reasons)})")
