"""WGS84 metrics with GeographicLib, checked against Karney's published values.

References
----------
* GeographicLib's test program geodtest.c (C. F. F. Karney), cases Planimeter0, Planimeter5,
  Planimeter15 and the WGS84 ellipsoid area a0 = 510065621724088.5093 m².
* GeographicLib's Python documentation, "Examples": Wellington -> Salamanca inverse problem,
  19959679.267 m, and the Antarctica polygon, 13662703680020.1 m² / perimeter 16831067.893 m.
"""

import numpy as np
import pytest

pytest.importorskip("geographiclib")
from geographiclib.geodesic import Geodesic  # noqa: E402

from sphcvt.grids import build_mesh, check_invariants  # noqa: E402
from sphcvt.grids.ellipsoid import (ellipsoid_area, ellipsoid_metrics,  # noqa: E402
                                    geodesic_distances, geodesic_polygon_areas)

from _grids_helpers import R, small_grid, small_mesh  # noqa: E402

A0_WGS84 = 510065621724088.5093  # geodtest.c, Planimeter15 / Planimeter21


def _area(points):
    p = np.asarray(points, dtype=float)
    return geodesic_polygon_areas(p[:, 0], p[:, 1], [0, len(p)])[0]


def test_ellipsoid_area_wgs84():
    assert ellipsoid_area() == pytest.approx(A0_WGS84, rel=1e-14)
    assert ellipsoid_area(Geodesic(R, 0.0)) == pytest.approx(4 * np.pi * R**2, rel=1e-15)


@pytest.mark.parametrize("points, area, tol", [
    # Planimeter0: polygons around the poles (pole-encircling bug of 2011), and an octant
    ([[89, 0], [89, 90], [89, 180], [89, 270]], 24952305678.0, 1.0),
    ([[-89, 0], [-89, 90], [-89, 180], [-89, 270]], -24952305678.0, 1.0),
    ([[0, -1], [-1, 0], [0, 1], [1, 0]], 24619419146.0, 1.0),
    ([[90, 0], [0, 0], [0, 90]], 63758202715511.0, 1.0),
    # Planimeter5: pole crossing
    ([[89, 0.1], [89, 90.1], [89, -179.9]], 12476152838.5, 1.0),
    # Planimeter15: a small triangle
    ([[2, 1], [1, 2], [3, 3]], 18454562325.45119, 0.5),
    # Python documentation example: Antarctica
    ([[-63.1, -58], [-72.9, -74], [-71.9, -102], [-74.9, -102], [-74.3, -131],
      [-77.5, -163], [-77.4, 163], [-71.7, 172], [-65.9, 140], [-65.7, 113],
      [-66.6, 88], [-66.9, 59], [-69.8, 25], [-70.0, -4], [-71.0, -14],
      [-77.3, -33], [-77.9, -46], [-74.7, -61]], 13662703680020.1, 0.1),
])
def test_karney_polygon_areas(points, area, tol):
    assert _area(points) == pytest.approx(area, abs=tol)


def test_karney_inverse_wellington_salamanca():
    s = geodesic_distances(-41.32, 174.81, 40.96, -5.50)
    assert float(s) == pytest.approx(19959679.267, abs=1e-3)


def test_polygon_csr_and_validation():
    a = geodesic_polygon_areas([0, 0, 1, 10, 10, 11], [0, 1, 0, 0, 1, 0], [0, 3, 6])
    assert a.shape == (2,) and (a > 0).all()
    with pytest.raises(ValueError, match="ptr"):
        geodesic_polygon_areas([0, 0, 1], [0, 1, 0], [0, 2])
    with pytest.raises(ValueError, match="lat"):
        geodesic_polygon_areas([0, 0, 100], [0, 1, 0], [0, 3])


def test_mesh_cells_tile_the_ellipsoid():
    m = build_mesh(small_grid(2).diagram, ellipsoid=True)
    assert m["areaCellEllipsoid"].sum() == pytest.approx(A0_WGS84, rel=1e-10)
    rep = check_invariants(m)
    assert rep["all_ok"] and rep["area_cells_ellipsoid"]["ok"]
    # the ellipsoid is larger near the equator than the MPAS sphere and flatter at the poles
    ratio = m["areaCellEllipsoid"] / m["areaCell"]
    assert 0.98 < ratio.min() < ratio.max() < 1.02


def test_on_a_sphere_geographiclib_reproduces_our_metrics():
    # GeographicLib on the sphere of the mesh's radius (f = 0) must give our exact spherical
    # areas and great-circle lengths: an independent check of areaCell, dcEdge and dvEdge
    m = small_mesh(2)
    sphere = Geodesic(R, 0.0)
    e = ellipsoid_metrics(m, geod=sphere)
    np.testing.assert_allclose(e["areaCellEllipsoid"], m["areaCell"], rtol=1e-9)
    np.testing.assert_allclose(e["dcEdgeEllipsoid"], m["dcEdge"], rtol=1e-9)
    np.testing.assert_allclose(e["dvEdgeEllipsoid"], m["dvEdge"], rtol=1e-9)
