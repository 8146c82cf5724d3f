"""The one result type of every CVT optimizer, and the shared stopping rule."""

from __future__ import annotations

import numbers

from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import InputError

__all__ = ["CCVTResult", "StopRule", "CRITERIA", "grad_norm", "grad_sqrt_scaled"]

CRITERIA = ("r_rms", "r_max", "grad_scaled", "grad_sqrt_scaled", "grad_norm")


def grad_norm(evaluation) -> float:
    """Liu et al.'s (2009) ``||∇F||``: the Euclidean norm of the whole (tangent) gradient,
    unscaled (energy / length units; compare :attr:`Evaluation.grad_scaled`, which divides
    each cell's gradient by its mass)."""
    g = np.asarray(evaluation.gradient, dtype=float)
    return float(np.sqrt(np.einsum("ij,ij->", g, g)))


def grad_sqrt_scaled(evaluation) -> float:
    """``||D^{-1/2} ∇F||`` with D = diag(m_i): each cell's gradient divided by the square
    root of its mass (energy^(1/2) units).

    In the plane, where ``∇_i F = 2 m_i (z_i - c_i)``, this is
    ``2 (Σ_i m_i |z_i - c_i|^2)^(1/2)``: twice the square root of the energy a Lloyd step
    would release with the cells held fixed (on a curved surface the gradient is the tangent
    part, and the identity holds to first order).  Hateley, Wei & Chen's (2015) 2-D
    quasi-Newton rows tabulate a quantity labelled ``||D^{-1} F||`` whose ratio to their
    ``||F||`` column is ``sqrt(m)`` (0.0752 for ρ = 1 in the octagon, where every
    m ≈ 5.65e-3), not ``m`` as in their Lloyd rows: this one; stopping on it reproduces
    their evaluation counts (``validation/hateley_tables.py``).  Cells of zero mass
    contribute 0.
    """
    return float(evaluation.grad_sqrt_scaled)  # Evaluation's, beside grad_scaled


@dataclass
class CCVTResult:
    """Outcome of a CVT optimisation.

    Attributes
    ----------
    points : (n, 3) ndarray of float
        Final generators on the sphere.
    method : str
        Optimizer name (``"lloyd"``, ``"lbfgs"``, ...).
    energy : float
        Final CVT energy Σ_i ∫_{V_i} ρ |x - z_i|^2 dA.
    energy_history : (k,) ndarray of float
        Energy after every iteration (index 0 = the starting set, where evaluated).
    iterations : int
        Iterations performed.
    evaluations : int
        Number of Voronoi diagrams (energy/gradient evaluations) computed.
    r_max, r_rms : float
        Dimensionless centroidal residuals, ``r_i = |z_i - c_i^*| / sqrt(A_i)``.
    grad_scaled : float
        Hateley, Wei & Chen's ``||D^{-1} ∇F||`` with D = diag(cell masses).
    seconds : float
        Wall-clock seconds.
    converged : bool
        Whether the stopping tolerance was met.
    message : str
        Why the optimizer stopped.
    residual_history : (k,) ndarray of float
        The stopping criterion's value after every iteration (NaN where not evaluated).
    time_history : (k,) ndarray of float
        Seconds since start after every iteration.
    iteration_history : (k,) ndarray of int
        The iteration number of every history entry (``0, 1, 2, ...`` for methods that evaluate
        every iteration; sampling methods may evaluate only every few iterations).
    info : dict
        Method-specific extras (e.g. line-search statistics, levels of a multilevel run).
    grad_sqrt_scaled : float
        ``||D^{-1/2} ∇F||`` (:func:`grad_sqrt_scaled`; NaN where not computed).
    """

    points: np.ndarray
    method: str
    energy: float
    energy_history: np.ndarray
    iterations: int
    evaluations: int
    r_max: float
    r_rms: float
    grad_scaled: float
    seconds: float
    converged: bool = False
    message: str = ""
    residual_history: np.ndarray = field(default_factory=lambda: np.zeros(0))
    time_history: np.ndarray = field(default_factory=lambda: np.zeros(0))
    iteration_history: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    info: dict = field(default_factory=dict)
    grad_sqrt_scaled: float = float("nan")

    def report(self) -> dict:
        """JSON-friendly summary (no arrays but the histories' lengths).

        NumPy scalars in ``info`` become Python numbers; arrays in ``info`` are left out.
        """
        d = {k: v for k, v in asdict(self).items()
             if k not in ("points", "energy_history", "residual_history", "time_history",
                          "iteration_history", "info")}
        d["info"] = {k: (v.item() if isinstance(v, np.generic) else v)
                     for k, v in self.info.items() if not isinstance(v, np.ndarray)}
        d["n"] = int(len(self.points))
        d["history_length"] = int(len(self.energy_history))
        return d


@dataclass(frozen=True, kw_only=True)
class StopRule:
    """When an optimizer stops (keyword arguments only; immutable, so that a rule checked once
    stays valid through a run: ``dataclasses.replace(rule, tol=...)`` gives another).

    Parameters
    ----------
    tol : float
        Tolerance on ``criterion``.
    criterion : {"r_rms", "r_max", "grad_scaled", "grad_sqrt_scaled", "grad_norm"}
        Which residual is compared with ``tol``: the centroidal residuals (dimensionless),
        Hateley et al.'s mass-scaled gradient ``||D^{-1} ∇F||`` (length units), its square-root
        scaling ``||D^{-1/2} ∇F||`` (:func:`grad_sqrt_scaled`, what Hateley et al.'s 2-D
        quasi-Newton rows stop on), or Liu et al.'s plain gradient norm ``||∇F||``
        (:func:`grad_norm`; energy / length units, so its tolerance depends on the domain's
        size and density).
    max_evals : int
        Cap on Voronoi evaluations.
    max_iter : int or None
        Cap on iterations (None: only ``max_evals``).
    """

    tol: float = 1e-6
    criterion: str = "r_rms"
    max_evals: int = 1000
    max_iter: int | None = None

    def __post_init__(self) -> None:
        if self.criterion not in CRITERIA:
            raise InputError(f"criterion must be one of {CRITERIA}, got {self.criterion!r}")
        if isinstance(self.tol, bool) or not isinstance(self.tol, numbers.Real):
            raise TypeError(f"tol must be a number, got {self.tol!r}")
        if not np.isfinite(self.tol) or self.tol < 0:
            raise InputError(f"tol must be a finite number >= 0, got {self.tol}")
        for name in ("max_evals", "max_iter"):
            value = getattr(self, name)
            if value is None and name == "max_iter":
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise TypeError(f"{name} must be an integer, got {value!r}")
        if int(self.max_evals) < 1:
            raise InputError(f"max_evals must be >= 1, got {self.max_evals}")
        if self.max_iter is not None and int(self.max_iter) < 0:
            raise InputError(f"max_iter must be >= 0, got {self.max_iter}")

    def value(self, evaluation) -> float:
        """The criterion's value for an :class:`sphcvt.tessellation.evaluation.Evaluation`."""
        if self.criterion == "grad_norm":
            return grad_norm(evaluation)
        return float(getattr(evaluation, self.criterion))
