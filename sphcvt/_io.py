"""Atomic file writes: write a temporary file beside the target, then rename it onto the target.

The one implementation used by every module that writes files (optimizer checkpoints, grid
exports, figures, the command line), so a killed run never leaves a half-written file and never
destroys the previous version.  Files get the usual ``0o666 & ~umask`` permissions.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_json", "atomic_savez",
           "atomic_save_npy", "json_default"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str = ".tmp"):
    """Yield a temporary path in the folder of ``path``; on success rename it onto ``path``.

    The caller writes the whole file to the yielded path (e.g. with netCDF4).  If the block
    raises, the temporary file is removed and ``path`` is left untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    os.unlink(tmp)  # writers such as netCDF4 want to create the file themselves
    try:
        yield tmp
        if os.path.exists(tmp):
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)


def json_default(o):
    """``json.dumps`` fallback for NumPy scalars and arrays and paths."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def json_default_or_str(o):
    """Like :func:`json_default`, but anything else becomes ``str(o)`` (for descriptive
    metadata such as checkpoint signatures, where a readable label is enough)."""
    try:
        return json_default(o)
    except TypeError:
        return str(o)


def atomic_write_json(path: str | os.PathLike, obj) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2, default=json_default) + "\n").encode())


def atomic_savez(path: str | os.PathLike, **arrays) -> None:
    """``numpy.savez`` done atomically (no pickles)."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def atomic_save_npy(path: str | os.PathLike, array) -> None:
    """``numpy.save`` done atomically (no pickles)."""
    buf = io.BytesIO()
    np.save(buf, np.asarray(array), allow_pickle=False)
    atomic_write_bytes(path, buf.getvalue())
