"""Formulas that had two implementations now have one: the copies are the same objects, and the
one left is checked against independent mathematics."""

import math

import numpy as np
import pytest

from sphcvt._vectors import reject_normal
from sphcvt.geodesic import manifolds
from sphcvt.geodesic.domains import DOMAIN_NAMES, named_domain, parameter_area
from sphcvt.surfaces import developable


def test_parabola_arclength_has_one_home():
    assert manifolds.unroll_parabola is developable.parabola_arclength
    assert manifolds.roll_parabola is developable.parabola_x_at_arclength


def test_parabola_arclength_against_quadrature():
    from scipy.integrate import quad

    for x in (-2.0, -0.3, 0.0, 0.5, 7.0):
        ref = quad(lambda t: math.sqrt(1.0 + 4.0 * t * t), 0.0, x, epsabs=0, epsrel=1e-13)[0]
        assert float(developable.parabola_arclength(x)) == pytest.approx(ref, rel=1e-13, abs=1e-15)


def test_parabola_inverse_to_rounding():
    s = np.concatenate([np.linspace(-50.0, 50.0, 2001), [0.0, 1e-300, -1e-12]])
    x = developable.parabola_x_at_arclength(s)
    np.testing.assert_allclose(developable.parabola_arclength(x), s, rtol=1e-15, atol=1e-300)
    assert developable.parabola_x_at_arclength(2.0).shape == ()


@pytest.mark.parametrize("name", ["disk", "lshape", "hole", "square"])
def test_flat_domain_areas_are_the_meshes(name):
    dom = named_domain(name, 0.05)
    assert dom.exact_area == parameter_area(name)
    # the mesh's own area, to its boundary's O(dx^2) (the disk's polygon is inscribed)
    assert dom.mesh.areas.sum() == pytest.approx(parameter_area(name), rel=2e-3)


@pytest.mark.parametrize("name", ["cylinder", "torus", "paraboloid", "developable"])
def test_surface_parameter_areas_are_the_meshes(name):
    dom = named_domain(name, 0.1)
    assert dom.mesh.areas.sum() == pytest.approx(parameter_area(name), rel=1e-12)


def test_parameter_area_names():
    assert all(parameter_area(n) > 0 for n in DOMAIN_NAMES)
    assert parameter_area("torus", R=2.0, r=0.5) == pytest.approx(4 * math.pi ** 2)
    with pytest.raises(ValueError, match="unknown domain"):
        parameter_area("klein")


def test_reject_normal():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    v = rng.normal(size=(50, 3))
    t = reject_normal(v, n)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t, n), 0.0, atol=1e-15)
    np.testing.assert_allclose(t + np.einsum("ij,ij->i", v, n)[:, None] * n, v, atol=1e-15)


def test_great_circle_angle_tiny_and_wide():
    """atan2(|a x (b - a)|, a · b): relative accuracy at 1e-10 rad, where |a x b| cancels to
    a relative error ~eps / angle (5e-7 measured with it here); the chord form
    2 asin(|b - a| / 2) is the reference (accurate for small angles to ~(eps / angle)^2: the
    rounding of b along a enters it in quadrature, 1e-12 here)."""
    from sphcvt.sphere.voronoi import chord_angle, great_circle_angle

    rng = np.random.default_rng(3)
    a = rng.normal(size=(200, 3))
    a /= np.linalg.norm(a, axis=1)[:, None]
    t = rng.normal(size=(200, 3))
    t -= np.einsum("ij,ij->i", t, a)[:, None] * a
    t /= np.linalg.norm(t, axis=1)[:, None]
    for ang in (1e-10, 1e-5, 1.0, 3.0):
        b = np.cos(ang) * a + np.sin(ang) * t
        b /= np.linalg.norm(b, axis=1)[:, None]
        got = great_circle_angle(a, b)
        if ang < 1e-3:
            ref = chord_angle(np.linalg.norm(b - a, axis=1))
            np.testing.assert_allclose(got, ref, rtol=1e-10)
        np.testing.assert_allclose(got, ang, rtol=1e-12, atol=2e-15)   # b is rounded
    # broadcasting one point against many
    assert great_circle_angle(a, a[:1]).shape == (200,)
    assert great_circle_angle(a[:1], -a[:1])[0] == pytest.approx(np.pi, rel=1e-15)
    assert chord_angle(2.0) == pytest.approx(np.pi) and chord_angle(2.0 + 1e-12) == chord_angle(2.0)


def test_one_earth_radius():
    from sphcvt.grids import land, regions, resolution

    assert resolution.EARTH_RADIUS_KM == resolution.MPAS_EARTH_RADIUS / 1000.0
    assert regions.EARTH_KM == resolution.EARTH_RADIUS_KM
    import inspect
    default = inspect.signature(land.distance_to_coast_km).parameters["earth_radius_km"].default
    assert default == resolution.EARTH_RADIUS_KM


@pytest.mark.parametrize("offset", [0.0, 1e8, 1e12])
def test_polygon_area_and_centroid_far_from_the_origin(offset):
    """One shoelace about the first corner (surfaces.polygon): the centroid had been formed
    about the origin (at 1e8 an L-shape's centroid was off by ~1e-8 of its size)."""
    from sphcvt import Polygon
    from sphcvt.surfaces.polygon import polygon_area, polygon_centroid

    L = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    # the L's centroid: squares (0.5,0.5), (1.5,0.5), (0.5,1.5) of area 1 each
    ref = np.array([5.0 / 6.0, 5.0 / 6.0])
    P = L + offset
    assert polygon_area(P) == pytest.approx(3.0, rel=1e-15)
    np.testing.assert_allclose(polygon_centroid(P) - offset, ref, rtol=0,
                               atol=1e-15 * max(1.0, offset))
    Q = np.array([[0, 0], [3, 0], [2, 2], [0, 1]], dtype=float) + offset   # Polygon: convex
    assert Polygon(Q).area == polygon_area(Q) == pytest.approx(4.0, rel=1e-15)
    np.testing.assert_array_equal(Polygon(Q).centroid, polygon_centroid(Q))
    assert polygon_area(P[::-1]) == pytest.approx(-3.0, rel=1e-15)


def test_planar_side_angles_against_coordinates():
    """The planar MPAS meshes' triangle angles from side lengths (half-angle formula), against
    atan2 of the corners' coordinates, slivers included."""
    from sphcvt.grids.planar import _side_angles

    rng = np.random.default_rng(5)
    P = rng.normal(size=(500, 3, 2))
    P[:10, 2] = 0.5 * (P[:10, 0] + P[:10, 1]) + 1e-9 * rng.normal(size=(10, 2))   # slivers
    side = lambda i, j: np.linalg.norm(P[:, i] - P[:, j], axis=1)   # noqa: E731

    def corner(i, j, k):   # the angle at corner i
        u, v = P[:, j] - P[:, i], P[:, k] - P[:, i]
        return np.abs(np.arctan2(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0],
                                 np.einsum("ij,ij->i", u, v)))

    got = _side_angles(side(1, 2), side(2, 0), side(0, 1))
    ref = np.stack([corner(0, 1, 2), corner(1, 2, 0), corner(2, 0, 1)], axis=1)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-7)   # the slivers' sides are rounded
    np.testing.assert_allclose(got[10:], ref[10:], rtol=0, atol=1e-11)   # sides rounded too
    np.testing.assert_allclose(got.sum(axis=1), np.pi, rtol=0, atol=1e-7)


def test_one_gauss_legendre_rule():
    """triangle_rules.gauss_legendre is the one 1-D rule (the RVD's boundary rule and the
    Hessians' arcs): exact to degree 2q - 1 on [0, 1]."""
    from sphcvt.tessellation import hessian, rvd, triangle_rules

    assert hessian.gauss_legendre is triangle_rules.gauss_legendre
    np.testing.assert_array_equal(rvd._GAUSS3[0], triangle_rules.gauss_legendre(3)[0])
    for q in (1, 3, 8):
        s, w = triangle_rules.gauss_legendre(q)
        for k in range(2 * q):
            assert np.dot(w, s ** k) == pytest.approx(1.0 / (k + 1), rel=1e-14)


def test_tangent_frame():
    from sphcvt._vectors import tangent_frame

    rng = np.random.default_rng(8)
    n = rng.normal(size=(300, 3))
    n[:3] = np.eye(3)   # the helper switch at |n_x| >= 0.9
    n /= np.linalg.norm(n, axis=1)[:, None]
    e1, e2 = tangent_frame(n)
    for a, b in ((e1, e2), (e1, n), (e2, n)):
        np.testing.assert_allclose(np.einsum("ij,ij->i", a, b), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(e1, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(e2, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.cross(e1, e2), n, atol=1e-15)   # right-handed
    z1, z2 = tangent_frame(np.zeros((1, 3)))
    assert np.all(z1 == 0) and np.all(z2 == 0)
