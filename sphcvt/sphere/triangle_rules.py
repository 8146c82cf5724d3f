"""The quadrature rules moved to :mod:`sphcvt.tessellation.triangle_rules` (every surface's
moment engine uses them); this name is kept for code that imported them from here."""

from ..tessellation.triangle_rules import (DEFAULT_DEGREE, MAX_DEGREE,  # noqa: F401
                                           spherical_triangle_rule, triangle_rule)

__all__ = ["triangle_rule", "spherical_triangle_rule", "DEFAULT_DEGREE", "MAX_DEGREE"]
