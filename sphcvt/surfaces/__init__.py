"""Surfaces: where CVTs live (the argument of every optimizer).

:class:`Surface` is the interface; :class:`Sphere` and :class:`Polygon` implement it.
:func:`resolve_surface` turns the ``surface=`` / ``radius=`` arguments of the optimizers into a
surface.
"""

from __future__ import annotations

from .base import Surface
from .polygon import Polygon
from .sphere import Sphere

__all__ = ["Surface", "Sphere", "Polygon", "resolve_surface"]


def resolve_surface(surface=None, radius: float | None = 1.0) -> Surface:
    """The surface named by an optimizer's ``surface=`` and ``radius=`` arguments.

    Parameters
    ----------
    surface : Surface, optional
        The surface; None means the sphere of ``radius``.
    radius : float, optional
        Shorthand for ``Sphere(radius)``.  With a ``surface`` it must be None, 1.0 (the
        default) or the sphere's own radius.

    Returns
    -------
    Surface
    """
    if surface is None:
        return Sphere(1.0 if radius is None else radius)
    if not isinstance(surface, Surface):
        raise TypeError(f"surface must be a sphcvt Surface (e.g. sphcvt.Sphere(1.0)), "
                        f"got {type(surface).__name__}")
    if radius is not None and radius != 1.0 and getattr(surface, "radius", None) != radius:
        from ..errors import InputError

        raise InputError(f"radius={radius} conflicts with surface={surface!r}; give one of them")
    return surface
