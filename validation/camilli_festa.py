"""Reproduce Tests 1-6 of Camilli & Festa (2023) and cross-check on the sphere.

Writes ``data_out/camilli_festa.json`` and ``data_out/camilli_festa_*.png``.

    python3 validation/camilli_festa.py            # the full set (about 10 minutes, 2 cores)
    python3 validation/camilli_festa.py --quick    # coarse meshes, a minute
    python3 validation/camilli_festa.py --only test3,test6

dx here is the target *edge length* (Test 1 at dx = 0.004 has ~2e5 nodes, as the issue
states); the paper's Δx is the largest triangle *area*.  Every tessellation picture shows the
cells (colours), the generators' paths (black) and the final generators (red).
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
import warnings
from pathlib import Path

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sphcvt._io import atomic_path, atomic_write_json, json_default  # noqa: E402
from sphcvt.density import FunctionDensity  # noqa: E402
from sphcvt.errors import ConvergenceWarning  # noqa: E402
from sphcvt.geodesic.algorithms import gcvt, power_diagram  # noqa: E402
from sphcvt.geodesic.domains import Domain, named_domain  # noqa: E402
from sphcvt.geodesic.meshing import icosphere_mesh, rectangle_mesh  # noqa: E402
from sphcvt.geodesic.reference import developable_reference, sampled_power_masses  # noqa: E402

OUT = Path("data_out")

# Fig. 2 initial sets; the third (bottom/left) prints [-0.4,-0.6] twice, a duplicate
# generator: we read the second one as [-0.6,-0.4] (as in the other two sets)
TEST1_INITS = [
    [[0.4, 0.6], [0.6, 0.4], [0.6, -0.4], [-0.4, -0.6], [-0.6, -0.4], [-0.6, 0.4]],
    [[0.4, 0.6], [0.6, 0.4], [0.6, -0.4], [-0.6, -0.4], [-0.4, 0.6], [0.1, 0.1]],
    [[0.4, 0.6], [0.6, 0.4], [-0.4, -0.6], [-0.6, -0.4], [-0.4, 0.6], [0.1, 0.1]],
]
TEST1_PAPER_ITERATIONS = [6, 13, 10]
TEST3_INITS = [[[-0.6, -0.6], [-0.4, -0.6], [-0.4, 0.0]],
               [[-0.6, 0.6], [-0.4, 0.6], [-0.5, 0.4]]]
TEST3_EXACT = np.array([[0.5, 0.5], [-0.5, -0.5], [-0.5, 0.5]])


def gauss(cx, cy, area):
    """The paper's multivariate normal ρ = exp(-|x - c|²/2) / (2π |Ω|)."""
    return FunctionDensity(lambda p: np.exp(-((p[:, 0] - cx) ** 2 + (p[:, 1] - cy) ** 2) / 2)
                           / (2 * np.pi * area), name=f"gauss({cx},{cy})")


def save_png(fig, path) -> None:
    """``fig`` as a PNG at ``path``, written atomically (a killed run leaves the old picture,
    not half a new one), and closed."""
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)


def draw_cells(ax, domain, res, title):
    m = domain.mesh
    lab = res.solution.labels
    tl = lab[m.triangles]
    face = np.where((tl[:, 0] == tl[:, 1]) | (tl[:, 0] == tl[:, 2]), tl[:, 0], tl[:, 1])
    if m.periodic:   # draw each triangle at its unwrapped position (no seam-spanning ones)
        P = m.loc.reshape(-1, 2)
        T = np.arange(len(P)).reshape(-1, 3)
    else:
        P, T = m.points, m.triangles
    ax.tripcolor(P[:, 0], P[:, 1], T, facecolors=face % 20, cmap="tab20", vmin=0, vmax=19,
                 edgecolors="none")
    tr = res.trajectory
    for k in range(tr.shape[1]):
        path = tr[:, k]
        if m.periodic:   # do not draw jumps across the seams
            jump = np.linalg.norm(np.diff(path, axis=0), axis=1) > 0.5 * m.period.max()
            path = np.where(np.r_[False, jump][:, None], np.nan, path)
        ax.plot(path[:, 0], path[:, 1], "k.-", lw=0.6, ms=2)
    ax.plot(res.generators[:, 0], res.generators[:, 1], "o", color="red", ms=4)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=8)


def draw_surface(ax, domain, res, title):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    m = domain.mesh
    xyz = domain.embedded(m.points)
    tl = res.solution.labels[m.triangles]
    face = np.where((tl[:, 0] == tl[:, 1]) | (tl[:, 0] == tl[:, 2]), tl[:, 0], tl[:, 1])
    cols = plt.get_cmap("tab20")((face % 20) / 19.0)
    pc = Poly3DCollection(xyz[m.triangles], facecolors=cols, edgecolors="none")
    ax.add_collection3d(pc)
    e = res.embedded
    ax.scatter(e[:, 0], e[:, 1], e[:, 2], color="red", s=12, depthshade=False)
    lim = np.abs(xyz).max()
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(-lim, lim)
    ax.set_title(title, fontsize=8)


def summary(res, **extra):
    out = {"iterations": res.iterations, "converged": res.converged, "energy": res.energy,
           "nodes": res.nodes, "seconds": round(res.seconds, 3), "marches": res.marches,
           "generators": res.generators.tolist(), "masses": res.masses.tolist(),
           "algorithm": res.algorithm}
    out.update(extra)
    return out


def test1(q):
    dx = 0.02 if q else 0.004
    d = named_domain("disk", dx)
    rows, res_all = [], []
    for i, init in enumerate(TEST1_INITS):
        r = gcvt(d, np.array(init))
        res_all.append(r)
        rows.append(summary(r, init=init, paper_iterations=TEST1_PAPER_ITERATIONS[i],
                            energy_history=r.history["energy"]))
    fig, ax = plt.subplots(1, 4, figsize=(16, 4))
    for i, r in enumerate(res_all):
        draw_cells(ax[i], d, r, f"Test 1, start {i + 1}: {r.iterations} it. "
                   f"(paper {TEST1_PAPER_ITERATIONS[i]}), dx={dx}")
        ax[3].plot(np.arange(1, len(r.history['energy']) + 1), r.history["energy"], "o-",
                   label=f"start {i + 1}")
    ax[3].set_xlabel("iteration")
    ax[3].set_ylabel("K-means functional (3)")
    ax[3].legend()
    fig.tight_layout()
    save_png(fig, OUT / "camilli_festa_test1.png")
    return {"dx": dx, "nodes": d.mesh.n_nodes, "runs": rows}


def test2(q):
    out = {}
    fig, ax = plt.subplots(2, 2, figsize=(9, 9))
    for j, dx in enumerate([0.04, 0.02] if q else [0.02, 0.01]):
        d = named_domain("hole", dx)
        area = d.mass()
        for i, (name, dens) in enumerate([("uniform", None), ("gauss", gauss(0.5, 0.5, area))]):
            r = gcvt(d, np.array([[-0.6, -0.6], [-0.4, -0.6], [-0.4, 0.0]]), density=dens)
            r6 = gcvt(d, np.array([[-0.6, -0.6], [-0.4, -0.6], [-0.4, 0.0]]), density=dens,
                      tol=1e-6, max_iter=300)
            out[f"{name}_dx{dx}"] = summary(r, iterations_eps_1e6=r6.iterations,
                                            area=area)
            draw_cells(ax[i, j], d, r, f"Test 2 {name}, dx={dx}: {r.iterations} it. "
                       f"(eps=1e-6: {r6.iterations})")
    fig.tight_layout()
    save_png(fig, OUT / "camilli_festa_test2.png")
    out["paper"] = "eps = 1e-6: n = 11 (uniform); Gaussian stops at n = 13"
    return out


def matched_error(g, exact):
    return min(float(np.linalg.norm(g[list(p)] - exact, axis=1).max())
               for p in itertools.permutations(range(len(exact))))


def test3(q):
    dxs = [0.1, 0.05, 0.025] if q else [0.1, 0.05, 0.025, 0.0125, 0.00625]
    rows = []
    last = None
    for dx in dxs:
        d = named_domain("lshape", dx)
        errs = []
        for init in TEST3_INITS:
            r = gcvt(d, np.array(init), metric="chebyshev")
            errs.append(matched_error(r.generators, TEST3_EXACT))
            last = (d, r) if init is TEST3_INITS[0] else last
        rows.append({"dx": dx, "nodes": d.mesh.n_nodes, "error_init1": errs[0],
                     "error_init2": errs[1], "iterations": r.iterations})
    dx = np.array([r["dx"] for r in rows])
    e = np.array([0.5 * (r["error_init1"] + r["error_init2"]) for r in rows])
    order = float(np.polyfit(np.log(dx), np.log(e), 1)[0])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.5))
    draw_cells(ax[0], last[0], last[1], f"Test 3 Chebyshev, dx={last[0].mesh.dx}")
    ax[1].loglog(dx, [r["error_init1"] for r in rows], "o-", label="start 1")
    ax[1].loglog(dx, [r["error_init2"] for r in rows], "s-", label="start 2")
    ax[1].loglog(dx, e[0] * (dx / dx[0]), "k--", label="slope 1")
    ax[1].set_xlabel("dx (edge length)")
    ax[1].set_ylabel("max_k |mu_k - mu_k exact|")
    # the paper's order is in its Δx, a triangle area (~ dx²): order 1 in Δx would be
    # order 2 in the edge length dx plotted here; we fit in dx and say so
    ax[1].set_title(f"fitted order {order:.2f} in the edge length dx (the paper's Δx is a "
                    f"triangle area)", fontsize=8)
    ax[1].legend()
    fig.tight_layout()
    save_png(fig, OUT / "camilli_festa_test3.png")
    return {"rows": rows, "fitted_order": order,
            "order_note": "fitted in the edge length dx; the paper's Delta x is a triangle "
                          "area (~ dx^2), so its 'order Delta x' is not this number"}


def test4(q):
    out = {}
    fig = plt.figure(figsize=(15, 9))
    for i, (name, dx) in enumerate([("cylinder", 0.08 if q else 0.02),
                                    ("torus", 0.1 if q else 0.04),
                                    ("paraboloid", 0.08 if q else 0.02)]):
        d = named_domain(name, dx)
        r = gcvt(d, 6, rng=4)
        out[name] = summary(r, dx=dx, area=d.mass(), embedded=r.embedded.tolist())
        ax = fig.add_subplot(2, 3, i + 1, projection="3d")
        draw_surface(ax, d, r, f"Test 4 {name}, dx={dx}: {r.iterations} it.")
        draw_cells(fig.add_subplot(2, 3, i + 4), d, r, f"{name}: parameter domain")
    fig.tight_layout()
    save_png(fig, OUT / "camilli_festa_test4.png")
    return out


def test5(q):
    dx = 0.05 if q else 0.02
    out = {}
    fig, ax = plt.subplots(1, 2, figsize=(10, 5))
    d = named_domain("disk", dx)
    r = gcvt(d, 20, metric="manhattan", rng=5)
    out["disk_K20"] = summary(r, dx=dx)
    draw_cells(ax[0], d, r, f"Test 5 s=1, disk, K=20, dx={dx}: {r.iterations} it.")
    sq = Domain(rectangle_mesh(dx, bounds=(-1, 1, -1, 1)), name="square[-1,1]^2")
    r = gcvt(sq, 30, metric="manhattan", density=gauss(0, 0, 4.0), rng=5)
    out["square_K30_gauss"] = summary(r, dx=dx)
    draw_cells(ax[1], sq, r, f"Test 5 s=1, [-1,1]^2, Gaussian, K=30: {r.iterations} it.")
    fig.tight_layout()
    save_png(fig, OUT / "camilli_festa_test5.png")
    return out


def test6(q):
    out = {}
    cases = [([0.3, 0.25, 0.18, 0.12, 0.1, 0.05], [0.4, 0.5, 0.6], 0.025 if q else 0.01),
             ([0.3, 0.24, 0.15, 0.1, 0.08, 0.06, 0.05, 0.02], [0.4, 0.45, 0.55, 0.6],
              0.025 if q else 0.005)]
    fig, ax = plt.subplots(1, 2, figsize=(10, 5))
    for i, (caps, xs, dx) in enumerate(cases):
        d = named_domain("square", dx)
        init = np.array(list(itertools.product(xs, [0.4, 0.6])))
        r = power_diagram(d, init, caps)
        exact = sampled_power_masses(r.generators, r.weights, n=1500)
        rel = np.abs(exact - caps) / np.array(caps)
        out[f"K{len(caps)}"] = summary(r, dx=dx, capacities=caps, weights=r.weights.tolist(),
                                       exact_masses=exact.tolist(),
                                       max_rel_error_exact=float(rel.max()),
                                       max_rel_error_discrete=float(
                                           np.max(np.abs(r.masses - caps) / caps)))
        draw_cells(ax[i], d, r, f"Test 6 K={len(caps)}, dx={dx}: {r.iterations} it., "
                   f"max mass error {100 * rel.max():.2f} %")
    fig.tight_layout()
    save_png(fig, OUT / "camilli_festa_test6.png")
    return out


def developable(q):
    dx = 0.04 if q else 0.02
    d = named_domain("developable", dx)
    init = np.array([[-0.5, 0.3], [0.1, 0.6], [0.6, 0.45]])
    ref, it = developable_reference(init)
    r = gcvt(d, init, tol=1e-5, max_iter=300)
    r2 = gcvt(d, ref, tol=1e-5, max_iter=300)
    return {"dx": dx, "reference": ref.tolist(), "reference_iterations": it,
            "from_init": summary(r, max_error=float(np.abs(r.generators - ref).max())),
            "from_reference": summary(r2, max_error=float(np.abs(r2.generators - ref).max()))}


def sphere(q):
    import sphcvt
    from sphcvt.optimize import StopRule

    level = 4 if q else 5
    start = sphcvt.uniform_random(256, rng=3)
    t0 = time.perf_counter()
    cc = sphcvt.lloyd(start, stop=StopRule(tol=1e-8, max_evals=5000))
    t_cc = time.perf_counter() - t0
    d = Domain(icosphere_mesh(level), name=f"icosphere{level}")

    def angles(a, b):
        a = a / np.linalg.norm(a, axis=1)[:, None]
        return np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1, 1))

    out = {"n": 256, "mesh_level": level, "nodes": d.mesh.n_nodes, "ccvt_iterations":
           cc.iterations, "ccvt_seconds": t_cc, "ccvt_energy": cc.energy}
    # 1. the geodesic CVT iteration started at the CCVT: how far it moves
    r = gcvt(d, cc.points, centroid="geodesic", tol=1e-4, max_iter=60)
    a = angles(r.generators, cc.points)
    out["from_ccvt"] = {"iterations": r.iterations, "converged": r.converged,
                        "seconds": r.seconds, "max_angle": float(a.max()),
                        "median_angle": float(np.median(a))}
    # 2. both from the same random start
    a2 = a3 = None
    if not q:   # from the same random start (a few hundred iterations)
        r2 = gcvt(d, start, centroid="geodesic", tol=1e-4, max_iter=300)
        a2 = angles(r2.generators, cc.points)
        # the energy is rotation invariant: compare also after the best rotation (Kabsch)
        g2 = r2.generators / np.linalg.norm(r2.generators, axis=1)[:, None]
        U, _, Vt = np.linalg.svd(g2.T @ cc.points)
        Rm = U @ np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))]) @ Vt
        a3 = angles(g2 @ Rm, cc.points)
        out["same_start"] = {"iterations": r2.iterations, "converged": r2.converged,
                             "seconds": r2.seconds, "max_angle": float(a2.max()),
                             "median_angle": float(np.median(a2)),
                             "fraction_within_0.01rad": float((a2 < 0.01).mean()),
                             "after_best_rotation_median_angle": float(np.median(a3)),
                             "after_best_rotation_max_angle": float(a3.max()),
                             "best_rotation_angle": float(np.arccos(np.clip(
                                 (np.trace(Rm) - 1) / 2, -1, 1))),
                             "geodesic_energy": r2.energy,
                             "geodesic_energy_at_ccvt_fixed_point": r.energy}
    h = d.mesh.h_mean
    fig, ax = plt.subplots(figsize=(6, 4))
    bins = np.logspace(-4, 0.5, 40)
    ax.hist(a, bins=bins, alpha=0.7, label="started at the CCVT")
    if a2 is not None:
        ax.hist(a2, bins=bins, alpha=0.7, label="same random start as the CCVT")
        ax.hist(a3, bins=bins, alpha=0.5, label="same start, after the best rotation")
    ax.axvline(h, color="k", ls="--", label=f"mesh edge {h:.3f} rad")
    ax.set_xscale("log")
    ax.set_xlabel("angle between geodesic CVT and CCVT generator (rad)")
    ax.set_ylabel("generators")
    ax.set_title(f"256 points, icosphere level {level} ({d.mesh.n_nodes} nodes)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, OUT / "camilli_festa_sphere.png")
    return out


TESTS = {"test1": test1, "test2": test2, "test3": test3, "test4": test4, "test5": test5,
         "test6": test6, "developable": developable, "sphere": sphere}


def _subset(text: str) -> list[str]:
    """``--only``: known test names, else argparse's usage error (exit 2) naming the choices."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in names if t not in TESTS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown test(s) {', '.join(bad) or repr(text)}; "
                                         f"choose from {', '.join(TESTS)}")
    return names


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse meshes")
    ap.add_argument("--only", default=",".join(TESTS), type=_subset, metavar="T1,T2,...",
                    help=f"comma-separated subset of {', '.join(TESTS)}")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    path = OUT / "camilli_festa.json"
    results = json.loads(path.read_text()) if path.exists() else {}
    for name in args.only:
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            results[name] = TESTS[name](args.quick)
        results[name]["wall_seconds"] = round(time.perf_counter() - t0, 2)
        results[name]["quick"] = args.quick
        print(name, json.dumps(results[name], default=json_default)[:600], flush=True)
        atomic_write_json(path, results)


if __name__ == "__main__":
    main()
