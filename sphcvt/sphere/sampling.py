"""Sampling on the sphere by a density: :mod:`sphcvt.sampling` with the sphere as the surface.

Kept for the sphere's users; the sampler itself is surface-generic (:class:`DensitySampler`
takes ``surface=``, or ``radius=`` for a sphere).
"""

from ..sampling import SAMPLING_METHODS, DensitySampler, monte_carlo_points, sample

__all__ = ["DensitySampler", "sample", "monte_carlo_points", "SAMPLING_METHODS"]
