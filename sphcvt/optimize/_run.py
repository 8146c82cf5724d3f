"""The one frame every optimizer runs in.

:class:`Run` does everything but the method's own update: it validates the common arguments,
resolves the surface (``surface=``, or ``radius=`` for a sphere), draws or validates the start,
chooses the quadrature degree, builds the surface's evaluator, puts the generators in a
spatially coherent order, records histories and the stopping test, writes checkpoints (by
iteration count and by wall-clock time) and resumes from them exactly, turns Ctrl-C into a last
checkpoint and :class:`sphcvt.errors.Interrupted`, and builds the :class:`CCVTResult` in the
caller's order.  A method's loop is::

    run = Run("name", points, density, **common, options={...})
    with run.guard():
        while run.running():
            new = run.evaluate(step(run.ev))    # one evaluation
            run.accept(new)                      # record, test the tolerance
            run.commit(state, arrays)            # checkpoint when due
    return run.result(message, info)
"""

from __future__ import annotations

import contextlib
import numbers
from typing import Callable

import numpy as np

from .._validate import as_generator, check_memory, positive_int
from ..density import as_density
from ..errors import InputError, Interrupted, caused_by_interrupt
from ..surfaces import Sphere, resolve_surface
from ..tessellation.ordering import spatial_order
from ._degree import choose_degree
from ._history import Recorder
from .checkpoint import (DEFAULT_CHECKPOINT_SECONDS, Checkpointer, check_checkpoint_args,
                         check_seed, restoring, seed_of,
                         recorder_state, restore_recorder)
from .result import CCVTResult, StopRule

__all__ = ["Run", "Ordering", "start_points", "check_common", "signature",
           "check_generator_count", "GENERATOR_BYTES"]

#: the least memory an optimizer run takes per generator (bytes): its tessellation,
#: evaluation and update arrays (measured peaks: 1.5 kB for Lloyd, 1.9 kB for P-L-BFGS at
#: 200,000 generators on the sphere; this bound refuses only what cannot fit)
GENERATOR_BYTES = 512


def json_copy(obj):
    """A deep copy of plain JSON-like data (dicts, lists, numbers, strings)."""
    if isinstance(obj, dict):
        return {k: json_copy(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [json_copy(v) for v in obj]
    return obj


def check_common(stop: StopRule | None, degree, progress, callback: Callable | None
                 ) -> tuple[StopRule, int | None]:
    """Validate ``stop``, ``degree``, ``progress``, ``callback``; return ``(stop, degree)``."""
    from ..tessellation.triangle_rules import MAX_DEGREE

    if stop is None:
        stop = StopRule()
    if not isinstance(stop, StopRule):
        raise TypeError(f"stop must be a StopRule, got {type(stop).__name__}")
    if degree is not None:
        degree = positive_int(degree, name="degree")
        if degree > MAX_DEGREE:
            raise InputError(f"degree must be <= {MAX_DEGREE}, got {degree}")
    if progress is not None and not (hasattr(progress, "update")
                                     and hasattr(progress, "set_postfix_str")):
        raise TypeError("progress must have update() and set_postfix_str() (e.g. a tqdm bar)")
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable, got {type(callback).__name__}")
    return stop, degree


def check_generator_count(n: int, *, name: str, what: str | None = None) -> None:
    """Refuse an optimizer run of ``n`` generators that cannot fit in memory
    (:data:`GENERATOR_BYTES` each; :func:`sphcvt._validate.check_memory`), naming ``name``."""
    check_memory(GENERATOR_BYTES * int(n), name=name,
                 what=what or f"optimising {int(n):,} generators")


def start_points(points, density, surface, rng: np.random.Generator) -> np.ndarray:
    """The starting generators: a Monte Carlo set of ``points`` generators drawn by the
    density (an int, as in the papers) or the given points, validated on the surface.
    A count that cannot be optimised in the memory available is refused before drawing
    (:func:`check_generator_count`)."""
    if isinstance(points, numbers.Integral) and not isinstance(points, bool):
        n = positive_int(points, name="n", minimum=surface.min_points)
        check_generator_count(n, name="points")
        return surface.sample(n, density, rng)
    if np.ndim(points) == 0:   # 100.0, True, "100": a count that is not an integer
        raise TypeError(f"points must be a generator count (an integer) or an (n, d) array, "
                        f"got {type(points).__name__} {points!r}")
    return surface.validate_points(points, name="points", check_duplicates=True)


def signature(n: int, rho, surface, degree, options: dict) -> dict:
    """The problem description stored in (and checked against) a checkpoint."""
    sig = {"n": int(n), "surface": surface.signature(), "density": rho.name,
           "degree": "auto" if degree is None else int(degree),
           "options": {k: options[k] for k in sorted(options)}}
    if isinstance(surface, Sphere):
        sig["radius"] = float(surface.radius)
    return sig


class Ordering:
    """The optimizers' internal, spatially coherent order of the generators, and back.

    Internal index i is the user's index ``perm[i]``; results, callbacks and the final points
    are given back in the user's order.
    """

    def __init__(self, perm: np.ndarray) -> None:
        self.perm = np.asarray(perm, dtype=np.int64)
        self.inv = np.empty_like(self.perm)
        self.inv[self.perm] = np.arange(len(self.perm))

    @classmethod
    def of(cls, points: np.ndarray, surface=None) -> "Ordering":
        if surface is None or isinstance(surface, Sphere):
            return cls(spatial_order(points))
        return cls(spatial_order(points, *surface.bounding_box()))

    def inside(self, x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(x[self.perm])

    def outside(self, x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(x[self.inv])

    def callback(self, callback):
        """Wrap a user callback so that it sees evaluations in the user's order.  A callback
        with a true ``internal_order`` attribute (one that reads only order-free quantities,
        e.g. the share of residuals above a bound, and indices consistent within the
        evaluation) gets the internal evaluation as it is: reordering every evaluation costs
        a fifth of one at 4e5 generators, and forces a distributed evaluation's lazy parts."""
        if callback is None:
            return None
        if getattr(callback, "internal_order", False):
            return callback

        def wrapped(iteration, evaluation):
            return callback(iteration, evaluation.reordered(self.inv))

        return wrapped

    def finish(self, result: CCVTResult) -> CCVTResult:
        """Put a result's points back into the user's order."""
        result.points = self.outside(result.points)
        return result


class Run:
    """One optimizer run: everything but the method's update (see the module notes).

    Parameters
    ----------
    name : str
        Method name (results, checkpoints).
    points : int or (n, dim) array_like
        A count (Monte Carlo start by the density) or the starting generators.
    density : optional
        ρ (see :func:`sphcvt.density.as_density`).
    surface : Surface, optional
        Where the generators live (default the sphere of ``radius``).
    radius : float
        Shorthand for ``surface=Sphere(radius)``.
    stop, rng, degree, progress, callback :
        As for every optimizer.  ``degree=None`` chooses the quadrature degree of a
        non-constant density from the density and ``stop.tol`` (:func:`choose_degree`).
    checkpoint, checkpoint_every, checkpoint_seconds, resume :
        Checkpointing (see :mod:`sphcvt.optimize.checkpoint`).
    options : dict
        The method's own options (part of the checkpoint signature).
    evaluator_options : dict
        Passed to :meth:`Surface.evaluator` (e.g. ``repair`` on the sphere).
    accuracy : float
        The residual the method can reach at best (sampling methods: their noise floor); the
        quadrature degree is chosen for ``max(stop.tol, accuracy, 1e-7)``.

    Attributes
    ----------
    ev : Evaluation
        The current iterate's evaluation (internal order).
    iterations, evaluations : int
    converged : bool
    resumed : (state, arrays) or None
        The method's saved state when resuming.
    rng : numpy.random.Generator
        The run's generator (its state is checkpointed).
    """

    def __init__(self, name: str, points, density, **kwargs) -> None:
        self.name = name
        try:
            self._setup(points, density, **kwargs)
        except (KeyboardInterrupt, SystemError) as exc:  # Ctrl-C before the loop began
            if isinstance(exc, Interrupted) or not caused_by_interrupt(exc):
                raise
            raise Interrupted(name, checkpoint=None, iterations=0) from None

    def _setup(self, points, density, *, surface=None, radius: float = 1.0,
                 stop: StopRule | None = None, rng=0, degree=None, progress=None,
                 callback: Callable | None = None, checkpoint=None, checkpoint_every: int = 10,
                 checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS,
                 resume: bool = False, options: dict | None = None,
                 evaluator_options: dict | None = None, accuracy: float = 0.0) -> None:
        self.stop, degree = check_common(stop, degree, progress, callback)
        every, seconds = check_checkpoint_args(checkpoint, checkpoint_every, resume,
                                               checkpoint_seconds)
        self.surface = resolve_surface(surface, radius)
        self.rng = as_generator(rng)
        self.seed = seed_of(rng)
        self.rho = as_density(density)
        self.options = dict(options or {})
        self._evaluator_options = dict(evaluator_options or {})
        for key, value in self.surface.evaluator_defaults(
                self.rho, max(self.stop.tol, accuracy)).items():
            self._evaluator_options.setdefault(key, value)
        z = start_points(points, self.rho, self.surface, self.rng)
        self.n = n = len(z)
        self.auto_degree = degree is None and not self.rho.is_constant
        self.ck = Checkpointer(checkpoint, every, method=self.name, seconds=seconds,
                               signature=signature(n, self.rho, self.surface, degree,
                                                   self.options))
        self.order = Ordering.of(z, self.surface)
        self.rec = Recorder(self.name, self.stop, progress=progress,
                            callback=self.order.callback(callback))
        self.resumed = None
        self.degree_probes = 0
        self.exact_check: dict | None = None
        self._committed = None
        self._saved_iterations = None  # the iteration count of the last checkpoint written
        self.iterations = self.evaluations = 0
        if resume:
            state, arrays = self.ck.load()
            check_seed(self.ck.path, state.get("seed"), self.seed)
            with restoring(self.ck.path):
                z = np.array(arrays["points"], dtype=float)
                perm = np.asarray(arrays["perm"])
                if z.shape != (n, self.surface.dim) or perm.shape != (n,):
                    raise InputError(f"checkpoint file {str(self.ck.path)!r} is incomplete or "
                                     f"corrupt: points of shape {z.shape}, expected "
                                     f"({n}, {self.surface.dim})")
                if (perm.dtype.kind not in "iu"
                        or not np.array_equal(np.sort(perm), np.arange(n))):
                    raise InputError(f"checkpoint file {str(self.ck.path)!r} is corrupt: its "
                                     f"generator order (perm) is not a permutation of 0..{n - 1}")
                self.order = Ordering(perm)
                self.rec.callback = self.order.callback(callback)
                self.degree = state.get("degree_used")
                self.evaluator = self._make_evaluator(self.degree)
                self.ev = self.evaluator.restore(z, arrays)
                self.iterations = int(state["iterations"])
                self.evaluations = int(state["evaluations"])
                self.degree_probes = int(state.get("degree_probes", 0))
                restore_recorder(self.rec, state["recorder"], arrays)
                if "rng" in state:
                    self.rng.bit_generator.state = state["rng"]
            self.converged = bool(self.rec.residual) and self.rec.residual[-1] <= self.stop.tol
            self.resumed = (state, arrays)
        else:
            z = self.order.inside(z)
            first = None
            if self.auto_degree:
                degree, first, self.degree_probes = choose_degree(
                    self.surface, self.rho, z, tol=max(self.stop.tol, accuracy, 1e-7),
                    evaluator_options=self._evaluator_options)
            self.degree = degree
            self.evaluator = self._make_evaluator(degree)
            # the degree probe's evaluation at the chosen degree is the first evaluation (same
            # evaluator options, same result): reused, not recomputed
            self.ev = first if first is not None else self.evaluator.evaluate(z)
            del first
            self.evaluations = 1
            self.converged = self.rec.record(self.ev, iteration=0)
        self._first = self._snapshot() if self.ck.enabled else None

    # ----------------------------------------------------------------- evaluation
    def _make_evaluator(self, degree):
        return self.surface.evaluator(self.rho, degree=degree, **self._evaluator_options)

    def evaluate(self, points: np.ndarray, *, base=None):
        """Evaluate ``points`` (internal order), counting the evaluation."""
        self.evaluations += 1
        return self.evaluator.evaluate(points, base=self.ev if base is None else base)

    def raise_degree(self) -> bool:
        """Make the quadrature more exact and re-evaluate the current iterate (when the line
        search finds the quadrature energy and gradient inconsistent): first stop
        interpolating a smooth density, then raise an automatically chosen degree by 2; False
        when nothing is left to raise."""
        from ..tessellation.triangle_rules import MAX_DEGREE

        if self._evaluator_options.get("smooth", 0.0) > 0:  # first: ρ at every node again
            self._evaluator_options["smooth"] = 0.0
        elif not self.auto_degree or self.degree is None or self.degree + 2 > MAX_DEGREE:
            return False
        else:
            self.degree += 2
        self.evaluator = self._make_evaluator(self.degree)
        self.ev = self.evaluator.evaluate(self.ev.points, base=self.ev)
        self.evaluations += 1
        return True

    def _confirm_exact(self) -> None:
        """At the tolerance while interpolating a smooth density (``smooth > 0``): evaluate the
        iterate with ρ at every node (one evaluation) and take that evaluator from here on; the
        run stops only if this evaluation meets the tolerance too (an interpolated density had
        reported "converged" with the exact criterion 2 % above the tolerance)."""
        self._evaluator_options["smooth"] = 0.0
        self.evaluator = self._make_evaluator(self.degree)
        self.ev = self.evaluator.evaluate(self.ev.points, base=self.ev)
        self.evaluations += 1
        self.converged = self.rec.revise(self.ev)
        self.exact_check = {"iteration": self.iterations, "passed": self.converged}

    # ----------------------------------------------------------------- the loop
    def running(self) -> bool:
        """Whether to take another iteration (not converged, budget left, not stopped).  A run
        that interpolates a smooth density confirms its convergence with ρ at every node
        (:meth:`_confirm_exact`)."""
        if (self.converged and not self.rec.stopped_by_callback
                and self._evaluator_options.get("smooth", 0.0) > 0):
            self._confirm_exact()
        return not (self.converged or self.rec.out_of_budget(iterations=self.iterations,
                                                             evaluations=self.evaluations))

    def accept(self, evaluation, *, iterations: int = 1) -> None:
        """Move to ``evaluation`` (``iterations`` iterations later) and record it."""
        self.ev = evaluation
        self.iterations += iterations
        self.converged = self.rec.record(evaluation, iteration=self.iterations)

    def budget_left(self) -> bool:
        """Whether evaluations are left."""
        return self.evaluations < self.stop.max_evals

    def commit(self, state: dict | None = None, arrays: dict | None = None) -> None:
        """Declare the method's state after a completed iteration; written when a checkpoint
        is due (and on interruption).  Lists of arrays are copied shallowly; arrays must not be
        modified in place afterwards."""
        if not self.ck.enabled:
            return
        self._committed = (dict(state or {}), {k: (list(v) if isinstance(v, list) else v)
                                               for k, v in (arrays or {}).items()},
                           self._snapshot())
        if self.ck.due(self.iterations):
            self._save()

    def _snapshot(self) -> dict:
        """The frame's counters as of now (a committed state is saved with these)."""
        xstate, xarrays = self._extra_state()
        return {"iterations": self.iterations, "evaluations": self.evaluations,
                "degree_used": self.degree, "degree_probes": self.degree_probes,
                "rng": self.rng.bit_generator.state, "ev": self.ev,
                "records": len(self.rec.energy),
                "xstate": json_copy(xstate), "xarrays": xarrays}

    def _extra_state(self) -> tuple[dict, dict]:
        """Frame state of subclasses (line-search counters, preconditioner)."""
        return {}, {}

    def _save(self) -> None:
        state, arrays, snap = self._committed
        rstate, rarrays = recorder_state(self.rec)
        rarrays = {k: v[:snap["records"]] for k, v in rarrays.items()}
        ev = snap["ev"]
        full_state = {"iterations": snap["iterations"], "evaluations": snap["evaluations"],
                      "degree_used": snap["degree_used"], "degree_probes": snap["degree_probes"],
                      "rng": snap["rng"], "seed": self.seed, "recorder": rstate,
                      **snap["xstate"], **state}
        full_arrays = {"points": ev.points, "perm": self.order.perm, **rarrays,
                       **self.evaluator.checkpoint_arrays(ev), **snap["xarrays"], **arrays}
        self.ck.save(full_state, full_arrays)
        self._saved_iterations = snap["iterations"]

    @contextlib.contextmanager
    def guard(self):
        """Turn Ctrl-C inside the loop into a last checkpoint and :class:`Interrupted`."""
        try:
            yield
        except Interrupted:
            raise
        except (KeyboardInterrupt, SystemError) as exc:
            if not caused_by_interrupt(exc):
                raise
            path = None
            if self.ck.enabled:
                if self._committed is None:  # interrupted in the first iteration
                    self._committed = ({}, {}, self._first)
                self._save()
                path = self.ck.path
            raise Interrupted(self.name, checkpoint=path, iterations=self.iterations,
                              evaluations=self.evaluations) from None

    # ----------------------------------------------------------------- the end
    def result(self, message: str = "", info: dict | None = None) -> CCVTResult:
        """The run's :class:`CCVTResult` (in the caller's point order).  Where the run
        interpolated a smooth density (``smooth > 0``), the final generators are evaluated
        once more with ρ at every node, so the reported energy and residuals are exact."""
        if self._evaluator_options.get("smooth", 0.0) > 0:
            exact = self.surface.evaluator(self.rho, degree=self.degree,
                                           **{**self._evaluator_options, "smooth": 0.0})
            self.ev = exact.evaluate(self.ev.points, base=self.ev)
        converged = self.converged and not self.rec.stopped_by_callback
        if (self.ck.enabled and not converged and self._committed is not None
                and self._committed[2]["iterations"] != self._saved_iterations):
            # stopped short of the tolerance (a cap, a failed line search): the last state is
            # written, so that "raise --max-evals and resume" goes on from where the run ended
            self._save()
        full = {"density": self.rho.name, "degree": self.degree,
                "degree_auto": self.auto_degree, "surface": self.surface.name,
                **(info or {}), "evaluator": dict(self.evaluator.stats),
                "checkpoints": self.ck.saves, "checkpoint_seconds": self.ck.seconds}
        if self.auto_degree:
            full["degree_probe_evaluations"] = self.degree_probes
        if self.exact_check is not None:
            full["exact_check"] = dict(self.exact_check)
        res = self.rec.result(self.ev, iterations=self.iterations, evaluations=self.evaluations,
                              converged=converged, message=message, info=full)
        return self.order.finish(res)
