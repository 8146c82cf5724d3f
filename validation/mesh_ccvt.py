"""A 10^4-site CCVT on a surface mesh no one here made, and on a generated genus-2 surface.

* ``nut.ply`` -- the hex-nut test mesh that pyvista ships inside its wheel (no network): a
  closed genus-1 surface with sharp creases, 1046 triangles (far fewer than the sites, so
  every triangle is cut into many pieces);
* a genus-2 surface generated here: the level set ``g(x, y)^2 + z^2 = 0.01`` of the
  lemniscate ``g = (x^2 + y^2)^2 - x^2 + y^2`` (a tube around a figure eight), triangulated by
  pyvista's marching cubes.

Each gets a CVT of ``--n`` sites (default 10^4) by the ``auto`` method (multilevel cascade
with P-L-BFGS), a picture (``mesh_ccvt_<name>.png``) and a summary in ``mesh_ccvt.json``
(energy against the Monte Carlo start, residuals, evaluations, time, cells of several
components).

Run: ``PYTHONPATH=. nice python3 validation/mesh_ccvt.py [--n 10000]``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import sphcvt
from sphcvt.optimize import StopRule

OUT = Path(__file__).resolve().parent.parent / "data_out"


def nut() -> sphcvt.TriangleMesh:
    import pyvista as pv

    return sphcvt.TriangleMesh.read(os.path.join(os.path.dirname(pv.examples.__file__),
                                                 "nut.ply"))


def genus_two(cells: int = 160) -> sphcvt.TriangleMesh:
    """The tube around a figure eight, by marching cubes on a ``cells``-wide grid."""
    import pyvista as pv

    lo = np.array([-1.25, -0.65, -0.25])
    hi = -lo
    dims = (np.array([1.0, 0.52, 0.2]) * cells).astype(int) + 1
    grid = pv.ImageData(dimensions=dims, spacing=(hi - lo) / (dims - 1), origin=lo)
    x, y, z = grid.points.T
    g = (x * x + y * y) ** 2 - x * x + y * y
    grid.point_data["f"] = g * g + z * z
    surf = grid.contour([0.01], scalars="f").triangulate().clean()
    V = np.asarray(surf.points, dtype=float)
    T = surf.faces.reshape(-1, 4)[:, 1:]
    # marching cubes can leave slivers of zero area: drop them, merge what they joined
    from sphcvt.surfaces.mesh import merge_vertices

    e1 = V[T[:, 1]] - V[T[:, 0]]
    e2 = V[T[:, 2]] - V[T[:, 0]]
    area = np.linalg.norm(np.cross(e1, e2), axis=1)
    T = T[area > 1e-9 * area.mean()]
    V, T = merge_vertices(V, T, rel=1e-7)
    return sphcvt.TriangleMesh(V, T, name="genus-2 tube")


def run(mesh: sphcvt.TriangleMesh, n: int, seed: int = 1, *, tol: float = 1e-5,
        max_evals: int = 4000, save: Path | None = None) -> tuple[dict, object]:
    rng = np.random.default_rng(seed)
    mc = mesh.sample(n, None, rng)
    e_mc = mesh.evaluate(mc).energy
    t0 = time.perf_counter()
    res = sphcvt.optimize.run("auto", n, None, surface=mesh,
                              stop=StopRule(tol=tol, max_evals=max_evals), rng=seed)
    sec = time.perf_counter() - t0
    if save is not None:  # the generators, to draw the picture again without the run
        from sphcvt._io import atomic_path

        with atomic_path(save, suffix=".npy") as tmp:
            np.save(tmp, res.points)
    d = mesh.tessellate(res.points)
    row = {"mesh": mesh.name, "triangles": int(len(mesh.triangles)),
           "euler_characteristic": mesh.euler_characteristic, "genus": (2 - mesh.euler_characteristic) // 2,
           "area": mesh.area, "n": n, "energy_monte_carlo": e_mc, "energy_ccvt": res.energy,
           "ratio": res.energy / e_mc, "r_rms": res.r_rms, "r_max": res.r_max,
           "converged": res.converged, "evaluations": res.evaluations,
           "iterations": res.iterations, "seconds": sec, "tol": tol, "pieces": int(d.n_pieces),
           "area_rel_error": abs(d.areas.sum() / mesh.area - 1),
           "multi_component_cells": int((d.components > 1).sum())}
    print(row, flush=True)
    return row, d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--only", nargs="+", choices=["nut", "genus2"], default=["nut", "genus2"],
                    help="which meshes (rows of the other one already in the JSON are kept)")
    ap.add_argument("--tol", type=float, default=1e-5, help="r_rms stopping tolerance")
    ap.add_argument("--max-evals", type=int, default=4000)
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    from sphcvt._io import atomic_write_json
    from sphcvt.plot.surface import render_surface

    import json

    path = OUT / "mesh_ccvt.json"
    old = json.loads(path.read_text()) if path.exists() else []
    rows = []
    for name, make, view, zoom in (("nut", nut, (-35.0, 55.0), 1.25),
                                   ("genus2", genus_two, (-70.0, 50.0), 1.15)):
        if name not in args.only:
            rows += [r for r in old if r.get("name") == name]
            continue
        mesh = make()
        row, d = run(mesh, args.n, tol=args.tol, max_evals=args.max_evals,
                     save=OUT / f"mesh_ccvt_{name}.npy")
        row["name"] = name
        render_surface(d, path=OUT / f"mesh_ccvt_{name}.png", window_size=(1400, 1000),
                       view=view, zoom=zoom, show_generators=False, edge_width=0.6,
                       title=f"{mesh.name}: {args.n} sites, E/E_MC = {row['ratio']:.3f}")
        rows.append(row)
        atomic_write_json(path, rows + [r for r in old if r.get("name") not in args.only])
    atomic_write_json(path, rows)


if __name__ == "__main__":
    main()
