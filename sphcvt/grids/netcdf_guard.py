"""Checks a NetCDF reader runs before it reads: the file holds what its header claims.

Two faults are refused here, before any array is allocated:

* **A truncated classic file** (CDF-1, CDF-2, CDF-5).  The netCDF C library reads the part of
  a variable that lies past the end of a truncated classic file as *zeros*, without an error
  (a mesh file cut short by a full disk or a killed copy then reads as a mesh whose last cells
  lie at the origin).  :func:`classic_layout` parses the header (the format is public: the
  NetCDF Classic Format Specification) and :func:`check_netcdf_sizes` compares the byte
  where each variable read ends with the file's size.
* **An absurd header** (a dimension of 10^12 cells, which a NETCDF4/HDF5 file can declare
  without storing the data): the variables read must fit in the memory this process may use
  (physical memory, or the address-space limit ``ulimit -v`` when one is set).
* **An HDF5 file the library cannot finish opening**: a corrupted NETCDF4/HDF5 header can keep
  the HDF5 library looping in compiled code, beyond Ctrl-C (found by the fuzzer: a mutant of a
  header declaring 10^11 cells did not open in 20 minutes).  :func:`probe_open` opens such a
  file first in a child process with a time limit, and refuses it when the child does not
  finish or dies; classic files (the MPAS default) have their header parsed first (a corrupt
  classic header can crash the library inside ``nc_open``).
"""

from __future__ import annotations

import os
import struct

from ..errors import InputError

__all__ = ["check_netcdf_sizes", "classic_layout", "probe_open", "HDF5_OPEN_SECONDS"]

#: seconds a child process is given to open a NETCDF4/HDF5 file (an intact file opens in well
#: under a second; the child's start and imports take about one; 60 s made a refusal look
#: like a hang to the fuzzer's per-file limit)
HDF5_OPEN_SECONDS = 20.0

#: the HDF5 superblock signature, at byte 0 or 512, 1024, 2048, ... (a user block before it)
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _is_hdf5(path: str) -> bool:
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as fh:
            offset = 0
            while offset + 8 <= size and offset <= 1 << 20:
                fh.seek(offset)
                if fh.read(8) == _HDF5_SIGNATURE:
                    return True
                offset = 512 if offset == 0 else 2 * offset
    except OSError:
        return False
    return False


def probe_open(path: str | os.PathLike, *, what: str = "NetCDF file",
               seconds: float | None = None) -> None:
    """Refuse a NETCDF4/HDF5 file that the library cannot open in a child process within
    ``seconds`` (default :data:`HDF5_OPEN_SECONDS`) or that kills the child; other files, and
    ordinary open errors (left to the caller's own open), pass.

    Raises
    ------
    InputError
        Naming ``what`` and the path.
    """
    path = os.fspath(path)
    if not _is_hdf5(path):
        # a classic file's header is parsed here first (by the public format): the netCDF C
        # library can crash the interpreter on some corrupt classic headers (found by the
        # fuzzer: a mutated header byte, signal 11 inside nc_open)
        try:
            classic_layout(path)
        except InputError as exc:
            raise InputError(f"{what} {path!r}: {str(exc).split(' has ', 1)[-1]}") from None
        return
    seconds = HDF5_OPEN_SECONDS if seconds is None else float(seconds)
    try:
        st = os.stat(path)
        key = (os.path.realpath(path), st.st_size, st.st_mtime_ns)
    except OSError:
        key = None
    if key in _PROBED:   # a command probes a file once (its size estimate, then its reader)
        if _PROBED[key] is not None:
            raise InputError(f"{what} {path!r}: {_PROBED[key]}")
        return
    try:
        _probe_child(path, seconds)
    except InputError as exc:
        if key is not None:
            _PROBED[key] = str(exc)
        raise InputError(f"{what} {path!r}: {exc}") from None
    if key is not None:
        _PROBED[key] = None


#: the HDF5 files probed in this process: (real path, size, mtime) -> None (opened) or the
#: reason it was refused
_PROBED: dict = {}


def _probe_child(path: str, seconds: float) -> None:
    """Open ``path`` in a child process; InputError (without the file's name) when the child
    does not finish in ``seconds`` or dies."""
    import subprocess
    import sys

    code = "import sys, netCDF4\ntry:\n    netCDF4.Dataset(sys.argv[1], 'r').close()\n" \
           "except Exception:\n    pass\n"
    try:
        child = subprocess.run([sys.executable, "-c", code, path], capture_output=True,
                               timeout=seconds)
    except subprocess.TimeoutExpired:
        raise InputError(f"the NetCDF-4/HDF5 library did not finish opening it in {seconds:g} s "
                         "(a corrupt HDF5 header?)") from None
    if child.returncode < 0:
        raise InputError(f"the NetCDF-4/HDF5 library crashed opening it (signal "
                         f"{-child.returncode}; a corrupt HDF5 file?)")

#: bytes per value of each classic nc_type (1 byte .. 11 uint64)
_TYPE_SIZE = {1: 1, 2: 1, 3: 2, 4: 4, 5: 4, 6: 8, 7: 1, 8: 2, 9: 4, 10: 8, 11: 8}
_DIMENSION, _VARIABLE, _ATTRIBUTE = 10, 11, 12


class _Header:
    def __init__(self, data: bytes, version: int) -> None:
        self.data = data
        self.pos = 4
        self.cdf5 = version == 5
        self.offset_size = 4 if version == 1 else 8

    def _take(self, n: int) -> bytes:
        if self.pos + n > len(self.data):
            raise ValueError("header ends early")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def int32(self) -> int:
        return struct.unpack(">i", self._take(4))[0]

    def count(self) -> int:  # NON_NEG / nelems: 8 bytes in CDF-5
        v = struct.unpack(">q" if self.cdf5 else ">i", self._take(8 if self.cdf5 else 4))[0]
        if v < 0:
            raise ValueError("negative count")
        return v

    def offset(self) -> int:
        return struct.unpack(">q" if self.offset_size == 8 else ">i",
                             self._take(self.offset_size))[0]

    def name(self) -> str:
        n = self.count()
        raw = self._take(n)
        self._take((-n) % 4)
        return raw.decode("utf-8", "replace")

    def values(self, nc_type: int) -> None:
        n = self.count()
        size = n * _TYPE_SIZE[nc_type]
        self._take(size + (-size) % 4)

    def list_header(self, tag: int) -> int:
        t, n = self.int32(), self.count()
        if t == 0 and n == 0:
            return 0
        if t != tag:
            raise ValueError(f"tag {t}, expected {tag}")
        return n

    def attributes(self) -> None:
        for _ in range(self.list_header(_ATTRIBUTE)):
            self.name()
            t = self.int32()
            if t not in _TYPE_SIZE:
                raise ValueError(f"attribute type {t}")
            self.values(t)


def classic_layout(path: str | os.PathLike, *, max_header: int = 1 << 26) -> dict | None:
    """Where each variable of a classic NetCDF file ends, from its header.

    Returns
    -------
    dict or None
        ``{name: (end_byte, dims)}`` with ``dims`` ``((dim_name, length), ...)`` (a record
        dimension's length is the number of records), or None when ``path`` is not a classic
        file (HDF5, or too short to tell).

    Raises
    ------
    InputError
        The file starts like a classic file but its header cannot be parsed.
    """
    path = os.fspath(path)
    with open(path, "rb") as fh:
        data = fh.read(max_header)
    if len(data) < 8 or data[:3] != b"CDF" or data[3] not in (1, 2, 5):
        return None
    h = _Header(data, data[3])
    try:
        raw = data[4:12] if h.cdf5 else data[4:8]
        streaming = raw == b"\xff" * len(raw)
        numrecs = 0 if streaming else h.count()
        if streaming:
            h.pos += len(raw)
        dims = []
        for _ in range(h.list_header(_DIMENSION)):
            dims.append((h.name(), h.count()))
        h.attributes()
        vars_ = []
        for _ in range(h.list_header(_VARIABLE)):
            name = h.name()
            ids = [h.count() for _ in range(h.count())]
            h.attributes()
            t = h.int32()
            if t not in _TYPE_SIZE or any(i >= len(dims) for i in ids):
                raise ValueError(f"variable {name}: type {t} or dimension ids {ids}")
            h.count()  # vsize (may be clipped for > 4 GiB variables): recomputed below
            vars_.append((name, ids, _TYPE_SIZE[t], h.offset()))
    except (ValueError, KeyError, struct.error) as exc:
        raise InputError(f"{path!r} has a corrupt NetCDF header ({exc})") from None
    is_record = lambda ids: bool(ids) and dims[ids[0]][1] == 0  # noqa: E731
    per_record = {}
    for name, ids, size, _ in vars_:
        if is_record(ids):
            n = size
            for i in ids[1:]:
                n *= dims[i][1]
            per_record[name] = n
    if len(per_record) == 1:  # a lone record variable is not padded
        recsize = next(iter(per_record.values()))
    else:
        recsize = sum(n + (-n) % 4 for n in per_record.values())
    out = {}
    for name, ids, size, begin in vars_:
        shape = tuple((dims[i][0], numrecs if dims[i][1] == 0 else dims[i][1]) for i in ids)
        if is_record(ids):
            if streaming or numrecs == 0:
                continue
            end = begin + (numrecs - 1) * recsize + per_record[name]
        else:
            n = size
            for _, d in shape:
                n *= d
            end = begin + n
        out[name] = (end, shape)
    return out


def check_netcdf_sizes(ds, path: str | os.PathLike, names) -> None:
    """Refuse, before reading, a NetCDF file that does not hold what its header claims.

    Parameters
    ----------
    ds : netCDF4.Dataset
        The open file.
    path : str or PathLike
        Its path (named in the errors).
    names : iterable of str
        The variables about to be read.

    Raises
    ------
    InputError
        A classic file shorter than the end of a variable read (truncated, or a corrupt
        header), or variables that would not fit in the memory this process may use; the
        error names the file, the variable and its dimensions.
    """
    path = os.fspath(path)
    names = [n for n in names if n in ds.variables]
    if not names:
        return
    if str(ds.data_model).startswith("NETCDF3"):
        layout = classic_layout(path) or {}
        have = os.path.getsize(path)
        for name in names:
            if name in layout and layout[name][0] > have:
                end, shape = layout[name]
                dims = ", ".join(f"{d} = {n:,}" for d, n in shape)
                raise InputError(f"{path!r} is truncated or corrupt: variable {name}({dims}) "
                                 f"ends at byte {end:,} but the file has {have:,} bytes")
    sizes = {}
    for name in names:
        var = ds.variables[name]
        count = 1
        for d in var.shape:
            count *= int(d)
        sizes[name] = count * var.dtype.itemsize
    total = sum(sizes.values())
    big = max(sizes, key=sizes.get)
    mem = _memory_limit()
    if mem is not None and total > mem:
        dims = ", ".join(f"{d} = {len(ds.dimensions[d]):,}" for d in ds.variables[big].dimensions)
        raise InputError(f"{path!r} is too large to read: its header claims {big}({dims}): "
                         f"{total:,} bytes in the variables read, more than the {mem:,} bytes "
                         "of memory this process may use")


def _memory_limit() -> int | None:
    """Bytes this process may allocate: physical memory, or ``RLIMIT_AS`` when lower."""
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return None
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY and soft > 0:
            mem = min(mem, soft)
    except (ImportError, ValueError, OSError):  # pragma: no cover - not POSIX
        pass
    return mem
