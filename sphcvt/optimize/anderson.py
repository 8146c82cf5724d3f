"""Lloyd's method with Anderson acceleration (a cheap baseline for large CCVTs), on any surface.

Lloyd's map ``G(z)_i = proj(M_i / m_i)`` (constrained centroids, Du, Gunzburger & Ju 2003) is
a fixed-point iteration with linear rate ``1 - O(h^2)``.  Anderson acceleration (type II, window
m; Walker & Ni 2011) combines the last m residuals ``f_k = G(z_k) - z_k``::

    γ = argmin ||f_k - ΔF γ||^2 + λ ||ΔF||_F^2 ||γ||^2 / m,
    z_{k+1} = proj( z_k + β f_k - (ΔZ + β ΔF) γ ),

with ``ΔZ``, ``ΔF`` the differences of successive iterates and residuals (in the ambient
coordinates; ``proj`` is the surface's projection, normalisation on the sphere).  Safeguard: an accelerated point whose energy exceeds the current
energy by more than the rounding noise is rejected, the history is cleared and the plain Lloyd
step is taken instead (Lloyd's step never increases the energy), so the energy is monotone up
to rounding.  ``memory=0`` is plain Lloyd on the fast evaluator.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .._validate import as_flag, positive_float, positive_int
from ..errors import InputError
from ._run import Run
from .checkpoint import DEFAULT_CHECKPOINT_SECONDS
from .lbfgs import _repair_option
from .result import CCVTResult, StopRule

__all__ = ["anderson_lloyd"]


def anderson_lloyd(points, density=None, *, surface=None, radius: float = 1.0,
                   stop: StopRule | None = None, rng=0, degree: int | None = None,
                   progress=None, callback: Callable | None = None, checkpoint=None,
                   checkpoint_every: int = 10,
                   checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS,
                   resume: bool = False, memory: int = 5, mixing: float = 1.0,
                   regularization: float = 1e-10, safeguard: bool = True,
                   repair: bool = True) -> CCVTResult:
    """Anderson-accelerated Lloyd iteration to a constrained CVT.

    Parameters
    ----------
    points : int or (n, dim) array_like of float
        Starting generators on the surface, or a count (Monte Carlo start drawn by
        ``density`` with ``rng``).
    density, surface, radius, stop, rng, degree, progress, callback :
        As for :func:`sphcvt.optimize.lloyd.lloyd`.
    checkpoint, checkpoint_every, checkpoint_seconds, resume :
        Atomic checkpoints (by iteration count, wall-clock time and on Ctrl-C) and exact
        resume.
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
    memory = positive_int(memory, name="memory", minimum=0)
    mixing = positive_float(mixing, name="mixing")
    if mixing > 1:
        raise InputError(f"mixing must be in (0, 1], got {mixing}")
    regularization = float(regularization)
    if not np.isfinite(regularization) or regularization < 0:
        raise InputError(f"regularization must be >= 0, got {regularization}")
    safeguard = as_flag(safeguard, name="safeguard")
    common = dict(surface=surface, radius=radius)
    run = Run("anderson", points, density, **common, stop=stop, rng=rng, degree=degree,
              progress=progress, callback=callback, checkpoint=checkpoint,
              checkpoint_every=checkpoint_every, checkpoint_seconds=checkpoint_seconds,
              resume=resume, evaluator_options=_repair_option(common, repair),
              options={"memory": memory, "mixing": mixing, "regularization": regularization,
                       "safeguard": safeguard})
    project = run.surface.project
    dZ: list[np.ndarray] = []
    dF: list[np.ndarray] = []
    stats = {"accepted": 0, "rejected": 0, "lloyd_steps": 0}
    prev = None  # (z, f) of the previous iterate, for the differences
    if run.resumed is not None:
        state, arrays = run.resumed
        dZ = [np.array(a) for a in arrays.get("dZ", ())]
        dF = [np.array(a) for a in arrays.get("dF", ())]
        stats.update(state.get("stats", {}))
        if "prev_z" in arrays:
            prev = (np.array(arrays["prev_z"]), np.array(arrays["prev_f"]))
    ev = run.ev
    gz = ev.constrained_centroids
    f = gz - ev.points
    with run.guard():
        while run.running():
            if prev is not None and memory > 0:
                dZ.append(ev.points - prev[0])
                dF.append(f - prev[1])
                if len(dZ) > memory:
                    del dZ[0], dF[0]
            if dZ:
                Fm = np.stack([a.ravel() for a in dF])  # (m, dim n)
                gram = Fm @ Fm.T
                lam = regularization * np.trace(gram) / len(dF)
                gamma = np.linalg.solve(gram + lam * np.eye(len(dF)), Fm @ f.ravel())
                step = mixing * f
                for k, g_ in enumerate(gamma):
                    step = step - g_ * (dZ[k] + mixing * dF[k])
                cand = project(ev.points + step)
                bad = ~np.isfinite(cand).all(axis=1)
                cand[bad] = gz[bad]
                new = run.evaluate(cand)
                if safeguard and new.energy > ev.energy + new.energy_noise:
                    stats["rejected"] += 1
                    dZ.clear()
                    dF.clear()
                    if not run.budget_left():
                        break
                    new = run.evaluate(gz)
                    stats["lloyd_steps"] += 1
                else:
                    stats["accepted"] += 1
            else:
                new = run.evaluate(gz)
                stats["lloyd_steps"] += 1
            prev = (ev.points, f)
            ev = new
            gz = ev.constrained_centroids
            f = gz - ev.points
            run.accept(ev)
            run.commit({"stats": dict(stats)},
                       {"dZ": dZ, "dF": dF, "prev_z": prev[0], "prev_f": prev[1]})
    return run.result("", {"memory": memory, "mixing": mixing, **stats})
