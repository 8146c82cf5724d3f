"""Pictures of climate-model grids: a lon/lat map and an orthographic globe coloured by cell
width, and histograms of the quality measures.

Colours come from :func:`sphcvt.plot.colours.perceptual_colormap` (lightness rising linearly in
Oklab, colour-science), so equal steps of cell width look like equal steps of colour.  Figures
are drawn on matplotlib ``Figure`` objects with the Agg canvas (no global backend state) and
written atomically; the globe uses the pyvista renderer of :mod:`sphcvt.plot.globe`.
"""

from __future__ import annotations

import io
import os

import numpy as np

__all__ = ["cell_polygons_lonlat", "lonlat_map", "lonlat_map_figure", "globe_picture", "globe_cell_pixels",
           "quality_histograms", "quality_histograms_figure", "cell_width_km",
           "cell_spacing_rad", "EDGE_MIN_PIXELS", "draw_coastlines", "region_map"]


def _save_figure(fig, path: str | os.PathLike, dpi: int) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from .._io import atomic_write_bytes

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    atomic_write_bytes(path, buf.getvalue())


#: cell edges are drawn when neighbouring cell centres lie at least this many pixels apart
EDGE_MIN_PIXELS = 6.0


def cell_spacing_rad(n_cells: int) -> float:
    """Distance (radians) between neighbouring centres of ``n_cells`` equal hexagons on the
    unit sphere: ``4π / n = (√3 / 2) d²`` (:func:`sphcvt.grids.resolution.hexagon_area`)."""
    from ..grids.resolution import hexagon_area

    return float(np.sqrt(4.0 * np.pi / max(int(n_cells), 1) / hexagon_area(1.0)))


def _finest_spacing_rad(mesh) -> float:
    """A small cell spacing of ``mesh`` (radians): the 5 % quantile of dcEdge / R."""
    f = mesh.fields
    if "dcEdge" in f and len(f["dcEdge"]):
        return float(np.quantile(np.asarray(f["dcEdge"]), 0.05)) / float(mesh.radius)
    return cell_spacing_rad(mesh.n_cells)


def cell_width_km(mesh) -> np.ndarray:
    """Achieved cell width (km) of each cell: ``gridSpacing`` (mean dcEdge) / 1000."""
    f = mesh.fields
    if "gridSpacing" in f:
        return np.asarray(f["gridSpacing"]) / 1000.0
    from ..grids.quality import quality_fields

    return quality_fields(mesh)["gridSpacing"] / 1000.0


def cell_polygons_lonlat(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Cells as lon/lat polygons (degrees) ready for a ``PolyCollection``.

    Longitudes are unwrapped around each cell centre, so a cell across the antimeridian extends
    beyond ±180; such cells are returned a second time shifted by ∓360.  The two cells holding
    the poles are closed along the pole line.

    Returns
    -------
    polys : (m, k, 2) ndarray of float
        Vertex (lon, lat) of ``m >= nCells`` polygons, padded by repeating the last vertex.
    cell : (m,) ndarray of int64
        The cell of each polygon.
    """
    f = mesh.fields
    n = mesh.n_cells
    voc = f["verticesOnCell"]
    sides = f["nEdgesOnCell"]
    k = voc.shape[1]
    col = np.arange(k)[None, :]
    idx = np.where(col < sides[:, None], voc, voc[np.arange(n), sides - 1][:, None])
    lon_v = (np.degrees(f["lonVertex"]) + 180.0) % 360.0 - 180.0
    lat_v = np.degrees(f["latVertex"])
    lon_c = (np.degrees(f["lonCell"]) + 180.0) % 360.0 - 180.0
    # unwrap along each ring (a cell near a pole may span more than 180 degrees of longitude
    # without containing it), then move the ring next to its centre
    raw = lon_v[idx]
    step = (np.diff(raw, axis=1) + 180.0) % 360.0 - 180.0
    lon = raw[:, :1] + np.concatenate([np.zeros((n, 1)), np.cumsum(step, axis=1)], axis=1)
    mean = lon[:, :].sum(axis=1) / k
    lon += 360.0 * np.round((lon_c - mean) / 360.0)[:, None]
    lat = lat_v[idx]
    polys = np.stack([lon, lat], axis=2)
    cells = np.arange(n)
    # pole cells: the generators nearest to the poles (a Voronoi cell holds its nearest points)
    z = f["zCell"]
    extra_polys, extra_cells = [], []
    for c, pole in ((int(np.argmax(z)), 90.0), (int(np.argmin(z)), -90.0)):
        m = int(sides[c])
        lo, la = lon_v[voc[c, :m]], lat_v[voc[c, :m]]
        turn = ((np.diff(np.concatenate([lo, lo[:1]])) + 180.0) % 360.0 - 180.0).sum()
        if abs(turn) < 180.0:  # the cell does not hold the pole (a regional or culled mesh)
            continue
        order = np.argsort(lo)
        lo, la = lo[order], la[order]
        # where the straight side from the last vertex to the first (+360) meets lon = 180,
        # exactly as the neighbour across that side draws it
        span = lo[0] + 360.0 - lo[-1]
        t_cross = (180.0 - lo[-1]) / span if span > 0 else 0.5
        edge_lat = la[-1] + t_cross * (la[0] - la[-1])
        ring = np.concatenate([[[-180.0, edge_lat]], np.stack([lo, la], 1),
                               [[180.0, edge_lat], [180.0, pole], [-180.0, pole]]])
        if pole < 0:
            ring = ring[::-1]  # counter-clockwise in the lon/lat plane, as the other cells
        pad = max(k, len(ring))
        if pad > polys.shape[1]:
            polys = np.concatenate([polys, np.repeat(polys[:, -1:], pad - polys.shape[1], 1)], 1)
        ring = np.concatenate([ring, np.repeat(ring[-1:], polys.shape[1] - len(ring), 0)])
        polys[c] = ring
    # copies of the cells that cross the antimeridian
    over = polys[:, :, 0].max(axis=1) > 180.0
    under = polys[:, :, 0].min(axis=1) < -180.0
    if over.any():
        p = polys[over].copy()
        p[:, :, 0] -= 360.0
        extra_polys.append(p)
        extra_cells.append(cells[over])
    if under.any():
        p = polys[under].copy()
        p[:, :, 0] += 360.0
        extra_polys.append(p)
        extra_cells.append(cells[under])
    if extra_polys:
        polys = np.concatenate([polys] + extra_polys)
        cells = np.concatenate([cells] + extra_cells)
    return polys, cells


def lonlat_map(mesh, path: str | os.PathLike, *, values: np.ndarray | None = None,
               label: str = "cell width (km)", title: str | None = None, dpi: int = 150,
               edges: bool | None = None, coastlines: bool = True) -> None:
    """:func:`lonlat_map_figure` written as a PNG (atomically) at ``dpi``."""
    fig = lonlat_map_figure(mesh, values=values, label=label, title=title, dpi=dpi,
                            edges=edges, coastlines=coastlines)
    _save_figure(fig, path, dpi)


def lonlat_map_figure(mesh, *, values: np.ndarray | None = None,
                      label: str = "cell width (km)", title: str | None = None, dpi: int = 150,
                      edges: bool | None = None, coastlines: bool = True):
    """A lon/lat map of the cells coloured by ``values`` (default: cell width in km).

    Parameters
    ----------
    mesh : MPASMesh
        The mesh.
    values : (nCells,) array_like of float, optional
        Cell values; default :func:`cell_width_km`.
    label, title : str, optional
        Colour-bar label and title.
    dpi : int, optional
        Resolution the figure is meant for (sets the edge and outline widths).
    edges : bool, optional
        Draw cell edges (default: where the finer cells are at least
        :data:`EDGE_MIN_PIXELS` pixels across on the map).  Without edges every polygon is
        outlined in its own colour, which closes the light seams anti-aliasing leaves between
        neighbouring polygons.
    coastlines : bool, optional
        Draw the built-in coastlines (:func:`draw_coastlines`).
    """
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    from .colours import perceptual_colormap

    vals = cell_width_km(mesh) if values is None else np.asarray(values, dtype=float)
    if vals.shape != (mesh.n_cells,):
        raise ValueError(f"values must have shape ({mesh.n_cells},), got {vals.shape}")
    polys, cells = cell_polygons_lonlat(mesh)
    fig = Figure(figsize=(10, 5.4))
    ax = fig.add_subplot(1, 1, 1)
    if edges is None:  # the axes span ~0.74 of the figure width for 360 degrees of longitude
        px_per_rad = 0.74 * 10.0 * dpi / (2.0 * np.pi)
        edges = _finest_spacing_rad(mesh) * px_per_rad >= EDGE_MIN_PIXELS
    lo, hi = float(vals.min()), float(vals.max())
    if hi - lo < 1e-9 * max(abs(hi), 1.0):
        lo, hi = lo - 0.5, hi + 0.5
    # without edges: each polygon outlined in its own colour (1 px), so anti-aliased
    # neighbours leave no light seams (moire) between them
    coll = PolyCollection(polys, array=vals[cells], cmap=perceptual_colormap(),
                          edgecolors=(0.15, 0.15, 0.15, 0.6) if edges else "face",
                          linewidths=0.25 if edges else 72.0 / dpi, antialiased=True)
    coll.set_clim(lo, hi)
    ax.add_collection(coll)
    if coastlines:
        draw_coastlines(ax)
    ax.set_xlim(-180, 180)
    ax.set_ylim(-90, 90)
    ax.set_aspect("equal")
    ax.set_xticks(np.arange(-180, 181, 60))
    ax.set_yticks(np.arange(-90, 91, 30))
    ax.set_xlabel("longitude (degrees)")
    ax.set_ylabel("latitude (degrees)")
    ax.set_title(title or f"{mesh.n_cells} cells")
    fig.colorbar(coll, ax=ax, label=label, shrink=0.8)
    fig.tight_layout()
    return fig


def globe_cell_pixels(mesh, size=(1000, 1000)) -> float:
    """Distance in pixels between neighbouring fine cells at the centre of the disc drawn by
    :func:`globe_picture` at ``size`` (with its title and colour bar)."""
    from .globe import MARGIN, globe_frame

    radius_px = globe_frame(title=True, bar=True)[1] * int(size[1]) / 2.0 / MARGIN
    return _finest_spacing_rad(mesh) * radius_px


def globe_picture(mesh, path: str | os.PathLike, *, values: np.ndarray | None = None,
                  label: str = "cell width (km)", view: tuple[float, float] = (-60.0, 20.0),
                  size: tuple[int, int] = (1000, 1000), diagram=None, title: str | None = None,
                  **style) -> None:
    """An orthographic globe of the cells coloured by ``values`` (default cell width, km), PNG.

    Rendered off-screen with :func:`sphcvt.plot.globe.render_globe` (pyvista), with the
    perceptually uniform colormap of :func:`sphcvt.plot.colours.perceptual_colormap`.

    Parameters
    ----------
    mesh : MPASMesh
        The mesh.
    path : str or path
        Output PNG (written atomically by the renderer).
    values : (nCells,) array_like, optional
        Cell values; default :func:`cell_width_km`.
    label : str, optional
        Colour-bar title.
    view : (lon, lat), optional
        Point of the globe facing the camera (degrees).
    size : (int, int), optional
        Image size in pixels.
    diagram : SphereVoronoi, optional
        The diagram of the mesh's cell centres (rebuilt when not given).
    title : str, optional
        Text above the globe (default: the number of cells).
    **style
        Passed on to the renderer (e.g. ``show_edges``, ``edge_width``).  Edges are drawn by
        default where the finer cells are at least :data:`EDGE_MIN_PIXELS` pixels across at
        the centre of the disc.
    """
    from ..sphere.voronoi import SphereVoronoi
    from .colours import perceptual_colormap
    from .globe import render_globe

    vals = cell_width_km(mesh) if values is None else np.asarray(values, dtype=float)
    if vals.shape != (mesh.n_cells,):
        raise ValueError(f"values must have shape ({mesh.n_cells},), got {vals.shape}")
    if diagram is None:
        diagram = SphereVoronoi(mesh.cell_xyz, radius=mesh.radius, check_duplicates=False)
    if title is None:
        title = f"{mesh.n_cells} cells"
    spacing_px = globe_cell_pixels(mesh, size)
    style.setdefault("cmap", perceptual_colormap())
    style.setdefault("show_edges", spacing_px >= EDGE_MIN_PIXELS)
    # thin grey edges on small cells, so the colours still read; black on large ones
    style.setdefault("edge_color", (0.1, 0.1, 0.1) if spacing_px > 25 else (0.3, 0.3, 0.3))
    style.setdefault("edge_width", 1.0)
    style.setdefault("lighting", False)  # exact colours: shading would break the uniform scale
    style.setdefault("coastlines", True)  # the built-in coastlines (sphcvt.grids.land)
    style.setdefault("coastline_color", (0.55, 0.0, 0.25))
    lo, hi = float(vals.min()), float(vals.max())
    if hi - lo < 1e-9 * max(abs(hi), 1.0):
        lo, hi = lo - 0.5, hi + 0.5
    style.setdefault("clim", (lo, hi))
    render_globe(diagram, cell_values=vals, path=path, window_size=size, view=view,
                 scalar_bar_title=label, title=title, **style)


def _short(v: float) -> str:
    """4 decimals below 10 (0.99998 must not read as 1), 1 decimal below 10^4."""
    return f"{v:.4f}" if abs(v) < 10 else f"{v:.1f}" if abs(v) < 1e4 else f"{v:.4g}"


def quality_histograms(mesh, path: str | os.PathLike, *, width=None, dpi: int = 130) -> None:
    """:func:`quality_histograms_figure` written as a PNG (atomically)."""
    _save_figure(quality_histograms_figure(mesh, width=width), path, dpi)


def quality_histograms_figure(mesh, *, width=None):
    """Histograms of cellQuality, triangleAngleQuality, the largest triangle angles and the
    achieved / target cell width (when ``width`` is given), PNG.

    Counts are on a log scale, so that the few worst cells (pentagons, the transition zone of
    a refined grid), which are what matters for a model, show as bars instead of vanishing
    beside the thousands of good ones; each axis starts where its data start, and the extremes
    are written in the panel.  Dashed lines mark the references: 90 degrees (obtuse
    triangles) and the ratio 1.
    """
    from matplotlib.figure import Figure

    from ..grids.quality import quality_fields, triangle_angles
    from .colours import qualitative_palette

    f = mesh.fields
    q = quality_fields(mesh) if "cellQuality" not in f else f
    X = mesh.cell_xyz / mesh.radius
    cov = f["cellsOnVertex"]
    ang = np.degrees(triangle_angles(X[cov[:, 0]], X[cov[:, 1]], X[cov[:, 2]]).max(axis=1))
    panels = [("cellQuality (min/max dvEdge)", q["cellQuality"], None, "cells"),
              ("triangleAngleQuality (min/max angle)", q["triangleAngleQuality"], None,
               "triangles"),
              ("largest Delaunay angle (degrees)", ang, 90.0, "triangles")]
    if width is not None:
        target = width.at_points(mesh.cell_xyz)
        panels.append(("achieved / target cell width", cell_width_km(mesh) / target, 1.0,
                       "cells"))
    else:
        panels.append(("cell width (km)", cell_width_km(mesh), None, "cells"))
    colours = qualitative_palette(len(panels), lightness=0.62, chroma=0.12)
    fig = Figure(figsize=(10, 7))
    for i, ((name, data, ref, unit), colour) in enumerate(zip(panels, colours)):
        ax = fig.add_subplot(2, 2, i + 1)
        data = np.asarray(data, dtype=float)
        data = data[np.isfinite(data)]
        lo, hi = float(data.min()), float(data.max())
        span = hi - lo if hi > lo else max(abs(hi), 1.0) * 0.01
        ax.hist(data, bins=np.linspace(lo, lo + span, 61), color=colour, edgecolor="none",
                log=True)
        left, right = lo - 0.02 * span, lo + 1.02 * span
        if ref is not None:
            left, right = min(left, ref - 0.02 * span), max(right, ref + 0.02 * span)
            ax.axvline(ref, color="0.2", lw=0.8, ls="--")
            if ref == 90.0:
                ax.text(ref, 0.98, "obtuse ", transform=ax.get_xaxis_transform(), ha="right",
                        va="top", fontsize=8, color="0.2")
        ax.set_xlim(left, right)
        ax.set_ylim(0.7, 2.5 * ax.get_ylim()[1])
        ax.set_xlabel(f"{name}\nmin {_short(lo)}, max {_short(hi)}")
        ax.set_ylabel(f"{unit} (log scale)")
    fig.suptitle(f"mesh quality, {mesh.n_cells} cells")
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------- coastlines, regions
def draw_coastlines(ax, *, shift: float = 0.0, color=(0.05, 0.05, 0.05), linewidth: float = 0.5,
                    **kw) -> None:
    """Draw the built-in coastlines (:func:`sphcvt.grids.land.coastlines`) on a lon/lat axes.

    Parameters
    ----------
    ax : matplotlib Axes
        Axes in longitude (degrees east) / latitude (degrees).
    shift : float, optional
        Centre longitude of the axes: coastlines are drawn in ``[shift - 180, shift + 180)``.
    """
    from matplotlib.collections import LineCollection

    from ..grids.land import coastlines

    xy = coastlines().astype(float)
    lon = (xy[:, 0] - shift + 180.0) % 360.0 - 180.0 + shift
    lat = xy[:, 1]
    # split at the NaN separators and where a line jumps across the map's edge
    jump = np.abs(np.diff(lon)) > 180.0
    breaks = np.isnan(lon)
    breaks[1:] |= jump
    seg_id = np.cumsum(breaks)
    good = ~np.isnan(lon)
    lines = [np.stack([lon[good & (seg_id == k)], lat[good & (seg_id == k)]], 1)
             for k in np.unique(seg_id[good])]
    lines = [ln for ln in lines if len(ln) > 1]
    ax.add_collection(LineCollection(lines, colors=[color], linewidths=linewidth, zorder=3, **kw))


def _region_extent(mesh) -> tuple[float, float, float, float, float]:
    """(centre lon, lon_min, lon_max, lat_min, lat_max) framing the cells, dateline-safe."""
    lon = np.degrees(mesh.fields["lonCell"])
    lat = np.degrees(mesh.fields["latCell"])
    z = np.exp(1j * np.radians(lon))
    centre = float(np.degrees(np.angle(z.mean()))) if abs(z.mean()) > 1e-6 else 0.0
    rel = (lon - centre + 180.0) % 360.0 - 180.0
    pad = 2.0
    lo, hi = rel.min() - pad, rel.max() + pad
    if hi - lo > 300.0 or lat.max() > 88.0 or lat.min() < -88.0:
        centre, lo, hi = 0.0, -180.0, 180.0  # (nearly) global or polar: the whole map
    return centre, centre + lo, centre + hi, max(-90.0, lat.min() - pad), min(90.0, lat.max() + pad)


def region_map(mesh, path: str | os.PathLike, *, title: str | None = None, dpi: int = 150,
               coastlines: bool = True) -> None:
    """A lon/lat map of a regional or culled mesh with its boundary layers coloured, PNG.

    Regional meshes are coloured by ``bdyMaskCell`` (0 inside, 1-5 relaxation, 6-7 specified:
    distinct colours per layer), culled meshes by ``boundaryCell`` (the cells on the new
    boundary); the view frames the cells (across the dateline too) and carries the built-in
    coastlines.
    """
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    from .colours import qualitative_palette

    f = mesh.fields
    if "bdyMaskCell" in f:
        cls = np.asarray(f["bdyMaskCell"], dtype=int)
        names = ["inside"] + [f"relaxation {k}" for k in range(1, 6)] + \
            [f"specified {k}" for k in (6, 7)]
    else:
        if "boundaryCell" in f:
            cls = np.asarray(f["boundaryCell"], dtype=int)
        else:
            from ..grids.subset import boundary_fields

            cls = boundary_fields(mesh)["boundaryCell"]
        names = ["interior", "boundary cell"]
    k = max(int(cls.max()) + 1, 2)
    palette = [(0.86, 0.88, 0.90)] + [tuple(c) for c in qualitative_palette(
        max(k - 1, 1), lightness=0.62, chroma=0.14)]
    cmap = ListedColormap(palette[:k])
    centre, lon0, lon1, lat0, lat1 = _region_extent(mesh)
    polys, cells = cell_polygons_lonlat(mesh)
    # move the polygons next to the map's centre longitude
    if centre != 0.0:
        shift_poly = np.round((polys[:, :, 0].mean(axis=1) - centre) / 360.0) * 360.0
        polys = polys.copy()
        polys[:, :, 0] -= shift_poly[:, None]
    fig = Figure(figsize=(10, 6))
    ax = fig.add_subplot(1, 1, 1)
    coll = PolyCollection(polys, array=cls[cells].astype(float), cmap=cmap,
                          edgecolors=(0.2, 0.2, 0.2, 0.6) if mesh.n_cells <= 30000 else "face",
                          linewidths=0.2)
    coll.set_clim(-0.5, k - 0.5)
    ax.add_collection(coll)
    if coastlines:
        draw_coastlines(ax, shift=centre)
    ax.set_xlim(lon0, lon1)
    ax.set_ylim(lat0, lat1)
    ax.set_aspect(1.0 / max(np.cos(np.radians(0.5 * (lat0 + lat1))), 0.2))
    ax.set_xlabel("longitude (degrees)")
    ax.set_ylabel("latitude (degrees)")
    ax.set_title(title or f"{mesh.n_cells} cells")
    present = sorted(set(np.unique(cls).tolist()))
    ax.legend(handles=[Patch(facecolor=palette[i], edgecolor="0.3", label=names[i])
                       for i in present if i < len(names)], loc="upper right", fontsize=7,
              framealpha=0.85)
    fig.tight_layout()
    _save_figure(fig, path, dpi)
