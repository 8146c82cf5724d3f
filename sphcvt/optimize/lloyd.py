"""Lloyd's method for constrained CVTs on the sphere (Du, Gunzburger & Ju 2003, Algorithm 2).

Each iteration builds the exact spherical Voronoi diagram of the generators (convex hull), the
cell moments (closed forms for a constant density, triangle quadrature of selectable degree
otherwise) and moves every generator to the constrained centroid of its cell,
``z_i <- R M_i / |M_i|`` with ``M_i = ∫_{V_i} ρ x dA``.  With exact moments the energy
decreases monotonically (the paper's (3.1)).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..sphere.energy import evaluate
from ._history import Recorder
from ._setup import check_common, prepare, project
from .result import CCVTResult, StopRule

__all__ = ["lloyd", "lloyd_step"]


def lloyd_step(evaluation) -> np.ndarray:
    """The Lloyd map of an evaluated generator set: constrained centroids, ``(n, 3)``.

    Cells of zero mass (ρ = 0 on the whole cell) or zero first moment keep their generator.

    Parameters
    ----------
    evaluation : sphcvt.sphere.energy.Evaluation
        Diagram and moments of the current generators.
    """
    mom = evaluation.moments
    z = evaluation.points
    fm = np.where(mom.mass[:, None] > 0, mom.first_moment, 0.0)
    return project(fm, z, mom.radius)


def lloyd(points, density=None, *, radius: float = 1.0, stop: StopRule | None = None, rng=0,
          degree: int | None = None, progress=None, callback: Callable | None = None
          ) -> CCVTResult:
    """Lloyd's iteration (Algorithm 2) to a constrained CVT on the sphere.

    Parameters
    ----------
    points : int or (n, 3) array_like of float
        Starting generators on the sphere of ``radius``, or a count ``n >= 4``: then a Monte
        Carlo set drawn by ``density`` with ``rng`` is the start.
    density : None, float, str, callable or Density, optional
        ρ; ``None`` means ρ = 1 (exact closed-form moments).
    radius : float, optional
        Sphere radius R (lengths in its unit; energies in unit^4 times density units).
    stop : StopRule, optional
        Tolerance, criterion and caps (default ``StopRule()``).  Every iteration costs one
        Voronoi evaluation; the starting set is evaluation 1.
    rng : numpy.random.Generator or int, optional
        Random generator or seed, used only to draw a Monte Carlo start.
    degree : int, optional
        Quadrature degree of the moments for a non-constant density (default 4).
    progress : tqdm-like, optional
        Advanced once per evaluation.
    callback : callable, optional
        ``callback(iteration, evaluation)``; returning True stops the iteration.

    Returns
    -------
    CCVTResult
        ``info`` holds ``max_energy_increase``: the largest relative energy increase between two
        iterations (0 for exact moments, up to rounding; quadrature moments may show tiny ones).
    """
    stop, degree = check_common(stop, degree, progress, callback)
    z, rho, rng, radius = prepare(points, density, radius=radius, rng=rng)
    rec = Recorder("lloyd", stop, progress=progress, callback=callback)
    ev = evaluate(z, rho, radius=radius, degree=degree)
    evaluations, iterations = 1, 0
    converged = rec.record(ev, iteration=0)
    worst_increase = 0.0
    while not converged and not rec.out_of_budget(iterations=iterations,
                                                  evaluations=evaluations):
        z = lloyd_step(ev)
        previous = ev.energy
        ev = evaluate(z, rho, radius=radius, degree=degree)
        evaluations += 1
        iterations += 1
        if previous > 0:
            worst_increase = max(worst_increase, (ev.energy - previous) / previous)
        converged = rec.record(ev, iteration=iterations)
    converged = converged and not rec.stopped_by_callback
    return rec.result(ev, iterations=iterations, evaluations=evaluations, converged=converged,
                      info={"max_energy_increase": float(worst_increase),
                            "density": rho.name, "degree": degree})
