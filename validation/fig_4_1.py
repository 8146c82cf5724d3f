"""Reproduce Fig. 4.1 of Du, Gunzburger & Ju (2003): Voronoi diagrams of 256 generators on the
unit sphere, Monte Carlo set (top row) vs CCVT (bottom row), for rho = 1, exp(-6 z^2) and
exp(-3 (1 - z)^2) (columns).

The Monte Carlo sets are drawn by rho; the CCVT starts from the same set and is computed with
Lloyd's method (exact diagrams and moments, to ``r_rms <= 1e-4``) or, with ``--method plloyd``,
with the paper's probabilistic Lloyd.  Cells are coloured so that neighbours differ (greedy
colouring, a perceptually uniform Oklab palette) and rendered off screen with pyvista into
``data_out/fig_4_1.png`` (2 x 3 globes).  Needs EGL/OSMesa on a headless machine
(``apt-get install libegl1 libgl1-mesa-dri``).

Usage: ``python validation/fig_4_1.py [--seed 0] [--method lloyd|plloyd] [--panel 500]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphcvt.optimize import StopRule, run  # noqa: E402
from sphcvt.plot.colours import cell_colors  # noqa: E402
from sphcvt.plot.globe import GlobeLayer, render_globes  # noqa: E402
from sphcvt.sphere.energy import evaluate  # noqa: E402
from sphcvt.sphere.sampling import monte_carlo_points  # noqa: E402

DENSITIES = [("const", "rho = 1"), ("exp6z2", "rho = exp(-6 z^2)"),
             ("exp3pole", "rho = exp(-3 (1 - z)^2)")]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--method", default="lloyd", choices=["lloyd", "plloyd"])
    p.add_argument("--panel", type=int, default=500, help="panel size in pixels")
    p.add_argument("--out", default=str(ROOT / "data_out" / "fig_4_1.png"))
    args = p.parse_args(argv)

    t0 = time.perf_counter()
    top, bottom = [], []
    for density, label in DENSITIES:
        start = monte_carlo_points(256, density, np.random.default_rng(args.seed))
        mc = evaluate(start, density)
        opts = {"stop": StopRule(tol=1e-4, max_evals=5000)} if args.method == "lloyd" else {
            "stop": StopRule(tol=0.0, max_iter=300), "q": 400 * 256, "eval_every": 100,
            "rng": np.random.default_rng(1000 + args.seed)}
        res = run(args.method, start, density, **opts)
        cv = evaluate(res.points, density)
        for ev, row, name in ((mc, top, "Monte Carlo"), (cv, bottom, "CCVT")):
            row.append(GlobeLayer(ev.diagram, cell_colors=cell_colors(ev.diagram, rng=1),
                                  title=f"{name}, {label}\nenergy {ev.energy:.5f}"))
        print(f"{density:9s}: Monte Carlo energy {mc.energy:.5f}, CCVT ({args.method}) "
              f"{cv.energy:.5f}", file=sys.stderr)
    img = render_globes(top + bottom, shape=(2, 3), path=args.out,
                        panel_size=(args.panel, args.panel), view=(-30.0, 25.0), zoom=0.8,
                        edge_width=1.0, title_size=10)
    print(f"wrote {args.out} ({img.shape[1]} x {img.shape[0]} px) in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
