"""Newton's method with the exact Hessian and a line search (Liu et al. 2009, §4.1, Table I).

Every iteration builds the exact Hessian of the energy at the current generators
(:meth:`sphcvt.surfaces.Surface.energy_hessian`: Iri / Asami's blocks), makes it positive
definite by a modified Cholesky factorisation (Nocedal & Wright's Algorithm 3.3: the smallest
shift ``τ D`` of ``0, τ_0, 10 τ_0, ...`` that factors, ``D = diag(2 m_i)``; on a closed surface
the search starts at ``τ_0``, see :class:`~sphcvt.optimize.preconditioners.HessianPreconditioner`),
solves for the direction ``d = -(H + τ D)^{-1} g`` and takes a strong-Wolfe line search along
the surface's retraction from the full step ``α = 1``.  Near a stable CVT the factorisation is
exact (τ = 0 on a polygon or an interval) and the step is accepted: convergence is quadratic.
On the sphere the rotations make H singular at every CVT; there the shift falls by 10 per
step while ``H + τ D`` stays definite (to ``1e-8 τ_0``), and since the gradient is orthogonal
to the rotations the step tends to Newton's on their complement: superlinear (5 iterations
from r_rms 1e-3 to 1e-10 at 50 generators, where a shift held at ``τ_0`` took 118).

It is P-L-BFGS with no secant pairs and the Hessian rebuilt every iteration
(``plbfgs(memory=0, update_every=1, preconditioner="hessian")``), registered under its own name.
"""

from __future__ import annotations

from typing import Callable

from ..errors import InputError
from .checkpoint import DEFAULT_CHECKPOINT_SECONDS
from .lbfgs import _quasi_newton
from .result import CCVTResult, StopRule

__all__ = ["newton"]


def newton(points, density=None, *, surface=None, radius: float = 1.0,
           stop: StopRule | None = None, rng=0, degree: int | None = None, progress=None,
           callback: Callable | None = None, checkpoint=None, checkpoint_every: int = 10,
           checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS,
           resume: bool = False, shift: float = 1.0, c1: float = 1e-4, c2: float = 0.9,
           max_linesearch: int = 20, energy_tol: float = 0.0, repair: bool = True
           ) -> CCVTResult:
    """Newton's method with the exact Hessian (modified Cholesky) and a line search.

    Parameters
    ----------
    points, density, surface, radius, stop, rng, degree, progress, callback, checkpoint,
    checkpoint_every, checkpoint_seconds, resume, c1, c2, max_linesearch, energy_tol, repair :
        As for :func:`sphcvt.optimize.lbfgs.lbfgs`.
    shift : float
        Relative first shift ``τ_0 = shift × mean cell area / L^2`` of the modified Cholesky
        factorisation (after ``τ = 0`` on surfaces with a boundary).

    Returns
    -------
    CCVTResult
        ``info["preconditioner"]`` has the number of Hessian builds, the last shift ``tau``
        and the seconds spent on them.

    Notes
    -----
    The surface must have an exact Hessian (the sphere, polygons, intervals); an exact sparse
    factorisation per iteration limits it to about 10^5 generators.
    """
    from ..surfaces import resolve_surface

    where = resolve_surface(surface, radius)
    if not where.has_hessian:   # said in the method's terms, before any work
        raise InputError(f"method 'newton' needs the exact Hessian of the energy, which "
                         f"{getattr(where, 'noun', where.name)} has not (the sphere, polygons "
                         "and intervals have it); use 'plbfgs' (the graph-Laplacian "
                         "preconditioner) or 'lbfgs'")
    return _quasi_newton("newton", points, density, surface=surface, radius=radius, stop=stop,
                         rng=rng, degree=degree, progress=progress, callback=callback,
                         checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                         checkpoint_seconds=checkpoint_seconds, resume=resume, memory=0,
                         h0="hessian", update_every=1, shift=shift, solver=None, cycles=1,
                         c1=c1, c2=c2, max_linesearch=max_linesearch, repair=repair,
                         energy_tol=energy_tol)
