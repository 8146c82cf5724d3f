"""Issue 10, items 1 and 10: off-screen rendering without VTK's X warning, and clean pictures
(globe title and colour bar in their own bands, edges when cells can be seen, a lon/lat map
without seams, histograms from where the data start, off-scale notes in Fig. 5.3, a colormap
without chroma steps).

The globe is rendered in a subprocess (as in test_plot_globe.py), so a missing GL library fails
these tests and not the whole run.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from types import SimpleNamespace

import numpy as np
import pytest

from _grids_helpers import small_grid, small_mesh

pytest.importorskip("matplotlib")

SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[2])
    from _grids_helpers import small_mesh
    from sphcvt.plot.grid_pictures import globe_picture

    m = small_mesh(2)
    globe_picture(m, sys.argv[1] + "/globe.png", size=(400, 400), title="162 cells")
    globe_picture(m, sys.argv[1] + "/plain.png", size=(400, 400), title="162 cells",
                  show_edges=False)
""")


@pytest.fixture(scope="module")
def globes(tmp_path_factory):
    pytest.importorskip("pyvista")
    out = tmp_path_factory.mktemp("pictures")
    env = {k: v for k, v in __import__("os").environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW")}
    tests = str(__import__("pathlib").Path(__file__).parent)
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(out), tests], capture_output=True,
                          text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc.stderr


def _rgb(path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Runs of consecutive True entries: [(start, stop), ...]."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


# ------------------------------------------------------------------------------ item 1
def test_headless_window_class(monkeypatch):
    import ctypes.util

    from sphcvt.plot import globe

    monkeypatch.setattr(globe.sys, "platform", "linux")
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW"):
        monkeypatch.delenv(var, raising=False)
    libs = {"EGL": "libEGL.so.1", "OSMesa": None}
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: libs.get(name))
    assert globe.headless_window_class() == "vtkEGLRenderWindow"
    libs.update(EGL=None, OSMesa="libOSMesa.so.8")
    assert globe.headless_window_class() == "vtkOSOpenGLRenderWindow"
    monkeypatch.setenv("DISPLAY", ":0")
    assert globe.headless_window_class() is None  # a display: VTK's own choice
    monkeypatch.delenv("DISPLAY")
    monkeypatch.setenv("VTK_DEFAULT_OPENGL_WINDOW", "vtkXOpenGLRenderWindow")
    assert globe.headless_window_class() is None  # the user's choice stays


def test_offscreen_render_prints_no_vtk_warning(globes):
    _, stderr = globes
    assert "bad X server" not in stderr and "WARN" not in stderr, stderr


# ------------------------------------------------------------------------------ item 10: globe
def test_globe_bar_and_title_do_not_cover_the_globe(globes):
    from sphcvt.plot.globe import BAR_BAND, MARGIN, TITLE_BAND, globe_frame

    img = _rgb(globes[0] / "globe.png")
    H, W = img.shape[:2]
    assert (H, W) == (400, 400)
    centre, height = globe_frame(title=True, bar=True)
    cy, r = H * (1.0 - centre), height * H / 2.0 / MARGIN  # disc centre (row) and radius (px)
    ink = (img < 235).any(axis=2)
    yy, xx = np.mgrid[:H, :W] + 0.5
    dist = np.hypot(xx - W / 2.0, yy - cy)
    assert ink[dist < r - 3].mean() > 0.99  # the globe is where the frame says
    assert not ink[(dist > r + 3) & (yy > TITLE_BAND * H) & (yy < (1 - BAR_BAND) * H)].any()
    band = ink[int((1 - BAR_BAND) * H):]
    runs = _runs(band.any(axis=1))
    # title, bar and labels: three separate groups of rows, none touching the others
    assert len(runs) == 3, runs
    title_rows, bar_rows, label_rows = (band[a:b] for a, b in runs)
    colourful = img[int((1 - BAR_BAND) * H):][runs[1][0]:runs[1][1]]
    assert (colourful.max(axis=2) - colourful.min(axis=2) > 40).mean() > 0.3  # the colours
    assert title_rows.sum() > 20 and label_rows.sum() > 20  # text
    assert ink[: int(TITLE_BAND * H)].sum() > 20  # the title above the globe


def test_globe_draws_edges_when_cells_are_big(globes):
    out, _ = globes
    edged, plain = _rgb(out / "globe.png"), _rgb(out / "plain.png")
    dark = lambda img: (img.max(axis=2) < 80)[120:260, 130:270].mean()  # noqa: E731
    assert dark(edged) > 0.005 and dark(plain) < 0.0005  # 1-px black lines 40 px apart


def test_edges_only_where_cells_can_be_seen():
    from sphcvt.plot.grid_pictures import EDGE_MIN_PIXELS, cell_spacing_rad, globe_cell_pixels

    def fake(n):
        d = cell_spacing_rad(n)
        return SimpleNamespace(n_cells=n, radius=2.0, fields={"dcEdge": np.full(3 * n, 2.0 * d)})

    assert globe_cell_pixels(fake(642), (1000, 1000)) > 25  # thick black edges
    assert globe_cell_pixels(fake(40962), (1000, 1000)) > EDGE_MIN_PIXELS  # the demo: drawn
    assert globe_cell_pixels(fake(655362), (1000, 1000)) < EDGE_MIN_PIXELS  # 30 km: not
    assert globe_cell_pixels(fake(40962), (300, 300)) < EDGE_MIN_PIXELS


# ------------------------------------------------------------------------------ item 10: map
def test_lonlat_map_has_no_seams():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from sphcvt.plot.grid_pictures import lonlat_map_figure

    m = small_mesh(3)
    fig = lonlat_map_figure(m, values=np.full(m.n_cells, 7.0), edges=False, dpi=100)
    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(100)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., :3].astype(int)
    box = fig.axes[0].get_window_extent()
    H = img.shape[0]
    inner = img[int(H - box.y1) + 3:int(H - box.y0) - 3, int(box.x0) + 3:int(box.x1) - 3]
    fill = np.median(inner.reshape(-1, 3), axis=0)
    lighter = (inner - fill).max(axis=2) > 12  # seams show the white background through
    assert lighter.mean() < 1e-3, lighter.mean()


# ------------------------------------------------------------------------------ item 10: histograms
def test_histograms_start_where_the_data_start():
    from sphcvt.grids.quality import quality_fields
    from sphcvt.plot.grid_pictures import cell_width_km, quality_histograms_figure

    m = small_mesh(3)
    width = small_grid(3).width
    fig = quality_histograms_figure(m, width=width)
    q = quality_fields(m)
    data = [q["cellQuality"], q["triangleAngleQuality"], None,
            cell_width_km(m) / width.at_points(m.cell_xyz)]
    for ax, x in zip(fig.axes, data):
        assert ax.get_yscale() == "log"  # the few worst cells stay visible
        if x is None:
            continue
        lo, hi = float(x.min()), float(x.max())
        left = ax.get_xlim()[0]
        assert lo - 0.03 * (hi - lo) <= left <= lo, (left, lo, hi)
        assert f"min {lo:.4f}" in ax.get_xlabel()


# ------------------------------------------------------------------------------ item 10: Fig. 5.3
def _rows(values):
    return [{"family": fam, "degree": n, "w_max": wmax, "w_min": 2.0 - wmax, "k": (n + 1) ** 2}
            for fam, series in values.items() for n, wmax in enumerate(series, start=1)]


def test_figure_5_3_says_what_is_off_scale():
    from sphcvt.plot.section5 import STYLE, figure_5_3_figure

    rows = _rows({"ccvt": [1.1, 1.2, 1.15, 1.2], "fibonacci": [1.3, 4.0, 1.2, 1.3]})
    fig = figure_5_3_figure(rows)
    notes = [t.get_text() for ax in fig.axes for t in ax.texts if "off scale" in t.get_text()]
    assert len(notes) == 1  # only the panel holding the Fibonacci points
    assert STYLE["fibonacci"][0] in notes[0] and "n = 2" in notes[0]
    assert STYLE["ccvt"][0] not in notes[0]
    clean = figure_5_3_figure(_rows({"ccvt": [1.1, 1.2, 1.15, 1.2]}))
    assert not [t for ax in clean.axes for t in ax.texts if "off scale" in t.get_text()]


def test_colormap_has_no_chroma_steps():
    from sphcvt.plot.colours import perceptual_colormap, srgb_to_oklab

    lab = srgb_to_oklab(perceptual_colormap()(np.linspace(0.0, 1.0, 256))[:, :3])
    chroma = np.hypot(lab[:, 1], lab[:, 2])
    assert np.abs(np.diff(chroma)).max() < 2e-3  # was 0.012: visible bands in the bar
    assert (np.diff(lab[:, 0]) > 0).all()
