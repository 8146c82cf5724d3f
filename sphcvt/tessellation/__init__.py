"""Tessellations and the one moment engine behind every surface's evaluator.

* :mod:`~sphcvt.tessellation.evaluation` -- the one :class:`Evaluation` type (energy, tangent
  gradient, cell moments, adjacency with kite masses) every evaluator returns;
* :mod:`~sphcvt.tessellation.kernels` -- the formulas (spherical and flat triangles), once;
* :mod:`~sphcvt.tessellation.engine` -- moments from fan triangles (the sphere's edge layout
  and the flat pieces layout), closed forms or quadrature rules;
* :mod:`~sphcvt.tessellation.planar` -- Voronoi cells clipped to a convex polygon;
* :mod:`~sphcvt.tessellation.ordering` -- spatially coherent orders of generators.

The sphere's own tessellation (convex hull, flip repair) lives in :mod:`sphcvt.sphere`.
"""

from .evaluation import CellMoments, Evaluation, ResidualMeasures

__all__ = ["Evaluation", "CellMoments", "ResidualMeasures"]
