"""The Surface interface: what every optimizer relies on, checked on the sphere and a polygon."""

import numpy as np
import pytest

import sphcvt
from sphcvt import Polygon, Sphere, Surface
from sphcvt.optimize import StopRule, run

from conftest import random_rotation, random_sphere

SURFACES = [Sphere(2.0), Polygon.regular(6, 1.5)]


@pytest.mark.parametrize("surface", SURFACES, ids=["sphere", "hexagon"])
def test_geometry_contract(surface):
    rng = np.random.default_rng(0)
    z = surface.sample(200, None, rng)
    assert z.shape == (200, surface.dim)
    # points on the surface are fixed by the projection, tangents by the tangent projection
    np.testing.assert_allclose(surface.project(z), z, atol=1e-14 * surface.length_scale)
    v = rng.standard_normal(z.shape)
    t = surface.tangent(z, v)
    np.testing.assert_allclose(surface.tangent(z, t), t, atol=1e-13)
    # a tiny retraction step moves by the velocity it reports
    new, vel = surface.retract(z, t, 1e-7)
    np.testing.assert_allclose((new - z) / 1e-7, vel, rtol=1e-5, atol=1e-5)
    # areas of the tessellation add up to the surface's area
    ev = surface.evaluator(None).evaluate(z)
    assert ev.areas.sum() == pytest.approx(surface.area, rel=1e-12)
    assert ev.moments.mass.sum() == pytest.approx(surface.area, rel=1e-12)
    # the constrained centroids lie on the surface
    c = ev.constrained_centroids
    np.testing.assert_allclose(surface.project(c), c, atol=1e-12 * surface.length_scale)
    assert surface.spacing(200) == pytest.approx(np.sqrt(surface.area / 200))


def test_sphere_projection_and_centroid():
    s = Sphere(2.0)
    assert isinstance(s, Surface) and s.euler_characteristic == 2 and s.boundary is None
    x = random_sphere(100, seed=1) * np.linspace(0.5, 4, 100)[:, None]
    np.testing.assert_allclose(np.linalg.norm(s.project(x), axis=1), 2.0)
    assert np.isnan(s.project(np.zeros((1, 3)))).all()  # no closest point to the centre
    # zero first moments keep the fallback
    c = s.constrained_centroid(np.zeros((2, 3)), np.ones(2), fallback=np.eye(3)[:2] * 2)
    np.testing.assert_array_equal(c, np.eye(3)[:2] * 2)


def test_sphere_evaluation_is_rotation_invariant():
    s = Sphere(1.5)
    z = random_sphere(300, seed=2, radius=1.5)
    Q = random_rotation(4)
    a = s.evaluate(z)
    b = s.evaluate(z @ Q.T)
    assert b.energy == pytest.approx(a.energy, rel=1e-12)
    np.testing.assert_allclose(b.gradient, a.gradient @ Q.T, atol=1e-12)


def test_sampler_follows_the_density_on_the_sphere():
    x = Sphere(3.0).sample(20000, "exp6z2", 5)
    np.testing.assert_allclose(np.linalg.norm(x, axis=1), 3.0)
    z = x[:, 2] / 3.0
    # rho = exp(-6 z^2) concentrates near the equator: |z| < 0.3 holds far more than 30 %
    assert (np.abs(z) < 0.3).mean() > 0.6


def test_surfaces_compare_by_value_and_sign_checkpoints():
    assert Sphere(2.0) == Sphere(2.0) and Sphere(2.0) != Sphere(3.0)
    assert Polygon.square() == Polygon([[0, 0], [1, 0], [1, 1], [0, 1]])
    assert Polygon.square() != Sphere(1.0)
    assert Polygon.square().signature() != Polygon.rectangle(1.0, 2.0).signature()


def test_resume_refuses_another_surface(tmp_path):
    path = tmp_path / "ck.npz"
    run("lloyd", 40, None, surface=Polygon.square(), stop=StopRule(tol=0, max_evals=4),
        checkpoint=path, checkpoint_every=1)
    with pytest.raises(ValueError, match="different problem: surface"):
        run("lloyd", 40, None, surface=Polygon.rectangle(1.0, 2.0),
            stop=StopRule(tol=0, max_evals=8), checkpoint=path, resume=True)


def test_sphere_radius_validated():
    with pytest.raises(ValueError, match="radius must be a finite number > 0"):
        Sphere(0.0)


def test_incomplete_surface_cannot_be_instantiated():
    class Half(Surface):
        def area(self):
            return 1.0

    with pytest.raises(TypeError, match="abstract"):
        Half()
    import sphcvt.surface

    assert sphcvt.surface.Sphere is Sphere  # the old module name still works


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_sphere_tangent_and_retract_are_the_formulas_bitwise(threads, monkeypatch):
    # Sphere.tangent, Sphere.retract and Sphere.project run compiled row loops (threaded):
    # their values are those of the formulas v - (v·u) u, R w / |w|, (R / |w|) d and R x / |x|
    # written elementwise in
    # numpy (the dot products summed as (x0 y0 + x2 y2) + x1 y1, einsum's order here), bitwise,
    # for any thread count, float32 and strided inputs, and einsum's to rounding; bad shapes
    # are refused by name
    from sphcvt import _threads

    def dot(x, y):
        return (x[:, 0] * y[:, 0] + x[:, 2] * y[:, 2]) + x[:, 1] * y[:, 1]

    monkeypatch.setattr(_threads, "PARALLEL_MIN_ITEMS", 7)
    rng = np.random.default_rng(threads)
    S = Sphere(6371.0)
    z = S.project(rng.standard_normal((1001, 3)))
    v = rng.standard_normal((1001, 3)) * 3.0
    u = z / S.radius
    w = z + 0.37 * v
    s = S.radius / np.sqrt(dot(w, w))
    with _threads.num_threads(threads):
        t = S.tangent(z, v)
        new, vel = S.retract(z, v, 0.37)
        t32 = S.tangent(z[::2], v.astype(np.float32)[::2])   # strided float32
        p = S.project(v)
        p32 = S.project(v.astype(np.float32)[::3])
        c = S.constrained_centroid(v, np.ones(len(v)), fallback=z)
    np.testing.assert_array_equal(p, v * (S.radius / np.sqrt(dot(v, v)))[:, None])
    np.testing.assert_array_equal(c, p)  # the centroid's projection is project's
    v32 = v[::3].astype(np.float32).astype(float)
    np.testing.assert_array_equal(p32, v32 * (S.radius / np.sqrt(dot(v32, v32)))[:, None])
    np.testing.assert_allclose(p, v * (S.radius / np.linalg.norm(v, axis=1))[:, None],
                               rtol=2e-16 * 4, atol=0)
    np.testing.assert_array_equal(t, v - dot(v, u)[:, None] * u)
    np.testing.assert_array_equal(new, w * s[:, None])
    np.testing.assert_array_equal(vel, v * s[:, None])
    v32 = v[::2].astype(np.float32).astype(float)
    np.testing.assert_array_equal(t32, v32 - dot(v32, u[::2])[:, None] * u[::2])
    np.testing.assert_allclose(t, v - np.einsum("ij,ij->i", v, u)[:, None] * u,
                               rtol=0, atol=1e-14 * np.abs(v).max())
    assert np.abs(np.einsum("ij,ij->i", t, u)).max() < 1e-12 * np.abs(v).max()
    from sphcvt.errors import InputError

    with pytest.raises(InputError, match="vectors"):
        S.tangent(z, v[:, :2])
    with pytest.raises(InputError, match="differ"):
        S.tangent(z, v[:-1])
    with pytest.raises(InputError, match="direction"):
        S.retract(z, v[0], 0.1)
    with pytest.raises(InputError, match="x must have shape"):
        S.project(v[:, :2])


def test_sphere_constrained_centroid_keeps_the_fallback_where_there_is_no_direction():
    # M_i = 0, a NaN moment or a massless cell: the fallback row.  A moment whose |M_i|^2
    # underflows still has a direction (a density of 1e-170 has such moments; stop 36's audit:
    # they had fallen back, every residual 0)
    S = Sphere(2.0)
    fm = np.array([[1.0, 2.0, 2.0], [0.0, 0.0, 0.0], [1e-170, 0.0, 0.0], [np.nan, 1.0, 0.0],
                   [3.0, 0.0, 4.0], [1.0, np.nan, 0.0]])
    mass = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 1.0])
    fb = np.arange(18.0).reshape(6, 3)
    c = S.constrained_centroid(fm, mass, fallback=fb)
    np.testing.assert_allclose(c[0], [2 / 3, 4 / 3, 4 / 3], rtol=1e-15)
    np.testing.assert_allclose(c[2], [2.0, 0.0, 0.0], rtol=1e-15)
    np.testing.assert_array_equal(c[[1, 3, 4, 5]], fb[[1, 3, 4, 5]])
    assert np.isnan(S.project(fm[[1, 3, 5]])).all()
