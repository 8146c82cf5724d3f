"""Helpers for the interpolation / quadrature / mesh-norm tests (spherical harmonics, point sets)."""

import numpy as np
import pytest
from scipy.special import sph_harm_y

from sphcvt.interp.pointsets import load_maxdet


def real_harmonics(points, degree):
    """Real orthonormal spherical harmonics of degree <= ``degree`` at ``points``: (k, (n+1)^2)."""
    x, y, z = points.T
    theta = np.arccos(np.clip(z, -1, 1))
    phi = np.arctan2(y, x)
    cols = []
    for ell in range(degree + 1):
        for m in range(-ell, ell + 1):
            v = sph_harm_y(ell, abs(m), theta, phi)
            if m == 0:
                cols.append(v.real)
            elif m > 0:
                cols.append(np.sqrt(2) * (-1) ** m * v.real)
            else:
                cols.append(np.sqrt(2) * (-1) ** m * v.imag)
    return np.stack(cols, axis=1)


def harmonic_degrees(degree):
    return np.concatenate([[ell] * (2 * ell + 1) for ell in range(degree + 1)])


def maxdet(n):
    """Womersley's max-det points and weights (shipped in sphcvt/data/maxdet)."""
    return load_maxdet(n)


TETRAHEDRON = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / np.sqrt(3)
