"""Surfaces: where CVTs live (the argument of every optimizer).

:class:`Surface` is the interface; :class:`Sphere`, :class:`Polygon`, :class:`Interval`,
:class:`Torus`, :class:`DevelopableSurface` and :class:`TriangleMesh` implement it.
:func:`resolve_surface` turns the ``surface=`` / ``radius=`` arguments of the optimizers into a
surface.
"""

from __future__ import annotations

import os

from .base import Surface
from .developable import DevelopableSurface
from .interval import Interval
from .mesh import TriangleMesh
from .polygon import Polygon
from .sphere import Sphere
from .torus import Torus

__all__ = ["Surface", "Sphere", "Polygon", "Interval", "resolve_surface", "parse_surface",
           "SURFACE_SPECS", "Torus", "DevelopableSurface", "TriangleMesh"]

#: the forms :func:`parse_surface` reads
SURFACE_SPECS = ("sphere", "square", "rect:W,H", "polygon:x1,y1;x2,y2;...", "ngon:K,R",
                 "interval:A,B", "torus[:R,r]", "developable", "mesh:FILE")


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


def _numbers(text: str, sep: str, name: str, spec: str) -> list[float]:
    from ..errors import InputError

    try:
        values = [float(t) for t in text.split(sep)]
    except ValueError:
        raise InputError(f"{name} {spec!r}: expected numbers separated by {sep!r}") from None
    return values


def parse_surface(spec: str, *, radius: float | None = None, name: str = "surface") -> Surface:
    """A surface from a short text (the command line's ``--surface``).

    Parameters
    ----------
    spec : str
        ``sphere``, ``square`` ([0, 1]^2), ``rect:W,H``, ``polygon:x1,y1;x2,y2;...`` (a convex
        polygon), ``ngon:K,R`` (the regular K-gon of circumradius R centred at the origin),
        ``interval:A,B`` (the segment [A, B] of the line), ``torus`` or ``torus:R,r`` (default
        1, 0.3), ``developable`` (z = -x^2, |x|, |y| <= 1/2) or ``mesh:FILE`` (a triangle mesh
        read with meshio).
    radius : float, optional
        The sphere's radius (``sphere`` only).
    name : str
        How to name the argument in error messages (every message starts with it).
    """
    from ..errors import InputError

    try:
        return _parse_surface(spec, radius=radius, name=name)
    except InputError as exc:
        if str(exc).startswith(name):
            raise
        raise InputError(f"{name} {spec!r}: {exc}") from None


def _parse_surface(spec: str, *, radius: float | None, name: str) -> Surface:
    from ..errors import InputError

    if not isinstance(spec, str):
        raise TypeError(f"{name} must be a string, got {type(spec).__name__}")
    kind, _, rest = spec.strip().partition(":")
    kind = kind.lower()
    if kind != "sphere" and radius is not None and radius != 1.0:
        raise InputError(f"a radius applies to the sphere only, not to {name} {spec!r}")
    if kind == "sphere" and not rest:
        return Sphere(1.0 if radius is None else radius)
    if kind == "square" and not rest:
        return Polygon.square()
    if kind == "rect":
        vals = _numbers(rest, ",", name, spec)
        if len(vals) != 2:
            raise InputError(f"{name} {spec!r}: rect needs W,H")
        return Polygon.rectangle(*vals)
    if kind == "ngon":
        vals = _numbers(rest, ",", name, spec)
        if len(vals) != 2 or vals[0] != int(vals[0]):
            raise InputError(f"{name} {spec!r}: ngon needs K,R with an integer K")
        return Polygon.regular(int(vals[0]), vals[1])
    if kind == "interval":
        vals = _numbers(rest, ",", name, spec)
        if len(vals) != 2:
            raise InputError(f"{name} {spec!r}: interval needs A,B")
        try:
            return Interval(*vals)
        except InputError as exc:
            raise InputError(f"{name} {spec!r}: {exc}") from None
    if kind == "polygon":
        corners = [c for c in rest.split(";") if c.strip()]
        pts = [_numbers(c, ",", name, spec) for c in corners]
        if any(len(p) != 2 for p in pts):
            raise InputError(f"{name} {spec!r}: every polygon corner needs x,y")
        try:
            return Polygon(pts)
        except InputError as exc:
            raise InputError(f"{name} {spec!r}: {exc}") from None
    if kind == "torus":
        vals = _numbers(rest, ",", name, spec) if rest else [1.0, 0.3]
        if len(vals) != 2:
            raise InputError(f"{name} {spec!r}: torus needs R,r")
        try:
            return Torus(*vals)
        except (InputError, TypeError) as exc:
            raise InputError(f"{name} {spec!r}: {exc}") from None
    if kind == "developable" and not rest:
        return DevelopableSurface()
    if kind == "mesh":
        # ~ expanded: the shell does not expand it after 'mesh:'
        path = os.path.expanduser(spec.strip().partition(":")[2])
        if not path:
            raise InputError(f"{name} {spec!r}: mesh needs a file, mesh:FILE")
        try:
            return TriangleMesh.read(path)
        except FileNotFoundError as exc:
            raise InputError(f"{name} {spec!r}: {exc}") from None
        except InputError as exc:
            raise InputError(f"{name} {spec!r}: {exc}") from None
    raise InputError(f"{name} must be one of {', '.join(SURFACE_SPECS)}, got {spec!r}")
