"""Helpers shared by the subcommands: loading points, atomic writes, progress bars."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from .._io import atomic_save_npy, atomic_write_bytes, atomic_write_json, json_default
from ..errors import InputError

__all__ = ["load_points", "atomic_write_bytes", "atomic_save_npy", "atomic_write_json",
           "progress_bar", "print_json", "add_progress_arguments"]


def load_points(path: str | os.PathLike, *, columns: tuple[int, ...] = (3, 4)) -> tuple[np.ndarray, np.ndarray | None]:
    """Load points from ``.npy`` (n, 3) or text with 3 or 4 columns (x y z [w]).

    Returns
    -------
    points : (n, 3) ndarray of float
    weights : (n,) ndarray of float or None
        The fourth text column, if present.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"POINTS file {str(path)!r} does not exist")
    if path.suffix == ".npy":
        arr = np.load(path, allow_pickle=False)
    else:
        try:
            arr = np.loadtxt(path, ndmin=2)
        except ValueError as exc:
            raise InputError(f"POINTS file {str(path)!r} is not a numeric text table: {exc}") from None
    if arr.ndim != 2 or arr.shape[1] not in columns:
        raise InputError(f"POINTS file {str(path)!r} must hold an (n, 3) or (n, 4) array, "
                         f"got shape {arr.shape}")
    weights = arr[:, 3].astype(float) if arr.shape[1] == 4 else None
    return np.ascontiguousarray(arr[:, :3], dtype=float), weights


def print_json(obj) -> None:
    """Print ``obj`` as JSON on stdout."""
    print(json.dumps(obj, indent=2, default=json_default))


def add_progress_arguments(parser) -> None:
    """Add ``--progress`` / ``--no-progress`` (default: a bar only when stderr is a terminal)."""
    bar = parser.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_true", default=None,
                     help="always show a progress bar (default: only on a terminal)")
    bar.add_argument("--no-progress", dest="progress", action="store_false",
                     help="never show a progress bar")


def progress_bar(total: int | None, *, desc: str, enabled: bool | None = None):
    """A tqdm bar on stderr, shown only when stderr is a terminal (or ``enabled=True``)."""
    from tqdm.auto import tqdm

    if enabled is None:
        enabled = sys.stderr.isatty()
    return tqdm(total=total, desc=desc, disable=not enabled, file=sys.stderr, leave=False)
