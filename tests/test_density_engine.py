"""Variable densities in the moment engine: compiled width densities, and the three tiers
(closed forms where ρ is flat, interpolation where it is smooth, nodes elsewhere)."""

import numpy as np
import pytest

from sphcvt.grids.resolution import MPAS_EARTH_RADIUS, from_lonlat_grid, refined_circle
from sphcvt.grids.width_kernels import (circle_density, circle_table, grid_density,
                                        radial_table, radial_tabulated, uniform_inverse_step)
from sphcvt.sphere.repair import smooth_for
from sphcvt.surfaces import Sphere


def test_compiled_width_densities_match_numpy():
    x = np.random.default_rng(0).standard_normal((20000, 3)) * MPAS_EARTH_RADIUS
    w = refined_circle(40.0, -100.0, 2000.0, 30.0, 120.0).density()
    assert w.fast is not None
    np.testing.assert_allclose(w.fast(x), w.evaluate(x), rtol=1e-12)
    lon = np.linspace(-180, 180, 73)
    lat = np.linspace(-90, 90, 37)
    W = 30 + 20 * np.cos(np.radians(lat))[:, None] + 5 * np.sin(np.radians(lon))[None, :]
    g = from_lonlat_grid(lon, lat, W).density()
    np.testing.assert_allclose(g.fast(x), g.evaluate(x), rtol=1e-12)


@pytest.mark.parametrize("radius_km, fine, coarse", [(4500.0, 15.0, 60.0), (100.0, 3.0, 60.0),
                                                     (19000.0, 10.0, 200.0)])
def test_circle_density_kernel_matches_the_formula_centre_to_antipode(radius_km, fine, coarse):
    # a sweep from the cap's centre to its antipode, densest around the two angles where the
    # tanh profile saturates (|4 s / w - 2| = 22): a shortcut there was measured twice and
    # gained nothing (stops 25, 27), so the kernel evaluates the formula everywhere
    w = refined_circle(40.0, -100.0, radius_km, fine, coarse)
    d = w.density()
    c = np.asarray(w.kernel[1], dtype=float)
    wkm = w.kernel[4]
    t = np.cross(c, [0.3, 0.5, 0.8])
    t /= np.linalg.norm(t)
    marks = [a for a in ((radius_km - 5 * wkm) / 6371.229, (radius_km + 6 * wkm) / 6371.229)
             if 0 < a < np.pi]
    ang = np.concatenate([np.linspace(0, np.pi, 20001)]
                         + [a + np.linspace(-1e-6, 1e-6, 2001) for a in marks])
    x = (np.cos(ang)[:, None] * c + np.sin(ang)[:, None] * t) * MPAS_EARTH_RADIUS
    fast, slow = d.fast(x), d.evaluate(x)
    np.testing.assert_allclose(fast, slow, rtol=1e-12)
    kernel = circle_density(x, c, *w.kernel[2:], float(w.h_min))
    np.testing.assert_allclose(kernel, slow, rtol=1e-12)
    order = np.argsort(ang)
    assert np.all(np.diff(kernel[order]) <= 0)  # the width only grows away from the centre
    # the tabulated density (the fast path where it has a table) interpolates: monotone to
    # rounding (measured rises of at most 4.4e-16 relative, two ulps)
    assert np.all(np.diff(fast[order]) <= 1e-15 * fast[order][1:])
    assert fast.max() == pytest.approx(1.0)  # at the centre, where h = h_min
    assert fast.min() == pytest.approx((w.h_min / w.h_max) ** 4)


@pytest.mark.parametrize("radius_km, fine, coarse", [(4500.0, 15.0, 60.0), (50.0, 1.0, 30.0),
                                                     (15000.0, 15.0, 60.0)])
def test_the_tabulated_circle_density_is_the_formula_to_rounding(radius_km, fine, coarse):
    # 10^5 random points, most within the transition band (where the table interpolates),
    # some inside, beyond, near the centre (the cone point: one-sided stencils) and at any
    # radius; the fast path is the table whenever one is built
    w = refined_circle(-33.9, 151.2, radius_km, fine, coarse)
    c = np.asarray(w.kernel[1], dtype=float)
    wkm, rkm = w.kernel[4], w.kernel[5]
    assert circle_table(c, *w.kernel[2:], float(w.h_min)) is not None
    rng = np.random.default_rng(7)
    n = 100_000
    ang = np.clip(radius_km + rng.uniform(-7 * wkm, 8 * wkm, n), 0.0, None) / rkm
    ang[:2000] = rng.uniform(0.0, 2 * wkm / rkm, 2000)
    ang = np.minimum(ang, np.pi)
    t = np.cross(c, rng.standard_normal((n, 3)))
    t /= np.linalg.norm(t, axis=1)[:, None]
    x = (np.cos(ang)[:, None] * c + np.sin(ang)[:, None] * t) * rng.uniform(0.5, 2e7, n)[:, None]
    np.testing.assert_allclose(w.density().fast(x), circle_density(x, c, *w.kernel[2:],
                                                                   float(w.h_min)), rtol=1e-12)


def test_a_transition_reaching_the_antipode_is_not_tabulated():
    # the chord is a singular coordinate at the antipode: the formula is evaluated there
    w = refined_circle(40.0, -100.0, 19000.0, 10.0, 200.0)
    assert circle_table(np.asarray(w.kernel[1]), *w.kernel[2:], float(w.h_min)) is None
    x = np.random.default_rng(1).standard_normal((5000, 3))
    np.testing.assert_array_equal(w.density().fast(x), circle_density(
        x, np.asarray(w.kernel[1], dtype=float), *w.kernel[2:], float(w.h_min)))


@pytest.mark.parametrize("lon0, nlon, nlat", [(-180.0, 721, 361), (0.25, 1440, 720),
                                              (-179.0, 37, 19)])
def test_a_uniform_grid_finds_its_cells_as_the_binary_search_does(lon0, nlon, nlat):
    # the O(1) first guess on a uniform axis, corrected, gives bitwise the binary search's
    # result, at random points and at points on the grid's own nodes, the seam and the poles
    from sphcvt.density import lonlat_to_xyz

    lon = lon0 + np.arange(nlon) * 360.0 / (nlon - 1 if lon0 == -180.0 else nlon)
    lat = np.linspace(-90.0, 90.0, nlat)
    W = 30 + 20 * np.cos(np.radians(lat))[:, None] + 5 * np.sin(np.radians(lon))[None, :]
    cw = from_lonlat_grid(lon, lat, W)
    _, glon, glat, gw = cw.kernel
    assert uniform_inverse_step(glon) > 0 and uniform_inverse_step(glat) > 0
    rng = np.random.default_rng(3)
    LO, LA = np.meshgrid(glon, glat)
    x = np.concatenate([rng.standard_normal((50_000, 3)),
                        lonlat_to_xyz(LO.ravel(), LA.ravel()),
                        lonlat_to_xyz(np.full(5, glon[0] + 360.0), np.linspace(-90, 90, 5))])
    h_min = float(cw.h_min)
    fast = grid_density(x, glon, glat, gw, h_min, uniform_inverse_step(glon),
                        uniform_inverse_step(glat))
    np.testing.assert_array_equal(fast, grid_density(x, glon, glat, gw, h_min))
    np.testing.assert_array_equal(cw.density().fast(x), fast)
    np.testing.assert_allclose(fast, cw.density().evaluate(x), rtol=1e-12)
    # an axis with a node more than half a step off its uniform place keeps the search
    bent = glat.copy()
    bent[len(bent) // 2] += 0.6 * (bent[1] - bent[0])
    assert uniform_inverse_step(np.sort(bent)) == 0.0


@pytest.mark.parametrize("name", ["EC60to30", "RRS18to6", "EC120to60"])
def test_the_zonal_presets_tabulated_are_their_formulas_to_rounding(name):
    # EC and RRS widths depend on latitude only: tabulated per hemisphere against the chord
    # to the pole; EC's switch at 40 degrees (a 0.1 % jump) is a segment end, so each side
    # keeps its own formula up to 1e-9 degrees from it; the poles and the equator included
    from sphcvt.density import lonlat_to_xyz
    from sphcvt.grids.presets import preset

    d = preset(name).density()
    assert d.fast is not None
    rng = np.random.default_rng(11)
    lat = np.concatenate([rng.uniform(-90, 90, 60_000), [90.0, -90.0, 0.0, 1e-13, -1e-13],
                          40.0 + rng.uniform(1e-9, 1e-5, 500) * rng.choice([-1, 1], 500),
                          -40.0 + rng.uniform(1e-9, 1e-5, 500) * rng.choice([-1, 1], 500)])
    x = lonlat_to_xyz(rng.uniform(-180, 180, len(lat)), lat) * rng.uniform(0.5, 2e7, len(lat))[
        :, None]
    np.testing.assert_allclose(d.fast(x), d.evaluate(x), rtol=1e-12)


def test_a_radial_table_keeps_a_jump_at_a_segment_end():
    # rho = 1 within 0.5 rad of the centre, 2 beyond (a jump), plus a smooth part constant
    # beyond the table's last angle (2.5 rad): with the jump at a segment end the table is
    # the function on both sides, up to the jump itself
    c = np.array([0.0, 0.6, 0.8])

    def values(p):
        p = p / np.linalg.norm(p, axis=1)[:, None]
        a = np.arccos(np.clip(p @ c, -1.0, 1.0))
        return np.where(a < 0.5, 1.0, 2.0) + 0.1 * np.cos(3 * np.minimum(a, 2.5))

    tab = radial_table(c, [[(0.0, 0.5, 2000), (0.5, 2.5, 4000)]], values, hemi=False)
    rng = np.random.default_rng(2)
    x = rng.standard_normal((40_000, 3))
    a = np.arccos(np.clip((x / np.linalg.norm(x, axis=1)[:, None]) @ c, -1.0, 1.0))
    keep = np.abs(a - 0.5) > 1e-9
    np.testing.assert_allclose(radial_tabulated(x, tab)[keep], values(x)[keep], rtol=1e-10)


def test_a_zonal_table_is_right_beside_any_break_and_at_any_radius():
    # rounding at a join could put a point a few ulps inside a segment past its last node:
    # it then took the equator's value (25 % off with a break at 14.75 degrees; review);
    # points at extreme radii are scaled before squaring, the origin and NaN give NaN
    from sphcvt.density import lonlat_to_xyz
    from sphcvt.grids.presets import preset
    from sphcvt.grids.width_kernels import zonal_table

    d = preset("RRS18to6").density()
    for b in (1.5, 14.75, 33.1, 61.3, 88.0):
        tab = zonal_table(d.evaluate, (b,))
        lat = np.concatenate([b + np.arange(-300, 300) * 1e-14, -b + np.arange(-300, 300) * 1e-14])
        x = lonlat_to_xyz(np.zeros_like(lat), lat)
        np.testing.assert_allclose(radial_tabulated(x, tab), d.evaluate(x), rtol=1e-10)
    tab = zonal_table(d.evaluate, ())
    x = np.random.default_rng(4).standard_normal((2000, 3))
    ref = radial_tabulated(x, tab)
    for scale in (1e-200, 1e-160, 1e160, 1e200):
        np.testing.assert_allclose(radial_tabulated(x * scale, tab), ref, rtol=1e-13)
    odd = np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 1.0], [np.inf, 0.0, 0.0]])
    assert np.isnan(radial_tabulated(odd, tab)).all()


@pytest.fixture(scope="module")
def refined_points():
    w = refined_circle(0.0, 0.0, 1500.0, 100.0, 400.0)
    S = Sphere(MPAS_EARTH_RADIUS)
    return S, w.density(), S.sample(6000, w.density(), 3)


def test_tiers_agree_with_nodes_everywhere(refined_points):
    S, rho, z = refined_points
    exact = S.evaluator(rho, degree=6, smooth=0.0).evaluate(z)
    ev = S.evaluator(rho, degree=6, smooth=1e-3)
    tiered = ev.evaluate(z)
    d = tiered.constrained_centroids - exact.constrained_centroids
    r = np.sqrt((d * d).sum(1) / exact.areas)
    assert np.sqrt(np.mean(r * r)) < 1e-6 and r.max() < 1e-4
    np.testing.assert_allclose(tiered.moments.mass, exact.moments.mass, rtol=1e-4)
    assert tiered.energy == pytest.approx(exact.energy, rel=1e-5)  # measured 2.8e-6
    np.testing.assert_allclose(tiered.areas, exact.areas, rtol=1e-10)
    assert tiered.kite_mass.sum() == pytest.approx(tiered.moments.mass.sum(), rel=1e-12)
    # both tiers were exercised (here the cells are coarse against the transition)
    assert 0 < ev.stats["rough_fans"] < ev.stats["fans"]


def test_flat_cells_use_the_closed_forms():
    # a density that is exactly constant (but not declared so) gives the constant moments
    S = Sphere(2.0)
    z = S.sample(500, None, 1)
    const = S.evaluator(None).evaluate(z)
    flat = S.evaluator(lambda x: np.full(len(x), 1.0), degree=4, smooth=1e-3).evaluate(z)
    np.testing.assert_allclose(flat.moments.mass, const.moments.mass, rtol=1e-13)
    np.testing.assert_allclose(flat.moments.first_moment, const.moments.first_moment,
                               rtol=1e-12, atol=1e-14)
    assert flat.energy == pytest.approx(const.energy, rel=1e-12)


def test_smooth_threshold_follows_the_tolerance():
    assert smooth_for(1e-6) == 0.0 and smooth_for(1e-7) == 0.0
    assert smooth_for(1e-5) == pytest.approx(1e-4)
    assert smooth_for(1e-4) == pytest.approx(1e-3) and smooth_for(1.0) == 1e-2


@pytest.mark.parametrize("tol", [1e-4, 1e-5])
def test_smooth_threshold_keeps_centroids_well_inside_the_tolerance(refined_points, tol):
    # the interpolation's centroid error must stay a small fraction of the run's tolerance
    # (a run converged on the interpolated residual reports it with rho at every node): on
    # these 6,000 random points, whose cells are coarse against the transition, 100 tol gave
    # 6.4 % / 8.5 % of it (rms); 10 tol, the rule, a tenth of that
    S, rho, z = refined_points
    exact = S.evaluator(rho, smooth=0.0).evaluate(z)
    ev = S.evaluator(rho, smooth=smooth_for(tol))
    tiered = ev.evaluate(z)
    d = tiered.constrained_centroids - exact.constrained_centroids
    r = np.sqrt((d * d).sum(1) / exact.areas)
    assert np.sqrt(np.mean(r * r)) < 0.02 * tol
    assert 0 < ev.stats["rough_fans"] < ev.stats["fans"]
