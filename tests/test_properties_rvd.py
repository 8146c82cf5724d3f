"""Property tests (issue 17): the restricted Voronoi diagram on the torus, the developable
patch and triangle meshes, its evaluation, and the optimizers' first iterations there.

Surfaces: the torus at hostile sizes (R = 1e-6 .. 1e9), the developable patch, and triangle
meshes -- a closed icosphere, a closed cube (sharp edges, co-planar corners), a flat square
with a boundary, two parallel squares (cells of two pieces) -- scaled by 1e-6 .. 1e9 and
moved far from the origin.  Generators: random, clusters of near-duplicates (1e-9 .. 1e-3 of
the surface's size), mesh vertices and edge midpoints (points exactly on the clipping
triangles' corners and sides), symmetric grids, one generator, exact duplicates, points off
the surface; in float32, integer, non-contiguous and read-only arrays.

Invariants: the cell areas are non-negative and sum to the surface's area; every corner of a
cell piece is at least as close to its own generator as to any other (to the rounding the
bisector planes allow); the evaluation's energy is finite and non-negative, its gradient
finite, its masses sum to the area.  Or a clear ``sphcvt.errors`` refusal: duplicates and
points off the surface must be refused, never accepted.
"""

import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, cKDTree

import sphcvt
from sphcvt.errors import SphcvtError
from sphcvt.optimize import StopRule, run

from _reliability import budget, record, refused, time_limit

SCALES = (1e-6, 1.0, 6.4e6, 1e9)
MESHES = ("icosphere", "cube", "square", "two_squares")
_SURFACES: dict = {}


def _mesh_arrays(kind):
    if kind == "icosphere":
        v = sphcvt.icosahedral(2)
        return v, ConvexHull(v).simplices
    if kind == "cube":  # 2x2 faces: co-planar corners, sharp edges
        g = np.linspace(-1, 1, 3)
        v = np.array([[a, b, c] for a in g for b in g for c in g
                      if max(abs(a), abs(b), abs(c)) == 1.0])
        return v, ConvexHull(v).simplices  # qhull triangulates the flat faces
    k = 5
    x, y = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k))
    v = np.stack([x.ravel(), y.ravel(), np.zeros(k * k)], axis=1)
    idx = np.arange(k * k).reshape(k, k)
    a, b, c, d = (idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(),
                  idx[1:, :-1].ravel())
    t = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    if kind == "square":
        return v, t
    top = v + [0, 0, 0.1]
    return np.vstack([v, top]), np.vstack([t, t + len(v)])


def surface_for(kind: str, scale: float, offset: float):
    """A cached surface: its geometry (and the compiled RVD) is built once per process."""
    key = (kind, scale, offset)
    if key not in _SURFACES:
        if kind == "torus":
            s = sphcvt.Torus(R=scale, r=0.3 * scale, resolution=0.5)
        elif kind == "developable":
            s = sphcvt.DevelopableSurface(resolution=0.5)
        else:
            v, t = _mesh_arrays(kind)
            s = sphcvt.TriangleMesh(v * scale + offset * scale, t)
        _SURFACES[key] = s
    return _SURFACES[key]


#: the routines of the RVD test, one parametrized instance each (so each gets the profile's
#: full count of cases: 10^4 in the long profile); "mesh" draws among the MESHES
ROUTINES = ("torus", "developable", "mesh")
#: the optimizers of the first-iterations test, one parametrized instance each
METHODS = ("lloyd", "lbfgs", "plbfgs", "macqueen", "anderson", "pnlcg")


def _kinds(routine=None):
    """The surface kinds of a routine's cases (None: every kind)."""
    if routine is None:
        return ("torus", "developable") + MESHES
    return MESHES if routine == "mesh" else (routine,)


@st.composite
def rvd_case(draw, routine=None):
    kind = draw(st.sampled_from(_kinds(routine)))
    scale = 1.0 if kind == "developable" else draw(st.sampled_from(SCALES))
    offset = draw(st.sampled_from([0.0, 0.0, 10.0])) if kind in MESHES else 0.0
    gen = draw(st.sampled_from(["random", "random", "cluster", "vertices", "edges",
                                "symmetric", "one", "duplicates", "off"]))
    return dict(kind=kind, scale=scale, offset=offset, gen=gen,
                n=draw(st.integers(2, 90)), seed=draw(st.integers(0, 2**32 - 1)),
                spacing=draw(st.sampled_from([1e-9, 1e-7, 1e-5, 1e-3])),
                layout=draw(st.sampled_from(["c", "c", "float32", "strided", "readonly",
                                             "int"])))


def _generators(s, c):
    rng = np.random.default_rng(c["seed"])
    L = s.length_scale
    n = c["n"]
    g = c["gen"]
    mesh = s.rvd_mesh()
    if g in ("random", "duplicates", "off"):
        pts = s.sample(n, None, rng)
        if g == "duplicates":
            pts = np.vstack([pts, pts[rng.integers(len(pts), size=max(1, n // 10))]])
        elif g == "off":
            i = rng.integers(len(pts))
            pts[i] = pts[i] + 1e-3 * L * rng.standard_normal(3)
    elif g == "cluster":
        base = s.sample(max(n // 4, 1), None, rng)
        pts = s.project(np.vstack([base, base + c["spacing"] * L
                                   * rng.standard_normal(base.shape)]))
    elif g == "vertices":
        V = mesh.vertices
        pts = s.project(V[rng.choice(len(V), size=min(n, len(V)), replace=False)])
    elif g == "edges":
        T = mesh.triangles[rng.integers(len(mesh.triangles), size=n)]
        k = rng.integers(3, size=n)
        pts = s.project(0.5 * (mesh.vertices[T[np.arange(n), k]]
                               + mesh.vertices[T[np.arange(n), (k + 1) % 3]]))
    elif g == "symmetric":
        if c["kind"] == "torus":
            k = max(2, int(np.sqrt(n)))
            u, v = np.meshgrid(np.linspace(0, 2 * np.pi, k, endpoint=False),
                               np.linspace(0, 2 * np.pi, k + 1, endpoint=False))
            pts = s.point(u.ravel(), v.ravel())
        else:
            pts = s.project(mesh.vertices)
    else:  # one
        pts = s.sample(1, None, rng)
    pts = np.unique(pts, axis=0) if g in ("vertices", "edges", "symmetric") else pts
    lay = c["layout"]
    if lay == "float32":
        return pts.astype(np.float32)
    if lay == "strided":
        wide = np.zeros((len(pts), 6))
        wide[:, ::2] = pts
        return wide[:, ::2]
    if lay == "readonly":
        pts = pts.copy()
        pts.setflags(write=False)
        return pts
    if lay == "int" and c["scale"] >= 6.4e6:
        return np.round(pts).astype(np.int64)  # metres as integers
    return pts


def _must_refuse(c) -> bool:
    return c["gen"] in ("duplicates", "off")


def _may_refuse(c) -> bool:
    """Sets that may be refused: near-duplicates (clusters, float32 or integer rounding),
    points rounded off the surface (float32, integers), points without a unique closest
    point."""
    return _must_refuse(c) or c["gen"] == "cluster" or c["layout"] in ("float32", "int")


def _check_diagram(s, d, z):
    n = len(z)
    L = s.length_scale
    assert d.n_cells == n and d.areas.shape == (n,)
    assert np.isfinite(d.areas).all() and (d.areas >= 0).all()
    assert abs(d.areas.sum() - s.area) <= 1e-10 * s.area, (d.areas.sum(), s.area)
    p = d.pieces
    assert p.n_pieces >= 1 and (p.cell >= 0).all() and (p.cell < n).all()
    assert np.isfinite(p.vertices).all()
    if n > 1:
        tree = cKDTree(z)
        dist, _ = tree.query(p.vertices)
        owner = p.cell[np.repeat(np.arange(p.n_pieces), p.sizes)]
        mine = np.linalg.norm(p.vertices - z[owner], axis=1)
        # a corner is where a bisector plane crosses a triangle: its position along the
        # plane's normal is known to ~eps |x|^2 / |z_i - z_j| (the plane's offset cancels)
        dmin = tree.query(z, k=2)[0][:, 1].min()
        ext = np.abs(p.vertices).max() + np.abs(z).max()
        slack = 64 * np.finfo(float).eps * ext * (1 + ext / dmin) + 1e-12 * L
        assert (mine <= dist + slack).all(), float((mine - dist).max() / L)
        if dmin > 1e-6 * L and not s.mapped:
            # a generator lies on its own (flat) cell: no cell is empty
            assert (d.areas > 0).all(), np.flatnonzero(d.areas <= 0)


# every profile but quick gives each routine its full count; quick: a tenth of 10^3 each
@pytest.mark.parametrize("routine", ROUTINES)
@budget(0.1)
@given(data=st.data())
def test_restricted_voronoi_hostile(routine, data):
    c = data.draw(rvd_case(routine), label="case")
    with time_limit(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = surface_for(c["kind"], c["scale"], c["offset"])
        routine = f"rvd.{routine}"
        pts_in = _generators(s, c)
        try:
            d = s.tessellate(pts_in)
        except SphcvtError as exc:
            record(routine, refused(exc))
            assert _may_refuse(c), f"{c} refused: {exc}"
            assert str(exc)
            return
        assert not _must_refuse(c), f"{c['gen']} accepted"
        z = np.asarray(d.points)
        _check_diagram(s, d, z)
        ev = s.evaluator(None).evaluate(z)
        assert np.isfinite(ev.energy) and ev.energy >= 0
        assert np.isfinite(ev.gradient).all()
        assert abs(ev.moments.mass.sum() - s.area) <= 1e-10 * s.area
        np.testing.assert_allclose(ev.areas, d.areas, rtol=0, atol=1e-12 * s.area)
        record(routine, "ok")


# quick profile: 2 % of 10^3 per method (the slowest routines); CI and long: the full count
@pytest.mark.parametrize("method", METHODS)
@budget(0.02, minimum=8)
@given(c=rvd_case(), density=st.sampled_from([None, "exp6z2"]))
def test_rvd_first_iterations_hostile(method, c, density):
    with time_limit(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = surface_for(c["kind"], c["scale"], c["offset"])
        routine = f"rvd.{method}"
        pts_in = _generators(s, c)
        try:
            res = run(method, pts_in, density, surface=s,
                      stop=StopRule(tol=0, max_iter=2, max_evals=6), rng=0,
                      degree=4 if density else None)
        except SphcvtError as exc:
            record(routine, refused(exc))
            assert _may_refuse(c) or len(np.asarray(pts_in)) < 2, f"{c} refused: {exc}"
            return
        assert not _must_refuse(c), f"{c['gen']} accepted by {method}"
        assert res.points.shape == np.shape(np.asarray(pts_in))
        assert np.isfinite(res.points).all()
        assert (s.distance(res.points) <= 1e-8 * s.length_scale).all(), "left the surface"
        assert np.isfinite(res.energy) and res.energy >= 0
        hist = np.asarray(res.energy_history)
        assert np.isfinite(hist).all() and (hist >= 0).all()
        record(routine, "ok")


@pytest.mark.parametrize("solver", ["amg", "splu"])
def test_regression_preconditioner_of_1e9_clusters_on_a_planar_mesh(solver):
    """Found by the long profile (pnlcg, 2026-12-23): generators on mesh edges in clusters
    1e-9 apart give kite masses spanning ~1e16, and the coarsest AMG matrix factored as
    exactly singular (scipy RuntimeError).  The coarse solve now falls back to a
    pseudo-inverse, a singular direct factorization to the diagonal."""
    c = {"kind": "square", "scale": 1.0, "offset": 0.0, "gen": "edges", "n": 89, "seed": 89,
         "spacing": 1e-09, "layout": "c"}
    s = surface_for(c["kind"], c["scale"], c["offset"])
    pts = _generators(s, c)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run("pnlcg", pts, "exp6z2", surface=s, solver=solver, rng=0, degree=4,
                  stop=StopRule(tol=0, max_iter=2, max_evals=6))
    assert np.isfinite(res.points).all() and np.isfinite(res.energy) and res.energy >= 0
    assert (s.distance(res.points) <= 1e-8 * s.length_scale).all()
