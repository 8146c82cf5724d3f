"""Section 5 measures of a point set, and the degree sweep behind Figs. 5.1-5.3.

:func:`analyze_points` gives, for nodes and a degree n: the mesh norm (exact and sampled),
the Lebesgue constant (refined and sampled), cond(G), and the interpolatory weights' extremes
scaled by ``k / (4π)``.  :func:`section5_sweep` runs it for n = nmin..nmax over the point-set
families of :mod:`sphcvt.interp.pointsets`.

How our numbers relate to the paper's figures (Du, Gunzburger & Ju 2003, Section 5)
-------------------------------------------------------------------------------
* Fig. 5.1: the paper reads ``h (n+1)`` "nearly equal to 2.2".  2.199 is the limit of
  ``h sqrt(k)`` for a perfect hexagonal tiling; a CCVT on the sphere has 12 or more pentagons and
  irregular hexagons, and the mesh norm is a *maximum* over all Voronoi vertices, so measured
  values lie above it: 2.3-2.6 here for k <= 961, decreasing slowly with k.  The sampled
  estimate (40,000 points) is slightly lower than the exact value, more so as k grows.
* Fig. 5.2: our CCVT Lebesgue constants grow fast and erratically (tens at n = 10, hundreds to
  thousands at n = 15-30): CCVTs are local energy minima, unrelated to unisolvence, and some are
  nearly singular for interpolation (large cond(G)).  The paper reports only that log Λ grows
  roughly linearly -- consistent with this.  Which local minimum one gets depends on the start
  and the optimizer, so individual values are not reproducible across implementations; the
  non-monotonicity the paper notes is the same effect.  The sampled value is a lower bound; the
  refined one (local maximisation) is larger and closer to the true Λ.
* Fig. 5.3: the weights of our CCVTs are positive and within [0.6, 1.4] (scaled) for most n but
  not all: a nearly singular G can spread them (seen for some starts around n = 15-30).
* "ccvt_selected" (best of 4 starts by sampled Λ) keeps every weight in [0.66, 1.24] for
  n <= 30 with Λ growing roughly exponentially (2 -> ~500), probably the closest to the
  paper's own CCVTs.  "ccvt_maxdet" (log det G polished) has Λ within ~1.35x of the max-det
  sets'; "ccvt_lebesgue" (then Λ polished) is below the max-det sets' Λ at every n <= 30
  (Λ ≈ 0.7 n + 2.5, close to Sloan & Womersley's 0.7 n + 1.8) with all weights positive --
  see validation/section5.py and data_out/section5/report.txt.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from .._io import atomic_write_bytes, json_text
from ..errors import IllConditionedWarning, InputError
from ..meshnorm import HEXAGONAL_CONSTANT, mesh_norm, mesh_norm_sampled
from ._threads import blas_threads
from .gram import Interpolator, unit_points
from .kernel import _degree, dimension
from .lebesgue import DEFAULT_SAMPLES, lebesgue_constant

__all__ = ["analyze_points", "section5_sweep", "paper_claims", "rows_to_csv", "write_section5",
           "SWEEP_FAMILIES", "CSV_COLUMNS", "HEXAGONAL_CONSTANT", "DIFFERENCES_FROM_PAPER"]

#: Families of the sweep, in plotting order.
SWEEP_FAMILIES = ("ccvt", "ccvt_selected", "ccvt_maxdet", "ccvt_lebesgue", "maxdet_file",
                  "maxdet", "coulomb", "fibonacci", "random", "icosahedral")


def analyze_points(points, degree: int, *, samples=DEFAULT_SAMPLES, refine: bool = True,
                   n_starts: int = 24, mesh_samples=None, quiet: bool = False) -> dict:
    """The Section 5 measures of one node set.

    Parameters
    ----------
    points : (k, 3) array_like of float
        Nodes on the unit sphere (k = (n+1)^2 for exact quadrature and a square Gram matrix;
        fewer is allowed).
    degree : int
        Polynomial degree n.
    samples : int or (M, 3) array_like, optional
        Sample points of the sampled Lebesgue constant (default 40,000 Fibonacci points).
    refine : bool, optional
        Also compute the refined Lebesgue constant.
    n_starts : int, optional
        Local maximisations of the refinement.
    mesh_samples : int or (M, 3) array_like, optional
        Sample points of the sampled mesh norm (default: same as ``samples``).
    quiet : bool, optional
        Suppress :class:`IllConditionedWarning` (the condition number is reported anyway).

    Returns
    -------
    dict
        ``k, degree, mesh_norm, mesh_norm_sampled, h_np1, h_np1_sampled, h_sqrtk, lebesgue,
        lebesgue_sampled, cond, log_det, w_min, w_max`` (scaled by k/(4π)), ``w_sum,
        weights_positive, minimum_norm, factorization, seconds``.  Angles in radians.  The
        exact mesh norm is defined for any k >= 1 (:func:`~sphcvt.meshnorm.mesh_norm`).  With
        k < (n+1)^2 (``minimum_norm`` True) the Lebesgue values are those of the minimum-norm
        interpolant and the weights are None: ``G^{-1} e`` is then no interpolatory rule.
    """
    t0 = time.perf_counter()
    n = _degree(degree)
    x = unit_points(points)
    k = len(x)
    with warnings.catch_warnings(), blas_threads(k):
        if quiet:
            warnings.simplefilter("ignore", IllConditionedWarning)
        ip = Interpolator(x, n)
        leb = lebesgue_constant(x, n, samples=samples, refine=refine, n_starts=n_starts,
                                interpolator=ip)
        # fewer nodes than the dimension: the interpolant is the minimum-norm one, and G^-1 e
        # is no interpolatory rule (its weights do not sum to 4 pi): no weights then
        w = ip.solve(np.ones(k)) if k == dimension(n) else None
    ms = samples if mesh_samples is None else mesh_samples
    h = mesh_norm(x)
    hs = mesh_norm_sampled(x, samples=ms)
    scaled = None if w is None else w * (k / (4.0 * math.pi))
    return {
        "k": int(k),
        "degree": int(n),
        "mesh_norm": float(h),
        "mesh_norm_sampled": float(hs),
        "h_np1": float(h * (n + 1)),
        "h_np1_sampled": float(hs * (n + 1)),
        "h_sqrtk": float(h * math.sqrt(k)),
        "lebesgue": float(leb.refined),
        "lebesgue_sampled": float(leb.sampled),
        "cond": float(ip.cond),
        "log_det": float(ip.log_det),
        "w_min": None if w is None else float(scaled.min()),
        "w_max": None if w is None else float(scaled.max()),
        "w_sum": None if w is None else float(w.sum()),
        "weights_positive": None if w is None else bool((w > 0).all()),
        "minimum_norm": bool(k < dimension(n)),
        "factorization": ip.factorization,
        "samples": int(leb.samples),
        "seconds": time.perf_counter() - t0,
    }


def _rng(seed: int, family: str, degree: int) -> np.random.Generator:
    """Independent, reproducible generator per (seed, family, degree)."""
    code = sum((i + 1) * ord(c) for i, c in enumerate(family))
    return np.random.default_rng([seed, code, degree])


def section5_sweep(nmax: int = 30, *, nmin: int = 1, families=("ccvt",), samples=DEFAULT_SAMPLES,
                   refine: bool = True, seed: int = 0, ccvt_method: str = "auto",
                   ccvt_tol: float = 1e-5, selected_starts: int = 4, polish_options=None,
                   keep_points: bool = False, progress=None, log=None,
                   mapper=None) -> list[dict]:
    """Rows of Section 5 measures for every family and degree n = nmin..nmax.

    Parameters
    ----------
    nmax, nmin : int
        Degree range (nmin >= 1, so k >= 4).
    families : sequence of str
        From :data:`SWEEP_FAMILIES`.  "ccvt_maxdet" and "ccvt_lebesgue" start from the "ccvt"
        set of the same degree (and "ccvt_lebesgue" from "ccvt_maxdet").  "icosahedral" adds the
        bisected icosahedra with ``k <= (nmax+1)^2`` (mesh norm only: k is never (n+1)^2), at
        the equivalent degree ``sqrt(k) - 1``.
    samples : int or (M, 3) array_like
        Sample points for the sampled estimates (default 40,000).
    refine : bool
        Compute the refined Lebesgue constants.
    seed : int
        Base seed; each (family, degree) gets its own generator from it.
    ccvt_method : str
        CVT optimizer for the CCVT families (default "auto": L-BFGS if available, else Lloyd).
    ccvt_tol : float
        r_rms tolerance of the CCVTs.
    selected_starts : int
        Starts of "ccvt_selected".
    polish_options : dict, optional
        Extra options of :func:`sphcvt.interp.pointsets.minimize_lebesgue`.
    keep_points : bool
        Store the points in each row (key ``points``).
    progress : tqdm-like, optional
        Advanced once per (family, degree).
    log : callable, optional
        ``log(str)`` for one line per row.
    mapper : callable, optional
        ``mapper(func, items) -> list`` (e.g. :func:`sphcvt.distributed.client_mapper` of a
        Dask client): the degrees are computed as one task each, with the same rows (every
        (family, degree) has its own seed) except the timings; ``progress`` is then the
        mapper's business and ``log`` runs when the rows are back.

    Returns
    -------
    list of dict
        :func:`analyze_points` rows plus ``family``, ``gen_seconds`` (generation time) and
        ``converged`` (CCVT families).
    """
    from . import pointsets as ps

    if not isinstance(nmax, int) or not isinstance(nmin, int) or nmin < 1 or nmax < nmin:
        raise InputError(f"need integers 1 <= nmin <= nmax, got nmin={nmin!r}, nmax={nmax!r}")
    families = tuple(families)
    bad = [f for f in families if f not in SWEEP_FAMILIES]
    if bad:
        raise InputError(f"families must be among {SWEEP_FAMILIES}, got {bad}")
    polish_options = dict(polish_options or {})
    rows: list[dict] = []
    if mapper is not None:
        per_degree = tuple(f for f in families if f != "icosahedral")
        options = dict(families=per_degree, samples=samples, refine=refine, seed=seed,
                       ccvt_method=ccvt_method, ccvt_tol=ccvt_tol,
                       selected_starts=selected_starts, polish_options=polish_options,
                       keep_points=keep_points)
        if per_degree:
            for chunk in mapper(_sweep_degree, [(n, options) for n in range(nmin, nmax + 1)]):
                rows.extend(chunk)
        if log is not None:
            for row in rows:
                log(_row_line(row))
        families = ("icosahedral",) if "icosahedral" in families else ()
        nmin = nmax + 1  # the degree loop below has nothing left to do

    def add(family, n, pts, gen_seconds, extra=None):
        row = {"family": family}
        row.update(analyze_points(pts, n, samples=samples, refine=refine, quiet=True))
        row["gen_seconds"] = float(gen_seconds)
        row.update(extra or {})
        if keep_points:
            row["points"] = np.asarray(pts)
        rows.append(row)
        if log is not None:
            log(_row_line(row))
        if progress is not None:
            progress.update(1)

    for n in range(nmin, nmax + 1):
        k = dimension(n)
        ccvt = maxdet_polished = None
        t_ccvt = t_polish = 0.0
        need_ccvt = any(f in families for f in ("ccvt", "ccvt_maxdet", "ccvt_lebesgue"))
        if need_ccvt:
            t0 = time.perf_counter()
            res = ps.ccvt_points(k, _rng(seed, "ccvt", n), method=ccvt_method, tol=ccvt_tol)
            ccvt, t_ccvt = res.points, time.perf_counter() - t0
            if "ccvt" in families:
                add("ccvt", n, ccvt, t_ccvt, {"converged": bool(res.converged),
                                              "method": res.method})
        if any(f in families for f in ("ccvt_maxdet", "ccvt_lebesgue")):
            t0 = time.perf_counter()
            maxdet_polished = ps.maximize_logdet(ccvt, n).points
            t_polish = time.perf_counter() - t0
        for fam in families:
            if fam in ("ccvt", "icosahedral"):
                continue
            t0 = time.perf_counter()
            extra = {}
            if fam == "ccvt_selected":
                pts, info = ps.select_ccvt(n, _rng(seed, fam, n), starts=selected_starts,
                                           method=ccvt_method, tol=ccvt_tol)
                extra = {"selection_values": info["values"]}
            elif fam == "ccvt_maxdet":
                pts = maxdet_polished
            elif fam == "ccvt_lebesgue":
                res = ps.minimize_lebesgue(maxdet_polished, n, rng=_rng(seed, fam, n),
                                           **polish_options)
                pts = res.points
                extra = {"polish_start": res.start_value, "polish_outer": res.iterations}
            elif fam == "maxdet":
                from ..sphere.pointsets import uniform_random

                pts = ps.maximize_logdet(uniform_random(k, _rng(seed, fam, n)), n).points
            elif fam == "maxdet_file":
                try:
                    pts = ps.load_maxdet(n)[0]
                except FileNotFoundError:
                    continue
            elif fam == "coulomb":
                pts = ps.coulomb_points(k, _rng(seed, fam, n))
            elif fam == "fibonacci":
                pts = ps.fibonacci(k)
            elif fam == "random":
                pts = ps.uniform_random(k, _rng(seed, fam, n))
            else:  # pragma: no cover
                raise AssertionError(fam)
            gen = time.perf_counter() - t0
            if fam in ("ccvt_maxdet", "ccvt_lebesgue"):
                gen += t_ccvt + t_polish  # generation includes the sets it starts from
            add(fam, n, pts, gen, extra)
    if "icosahedral" in families:
        level = 0
        while 10 * 4 ** level + 2 <= dimension(nmax):
            kk = 10 * 4 ** level + 2
            pts = ps.icosahedral(level)
            h = mesh_norm(pts)
            hs = mesh_norm_sampled(pts, samples=samples)
            ne = math.sqrt(kk) - 1.0
            row = {"family": "icosahedral", "degree": ne, "k": kk, "mesh_norm": h,
                   "mesh_norm_sampled": hs, "h_np1": h * math.sqrt(kk),
                   "h_np1_sampled": hs * math.sqrt(kk), "h_sqrtk": h * math.sqrt(kk),
                   "lebesgue": math.nan, "lebesgue_sampled": math.nan, "cond": math.nan,
                   "log_det": math.nan, "w_min": math.nan, "w_max": math.nan,
                   "w_sum": math.nan, "weights_positive": None, "gen_seconds": 0.0,
                   "seconds": 0.0, "note": "k is not (n+1)^2: mesh norm only, at n = sqrt(k)-1"}
            rows.append(row)
            if log is not None:
                log(f"{'icosahedral':>14} k={kk:4d}  h sqrt(k)={row['h_sqrtk']:.3f}")
            level += 1
    return rows


def _row_line(row: dict) -> str:
    """The log line of a sweep row."""
    return (f"{row['family']:>14} n={int(row['degree']):2d} k={row['k']:4d}  "
            f"h(n+1)={row['h_np1']:.3f}  "
            f"Λ={row['lebesgue']:10.3f} (sampled {row['lebesgue_sampled']:10.3f})  "
            f"w∈[{row['w_min']:.3f}, {row['w_max']:.3f}]  cond={row['cond']:.3g}  "
            f"gen {row['gen_seconds']:.2f}s  analysis {row['seconds']:.2f}s")


def _sweep_degree(item) -> list[dict]:
    """The sweep rows of one degree (a task of :func:`section5_sweep`'s ``mapper``)."""
    n, options = item
    return section5_sweep(n, nmin=n, **options)


# --------------------------------------------------------------------------- claims and output
def paper_claims(rows: list[dict]) -> dict:
    """Check the paper's Section 5 claims (published.json) and the issue's goal on sweep rows.

    Returns
    -------
    dict
        For CCVT points: ``h_np1_range``, ``h_np1_relative_spread`` (std/mean),
        ``h_np1_in_2.2_2.5`` (all n >= 2), ``weights_positive_all_n`` (and the failing n),
        ``weights_in_0.6_1.4_for_n_le_18`` (and the failing n), ``log_lebesgue_slope`` (a
        least-squares fit of log Λ against n).  For every CCVT-based family: whether Λ is no
        worse than the max-det file's at every common n, and whether all weights are positive.
    """
    out: dict = {}
    by = {}
    for r in rows:
        by.setdefault(r["family"], {})[r["degree"]] = r
    cc = by.get("ccvt", {})
    if cc:
        ns = sorted(cc)
        hv = np.array([cc[n]["h_np1"] for n in ns])
        ok_h = [n for n in ns if n >= 2 and not 2.2 <= cc[n]["h_np1"] <= 2.5]
        out["ccvt"] = {
            "h_np1_range": [float(hv.min()), float(hv.max())],
            "h_np1_relative_spread": float(hv.std() / hv.mean()),
            "h_np1_in_2.2_2.5": not ok_h, "h_np1_outside_n": ok_h,
            "weights_positive_all_n": all(cc[n]["weights_positive"] for n in ns),
            "weights_negative_n": [n for n in ns if not cc[n]["weights_positive"]],
            "weights_in_0.6_1.4_for_n_le_18": all(
                0.6 <= cc[n]["w_min"] and cc[n]["w_max"] <= 1.4 for n in ns if n <= 18),
            "weights_outside_band_n": [n for n in ns if n <= 18 and not (
                0.6 <= cc[n]["w_min"] and cc[n]["w_max"] <= 1.4)],
            "log_lebesgue_slope": float(np.polyfit(ns, np.log([cc[n]["lebesgue"] for n in ns]),
                                                   1)[0]) if len(ns) > 1 else math.nan,
        }
    ref = by.get("maxdet_file", {})
    for fam in ("ccvt", "ccvt_selected", "ccvt_maxdet", "ccvt_lebesgue"):
        rs = by.get(fam, {})
        if not rs:
            continue
        common = sorted(set(rs) & set(ref))
        worse = [n for n in common if rs[n]["lebesgue"] > ref[n]["lebesgue"] * (1 + 1e-4)]
        entry = out.setdefault(fam, {})
        entry.update({
            # None when no maximum-determinant set was run to compare with
            "lebesgue_no_worse_than_maxdet_all_n": (not worse) if common else None,
            "lebesgue_worse_than_maxdet_n": worse,
            "lebesgue_ratio_to_maxdet": {int(n): rs[n]["lebesgue"] / ref[n]["lebesgue"]
                                         for n in common},
            "all_weights_positive": all(r["weights_positive"] for r in rs.values()),
        })
    return out


CSV_COLUMNS = ("family", "degree", "k", "mesh_norm", "mesh_norm_sampled", "h_np1",
               "h_np1_sampled", "lebesgue", "lebesgue_sampled", "cond", "log_det", "w_min",
               "w_max", "w_sum", "weights_positive", "gen_seconds", "seconds")


def rows_to_csv(rows: list[dict]) -> str:
    """The rows as CSV text (columns :data:`CSV_COLUMNS`)."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow([_fmt(r.get(c)) for c in CSV_COLUMNS])
    return buf.getvalue()


def _fmt(v):
    if isinstance(v, float):
        return repr(v)
    return "" if v is None else v


DIFFERENCES_FROM_PAPER = (
    "h(n+1) of our CCVTs is 2.3-2.5, above the paper's 'nearly 2.2': 2.199 is the hexagonal "
    "limit of h*sqrt(k); a spherical CVT has >= 12 pentagons and irregular hexagons, and h is a "
    "maximum over all Voronoi vertices (the exact value from the Voronoi vertices is >= the "
    "sampled one, which the paper used).",
    "The CCVT Lebesgue constant depends on which local minimum the optimizer finds: some CCVTs "
    "are nearly singular for interpolation (cond(G) up to 1e11), giving Λ of 1e3-1e5 and "
    "sometimes negative weights, which the paper's figures do not show. The paper notes the "
    "non-monotonicity and attributes it to local minima.",
    "Selecting among several CCVT starts, or polishing the CCVT by maximising log det G and then "
    "minimising Λ directly, removes the near-singularity (the points move by about a quarter of "
    "their spacing on average, a few by more than one spacing where the CCVT was nearly "
    "singular); the polished sets reach Λ below the maximum-determinant sets' at every n <= 30.",
)


def write_section5(rows: list[dict], outdir, *, meta: dict | None = None) -> list:
    """Write ``section5.csv`` and ``section5.json`` (rows, claims, notes) into ``outdir``
    atomically; returns the paths.  The figures are :func:`sphcvt.plot.section5.plot_section5`."""
    from pathlib import Path

    out = Path(outdir)
    clean = [{k: v for k, v in r.items() if k != "points"} for r in rows]
    doc = {"paper": "du-gunzburger-ju-2003-ccvt-surfaces.txt, Section 5",
           "hexagonal_constant": HEXAGONAL_CONSTANT, "claims": paper_claims(rows),
           "differences_from_paper": list(DIFFERENCES_FROM_PAPER), "meta": meta or {},
           "rows": clean}
    paths = [out / "section5.csv", out / "section5.json"]
    atomic_write_bytes(paths[0], rows_to_csv(rows).encode())
    atomic_write_bytes(paths[1], (json_text(doc, indent=1) + "\n").encode())
    return paths
