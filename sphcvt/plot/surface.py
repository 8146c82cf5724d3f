"""Off-screen pictures of restricted Voronoi diagrams (torus, developable patch, meshes) with
pyvista.

:func:`render_surface` draws the cells of a :class:`~sphcvt.tessellation.rvd.RestrictedVoronoi`
as coloured patches (by default a proper colouring of the cell adjacency with the
colour-science palette of :func:`sphcvt.plot.colours.cell_colors`, or per-cell scalars through
a colormap), the cell boundaries as lines and the generators as dots, and saves a PNG.
:func:`render_surfaces` lays several diagrams out in a grid of panels (Figs. 4.2 and 4.3 of
Du, Gunzburger & Ju 2003).  On an analytic surface the pieces' corners are drawn at their
closest points on the exact surface.  Lines and dots are drawn with VTK's coincident-topology
offset, so they sit on the cells without being lifted off the surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SurfaceLayer", "cells_mesh", "boundary_lines", "render_surface", "render_surfaces"]


@dataclass
class SurfaceLayer:
    """One panel: a diagram with optional per-cell scalars or colours and a title."""

    diagram: object
    cell_values: np.ndarray | None = None
    cell_colors: np.ndarray | None = None
    title: str | None = None


def _check_diagram(diagram) -> None:
    from ..tessellation.rvd import RestrictedVoronoi

    if not isinstance(diagram, RestrictedVoronoi):
        raise TypeError(f"diagram must be a RestrictedVoronoi (surface.tessellate(points)), "
                        f"got {type(diagram).__name__}")


def _corners(diagram) -> np.ndarray:
    v = diagram.pieces.vertices
    surface = diagram.surface
    return surface.project(v) if getattr(surface, "mapped", False) else v


def cells_mesh(diagram):
    """A :class:`pyvista.PolyData` of the pieces (one polygon each) with cell data ``"cell"``
    (the generator of each piece)."""
    import pyvista as pv

    p = diagram.pieces
    sizes = p.sizes
    faces = np.empty(len(sizes) + int(sizes.sum()), dtype=np.int64)
    starts = np.cumsum(np.r_[0, sizes[:-1] + 1])
    faces[starts] = sizes
    mask = np.ones(len(faces), dtype=bool)
    mask[starts] = False
    faces[mask] = np.arange(int(sizes.sum()))
    corners = _corners(diagram)
    mesh = pv.PolyData(corners, faces=faces)
    mesh.cell_data["cell"] = p.cell
    normal = getattr(diagram.surface, "normal", None)
    if normal is not None:  # the exact surface's normals: smooth shading across the pieces
        mesh.point_data["Normals"] = normal(corners)
        mesh.point_data.active_normals_name = "Normals"
    return mesh


def boundary_lines(diagram):
    """A :class:`pyvista.PolyData` of the cell boundaries (bisector edges, each once) and of
    the surface's own boundary."""
    import pyvista as pv

    from ..tessellation.rvd import _edge_rows, _next_corner

    p = diagram.pieces
    owner = p.cell[np.repeat(np.arange(p.n_pieces), p.sizes)]
    nxt = _next_corner(p.ptr)
    keep = (p.labels >= 0) & (p.labels > owner)
    a = np.flatnonzero(keep)
    b = nxt[a]
    rows = _edge_rows(p.ptr, p.labels, p.triangle, diagram.surface.rvd_mesh().adjacency, 1)
    a = np.concatenate([a, rows[:, 1]])
    b = np.concatenate([b, rows[:, 2]])
    pts = _corners(diagram)
    lines = np.column_stack([np.full(len(a), 2), a, b]).ravel()
    return pv.PolyData(pts, lines=lines)


def _view_vectors(view: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    lon, lat = np.radians(view[0]), np.radians(view[1])
    d = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    up = np.array([0.0, 0.0, 1.0]) - d * d[2]
    if np.linalg.norm(up) < 1e-9:
        up = np.array([0.0, 1.0, 0.0])
    return d, up / np.linalg.norm(up)


_STYLE = dict(cmap="viridis", clim=None, edge_color="black", edge_width=1.0,
              show_generators=True, generator_color="black", point_size=5.0,
              lighting=True, text_color="black", title_size=None)


def _add_panel(plotter, layer: SurfaceLayer, *, view, zoom, panel_size, cmap, clim,
               edge_color, edge_width, show_generators, generator_color, point_size, lighting,
               text_color, title_size) -> None:
    import pyvista as pv

    from .colours import cell_colors

    d = layer.diagram
    mesh = cells_mesh(d)
    cell = mesh.cell_data["cell"]
    if layer.cell_values is not None:
        vals = np.asarray(layer.cell_values, dtype=float)
        mesh.cell_data["value"] = vals[cell]
        plotter.add_mesh(mesh, scalars="value", cmap=cmap, clim=clim, lighting=lighting,
                         show_scalar_bar=False)
    else:
        rgb = layer.cell_colors if layer.cell_colors is not None else cell_colors(d)
        rgb = np.asarray(rgb, dtype=float)
        if rgb.max() > 1.0:
            rgb = rgb / 255.0
        mesh.cell_data["rgb"] = (np.clip(rgb[cell], 0, 1) * 255).astype(np.uint8)
        plotter.add_mesh(mesh, scalars="rgb", rgb=True, lighting=lighting)
    plotter.add_mesh(boundary_lines(d), color=edge_color, line_width=edge_width, lighting=False)
    if show_generators:
        plotter.add_points(pv.PolyData(np.asarray(d.points, dtype=float)), color=generator_color,
                           point_size=point_size, render_points_as_spheres=True, lighting=False)
    if layer.title:
        h = panel_size[1]
        size = title_size if title_size is not None else max(8, round(0.022 * h))
        plotter.add_text(layer.title, position="upper_edge", font_size=size, color=text_color)
    lo, hi = d.surface.bounding_box()
    centre = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    direction, up = _view_vectors(view)
    right = np.cross(up, direction)
    box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                    for z in (lo[2], hi[2])]) - centre
    w, h = panel_size
    half = max(np.abs(box @ up).max(), np.abs(box @ right).max() * h / w)
    plotter.camera_position = [tuple(centre + 4.0 * radius * direction), tuple(centre),
                               tuple(up)]
    plotter.camera.parallel_projection = True
    plotter.camera.parallel_scale = 1.08 * half / zoom
    plotter.camera.clipping_range = (0.5 * radius, 10.0 * radius)


def render_surfaces(layers, *, shape: tuple[int, int] | None = None, path=None,
                    panel_size=(600, 500), view=(-60.0, 35.0), zoom: float = 1.0,
                    background="white", views=None, **style) -> np.ndarray:
    """Render restricted Voronoi diagrams in a grid of panels off screen; optionally save a PNG.

    Parameters
    ----------
    layers : sequence of SurfaceLayer or RestrictedVoronoi
        One per panel, row by row.
    shape : (rows, cols), optional
        The grid (default one row).
    path : str or Path, optional
        Write a PNG here (atomically).
    panel_size : (int, int)
        Width and height of each panel, pixels.
    view : (float, float)
        Azimuth and elevation (degrees) of the camera seen from the surface's centre.
    zoom : float
        1 fits the bounding box's sphere in the panel.
    background : colour
    views : sequence of (float, float), optional
        One view per panel.
    **style
        ``cmap``, ``clim``, ``edge_color``, ``edge_width``, ``show_generators`` (True),
        ``generator_color``, ``point_size``, ``lighting``, ``text_color``, ``title_size``.

    Returns
    -------
    (rows * height, cols * width, 3) ndarray of uint8
    """
    import pyvista as pv
    import vtk

    from .globe import _check_size, _offscreen_window, _screenshot

    layers = [lay if isinstance(lay, SurfaceLayer) else SurfaceLayer(lay) for lay in layers]
    if not layers:
        raise ValueError("layers must not be empty")
    for layer in layers:
        _check_diagram(layer.diagram)
    rows, cols = (1, len(layers)) if shape is None else (int(shape[0]), int(shape[1]))
    if rows < 1 or cols < 1 or rows * cols < len(layers):
        raise ValueError(f"shape {shape} has fewer than {len(layers)} panels")
    unknown = set(style) - set(_STYLE)
    if unknown:
        raise TypeError(f"unknown style option(s): {', '.join(sorted(unknown))}; known: "
                        f"{', '.join(sorted(_STYLE))}")
    opts = {**_STYLE, **style}
    w, h = _check_size(panel_size, "panel_size")
    views = [view] * len(layers) if views is None else list(views)
    if len(views) != len(layers):
        raise ValueError(f"views must have one (azimuth, elevation) per layer ({len(layers)})")
    zoom = float(zoom)
    if not np.isfinite(zoom) or zoom <= 0:
        raise ValueError(f"zoom must be > 0, got {zoom}")
    vtk.vtkMapper.SetResolveCoincidentTopologyToPolygonOffset()
    pv.OFF_SCREEN = True
    with _offscreen_window():
        plotter = pv.Plotter(off_screen=True, shape=(rows, cols),
                             window_size=(cols * w, rows * h), border=False)
        try:
            plotter.set_background(background)
            for k, layer in enumerate(layers):
                plotter.subplot(k // cols, k % cols)
                _add_panel(plotter, layer, view=views[k], zoom=zoom, panel_size=(w, h), **opts)
            return _screenshot(plotter, path)
        finally:
            plotter.close()


def render_surface(diagram, *, cell_values=None, cell_colors=None, path=None,
                   window_size=(800, 650), view=(-60.0, 35.0), zoom: float = 1.0,
                   background="white", title: str | None = None, **style) -> np.ndarray:
    """Render one restricted Voronoi diagram (see :func:`render_surfaces`)."""
    return render_surfaces([SurfaceLayer(diagram, cell_values, cell_colors, title)],
                           shape=(1, 1), path=path, panel_size=window_size, view=view,
                           zoom=zoom, background=background, **style)
