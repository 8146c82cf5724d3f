"""sphcvt: centroidal Voronoi tessellations on the sphere and other surfaces.

Data flow (nothing downstream is imported upstream)::

    surface + density -> tessellation -> cell moments -> optimizer -> products

Public API.  ``import sphcvt`` loads numpy only: the compiled kernels (numba), scipy's
geometry, plotting and NetCDF are imported on first use of the names that need them.
"""

__version__ = "0.1.0"

from .density import (  # noqa: E402
    CellWidthDensity,
    ConstantDensity,
    Density,
    FunctionDensity,
    LonLatGridDensity,
    as_density,
    lonlat_to_xyz,
    xyz_to_lonlat,
)
from .errors import (  # noqa: E402
    ConvergenceWarning,
    DegenerateInputError,
    DensityError,
    IllConditionedWarning,
    InputError,
    Interrupted,
    ProjectionWarning,
    SphcvtError,
)
from .sphere.pointsets import fibonacci, icosahedral, uniform_random  # noqa: E402
from .tessellation.evaluation import CellMoments, Evaluation  # noqa: E402
from .optimize import CCVTResult, StopRule  # noqa: E402
from .sampling import DensitySampler, monte_carlo_points, sample  # noqa: E402
from .surfaces import Interval, Polygon, Sphere, Surface  # noqa: E402
from .tolerances import tol  # noqa: E402

#: public names imported on first use (optimizers pull in numba kernels; products pull in
#: heavy optional dependencies)
_LAZY = {
    "SphereVoronoi": "sphcvt.sphere.voronoi",
    "evaluate": "sphcvt.sphere.energy",
    "cell_moments": "sphcvt.sphere.moments",
    "lloyd": "sphcvt.optimize.lloyd",
    "macqueen": "sphcvt.optimize.macqueen",
    "probabilistic_lloyd": "sphcvt.optimize.plloyd",
    "anderson_lloyd": "sphcvt.optimize.anderson",
    "lbfgs": "sphcvt.optimize.lbfgs",
    "plbfgs": "sphcvt.optimize.lbfgs",
    "pnlcg": "sphcvt.optimize.nlcg",
    "multilevel": "sphcvt.optimize.multilevel",
    "newton": "sphcvt.optimize.newton",
    "energy_hessian": "sphcvt.tessellation.hessian",
    "jacobi_kernel": "sphcvt.interp",
    "gram_matrix": "sphcvt.interp",
    "Interpolator": "sphcvt.interp",
    "lebesgue_constant": "sphcvt.interp",
    "LebesgueResult": "sphcvt.interp",
    "Quadrature": "sphcvt.quadrature",
    "interpolatory_weights": "sphcvt.quadrature",
    "mesh_norm": "sphcvt.meshnorm",
    "mesh_norm_sampled": "sphcvt.meshnorm",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sphcvt' has no attribute {name!r}")

__all__ = [
    "__version__",
    "tol",
    "SphereVoronoi",
    "CellMoments",
    "cell_moments",
    "Evaluation",
    "evaluate",
    "Density",
    "ConstantDensity",
    "FunctionDensity",
    "LonLatGridDensity",
    "CellWidthDensity",
    "as_density",
    "lonlat_to_xyz",
    "xyz_to_lonlat",
    "uniform_random",
    "fibonacci",
    "icosahedral",
    "sample",
    "monte_carlo_points",
    "DensitySampler",
    "Surface",
    "Sphere",
    "Polygon",
    "Interval",
    "CCVTResult",
    "StopRule",
    "lloyd",
    "macqueen",
    "probabilistic_lloyd",
    "anderson_lloyd",
    "lbfgs",
    "plbfgs",
    "pnlcg",
    "multilevel",
    "newton",
    "energy_hessian",
    "SphcvtError",
    "InputError",
    "DegenerateInputError",
    "DensityError",
    "ConvergenceWarning",
    "IllConditionedWarning",
    "ProjectionWarning",
    "Interrupted",
]
