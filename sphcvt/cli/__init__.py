"""The ``sphcvt`` command line.

Each subcommand lives in its own module of this package and defines
``register(subparsers) -> None``, which adds a parser whose ``func`` default takes the parsed
arguments and returns an exit code.  Modules are discovered automatically (names not starting
with ``_``), so adding a subcommand means adding one module.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from .. import __version__

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every discovered subcommand."""
    parser = argparse.ArgumentParser(
        prog="sphcvt",
        description="Centroidal Voronoi tessellations on the sphere: grids, quadrature, "
        "interpolation.",
    )
    parser.add_argument("--version", action="version", version=f"sphcvt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for bad arguments or input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, TypeError, FileNotFoundError, IsADirectoryError,
            NotImplementedError) as exc:
        print(f"sphcvt {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # pragma: no cover
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
