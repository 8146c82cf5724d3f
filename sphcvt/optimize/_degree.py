"""The quadrature degree of a non-constant density's moments, chosen from the tolerance.

With a quadrature rule the moments carry an error that does not vanish as the generators
converge: the computed constrained centroids ``c_i`` are off by some ``δ_i``, and so is the
gradient ``2 m_i (z_i - c_i)``, while the energy's error is not the integral of that gradient's
error.  A run to ``r_rms <= tol`` therefore needs ``rms_i |δ_i| / sqrt(A_i)`` near or below
``tol`` -- otherwise its result is a CVT of the quadrature, not of the density, and its line
searches meet an energy and a gradient that disagree.

:func:`choose_degree` measures that error on the starting generators: it evaluates them with
rules of rising degree and takes the first degree whose centroids agree with the next rule's
to ``10 tol`` in the residual's units.  The factor 10 is what the start's irregular cells cost:
for ``exp3pole`` with 256 generators (the largest cells, in the low-density hemisphere,
dominate) the rms error of degree d against degree 20 was, on a Monte Carlo start and at the
converged CVT, 2.1e-3 / 3.3e-4 (d = 4), 7.1e-5 / 8.2e-6 (8), 6.2e-6 / 5.9e-8 (12): the start
overestimates the final error by 10x-100x.  Should a line search still fail because the
energy and gradient disagree, the optimizers raise the degree by two and go on
(:meth:`Run.raise_degree`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["choose_degree", "DEGREE_LADDER"]

#: degrees tried, in order (3-4: Dunavant's 6 points, 5: Radon's 7, then product rules)
DEGREE_LADDER = (4, 6, 8, 10, 12, 14, 16, 20)

#: the centroid disagreement accepted on the start, relative to the tolerance
SAFETY = 10.0


def _disagreement(a, b) -> float:
    d = a.constrained_centroids - b.constrained_centroids
    r = np.sqrt(np.einsum("ij,ij->i", d, d) / np.where(a.areas > 0, a.areas, np.inf))
    return float(np.sqrt(np.mean(r * r)))


def choose_degree(surface, density, points: np.ndarray, *, tol: float,
                  evaluator_options: dict | None = None):
    """The lowest degree of :data:`DEGREE_LADDER` accurate enough for ``tol``.

    Parameters
    ----------
    surface : Surface
        The surface.
    density : Density
        A non-constant density.
    points : (n, dim) float
        The starting generators.
    tol : float
        The run's tolerance on the residual (``r_rms`` or ``r_max``).
    evaluator_options : dict, optional
        Passed to the surface's evaluator.

    Returns
    -------
    degree : int
    evaluation : Evaluation
        The evaluation of ``points`` at that degree (the run's first).
    probes : int
        Evaluations spent beyond that one.
    """
    opts = dict(evaluator_options or {})
    target = SAFETY * max(float(tol), 1e-12)
    prev_deg = DEGREE_LADDER[0]
    prev = surface.evaluator(density, degree=prev_deg, **opts).evaluate(points)
    probes = 0
    for deg in DEGREE_LADDER[1:]:
        cur = surface.evaluator(density, degree=deg, **opts).evaluate(points, base=prev)
        probes += 1
        if _disagreement(prev, cur) <= target:
            return prev_deg, prev, probes
        prev_deg, prev = deg, cur
    return prev_deg, prev, probes - 1
