"""Off-screen globes of spherical Voronoi diagrams with pyvista.

:func:`render_globe` draws the cells of a :class:`~sphcvt.sphere.voronoi.SphereVoronoi` as
patches on the sphere, coloured by per-cell scalars through a colormap (e.g. the cell width of
a climate grid) or by given RGB colours (e.g. :func:`sphcvt.plot.colours.cell_colors`), with the
Voronoi edges drawn as great-circle arcs, and saves a PNG.  :func:`render_globes` lays several
globes out in a grid of subplots.

Every cell is the fan of spherical triangles (generator, v_j, v_{j+1}); each fan triangle is
subdivided ``subdivisions`` times and its points projected to the sphere, so large cells are
drawn curved rather than as flat chords.  The camera uses a parallel projection looking at the
centre from longitude/latitude ``view``; at ``zoom = 1`` the globe's diameter is 1/1.05 of the
panel height.

Rendering is off screen (``pyvista.OFF_SCREEN = True``).  On a machine without a display VTK
needs EGL or OSMesa; on Debian: ``apt-get install libegl1 libgl1-mesa-dri``.  Without a display
(no ``DISPLAY`` / ``WAYLAND_DISPLAY``) the render window is asked for EGL (else OSMesa) directly
through VTK's ``VTK_DEFAULT_OPENGL_WINDOW``, so VTK does not first try X and print its "bad X
server connection" warning; a value the user set is left alone.
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass

import numpy as np

__all__ = ["GlobeLayer", "globe_mesh", "edge_mesh", "render_globe", "render_globes",
           "camera_vectors", "globe_frame", "headless_window_class", "MARGIN", "BAR_BAND",
           "TITLE_BAND"]

#: half the panel height, in sphere radii, at zoom 1
MARGIN = 1.05

#: share of a panel's height kept below the globe for its colour bar (when it has one)
BAR_BAND = 0.16
#: share of a panel's height kept above the globe for its title (when it has one)
TITLE_BAND = 0.07


def globe_frame(*, title: bool, bar: bool) -> tuple[float, float]:
    """Where the globe sits in a panel: ``(centre, height)`` as shares of the panel height.

    Without a title or colour bar the globe is centred (``(0.5, 1.0)``); a title takes
    :data:`TITLE_BAND` at the top and a colour bar :data:`BAR_BAND` at the bottom, and the
    globe is drawn in what is left (with the same 5 % margin), so neither covers it.
    """
    bottom = BAR_BAND if bar else 0.0
    height = 1.0 - bottom - (TITLE_BAND if title else 0.0)
    return bottom + height / 2.0, height


def _auto_subdivisions(diagram) -> int:
    """Subdivisions so that drawn pieces span at most ~4 degrees (1 for fine grids)."""
    z = diagram.points[diagram.cell_index] / diagram.radius
    v = diagram.unit_vertices[diagram.cell_vertices]
    cos_min = float(np.min(np.einsum("ij,ij->i", z, v))) if len(v) else 1.0
    widest = np.degrees(np.arccos(np.clip(cos_min, -1.0, 1.0)))
    return int(np.clip(np.ceil(widest / 4.0), 1, 16))


def _check_diagram(diagram) -> None:
    from ..sphere.voronoi import SphereVoronoi

    if not isinstance(diagram, SphereVoronoi):
        raise TypeError(f"diagram must be a SphereVoronoi, got {type(diagram).__name__}")


def _barycentric(s: int) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric nodes ``(p, 3)`` and small triangles ``(s^2, 3)`` of an s-times split triangle."""
    ij = [(i, j) for i in range(s + 1) for j in range(s + 1 - i)]
    index = {t: k for k, t in enumerate(ij)}
    nodes = np.array([[s - i - j, i, j] for i, j in ij], dtype=float) / s
    tris = []
    for i in range(s):
        for j in range(s - i):
            tris.append([index[(i, j)], index[(i + 1, j)], index[(i, j + 1)]])
            if i + j < s - 1:
                tris.append([index[(i + 1, j)], index[(i + 1, j + 1)], index[(i, j + 1)]])
    return nodes, np.array(tris, dtype=np.int64)


def globe_mesh(diagram, *, subdivisions: int | None = None):
    """The cells of ``diagram`` as a triangulated surface on the sphere.

    Parameters
    ----------
    diagram : SphereVoronoi
        The diagram.
    subdivisions : int, optional
        Splits of every fan triangle's sides (default: enough for pieces of at most ~4
        degrees, so 1 for fine grids).

    Returns
    -------
    pyvista.PolyData
        Triangles on the sphere with the cell array ``"cell_id"`` (the Voronoi cell of each
        triangle) and point normals.
    """
    import pyvista as pv

    _check_diagram(diagram)
    n = diagram.n_cells
    s = _auto_subdivisions(diagram) if subdivisions is None else int(subdivisions)
    if s < 1:
        raise ValueError(f"subdivisions must be >= 1, got {subdivisions}")
    R = diagram.radius
    owner = diagram.cell_index
    va = diagram.cell_vertices
    vb = diagram.cell_vertices[diagram.next_position]
    if s == 1:  # shared points: generators, then Voronoi vertices
        pts = np.vstack([diagram.points, diagram.vertices])
        tri = np.stack([owner, n + va, n + vb], axis=1)
    else:
        z = diagram.points[owner] / R
        a = diagram.unit_vertices[va]
        b = diagram.unit_vertices[vb]
        bary, small = _barycentric(s)
        p = (bary[None, :, 0, None] * z[:, None] + bary[None, :, 1, None] * a[:, None]
             + bary[None, :, 2, None] * b[:, None])  # (nc, nodes, 3)
        p /= np.linalg.norm(p, axis=2, keepdims=True)
        pts = R * p.reshape(-1, 3)
        base = (np.arange(len(owner)) * bary.shape[0])[:, None, None]
        tri = (small[None] + base).reshape(-1, 3)
        owner = np.repeat(owner, len(small))
    faces = np.hstack([np.full((len(tri), 1), 3, dtype=np.int64), tri]).ravel()
    mesh = pv.PolyData(pts, faces)
    mesh.cell_data["cell_id"] = owner
    mesh.point_data["Normals"] = pts / R
    mesh.point_data.active_normals_name = "Normals"
    return mesh


def edge_mesh(diagram, *, segments: int | None = None, lift: float = 1.002):
    """The Voronoi edges as great-circle polylines slightly above the sphere.

    Parameters
    ----------
    diagram : SphereVoronoi
        The diagram.
    segments : int, optional
        Pieces per edge (default: as the mesh subdivisions).
    lift : float
        Radius factor of the lines (> 1 keeps them in front of the surface).

    Returns
    -------
    pyvista.PolyData
        Line cells.
    """
    import pyvista as pv

    _check_diagram(diagram)
    m = _auto_subdivisions(diagram) if segments is None else int(segments)
    if m < 1:
        raise ValueError(f"segments must be >= 1, got {segments}")
    a = diagram.unit_vertices[diagram.edge_vertices[:, 0]]
    b = diagram.unit_vertices[diagram.edge_vertices[:, 1]]
    t = np.linspace(0.0, 1.0, m + 1)
    p = (1 - t)[None, :, None] * a[:, None] + t[None, :, None] * b[:, None]
    norm = np.linalg.norm(p, axis=2, keepdims=True)
    p = np.where(norm > 0, p / np.where(norm > 0, norm, 1.0), a[:, None])
    pts = diagram.radius * lift * p.reshape(-1, 3)
    ne = len(a)
    start = (np.arange(ne) * (m + 1))[:, None] + np.arange(m)[None, :]
    lines = np.stack([np.full(start.size, 2), start.ravel(), start.ravel() + 1], 1).ravel()
    return pv.PolyData(pts, lines=lines)


def camera_vectors(view: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors (toward the camera, screen up, screen right) for a view from lon/lat (deg)."""
    lon, lat = np.radians(view[0]), np.radians(view[1])
    d = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    up = np.array([-np.sin(lat) * np.cos(lon), -np.sin(lat) * np.sin(lon), np.cos(lat)])
    right = np.cross(up, d)
    return d, up, right


@dataclass
class GlobeLayer:
    """What one globe shows (one panel of :func:`render_globes`).

    Attributes
    ----------
    diagram : SphereVoronoi
        The diagram.
    cell_values : (n,) array_like of float, optional
        Per-cell scalars mapped through ``cmap`` (NaN drawn in ``nan_color``).
    cell_colors : (n, 3) array_like, optional
        Per-cell sRGB colours, floats in [0, 1] or uint8; exclusive with ``cell_values``.  With
        neither, cells are ``surface_color``.
    title : str, optional
        Text at the top of the panel.
    scalar_bar_title : str, optional
        Title of the colour bar (cell_values only; a bar is drawn when this is given).
    """

    diagram: object
    cell_values: np.ndarray | None = None
    cell_colors: np.ndarray | None = None
    title: str | None = None
    scalar_bar_title: str | None = None


def _cell_arrays(layer: GlobeLayer) -> tuple[np.ndarray | None, np.ndarray | None]:
    n = layer.diagram.n_cells
    if layer.cell_values is not None and layer.cell_colors is not None:
        raise ValueError("give cell_values or cell_colors, not both")
    values = colors = None
    if layer.cell_values is not None:
        values = np.asarray(layer.cell_values, dtype=float)
        if values.shape != (n,):
            raise ValueError(f"cell_values must have shape ({n},), got {values.shape}")
    if layer.cell_colors is not None:
        c = np.asarray(layer.cell_colors)
        if c.shape != (n, 3):
            raise ValueError(f"cell_colors must have shape ({n}, 3), got {c.shape}")
        if np.issubdtype(c.dtype, np.floating):
            if not np.isfinite(c).all() or c.min() < 0 or c.max() > 1:
                raise ValueError("float cell_colors must lie in [0, 1]")
            c = np.round(c * 255.0).astype(np.uint8)
        elif np.issubdtype(c.dtype, np.integer):
            if c.min() < 0 or c.max() > 255:
                raise ValueError("integer cell_colors must lie in [0, 255]")
            c = c.astype(np.uint8)
        else:
            raise TypeError(f"cell_colors must be numeric, got {c.dtype}")
        colors = c
    return values, colors


def _add_globe(plotter, layer: GlobeLayer, arrays, *, cmap, clim, show_edges: bool, edge_color,
               edge_width: float, show_generators: bool, generator_color, point_size: float,
               surface_color, nan_color, lighting: bool, subdivisions, view, zoom: float,
               text_color, title_size: int | None, panel_size: tuple[int, int]) -> None:
    import pyvista as pv

    values, colors = arrays
    has_bar = values is not None and layer.scalar_bar_title is not None
    centre, height = globe_frame(title=bool(layer.title), bar=has_bar)
    panel_height = panel_size[1]
    mesh = globe_mesh(layer.diagram, subdivisions=subdivisions)
    owner = mesh.cell_data["cell_id"]
    kw = dict(lighting=lighting, show_scalar_bar=False, smooth_shading=lighting)
    if values is not None:
        mesh.cell_data["values"] = values[owner]
        lim = clim
        if lim is None:
            finite = values[np.isfinite(values)]
            lim = (float(finite.min()), float(finite.max())) if len(finite) else (0.0, 1.0)
            if lim[0] == lim[1]:
                lim = (lim[0] - 0.5, lim[1] + 0.5)
        kw.update(scalars="values", cmap=cmap, clim=lim, nan_color=nan_color)
    elif colors is not None:
        mesh.cell_data["rgb"] = colors[owner]
        kw.update(scalars="rgb", rgb=True)
    else:
        kw.update(color=surface_color)
    actor = plotter.add_mesh(mesh, **kw)
    if has_bar:
        _add_colour_bar(plotter, actor, layer.scalar_bar_title, text_color, panel_size)
    if show_edges:
        plotter.add_mesh(edge_mesh(layer.diagram, segments=subdivisions), color=edge_color,
                         line_width=edge_width, lighting=False)
    if show_generators:
        plotter.add_points(pv.PolyData(layer.diagram.points * 1.004), color=generator_color,
                           point_size=point_size, render_points_as_spheres=False,
                           lighting=False)
    if layer.title:
        size = title_size if title_size is not None else max(8, round(0.0105 * panel_height))
        plotter.add_text(layer.title, position="upper_edge", font_size=size, color=text_color)
    d, up, _ = camera_vectors(view)
    R = layer.diagram.radius
    # parallel projection: the panel spans 2 * parallel_scale world units vertically; the globe
    # (radius R) fills ``height`` of it with the margin, centred at ``centre`` from the bottom
    scale = MARGIN * R / (zoom * height)
    focal = -(centre - 0.5) * 2.0 * scale * up  # the panel's centre, in world coordinates
    plotter.camera_position = [tuple(focal + 4.0 * R * d), tuple(focal), tuple(up)]
    plotter.camera.parallel_projection = True
    plotter.camera.parallel_scale = scale
    plotter.camera.clipping_range = (0.5 * R, 8.0 * R)


def _add_colour_bar(plotter, actor, title: str, text_color, panel_size) -> None:
    """A horizontal colour bar in the band below the globe: title above the bar, labels under
    it (VTK's own bar title would sit on the labels)."""
    w, h = panel_size
    bar = plotter.add_scalar_bar(
        title="", mapper=actor.mapper, color=text_color, vertical=False,
        position_x=0.2, position_y=0.012, width=0.6, height=0.095, fmt="%.4g", n_labels=5,
        unconstrained_font_size=True, label_font_size=max(7, round(0.014 * h)))
    bar.SetTextPositionToPrecedeScalarBar()  # labels under the bar
    bar.SetBarRatio(0.45)
    bar.SetTextPad(max(1, round(0.004 * h)))
    text = plotter.add_text(title, position=(w / 2.0, 0.115 * h), color=text_color,
                            font_size=max(7, round(0.0105 * h)))
    text.GetTextProperty().SetJustificationToCentered()


def headless_window_class() -> str | None:
    """The VTK render window to ask for off screen on this machine, or None to let VTK choose.

    None where a display exists (X or Wayland), where ``VTK_DEFAULT_OPENGL_WINDOW`` is set, or
    off Linux; else ``"vtkEGLRenderWindow"`` when libEGL is installed, ``"vtkOSOpenGLRenderWindow"``
    when only OSMesa is.
    """
    if not sys.platform.startswith("linux") or os.environ.get("VTK_DEFAULT_OPENGL_WINDOW"):
        return None
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    import ctypes.util

    if ctypes.util.find_library("EGL"):
        return "vtkEGLRenderWindow"
    if ctypes.util.find_library("OSMesa"):
        return "vtkOSOpenGLRenderWindow"
    return None


@contextlib.contextmanager
def _offscreen_window():
    """Within the block, VTK creates :func:`headless_window_class` windows (env restored after)."""
    cls = headless_window_class()
    if cls is None:
        yield
        return
    os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = cls
    try:
        yield
    finally:
        os.environ.pop("VTK_DEFAULT_OPENGL_WINDOW", None)


def _check_size(size, name: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a pair of ints (width, height), got {size!r}") from None
    if w < 16 or h < 16 or w > 16384 or h > 16384:
        raise ValueError(f"{name} must lie between 16 and 16384 pixels, got {(w, h)}")
    return w, h


def _check_view(view, zoom) -> tuple[tuple[float, float], float]:
    try:
        lon, lat = (float(v) for v in view)
    except (TypeError, ValueError):
        raise TypeError(f"view must be (lon, lat) in degrees, got {view!r}") from None
    if not (np.isfinite(lon) and -90.0 <= lat <= 90.0):
        raise ValueError(f"view latitude must lie in [-90, 90] degrees, got {lat}")
    zoom = float(zoom)
    if not np.isfinite(zoom) or zoom <= 0:
        raise ValueError(f"zoom must be > 0, got {zoom}")
    return (lon, lat), zoom


def _screenshot(plotter, path) -> np.ndarray:
    """Render, save a PNG atomically if ``path``, and return the RGB image."""
    img = plotter.screenshot(return_img=True)
    if path is not None:
        from PIL import Image

        from .._io import atomic_path

        with atomic_path(path, suffix=".png") as tmp:
            Image.fromarray(np.ascontiguousarray(img[..., :3])).save(tmp, format="PNG")
    return np.ascontiguousarray(img[..., :3])


_STYLE_DEFAULTS = dict(cmap="viridis", clim=None, show_edges=True, edge_color="black",
                       edge_width=1.0, show_generators=False, generator_color="black",
                       point_size=4.0, surface_color="lightgray", nan_color="magenta",
                       lighting=True, subdivisions=None, text_color="black", title_size=None)


def render_globe(diagram, *, cell_values=None, cell_colors=None, path=None,
                 window_size=(800, 800), view=(-30.0, 25.0), zoom: float = 1.0,
                 background="white", title: str | None = None,
                 scalar_bar_title: str | None = None, **style) -> np.ndarray:
    """Render one globe off screen; optionally save it as PNG.

    Parameters
    ----------
    diagram : SphereVoronoi
        The diagram to draw.
    cell_values : (n,) array_like of float, optional
        Per-cell scalars (e.g. cell width in km), mapped through ``cmap``.
    cell_colors : (n, 3) array_like, optional
        Per-cell sRGB colours (floats in [0, 1] or uint8).  Exclusive with ``cell_values``.
    path : str or Path, optional
        Write a PNG here (atomically).
    window_size : (int, int)
        Image width and height in pixels.
    view : (float, float)
        Longitude and latitude (degrees) of the point facing the camera.
    zoom : float
        1 fits the globe in the panel with a 5 % margin.
    background : colour
        Background colour.
    title : str, optional
        Text at the top.
    scalar_bar_title : str, optional
        Draw a colour bar with this title (with ``cell_values``).
    **style
        ``cmap`` (name or matplotlib colormap; default "viridis"), ``clim`` (value range),
        ``show_edges`` (True), ``edge_color`` ("black"), ``edge_width`` (1.0),
        ``show_generators`` (False), ``generator_color``, ``point_size``, ``surface_color``,
        ``nan_color``, ``lighting`` (True; False draws the exact colours, unshaded),
        ``subdivisions`` (None: automatic), ``text_color``, ``title_size`` (points; default about 1 % of the panel height).

    Returns
    -------
    (height, width, 3) ndarray of uint8
        The rendered image.
    """
    return render_globes([GlobeLayer(diagram, cell_values, cell_colors, title,
                                     scalar_bar_title)], shape=(1, 1), path=path,
                         panel_size=window_size, view=view, zoom=zoom, background=background,
                         **style)


def render_globes(layers, *, shape: tuple[int, int] | None = None, path=None,
                  panel_size=(500, 500), view=(-30.0, 25.0), zoom: float = 1.0,
                  background="white", views=None, **style) -> np.ndarray:
    """Render several globes in a grid of subplots; optionally save one PNG.

    Parameters
    ----------
    layers : sequence of GlobeLayer or SphereVoronoi
        One per panel, filled row by row (a bare diagram is drawn plain).
    shape : (rows, cols), optional
        Grid; default one row.
    path : str or Path, optional
        Write a PNG here (atomically).
    panel_size : (int, int)
        Width and height of each panel in pixels.
    view, zoom, background, **style
        As for :func:`render_globe`, shared by all panels.
    views : sequence of (lon, lat), optional
        One view per panel instead of ``view``.

    Returns
    -------
    (rows * height, cols * width, 3) ndarray of uint8
    """
    import pyvista as pv

    layers = [lay if isinstance(lay, GlobeLayer) else GlobeLayer(lay) for lay in layers]
    if not layers:
        raise ValueError("layers must not be empty")
    rows, cols = (1, len(layers)) if shape is None else (int(shape[0]), int(shape[1]))
    if rows < 1 or cols < 1 or rows * cols < len(layers):
        raise ValueError(f"shape {shape} has fewer than {len(layers)} panels")
    unknown = set(style) - set(_STYLE_DEFAULTS)
    if unknown:
        raise TypeError(f"unknown style option(s): {', '.join(sorted(unknown))}; known: "
                        f"{', '.join(sorted(_STYLE_DEFAULTS))}")
    opts = {**_STYLE_DEFAULTS, **style}
    w, h = _check_size(panel_size, "panel_size")
    if views is None:
        views = [view] * len(layers)
    if len(views) != len(layers):
        raise ValueError(f"views must have one (lon, lat) per layer ({len(layers)})")
    checked = [_check_view(v, zoom) for v in views]
    arrays = []
    for layer in layers:  # validate everything before a render window is opened
        _check_diagram(layer.diagram)
        arrays.append(_cell_arrays(layer))
    if opts["subdivisions"] is not None and (isinstance(opts["subdivisions"], bool) or int(
            opts["subdivisions"]) != opts["subdivisions"] or opts["subdivisions"] < 1):
        raise ValueError(f"subdivisions must be an int >= 1, got {opts['subdivisions']!r}")
    pv.OFF_SCREEN = True
    with _offscreen_window():
        plotter = pv.Plotter(off_screen=True, shape=(rows, cols),
                             window_size=(cols * w, rows * h), border=False)
        try:
            plotter.set_background(background)
            for k, layer in enumerate(layers):
                plotter.subplot(k // cols, k % cols)
                (v, z) = checked[k]
                _add_globe(plotter, layer, arrays[k], view=v, zoom=z, panel_size=(w, h),
                           **opts)
            return _screenshot(plotter, path)
        finally:
            plotter.close()
