"""Palettes, cell colouring and off-screen globes.

The renderer runs in a subprocess, so that a missing GL library (libEGL / Mesa) fails these
tests and not the whole run.  The flat-shaded image is checked pixel by pixel against the
geometry: every pixel inside the disc shows the colour of the cell whose generator is nearest
to the sphere point seen through that pixel (an image regression with a tolerance, without a
stored reference image).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from sphcvt.plot.colours import (cell_colors, color_cells, is_proper_coloring,
                                 perceptual_colormap, qualitative_palette, srgb_to_oklab)
from sphcvt.plot.globe import MARGIN, GlobeLayer, camera_vectors, globe_mesh, render_globes
from sphcvt.sphere.pointsets import icosahedral, uniform_random
from sphcvt.sphere.voronoi import SphereVoronoi

SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from sphcvt.plot.colours import cell_colors
    from sphcvt.plot.globe import GlobeLayer, render_globe, render_globes
    from sphcvt.sphere.pointsets import uniform_random
    from sphcvt.sphere.voronoi import SphereVoronoi

    out = sys.argv[1]
    v = SphereVoronoi(uniform_random(60, 3))
    c = cell_colors(v, rng=0)
    render_globe(v, cell_colors=c, path=out + "/flat.png", window_size=(320, 240),
                 view=(40.0, 20.0), lighting=False, show_edges=False)
    render_globe(v, cell_colors=c, path=out + "/shaded.png", window_size=(300, 300))
    render_globes([GlobeLayer(v, cell_values=v.areas, scalar_bar_title="area"),
                   GlobeLayer(v, cell_colors=c, title="colours"), v], shape=(1, 3),
                  panel_size=(200, 180), path=out + "/grid.png")
""")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("globes")
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(out)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, (
        "off-screen rendering failed (on Debian: apt-get install libegl1 libgl1-mesa-dri):\n"
        + proc.stderr[-3000:])
    return out


def _load(path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def _white(img) -> np.ndarray:
    return np.all(img >= 250, axis=2)


def test_flat_globe_matches_geometry(rendered):
    img = _load(rendered / "flat.png")
    H, W = img.shape[:2]
    assert (W, H) == (320, 240)
    v = SphereVoronoi(uniform_random(60, 3))
    expect = np.round(cell_colors(v, rng=0) * 255).astype(int)
    # the sphere point behind every pixel centre (parallel projection, see globe.py)
    d, up, right = camera_vectors((40.0, 20.0))
    px = MARGIN / (H / 2)  # world units per pixel
    u, w = np.meshgrid(np.arange(W) + 0.5 - W / 2, H / 2 - (np.arange(H) + 0.5))
    xs, ys = u * px, w * px
    r2 = xs**2 + ys**2
    inside = r2 < (1 - 3 * px) ** 2
    outside = r2 > (1 + 3 * px) ** 2
    p = (xs[..., None] * right + ys[..., None] * up
         + np.sqrt(np.clip(1 - r2, 0, None))[..., None] * d)[inside]
    dist = np.linalg.norm(p[:, None, :] - v.points[None], axis=2)
    order = np.argsort(dist, axis=1)
    near = order[:, 0]
    d1 = np.take_along_axis(dist, order[:, :2], axis=1)
    clear = d1[:, 1] - d1[:, 0] > 4 * px  # away from cell boundaries
    got = img[inside][clear].astype(int)
    ok = np.all(np.abs(got - expect[near[clear]]) <= 3, axis=1)
    assert clear.sum() > 20000
    assert ok.mean() > 0.98, f"only {ok.mean():.3f} of the pixels show their cell's colour"
    assert _white(img)[outside].mean() > 0.995
    # every colour class that is visible in a good number of pixels is drawn
    classes = color_cells(v, rng=0)
    seen = {tuple(c) for c in got[ok]}
    assert len(seen) == len(set(classes[near[clear]].tolist())) >= 4


def test_shaded_globe_not_blank(rendered):
    img = _load(rendered / "shaded.png")
    assert img.shape == (300, 300, 3)
    filled = ~_white(img)
    # the disc of radius H / 2 / MARGIN covers pi / 4 / MARGIN^2 of a square image
    assert abs(filled.mean() - np.pi / 4 / MARGIN**2) < 0.03
    assert len(np.unique(img[filled].reshape(-1, 3), axis=0)) > 100  # shading + 5-6 hues
    assert (img[filled].astype(int).max(axis=1) - img[filled].min(axis=1) > 20).mean() > 0.5


def test_grid_of_globes(rendered):
    img = _load(rendered / "grid.png")
    assert img.shape == (180, 600, 3)
    for k in range(3):
        panel = img[:, 200 * k:200 * (k + 1)]
        assert 0.4 < (~_white(panel)).mean() < 0.85
    # the first panel maps areas through viridis: dark purple to yellow
    first = img[:, :200][~_white(img[:, :200])].astype(int)
    assert (first[:, 2] - first[:, 1] > 30).any() and (first[:, 0] + first[:, 1] > 350).any()


def test_globe_mesh_covers_the_cells():
    v = SphereVoronoi(uniform_random(40, 1))
    errors = []
    for s in (1, 3, 8):
        mesh = globe_mesh(v, subdivisions=s)
        assert mesh.n_cells == len(v.cell_vertices) * s * s
        np.testing.assert_allclose(np.linalg.norm(mesh.points, axis=1), 1.0, atol=1e-12)
        area = mesh.compute_cell_sizes(length=False, volume=False).cell_data["Area"]
        per_cell = np.bincount(mesh.cell_data["cell_id"], weights=area, minlength=40)
        errors.append(np.abs(per_cell / v.areas - 1).max())
    # flat pieces approximate the spherical cells better and better (second order)
    assert errors[0] > errors[1] > errors[2] and errors[2] < 0.01
    assert globe_mesh(v).n_cells >= globe_mesh(v, subdivisions=8).n_cells  # auto: fine enough


def test_render_arguments_validated_before_rendering():
    v = SphereVoronoi(uniform_random(20, 2))
    with pytest.raises(ValueError, match="cell_values must have shape"):
        render_globes([GlobeLayer(v, cell_values=np.ones(5))])
    with pytest.raises(ValueError, match="not both"):
        render_globes([GlobeLayer(v, cell_values=np.ones(20), cell_colors=np.ones((20, 3)))])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        render_globes([GlobeLayer(v, cell_colors=np.full((20, 3), 2.0))])
    with pytest.raises(TypeError, match="SphereVoronoi"):
        render_globes([GlobeLayer(np.zeros((20, 3)))])
    with pytest.raises(ValueError, match="fewer than"):
        render_globes([v, v, v], shape=(1, 2))
    with pytest.raises(TypeError, match="unknown style"):
        render_globes([v], colour_map="viridis")
    with pytest.raises(ValueError, match="latitude"):
        render_globes([v], view=(0.0, 100.0))
    with pytest.raises(ValueError, match="panel_size"):
        render_globes([v], panel_size=(4, 4))
    with pytest.raises(ValueError, match="subdivisions"):
        render_globes([v], subdivisions=0)


def test_qualitative_palette_is_perceptually_uniform():
    for k in (2, 6, 12):
        p = qualitative_palette(k)
        assert p.shape == (k, 3) and p.min() >= 0 and p.max() <= 1
        lab = srgb_to_oklab(p)
        np.testing.assert_allclose(lab[:, 0], 0.78, atol=1e-3)  # equal lightness
        chroma = np.hypot(lab[:, 1], lab[:, 2])
        np.testing.assert_allclose(chroma, 0.11, atol=2e-3)  # inside the gamut at L = 0.78
        dist = np.linalg.norm(lab[:, None] - lab[None], axis=2) + np.eye(k)
        assert dist.min() > 2 * 0.11 * np.sin(np.pi / k) * 0.95
    strong = srgb_to_oklab(qualitative_palette(6, lightness=0.6, chroma=0.3))
    np.testing.assert_allclose(strong[:, 0], 0.6, atol=1e-3)  # chroma cut, lightness kept
    with pytest.raises(ValueError, match="lightness"):
        qualitative_palette(3, lightness=1.5)
    with pytest.raises(ValueError, match="k must be"):
        qualitative_palette(0)


def test_perceptual_colormap_lightness_is_monotone():
    cmap = perceptual_colormap(n=64)
    L = srgb_to_oklab(cmap(np.linspace(0, 1, 64))[:, :3])[:, 0]
    assert (np.diff(L) > 0).all()
    np.testing.assert_allclose(L[[0, -1]], [0.30, 0.93], atol=2e-3)


@pytest.mark.parametrize("points", [uniform_random(3000, 4), icosahedral(3)],
                         ids=["random", "icosahedral"])
def test_color_cells_proper_and_few_classes(points):
    v = SphereVoronoi(points)
    c = color_cells(v, rng=5)
    assert is_proper_coloring(v, c)
    assert c.min() == 0 and c.max() + 1 <= v.cell_sizes.max() + 1 and c.max() + 1 <= 8
    np.testing.assert_array_equal(c, color_cells(v, rng=5))
    rgb = cell_colors(v, rng=5)
    src, dst = v.cell_index, v.cell_neighbors
    assert (np.abs(rgb[src] - rgb[dst]).sum(axis=1) > 0.05).all()
    assert not is_proper_coloring(v, np.zeros(v.n_cells, dtype=int))
    with pytest.raises(ValueError, match="palette"):
        cell_colors(v, palette=np.ones((2, 3)))
