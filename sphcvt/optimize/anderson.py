"""Lloyd's method with Anderson acceleration (a cheap baseline for large CCVTs).

Lloyd's map ``G(z)_i = R M_i / |M_i|`` (constrained centroids, Du, Gunzburger & Ju 2003) is
a fixed-point iteration with linear rate ``1 - O(h^2)``.  Anderson acceleration (type II, window
m; Walker & Ni 2011) combines the last m residuals ``f_k = G(z_k) - z_k``::

    γ = argmin ||f_k - ΔF γ||^2 + λ ||ΔF||_F^2 ||γ||^2 / m,
    z_{k+1} = proj( z_k + β f_k - (ΔZ + β ΔF) γ ),

with ``ΔZ``, ``ΔF`` the differences of successive iterates and residuals (in R^3; ``proj``
normalises to the sphere).  Safeguard: an accelerated point whose energy exceeds the current
energy by more than the rounding noise is rejected, the history is cleared and the plain Lloyd
step is taken instead (Lloyd's step never increases the energy), so the energy is monotone up
to rounding.  ``memory=0`` is plain Lloyd on the fast evaluator.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .._validate import positive_float, positive_int
from ..errors import InputError
from ..sphere.repair import Evaluator
from ._history import Recorder
from ._riemann import (Ordering, check_checkpoint_args, evaluate_from_arrays, signature,
                       triangulation_arrays)
from ._setup import check_common, prepare, project
from .checkpoint import Checkpointer, recorder_state, restore_recorder
from .result import CCVTResult, StopRule

__all__ = ["anderson_lloyd"]


def _lloyd_map(ev) -> np.ndarray:
    mom = ev.moments
    fm = np.where(mom.mass[:, None] > 0, mom.first_moment, 0.0)
    return project(fm, ev.points, mom.radius)


def anderson_lloyd(points, density=None, *, radius: float = 1.0, stop: StopRule | None = None,
                   rng=0, degree: int | None = None, progress=None,
                   callback: Callable | None = None, checkpoint=None, checkpoint_every: int = 10,
                   resume: bool = False, memory: int = 5, mixing: float = 1.0,
                   regularization: float = 1e-10, safeguard: bool = True,
                   repair: bool = True) -> CCVTResult:
    """Anderson-accelerated Lloyd iteration to a constrained CVT on the sphere.

    Parameters
    ----------
    points : int or (n, 3) array_like of float
        Starting generators on the sphere of ``radius``, or a count (Monte Carlo start drawn
        by ``density`` with ``rng``).
    density, radius, stop, rng, degree, progress, callback :
        As for :func:`sphcvt.optimize.lloyd.lloyd`.
    checkpoint, checkpoint_every, resume :
        Atomic checkpoints every ``checkpoint_every`` iterations and exact resume.
    memory : int
        Anderson window m (0: plain Lloyd).
    mixing : float
        β in (0, 1]: damping of the residual.
    regularization : float
        λ, relative Tikhonov regularisation of the least-squares problem.
    safeguard : bool
        Reject accelerated steps that raise the energy beyond the rounding noise.
    repair : bool
        Reuse the previous triangulation by edge flips.

    Returns
    -------
    CCVTResult
        ``info`` has ``accepted`` / ``rejected`` accelerated steps.
    """
    stop, degree = check_common(stop, degree, progress, callback)
    every = check_checkpoint_args(checkpoint, checkpoint_every, resume)
    memory = positive_int(memory, name="memory", minimum=0)
    mixing = positive_float(mixing, name="mixing")
    if mixing > 1:
        raise InputError(f"mixing must be in (0, 1], got {mixing}")
    regularization = float(regularization)
    if not np.isfinite(regularization) or regularization < 0:
        raise InputError(f"regularization must be >= 0, got {regularization}")
    z, rho, _, radius = prepare(points, density, radius=radius, rng=rng)
    n = len(z)
    options = {"memory": memory, "mixing": mixing, "regularization": regularization,
               "safeguard": bool(safeguard)}
    evaluator = Evaluator(rho, radius=radius, degree=degree, repair=repair)
    ck = Checkpointer(checkpoint, every, method="anderson",
                      signature=signature(n, rho, radius, degree, options))
    order = Ordering.of(z)
    z = order.inside(z)
    rec = Recorder("anderson", stop, progress=progress, callback=order.callback(callback))
    dZ: list[np.ndarray] = []
    dF: list[np.ndarray] = []
    stats = {"accepted": 0, "rejected": 0, "lloyd_steps": 0}
    if resume:
        state, arrays = ck.load()
        order = Ordering(arrays["perm"])
        rec.callback = order.callback(callback)
        z = np.array(arrays["points"], dtype=float)
        ev = evaluate_from_arrays(evaluator, z, arrays)
        dZ = [np.array(a) for a in arrays["dZ"]]
        dF = [np.array(a) for a in arrays["dF"]]
        iterations, evaluations = int(state["iterations"]), int(state["evaluations"])
        stats.update(state["stats"])
        restore_recorder(rec, state["recorder"], arrays)
        converged = bool(rec.residual) and rec.residual[-1] <= stop.tol
    else:
        ev = evaluator.evaluate(z)
        iterations, evaluations = 0, 1
        converged = rec.record(ev, iteration=0)
    gz = _lloyd_map(ev)
    f = gz - ev.points
    prev = None  # (z, f) of the previous iterate, for the differences
    if resume and "prev_z" in arrays:
        prev = (np.array(arrays["prev_z"]), np.array(arrays["prev_f"]))
    while not converged and not rec.out_of_budget(iterations=iterations,
                                                  evaluations=evaluations):
        if prev is not None and memory > 0:
            dZ.append(ev.points - prev[0])
            dF.append(f - prev[1])
            if len(dZ) > memory:
                del dZ[0], dF[0]
        if dZ:
            Fm = np.stack([a.ravel() for a in dF])  # (m, 3n)
            gram = Fm @ Fm.T
            lam = regularization * np.trace(gram) / len(dF)
            gamma = np.linalg.solve(gram + lam * np.eye(len(dF)), Fm @ f.ravel())
            step = mixing * f
            for k, g_ in enumerate(gamma):
                step = step - g_ * (dZ[k] + mixing * dF[k])
            cand = project(ev.points + step, gz, radius)
            new = evaluator.evaluate(cand, base=ev)
            evaluations += 1
            if safeguard and new.energy > ev.energy + new.energy_noise:
                stats["rejected"] += 1
                dZ.clear()
                dF.clear()
                if evaluations >= stop.max_evals:
                    break
                new = evaluator.evaluate(gz, base=ev)
                evaluations += 1
                stats["lloyd_steps"] += 1
            else:
                stats["accepted"] += 1
        else:
            new = evaluator.evaluate(gz, base=ev)
            evaluations += 1
            stats["lloyd_steps"] += 1
        prev = (ev.points, f)
        ev = new
        gz = _lloyd_map(ev)
        f = gz - ev.points
        iterations += 1
        converged = rec.record(ev, iteration=iterations)
        if ck.due(iterations):
            rstate, rarrays = recorder_state(rec)
            arrays = {"points": ev.points, "perm": order.perm, **rarrays,
                      **triangulation_arrays(ev),
                      "dZ": np.array(dZ).reshape(len(dZ), n, 3),
                      "dF": np.array(dF).reshape(len(dF), n, 3)}
            if prev is not None:
                arrays.update(prev_z=prev[0], prev_f=prev[1])
            ck.save({"iterations": iterations, "evaluations": evaluations, "stats": stats,
                     "recorder": rstate}, arrays)
    converged = converged and not rec.stopped_by_callback
    info = {"density": rho.name, "degree": degree, "memory": memory, "mixing": mixing,
            **stats, "evaluator": dict(evaluator.stats), "checkpoints": ck.saves}
    return order.finish(rec.result(ev, iterations=iterations, evaluations=evaluations,
                                   converged=converged, info=info))
