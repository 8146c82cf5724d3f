"""Figures 4.2 and 4.3 of Du, Gunzburger & Ju (2003) with their restricted Voronoi cells, the
energies the paper does not give, the samplers against the exact area measure, and the
integration error of the analytic surfaces against the triangulation's resolution.

Parts (``--part``, default all):

``figures``
    256 generators on the developable surface (ρ = 1 and e^{-20 x^2}) and on the torus (ρ = 1
    and e^{-5 |y|}): a Monte Carlo set drawn by the density, and the CCVT from it (L-BFGS to
    ``r_rms <= 1e-7``; the paper's probabilistic Lloyd, Algorithm 3 with q = 100 n and
    α1 = β1 = 0, for comparison).  Pictures ``fig_4_2.png``, ``fig_4_3.png`` (left Monte
    Carlo, right CCVT, top ρ = 1, bottom the variable density, as in the paper) and energies
    in ``fig_4_2_4_3.json``.
``samplers``
    Kolmogorov-Smirnov tests of every sampler against the exact area measure, ``--samples``
    points each (default 2,000,000): the torus's tube angle u (CDF ``(R u + r sin u) /
    (2 π R)``) and axis angle v, the developable patch's arclength across the rulings and y.
    Procedure 3 is measured against the exact measure and against the density it really
    samples.  ``samplers.json``.
``resolution``
    Energies of fixed generator sets (64 and 1024 generators, ρ = 1 and the paper's density)
    against the triangulation's resolution and the rule degree, relative to a reference at
    resolution 0.035 (torus) / 0.0125 (developable) and degree 8.  ``resolution.csv`` and
    ``resolution.json``.

Run: ``PYTHONPATH=. python3 validation/fig_4_2_4_3.py [--part figures|samplers|resolution]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import sphcvt
from sphcvt.optimize import StopRule

OUT = Path(__file__).resolve().parent.parent / "data_out"

CASES = {
    "fig_4_2": (lambda: sphcvt.DevelopableSurface(), ("const", "exp20x2"), (-65.0, 30.0)),
    "fig_4_3": (lambda: sphcvt.Torus(1.0, 0.3), ("const", "exp5y"), (-60.0, 40.0)),
}


def figures(n: int = 256, seed: int = 2003) -> dict:
    from sphcvt.plot.surface import SurfaceLayer, render_surfaces

    results = {}
    for fig, (make, densities, view) in CASES.items():
        surface = make()
        layers = []
        rows = []
        for density in densities:
            rng = np.random.default_rng(seed)
            mc = surface.sample(n, density, rng)
            e_mc = surface.evaluate(mc, density).energy
            t0 = time.perf_counter()
            res = sphcvt.lbfgs(mc, density, surface=surface,
                               stop=StopRule(tol=1e-7, max_evals=3000), rng=seed)
            t_lbfgs = time.perf_counter() - t0
            t0 = time.perf_counter()
            pl = sphcvt.probabilistic_lloyd(mc, density, surface=surface,
                                            stop=StopRule(tol=0, max_evals=11, max_iter=200),
                                            eval_every=20, rng=seed)
            t_pl = time.perf_counter() - t0
            row = {"density": density, "n": n, "energy_monte_carlo": e_mc,
                   "energy_ccvt": res.energy, "ratio_ccvt_to_monte_carlo": res.energy / e_mc,
                   "lbfgs": {"iterations": res.iterations, "evaluations": res.evaluations,
                             "r_rms": res.r_rms, "grad_scaled": res.grad_scaled,
                             "converged": res.converged, "seconds": t_lbfgs},
                   "plloyd_algorithm3": {"iterations": pl.iterations, "energy": pl.energy,
                                         "ratio_to_monte_carlo": pl.energy / e_mc,
                                         "r_rms": pl.r_rms, "seconds": t_pl,
                                         "samples": pl.info["samples"]}}
            d_mc = surface.tessellate(mc)
            d_cv = surface.tessellate(res.points)
            row["multi_component_cells"] = {"monte_carlo": int((d_mc.components > 1).sum()),
                                            "ccvt": int((d_cv.components > 1).sum())}
            label = "rho = 1" if density == "const" else {"exp20x2": "rho = exp(-20 x^2)",
                                                          "exp5y": "rho = exp(-5 abs(y))"}[
                density]  # ASCII: VTK's default font lacks the Greek letters
            layers += [SurfaceLayer(d_mc, title=f"Monte Carlo, {label}: E = {e_mc:.5f}"),
                       SurfaceLayer(d_cv, title=f"CCVT, {label}: E = {res.energy:.5f}")]
            rows.append(row)
            print(fig, density, f"MC {e_mc:.6f}  CCVT {res.energy:.6f}  ratio "
                  f"{res.energy / e_mc:.4f}  ({res.iterations} it, r_rms {res.r_rms:.1e}); "
                  f"Alg. 3 {pl.energy:.6f}", flush=True)
        render_surfaces(layers, shape=(2, 2), path=OUT / f"{fig}.png", panel_size=(700, 560),
                        view=view, point_size=4.0)
        results[fig] = {"surface": repr(surface), "cases": rows}
    return results


def samplers(samples: int = 2_000_000, seed: int = 7) -> dict:
    from scipy import integrate, stats

    out = {}
    T = sphcvt.Torus()
    R, r = T.R, T.r

    def cdf_u(u):
        return (R * u + r * np.sin(u)) / (2 * np.pi * R)

    def biased(t):
        return (R + 2 * r * np.cos(t) / 3) * np.sqrt(R * R + r * r + 2 * R * r * np.cos(t))

    norm = integrate.quad(biased, 0, 2 * np.pi)[0]

    def cdf_biased(u):
        return np.array([integrate.quad(biased, 0, x)[0] for x in np.atleast_1d(u)]) / norm

    grid = np.linspace(0, 2 * np.pi, 4001)
    cdf_b_grid = cdf_biased(grid)
    for method in ("uniform", "procedure3"):
        x = T.sampler(None, method=method).sample(samples, seed)
        u, v = T.angles(x)
        u = np.mod(u, 2 * np.pi)
        v = np.mod(v, 2 * np.pi)
        ks_u = stats.kstest(u, cdf_u)
        ks_v = stats.kstest(v, lambda t: t / (2 * np.pi))
        row = {"samples": samples, "ks_u_statistic": float(ks_u.statistic),
               "ks_u_pvalue": float(ks_u.pvalue), "ks_v_statistic": float(ks_v.statistic),
               "ks_v_pvalue": float(ks_v.pvalue),
               "outer_half_fraction": float(np.mean(np.cos(u) > 0)),
               "outer_half_exact": 0.5 + r / (np.pi * R)}
        if method == "procedure3":
            ks_b = stats.kstest(u, lambda t: np.interp(t, grid, cdf_b_grid))
            row["ks_u_vs_predicted_biased_density"] = {"statistic": float(ks_b.statistic),
                                                       "pvalue": float(ks_b.pvalue)}
            row["outer_half_predicted"] = float(cdf_biased(np.pi / 2)[0]
                                                + 1 - cdf_biased(3 * np.pi / 2)[0])
        out[f"torus_{method}"] = row
        print("torus", method, row, flush=True)
    D = sphcvt.DevelopableSurface()
    S = D.area
    for method in ("uniform", "procedure2"):
        x = D.sampler(None, method=method).sample(samples, seed)
        s = 0.5 * x[:, 0] * np.sqrt(1 + 4 * x[:, 0] ** 2) + 0.25 * np.arcsinh(2 * x[:, 0])
        ks_x = stats.kstest(s / S + 0.5, "uniform")
        ks_y = stats.kstest(x[:, 1] + 0.5, "uniform")
        row = {"samples": samples, "ks_arclength_statistic": float(ks_x.statistic),
               "ks_arclength_pvalue": float(ks_x.pvalue),
               "ks_y_statistic": float(ks_y.statistic), "ks_y_pvalue": float(ks_y.pvalue)}
        out[f"developable_{method}"] = row
        print("developable", method, row, flush=True)
    return out


def resolution() -> tuple[list, dict]:
    rows = []
    configs = [("torus", lambda res: sphcvt.Torus(resolution=res), "exp5y",
                (0.42, 0.28, 0.14, 0.07), 0.035),
               ("developable", lambda res: sphcvt.DevelopableSurface(resolution=res), "exp20x2",
                (0.2, 0.1, 0.05, 0.025), 0.0125)]
    summary = {}
    for name, make, dens, resolutions, ref_res in configs:
        ref_surface = make(ref_res)
        for n in (64, 1024):
            z = ref_surface.sample(n, None, 11)
            for density in ("const", dens):
                ref = ref_surface.evaluate(z, density, degree=8)
                for res in resolutions:
                    s = make(res)
                    for degree in (2, 4, 6):
                        t0 = time.perf_counter()
                        ev = s.evaluate(z, density, degree=degree)
                        sec = time.perf_counter() - t0
                        d = ev.constrained_centroids - ref.constrained_centroids
                        rc = float(np.sqrt(np.mean(np.einsum("ij,ij->i", d, d) / ref.areas)))
                        rows.append({"surface": name, "n": n, "density": density,
                                     "resolution": res, "triangles": len(
                                         s.rvd_mesh().triangles), "degree": degree,
                                     "energy": ev.energy,
                                     "energy_rel_error": abs(ev.energy / ref.energy - 1),
                                     "area_rel_error": abs(ev.areas.sum() / s.area - 1),
                                     "centroid_rms_error_over_sqrt_area": rc, "seconds": sec})
                        print(rows[-1], flush=True)
        default = [r for r in rows if r["surface"] == name and r["degree"] == 4
                   and r["resolution"] == {"torus": 0.14, "developable": 0.05}[name]]
        summary[name] = {"default_resolution_worst_energy_rel_error": max(
            r["energy_rel_error"] for r in default), "reference_resolution": ref_res}
    return rows, summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("all", "figures", "samplers", "resolution"),
                    default="all")
    ap.add_argument("--samples", type=int, default=2_000_000)
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    from sphcvt._io import atomic_write_json

    if args.part in ("all", "figures"):
        atomic_write_json(OUT / "fig_4_2_4_3.json", figures())
    if args.part in ("all", "samplers"):
        atomic_write_json(OUT / "samplers.json", samplers(args.samples))
    if args.part in ("all", "resolution"):
        rows, summary = resolution()
        import csv

        with open(OUT / "resolution.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        atomic_write_json(OUT / "resolution.json", {"rows": rows, "summary": summary})
        print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
