"""CVT optimizers on any surface.

Every optimizer is a function ``method(points, density=None, *, surface=None, radius=1.0,
stop=StopRule(), rng=..., degree=None, progress=None, callback=None, checkpoint=None,
checkpoint_every=10, checkpoint_seconds=60, resume=False, **method_options) -> CCVTResult``,
registered by name in :data:`METHODS` (``name -> "module:function"``) and reachable through
:func:`run`.  ``surface`` is the argument that matters (``radius=R`` is shorthand for
``surface=Sphere(R)``); the surface's evaluator is the only thing an optimizer evaluates with.
"""

from __future__ import annotations

import importlib
import numbers

from ..errors import InputError
from .result import CRITERIA, CCVTResult, StopRule

__all__ = ["CCVTResult", "StopRule", "CRITERIA", "METHODS", "get_method", "run", "auto",
           "DEFAULT_METHOD", "accepted_options"]

#: name -> "module:function" inside sphcvt.optimize (imported on first use)
METHODS: dict[str, str] = {
    "auto": "__init__:auto",
    "lloyd": "lloyd:lloyd",
    "macqueen": "macqueen:macqueen",
    "plloyd": "plloyd:probabilistic_lloyd",
    "anderson": "anderson:anderson_lloyd",
    "lbfgs": "lbfgs:lbfgs",
    "plbfgs": "lbfgs:plbfgs",
    "pnlcg": "nlcg:pnlcg",
    "multilevel": "multilevel:multilevel",
    "newton": "newton:newton",
}

#: what the command line and the grid generator use unless told otherwise
DEFAULT_METHOD = "auto"


def get_method(name: str):
    """The optimizer function registered as ``name``."""
    if not isinstance(name, str) or name not in METHODS:
        raise InputError(f"method must be one of {sorted(METHODS)}, got {name!r}")
    mod, func = METHODS[name].split(":")
    if mod == "__init__":
        return globals()[func]
    return getattr(importlib.import_module(f"{__name__}.{mod}"), func)


def run(method: str, points, density=None, /, **kwargs) -> CCVTResult:
    """Run the optimizer ``method`` (a key of :data:`METHODS`) on ``points`` (a count or a
    starting set); keyword arguments go to the optimizer (``surface=``, ``stop=``, and
    ``method=`` too: the multilevel cascade's inner optimizer).  ``density`` may be given by
    keyword as well."""
    if "density" in kwargs:
        if density is not None:
            raise TypeError("run() got the density twice (positionally and as density=)")
        density = kwargs.pop("density")
    return get_method(method)(points, density, **kwargs)


def auto(points, density=None, **kwargs) -> CCVTResult:
    """The fastest robust optimizer for the problem.

    For a generator count: the multilevel cascade with P-L-BFGS on every level (a single
    P-L-BFGS level when the count is too small to cascade, see
    :func:`sphcvt.optimize.multilevel.auto_levels`), which ends with exactly the requested
    count.  For a given starting set: P-L-BFGS from it.  Every option of the chosen method is
    accepted; the result's ``info["chosen"]`` names it.
    """
    import inspect

    count = isinstance(points, numbers.Integral) and not isinstance(points, bool)
    name = "multilevel" if count else "plbfgs"
    func = get_method(name)
    if count:
        if "method" not in kwargs:   # multilevel's alias of optimizer=
            kwargs.setdefault("optimizer", "plbfgs")
        # options of the inner optimizer (e.g. memory=) travel in optimizer_options
        own = inspect.signature(func).parameters
        inner = {k: kwargs.pop(k) for k in list(kwargs) if k not in own}
        if inner:
            kwargs["optimizer_options"] = {**(kwargs.get("optimizer_options") or {}), **inner}
    res = func(points, density, **kwargs)
    res.info["chosen"] = name
    return res


def accepted_options(name: str) -> list[str]:
    """The keyword options method ``name`` accepts (for ``"auto"``: those of the cascade and
    of P-L-BFGS)."""
    import inspect

    names = ["multilevel", "plbfgs"] if name == "auto" else [name]
    out: list[str] = []
    for n in names:
        for key, p in inspect.signature(get_method(n)).parameters.items():
            if p.kind is inspect.Parameter.KEYWORD_ONLY and key not in out:
                out.append(key)
    return out
