"""How well do the preconditioners match the CVT Hessian on the sphere?  (dense, small N)

At a converged constant-density CCVT (P-L-BFGS to r_rms <= 1e-11) the Hessian H of the energy
on the tangent space of (S^2)^n is assembled column by column from central differences of the
tangent gradient (the exact Iri/Asami Hessian carried to the sphere, to O(ε^2)).  For each
preconditioner M the generalized eigenvalues of (H, M) are computed densely, the three zero
modes (rigid rotations of the sphere) left out, and the condition number
κ = λ_max / λ_min reported:

* ``lloyd``: M = 2 diag(m_i) (Lloyd's method is gradient descent in this metric; its linear rate
  is 1 - λ_min);
* ``laplacian(σ)``: Hateley, Wei & Chen's graph Laplacian (eq. 8) on each Cartesian component,
  shifted by σ diag(A) (σ = shift × mean cell area), restricted to the tangent space;
* ``springs(γ)``: an anisotropic "spring network" ``Σ_ij w_ij ((1-γ) e e^T + γ I)`` on the
  Delaunay edges (w_ij the kite mass, e the edge direction).  For a regular hexagonal cell the
  Hessian's off-diagonal block is ``-(d L / 2) e e^T + (L^3 / 6d) τ τ^T``: longitudinal, with a
  small *positive* transverse part, whereas the graph Laplacian is isotropic (γ = 1).

Writes ``data_out/hessian_conditioning.json``.  Usage:
``nice python validation/hessian_conditioning.py [--sizes 642 2562]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sl

ROOT = Path(__file__).resolve().parents[1]


def tangent_basis(z: np.ndarray) -> np.ndarray:
    """(3n, 2n) orthonormal basis of the tangent space at the unit vectors z."""
    n = len(z)
    ref = np.array([0.3, 0.5, 0.8])
    a = np.cross(z, ref)
    a /= np.linalg.norm(a, axis=1)[:, None]
    b = np.cross(z, a)
    B = np.zeros((3 * n, 2 * n))
    for i in range(3):
        B[i::3, 0::2] = np.diag(a[:, i])
        B[i::3, 1::2] = np.diag(b[:, i])
    return B


def hessian(z: np.ndarray, B: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    from sphcvt.sphere.repair import Evaluator

    ev = Evaluator(None)
    base = ev(z)
    n = len(z)
    H = np.zeros((B.shape[1], B.shape[1]))
    for j in range(B.shape[1]):
        v = B[:, j].reshape(n, 3)
        zp = z + eps * v
        zp /= np.linalg.norm(zp, axis=1)[:, None]
        zm = z - eps * v
        zm /= np.linalg.norm(zm, axis=1)[:, None]
        g = ev(zp, base=base).gradient - ev(zm, base=base).gradient
        H[:, j] = B.T @ g.ravel() / (2 * eps)
    return 0.5 * (H + H.T), base


def kappa(H: np.ndarray, M: np.ndarray) -> dict:
    w = sl.eigh(H, M, eigvals_only=True)
    w = np.sort(w)[3:]  # drop the three rotations
    return {"lambda_min": float(w[0]), "lambda_max": float(w[-1]),
            "kappa": float(w[-1] / w[0])}


def analyse(n: int) -> dict:
    from sphcvt.optimize import StopRule, run
    from sphcvt.optimize.preconditioners import graph_laplacian

    res = run("plbfgs", n, None, stop=StopRule(tol=1e-11, max_evals=5000), rng=1)
    z = res.points
    B = tangent_basis(z)
    t = time.perf_counter()
    H, ev = hessian(z, B)
    out = {"n": n, "r_rms": res.r_rms, "hessian_seconds": time.perf_counter() - t}
    m = ev.moments.mass
    out["lloyd"] = kappa(H, np.diag(np.repeat(2 * m, 2)))
    A = graph_laplacian(ev.edges, ev.kite_mass, n).toarray()
    for shift in (0.1, 1.0, 10.0):
        As = A + shift * np.mean(ev.areas) * np.diag(np.diag(A))
        out[f"laplacian({shift})"] = kappa(H, B.T @ np.kron(As, np.eye(3)) @ B)
    E = ev.edges
    e = z[E[:, 1]] - z[E[:, 0]]
    e /= np.linalg.norm(e, axis=1)[:, None]
    for gamma in (0.05, 0.2, 1.0):
        K = np.zeros((3 * n, 3 * n))
        blocks = ev.kite_mass[:, None, None] * ((1 - gamma) * e[:, :, None] * e[:, None, :]
                                                + gamma * np.eye(3)[None])
        for (i, j), blk in zip(E, blocks):
            K[3 * i:3 * i + 3, 3 * i:3 * i + 3] += blk
            K[3 * j:3 * j + 3, 3 * j:3 * j + 3] += blk
            K[3 * i:3 * i + 3, 3 * j:3 * j + 3] -= blk
            K[3 * j:3 * j + 3, 3 * i:3 * i + 3] -= blk
        Kt = B.T @ K @ B + np.mean(ev.areas) * np.diag(np.repeat(2 * m, 2))
        out[f"springs({gamma})"] = kappa(H, Kt)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[642, 2562])
    ap.add_argument("--out", default=str(ROOT / "data_out" / "hessian_conditioning.json"))
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from sphcvt._io import atomic_write_json

    rows = []
    for n in args.sizes:
        r = analyse(n)
        rows.append(r)
        print(json.dumps({k: (v["kappa"] if isinstance(v, dict) else v) for k, v in r.items()}))
        atomic_write_json(args.out, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
