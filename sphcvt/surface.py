"""Compatibility module: the surfaces live in :mod:`sphcvt.surfaces`."""

from .surfaces import Polygon, Sphere, Surface

__all__ = ["Surface", "Sphere", "Polygon"]
