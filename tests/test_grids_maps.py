"""Maps of regional and culled meshes (boundary layers coloured, coastlines) and the
coastlines on the global maps."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from sphcvt.grids.cull import cull_mask, cull_mesh
from sphcvt.grids.region import regional_mesh
from sphcvt.grids.regions import Circle, SphericalPolygon
from sphcvt.plot.grid_pictures import (_region_extent, cell_polygons_lonlat, draw_coastlines,
                                       lonlat_map, region_map)

from _grids_helpers import small_mesh


def test_coastlines_drawn_and_wrapped():
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    ax = Figure().add_subplot(1, 1, 1)
    draw_coastlines(ax, shift=180.0)
    (coll,) = [c for c in ax.collections if isinstance(c, LineCollection)]
    segs = coll.get_segments()
    assert len(segs) > 100
    lon = np.concatenate([s[:, 0] for s in segs])
    assert lon.min() >= 0.0 - 1e-9 and lon.max() <= 360.0 + 1e-9
    # no segment jumps across the map
    assert max(np.abs(np.diff(s[:, 0])).max() for s in segs if len(s) > 1) < 180.0


def test_region_pictures(tmp_path):
    m = small_mesh(4)
    sub, _ = regional_mesh(m, Circle(10.0, 179.0, 1500.0), layers=3)  # across the dateline
    centre, lo, hi, la0, la1 = _region_extent(sub)
    assert abs(abs(centre) - 180.0) < 15.0 and hi - lo < 120.0
    p = tmp_path / "region.png"
    region_map(sub, p, title="dateline")
    assert p.stat().st_size > 10_000
    c, _ = cull_mesh(m, cull_mask(m, "land"))
    q = tmp_path / "culled.png"
    region_map(c, q)
    assert q.stat().st_size > 10_000
    lonlat_map(m, tmp_path / "map.png")


def test_pole_polygons_only_for_cells_holding_the_pole():
    m = small_mesh(3)
    polys, cells = cell_polygons_lonlat(m)
    assert np.isclose(polys[:, :, 1].max(), 90.0)  # the global mesh's pole cells
    sub, _ = regional_mesh(m, Circle(40.0, 0.0, 1500.0), layers=2)
    p2, _ = cell_polygons_lonlat(sub)
    assert p2[:, :, 1].max() < 89.0  # no cell of this region holds a pole
    cap, _ = regional_mesh(m, SphericalPolygon([70.0] * 6, np.arange(0, 360, 60.0)), layers=1)
    p3, _ = cell_polygons_lonlat(cap)
    assert np.isclose(p3[:, :, 1].max(), 90.0)
