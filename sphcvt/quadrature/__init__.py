"""Quadrature on the sphere: interpolatory weights from the reproducing-kernel Gram matrix."""

from .weights import Quadrature, interpolatory_weights

__all__ = ["Quadrature", "interpolatory_weights"]
