"""The frame of the line-search optimizers (L-BFGS, P-L-BFGS, PNLCG): :class:`Run` plus a
strong-Wolfe line search along the surface's retraction, its statistics, and the
preconditioner's life cycle (rebuilt every T iterations, saved in checkpoints).  Each method
keeps only its own direction update and the state that goes with it.
"""

from __future__ import annotations

import numpy as np

from .._validate import positive_float, positive_int
from ..errors import InputError
from ._run import Run
from .lloyd import lloyd_step
from .linesearch import inner, strong_wolfe
from .preconditioners import PreconditionerCache

#: how often (iterations) line-search methods look for generators stuck away from their
#: constrained centroids (:meth:`LineSearchRun.centroid_jump`), and the residual that counts
JUMP_EVERY = 10
JUMP_RESIDUAL = 1e-3
#: constrained Lloyd steps a line-search method may take after failed line searches on a
#: creased surface, so that a run that cannot make progress still ends
MAX_LLOYD_RECOVERIES = 200


__all__ = ["LineSearchRun", "check_wolfe", "check_energy_tol", "one_sided_slope"]


def one_sided_slope(surface, ev, direction: np.ndarray) -> float:
    """``φ'(0+)`` of the energy along ``surface.retract(ev.points, direction, α)``.

    The retraction's one-sided velocity (:meth:`~sphcvt.surfaces.Surface.initial_velocity`)
    against the gradient; on a creased mesh the gradient in R^3, ``2 (m_i z_i - M_i)``
    (the velocity of a generator on a crease may lie in the neighbouring face's plane, where
    the tangent gradient of its own face is not the derivative)."""
    v0 = surface.initial_velocity(ev.points, direction)
    g = ev.gradient
    if surface.creased:
        g = ev.moments.ambient_gradient
    return inner(g, v0)


def check_wolfe(c1, c2) -> tuple[float, float]:
    """Validate the Wolfe constants: ``0 < c1 < c2 < 1``."""
    c1 = positive_float(c1, name="c1")
    c2 = positive_float(c2, name="c2")
    if not c1 < c2 < 1:
        raise InputError(f"the Wolfe constants need 0 < c1 < c2 < 1, got c1={c1}, c2={c2}")
    return c1, c2


def check_energy_tol(energy_tol) -> float:
    """Validate Hager & Zhang's ε: a float in [0, 1)."""
    energy_tol = float(energy_tol)
    if not np.isfinite(energy_tol) or not 0 <= energy_tol < 1:
        raise InputError(f"energy_tol must be in [0, 1), got {energy_tol}")
    return energy_tol


class LineSearchRun(Run):
    """One run of a line-search optimizer: everything but the search direction.

    Parameters
    ----------
    name, points, density :
        As for :class:`Run`.
    c1, c2, max_linesearch, energy_tol :
        Line-search options (see :func:`sphcvt.optimize.lbfgs.lbfgs`).
    options : dict
        The method's own options, part of the checkpoint signature.
    laplacian : dict, optional
        Options of the graph-Laplacian (or exact-Hessian) preconditioner (``every``,
        ``shift``, ``solver``, ``cycles``, ``kind``); None: no preconditioner.
    counters : tuple of str
        Method-specific line-search statistics, started at 0.
    **common :
        The remaining :class:`Run` arguments (surface, radius, stop, rng, degree, progress,
        callback, checkpoint, checkpoint_every, checkpoint_seconds, resume,
        evaluator_options).
    """

    def __init__(self, name: str, points, density, *, c1, c2, max_linesearch, energy_tol,
                 options: dict, laplacian: dict | None = None,
                 counters: tuple[str, ...] = (), **common) -> None:
        self.c1, self.c2 = check_wolfe(c1, c2)
        self.max_linesearch = positive_int(max_linesearch, name="max_linesearch")
        self.energy_tol = check_energy_tol(energy_tol)
        options = dict(options, c1=self.c1, c2=self.c2, max_linesearch=self.max_linesearch,
                       energy_tol=self.energy_tol)
        pre = None
        if laplacian is not None:
            pre = PreconditionerCache(**laplacian, density=None,
                                      surface=_surface_of(common))
            options.update(update_every=pre.every, shift=pre.shift, solver=pre.solver,
                           cycles=pre.cycles)
            if pre.kind != "laplacian":
                options.update(preconditioner_kind=pre.kind)
        self.ls = {"line_searches": 0, "trial_evaluations": 0, "approximate": 0,
                   "failures": 0, "degree_raised": 0, **{k: 0 for k in counters}}
        self.pre = pre
        self._restart = False
        super().__init__(name, points, density, options=options, **common)
        if pre is not None:
            pre.density = self.rho
            pre.surface = self.surface
        if self.resumed is not None:
            state, arrays = self.resumed
            self.ls.update(state["ls"])
            if self.pre is not None:
                self.pre.restore(state["pre"], arrays, self.n)

    def running(self) -> bool:
        """As :meth:`Run.running`; also refreshes the preconditioner when it is due, and on a
        creased surface every :data:`JUMP_EVERY` iterations moves generators stuck away from
        their constrained centroids to them (:meth:`centroid_jump`; the method's own memory
        must then be dropped: :meth:`take_restart`)."""
        if not super().running():
            return False
        if (self.iterations and self.iterations % JUMP_EVERY == 0 and self.surface.creased
                and self.ls.get("jump_checked") != self.iterations):
            self.ls["jump_checked"] = self.iterations  # once per iteration count
            if self.centroid_jump():
                if not super().running():
                    return False
        if self.pre is not None:
            self.pre.refresh(self.ev, self.iterations, force=self._restart)
        return True

    def take_restart(self) -> bool:
        """Whether the iterate was moved outside a line search since the last call (a
        centroid jump or a Lloyd step): quasi-Newton pairs and conjugate directions of the
        old iterate no longer apply."""
        restart, self._restart = self._restart, False
        return restart

    def centroid_jump(self) -> bool:
        """A constrained Lloyd step (Du, Gunzburger & Ju 2003, Theorem 2.1: ``z_i <- proj(c_i)``,
        the closest point of the surface to the mass centroid) for the generators whose
        tangent gradient says "stationary" while they are far from their constrained
        centroids: residual ``r_i > JUMP_RESIDUAL`` and ``|z_i - proj(c_i)|`` more than
        ten times ``|∇_i F| / (2 m_i)``.

        On a smooth surface the two agree to first order and this never happens; on a
        triangle mesh with creases the distance from ``c_i`` to the surface can have a local
        minimum on one face while its closest point lies on the other: the generator sits at
        the local one, a stationary point that gradient steps cannot leave and that is not
        a constrained CVT.  With the cells held fixed the move lowers each moved cell's
        energy by ``m_i (|z_i - c_i|^2 - |proj(c_i) - c_i|^2)``; it is taken (one evaluation,
        one iteration) only if the new diagram's energy is lower too.  Returns whether it was
        taken."""
        ev = self.ev
        r = ev.residuals
        if not (r > JUMP_RESIDUAL).any():
            return False
        m = ev.moments.mass
        target = lloyd_step(ev)  # proj(c_i): the projection the residuals were computed from
        apart = np.linalg.norm(ev.points - target, axis=1)
        # divided by the mass first: |∇_i F|² overflows for a density times 1e200
        along = np.linalg.norm(ev.gradient / (2.0 * np.where(m > 0, m, np.inf))[:, None],
                               axis=1)
        stuck = (r > JUMP_RESIDUAL) & (apart > 10.0 * along) & (m > 0)
        if not stuck.any():
            return False
        z = ev.points.copy()
        z[stuck] = target[stuck]
        if not self._move_if_lower(z, "centroid_jump"):
            return False
        self.ls["jumped_generators"] = self.ls.get("jumped_generators", 0) + int(stuck.sum())
        return True

    def _move_if_lower(self, z: np.ndarray, kind: str) -> bool:
        """Evaluate ``z`` (one evaluation) and move there as one iteration if its energy is
        lower beyond rounding; counts ``<kind>_tries`` and ``<kind>s``."""
        if not self.budget_left():
            return False
        ev = self.ev
        new = self.evaluate(z)
        self.ls[f"{kind}_tries"] = self.ls.get(f"{kind}_tries", 0) + 1
        if not new.energy < ev.energy - ev.energy_noise:
            return False
        self.ls[f"{kind}s"] = self.ls.get(f"{kind}s", 0) + 1
        self.accept(new)
        self._restart = True
        return True

    def precondition(self, g: np.ndarray) -> np.ndarray:
        """The preconditioner applied to the tangent field ``g``."""
        return self.pre.apply(self.ev.points, g)

    def search(self, direction: np.ndarray, dphi0: float, *, alpha0: float = 1.0):
        """A strong-Wolfe line search from the current iterate; returns its result.

        Where the retraction can fold points onto a feature (a boundary or a crease:
        :attr:`~sphcvt.surfaces.Surface.has_features`) ``φ'(0)`` is recomputed from its
        one-sided velocity (:meth:`~sphcvt.surfaces.Surface.initial_velocity`): a generator
        on a feature whose direction points off its face or out of the domain moves along
        the feature or onto the neighbouring face, not along ``d``, and ``<g, d>`` would
        promise a decrease the path does not have.  On a creased mesh the velocity may lie
        in another face's plane than the one the tangent gradient was projected to, so the
        derivative is taken with the energy's gradient in R^3, ``2 (m_i z_i - M_i)``, which
        is exact for any velocity along the surface."""
        ev = self.ev
        if self.surface.has_features:
            dphi0 = one_sided_slope(self.surface, ev, direction)
        res = strong_wolfe(lambda p: self.evaluator.evaluate(p, base=ev), ev.points, direction,
                           ev.energy, dphi0, retract=self.surface.retract, alpha0=alpha0,
                           c1=self.c1, c2=self.c2,
                           noise=max(ev.energy_noise, self.energy_tol * abs(ev.energy)),
                           max_evals=min(self.max_linesearch,
                                         self.stop.max_evals - self.evaluations))
        self.evaluations += res.evaluations
        self.ls["line_searches"] += 1
        self.ls["trial_evaluations"] += res.evaluations
        if not res.ok:
            self.ls["failures"] += 1
        elif res.status == "approximate":
            self.ls["approximate"] += 1
        return res

    def recover(self) -> bool:
        """After a failed line search with no quasi-Newton memory to drop: raise an
        automatically chosen quadrature degree (the energy and gradient may disagree at this
        accuracy) and go on; else, on a creased surface, take one constrained Lloyd step
        (Du, Gunzburger & Ju 2003, Theorem 2.1: ``z_i <- proj(c_i)``, which lowers the energy
        of every cell with the cells held fixed): along a retracted line the energy is not
        smooth where a generator crosses or slides off a crease, and a line search can fail
        there far from a constrained CVT (on pyvista's nut with 1,000 sites two of four
        starts stopped at r_rms 3e-5 and 8e-5).  At most :data:`MAX_LLOYD_RECOVERIES` in a
        run; False when nothing is left to try."""
        if not self.budget_left():
            return False
        if not self.rho.is_constant and self.raise_degree():
            self.ls["degree_raised"] += 1
            if self.pre is not None:
                self.pre.refresh(self.ev, self.iterations, force=True)
            return True
        # a Lloyd step sets the restart flag: running() rebuilds the preconditioner
        return (self.surface.creased
                and self.ls.get("lloyd_step_tries", 0) < MAX_LLOYD_RECOVERIES
                and self._move_if_lower(lloyd_step(self.ev), "lloyd_step"))

    def failure_message(self) -> str:
        """The message of a run that ends on a failed line search."""
        stop = self.stop
        if not self.budget_left():   # the cap cut the line search short: as every method says
            return (f"not converged: {stop.criterion} = {stop.value(self.ev):.3e} "
                    f"(tol {stop.tol:.1e})")
        message = ("stopped: no sufficient decrease along the search direction "
                   f"({stop.criterion} = {stop.value(self.ev):.3e}, tol {stop.tol:.1e})")
        if not self.rho.is_constant:
            message += (f"; the quadrature energy and gradient disagree at this accuracy "
                        f"(degree {self.degree}): raise degree (or energy_tol)")
        return message

    def _extra_state(self) -> tuple[dict, dict]:
        state, arrays = {"ls": self.ls}, {}
        if self.pre is not None:
            pstate, parrays = self.pre.state()
            state["pre"] = pstate
            arrays.update(parrays)
        return state, arrays

    def result(self, message: str, info: dict, *, preconditioner_key: str = "preconditioner"):
        """The run's :class:`CCVTResult` (in the caller's point order)."""
        info = {**info, "line_search": dict(self.ls)}
        if self.pre is not None:
            info[preconditioner_key] = self.pre.info()
        return super().result(message, info)


def _surface_of(common: dict):
    from ..surfaces import resolve_surface

    return resolve_surface(common.get("surface"), common.get("radius", 1.0))
