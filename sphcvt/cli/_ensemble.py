"""Ensembles of ``sphcvt grid``: several presets and/or seeds, serially or as a Dask map.

``sphcvt grid --preset QU240,QU120 --seeds 0,1 --out grids/{preset}.s{seed}.nc [--dask local:2]``
runs one grid per (preset, seed).  Every member is exactly the single run
``sphcvt grid --preset P --seed S --out ...`` -- the same code, so the same files -- executed
in this process one after another, or as one Dask task each on the cluster of ``--dask``.
``--out`` (and ``--checkpoint``, ``--quality`` when given) must name a file per member with
``{preset}`` and ``{seed}`` wherever those vary.  The summary printed on stdout lists the
members' summaries; the exit status is the worst member's (3 when one stopped before
``--tol``).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import os
import string

from ..errors import InputError

__all__ = ["add_ensemble_arguments", "grid_members", "run_grid_ensemble"]

#: the options a member's file names may hold placeholders in
_NAMED = ("out", "checkpoint", "quality")


def add_ensemble_arguments(p: argparse.ArgumentParser) -> None:
    """``--seeds S1,S2,...`` (``--preset`` takes a comma-separated list too)."""
    p.add_argument("--seeds", metavar="S1,S2,...", default=None,
                   help="an ensemble: one grid per seed (and per preset of a comma-separated "
                   "--preset list); --out must then hold {seed} (and {preset}); with --dask "
                   "the members run as Dask tasks")


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise InputError(f"--seeds needs comma-separated integers, got {text!r}") from None
    if not seeds or any(s < 0 for s in seeds):
        raise InputError(f"--seeds needs integers >= 0, got {text!r}")
    if len(set(seeds)) != len(seeds):
        raise InputError(f"--seeds lists a seed twice: {text!r}")
    return seeds


def _fields(text: str, flag: str) -> set[str]:
    try:
        names = {f for _, f, _, _ in string.Formatter().parse(text) if f is not None}
    except ValueError as exc:
        raise InputError(f"{flag} {text!r}: {exc}") from None
    bad = names - {"preset", "seed"}
    if bad:
        raise InputError(f"{flag} {text!r} may hold {{preset}} and {{seed}} only, got "
                         f"{', '.join('{' + b + '}' for b in sorted(bad))}")
    return names


def grid_members(args: argparse.Namespace) -> list[argparse.Namespace] | None:
    """The members of an ensemble (one namespace per (preset, seed)), or None for a single
    run; checks the lists and the file-name placeholders."""
    presets = [None]
    if getattr(args, "preset", None) is not None:
        presets = [p.strip() for p in args.preset.split(",")]
        if any(not p for p in presets):
            raise InputError(f"--preset has an empty name in {args.preset!r}")
        if len(set(presets)) != len(presets):
            raise InputError(f"--preset lists a preset twice: {args.preset!r}")
    seeds = [args.seed] if args.seeds is None else _seeds(args.seeds)
    if len(presets) == 1 and len(seeds) == 1:  # a single run ({preset}, {seed} filled in)
        args.seed, args.seeds = seeds[0], None
        for name in _NAMED:
            value = getattr(args, name, None)
            if value is not None and _fields(value, f"--{name}"):
                setattr(args, name, value.format(preset=presets[0], seed=seeds[0]))
        return None
    need = ({"preset"} if len(presets) > 1 else set()) | ({"seed"} if len(seeds) > 1 else set())
    if args.out is None:
        raise InputError("an ensemble (several --preset or --seeds) needs --out with "
                         + " and ".join("{" + f + "}" for f in sorted(need)))
    for name in _NAMED:
        value = getattr(args, name, None)
        if value is None:
            continue
        missing = need - _fields(value, f"--{name}")
        if missing:
            raise InputError(f"--{name} {value!r} must hold "
                             + " and ".join("{" + f + "}" for f in sorted(missing))
                             + " (one file per ensemble member)")
    if len(presets) > 1:
        from ..grids.presets import preset

        for p in presets:
            try:
                preset(p)
            except InputError as exc:
                raise InputError(f"--preset: {exc}") from None
    members = []
    for p in presets:
        for s in seeds:
            m = copy.copy(args)
            m.preset, m.seed, m.seeds = p, s, None
            for name in _NAMED:
                value = getattr(args, name, None)
                if value is not None:
                    # absolute: a member may run on a worker in another directory
                    setattr(m, name, os.path.abspath(value.format(preset=p, seed=s)))
            m.dask = None  # a member runs serially (on a worker, with --dask)
            m.dask_blocks = m.dask_min_cells = None
            m.progress = False
            m.quiet = True
            members.append(m)
    outs = [m.out for m in members]
    if len(set(outs)) != len(outs):
        raise InputError("--out names the same file for two ensemble members")
    return members


def _run_member(member: argparse.Namespace) -> tuple[int, dict]:
    """Run one member as ``sphcvt grid`` would; its exit status and summary."""
    from .grid import run

    buf = io.StringIO()
    member = copy.copy(member)
    member.quiet = False  # the summary is captured, not printed
    member.force = True  # the ensemble's size was checked on the client
    with contextlib.redirect_stdout(buf):
        code = int(run(member) or 0)
    text = buf.getvalue().strip()
    return code, (json.loads(text) if text else {})


def run_grid_ensemble(args: argparse.Namespace, members: list, run) -> int:
    """Run the members, serially or on ``--dask``; first every member's arguments, outputs and
    size estimate are checked (``run`` of a copy with ``check_only``), so a bad member stops
    the ensemble before any work."""
    from ._common import print_json, progress_bar
    from ._dask import dask_client

    constant = set()
    for m in members:
        probe = copy.copy(m)
        probe.check_only = True
        run(probe)
        if getattr(probe, "constant_width", False):
            constant.add(m.preset)
    sampled = getattr(args, "method", None) in ("macqueen", "plloyd")  # they draw samples
    if constant and not sampled and len({m.seed for m in members}) > 1:
        from ._common import warn

        # a constant width starts from fixed points and the default optimizer draws nothing
        what = "the constant width" if constant == {None} else \
            "the constant-width preset(s) " + ", ".join(sorted(str(p) for p in constant))
        warn("grid", f"--seeds: {what} starts from fixed points (icosahedral or Fibonacci) "
                     "whatever the seed: those members are identical")
    bar = progress_bar(len(members), desc="grid ensemble", enabled=args.progress)
    try:
        with dask_client(args, "grid") as client:
            if client is None:
                results = []
                for m in members:
                    results.append(_run_member(m))
                    bar.update(1)
            else:
                from ..distributed.cluster import dask_map

                results = dask_map(client, _run_member, members, progress=bar)
    finally:
        bar.close()
    out = [{"preset": m.preset, "seed": m.seed, "out": m.out, "exit": code, "summary": summary}
           for m, (code, summary) in zip(members, results)]
    if not args.quiet:
        print_json({"ensemble": len(members), "dask": args.dask, "members": out})
    return max(code for code, _ in results)
