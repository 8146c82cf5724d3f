"""Resolution reports for every preset: achieved vs target cell width of SCVTs built for
``QU``, ``EC``, ``RRS`` and a coastal refinement (JSON, lon/lat maps of achieved / target,
histograms), in ``data_out/presets/``.

The presets are scaled (``EC240to120`` for E3SM's ``EC60to30``, ``RRS240to80`` for
``RRS18to6``...) so the whole report runs in minutes; ``--presets`` takes any names, e.g.
``--presets EC60to30`` for the real one (~330k cells).  "Away from transitions" are the cells
where the target width changes slowly (|dh/dx| < 0.05).

Usage::

    PYTHONPATH=. nice python3 validation/presets_report.py [--presets QU240 EC240to120 ...]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "data_out", "presets")


def main() -> None:
    from sphcvt.density import xyz_to_lonlat
    from sphcvt.grids import build_mesh, generate_grid, resolution_report
    from sphcvt.grids.presets import coast_refined, preset
    from sphcvt.grids.resolution import achieved_width_km
    from sphcvt.optimize import StopRule
    from sphcvt.plot.grid_pictures import lonlat_map, quality_histograms

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="*",
                    default=["QU240", "EC240to120", "RRS240to80", "QU480+coast150,1000"])
    ap.add_argument("--max-evals", type=int, default=120)
    args = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    summary = {}
    for name in args.presets:
        base, _, coast = name.partition("+coast")
        w = preset(base)
        if coast:
            fine, width = (float(t) for t in coast.split(","))
            w = coast_refined(w, fine, width)
        t = time.perf_counter()
        g = generate_grid(w, stop=StopRule(tol=1e-5, criterion="r_rms",
                                           max_evals=args.max_evals))
        rep = resolution_report(g.diagram, w)
        ratio = achieved_width_km(g.diagram) / w.at_points(g.points)
        lon, lat = xyz_to_lonlat(g.points)
        d = 0.5
        grad = np.abs(w(lon, np.clip(lat + d, -90, 90)) - w(lon, np.clip(lat - d, -90, 90))) \
            / (2 * d * 111.2)
        away = grad < 0.05
        q = np.quantile(ratio[away], [0.0, 0.05, 0.5, 0.95, 1.0]) if away.any() else []
        rep["away_from_transitions"] = {
            "share_of_cells": float(away.mean()),
            "ratio_min_q05_median_q95_max": [float(v) for v in q],
            "within_10_percent": float(np.mean(np.abs(ratio[away] - 1) <= 0.10)) if away.any()
            else None}
        rep["seconds"] = time.perf_counter() - t
        rep["generation"] = g.report
        slug = name.replace("+", "_").replace(",", "_")
        mesh = build_mesh(g.diagram, width=w)
        lonlat_map(mesh, os.path.join(OUT, f"{slug}_ratio.png"), values=ratio,
                   label="achieved / target width", title=f"{w.name}: {g.diagram.n_cells} cells")
        lonlat_map(mesh, os.path.join(OUT, f"{slug}_width.png"), title=w.name)
        quality_histograms(mesh, os.path.join(OUT, f"{slug}_hist.png"), width=w)
        summary[name] = rep
        print(name, g.diagram.n_cells, "cells", json.dumps(rep["away_from_transitions"]),
              f"{rep['seconds']:.0f} s", flush=True)
    with open(os.path.join(OUT, "presets_report.json"), "w") as fh:
        json.dump(summary, fh, indent=2, default=float)


if __name__ == "__main__":
    main()
