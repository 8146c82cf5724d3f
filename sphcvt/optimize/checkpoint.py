"""Checkpoint and resume for the optimizers: a killed run loses at most k iterations.

Checkpoints are written every ``checkpoint_every`` iterations *and* whenever
``checkpoint_seconds`` of wall-clock time have passed since the last one (default 60 s), and
once more when the run is interrupted (Ctrl-C), so a slow run never loses more than a minute.
Every optimizer (the multilevel cascade with any inner optimizer included) uses this one
system, and so does the grid generator.

A checkpoint is one ``.npz`` file (written atomically with :func:`sphcvt._io.atomic_path`: a
temporary file in the same folder, flushed to disk, then renamed over the old one) holding the optimizer's full state -- points,
quasi-Newton memory, the Delaunay triangulation in use, the preconditioner's data, counters and
the histories -- so that resuming reproduces the uninterrupted run exactly (same arithmetic in
the same order).  A JSON header records the method and a *signature* of the problem (n,
radius, density, degree, method options); resuming with a different problem is refused.
"""

from __future__ import annotations

import contextlib
import json
import numbers
import os
import time
from pathlib import Path

import numpy as np

from .._io import atomic_path, json_default_or_str
from .._validate import as_flag, positive_float, positive_int
from ..errors import InputError

__all__ = ["Checkpointer", "CheckpointTarget", "save_checkpoint", "load_checkpoint",
           "is_checkpoint", "check_checkpoint_args", "restoring", "CHECKPOINT_VERSION",
           "DEFAULT_CHECKPOINT_SECONDS"]

CHECKPOINT_VERSION = 2

#: wall-clock seconds between checkpoints when none is asked for
DEFAULT_CHECKPOINT_SECONDS = 60.0


def check_checkpoint_args(checkpoint, checkpoint_every, resume, checkpoint_seconds=None
                          ) -> tuple[int, float | None]:
    """Validate the checkpoint options; returns ``(checkpoint_every, checkpoint_seconds)``."""
    every = positive_int(checkpoint_every, name="checkpoint_every")
    if checkpoint_seconds is not None:
        checkpoint_seconds = positive_float(checkpoint_seconds, name="checkpoint_seconds")
    resume = as_flag(resume, name="resume")
    if resume and checkpoint is None:
        raise InputError("resume=True needs checkpoint=<file>")
    return every, checkpoint_seconds


def save_checkpoint(path: str | os.PathLike, meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write ``meta`` (JSON-able) and ``arrays`` to ``path`` atomically (``.npz``)."""
    header = json.dumps({"version": CHECKPOINT_VERSION, **meta}, default=json_default_or_str)
    # streamed to the temporary file (no in-memory copy: checkpoints of 10^6 cells are large)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, __meta__=np.frombuffer(header.encode(), dtype=np.uint8),
                     **{k: np.asarray(v) for k, v in arrays.items()})


def is_checkpoint(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a file written by :func:`save_checkpoint` (a zip holding its
    ``__meta__`` header; the arrays are not read)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            return "__meta__.npy" in z.namelist()
    except (OSError, zipfile.BadZipFile, ValueError):
        return False


def load_checkpoint(path: str | os.PathLike) -> tuple[dict, dict[str, np.ndarray]]:
    """Read a checkpoint written by :func:`save_checkpoint`: ``(meta, arrays)``."""
    return _read_checkpoint(path, arrays=True)


def checkpoint_header(path: str | os.PathLike) -> dict:
    """The header (``meta``) of a checkpoint alone, without reading its arrays."""
    return _read_checkpoint(path, arrays=False)[0]


def _read_checkpoint(path, *, arrays: bool) -> tuple[dict, dict[str, np.ndarray]]:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(bytes(data["__meta__"]).decode())
            arrays = {k: data[k] for k in data.files if k != "__meta__"} if arrays else {}
    except MemoryError:
        raise
    except Exception as exc:  # ValueError, KeyError, OSError, BadZipFile (a bad CRC), zlib...
        raise InputError(f"checkpoint file {str(path)!r} is not a sphcvt checkpoint "
                         f"({type(exc).__name__}: {exc})") from None
    if not isinstance(meta, dict):
        raise InputError(f"checkpoint file {str(path)!r} is not a sphcvt checkpoint: its "
                         f"header is a {type(meta).__name__}, not an object")
    if meta.get("version") != CHECKPOINT_VERSION:
        raise InputError(f"checkpoint file {str(path)!r} has version {meta.get('version')}, "
                         f"expected {CHECKPOINT_VERSION}")
    return meta, arrays


@contextlib.contextmanager
def restoring(path):
    """Around the code that rebuilds a run from a checkpoint's state and arrays: a key or
    array missing, or of the wrong type or shape (a corrupt or hand-made file), becomes an
    :class:`InputError` naming the file instead of a traceback."""
    try:
        yield
    except InputError:
        raise
    except (KeyError, IndexError, ValueError, TypeError, AttributeError) as exc:
        raise InputError(f"checkpoint file {str(os.fspath(path))!r} is incomplete or corrupt "
                         f"({type(exc).__name__}: {exc}); start again without --resume"
                         ) from None


def seed_of(rng) -> int | None:
    """The integer seed given as an optimizer's ``rng`` (None for a Generator or None).

    Stored with a checkpoint so that resuming with another seed is refused: the saved random
    state would otherwise continue silently, as if the first seed had been given.
    """
    if isinstance(rng, numbers.Integral) and not isinstance(rng, bool):
        return int(rng)
    return None


def check_seed(path, saved, seed: int | None) -> None:
    """Refuse to resume checkpoint ``path`` written with integer seed ``saved`` under another
    integer ``seed`` (either None: nothing to compare).  The message starts with ``rng:``."""
    if saved is not None and seed is not None and int(saved) != int(seed):
        raise InputError(f"rng: checkpoint {str(path)!r} was written with seed {int(saved)}, "
                         f"not {int(seed)}; resume with the same seed, or start a new "
                         "checkpoint")


class CheckpointTarget:
    """A checkpoint file plus state that an outer driver (e.g. multilevel) stores with it.

    Pass it as ``checkpoint=`` to an optimizer: every save of the optimizer then also writes
    ``extra_state`` (JSON-able, under the header key ``"outer"``) and ``extra_arrays`` (with
    the prefix ``outer_``).
    """

    def __init__(self, path, *, extra_state: dict | None = None,
                 extra_arrays: dict | None = None) -> None:
        self.path = Path(path)
        self.extra_state = dict(extra_state or {})
        self.extra_arrays = dict(extra_arrays or {})

    def __fspath__(self) -> str:
        return str(self.path)


class Checkpointer:
    """Periodic checkpoints of one optimizer run.

    Parameters
    ----------
    path : str or PathLike or None
        Checkpoint file; None disables checkpointing (every method is then a no-op).
    every : int
        Save after every ``every``-th iteration.
    method : str
        Optimizer name.
    signature : dict
        JSON-able description of the problem; must match on resume.
    newer_keys : tuple of str, optional
        Keys of ``signature`` that files written by earlier versions lack: not compared then.
    seconds : float, optional
        Also save when this many wall-clock seconds have passed since the last save (or the
        start); None: only by iteration count.
    """

    def __init__(self, path, every: int, *, method: str, signature: dict,
                 seconds: float | None = DEFAULT_CHECKPOINT_SECONDS,
                 newer_keys: tuple = ()) -> None:
        self.extra_state: dict = {}
        self.extra_arrays: dict = {}
        if isinstance(path, CheckpointTarget):
            self.extra_state = path.extra_state
            self.extra_arrays = path.extra_arrays
            path = path.path
        self.path = None if path is None else Path(path)
        self.every = positive_int(every, name="checkpoint_every")
        self.method = method
        self.signature = json.loads(json.dumps(signature, default=json_default_or_str))
        self.interval = None if seconds is None else positive_float(seconds,
                                                                     name="checkpoint_seconds")
        self.newer_keys = tuple(newer_keys)
        self.saves = 0
        self.seconds = 0.0
        self._last_save = time.perf_counter()

    @property
    def enabled(self) -> bool:
        return self.path is not None

    def due(self, iteration: int) -> bool:
        """Whether iteration ``iteration`` should be saved (by count or by the clock)."""
        if self.path is None or iteration <= 0:
            return False
        if iteration % self.every == 0:
            return True
        return (self.interval is not None
                and time.perf_counter() - self._last_save >= self.interval)

    def save(self, state: dict, arrays: dict[str, np.ndarray]) -> None:
        """Write the state (atomically)."""
        if self.path is None:
            return
        t0 = time.perf_counter()
        meta = {"method": self.method, "signature": self.signature, "state": state}
        if self.extra_state or self.extra_arrays:
            meta["outer"] = self.extra_state
            arrays = {**arrays, **{"outer_" + k: v for k, v in self.extra_arrays.items()}}
        save_checkpoint(self.path, meta, arrays)
        self.saves += 1
        self._last_save = time.perf_counter()
        self.seconds += self._last_save - t0

    def load(self) -> tuple[dict, dict[str, np.ndarray]]:
        """Read the saved state, checking method and signature; ``(state, arrays)``."""
        if self.path is None:
            raise InputError("resume=True needs a checkpoint file")
        meta, arrays = load_checkpoint(self.path)
        if not isinstance(meta.get("state"), dict):
            raise InputError(f"checkpoint file {str(self.path)!r} is incomplete or corrupt "
                             "(no optimizer state in its header)")
        if meta.get("method") != self.method:
            raise InputError(f"checkpoint {str(self.path)!r} was written by method "
                             f"{meta.get('method')!r}, not {self.method!r}")
        saved = meta.get("signature", {})
        for key in sorted(set(saved) | set(self.signature)):
            if key in self.newer_keys and key not in saved:
                continue   # a file written before the key was recorded
            if saved.get(key) != self.signature.get(key):
                raise InputError(
                    f"checkpoint {str(self.path)!r} is for a different problem: {key} = "
                    f"{saved.get(key)!r} in the file, {self.signature.get(key)!r} now")
        return meta["state"], arrays


def recorder_state(rec) -> tuple[dict, dict[str, np.ndarray]]:
    """The histories of a :class:`~sphcvt.optimize._history.Recorder` (for a checkpoint)."""
    import time as _time

    arrays = {"hist_energy": np.asarray(rec.energy, dtype=float),
              "hist_residual": np.asarray(rec.residual, dtype=float),
              "hist_time": np.asarray(rec.times, dtype=float)}
    if hasattr(rec, "iterations"):
        arrays["hist_iter"] = np.asarray(rec.iterations, dtype=np.int64)
    return {"elapsed": _time.perf_counter() - rec.t0}, arrays


def restore_recorder(rec, state: dict, arrays: dict[str, np.ndarray]) -> None:
    """Put saved histories back into a fresh Recorder (times continue from the saved clock)."""
    import time as _time

    rec.energy = [float(x) for x in arrays["hist_energy"]]
    rec.residual = [float(x) for x in arrays["hist_residual"]]
    rec.times = [float(x) for x in arrays["hist_time"]]
    if hasattr(rec, "iterations") and "hist_iter" in arrays:
        rec.iterations = [int(x) for x in arrays["hist_iter"]]
    rec.t0 = _time.perf_counter() - float(state.get("elapsed", 0.0))
