"""Triangle meshes as surfaces: reading, validation, projection, sampling, every method."""

import os
import warnings

import numpy as np
import pytest
from scipy import stats
from scipy.spatial import ConvexHull

import sphcvt
from sphcvt import TriangleMesh
from sphcvt.errors import InputError
from sphcvt.tessellation.evaluation import CellMoments
from sphcvt.optimize import METHODS, StopRule, run


def ico(level=2):
    v = sphcvt.icosahedral(level)
    return v, ConvexHull(v).simplices


@pytest.fixture(scope="module")
def sphere_mesh():
    return TriangleMesh(*ico(2))


def pyvista_example(name):
    pv = pytest.importorskip("pyvista")
    return os.path.join(os.path.dirname(pv.examples.__file__), name)


@pytest.mark.parametrize("ext", ["obj", "ply", "stl", "vtk", "off"])
def test_read_formats(tmp_path, ext):
    import meshio

    v, t = ico(2)
    path = tmp_path / f"m.{ext}"
    meshio.write_points_cells(str(path), v, [("triangle", t)])
    m = TriangleMesh.read(path)
    assert len(m.triangles) == len(t) and len(m.vertices) == len(v)  # STL merged back
    assert m.area == pytest.approx(TriangleMesh(v, t).area, rel=1e-6)  # STL stores float32
    assert m.euler_characteristic == 2 and m.boundary is None


def test_quads_are_split_and_planar_files_padded(tmp_path):
    import meshio

    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    meshio.write_points_cells(str(tmp_path / "q.vtk"), pts, [("quad", np.array([[0, 1, 2, 3]]))])
    m = TriangleMesh.read(tmp_path / "q.vtk")
    assert len(m.triangles) == 2 and m.area == pytest.approx(1.0)
    assert m.euler_characteristic == 1 and len(m.boundary) == 4


@pytest.mark.parametrize("case,needle", [
    ("nan", "contains NaN"),
    ("index", "indexes a vertex outside"),
    ("repeat", "repeats a vertex"),
    ("flat", "has zero area"),
    ("duplicate", "are the same point"),
    ("edge", "is shared by 3 triangles"),
    ("vertex", "separate fans of triangles meet at vertex"),
])
def test_bad_meshes_are_refused_with_a_clear_error(case, needle):
    v, t = ico(1)
    v = v.copy()
    t = t.copy()
    if case == "nan":
        v[3, 1] = np.nan
    elif case == "index":
        t[5, 2] = len(v)
    elif case == "repeat":
        t[0, 1] = t[0, 0]
    elif case == "flat":
        v = np.vstack([v, 0.5 * (v[t[0, 0]] + v[t[0, 1]])])
        t = np.vstack([t, [t[0, 0], t[0, 1], len(v) - 1]])
    elif case == "duplicate":
        v = np.vstack([v, v[:1]])
        t = np.vstack([t, [len(v) - 1, 1, 2]])
    elif case == "edge":
        v = np.vstack([v, [[2.0, 2.0, 2.0]]])
        t = np.vstack([t, [t[0, 0], t[0, 1], len(v) - 1]])
    elif case == "vertex":  # two tetrahedra touching at one vertex
        a = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
        v = np.vstack([a, -a[1:]])
        f = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
        t = np.vstack([f, np.where(f == 0, 0, f + 3)])
    with pytest.raises(ValueError, match=needle):
        TriangleMesh(v, t)


CUBE_V = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
CUBE_Q = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
#: the cube's vertex lines (OFF: "x y z", OBJ: "v x y z") and faces (OFF: "4 i j k l", 0-based;
#: OBJ: "f i j k l", 1-based), the pieces of the format tests' files
CUBE_OFF_V = "".join(f"{x} {y} {z}\n" for x, y, z in CUBE_V)
CUBE_OFF_F = "".join(f"4 {' '.join(map(str, q))}\n" for q in CUBE_Q)
CUBE_OBJ_V = "".join(f"v {x} {y} {z}\n" for x, y, z in CUBE_V)
CUBE_OBJ_F = "".join("f " + " ".join(str(i + 1) for i in q) + "\n" for q in CUBE_Q)


def _write_refused_by_meshio(tmp_path):
    """Cube files other tools write that meshio refuses: an OBJ with one shared normal (``vn``
    indexed apart from ``v``), an OFF of quadrilaterals with a colour per face, legacy VTK
    POLYDATA and XML .vtp (as VTK / ParaView / pyvista save surfaces)."""
    pv = pytest.importorskip("pyvista")
    obj = tmp_path / "cube.obj"
    obj.write_text("# exported\n" + CUBE_OBJ_V + "vn 0 0 1\nvt 0 0\n"
                   + "".join("f " + " ".join(f"{i + 1}/1/1" for i in q) + "\n" for q in CUBE_Q))
    off = tmp_path / "cube.off"
    off.write_text("OFF\n# a comment\n8 6 0\n" + CUBE_OFF_V
                   + "".join(f"4 {' '.join(map(str, q))} 255 0 0\n" for q in CUBE_Q))
    faces = np.hstack([[4, *q] for q in CUBE_Q])
    cube = pv.PolyData(np.array(CUBE_V, float), faces)
    cube.save(tmp_path / "cube.vtk")
    cube.save(tmp_path / "cube.vtp")
    return [obj, off, tmp_path / "cube.vtk", tmp_path / "cube.vtp"]


def test_files_meshio_refuses_are_read_by_the_other_readers(tmp_path):
    import meshio

    for path in _write_refused_by_meshio(tmp_path):
        with pytest.raises((Exception, SystemExit)):   # what the reader chain works around
            meshio.read(path)
        m = TriangleMesh.read(path)
        assert len(m.vertices) == 8 and len(m.triangles) == 12, path
        assert m.area == pytest.approx(6.0, rel=1e-14) and m.euler_characteristic == 2
        assert m.boundary is None
        from sphcvt.geodesic.meshing import load_mesh

        g = load_mesh(path)               # the geodesic backend reads the same files
        assert g.n_triangles == 12


def _cube_variants():
    vs, fs, ov = CUBE_OFF_V, CUBE_OFF_F, CUBE_OBJ_V
    return {
        "coff.off": "COFF\n8 6 0\n" + "".join(f"{x} {y} {z} 255 0 0 255\n" for x, y, z in CUBE_V)
                    + fs,
        "noff.off": "NOFF\n8 6 0\n" + "".join(f"{x} {y} {z} 0 0 1\n" for x, y, z in CUBE_V) + fs,
        "4off.off": "4OFF\n8 6 0\n" + "".join(f"{2 * x} {2 * y} {2 * z} 2\n" for x, y, z in CUBE_V)
                    + fs,
        "counts_on_header.off": "OFF 8 6 0\n" + vs + fs,
        "comment_first.off": "# made by a tool\nOFF\n8 6 0\n" + vs + fs,
        "lowercase.off": "off\n8 6 0\n" + vs + fs,
        "free_format.off": "OFF\n8 6 0\n" + vs.replace("\n", " ") + "\n" + fs,
        "negative.obj": ov + "".join("f " + " ".join(str(i - 8) for i in q) + "\n"
                                     for q in CUBE_Q),
        "continued.obj": ov + "".join("f " + " \\\n".join(str(i + 1) for i in q) + "\n"
                                      for q in CUBE_Q),
        "bom.obj": "\ufeff" + ov + "vn 0 0 1\n" + "".join(
            "f " + " ".join(f"{i + 1}//1" for i in q) + "\n" for q in CUBE_Q),
    }


@pytest.mark.parametrize("name", sorted(_cube_variants()))
def test_obj_and_off_variants_other_tools_write(tmp_path, name):
    # header variants (COFF, NOFF, 4OFF with w = 2, counts on the header line, a comment
    # first, lowercase, free format), OBJ with relative (negative) indices, backslash
    # continuations, a byte-order mark: the same cube
    path = tmp_path / name
    path.write_text(_cube_variants()[name], encoding="utf-8")
    m = TriangleMesh.read(path)
    assert len(m.vertices) == 8 and len(m.triangles) == 12
    assert m.area == pytest.approx(6.0, rel=1e-14) and m.boundary is None
    np.testing.assert_allclose(np.sort(m.vertices, axis=0), np.sort(np.array(CUBE_V, float),
                                                                      axis=0))


def test_odd_bytes_in_mesh_files_are_read_or_refused_cleanly(tmp_path):
    from sphcvt.errors import InputError

    latin = tmp_path / "latin.obj"              # a Latin-1 group name
    latin.write_bytes(("g caf\xe9\n" + CUBE_OBJ_V + CUBE_OBJ_F).encode("latin-1"))
    assert len(TriangleMesh.read(latin).triangles) == 12
    vtk = tmp_path / "bad.vtk"                  # VTK echoes the damaged bytes on stderr
    vtk.write_bytes(b"# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n"
                    b"0 0 0 1 0 0 0 1 0\nPOLYG\xe9NS 1 4\n3 0 1 2\n")
    with pytest.raises(InputError, match="bad.vtk"):
        TriangleMesh.read(vtk)
    ndim = tmp_path / "ndim.off"
    ndim.write_text("nOFF\n3\n8 6 0\n")
    with pytest.raises(InputError, match="nOFF"):
        TriangleMesh.read(ndim)


def test_damaged_files_of_those_formats_stay_refused(tmp_path):
    # a damaged OFF (a face with a vertex out of range: read, then refused by the index
    # check; a short vertex list: meshio's own refusal, no fallback) is refused naming it
    from sphcvt.errors import InputError

    bad = tmp_path / "bad.off"
    bad.write_text("OFF\n8 6 0\n" + CUBE_OFF_V + "".join(CUBE_OFF_F.splitlines(True)[:-1])
                   + "4 0 1 2 99\n")
    with pytest.raises(InputError, match="outside"):
        TriangleMesh.read(bad)
    short = tmp_path / "short.off"
    short.write_text("OFF\n8 6 0\n0 0 0\n1 0 0\n4 0 1 2 3\n")
    with pytest.raises(InputError, match="could not be read .meshio: "):
        TriangleMesh.read(short)


@pytest.mark.parametrize("suffix", [".ply", ".vtk", ".obj", ".stl", ".off"])
def test_unparsable_mesh_files_are_an_input_error(tmp_path, suffix):
    # meshio calls sys.exit for some files it cannot parse (PLY, VTK): that must not end
    # the caller's process, and the command line must exit 2 naming the flag
    import subprocess
    import sys

    from sphcvt.errors import InputError

    path = tmp_path / f"junk{suffix}"
    path.write_text("garbage\n")
    with pytest.raises(InputError, match="could not be read|no triangles|no vertices|points"):
        TriangleMesh.read(path)
    proc = subprocess.run([sys.executable, "-m", "sphcvt", "ccvt", "-n", "20", "--surface",
                           f"mesh:{path}"], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert "--surface" in proc.stderr and "Traceback" not in proc.stderr


def test_a_real_non_manifold_file_is_refused():
    with pytest.raises(ValueError, match="not a 2-manifold"):
        TriangleMesh.read(pyvista_example("airplane.ply"))


def test_projection_is_the_closest_point(sphere_mesh):
    m = sphere_mesh
    rng = np.random.default_rng(0)
    q = rng.standard_normal((300, 3)) * 1.5
    p, tri, d = m.closest(q)
    # brute force over all triangles by sampling them densely
    dense = m.sample(400000, None, 1)
    from scipy.spatial import cKDTree

    near, _ = cKDTree(dense).query(q)
    assert (d <= near + 1e-12).all() and (near - d).max() < 5e-3
    np.testing.assert_allclose(m.project(p), p, atol=1e-15)
    nrm = m.normals_at(p)
    assert np.abs(np.einsum("ij,ij->i", m.tangent(p, nrm), nrm)).max() < 1e-15
    with pytest.raises(ValueError, match="must lie on the mesh"):
        m.validate_points(q[:3])
    np.testing.assert_allclose(m.validate_points(q[:3], normalize=True), p[:3])


def test_sampling_is_uniform_by_area():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [3, 0, 0], [0, 0, 2]], float)
    t = np.array([[0, 1, 2], [0, 1, 4], [1, 3, 4]])
    m = TriangleMesh(v, t)
    x = m.sample(120000, None, 2)
    tri = m.closest(x)[1]
    expected = m.rvd_mesh().areas / m.area * len(x)
    assert stats.chisquare(np.bincount(tri, minlength=3), expected).pvalue > 1e-3
    # within the first triangle (the unit right triangle) x has density 2 (1 - x)
    inside = x[tri == 0]
    assert stats.kstest(inside[:, 0], lambda s: 1 - (1 - s) ** 2).pvalue > 1e-3


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_runs_on_a_mesh(sphere_mesh, method):
    opts = {"eval_every": 4} if method in ("macqueen", "plloyd") else {}
    if method == "newton":  # needs an exact Hessian: a clear error, before any work
        assert not sphere_mesh.has_hessian
        with pytest.raises(InputError, match="exact Hessian"):
            run(method, 30, "exp6z2", surface=sphere_mesh, stop=StopRule(tol=1e-3, max_evals=12))
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run(method, 30, "exp6z2", surface=sphere_mesh,
                  stop=StopRule(tol=1e-3, max_evals=12), rng=3, **opts)
    assert res.energy < res.energy_history[0]
    assert sphere_mesh.distance(res.points).max() < 1e-12


def test_a_standard_mesh_from_a_package(tmp_path):
    """pyvista's nut.ply (shipped with the package, no network): closed, genus 1."""
    m = TriangleMesh.read(pyvista_example("nut.ply"))
    assert m.euler_characteristic == 0 and m.boundary is None
    res = sphcvt.lbfgs(150, None, surface=m, stop=StopRule(tol=1e-4, max_evals=200), rng=4)
    d = m.tessellate(res.points)
    assert d.areas.sum() == pytest.approx(m.area, rel=1e-12)
    assert res.energy < 0.6 * res.energy_history[0]


def test_signature_and_equality(sphere_mesh):
    v, t = ico(2)
    assert TriangleMesh(v, t) == sphere_mesh
    assert TriangleMesh(*ico(1)) != sphere_mesh
    assert sphere_mesh.signature()["n_triangles"] == len(t)


def test_triangles_indexing_missing_vertices_are_refused_with_the_file(tmp_path):
    # issue 17's long fuzz run: OBJ/PLY files whose faces name vertices that do not exist
    # gave IndexError tracebacks (before the constructor's own check, in the vertex merge)
    p = tmp_path / "bad.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 99999999999\n")
    # the index as written in the file (1-based), with its line (helper-57's audit: it had
    # been given 0-based, "[0, 1, 98] ... outside 0..2")
    with pytest.raises(InputError, match=r"bad\.obj.*line 6: face 'f 1 2 99999999999' refers "
                                         r"to a vertex beyond the file's 4 \(OBJ indices 1\.\.4"):
        sphcvt.TriangleMesh.read(p)


def test_generators_held_on_a_ridge():
    # a roof: two rectangles meeting in a ridge along the z axis (slopes -0.2).  A generator
    # on the ridge whose mass centroid lies above it has its closest point on the ridge (the
    # feet on both planes fall beyond it): it is held there, and its gradient is the part
    # along the ridge, 2 m (z - proj(c))·e.  With the centroid below the ridge the closest
    # point lies on a face and the gradient is left alone; so is a generator on a face
    V = np.array([[-1, -0.2, 0], [0, 0, 0], [1, -0.2, 0], [-1, -0.2, 1], [0, 0, 1],
                  [1, -0.2, 1]], float)
    roof = TriangleMesh(V, np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]]))
    assert roof.creased
    z = np.array([[0.0, 0.0, 0.5], [-0.5, -0.1, 0.3]])
    assert list(roof.on_features(z)) == [True, False]
    mass = np.array([0.1, 0.1])
    e = np.array([0.0, 0.0, 1.0])
    for height, shift, held in ((0.05, 0.0, True), (0.05, 9e-5, True), (-0.05, 0.0, False)):
        c = np.array([[0.0, height, 0.5 + shift], [-0.5, -0.1 + height, 0.3]])
        M = mass[:, None] * c
        mom = CellMoments(mass=mass, first_moment=M, energy=np.zeros(2), points=z,
                          surface=roof)
        raw = roof.tangent(z, mom.ambient_gradient)
        assert np.linalg.norm(raw[0]) > 1e-3          # one face's plane says "move across"
        g = roof.crease_gradient(mom, raw)
        np.testing.assert_array_equal(g[1], raw[1])
        if held:
            np.testing.assert_allclose(roof.project(c[:1])[0, :2], [0.0, 0.0], atol=1e-12)
            np.testing.assert_allclose(g[0], 2 * mass[0] * (z[0, 2] - c[0, 2]) * e,
                                       atol=1e-15)
        else:
            np.testing.assert_array_equal(g[0], raw[0])
    # a flat mesh is not creased, whatever its triangles' orientation
    flat = TriangleMesh(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float),
                        np.array([[0, 1, 2], [0, 2, 3]]))
    assert not flat.creased
    flipped = TriangleMesh(flat.vertices, np.array([[0, 1, 2], [0, 3, 2]]))
    assert not flipped.creased


def test_the_evaluator_passes_its_gradient_through_crease_gradient(monkeypatch):
    # the wiring: the RVD evaluator hands its tangent gradient and moments to the surface's
    # crease_gradient and returns what that gives (which rows it changes is the ridge test
    # above: on this convex roof no generator is held, so the evaluator's own gradient could
    # not tell whether the call happens)
    V = np.array([[-1, -0.2, 0], [0, 0, 0], [1, -0.2, 0], [-1, -0.2, 1], [0, 0, 1],
                  [1, -0.2, 1]], float)
    roof = TriangleMesh(V, np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]]))
    z = np.array([[0.0, 0.0, 0.45], [-0.6, -0.12, 0.2], [0.6, -0.12, 0.8], [-0.5, -0.1, 0.8]])
    plain = roof.evaluate(z)
    M = plain.moments.first_moment
    raw = roof.tangent(z, plain.moments.ambient_gradient)
    seen = []

    def marked(moments, gradient):
        seen.append((moments.first_moment.copy(), moments.mass.copy(), gradient.copy()))
        return np.full_like(gradient, 7.0)

    monkeypatch.setattr(roof, "crease_gradient", marked)
    ev = roof.evaluate(z)
    assert len(seen) == 1 and np.all(ev.gradient == 7.0)
    np.testing.assert_allclose(seen[0][0], M, rtol=1e-14)
    np.testing.assert_allclose(seen[0][2], raw, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("seed", [2, 3])
def test_a_ccvt_on_a_creased_mesh_reaches_its_tolerance(monkeypatch, seed):
    # pyvista's hex nut (sharp creases): 1,000 sites.  With the crease handling (the exact
    # velocity of the retraction where it folds onto a crease and the one-sided phi'(0),
    # generators stuck on the wrong face moved to their constrained centroids, the gradient of
    # generators held on a crease along it, a constrained Lloyd step after a failed line
    # search) P-L-BFGS converges from both starts (seed 2 stopped at r_rms 3e-5 on failed
    # line searches before the velocity was exact); without any of it, it stops on a failed
    # line search far above the tolerance (seed 2: r_rms 5.9e-3 after 959 evaluations)
    from sphcvt.optimize import StopRule, run
    from sphcvt.surfaces._embedded import EmbeddedSurface

    nut = TriangleMesh.read(pyvista_example("nut.ply"))
    assert nut.creased
    z = nut.sample(1000, None, np.random.default_rng(seed))
    stop = StopRule(tol=1e-5, max_evals=2500)
    res = run("plbfgs", z, None, surface=nut, stop=stop)
    assert res.converged and res.r_rms <= 1e-5 and res.r_max < 1e-3
    ls = res.info["line_search"]
    assert ls.get("jumped_generators", 0) > 0
    assert nut.evaluate(res.points).r_rms <= 1e-5
    if seed != 2:
        return
    with monkeypatch.context() as mp:
        mp.setattr(TriangleMesh, "creased", property(lambda self: False))
        mp.setattr(TriangleMesh, "crease_gradient", lambda self, moments, gradient: gradient)
        mp.setattr(TriangleMesh, "retract", EmbeddedSurface.retract)
        bare = run("plbfgs", z, None, surface=nut, stop=stop)
    assert not bare.converged and bare.r_rms > 2e-5
    assert bare.evaluations < stop.max_evals and "no sufficient decrease" in bare.message


@pytest.mark.parametrize("angle", [60.0, 120.0])
def test_the_line_search_slope_on_a_crease_is_the_one_sided_derivative(angle):
    # a roof whose two faces meet at a ridge, their normals `angle` degrees apart: generators
    # on the ridge with directions pointing across it move onto the other face (60 degrees)
    # or are folded onto the ridge (120 degrees); the slope the line search starts from is
    # the one-sided derivative of the energy along the retracted path (finite differences)
    from sphcvt.optimize._descent import one_sided_slope

    t = np.radians(90.0 - angle / 2.0)          # each face's slope against the horizontal
    c, h = np.cos(t), np.sin(t)
    v = np.array([[0, -1, 0], [0, 1, 0], [-c, -1, -h], [-c, 1, -h], [c, -1, -h], [c, 1, -h]],
                 float)
    tri = np.array([[0, 1, 3], [0, 3, 2], [0, 5, 1], [0, 4, 5]])
    roof = TriangleMesh(v, tri)
    rng = np.random.default_rng(4)
    z = roof.sample(40, None, rng)
    z[:6] = np.column_stack([np.zeros(6), np.linspace(-0.8, 0.8, 6), np.zeros(6)])  # ridge
    ev = roof.evaluate(z)
    worst = 0.0
    for trial in range(20):
        d = roof.tangent(z, rng.normal(size=z.shape))
        d[:6] = rng.normal(size=(6, 3)) * [1, 1, 0]     # horizontal: across the ridge
        slope = one_sided_slope(roof, ev, d)
        hstep = 1e-6
        fd = (roof.evaluate(roof.retract(z, d, hstep)[0]).energy - ev.energy) / hstep
        worst = max(worst, abs(slope - fd) / max(abs(fd), 1e-3))
    assert worst < 1e-3
    # the tangent gradient of the generator's own face would be wrong at 60 degrees
    if angle == 60.0:
        d = np.zeros_like(z)
        d[0] = [1.0, 0.0, 0.0]
        v0 = roof.initial_velocity(z, d)
        assert abs(v0[0, 2]) > 0.1                       # moved onto the sloping face
        fd = (roof.evaluate(roof.retract(z, d, 1e-6)[0]).energy - ev.energy) / 1e-6
        assert one_sided_slope(roof, ev, d) == pytest.approx(fd, rel=1e-3, abs=1e-9)


def test_retraction_of_a_step_too_long_gives_nan_rows():
    from sphcvt.surfaces._embedded import EmbeddedSurface

    m = TriangleMesh(*ico(2))
    z = m.sample(5, None, np.random.default_rng(0))
    d = np.ones_like(z)
    d[2] = np.inf
    new, vel = m.retract(z, d, 1.0)
    assert np.isnan(new[2]).all() and (vel[2] == 0).all()
    ref = EmbeddedSurface.retract(m, np.delete(z, 2, 0), np.delete(d, 2, 0), 1.0)[0]
    np.testing.assert_allclose(np.delete(new, 2, 0), ref, atol=1e-14)


def test_the_mesh_retraction_velocity_is_the_derivative_of_the_path():
    # the closest-point map folds points beyond a convex crease onto it: the velocity the
    # retraction reports is then the direction projected to the edge, and d/dalpha of the
    # retracted points by finite differences agrees with it on faces, edges and vertices
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    t = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    tet = TriangleMesh(v, t)
    rng = np.random.default_rng(3)
    z = tet.sample(200, None, rng)
    d = rng.normal(size=z.shape)
    for alpha in (0.05, 0.3, 2.0):   # small steps stay on faces, long ones fold onto features
        p, vel = tet.retract(z, d, alpha)
        h = 1e-7
        fd = (tet.retract(z, d, alpha + h)[0] - tet.retract(z, d, alpha - h)[0]) / (2 * h)
        np.testing.assert_allclose(vel, fd, atol=1e-6)
    _, tri, _, bary = tet._tree().query(z + 2.0 * d, barycentric=True)
    kinds = set((bary == 0.0).sum(axis=1).tolist())
    assert {0, 1, 2} <= kinds      # the check covered faces, edges and vertices
    # the one-sided velocity at 0+: a point on an edge moved off its face slides along it
    e = np.array([[0.5, 0.0, 0.0]])                   # on the edge (0,1), faces z=0 and y=0
    out = np.array([[0.2, -1.0, 0.0]])                # in the plane z = 0, away from the face
    np.testing.assert_allclose(tet.initial_velocity(e, out), [[0.2, 0.0, 0.0]], atol=1e-12)
    into = np.array([[0.2, 1.0, 0.0]])                # into the face z = 0
    np.testing.assert_allclose(tet.initial_velocity(e, into), into, atol=1e-12)


def test_checkpoint_resume_is_exact_across_centroid_jumps(tmp_path):
    # the crease handling moves generators between line searches; a run interrupted and
    # resumed from its checkpoint still ends on the uninterrupted run's points bitwise
    from sphcvt.optimize import StopRule, run

    nut = TriangleMesh.read(pyvista_example("nut.ply"))
    z = nut.sample(400, None, np.random.default_rng(1))
    full = run("plbfgs", z, None, surface=nut, stop=StopRule(tol=1e-6, max_evals=250))
    assert full.info["line_search"].get("centroid_jumps", 0) > 0
    ck = tmp_path / "ck.npz"
    run("plbfgs", z, None, surface=nut, stop=StopRule(tol=1e-6, max_evals=97),
        checkpoint=ck, checkpoint_every=1)
    res = run("plbfgs", z, None, surface=nut, stop=StopRule(tol=1e-6, max_evals=250),
              checkpoint=ck, checkpoint_every=1, resume=True)
    assert res.evaluations == full.evaluations
    np.testing.assert_array_equal(res.points, full.points)


def test_points_rounded_like_float32_are_projected_with_a_warning():
    # float32 or 8-decimal coordinates lie ~1e-8 of the size off a surface: projected with one
    # ProjectionWarning, as on the sphere; farther off they are refused, naming normalize
    from sphcvt.errors import InputError, ProjectionWarning

    m = TriangleMesh(*ico(2))
    z = m.sample(50, None, np.random.default_rng(2))
    z32 = z.astype(np.float32).astype(float)
    assert m.distance(z32).max() > 1e-10 * m.length_scale      # the old tolerance refused it
    with pytest.warns(ProjectionWarning, match="projected onto it"):
        out = m.validate_points(z32)
    assert m.distance(out).max() <= 1e-12 * m.length_scale
    with pytest.raises(InputError, match="normalize"):
        m.validate_points(z * 1.01)


def test_a_duplicated_triangle_is_named_as_such():
    from sphcvt.errors import InputError

    v, t = ico(1)
    t2 = np.vstack([t, t[5][[1, 2, 0]]])       # the same triangle again, rotated
    with pytest.raises(InputError, match=r"triangles \[5, 80\] are the same triangle"):
        TriangleMesh(v, t2)


# --------------------------------------------------------------------------- files other tools write
def _write_binary_stl(path, V, F, jitter_ulps=0):
    """A binary STL (float32 corners, nothing shared); the k-th facet using a vertex writes its
    largest coordinate ``k * jitter_ulps`` float32 steps off (exporters that compute each
    facet's corners on their own)."""
    import struct

    seen = np.zeros(len(V), int)
    with open(path, "wb") as f:
        f.write(b"made by another tool".ljust(80, b" "))
        f.write(struct.pack("<I", len(F)))
        for t in F:
            P = V[t].astype(np.float32)
            for c, i in enumerate(t):
                a = int(np.argmax(np.abs(P[c])))
                for _ in range(seen[i] * jitter_ulps):
                    P[c, a] = np.nextafter(P[c, a], np.float32(np.inf))
                seen[i] += 1
            f.write(struct.pack("<12f", 0, 0, 0, *P.ravel().astype(float)) + b"\0\0")


@pytest.mark.parametrize("jitter", [0, 1])
def test_stl_corners_differing_in_float32_last_bits_are_welded(tmp_path, jitter):
    # an STL shares no vertex: the copies of one corner must be welded back even when they
    # differ by float32 steps (here up to 6), or a closed icosphere reads as 1,280 loose
    # triangles (the audit of stop 32); 4 float32 steps of the largest coordinate, chained
    v, t = ico(3)
    path = tmp_path / "soup.stl"
    _write_binary_stl(path, v * 1000.0 + 5000.0, t, jitter)   # millimetres, off the origin
    m = TriangleMesh.read(path)
    assert len(m.vertices) == len(v) and len(m.triangles) == len(t)
    assert m.boundary is None and m.euler_characteristic == 2 and m.info["components"] == 1
    assert m.area == pytest.approx(TriangleMesh(v * 1000.0, t).area, rel=1e-6)


def test_a_stray_far_vertex_does_not_widen_the_weld(tmp_path):
    # the weld's scale is the box of the vertices the faces use: a leftover point at 1e6 once
    # welded a 2e-5 edge of a unit square and dropped two of its six triangles
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0], [0.5, 0.50002, 0]])
    F = np.array([[0, 1, 4], [1, 2, 5], [1, 5, 4], [2, 3, 5], [3, 0, 4], [3, 4, 5]])
    p = tmp_path / "stray.obj"
    p.write_text("".join("v %r %r %r\n" % tuple(map(float, x)) for x in V) + "v 1e6 0 0\n"
                 + "".join("f %d %d %d\n" % tuple(x + 1) for x in F))
    m = TriangleMesh.read(p)
    assert len(m.triangles) == 6 and m.area == pytest.approx(1.0, rel=1e-14)


def test_concave_polygons_are_ear_clipped_and_convex_ones_fanned(tmp_path):
    # an L-shaped prism whose caps are one hexagon each, listed from a corner that does not see
    # the whole L: a fan covered the notch (area 15, the notch on the mesh); ear clipping
    # gives the true area 2 * 3 + 8 * 1 = 14
    from sphcvt.surfaces._mesh_io import triangulate_polygons

    L2 = [(1, 2), (0, 2), (0, 0), (2, 0), (2, 1), (1, 1)]
    k = len(L2)
    V = [(x, y, 0.0) for x, y in L2] + [(x, y, 1.0) for x, y in L2]
    faces = [list(range(k))[::-1], list(range(k, 2 * k))]
    faces += [[i, (i + 1) % k, k + (i + 1) % k, k + i] for i in range(k)]
    p = tmp_path / "L.obj"
    p.write_text("".join("v %g %g %g\n" % x for x in V)
                 + "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in faces))
    m = TriangleMesh.read(p)
    assert m.area == pytest.approx(14.0, rel=1e-14) and m.boundary is None
    assert m.distance(np.array([[1.5, 1.5, 1.0]]))[0] == pytest.approx(0.5)
    # a convex hexagon and a quadrilateral keep the fan from their first corner
    hexagon = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.arange(6) * np.pi / 3])
    T = triangulate_polygons([np.array([[0, 1, 2, 3, 4, 5]])], hexagon)
    np.testing.assert_array_equal(T, [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]])
    # an L seen whole from its first corner keeps the fan; rotated and moved off the origin
    # from a corner that does not see it all, ear clipping leaves no flat sliver along a
    # diagonal through a reflex corner (the review of stop 32: a -7e-14 triangle); repeated
    # corners ("1 2 2 3 ...", "1 2 3 3") add nothing
    from scipy.spatial.transform import Rotation

    L = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], float)
    rot = Rotation.from_euler("xyz", [0.3, 1.1, -0.7]).as_matrix()
    for start in range(6):
        P3 = (np.column_stack([np.roll(L, -start, axis=0), np.zeros(6)]) @ rot.T) + 1e3
        T = triangulate_polygons([np.arange(6)[None]], P3)
        A = 0.5 * np.linalg.norm(np.cross(P3[T[:, 1]] - P3[T[:, 0]], P3[T[:, 2]] - P3[T[:, 0]]),
                                 axis=1)
        assert len(T) == 4 and A.min() > 0.4 and A.sum() == pytest.approx(3.0, rel=1e-12)
        if start == 0:   # (0,0) sees the whole L
            np.testing.assert_array_equal(T, [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]])
    T = triangulate_polygons([np.array([[0, 1, 1, 2, 3, 4, 5]]), np.array([[0, 1, 2, 2]])],
                             np.column_stack([L, np.zeros(6)]))
    assert len(T) == 5 and (T[:, 0] != T[:, 1]).all() and (T[:, 1] != T[:, 2]).all()
    # a concave face that crosses itself has no ear: refused, naming the face
    Q = np.array([(0, 0, 0), (3, 0, 0), (3, 1, 0), (1, 1, 0), (1, -1, 0), (0, -1, 0)], float)
    with pytest.raises(InputError, match="crosses itself"):
        triangulate_polygons([np.arange(6)[None]], Q)


def test_obj_vertex_colours_and_weights_are_read(tmp_path):
    # "v x y z r g b" (MeshLab, Open3D, scanners) and "v x y z w": meshio gives 6 or 4
    # columns; the OBJ reader takes x, y, z
    V = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    F = [(1, 3, 2), (1, 2, 4), (1, 4, 3), (2, 3, 4)]
    area = TriangleMesh(np.array(V, float), np.array(F) - 1).area
    for tag, extra in (("rgb", " 0.8 0.2 0.1"), ("w", " 1.0")):
        p = tmp_path / f"tet_{tag}.obj"
        p.write_text("".join("v %g %g %g%s\n" % (*x, extra) for x in V)
                     + "".join("f %d %d %d\n" % f for f in F))
        m = TriangleMesh.read(p)
        assert len(m.vertices) == 4 and m.area == pytest.approx(area, rel=1e-14)


def test_ply_layouts_meshio_refuses_go_to_vtk_and_off_colours_to_the_off_reader(tmp_path):
    # a binary PLY with a colour per face (MeshLab) and an ASCII PLY whose face list is named
    # vertex_index (PCL): VTK's reader; an OFF with RGBA float colours after each face: ours
    import struct

    V = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    F = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    area = TriangleMesh(np.array(V, float), np.array(F)).area
    a = tmp_path / "facecol.ply"
    head = ("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n"
            "property float y\nproperty float z\nelement face 4\n"
            "property list uchar int vertex_indices\nproperty uchar red\nproperty uchar green\n"
            "property uchar blue\nproperty uchar alpha\nend_header\n")
    with open(a, "wb") as f:
        f.write(head.encode())
        for x in V:
            f.write(struct.pack("<3f", *x))
        for t in F:
            f.write(struct.pack("<B3i4B", 3, *t, 255, 0, 0, 255))
    b = tmp_path / "vertex_index.ply"
    b.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                 "property float z\nelement face 4\nproperty list uchar int vertex_index\n"
                 "end_header\n" + "".join("%g %g %g\n" % x for x in V)
                 + "".join("3 %d %d %d\n" % t for t in F))
    c = tmp_path / "fcolf.off"
    c.write_text("OFF\n4 4 0\n" + "".join("%g %g %g\n" % x for x in V)
                 + "".join("3 %d %d %d 0.8 0.2 0.1 1.0\n" % t for t in F))
    for p in (a, b, c):
        m = TriangleMesh.read(p)
        assert len(m.triangles) == 4 and m.area == pytest.approx(area, rel=1e-6), p
    # a damaged PLY (no end_header) stays meshio's refusal
    d = tmp_path / "damaged.ply"
    d.write_text("ply\nformat ascii 1.0\nelement vertex 4\n")
    with pytest.raises(InputError, match="could not be read"):
        TriangleMesh.read(d)


def test_points_on_a_mesh_far_from_the_origin_are_not_warned_about(tmp_path):
    # a georeferenced mesh (coordinates ~1e6, size ~1): the distance of a sampled point is
    # computed to the rounding of its coordinates, 1e-10 of the size -- no ProjectionWarning
    # for the mesh's own samples, and points truly off it are still refused
    v, t = ico(2)
    m = TriangleMesh(v + 1e6, t)
    z = m.sample(200, rng=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m.validate_points(z)
    with pytest.raises(InputError, match="must lie on"):
        m.validate_points(z + 1e-3)


def test_an_empty_mesh_file_says_it_has_no_vertices(tmp_path):
    for ext in ("obj", "stl"):
        p = tmp_path / f"empty.{ext}"
        p.write_text("")
        with pytest.raises(InputError, match="no vertices"):
            TriangleMesh.read(p)
