"""Figures 5.1-5.3 of Du, Gunzburger & Ju (2003) with the comparison families overlaid.

* Fig. 5.1 -- mesh norm h and h (n+1) vs n (exact and sampled for CCVT points), with the
  hexagonal asymptote 2.199; other families' h (n+1) overlaid (icosahedral sets at the
  equivalent degree ``sqrt(k) - 1``).
* Fig. 5.2 -- Lebesgue constant vs n, log scale (refined; the CCVT's sampled value dashed),
  with the reference lines 1.2 n and 0.7 n + 1.8 (Sloan & Womersley); a second panel zooms
  (linear scale) on the polished CCVTs and the maximum-determinant sets.
* Fig. 5.3 -- max and min quadrature weights scaled by k / (4π), with the band [0.6, 1.4].

Input is the list of row dicts of :func:`sphcvt.interp.analysis.section5_sweep`.  matplotlib
is imported inside the functions; figures use the Agg canvas (no global backend state) and are
written atomically.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .._io import atomic_write_bytes
from ..meshnorm import HEXAGONAL_CONSTANT

__all__ = ["figure_5_1", "figure_5_2", "figure_5_3", "figure_5_3_figure", "plot_section5",
           "mark_off_scale", "STYLE", "FIG_5_3_YLIM"]

#: family -> (label, colour, marker)
STYLE = {
    "ccvt": ("CCVT", "C0", "o"),
    "ccvt_selected": ("CCVT, best of several starts", "C9", "v"),
    "ccvt_maxdet": ("CCVT polished: max log det G", "C2", "s"),
    "ccvt_lebesgue": ("CCVT polished: min Λ", "C3", "D"),
    "maxdet_file": ("max-det (Womersley)", "k", "x"),
    "maxdet": ("max-det (ours, random start)", "C7", "+"),
    "coulomb": ("min Coulomb energy", "C1", "^"),
    "fibonacci": ("Fibonacci spiral", "C4", "<"),
    "random": ("uniform random", "C8", "."),
    "icosahedral": ("icosahedral (n = √k − 1)", "C5", "*"),
}


def _legend(ax, **kwargs) -> None:
    """``ax.legend(**kwargs)`` where the axes have labelled artists (matplotlib warns of an
    empty legend; a run without some families draws none)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kwargs)


def _new_figure(ncols: int = 1, width: float = 6.4):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, 4.6))
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]
    return fig, axes


def _save(fig, path, dpi: int) -> Path:
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())
    return path


def _series(rows, family: str, key: str):
    sel = [r for r in rows if r["family"] == family]
    sel.sort(key=lambda r: r["degree"])
    n = np.array([r["degree"] for r in sel], dtype=float)
    v = np.array([np.nan if r.get(key) is None else r[key] for r in sel], dtype=float)
    return n, v


def _samples_label(rows) -> str:
    m = {r.get("samples") for r in rows if r.get("samples")}
    return f"{m.pop():,} samples" if len(m) == 1 else "samples"


def _families(rows):
    seen = []
    for r in rows:
        if r["family"] not in seen:
            seen.append(r["family"])
    return [f for f in STYLE if f in seen] + [f for f in seen if f not in STYLE]


def _ranges(n) -> str:
    """``[9, 10, 11, 16]`` -> ``"9-11, 16"``."""
    n = sorted(int(v) for v in n)
    parts, start = [], None
    for i, v in enumerate(n):
        if start is None:
            start = v
        if i + 1 == len(n) or n[i + 1] != v + 1:
            parts.append(f"{start}" if start == v else f"{start}-{v}")
            start = None
    return ", ".join(parts)


def mark_off_scale(ax, series, lo: float, hi: float) -> str:
    """Mark the points of ``series`` outside ``[lo, hi]`` at the edge of ``ax`` and say so.

    ``series`` holds ``(label, colour, n, values)``.  A point above the axis is drawn as a
    filled triangle just inside the top edge (below: the bottom edge), and a note under the
    axes names the families and degrees off scale, as Fig. 5.1 says "random points off scale".
    Returns the note ("" when every point is on scale).
    """
    pad = 0.015 * (hi - lo)
    off: dict[str, set] = {}
    for label, colour, n, v in series:
        n, v = np.asarray(n, dtype=float), np.asarray(v, dtype=float)
        for mask, y, marker in ((v > hi, hi - pad, "^"), (v < lo, lo + pad, "v")):
            if mask.any():
                ax.plot(n[mask], np.full(int(mask.sum()), y), marker, color=colour, ms=6,
                        mec="k", mew=0.4, ls="none", zorder=5)
                off.setdefault(label, set()).update(n[mask].tolist())
    if not off:
        return ""
    note = "off scale (triangles at the edge): " + "; ".join(
        f"{label} at n = {_ranges(ns)}" for label, ns in off.items())
    ax.text(0.0, -0.16, note, transform=ax.transAxes, ha="left", va="top", fontsize=7,
            wrap=True)
    return note


def figure_5_1(rows, path, *, dpi: int = 130) -> Path:
    """Fig. 5.1: h and h (n+1) vs n; returns the PNG path."""
    fig, (ax1, ax2) = _new_figure(2)
    n, h = _series(rows, "ccvt", "mesh_norm")
    _, hs = _series(rows, "ccvt", "mesh_norm_sampled")
    if len(n):
        ax1.plot(n, h, "o-", color="C0", label="CCVT, exact (Voronoi vertices)")
        ax1.plot(n, hs, "o--", color="C0", alpha=0.5, mfc="none",
                 label=f"CCVT, {_samples_label(rows)}")
    for fam in _families(rows):
        if fam == "ccvt":
            continue
        label, colour, marker = STYLE.get(fam, (fam, None, "."))
        fn, fh = _series(rows, fam, "mesh_norm")
        if len(fn) and fam in ("icosahedral", "maxdet_file", "random"):
            ax1.plot(fn, fh, marker, color=colour, label=label, ms=5)
    ax1.set_yscale("log")
    ax1.set_xlabel("degree n  (k = (n+1)²)")
    ax1.set_ylabel("mesh norm h (radians)")
    ax1.set_title("Fig. 5.1 (left): h vs n")
    _legend(ax1, fontsize=7)
    right = []
    for fam in _families(rows):
        label, colour, marker = STYLE.get(fam, (fam, None, "."))
        fn, fv = _series(rows, fam, "h_np1")
        if not len(fn) or fam == "random":
            continue
        style = "-" if fam == "ccvt" else ":"
        line, = ax2.plot(fn, fv, marker + style, color=colour, label=label, ms=4,
                         lw=1.6 if fam == "ccvt" else 0.8)
        right.append((label, line.get_color(), fn, fv))
    n0, hs0 = _series(rows, "ccvt", "h_np1_sampled")
    if len(n0):
        ax2.plot(n0, hs0, "o--", color="C0", alpha=0.5, mfc="none", ms=4,
                 label=f"CCVT, {_samples_label(rows)}")
    ax2.axhline(HEXAGONAL_CONSTANT, color="grey", lw=1,
                label=f"hexagonal limit {HEXAGONAL_CONSTANT:.3f}")
    ax2.set_ylim(1.8, 3.4)
    mark_off_scale(ax2, right, 1.8, 3.4)
    ax2.set_xlabel("degree n")
    ax2.set_ylabel("h (n+1)")
    ax2.set_title("Fig. 5.1 (right): h (n+1) vs n  (random points off scale)")
    _legend(ax2, fontsize=6, ncol=2)
    return _save(fig, path, dpi)


def figure_5_2(rows, path, *, dpi: int = 130) -> Path:
    """Fig. 5.2: Lebesgue constant vs n (log scale, all families; linear zoom on the good ones)."""
    fig, (ax, az) = _new_figure(2, width=6.8)
    nmax = 1
    for fam in _families(rows):
        if fam == "icosahedral":
            continue
        label, colour, marker = STYLE.get(fam, (fam, None, "."))
        fn, fv = _series(rows, fam, "lebesgue")
        if not len(fn):
            continue
        nmax = max(nmax, int(fn.max()))
        ax.plot(fn, fv, marker + "-", color=colour, label=label, ms=4,
                lw=1.8 if fam in ("ccvt", "ccvt_lebesgue") else 0.8)
        if fam in ("ccvt_maxdet", "ccvt_lebesgue", "maxdet_file", "maxdet"):
            az.plot(fn, fv, marker + "-", color=colour, label=label, ms=4,
                    lw=1.8 if fam == "ccvt_lebesgue" else 0.8)
    n0, s0 = _series(rows, "ccvt", "lebesgue_sampled")
    if len(n0):
        ax.plot(n0, s0, "o--", color="C0", alpha=0.5, mfc="none", ms=4,
                label=f"CCVT, sampled ({_samples_label(rows)})")
    nn = np.arange(1, nmax + 1)
    for a in (ax, az):
        a.plot(nn, 1.2 * nn, color="grey", lw=1, ls="--", label="1.2 n")
        a.plot(nn, 0.7 * nn + 1.8, color="grey", lw=1, ls=":", label="0.7 n + 1.8")
        a.set_xlabel("degree n  (k = (n+1)²)")
        a.set_ylabel("Lebesgue constant Λ_n")
    ax.set_yscale("log")
    ax.set_title("Fig. 5.2: norm of the interpolation operator")
    _legend(ax, fontsize=6, ncol=2)
    az.set_ylim(0, 1.5 * nmax + 3)
    az.set_title("polished CCVTs vs max-det sets (linear scale)")
    _legend(az, fontsize=7)
    return _save(fig, path, dpi)


#: the value range of Fig. 5.3's axes (scaled weights)
FIG_5_3_YLIM = (-0.5, 2.5)


def figure_5_3(rows, path, *, dpi: int = 130) -> Path:
    """Fig. 5.3: max/min quadrature weights scaled by k/(4π); returns the PNG path.

    Weights outside :data:`FIG_5_3_YLIM` are drawn as triangles at the edge and named in a
    note under the axes (:func:`mark_off_scale`).
    """
    return _save(figure_5_3_figure(rows), path, dpi)


def figure_5_3_figure(rows):
    """The matplotlib ``Figure`` of :func:`figure_5_3` (not saved)."""
    fig, (ax1, ax2) = _new_figure(2)
    for ax, fams, title in (
            (ax1, ("ccvt", "ccvt_selected", "ccvt_maxdet", "ccvt_lebesgue", "maxdet_file"),
             "CCVT-based and max-det"),
            (ax2, ("ccvt", "maxdet", "coulomb", "fibonacci"), "other families")):
        series = []
        for fam in fams:
            label, colour, marker = STYLE.get(fam, (fam, None, "."))
            fn, wmax = _series(rows, fam, "w_max")
            _, wmin = _series(rows, fam, "w_min")
            if not len(fn):
                continue
            line, = ax.plot(fn, wmax, marker + "-", color=colour, label=label, ms=4, lw=0.9)
            ax.plot(fn, wmin, marker + "-", color=line.get_color(), ms=4, lw=0.9, mfc="none")
            series += [(label, line.get_color(), fn, wmax), (label, line.get_color(), fn, wmin)]
        ax.axhspan(0.6, 1.4, color="grey", alpha=0.12, label="[0.6, 1.4]")
        ax.axhline(0.0, color="k", lw=0.6)
        if max((r["degree"] for r in rows), default=0) > 18:
            ax.axvline(18.5, color="grey", lw=0.6, ls=":")  # the paper's n <= 18 claim
        ax.set_ylim(*FIG_5_3_YLIM)
        mark_off_scale(ax, series, *FIG_5_3_YLIM)
        ax.set_xlabel("degree n")
        ax.set_ylabel("max / min of w k / (4π)")
        ax.set_title(f"Fig. 5.3: scaled weights, {title}")
        _legend(ax, fontsize=7, loc="upper left")
    return fig


def plot_section5(rows, outdir, *, dpi: int = 130) -> list[Path]:
    """Write ``fig5_1.png``, ``fig5_2.png`` and ``fig5_3.png`` into ``outdir``."""
    out = Path(outdir)
    return [figure_5_1(rows, out / "fig5_1.png", dpi=dpi),
            figure_5_2(rows, out / "fig5_2.png", dpi=dpi),
            figure_5_3(rows, out / "fig5_3.png", dpi=dpi)]
