"""Lloyd's method for constrained CVTs (Du, Gunzburger & Ju 2003, Algorithm 2), on any surface.

Each iteration evaluates the Voronoi diagram of the generators on the surface with the
surface's evaluator (on the sphere: the flip-repaired Delaunay triangulation; closed-form
moments for a constant density, triangle quadrature of selectable degree otherwise) and moves
every generator to the constrained centroid of its cell, ``z_i <- proj(M_i / m_i)`` (on the
sphere ``R M_i / |M_i|``).  With exact moments the energy decreases monotonically (the paper's
(3.1)).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ._run import Run
from .checkpoint import DEFAULT_CHECKPOINT_SECONDS
from .result import CCVTResult, StopRule

__all__ = ["lloyd", "lloyd_step"]


def lloyd_step(evaluation) -> np.ndarray:
    """The Lloyd map of an evaluated generator set: the constrained centroids, ``(n, dim)``.

    Cells of zero mass (ρ = 0 on the whole cell) or zero first moment keep their generator.

    Parameters
    ----------
    evaluation : Evaluation
        Diagram and moments of the current generators.
    """
    return evaluation.constrained_centroids


def lloyd(points, density=None, *, surface=None, radius: float = 1.0,
          stop: StopRule | None = None, rng=0, degree: int | None = None, progress=None,
          callback: Callable | None = None, checkpoint=None, checkpoint_every: int = 10,
          checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS,
          resume: bool = False) -> CCVTResult:
    """Lloyd's iteration (Algorithm 2) to a constrained CVT.

    Parameters
    ----------
    points : int or (n, dim) array_like of float
        Starting generators on the surface, or a count n: then a Monte Carlo set drawn by
        ``density`` with ``rng`` is the start.
    density : None, float, str, callable or Density, optional
        ρ; ``None`` means ρ = 1 (exact closed-form moments).
    surface : Surface, optional
        The surface (default ``Sphere(radius)``).
    radius : float, optional
        Sphere radius R (shorthand for ``surface=Sphere(radius)``; lengths in its unit,
        energies in unit^4 times density units).
    stop : StopRule, optional
        Tolerance, criterion and caps (default ``StopRule()``).  Every iteration costs one
        Voronoi evaluation; the starting set is evaluation 1.
    rng : numpy.random.Generator, int or None
        Random generator or seed, used only to draw a Monte Carlo start.
    degree : int, optional
        Quadrature degree of the moments for a non-constant density (default: chosen from the
        density and ``stop.tol``).
    progress : tqdm-like, optional
        Advanced once per evaluation.
    callback : callable, optional
        ``callback(iteration, evaluation)``; returning True stops the iteration.
    checkpoint, checkpoint_every, checkpoint_seconds, resume :
        Checkpoints (every ``checkpoint_every`` iterations, every ``checkpoint_seconds`` and on
        Ctrl-C) and exact resume, as for every optimizer.

    Returns
    -------
    CCVTResult
        ``info`` holds ``max_energy_increase``: the largest relative energy increase between two
        iterations (0 for exact moments, up to rounding; quadrature moments may show tiny ones).
    """
    run = Run("lloyd", points, density, surface=surface, radius=radius, stop=stop, rng=rng,
              degree=degree, progress=progress, callback=callback, checkpoint=checkpoint,
              checkpoint_every=checkpoint_every, checkpoint_seconds=checkpoint_seconds,
              resume=resume)
    worst = 0.0 if run.resumed is None else float(run.resumed[0].get("max_energy_increase", 0))
    with run.guard():
        while run.running():
            previous = run.ev.energy
            new = run.evaluate(lloyd_step(run.ev))
            if previous > 0:
                worst = max(worst, (new.energy - previous) / previous)
            run.accept(new)
            run.commit({"max_energy_increase": worst})
    return run.result("", {"max_energy_increase": float(worst)})
