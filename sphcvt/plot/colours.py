"""Perceptually uniform colours (colour-science) and map colourings of Voronoi cells.

* :func:`qualitative_palette` -- ``k`` colours of equal Oklab lightness and chroma, equally
  spaced in hue, so that no colour stands out and all pairs are about equally distinct.
* :func:`perceptual_colormap` -- a sequential colormap with lightness rising linearly in Oklab
  (for per-cell scalars such as the cell width); ``"viridis"`` is a good alternative.
* :func:`color_cells` -- a proper colouring of the cell adjacency graph (neighbouring cells get
  different classes), computed without a loop over cells: Jones-Plassmann rounds with random
  priorities, each colouring an independent set with the smallest class free among its
  coloured neighbours.  Planar Voronoi graphs typically need 4-6 classes.
* :func:`cell_colors` -- the two combined: an ``(n, 3)`` sRGB array for a diagram.
"""

from __future__ import annotations

import numbers

import numpy as np

from .._validate import as_generator, positive_int

__all__ = ["qualitative_palette", "perceptual_colormap", "color_cells", "is_proper_coloring",
           "cell_colors", "oklab_to_srgb", "srgb_to_oklab"]


def oklab_to_srgb(lab: np.ndarray) -> np.ndarray:
    """Oklab ``(..., 3)`` to (unclipped) sRGB in [0, 1] via colour-science."""
    import colour

    return np.asarray(colour.XYZ_to_sRGB(colour.Oklab_to_XYZ(np.asarray(lab, dtype=float))))


def srgb_to_oklab(rgb: np.ndarray) -> np.ndarray:
    """sRGB ``(..., 3)`` in [0, 1] to Oklab via colour-science."""
    import colour

    return np.asarray(colour.XYZ_to_Oklab(colour.sRGB_to_XYZ(np.asarray(rgb, dtype=float))))


def _in_gamut(rgb: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    return np.all((rgb >= -eps) & (rgb <= 1 + eps), axis=-1)


def qualitative_palette(k: int, *, lightness: float = 0.78, chroma: float = 0.11,
                        hue_offset: float = 25.0) -> np.ndarray:
    """``k`` colours of equal perceived lightness and chroma, equally spaced in Oklch hue.

    Parameters
    ----------
    k : int
        Number of colours (>= 1).
    lightness : float
        Oklab lightness L in (0, 1).
    chroma : float
        Oklch chroma (>= 0); reduced per colour, if needed, to stay inside the sRGB gamut
        (the lightness is kept).
    hue_offset : float
        Hue of the first colour, degrees.

    Returns
    -------
    (k, 3) ndarray of float
        sRGB values in [0, 1].
    """
    k = positive_int(k, name="k")
    for v, nm in ((lightness, "lightness"), (chroma, "chroma"), (hue_offset, "hue_offset")):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not np.isfinite(v):
            raise TypeError(f"{nm} must be a finite real number, got {v!r}")
    if not 0 < lightness < 1:
        raise ValueError(f"lightness must be in (0, 1), got {lightness}")
    if chroma < 0:
        raise ValueError(f"chroma must be >= 0, got {chroma}")
    h = np.radians(hue_offset + 360.0 * np.arange(k) / k)
    lo = np.zeros(k)
    hi = np.full(k, float(chroma))

    def lab(c):
        return np.stack([np.full(k, lightness), c * np.cos(h), c * np.sin(h)], axis=1)

    ok = _in_gamut(oklab_to_srgb(lab(hi)))
    if not ok.all():  # bisection on the chroma of the out-of-gamut colours, all at once
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            good = _in_gamut(oklab_to_srgb(lab(mid)))
            lo = np.where(ok | ~good, lo, mid)
            hi = np.where(ok | good, hi, mid)
        hi = np.where(ok, hi, lo)
    return np.clip(oklab_to_srgb(lab(hi)), 0.0, 1.0)


def perceptual_colormap(*, n: int = 256, lightness: tuple[float, float] = (0.30, 0.93),
                        chroma: float = 0.12, hue: tuple[float, float] = (265.0, 95.0),
                        name: str = "sphcvt-oklab"):
    """A sequential matplotlib colormap, lightness rising linearly in Oklab.

    Parameters
    ----------
    n : int
        Number of entries.
    lightness : (float, float)
        Oklab lightness at the low and high end.
    chroma : float
        Oklch chroma (reduced where needed to stay in gamut).
    hue : (float, float)
        Oklch hue (degrees) at the low and high end, interpolated linearly.
    name : str
        Colormap name.

    Returns
    -------
    matplotlib.colors.ListedColormap
    """
    from matplotlib.colors import ListedColormap

    n = positive_int(n, name="n", minimum=2)
    t = np.linspace(0.0, 1.0, n)
    L = lightness[0] + (lightness[1] - lightness[0]) * t
    h = np.radians(hue[0] + (hue[1] - hue[0]) * t)
    # the largest in-gamut chroma of every entry, by bisection (so the chroma, and the colour,
    # change continuously along the map: shrinking by fixed factors left visible steps)
    lo, hi = np.zeros(n), np.full(n, float(chroma))
    full = _in_gamut(oklab_to_srgb(np.stack([L, hi * np.cos(h), hi * np.sin(h)], axis=1)))
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        ok = _in_gamut(oklab_to_srgb(np.stack([L, mid * np.cos(h), mid * np.sin(h)], axis=1)))
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    cmax = np.where(full, float(chroma), lo)
    # a smooth chroma profile under that limit: a kink in chroma reads as a bright line
    # (a Mach band) in the colour bar and in smooth fields
    pad = max(1, n // 8)
    kernel = np.exp(-0.5 * (np.arange(-2 * pad, 2 * pad + 1) / pad) ** 2)
    smooth = np.convolve(np.pad(cmax, 2 * pad, mode="edge"), kernel / kernel.sum(), "valid")
    c = smooth * min(1.0, float(np.min(cmax / np.maximum(smooth, 1e-12))))
    rgb = np.clip(oklab_to_srgb(np.stack([L, c * np.cos(h), c * np.sin(h)], axis=1)), 0, 1)
    return ListedColormap(rgb, name=name)


def _adjacency(diagram) -> tuple[np.ndarray, np.ndarray, int]:
    src = np.asarray(diagram.cell_index, dtype=np.int64)
    dst = np.asarray(diagram.cell_neighbors, dtype=np.int64)
    return src, dst, int(diagram.n_cells)


def color_cells(diagram, *, rng=0) -> np.ndarray:
    """Classes ``0..c-1`` for the cells of ``diagram`` such that neighbouring cells differ.

    Parameters
    ----------
    diagram : SphereVoronoi
        Any object with ``n_cells``, ``cell_index`` and ``cell_neighbors`` (CSR adjacency).
    rng : numpy.random.Generator or int
        Random priorities of the Jones-Plassmann rounds.

    Returns
    -------
    (n,) ndarray of int64
        The class of each cell; at most (largest cell degree + 1) classes.
    """
    src, dst, n = _adjacency(diagram)
    rng = as_generator(rng)
    prio = rng.permutation(n)
    color = np.full(n, -1, dtype=np.int64)
    width = int(np.bincount(src, minlength=n).max(initial=0)) + 1
    while (color < 0).any():
        unc = color < 0
        # a cell is chosen if it beats every uncoloured neighbour: an independent set
        blocked = unc[src] & unc[dst] & (prio[dst] > prio[src])
        sel = unc & (np.bincount(src, weights=blocked, minlength=n) == 0)
        rows = np.cumsum(sel) - 1
        e = sel[src] & (color[dst] >= 0)
        used = np.zeros((int(sel.sum()), width + 1), dtype=bool)
        used[rows[src[e]], color[dst[e]]] = True
        color[sel] = np.argmin(used, axis=1)  # the first free class
    return color


def is_proper_coloring(diagram, classes: np.ndarray) -> bool:
    """True when no two neighbouring cells of ``diagram`` share a class."""
    src, dst, n = _adjacency(diagram)
    classes = np.asarray(classes)
    if classes.shape != (n,):
        raise ValueError(f"classes must have shape ({n},), got {classes.shape}")
    return bool((classes[src] != classes[dst]).all())


def cell_colors(diagram, *, rng=0, palette: np.ndarray | None = None, **palette_options
                ) -> np.ndarray:
    """sRGB colours ``(n, 3)`` for the cells of ``diagram``, neighbours distinct.

    Parameters
    ----------
    diagram : SphereVoronoi
        The diagram.
    rng : numpy.random.Generator or int
        Priorities of the colouring.
    palette : (c, 3) array_like of float, optional
        Colours in [0, 1], at least as many as classes; default
        :func:`qualitative_palette` with as many colours as classes.
    **palette_options
        Passed to :func:`qualitative_palette`.

    Returns
    -------
    (n, 3) ndarray of float
    """
    classes = color_cells(diagram, rng=rng)
    c = int(classes.max()) + 1
    if palette is None:
        palette = qualitative_palette(c, **palette_options)
    palette = np.asarray(palette, dtype=float)
    if palette.ndim != 2 or palette.shape[1] != 3 or len(palette) < c:
        raise ValueError(f"palette must have shape (>= {c}, 3), got {palette.shape}")
    if not ((palette >= 0) & (palette <= 1)).all():
        raise ValueError("palette values must lie in [0, 1]")
    return palette[classes]
