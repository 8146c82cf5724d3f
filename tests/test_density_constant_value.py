"""``Density.constant_value``: the one place a constant density's value is taken (the closed-form
moments of the sphere, planar, interval and restricted-Voronoi engines, the Hessians and the
sampler's bound), checked as any density value is."""

import numpy as np
import pytest

import sphcvt
from sphcvt.density import ConstantDensity, Density
from sphcvt.errors import DensityError


class _Claimed(Density):
    """A user density that says it is constant and returns ``value``."""

    is_constant = True

    def __init__(self, value):
        self.value_ = value
        self.name = "claimed"

    def evaluate(self, x):
        return np.full(len(x), self.value_)


def test_constant_value_of_constant_density():
    assert ConstantDensity(2.5).constant_value([0.0, 0.0, 1.0]) == 2.5
    assert ConstantDensity(2.5).constant_value(np.zeros((1, 2))) == 2.5


def test_constant_value_refuses_a_varying_density():
    d = sphcvt.density.as_density(lambda x: 1.0 + x[:, 0] ** 2)
    with pytest.raises(ValueError, match="not constant"):
        d.constant_value([0.0, 0.0, 1.0])


@pytest.mark.parametrize("bad", [np.nan, -1.0, np.inf])
def test_constant_value_checks_the_value(bad):
    with pytest.raises(DensityError):
        _Claimed(bad).constant_value([1.0, 0.0, 0.0])


SURFACES = {
    "sphere": lambda: sphcvt.Sphere(),
    "square": lambda: sphcvt.Polygon.square(),
    "interval": lambda: sphcvt.Interval(0.0, 1.0),
    "torus": lambda: sphcvt.Torus(),
}


@pytest.mark.parametrize("name", sorted(SURFACES))
@pytest.mark.parametrize("bad", [np.nan, -1.0])
def test_engines_refuse_a_bad_constant(name, bad):
    """The planar, interval and restricted engines had taken an unchecked value (NaN or
    negative moments, no error)."""
    surf = SURFACES[name]()
    pts = surf.sample(40, rng=np.random.default_rng(0))
    with pytest.raises(DensityError):
        surf.evaluator(_Claimed(bad)).evaluate(pts)


def test_claimed_constant_matches_constant_density():
    pts = sphcvt.uniform_random(80, rng=1)
    a = sphcvt.Sphere().evaluator(_Claimed(3.0)).evaluate(pts)
    b = sphcvt.Sphere().evaluator(ConstantDensity(3.0)).evaluate(pts)
    assert a.energy == pytest.approx(b.energy, rel=1e-14)
    np.testing.assert_allclose(a.gradient, b.gradient, rtol=0, atol=1e-14)


def test_rvd_takes_the_constant_on_the_surface():
    """The restricted diagram had probed the origin, off any surface that does not hold it."""
    seen = []

    class Probe(_Claimed):
        def evaluate(self, x):
            seen.append(np.array(x, dtype=float))
            return super().evaluate(x)

    torus = sphcvt.Torus()
    pts = torus.sample(60, rng=np.random.default_rng(2))
    ev = torus.evaluator(Probe(1.0)).evaluate(pts)
    assert np.isfinite(ev.energy)
    assert seen, "the constant was never evaluated"
    for x in seen:
        assert np.allclose(torus.project(x), x, atol=1e-9)
