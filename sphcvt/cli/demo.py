"""``sphcvt demo``: the README's main job on built-in defaults, writing into ``data_out/``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..sphere.pointsets import icosahedral
from ..sphere.voronoi import SphereVoronoi
from ._common import atomic_save_npy, atomic_write_json, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the main job on built-in defaults into data_out/")
    p.add_argument("--out", default="data_out", help="output folder (default data_out/)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    t0 = time.perf_counter()
    pts = icosahedral(5)
    vor = SphereVoronoi(pts)
    summary = vor.summary()
    summary["seconds"] = time.perf_counter() - t0
    atomic_save_npy(out / "demo_points.npy", pts)
    atomic_write_json(out / "demo_voronoi.json", summary)
    print_json(summary)
    return 0
