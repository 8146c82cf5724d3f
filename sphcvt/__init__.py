"""sphcvt: centroidal Voronoi tessellations on the sphere and other surfaces.

Data flow (nothing downstream is imported upstream)::

    surface + density -> tessellation -> cell moments -> optimizer -> products

Public API.  ``import sphcvt`` loads neither numpy nor anything heavier: every name below is
imported on first use (numpy, scipy's geometry, the compiled kernels, plotting, NetCDF), so the
command line starts fast.
"""

__version__ = "0.1.0"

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
from .tolerances import tol  # noqa: E402

#: public names imported on first use (numpy, scipy and the numba kernels load with the first
#: name that needs them, so ``import sphcvt`` and ``sphcvt --help`` stay fast; products pull in
#: heavy optional dependencies)
_LAZY = {
    **dict.fromkeys(("CellWidthDensity", "ConstantDensity", "Density", "FunctionDensity",
                     "LonLatGridDensity", "as_density", "lonlat_to_xyz", "xyz_to_lonlat"),
                    "sphcvt.density"),
    "fibonacci": "sphcvt.sphere.pointsets",
    "icosahedral": "sphcvt.sphere.pointsets",
    "uniform_random": "sphcvt.sphere.pointsets",
    "CellMoments": "sphcvt.tessellation.evaluation",
    "Evaluation": "sphcvt.tessellation.evaluation",
    "CCVTResult": "sphcvt.optimize",
    "StopRule": "sphcvt.optimize",
    "DensitySampler": "sphcvt.sampling",
    "monte_carlo_points": "sphcvt.sampling",
    "sample": "sphcvt.sampling",
    "Polygon": "sphcvt.surfaces",
    "Interval": "sphcvt.surfaces",
    "Sphere": "sphcvt.surfaces",
    "Surface": "sphcvt.surfaces",
    "Torus": "sphcvt.surfaces",
    "DevelopableSurface": "sphcvt.surfaces",
    "TriangleMesh": "sphcvt.surfaces",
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
    "gcvt": "sphcvt.geodesic.algorithms",
    "get_num_threads": "sphcvt._threads",
    "num_threads": "sphcvt._threads",
    "set_num_threads": "sphcvt._threads",
    "power_diagram": "sphcvt.geodesic.algorithms",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    import importlib.util

    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        return importlib.import_module(f"{__name__}.{name}")  # a subpackage, e.g. sphcvt.grids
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
    "Torus",
    "DevelopableSurface",
    "TriangleMesh",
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
    "jacobi_kernel",
    "gram_matrix",
    "Interpolator",
    "lebesgue_constant",
    "LebesgueResult",
    "Quadrature",
    "interpolatory_weights",
    "mesh_norm",
    "mesh_norm_sampled",
    "gcvt",
    "power_diagram",
    "get_num_threads",
    "set_num_threads",
    "num_threads",
    "SphcvtError",
    "InputError",
    "DegenerateInputError",
    "DensityError",
    "ConvergenceWarning",
    "IllConditionedWarning",
    "ProjectionWarning",
    "Interrupted",
]
