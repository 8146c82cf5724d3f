"""Atomic file writes: write a temporary file beside the target, then rename it onto the target.

The one implementation used by every module that writes files (optimizer checkpoints, grid
exports, figures, the command line), so a killed run never leaves a half-written file and never
destroys the previous version.  Files get the usual ``0o666 & ~umask`` permissions.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import math
import os
import socket
import tempfile
from pathlib import Path
from typing import NoReturn

import numpy as np

__all__ = ["atomic_path", "remove_stale_temporaries", "atomic_write_bytes", "atomic_write_json",
           "atomic_savez", "atomic_save_npy", "json_default", "json_text",
           "finite_json"]

#: this host, as it appears in the names of temporary files
_HOST = "".join(c if c.isalnum() or c in "-_" else "_" for c in socket.gethostname())[:40] or "host"


def _temporary_prefix(path: Path) -> str:
    """``.<name>.<host>.<pid>.``: the temporaries of ``path`` written by this process."""
    return f".{path.name}.{_HOST}.{os.getpid()}."


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True   # someone else's process (or not a pid): leave its file alone
    return True


def remove_stale_temporaries(path: str | os.PathLike) -> list[str]:
    """Remove the temporaries of ``path`` left by writers on this host that are gone (a
    ``kill -9`` between creating and renaming them).  Returns the names removed."""
    path = Path(path)
    head = f".{path.name}.{_HOST}."
    removed = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    for e in entries:
        if not e.name.startswith(head):
            continue
        pid = e.name[len(head):].split(".", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            try:
                os.unlink(e.path)
                removed.append(e.name)
            except OSError:
                pass
    return removed


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str = ".tmp"):
    """Yield a temporary path in the folder of ``path``; on success rename it onto ``path``.

    The caller writes the whole file to the yielded path (e.g. with netCDF4).  If the block
    raises, the temporary file is removed and ``path`` is left untouched.  The temporary's name
    carries this host and process (``.<name>.<host>.<pid>.<random><suffix>``), so the next
    write of ``path`` removes one that a killed process left.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_temporary_prefix(path),
                                   suffix=suffix)
    except OSError as exc:  # a read-only or full file system, no permission
        raise _naming(exc, path) from None
    os.close(fd)
    os.unlink(tmp)  # writers such as netCDF4 want to create the file themselves
    try:
        yield tmp
        if os.path.exists(tmp):
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        _reraise(exc, path)


def _reraise(exc: BaseException, path: Path) -> NoReturn:
    """Raise ``exc`` from writing ``path``, a failed file system named by ``path``."""
    if isinstance(exc, OSError) and exc.errno is not None and (
            exc.filename is None or os.path.basename(os.fspath(exc.filename))
            .startswith(f".{path.name}.")):
        # disk full (ENOSPC, or EFBIG under `ulimit -f`) while writing the temporary
        # file: name the file the user asked for, not the temporary one
        raise _naming(exc, path) from None
    errno_ = _library_os_error(exc)
    if errno_ is not None:  # netCDF4 reports a full disk as RuntimeError("File too large")
        raise _naming(OSError(errno_, os.strerror(errno_)), path) from None
    if isinstance(exc, RuntimeError) and any(m in str(exc) for m in _LIBRARY_IO_FAILURES):
        raise _naming(OSError(errno.EIO, f"{exc} (a full disk or a file-size limit?)"),
                      path) from None
    raise exc


#: the errors of a file system that a C library (netCDF, HDF5) reports by their message only
_FS_ERRNOS = tuple(getattr(__import__("errno"), name) for name in
                   ("ENOSPC", "EFBIG", "EDQUOT", "EROFS", "EIO", "EACCES", "EPERM")
                   if hasattr(__import__("errno"), name))


#: messages of the netCDF library when the file system failed under it (HDF5 hides the errno)
_LIBRARY_IO_FAILURES = ("NetCDF: HDF error", "NetCDF: I/O failure", "NetCDF: Write to read only")


def _library_os_error(exc: BaseException) -> int | None:
    """The errno of a file-system error that a library raised as a RuntimeError carrying
    only ``strerror`` (netCDF4 does: ``RuntimeError: File too large``), else None."""
    if not isinstance(exc, RuntimeError):
        return None
    text = str(exc).strip()
    for e in _FS_ERRNOS:
        msg = os.strerror(e)
        if text == msg or text.endswith(": " + msg) or text.startswith(msg + ":"):
            return e
    return None


def _naming(exc: OSError, path: Path) -> OSError:
    """``exc`` (same class and errno) saying that ``path`` was not written."""
    kept = " (the file already there is kept)" if path.exists() else ""
    return type(exc)(exc.errno, f"{exc.strerror or exc}{kept}: nothing written to",
                     os.fspath(path))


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


def finite_json(obj):
    """``obj`` with every NaN or infinite number (Python, NumPy scalar or array element)
    replaced by None: JSON (RFC 8259) has no NaN or Infinity, and strict readers (a browser's
    ``JSON.parse``, Go, Rust's serde) refuse the files Python writes with them."""
    if isinstance(obj, float):     # numpy's float64 is one too
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return finite_json(obj.tolist())
    if isinstance(obj, np.floating):
        return finite_json(float(obj))
    return obj


def json_text(obj, *, indent: int | None = 2) -> str:
    """``obj`` as strict JSON text (NaN and infinities as null: :func:`finite_json`)."""
    return json.dumps(finite_json(obj), indent=indent, default=json_default, allow_nan=False)


def atomic_write_json(path: str | os.PathLike, obj) -> None:
    """Write ``obj`` as indented, strict JSON (non-finite numbers as null), atomically."""
    atomic_write_bytes(path, (json_text(obj) + "\n").encode())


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
