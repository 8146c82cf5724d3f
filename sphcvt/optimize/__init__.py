"""CVT optimizers on the sphere.

Every optimizer is a function ``method(points, density=None, *, radius=1.0, stop=StopRule(),
rng=..., degree=None, progress=None, callback=None, **method_options) -> CCVTResult``, registered
by name in :data:`METHODS` (``name -> "module:function"``) and reachable through :func:`run`.
"""

from __future__ import annotations

import importlib

from .result import CRITERIA, CCVTResult, StopRule

__all__ = ["CCVTResult", "StopRule", "CRITERIA", "METHODS", "get_method", "run"]

#: name -> "module:function" inside sphcvt.optimize (imported on first use)
METHODS: dict[str, str] = {
    "lloyd": "lloyd:lloyd",
    "macqueen": "macqueen:macqueen",
    "plloyd": "plloyd:probabilistic_lloyd",
    "anderson": "anderson:anderson_lloyd",
    "lbfgs": "lbfgs:lbfgs",
    "plbfgs": "lbfgs:plbfgs",
    "pnlcg": "nlcg:pnlcg",
    "multilevel": "multilevel:multilevel",
}


def get_method(name: str):
    """The optimizer function registered as ``name``."""
    if name not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {name!r}")
    mod, func = METHODS[name].split(":")
    try:
        module = importlib.import_module(f"{__name__}.{mod}")
    except ModuleNotFoundError as exc:
        if exc.name == f"{__name__}.{mod}":
            raise NotImplementedError(f"method {name!r} is not available yet") from None
        raise
    return getattr(module, func)


def run(method: str, points, density=None, **kwargs) -> CCVTResult:
    """Run the optimizer ``method`` (a key of :data:`METHODS`)."""
    return get_method(method)(points, density, **kwargs)
