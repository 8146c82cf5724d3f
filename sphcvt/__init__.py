"""sphcvt: centroidal Voronoi tessellations on the sphere and other surfaces.

Data flow (nothing downstream is imported upstream)::

    density / surface -> Voronoi diagram -> cell moments -> optimizer -> products

Public API (heavy optional parts -- plotting, NetCDF -- are imported lazily by their modules).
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
    SphcvtError,
)
from .sphere.energy import Evaluation, evaluate  # noqa: E402
from .sphere.moments import CellMoments, cell_moments  # noqa: E402
from .sphere.pointsets import fibonacci, icosahedral, uniform_random  # noqa: E402
from .sphere.voronoi import SphereVoronoi  # noqa: E402
from .tolerances import tol  # noqa: E402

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
    "SphcvtError",
    "InputError",
    "DegenerateInputError",
    "DensityError",
    "ConvergenceWarning",
    "IllConditionedWarning",
]
