"""The Surface protocol and its sphere implementation."""

import numpy as np
import pytest

from sphcvt.surface import Sphere, Surface

from conftest import random_sphere


def test_sphere_implements_surface():
    s = Sphere(2.0)
    assert isinstance(s, Surface)
    x = random_sphere(100, seed=1) * np.linspace(0.5, 4, 100)[:, None]
    z = s.project(x)
    np.testing.assert_allclose(np.linalg.norm(z, axis=1), 2.0)
    v = np.random.default_rng(0).standard_normal(z.shape)
    t = s.tangent(z, v)
    np.testing.assert_allclose((t * z).sum(1), 0, atol=1e-12)
    ev = s.evaluate(z)
    assert np.isclose(ev.diagram.areas.sum(), 16 * np.pi)
    p = s.sample(50, "exp6z2", np.random.default_rng(3))
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 2.0)


def test_sphere_radius_validated():
    with pytest.raises(ValueError, match="radius must be a finite number > 0"):
        Sphere(0.0)
