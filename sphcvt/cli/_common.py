"""Helpers shared by the subcommands: parsers and help, loading and checking points, checking
and writing outputs, warnings, progress bars, exit codes.

This module is imported by every subcommand's registration, so it imports nothing heavy at
module level (numpy and the rest of sphcvt load inside the functions that need them): ``sphcvt
--help`` must stay fast.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tempfile
import textwrap
from pathlib import Path

from ..errors import InputError

__all__ = ["HelpFormatter", "add_parser", "load_points", "sphere_points", "check_output",
           "check_outputs", "refuse_overwriting_inputs", "save_points", "atomic_write_bytes", "atomic_save_npy",
           "atomic_write_json", "progress_bar", "print_json", "surface_points",
           "add_progress_arguments",
           "add_force_argument", "warn", "check_int", "check_float", "not_converged",
           "EXIT_OK", "EXIT_INPUT", "EXIT_NOT_CONVERGED", "EXIT_INTERRUPTED", "EXIT_PIPE",
           "EXIT_STATUS"]

#: exit status: success
EXIT_OK = 0
#: exit status: bad arguments or input (nothing was computed)
EXIT_INPUT = 2
#: exit status: the optimizer stopped before reaching its tolerance (results were written)
EXIT_NOT_CONVERGED = 3
#: exit status: interrupted (Ctrl-C)
EXIT_INTERRUPTED = 130
#: exit status: standard output was closed by its reader (``sphcvt ... | head``), as for a
#: Unix tool ended by SIGPIPE (128 + 13); nothing is printed
EXIT_PIPE = 141

#: the exit statuses as the help prints them
EXIT_STATUS = f"""exit status:
  {EXIT_OK}    success
  {EXIT_INPUT}    bad arguments or input; nothing was computed
  {EXIT_NOT_CONVERGED}    the optimizer stopped (--max-evals, --max-iter) before reaching --tol;
       the results are written and the report says converged: false
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C)
  {EXIT_PIPE}  the reader of standard output closed it (| head); the command stopped there:
       files already written are complete, later ones were not written"""


# ------------------------------------------------------------------------------ parsers, help
class HelpFormatter(argparse.HelpFormatter):
    """Help that reads like a Unix tool's.

    A default is shown once, as ``(default: X)``, and only where it says something: not for
    flags (``--quiet``), not for ``None``, and not where the help text already describes the
    default.  Descriptions are filled paragraph by paragraph; lines indented by two spaces
    (examples, lists) are kept as written.
    """

    def __init__(self, prog, **kwargs):
        kwargs.setdefault("max_help_position", 32)
        super().__init__(prog, **kwargs)

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" in text or not action.option_strings or action.nargs == 0
                or action.default is None or action.default is False
                or (isinstance(action.default, (list, str)) and not action.default)
                or action.default is argparse.SUPPRESS):
            return text
        return text + " (default: %(default)s)"

    def _fill_text(self, text, width, indent):
        out = []
        for block in textwrap.dedent(text).strip("\n").split("\n\n"):
            lines = block.split("\n")
            if any(line.startswith("  ") for line in lines[1:]) or block.startswith("  "):
                head = [] if block.startswith("  ") else [lines.pop(0)]
                out.append("\n".join([indent + h for h in head] + [indent + ln for ln in lines]))
            else:
                out.append(textwrap.fill(" ".join(lines), width, initial_indent=indent,
                                         subsequent_indent=indent))
        return "\n\n".join(out)


# a word such as "-33.9,151.2,2000" is a value, not an option: argparse's own rule takes only a
# plain negative number for a value, so a southern or western first coordinate was refused
# ("expected one argument"), abbreviated flags included (``--ref -33.9,...``).  No option of
# sphcvt starts with a minus sign and a digit; Python 3.13's argparse uses this same pattern.
_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line: ``sphcvt CMD: error: ...`` (exit 2), and
    which takes ``-<digit>...`` and ``-.<digit>...`` for values (coordinate lists such as
    ``--refine -33.9,151.2,...``).  Subcommand parsers are of this class too."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_parser(sub, name: str, *, help: str, description: str, example: str | list[str],
               status: bool | str = False) -> argparse.ArgumentParser:
    """A subcommand parser with :class:`HelpFormatter`, a description and an example.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        From ``parser.add_subparsers``.
    name, help, description : str
        Command name, one-line summary (``sphcvt --help``) and description (``sphcvt NAME
        --help``).
    example : str or list of str
        Command lines shown under ``example:``.
    status : bool or str
        Also list the exit statuses (commands that optimize); a string replaces the
        standard list.
    """
    examples = [example] if isinstance(example, str) else list(example)
    epilog = "example:\n" + "\n".join(f"  {e}" for e in examples)
    if status:
        epilog += "\n\n" + (status if isinstance(status, str) else EXIT_STATUS)
    return sub.add_parser(name, help=help, description=description, epilog=epilog,
                          formatter_class=HelpFormatter)


def add_progress_arguments(parser) -> None:
    """Add ``--progress`` / ``--no-progress`` (default: a bar only when stderr is a terminal)."""
    bar = parser.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_true", default=None,
                     help="always show a progress bar (default: only on a terminal)")
    bar.add_argument("--no-progress", dest="progress", action="store_false",
                     help="never show a progress bar")


def add_force_argument(parser) -> None:
    """Add ``--force``: run even where the size estimate exceeds this machine's memory."""
    parser.add_argument("--force", action="store_true",
                        help="run even if the size estimate exceeds the memory available")


# ------------------------------------------------------------------------------ messages
def _prog(cmd: str) -> str:
    return f"sphcvt {cmd}" if cmd else "sphcvt"


def warn(cmd: str, message: str) -> None:
    """Print ``sphcvt CMD: warning: message`` on stderr."""
    print(f"{_prog(cmd)}: warning: {message}", file=sys.stderr, flush=True)


def not_converged(cmd: str, result_message: str, *, evaluations=None, hint: str = "") -> int:
    """Say on stderr that a run stopped unconverged; return :data:`EXIT_NOT_CONVERGED`."""
    text = result_message if "converged" in result_message else f"not converged: {result_message}"
    if evaluations is not None:
        text += f" after {evaluations} evaluations"
    text += "; the results are written"
    if hint:
        text += f"; {hint}"
    warn(cmd, text)
    return EXIT_NOT_CONVERGED


def surface_points(surface, points, *, name: str, normalize: bool):
    """``surface.validate_points`` for the command line: its advice names ``--normalize``
    (the library's names the keyword ``normalize=True``)."""
    from ..errors import InputError

    try:
        return surface.validate_points(points, normalize=normalize, name=name)
    except InputError as exc:
        text = str(exc).replace("normalize=True (the command line: --normalize)", "--normalize")
        if text == str(exc):
            raise
        raise type(exc)(text) from None


def print_json(obj) -> None:
    """Print ``obj`` as strict JSON on stdout (NaN and infinities as null)."""
    from .._io import json_text

    print(json_text(obj))


def check_int(value, flag: str, *, minimum: int | None = None, maximum: int | None = None,
              why: str = "") -> int | None:
    """``value`` (or None) checked against ``[minimum, maximum]``; the error names ``flag``."""
    if value is None:
        return None
    if minimum is not None and value < minimum:
        raise InputError(f"{flag} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise InputError(f"{flag} must be <= {maximum}, got {value}{why}")
    return int(value)


def check_float(value, flag: str, *, minimum: float | None = None, positive: bool = False,
                maximum: float | None = None) -> float | None:
    """``value`` (or None) finite and in range; the error names ``flag``."""
    if value is None:
        return None
    if not math.isfinite(value):
        raise InputError(f"{flag} must be a finite number, got {value}")
    if positive and value <= 0:
        raise InputError(f"{flag} must be > 0, got {value:g}")
    if minimum is not None and value < minimum:
        raise InputError(f"{flag} must be >= {minimum:g}, got {value:g}")
    if maximum is not None and value > maximum:
        raise InputError(f"{flag} must be <= {maximum:g}, got {value:g}")
    return float(value)


# ------------------------------------------------------------------------------ input points
_NPY_MAGIC = b"\x93NUMPY"
_ZIP_MAGIC = b"PK\x03\x04"
_NETCDF_MAGICS = (b"CDF\x01", b"CDF\x02", b"CDF\x05", b"\x89HDF\r\n\x1a\n")


def _pick_npz_array(npz, label: str):
    keys = list(npz.keys())
    if len(keys) == 1:
        return npz[keys[0]]
    if "points" in keys:
        return npz["points"]
    raise InputError(f"{label} is a .npz archive with arrays {keys}; POINTS needs one (n, 3) "
                     "array (or one named 'points'): save it with numpy.save as .npy")


def load_points(path: str | os.PathLike, *, columns: tuple[int, ...] = (3, 4),
                flag: str = "POINTS") -> tuple:
    """Load points from ``.npy`` / ``.npz`` (n, 3) or text with 3 or 4 columns (x y z [w]).

    The format is told by the file's first bytes, not by its name, and every problem is an
    :class:`~sphcvt.errors.InputError` naming ``flag`` and the file: missing, empty, a text
    file named ``.npy``, a ``.npz`` with several arrays, a NetCDF file, non-numeric text, no
    rows, wrong number of columns.

    Returns
    -------
    points : (n, 3) ndarray of float
    weights : (n,) ndarray of float or None
        The fourth text column, if present.
    """
    import numpy as np

    path = Path(path)
    label = f"{flag} file {str(path)!r}"
    if not path.exists():
        raise FileNotFoundError(f"{label} does not exist")
    if path.is_dir():
        raise InputError(f"{label} is a folder, not a file")
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise InputError(f"{label} cannot be read: {exc.strerror or exc}") from None
    if not head:
        raise InputError(f"{label} is empty")
    try:
        if head.startswith(_NPY_MAGIC):
            _check_npy_header(path, label)
            try:
                arr = np.load(path, allow_pickle=False)
            except ValueError as exc:
                if "pickle" in str(exc):
                    raise InputError(f"{label} holds Python objects, not numbers") from None
                raise InputError(f"{label} is not a readable .npy array: {exc}") from None
            except EOFError:
                raise InputError(f"{label} is truncated (a .npy header without its data)") from None
            except MemoryError:
                raise
            except Exception as exc:  # a corrupt header: tokenize/SyntaxError, ...
                raise InputError(f"{label} is not a readable .npy array (corrupt header: "
                                 f"{type(exc).__name__})") from None
        elif head.startswith(_ZIP_MAGIC):
            try:
                with np.load(path, allow_pickle=False) as npz:
                    arr = _pick_npz_array(npz, label)
            except InputError:
                raise
            except Exception as exc:  # BadZipFile, pickled members, ...
                raise InputError(f"{label} is not a readable .npz archive: {exc}") from None
        elif any(head.startswith(m) for m in _NETCDF_MAGICS):
            raise InputError(f"{label} is a NetCDF/HDF5 file; {flag} must be a .npy or .npz "
                             "array or a text table with 3 columns (x y z)")
        else:
            if path.suffix.lower() in (".npy", ".npz"):
                raise InputError(f"{label} is named {path.suffix} but is not a NumPy file (no "
                                 f"NumPy header); if it is a text table, name it .txt")
            arr = _read_text_table(path, label)
    except MemoryError:
        raise InputError(f"{label} does not fit in memory") from None
    arr = np.asarray(arr)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise InputError(f"{label} must hold real numbers, got dtype {arr.dtype}")
    cols = " or ".join(f"(n, {c})" for c in sorted(set(columns)))
    if arr.ndim != 2 or arr.shape[1] not in columns:
        hint = ""
        if arr.ndim == 2 and arr.shape[1] == 2 and 3 in columns:
            hint = ("; two columns read like longitudes and latitudes: give Cartesian x y z "
                    "(sphcvt.lonlat_to_xyz(lon, lat), degrees)")
        raise InputError(f"{label} must hold an {cols} array, got shape {arr.shape}{hint}")
    if arr.shape[0] == 0:
        raise InputError(f"{label} holds no points (0 rows)")
    weights = arr[:, 3].astype(float) if arr.shape[1] == 4 else None
    return np.ascontiguousarray(arr[:, :3], dtype=float), weights


def _check_npy_header(path: Path, label: str) -> None:
    """Refuse a ``.npy`` whose header is corrupt or claims more data than the file holds
    (a header saying 10^12 rows must not be allocated)."""
    import numpy as np

    fmt = np.lib.format
    try:
        with open(path, "rb") as fh:
            major, _ = fmt.read_magic(fh)
            read = fmt.read_array_header_1_0 if major == 1 else fmt.read_array_header_2_0
            shape, _, dtype = read(fh)
            start = fh.tell()
    except Exception as exc:  # ValueError, tokenize/SyntaxError of a mangled header dict, ...
        raise InputError(f"{label} is not a readable .npy array (corrupt header: "
                         f"{type(exc).__name__}: {exc})") from None
    if dtype.hasobject:
        raise InputError(f"{label} holds Python objects, not numbers")
    count = 1
    for s in shape:
        count *= int(s)
    need = count * dtype.itemsize
    have = os.path.getsize(path) - start
    if need > have:
        raise InputError(f"{label} is truncated or corrupt: its header claims shape "
                         f"{tuple(shape)} ({need:,} bytes of data) but the file holds "
                         f"{have:,} bytes after it")


#: comment markers of the text tables other tools write (numpy, MATLAB/Octave, C-style)
_COMMENTS = ("#", "%", "//")


def _read_text_table(path: Path, label: str):
    """A numeric text table as spreadsheets, pandas, numpy and MATLAB write them.

    Lines starting with ``#``, ``%`` or ``//`` are comments; a UTF-8 byte-order mark and
    Windows line ends are dropped; the separator is told from the first data line (comma,
    semicolon, tab or blanks), whatever the file is called; one header line of column names
    (``x,y,z``) before the numbers is skipped.
    """
    import warnings

    import numpy as np

    try:
        with open(path, "rb") as fh:
            raw = fh.read()
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{label} is a binary file, neither a .npy/.npz array nor a "
                         "text table") from None
    except OSError as exc:
        raise InputError(f"{label} cannot be read: {exc.strerror or exc}") from None
    if "\0" in text:
        raise InputError(f"{label} is a binary file, neither a .npy/.npz array nor a text table")
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith(_COMMENTS)]
    if not lines:
        return np.zeros((0, 0))
    def tokens(line: str, delimiter) -> list[str]:
        return [t for t in (line.split(delimiter) if delimiter else line.split()) if t.strip()]

    # Fortran's double-precision exponent (1.0D+00, 9.98d-02) as numpy's
    fortran = re.compile(r"(?<=[0-9.])[dD](?=[+-]?[0-9])")
    lines = [fortran.sub("e", ln) for ln in lines]

    def number(t: str) -> bool:
        try:
            float(t)
            return True
        except ValueError:
            return False

    def sep(line: str):
        return next((d for d in (",", ";", "\t") if d in line), None)

    first = lines[0]
    header = None
    # column names: a first line none of whose fields is a number (a data row with one bad
    # field is refused below, not dropped as a header)
    if len(lines) > 1 and not any(number(t) for t in tokens(first, sep(first))):
        header, lines = first, lines[1:]
    delimiter = sep(lines[0])   # from the first data line

    def numeric(line: str) -> bool:
        return all(number(t) for t in tokens(line, delimiter))

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy's "input contained no data"
            arr = np.loadtxt(lines, ndmin=2, delimiter=delimiter)
    except ValueError as exc:
        # numpy's advice ("use `usecols` ...") is for its own API, not for this file
        why = re.sub(r";?\s*use `usecols`.*$", "", str(exc)).strip()
        if header is None and not numeric(first):
            why += (" (the first line is not all numbers: a header line may hold names only, "
                    "and must be followed by numbers)")
        elif header is not None:
            why += f" (read after the column names {header[:60]!r})"
        raise InputError(f"{label} is not a numeric text table: {why}") from None
    if header is not None and delimiter:
        names = [t.strip() for t in header.split(delimiter)]
        if names and names[0] == "" and len(names) == arr.shape[1]:
            arr = arr[:, 1:]   # pandas' to_csv: an unnamed first column holds the row index
    return arr


def sphere_points(points, *, cmd: str, flag: str = "POINTS", radius: float | None = None,
                  normalize: bool = False):
    """Check that ``points`` lie on a sphere, for the command line; return ``(points, radius)``.

    * NaN/inf rows and rows at the origin are refused, naming the rows;
    * ``radius=None``: the sphere's radius is 1 (with ``normalize``, or where every point is
      within the tolerance of it), else the points' median norm, so that a few stray points
      do not move it, or the mid-range where only that holds them all;
    * ``normalize``: every point is projected radially onto the sphere;
    * otherwise points whose norm is off by at most ``tol.on_surface_project`` (relative; the
      threshold of scipy's ``SphericalVoronoi``, e.g. coordinates rounded to 8 decimals) are
      projected onto the sphere with one warning on stderr, and points further off are refused
      with advice to pass ``--normalize``.

    Returns
    -------
    points : (n, 3) ndarray of float, on the sphere
    radius : float
    """
    import numpy as np

    from ..tolerances import tol

    pts = np.asarray(points, dtype=float)
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        raise InputError(f"{flag} has NaN or inf in {_rows(rows)}")
    from .._vectors import row_norms

    norms = row_norms(pts)   # points at 1e200 or 1e-200 are no origin
    scale = float(norms.max()) if len(norms) else 1.0
    zero = (norms == 0) | (norms <= tol.zero * scale)
    if zero.any():
        raise InputError(f"{flag} has points at the origin (0, 0, 0) in {_rows(np.flatnonzero(zero))}"
                         "; a point of a sphere cannot be zero")
    if radius is None:
        radius = 1.0 if normalize else _radius_of(norms, tol.on_surface_project)
    if not (math.isfinite(radius) and radius > 0):
        raise InputError(f"--radius must be a finite number > 0, got {radius:g}")
    if normalize:
        return radius * (pts / norms[:, None]), radius
    rel = np.abs(norms - radius) / radius
    worst = float(rel.max())
    if worst <= tol.on_sphere:
        return pts, radius
    if worst <= tol.on_surface_project:
        near = int(np.count_nonzero(rel > tol.on_sphere))
        warn(cmd, f"{flag}: {near} of {len(pts)} points are off the sphere of radius {radius:.10g} "
             f"by up to {worst:.1e} (relative); projected onto it")
        return pts * (radius / norms)[:, None], radius
    off = rel > tol.on_surface_project
    i = int(np.argmax(rel))
    raise InputError(f"{flag} must lie on the sphere of radius {radius:.10g}: {int(off.sum())} of "
                     f"{len(pts)} points are off it by more than {tol.on_surface_project:g} "
                     f"(relative), up to {worst:.2g} (row {i} has norm {float(norms[i]):.10g}); "
                     "pass --normalize to project them onto it")


def _radius_of(norms, within: float) -> float:
    """The sphere's radius when none is given: 1 if every norm is within ``within`` of it
    (relative), else the median norm (a few stray points do not move it), or the mid-range
    where only that takes every point within ``within`` (points at 1 ± 5e-7 have the median
    0.9999995, from which the outer ones are 1.0e-6 off)."""
    import numpy as np

    if float(np.abs(norms - 1.0).max()) <= within:
        return 1.0
    med = float(np.median(norms))
    if float((np.abs(norms - med) / med).max()) <= within:
        return med
    mid = 0.5 * (float(norms.max()) + float(norms.min()))
    return mid if float((np.abs(norms - mid) / mid).max()) <= within else med


def _rows(rows) -> str:
    shown = ", ".join(str(int(r)) for r in rows[:5])
    more = f" and {len(rows) - 5} more" if len(rows) > 5 else ""
    return f"row{'s' if len(rows) > 1 else ''} {shown}{more}"


# ------------------------------------------------------------------------------ outputs
#: extension -> format of point files
POINT_FORMATS = {".npy": "npy", ".txt": "txt", ".csv": "csv"}


def check_output(path, flag: str, *, formats: dict | None = None, folder: bool = False) -> Path:
    """Check before any work that ``path`` can be written; return it as a Path.

    ``formats`` maps the accepted extensions (lower case, e.g. ``".npy"``) to format names; an
    other extension is refused.  ``folder=True``: ``path`` is a folder to create or write into.
    The nearest existing folder above ``path`` must be writable (a temporary file is made and
    removed there, so read-only file systems and missing permissions are found too).
    """
    p = Path(path)
    if str(path) == "":
        raise InputError(f"{flag} must not be empty")
    if folder:
        if p.exists() and not p.is_dir():
            raise InputError(f"{flag} {str(p)!r} exists and is not a folder")
        target = p
    else:
        if formats is not None and p.suffix.lower() not in formats:
            known = ", ".join(formats)
            got = f"extension {p.suffix!r}" if p.suffix else "no extension"
            raise InputError(f"{flag} {str(p)!r} has {got}; use one of {known}")
        if p.is_dir():
            raise InputError(f"{flag} {str(p)!r} is a folder; give a file name")
        if p.is_file() and (not os.access(p, os.W_OK) or not p.stat().st_mode & 0o222):
            # the atomic rename would replace it whatever its permissions (root included)
            raise InputError(f"{flag} {str(p)!r} cannot be written: it exists and is "
                             "write-protected; make it writable or give another name")
        target = p.parent
    probe = target
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"{flag} {str(p)!r}: {str(probe)!r} is a file, not a folder")
    try:  # an unnamed file where the system has O_TMPFILE: a kill -9 here leaves nothing
        with tempfile.TemporaryFile(dir=probe, prefix=".sphcvt-write-test."):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(f"{flag} {str(p)!r} cannot be written: folder {str(probe)!r}: "
                         f"{reason}") from None
    return p


def check_outputs(*items, inputs=()) -> None:
    """:func:`check_output` for each ``(path, flag, kwargs)`` whose path is not None, and
    refuse two outputs on the same path, or an output on one of the ``inputs`` (``(path,
    flag)`` pairs; None skipped): writing it would destroy what the user gave."""
    seen: dict[str, str] = {}
    for path, flag, kwargs in items:
        if path is None:
            continue
        check_output(path, flag, **kwargs)
        key = os.path.abspath(os.fspath(path))
        if key in seen:
            raise InputError(f"{flag} and {seen[key]} name the same file {str(path)!r}")
        seen[key] = flag
    refuse_overwriting_inputs([(p, f) for p, f, _ in items], inputs)


#: what ``--checkpoint`` accepts: the optimizers' checkpoints are ``.npz`` files
CHECKPOINT_FORMATS = {".npz": "npz"}


def refuse_foreign_checkpoint(path, flag: str = "--checkpoint", *, resume: bool | None = None,
                              cmd: str | None = None) -> None:
    """Refuse a checkpoint path where a file that is not a sphcvt checkpoint exists (a
    checkpoint is written over it, or resumed from it: a user's points or mesh file named
    there would be destroyed); with ``cmd`` and ``resume`` false, warn that an earlier run's
    checkpoint there is about to be replaced (the run starts over)."""
    if path is None or not os.path.isfile(path):
        return
    from ..optimize.checkpoint import is_checkpoint

    if not is_checkpoint(path):
        raise InputError(f"{flag} {str(path)!r} exists and is not a sphcvt checkpoint: "
                         f"writing one there would destroy it; give {flag} another name "
                         "(or remove the file)")
    if cmd is not None and resume is False:
        warn(cmd, f"{flag} {str(path)!r} holds an earlier run's checkpoint: this run starts "
             "over and replaces it (stop now and add --resume to continue that run)")


def refuse_overwriting_inputs(outputs, inputs) -> None:
    """Refuse an output ``(path, flag)`` that names an existing input file ``(path, flag)``
    (the same file by any path: links and ``./`` included)."""
    for out, oflag in outputs:
        if out is None or not os.path.exists(out):
            continue
        for src, iflag in inputs:
            if src is None or not os.path.exists(src):
                continue
            try:
                same = os.path.samefile(out, src)
            except OSError:
                same = False
            if same:
                raise InputError(f"{oflag} {str(out)!r} is the {iflag} input: writing it "
                                 f"would destroy it; give {oflag} another name")


def save_points(path, points) -> None:
    """Write ``(n, 3)`` points atomically as ``.npy`` or as text (``.txt``: spaces, ``.csv``:
    commas), every coordinate with 17 significant digits (exact round trip)."""
    import io

    import numpy as np

    p = Path(path)
    fmt = POINT_FORMATS.get(p.suffix.lower())
    arr = np.ascontiguousarray(points, dtype=np.float64)
    if fmt == "npy":
        from .._io import atomic_save_npy as _save

        _save(p, arr)
        return
    if fmt is None:
        raise InputError(f"points file {str(p)!r} must end in one of {', '.join(POINT_FORMATS)}")
    buf = io.StringIO()
    np.savetxt(buf, arr, fmt="%.17g", delimiter="," if fmt == "csv" else " ")
    atomic_write_bytes(p, buf.getvalue().encode())


def atomic_write_bytes(path, data: bytes) -> None:
    """:func:`sphcvt._io.atomic_write_bytes` (imported on use)."""
    from .._io import atomic_write_bytes as _write

    _write(path, data)


def atomic_save_npy(path, array) -> None:
    """:func:`sphcvt._io.atomic_save_npy` (imported on use)."""
    from .._io import atomic_save_npy as _save

    _save(path, array)


def atomic_write_json(path, obj) -> None:
    """:func:`sphcvt._io.atomic_write_json` (imported on use)."""
    from .._io import atomic_write_json as _write

    _write(path, obj)


def progress_bar(total: int | None, *, desc: str, enabled: bool | None = None):
    """A tqdm bar on stderr, shown only when stderr is a terminal (or ``enabled=True``)."""
    from tqdm.auto import tqdm

    if enabled is None:
        enabled = sys.stderr.isatty()
    return tqdm(total=total, desc=desc, disable=not enabled, file=sys.stderr, leave=False)


# ------------------------------------------------------------------------------ lazy help values
class LazyChoices:
    """A sequence of choices loaded on first use (``choices=`` of ``add_argument``).

    Subcommand registration must not import numpy (``sphcvt --help`` stays fast); argparse
    reads ``choices`` only when it checks a value or formats the subcommand's help.  Give the
    argument a ``metavar`` so that argparse does not list the choices while registering.
    """

    def __init__(self, load):
        self._load = load
        self._items = None

    def _get(self) -> list:
        if self._items is None:
            self._items = list(self._load())
        return self._items

    def __iter__(self):
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())

    def __getitem__(self, i):
        return self._get()[i]

    def __contains__(self, value) -> bool:
        return value in self._get()

    def __repr__(self) -> str:
        return repr(self._get())


class LazyValue:
    """A value computed on first ``str()`` (e.g. a library default shown in help)."""

    def __init__(self, load):
        self._load = load

    def __str__(self) -> str:
        return str(self._load())


def lazy_help(action, **values) -> None:
    """Attach ``values`` (callables) to ``action`` for ``%(name)s`` in its help text, evaluated
    only when the help is printed."""
    for name, load in values.items():
        setattr(action, name, LazyValue(load))


def report_quality(cmd: str, verdict: dict | None) -> None:
    """Print a quality verdict's problems (warnings) and advice on stderr, one line each."""
    if not verdict or verdict.get("acceptable", True):
        return
    for line in verdict.get("problems", []):
        warn(cmd, f"mesh below what MPAS users accept: {line}")
    for line in verdict.get("advice", []):
        print(f"{_prog(cmd)}: advice: {line}", file=sys.stderr, flush=True)
