"""Polynomial interpolation on the sphere with the Jacobi reproducing kernel.

Section 5 of Du, Gunzburger & Ju (2003): Gram matrices of ``G_n(t) = (n+1)/(4π) P_n^{(1,0)}(t)``,
Lagrange and Lebesgue functions, Lebesgue constants (sampled and refined), and the point-set
families compared in that section (:mod:`sphcvt.interp.pointsets`, imported on demand because it
uses the optimizers).
"""

from .gram import Interpolant, Interpolator, gram_matrix, kernel_matrix
from .kernel import dimension, jacobi_kernel, jacobi_kernel_derivatives, legendre_sum_kernel
from .lebesgue import LebesgueResult, lebesgue_constant, lebesgue_function

__all__ = [
    "jacobi_kernel",
    "jacobi_kernel_derivatives",
    "legendre_sum_kernel",
    "dimension",
    "gram_matrix",
    "kernel_matrix",
    "Interpolator",
    "Interpolant",
    "LebesgueResult",
    "lebesgue_constant",
    "lebesgue_function",
]
