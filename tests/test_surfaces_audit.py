"""The general-surface audit (triangle meshes, torus, the RVD evaluator, the BVH, the mesh
readers): duplicate generators refused by the evaluator, a crease's tangent plane independent
of the mesh's place and orientation, meshes far from the origin as precise as centred ones,
closest points on slivers, float32 STL files far from the origin, and mesh paths that are not
regular files."""

import os
import struct
import subprocess
import sys

import numpy as np
import pytest

from sphcvt import Torus, TriangleMesh
from sphcvt.errors import DuplicatePointsError, InputError


# --------------------------------------------------------------------------- helpers
def icosphere(k: int) -> tuple[np.ndarray, np.ndarray]:
    """A unit icosphere: the icosahedron bisected ``k`` times (vertices on the sphere)."""
    t = (1 + 5 ** 0.5) / 2
    V = [np.array(v, float) for v in
         [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t],
          [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]]
    V = [v / np.linalg.norm(v) for v in V]
    F = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(k):
        cache: dict = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = V[a] + V[b]
                V.append(m / np.linalg.norm(m))
                cache[key] = len(V) - 1
            return cache[key]

        F = [f for a, b, c in F for f in
             ((a, mid(a, b), mid(c, a)), (b, mid(b, c), mid(a, b)), (c, mid(c, a), mid(b, c)),
              (mid(a, b), mid(b, c), mid(c, a)))]
    return np.array(V), np.array(F)


def cube(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The unit cube's surface, each face an n x n grid of squares split in two."""
    g = np.linspace(0.0, 1.0, n + 1)
    verts: dict = {}
    F = []

    def vid(p):
        p = tuple(float(x) for x in p)
        if p not in verts:
            verts[p] = len(verts)
        return verts[p]

    for ax in range(3):
        u, v = (ax + 1) % 3, (ax + 2) % 3
        for side in (0.0, 1.0):
            for i in range(n):
                for j in range(n):
                    c = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = np.zeros(3)
                        p[ax], p[u], p[v] = side, g[i + di], g[j + dj]
                        c.append(vid(p))
                    if side == 0.0:
                        c = c[::-1]
                    F += [(c[0], c[1], c[2]), (c[0], c[2], c[3])]
    V = np.zeros((len(verts), 3))
    for p, i in verts.items():
        V[i] = p
    return V, np.array(F)


def edge_midpoints_and_corners() -> np.ndarray:
    """The unit cube's 12 edge midpoints and 8 corners (points on its creases)."""
    out = []
    for ax in range(3):
        for a in (0.0, 1.0):
            for b in (0.0, 1.0):
                p = np.zeros(3)
                p[ax], p[(ax + 1) % 3], p[(ax + 2) % 3] = 0.5, a, b
                out.append(p)
    out += [[a, b, c] for a in (0.0, 1.0) for b in (0.0, 1.0) for c in (0.0, 1.0)]
    return np.array(out)


QUARTER = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # exact 90° about z


def rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


# --------------------------------------------------------------------------- 1. duplicates
@pytest.mark.parametrize("kind", ["mesh", "torus"])
def test_the_rvd_evaluator_refuses_duplicate_generators(kind):
    # the copies had taken every triangle near them whole: cell areas summed to 12.725 on a
    # mesh of area 12.330, and on the torus the copies got arbitrary areas
    s = TriangleMesh(*icosphere(2)) if kind == "mesh" else Torus()
    z = s.sample(10, rng=0)
    for dup in (z[0], z[0] + 1e-12 * s.length_scale * np.array([0.6, 0.0, 0.8])):
        zz = np.vstack([z, s.project(dup[None])])
        with pytest.raises(DuplicatePointsError, match=r"indices \(0, 10\)"):
            s.evaluate(zz)
        with pytest.raises(DuplicatePointsError, match=r"1e-10 \* length_scale"):
            s.evaluator(None).evaluate(zz)
    # generators 1e-8 of the size apart are no duplicates: the areas add up
    near = s.project((z[0] + 1e-8 * s.length_scale * np.array([0.6, 0.0, 0.8]))[None])
    ev = s.evaluate(np.vstack([z, near]))
    assert ev.areas.sum() == pytest.approx(s.area, rel=1e-9)


def test_restricted_voronoi_refuses_coincident_generators_without_a_length_scale():
    from sphcvt.tessellation.rvd import restricted_voronoi

    V, F = icosphere(1)
    z = TriangleMesh(V, F).sample(6, rng=0)
    with pytest.raises(DuplicatePointsError, match=r"indices \(2, 6\)"):
        restricted_voronoi(V, F, np.vstack([z, z[2:3]]))
    pieces = restricted_voronoi(V, F, z)
    assert np.bincount(pieces.cell, minlength=6).min() > 0


def test_a_retraction_folding_two_generators_onto_a_corner_is_a_step_too_long():
    # TriangleMesh.retract folds both generators onto the cube's convex corner (1, 1, 1); the
    # evaluator then reported an area of 6.103 on a cube of area 6.  Now it refuses them, and
    # the line search takes that for a step too long and shortens it
    from sphcvt.optimize.linesearch import strong_wolfe

    M = TriangleMesh(*cube(1))
    z = M.sample(12, rng=0)
    z[0], z[1] = [0.9, 0.95, 1.0], [1.0, 0.9, 0.95]
    d = np.zeros_like(z)
    d[0], d[1] = [0.5, 0.5, 0.0], [0.0, 0.5, 0.5]
    new, _ = M.retract(z, d, 1.0)
    np.testing.assert_array_equal(new[0], new[1])
    ev = M.evaluator(None)
    with pytest.raises(DuplicatePointsError, match=r"indices \(0, 1\)"):
        ev.evaluate(new)
    tried = []

    def evaluate(p):
        tried.append(p)
        return ev.evaluate(p)

    e0 = ev.evaluate(z)
    res = strong_wolfe(evaluate, z, d, e0.energy + 1.0, -1.0, retract=M.retract, alpha0=1.0)
    assert len(tried) >= 2 and res.ok and 0 < res.alpha < 1
    assert np.linalg.norm(res.evaluation.points[0] - res.evaluation.points[1]) > 1e-3
    assert res.evaluation.areas.sum() == pytest.approx(6.0, rel=1e-12)


# --------------------------------------------------------------------------- 2. creases
def test_a_crease_tangent_plane_does_not_depend_on_the_mesh_orientation():
    # generators on the cube's edges and corners took the triangle the BVH's traversal met
    # first, which a 90-degree turn changed: gradient rows moved by 8e-2
    V, F = cube(3)
    M = TriangleMesh(V, F)
    z = np.r_[edge_midpoints_and_corners(), M.sample(10, rng=1)]
    v = np.tile([0.3, -0.2, 0.7], (len(z), 1))
    e1 = M.evaluate(z)
    for Q, t in ((QUARTER, np.zeros(3)), (rotation(3), np.array([3.0, -2.0, 5.0]))):
        M2 = TriangleMesh(V @ Q.T + t, F)
        z2 = z @ Q.T + t
        np.testing.assert_array_equal(M2.locate(z2), M.locate(z))
        e2 = M2.evaluate(z2)
        np.testing.assert_allclose(e2.gradient @ Q, e1.gradient, rtol=0, atol=1e-14)
        np.testing.assert_allclose(M2.tangent(z2, v @ Q.T) @ Q, M.tangent(z, v), rtol=0,
                                   atol=1e-14)
    # of the triangles a point on an edge lies on, the one of the lowest index
    tri = M.locate(z[:20])
    for p, k in zip(z[:20], tri):
        on = [i for i, f in enumerate(F) if _on_triangle(p, V[f])]
        assert len(on) >= 2 and k == min(on)


def _on_triangle(p, corners, eps=1e-12):
    a, b, c = corners
    n = np.cross(b - a, c - a)
    if abs(np.dot(p - a, n)) > eps * np.linalg.norm(n):
        return False
    lam = np.linalg.lstsq(np.stack([b - a, c - a], 1), p - a, rcond=None)[0]
    return lam.min() >= -eps and lam.sum() <= 1 + eps


def test_lbfgs_on_a_turned_cube_finds_the_turned_cvt():
    # the orientation-dependent choice steered L-BFGS to another CVT (E = 0.321226 against
    # 0.323906 for the cube as given, generators 0.67 apart).  (P-L-BFGS still may differ: its
    # kite masses on this cube's exactly degenerate bisectors depend on the generators' order,
    # which its spatial sort takes from the coordinates; a preconditioner's weights only.)
    import warnings

    from sphcvt.optimize import StopRule, run

    V, F = cube(2)
    M = TriangleMesh(V, F)
    M2 = TriangleMesh(V @ QUARTER.T, F)
    z = np.r_[edge_midpoints_and_corners()[:6], M.sample(10, rng=0)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r1 = run("lbfgs", z, surface=M, stop=StopRule(tol=1e-7, max_evals=400))
        r2 = run("lbfgs", z @ QUARTER.T, surface=M2, stop=StopRule(tol=1e-7, max_evals=400))
    assert r1.converged and r2.converged
    assert r2.energy == pytest.approx(r1.energy, rel=1e-12)
    np.testing.assert_allclose(r2.points @ QUARTER, r1.points, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- 3. far meshes
def test_a_mesh_far_from_the_origin_evaluates_as_the_centred_mesh():
    # pieces and fans computed in absolute coordinates lost the digits of the offset: the
    # gradient of a unit mesh at 1e6 was 1e-10 off, of a 1 mm mesh 1e-6
    V, F = icosphere(2)
    o = np.array([1.0e6 + 0.3, -7.0e5 - 0.1, 3.0e5 + 0.7])
    Mo = TriangleMesh(V + o, F)
    assert np.abs(Mo.local_origin - o).max() <= 2.0
    Mc = TriangleMesh(Mo.vertices - Mo.local_origin, F)   # the same mesh, centred exactly
    assert not Mc.local_origin.any()
    # generators far from 0 stand for their closest points about the origin (their rounding
    # there, 1e-10, is taken off): the centred mesh evaluates those
    zo = Mo.sample(30, rng=0)
    z = Mc.project(zo - Mo.local_origin)            # the difference is exact
    ec = Mc.evaluator(None).evaluate(z)
    eo = Mo.evaluator(None).evaluate(zo)
    assert eo.energy == pytest.approx(ec.energy, rel=1e-13)
    np.testing.assert_allclose(eo.gradient, ec.gradient, rtol=0,
                               atol=1e-13 * np.abs(ec.gradient).max())
    np.testing.assert_allclose(eo.residuals, ec.residuals, rtol=0, atol=1e-9)
    np.testing.assert_allclose(eo.areas, ec.areas, rtol=1e-13)
    np.testing.assert_allclose(eo.constrained_centroids - Mo.local_origin,
                               ec.constrained_centroids, rtol=0, atol=2e-10)
    # the diagram and the samples are in the mesh's coordinates
    d = eo.diagram
    assert np.abs(d.pieces.vertices - o).max() < 2.0
    assert Mo.distance(Mo.sample(100, rng=1)).max() < 1e-9
    # against the unit icosphere itself: the same energy to the rounding of V + o (1e-10)
    Mu = TriangleMesh(V, F)
    zu = Mu.sample(30, rng=0)
    eu = Mu.evaluator(None).evaluate(zu)
    eg = Mo.evaluator(None).evaluate(Mo.project(zu + o))
    assert eg.energy == pytest.approx(eu.energy, rel=1e-9)
    np.testing.assert_allclose(eg.residuals, eu.residuals, rtol=0, atol=1e-8)


def _run_on_a_far_millimetre_mesh(method: str):
    """``method`` from 20 samples of a 1 mm icosphere placed at ~1e6 m: the result, and the
    r_rms of its points measured on the centred mesh."""
    import warnings

    from sphcvt.optimize import StopRule, run

    V, F = icosphere(2)
    V = V * 1e-3
    o = np.array([1e6, -7e5, 3e5])
    Mc, Mo = TriangleMesh(V, F), TriangleMesh(V + o, F)
    z = Mc.sample(20, rng=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ro = run(method, z + o, surface=Mo, stop=StopRule(tol=1e-6, max_evals=300))
    return ro, Mc.evaluator(None).evaluate(Mc.project(ro.points - o)).r_rms


def test_plbfgs_on_a_millimetre_mesh_far_from_the_origin_converges_truthfully():
    # a 1 mm icosphere at ~1e6 m: P-L-BFGS reported converged at r_rms 9.1e-7 where the
    # centred mesh measured 1.2e-5 (the residuals and the gradient were rounding)
    ro, true = _run_on_a_far_millimetre_mesh("plbfgs")
    assert ro.converged and ro.r_rms <= 1e-6
    assert true <= 1.2e-6 and true == pytest.approx(ro.r_rms, rel=0.1)


def test_lloyd_on_a_far_mesh_keeps_its_residuals_honest():
    # generators rounded at 1e6 lie off a 1 mm mesh by ~1e-7 of its size: one just inside it
    # was closer to its centroid than the centroid's projection, and the tie test of the
    # constrained centroid made its residual 0 (Lloyd "converged" at r_rms 0.0, 5e-5 from
    # a CVT)
    ro, true = _run_on_a_far_millimetre_mesh("lloyd")
    assert ro.r_rms > 0 and true == pytest.approx(ro.r_rms, rel=0.1)


def test_meshes_near_the_origin_keep_their_numbers():
    # the local origin of a mesh that reaches the origin is 0: nothing is moved
    for V, F in (icosphere(2), cube(2)):
        M = TriangleMesh(V, F)
        assert not M.local_origin.any() and M.centred() is M
        assert M._local is M.vertices   # the mesh's own coordinates are the given ones


# --------------------------------------------------------------------------- 4. slivers
def _sliver_mesh():
    n, h = 50, 1e-4
    x = np.linspace(0, 1, n + 1)
    V = np.r_[np.c_[x, np.zeros(n + 1), np.zeros(n + 1)], [[0.5, h, 0]], [[0.5, -h, 0]]]
    F = np.r_[[(i, i + 1, n + 1) for i in range(n)], [(i + 1, i, n + 2) for i in range(n)]]
    q, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))
    return TriangleMesh(V @ q.T, F)


def test_projection_onto_slivers_is_idempotent():
    # triangles of aspect 5000: Ericson's region test moved points on the mesh by 2e-8 of its
    # size, and the mesh's own samples raised a ProjectionWarning
    import warnings

    M = _sliver_mesh()
    z = M.sample(200, rng=0)
    p1 = M.project(z)
    p2 = M.project(p1)
    L = M.length_scale
    assert np.abs(p1 - z).max() < 1e-13 * L
    assert np.abs(p2 - p1).max() < 1e-15 * L
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        M.validate_points(z)
        M.tessellate(z)


def test_closest_point_on_triangle_is_optimal():
    # the closest point q of a triangle to p is the one with (p - q)·(x - q) <= 0 at its
    # three corners x (the function is linear in x): checked for random triangles, slivers
    # among them, and points near, far, inside and beside them
    from sphcvt.tessellation.bvh import closest_point_on_triangle, closest_point_triangle

    rng = np.random.default_rng(7)
    worst = 0.0
    for k in range(3000):
        A = rng.normal(size=(3, 3))
        if k % 3 == 1:   # a sliver
            A[2] = 0.5 * (A[0] + A[1]) + 1e-4 * rng.normal(size=3)
        p = A.mean(axis=0) + rng.normal(size=3) * (10.0 ** rng.uniform(-6, 1))
        u, v, w, *q = closest_point_on_triangle(*A.ravel(), *p)
        q = np.array(q)
        lam = np.array([u, v, w])
        assert lam.min() >= 0 and lam.sum() == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(lam @ A, q, rtol=0, atol=1e-9 * np.abs(A).max())
        assert closest_point_triangle(*A.ravel(), *p) == (u, v, w)
        scale = np.abs(A).max() * max(np.linalg.norm(p - q), 1.0)
        worst = max(worst, float(((A - q) @ (p - q)).max()) / scale)
    assert worst < 1e-12
    # on an edge or a vertex: exact zeros for the corners off it
    A = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0]])
    assert closest_point_triangle(*A.ravel(), 0.5, -1.0, 0.3) == (0.5, 0.5, 0.0)
    assert closest_point_triangle(*A.ravel(), 2.0, -1.0, 0.0) == (0.0, 1.0, 0.0)


# --------------------------------------------------------------------------- 5. STL files
def _write_stl(path, V, F, *, corners=None):
    P = (V[F] if corners is None else corners).astype(np.float32)
    with open(path, "wb") as f:
        f.write(b"audit".ljust(80, b" "))
        f.write(struct.pack("<I", len(P)))
        for t in P:
            f.write(struct.pack("<12f", 0, 0, 0, *t.ravel().astype(float)) + b"\0\0")


def test_a_float32_stl_far_from_the_origin_keeps_its_vertices(tmp_path):
    # edges >= 0.4 at 1e6: the weld radius (4 float32 steps of the largest coordinate, 0.48)
    # and chained welds merged the whole mesh, reported as "mesh triangles must have shape
    # (nt, 3) with nt >= 1, got (0, 3)"
    V, F = icosphere(2)
    W = V * 1.6 + np.array([1e6, -7e5, 3e5])
    path = tmp_path / "far.stl"
    _write_stl(path, W, F)
    m = TriangleMesh.read(path)
    assert len(m.vertices) == 162 and len(m.triangles) == 320
    assert m.euler_characteristic == 2 and m.boundary is None
    W32 = W.astype(np.float32).astype(float)
    assert m.area == pytest.approx(TriangleMesh(W32, F).area, rel=1e-12)


def test_merging_never_collapses_a_triangle():
    # corners within the float32 radius of each other, chained, but each triangle's edge
    # longer than five radii: nothing merges across an edge
    from sphcvt.surfaces.mesh import merge_vertices

    x = np.arange(12) * 0.1
    P = np.r_[np.c_[x, np.zeros(12), np.zeros(12)], np.c_[x + 0.05, np.ones(12), np.zeros(12)]]
    T = np.array([(i, i + 1, 12 + i) for i in range(11)] + [(i + 1, 13 + i, 12 + i)
                                                          for i in range(11)])
    _, T2 = merge_vertices(P, T, rel=0.5)   # a radius of 0.8: far more than the edges
    np.testing.assert_array_equal(T2, T)


def test_a_file_whose_triangles_all_collapse_says_so(tmp_path):
    V = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0]])
    corners = np.array([[V[0], V[0], V[1]], [V[1], V[2], V[2]]])
    path = tmp_path / "flat.stl"
    _write_stl(path, V, None, corners=corners)
    with pytest.raises(InputError, match=r"each of its 2 triangles has two corners at the same "
                                         r"place.*no triangle is left"):
        TriangleMesh.read(path)


# --------------------------------------------------------------------------- 9. special files
SPHCVT = [sys.executable, "-m", "sphcvt"]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
@pytest.mark.parametrize("kind", ["fifo", "zero"])
def test_mesh_paths_that_are_not_regular_files_are_refused(tmp_path, kind):
    # a FIFO named fifo.obj hung for ever; a link zero.stl -> /dev/zero grew without limit
    if kind == "fifo":
        path = tmp_path / "fifo.obj"
        os.mkfifo(path)
        what = "a named pipe"
    else:
        if not os.path.exists("/dev/zero"):
            pytest.skip("no /dev/zero")
        path = tmp_path / "zero.stl"
        os.symlink("/dev/zero", path)
        what = r"a link to '/dev/zero'\) is a device"
    code = ("import sphcvt, sys\ntry:\n    sphcvt.TriangleMesh.read(sys.argv[1])\n"
            "except sphcvt.errors.InputError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0
    import re

    assert re.search(rf"mesh file '.*{path.name}'.*{what}.*not a regular file", out.stdout)
    np.save(tmp_path / "pts.npy", np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]))
    cli = subprocess.run(SPHCVT + ["voronoi", "--surface", f"mesh:{path}",
                                   str(tmp_path / "pts.npy")],
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 2
    assert "--surface" in cli.stderr and "not a regular file" in cli.stderr
    assert "Traceback" not in cli.stderr
