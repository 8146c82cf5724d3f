"""The ``sphcvt`` command line.

Each subcommand lives in its own module of this package and defines
``register(subparsers) -> None``, which adds a parser whose ``func`` default takes the parsed
arguments and returns an exit code.  Modules are discovered automatically (names not starting
with ``_``), so adding a subcommand means adding one module.

Keep a subcommand module and its ``register`` light: import numpy, scipy and the rest of sphcvt
inside ``run`` (``sphcvt --help`` imports and registers every module and must stay well under
0.3 s); :func:`sphcvt.cli._common.add_parser` gives the help its house style (a description,
an example, defaults shown once).

Exit statuses: 0 success, 2 bad arguments or input (one line ``sphcvt CMD: error: ...`` naming
the argument, before any long work), 3 an optimizer stopped before reaching its tolerance
(results written, ``converged: false`` in the report), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from .. import __version__
from ._common import (EXIT_INPUT, EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, EXIT_OK, EXIT_PIPE,
                      EXIT_STATUS,
                      ArgumentParser,
                      HelpFormatter)

__all__ = ["main", "build_parser", "command_names"]


def command_names() -> list[str]:
    """The subcommand modules of this package, sorted."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The top-level parser with every discovered subcommand (or just ``only``)."""
    parser = ArgumentParser(
        prog="sphcvt", formatter_class=HelpFormatter,
        description="Centroidal Voronoi tessellations on the sphere: grids, quadrature, "
        "interpolation.  'sphcvt COMMAND --help' describes a command.",
        epilog="example:\n  sphcvt demo\n  sphcvt grid --resolution 240km --out x1.10242.nc\n"
        "  sphcvt ccvt -n 256 --out points.npy\n\n" + EXIT_STATUS)
    parser.add_argument("--version", action="version", version=f"sphcvt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    names = command_names()
    for name in ([only] if only in names else names):
        module = importlib.import_module(f"{__name__}.{name}")
        module.register(sub)
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The subcommand named in ``argv`` (the first word that is not an option)."""
    for word in argv:
        if not word.startswith("-"):
            return word
    return None


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (see the module docstring)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    # only the named subcommand is imported and registered: a command starts without loading
    # the others (``sphcvt --help`` registers them all)
    parser = build_parser(only=_command_of(argv))
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_INPUT
    prog = f"sphcvt {args.command}"
    with _recording_interrupts() as interrupts:
        try:
            code = _run(args, prog)
        except Exception:
            if not interrupts:
                raise
            # an error the interrupt caused where the KeyboardInterrupt was not chained:
            # numpy's import, interrupted, raises ImportError("PyCapsule_Import could not
            # import module 'datetime'") without it
            code = None
    if interrupts and code in (EXIT_OK, EXIT_NOT_CONVERGED):
        # Ctrl-C arrived inside a library that swallowed the KeyboardInterrupt (netCDF4's
        # Cython checks raise it where it cannot propagate): the command went on and finished
        print(f"{prog}: interrupted (the interrupt came inside a library that ignored it; the "
              "command had finished and its outputs are complete)", file=sys.stderr)
        return EXIT_INTERRUPTED
    if interrupts and code is None:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    if code != EXIT_PIPE:
        try:   # what is still buffered: a reader that went away at the end is a closed pipe too
            sys.stdout.flush()
        except BrokenPipeError:
            code = _closed_pipe()
    return code


def _closed_pipe() -> int:
    """Standard output's reader went away (``sphcvt ... | head``): say nothing more, point
    standard output at /dev/null so that the interpreter's own last flush stays quiet, and
    exit as a Unix tool ended by SIGPIPE would."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no real file descriptor (a captured stdout)
        pass
    return EXIT_PIPE


class _recording_interrupts:
    """Count SIGINTs while a command runs (the default behaviour, a KeyboardInterrupt, is kept).

    Only where Python's default handler is installed, in the main thread: a SIGINT ignored by
    the parent (a background job of a non-interactive shell) stays ignored.
    """

    def __enter__(self) -> list:
        import signal
        import threading

        self.seen: list = []
        self.previous = None
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            def on_sigint(signum, frame):
                self.seen.append(signum)
                raise KeyboardInterrupt

            self.previous = signal.signal(signal.SIGINT, on_sigint)
        return self.seen

    def __exit__(self, *exc) -> None:
        import signal

        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


def _run(args: argparse.Namespace, prog: str) -> int:
    import warnings

    before = warnings.formatwarning
    warnings.formatwarning = _one_line_warning(prog)   # printed warnings only: a recorder
    try:                                                # (pytest's, catch_warnings) sees them
        return _run_command(args, prog)                 # as they are
    finally:
        warnings.formatwarning = before


def _one_line_warning(prog: str):
    """``warnings.formatwarning`` for the command line: ``sphcvt CMD: warning: message``, one
    line, without the source line Python prints (sphcvt's own warnings say what to do; other
    libraries' keep their category's name)."""
    def fmt(message, category, filename, lineno, line=None) -> str:
        from .. import errors

        ours = category.__module__ == errors.__name__
        text = str(message) if ours else f"{category.__name__}: {message}"
        return f"{prog}: warning: {text}\n"
    return fmt


def _run_command(args: argparse.Namespace, prog: str) -> int:
    try:
        from .._threads import get_num_threads

        get_num_threads()  # a bad SPHCVT_NUM_THREADS is refused before any work
        return int(args.func(args) or 0)
    except BrokenPipeError:  # before OSError: the reader of standard output went away
        return _closed_pipe()
    except (ValueError, TypeError, FileNotFoundError, IsADirectoryError,
            NotImplementedError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except (PermissionError, EOFError) as exc:
        print(f"{prog}: error: {_os_message(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except MemoryError:
        print(f"{prog}: error: out of memory; ask for a smaller run (each command checks its "
              "size estimate first: see its --help)", file=sys.stderr)
        return EXIT_INPUT
    except (KeyboardInterrupt, SystemError) as exc:  # Ctrl-C; optimizers checkpoint first
        from ..errors import Interrupted, caused_by_interrupt

        if not caused_by_interrupt(exc):
            raise
        if isinstance(exc, Interrupted):
            if exc.checkpoint:
                hint = (f"; resume with the same command and --resume --checkpoint "
                        f"{exc.checkpoint}")
            elif getattr(args, "checkpoint", None):
                hint = ("; before the first checkpoint, so nothing was saved yet (the same "
                        "command with --resume starts from the beginning)")
            else:
                hint = "; no --checkpoint was given, so nothing was saved"
            print(f"{prog}: interrupted after {exc.iterations} iterations{hint}",
                  file=sys.stderr)
        else:  # outside an optimizer's loop (a start, an export, a reader)
            ck = getattr(args, "checkpoint", None)
            if ck and os.path.exists(ck):
                hint = f"; resume with the same command and --resume --checkpoint {ck}"
            elif ck:
                hint = ("; before the first checkpoint, so nothing was saved yet (the same "
                        "command with --resume starts from the beginning)")
            else:
                hint = ""
            print(f"{prog}: interrupted{hint}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:  # disk full, read-only file system appearing mid-run, ...
        print(f"{prog}: error: {_os_message(exc)}", file=sys.stderr)
        return EXIT_INPUT


def _os_message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        where = f" {exc.filename!r}" if exc.filename else ""
        return f"{exc.strerror}{where}"
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
