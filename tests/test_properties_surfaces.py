"""Property tests (issue 17): the restricted Voronoi diagram on the planar Polygon surface.

Random convex polygons (regular k-gons, random hulls, slivers, tiny and huge scales, far from
the origin) and hostile generator sets inside them (one generator, clusters of
near-duplicates, generators on the boundary and at the corners, collinear rows, a lattice,
float32 and integer input, non-contiguous arrays): the cells tile the polygon (areas sum to
its area), each contains its generator and only points nearest to it; or a clear
``sphcvt.errors`` refusal (duplicates).  Also an optimizer's first iterations on them.
"""

import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import sphcvt
from sphcvt.errors import ProjectionWarning, SphcvtError
from sphcvt.optimize import StopRule, run

from _reliability import budget, check_polygon_voronoi, record, refused, time_limit


@st.composite
def polygon_case(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    scale = draw(st.sampled_from([1e-6, 1.0, 6.4e6, 1e9]))
    offset = draw(st.sampled_from([0.0, 1.0, 1e3])) * scale
    kind = draw(st.sampled_from(["regular", "hull", "sliver", "square"]))
    if kind == "regular":
        k = draw(st.integers(3, 40))
        poly = sphcvt.Polygon.regular(k, scale)
        verts = poly.vertices
    elif kind == "square":
        verts = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]) * scale
    elif kind == "sliver":
        ratio = draw(st.sampled_from([1e-3, 1e-2, 0.1]))
        verts = np.array([[0, 0], [1, 0], [1, ratio], [0, ratio]]) * scale
    else:
        from scipy.spatial import ConvexHull

        p = rng.standard_normal((draw(st.integers(3, 30)), 2))
        try:
            verts = p[ConvexHull(p).vertices] * scale
        except Exception:
            verts = np.array([[0, 0], [1, 0], [0, 1.0]]) * scale
    verts = np.asarray(verts, float) + offset
    gkind = draw(st.sampled_from(["random", "one", "cluster", "boundary", "corners", "row",
                                  "lattice"]))
    n = draw(st.integers(1, 150))
    layout = draw(st.sampled_from(["c", "float32", "strided", "readonly", "int"]))
    return dict(verts=verts, gkind=gkind, n=n, seed=seed, layout=layout, scale=scale,
                spacing=draw(st.sampled_from([1e-9, 1e-6, 1e-3])))


def _generators(surface, c):
    rng = np.random.default_rng(c["seed"])
    v = surface.vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    L = surface.length_scale

    def inside(m):
        # barycentric combinations of the corners: always inside a convex polygon
        w = rng.dirichlet(np.ones(len(v)), m)
        return w @ v

    g = c["gkind"]
    n = c["n"]
    if g == "random":
        pts = inside(n)
    elif g == "one":
        pts = inside(1)
    elif g == "cluster":
        base = inside(max(n // 4, 1))
        pts = np.vstack([base, base + c["spacing"] * L * rng.standard_normal(base.shape)])
    elif g == "boundary":  # on the edges
        i = rng.integers(len(v), size=n)
        t = rng.random((n, 1))
        pts = v[i] + t * (v[(i + 1) % len(v)] - v[i])
    elif g == "corners":
        pts = v.copy()
    elif g == "row":
        t = np.linspace(0.05, 0.95, max(n, 2))[:, None]
        a, b = inside(1)[0], inside(1)[0]
        pts = a + t * (b - a)
    else:
        k = int(np.sqrt(n)) + 1
        x, y = np.meshgrid(np.linspace(lo[0], hi[0], k + 2)[1:-1],
                           np.linspace(lo[1], hi[1], k + 2)[1:-1])
        pts = np.stack([x.ravel(), y.ravel()], axis=1)
        pts = pts[surface.outside_distance(pts) <= 0]
        if not len(pts):
            pts = inside(1)
    lay = c["layout"]
    if lay == "float32":
        return pts.astype(np.float32)
    if lay == "strided":
        wide = np.zeros((len(pts), 4))
        wide[:, ::2] = pts
        return wide[:, ::2]
    if lay == "readonly":
        pts = pts.copy()
        pts.setflags(write=False)
        return pts
    if lay == "int" and c["scale"] >= 6.4e6:
        return np.round(pts).astype(np.int64)  # metres as integers
    return pts


def _may_refuse(c) -> bool:
    """Generator sets that may legitimately be refused: near-duplicates (clusters, float32 or
    integer rounding), points rounded out of the polygon."""
    return c["gkind"] in ("cluster", "boundary", "corners", "lattice") or c["layout"] in (
        "float32", "int")


@budget(0.5)
@given(polygon_case())
def test_polygon_voronoi_hostile(c):
    with time_limit(), warnings.catch_warnings():
        warnings.simplefilter("ignore", ProjectionWarning)
        try:
            surface = sphcvt.Polygon(c["verts"])
        except SphcvtError as exc:
            record("Polygon", refused(exc))
            assert c["scale"] in (1e-6,) or "vertices" in str(exc), exc
            return
        pts_in = _generators(surface, c)
        try:
            vor = surface.tessellate(pts_in)
        except SphcvtError as exc:
            record("Polygon.tessellate", refused(exc))
            assert _may_refuse(c), f"{c['gkind']}/{c['layout']} refused: {exc}"
            return
        pts = np.asarray(vor.points)
        check_polygon_voronoi(vor, surface, pts)
        record("Polygon.tessellate", "ok")


#: the optimizers of the first-iterations test, one parametrized instance each (so each
#: routine ``Polygon.<method>`` gets the profile's full count: 10^4 in the long profile)
METHODS = ("lloyd", "plbfgs", "macqueen", "anderson")


# quick profile: 6 % of 10^3 per method; CI and long: the full count
@pytest.mark.parametrize("method", METHODS)
@budget(0.0625)
@given(c=polygon_case())
def test_polygon_first_iterations_hostile(method, c):
    with time_limit(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            surface = sphcvt.Polygon(c["verts"])
            pts_in = _generators(surface, c)
            res = run(method, pts_in, None, surface=surface,
                      stop=StopRule(tol=0, max_iter=2, max_evals=6), rng=0)
        except SphcvtError as exc:
            record(f"Polygon.{method}", refused(exc))
            return
        assert np.isfinite(res.points).all() and res.points.shape == np.shape(pts_in)
        assert (surface.outside_distance(res.points) <= 1e-9 * surface.length_scale).all()
        assert np.isfinite(res.energy) and res.energy >= 0
        record(f"Polygon.{method}", "ok")
