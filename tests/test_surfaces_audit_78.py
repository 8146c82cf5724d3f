"""Helper-78's audit of the general-surface backend."""

import numpy as np
import pytest

import sphcvt
from sphcvt.optimize import StopRule, run


def _square_mesh(shift):
    from scipy.spatial import Delaunay

    g = np.linspace(0, 1, 5)
    X, Y = np.meshgrid(g, g)
    P = np.c_[X.ravel(), Y.ravel()]
    T = Delaunay(P).simplices
    return sphcvt.TriangleMesh(np.c_[P[:, 0] + shift, P[:, 1], 0 * P[:, 0]], T)


def test_density_is_the_users_on_a_mesh_held_about_its_own_origin():
    """The RVD clips about the mesh's local origin; ρ had been evaluated at the local
    coordinates (ρ(x - origin)): masses 0.125 / 0.375 for 1.125 / 1.375."""
    m = _square_mesh(1.0)
    assert m.local_origin.any()
    ev = m.evaluate(np.array([[1.25, 0.5, 0.0], [1.75, 0.5, 0.0]]), lambda x: 1 + x[:, 0])
    np.testing.assert_allclose(ev.moments.mass, [1.125, 1.375], rtol=1e-14)
    # the same problem on the unshifted square, the density shifted with it
    m0 = _square_mesh(0.0)
    a = run("lbfgs", 8, lambda x: x[:, 0] - 1, surface=m, rng=0, stop=StopRule(tol=1e-6))
    b = run("lbfgs", 8, lambda x: x[:, 0], surface=m0, rng=0, stop=StopRule(tol=1e-6))
    assert a.energy == pytest.approx(b.energy, rel=1e-9)
    np.testing.assert_allclose(a.points[:, 0] - 1.0, b.points[:, 0], atol=1e-8)


def _ellipsoid():
    from sphcvt.sphere.pointsets import icosahedral

    V = icosahedral(3)
    from scipy.spatial import ConvexHull

    F = ConvexHull(V).simplices
    # outward orientation
    c = V[F].mean(axis=1)
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, c) < 0
    F[flip] = F[flip][:, ::-1]
    return V * np.array([1.6, 1.0, 0.7]), F


def test_length_scale_is_rotation_invariant():
    V, F = _ellipsoid()
    t = 0.7
    Q = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])
    a, b = sphcvt.TriangleMesh(V, F), sphcvt.TriangleMesh(V @ Q.T, F)
    assert a.length_scale == pytest.approx(b.length_scale, rel=1e-14)
    assert a.length_scale == pytest.approx(1.6, rel=1e-12)   # the farthest vertex


def test_plbfgs_on_a_turned_mesh_is_the_turned_result():
    """The preconditioner's shift had followed the bounding box: E 0.626447 vs 0.625862."""
    V, F = _ellipsoid()
    t = 0.7
    Q = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])
    a, b = sphcvt.TriangleMesh(V, F), sphcvt.TriangleMesh(V @ Q.T, F)
    start = a.sample(60, rng=np.random.default_rng(4))
    stop = StopRule(tol=1e-5, max_evals=120)
    ra = run("plbfgs", start, None, surface=a, stop=stop)
    rb = run("plbfgs", start @ Q.T, None, surface=b, stop=stop)
    assert ra.energy == pytest.approx(rb.energy, rel=1e-9)
    np.testing.assert_allclose(ra.points @ Q.T, rb.points, atol=1e-7)


def test_plbfgs_on_a_huge_torus():
    """A torus of R = 1e30 is accepted, and the preconditioner had refused its length scale
    as a sphere radius beyond 1e30."""
    big = run("plbfgs", 10, None, surface=sphcvt.Torus(1e30, 0.5e30), rng=0,
              stop=StopRule(tol=1e-4))
    unit = run("plbfgs", 10, None, surface=sphcvt.Torus(1.0, 0.5), rng=0,
               stop=StopRule(tol=1e-4))
    assert big.converged and unit.converged
    assert big.energy / 1e120 == pytest.approx(unit.energy, rel=1e-9)


def test_sphere_densities_are_functions_of_the_direction():
    d = sphcvt.density.as_density("exp6z2")
    x = np.array([[1.0, 0.0, 0.3]])
    assert d(x)[0] == pytest.approx(np.exp(-6 * 0.3 ** 2 / 1.09), rel=1e-14)


def test_a_density_failing_during_the_run_names_the_flag(tmp_path, monkeypatch, capsys):
    from sphcvt.cli import main

    (tmp_path / "latedens_78.py").write_text(
        "import numpy as np\n"
        "calls = {'n': 0}\n"
        "def latefail(x):\n"
        "    calls['n'] += 1\n"
        "    if calls['n'] > 3:\n"
        "        raise ValueError('late')\n"
        "    return np.ones(len(x))\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    code = main(["ccvt", "-n", "50", "--density", "latedens_78:latefail",
                 "--out", str(tmp_path / "o.npy")])
    assert code == 2
    err = capsys.readouterr().err
    assert "--density latedens_78:latefail" in err and "late" in err
    assert not (tmp_path / "o.npy").exists()
