"""Grid pictures: the lon/lat polygons tile the map exactly; PNGs are written."""

import numpy as np
import pytest

from sphcvt.grids import build_mesh
from sphcvt.sphere.voronoi import SphereVoronoi

from _grids_helpers import R, random_mesh, small_mesh

pytest.importorskip("matplotlib")


def _shoelace(p):
    x, y = p[..., 0], p[..., 1]
    return 0.5 * (x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y).sum(1)


@pytest.mark.parametrize("maker", [lambda: small_mesh(2), lambda: random_mesh(),
                                   lambda: build_mesh(SphereVoronoi(
                                       np.array([[0.3, 0.2, 1.0], [0.0, 1.0, 0.1],
                                                 [1.0, 0.0, 0.0], [-1.0, -0.2, 0.0],
                                                 [0.1, -1.0, 0.2], [0.0, 0.1, -1.0]]) * R,
                                       radius=R, normalize=True))])
def test_lonlat_polygons_tile_the_map(maker):
    from sphcvt.plot.grid_pictures import cell_polygons_lonlat

    m = maker()
    polys, cells = cell_polygons_lonlat(m)
    assert set(cells.tolist()) == set(range(m.n_cells))
    # each cell once (copies beyond ±180 excluded): the straight-sided lon/lat polygons,
    # pole cells closed along the pole lines, cover the 360 x 180 degree map exactly (signed
    # areas: a cell close to a pole can fold over in lon/lat, its straight sides not being
    # great circles)
    area = _shoelace(polys[:m.n_cells])
    assert area.sum() == pytest.approx(360.0 * 180.0, rel=1e-12)
    assert (area > 0).mean() > 0.99
    # every copy lies across the map edge, and no primary polygon leaves the map by > 180
    assert np.abs(polys[:, :, 0]).max() < 540.0
    assert (np.abs(polys[m.n_cells:, :, 0]).max(axis=1) > 180.0).all()


def test_pictures_written(tmp_path):
    from PIL import Image

    from sphcvt.plot.grid_pictures import lonlat_map, quality_histograms

    m = small_mesh(2)
    lonlat_map(m, tmp_path / "map.png", dpi=60)
    quality_histograms(m, tmp_path / "q.png", dpi=60)
    for name in ("map.png", "q.png"):
        img = Image.open(tmp_path / name)
        assert img.size[0] > 300 and img.size[1] > 200
    with pytest.raises(ValueError, match="values"):
        lonlat_map(m, tmp_path / "bad.png", values=np.ones(3))
    assert not (tmp_path / "bad.png").exists()


def test_globe_picture(tmp_path):
    pytest.importorskip("pyvista")
    from PIL import Image

    from sphcvt.plot.grid_pictures import globe_picture

    m = small_mesh(2)
    globe_picture(m, tmp_path / "globe.png", size=(300, 300))
    img = np.asarray(Image.open(tmp_path / "globe.png").convert("RGB"), dtype=float)
    assert img.shape[:2] == (300, 300)
    # coloured, not blank: the centre pixel differs from the white background
    assert np.abs(img[150, 150] - 255.0).max() > 20
