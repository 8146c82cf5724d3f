"""The geodesic audit's defects, each with a check that failed before its fix: power-diagram
weights and their energy, the gradient of Algorithm 3 for varying metrics, Algorithm 2's
generators in holes, point location by periodic seams, tiny dx, the exact initial values
behind obstacles, and the parameters' validation."""

from __future__ import annotations

import importlib.util
import sys
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.errors import DegenerateInputError, InputError
from sphcvt.geodesic import _fmm
from sphcvt.geodesic.algorithms import _density_identity, check_capacities, gcvt, power_diagram
from sphcvt.geodesic.cells import partition
from sphcvt.geodesic.domains import named_domain
from sphcvt.geodesic.eikonal import MAX_RINGS, EikonalSolver
from sphcvt.geodesic.hamiltonians import Riemannian
from sphcvt.geodesic.meshing import NODES_SATURATE, estimate_nodes

ROOT = Path(__file__).resolve().parents[1]


# -- 1. power diagrams: the returned weights are those of the returned solve ---------------------
def _exact_weighted_energy(y, w, n=400):
    """Σ_k ∫_{S_k} |x - y_k|² over [0, 1]² for the exact cells argmin_k |x - y_k| - w_k."""
    g = (np.arange(n) + 0.5) / n
    X, Y = np.meshgrid(g, g)
    P = np.c_[X.ravel(), Y.ravel()]
    D = np.sqrt(((P[:, None] - y[None]) ** 2).sum(axis=2))
    lab = (D - w[None]).argmin(axis=1)
    return float((D[np.arange(len(P)), lab] ** 2).mean())


def test_power_diagram_energy_and_values_belong_to_the_returned_weights():
    sq = named_domain("square", 0.04)
    m = sq.mesh
    y = np.array([[0.2, 0.3], [0.7, 0.2], [0.5, 0.8]])
    caps = [0.3, 0.3, 0.4]
    # weights = (-5, 0, 0) empty cell 0: the revival moves the weights' mean (by 5/3 here)
    r = power_diagram(sq, y, caps, weights=[-5.0, 0.0, 0.0], max_iter=40)
    assert r.converged
    assert abs(r.weights.mean()) < 1e-12
    # values + w_label is the distance to the cell's generator (up to the march's O(h) error:
    # measured 0.19 h; it was 4 h, the hidden mean shift of the weights)
    d = np.linalg.norm(m.points - r.generators[r.solution.labels], axis=1)
    assert np.abs(r.solution.values + r.weights[r.solution.labels] - d).max() < 0.3 * m.h_mean
    # the reported energy is that of the returned diagram, integrated independently on a fine
    # grid of the exact additively weighted cells (measured 2.8 % apart, the march's
    # overestimate of the distances; it was 154 %)
    exact = _exact_weighted_energy(r.generators, r.weights)
    assert abs(r.energy - exact) < 0.05 * exact
    # starting weights that differ by a constant give the same diagram and the same energy
    a = power_diagram(sq, y, caps, max_iter=40)
    b = power_diagram(sq, y, caps, weights=[0.5, 0.5, 0.5], max_iter=40)
    assert b.energy == pytest.approx(a.energy, rel=1e-9)
    np.testing.assert_allclose(b.weights, a.weights, atol=1e-12)


# -- 2. Algorithm 3's gradient with a varying metric -------------------------------------------
def _quadratic_x(p):
    g = np.zeros((len(p), 2, 2))
    g[:, 0, 0] = 1 + 4 * p[:, 0] ** 2
    g[:, 1, 1] = 1.0
    return g


@pytest.mark.parametrize("case", ["varying", "torus", "paraboloid"])
def test_centroid_gradient_matches_finite_differences_for_varying_metrics(case):
    # the initial values average the metric at Y with that at the node; their derivative
    # with respect to Y includes that of the metric at Y (relative error was 0.20 for
    # diag(1 + 4x², 1) and 5e-3 on the torus)
    if case == "varying":
        d = named_domain("square", 0.05)
        h = Riemannian(_quadratic_x)
        y = np.array([[0.37, 0.41], [0.8, 0.75]])
    else:
        d = named_domain(case, 0.08)
        h = d.metric
        y = np.array([[0.37, 0.41], [1.7, -1.2]] if case == "torus" else
                     [[0.17, 0.21], [0.7, 0.7]])
    s = EikonalSolver(d.mesh, h)
    sol = s.solve(y)
    nodes, w = partition(s, sol, d.node_density(None), 2).cells()[0]
    F, g, _, _ = s.objective(y[0], nodes, w)
    e = 1e-6
    fd = np.array([(s.objective(y[0] + e * v, nodes, w)[0]
                    - s.objective(y[0] - e * v, nodes, w)[0]) / (2 * e) for v in np.eye(2)])
    assert np.linalg.norm(g - fd) < 1e-5 * np.linalg.norm(fd)


# -- 3. Algorithm 2 in a domain with a hole ----------------------------------------------------
def test_mean_centroids_stay_in_the_domain_with_a_hole(tmp_path):
    from sphcvt.density import FunctionDensity

    d = named_domain("hole", 0.04)
    rho = FunctionDensity(lambda p: np.exp(-((p[:, 0] + 0.4) ** 2 + (p[:, 1] - 0.4) ** 2)
                                           / (2 * 0.1 ** 2)), name="ring")
    r = gcvt(d, np.array([[-0.4, 0.7], [0.5, 0.5]]), density=rho, max_iter=100)
    assert r.algorithm.startswith("algorithm 2")
    # the means lie in the hole (|y - (-0.4, 0.4)| < 0.2): the generators are the closest
    # points of the mesh, the sources the solve used
    assert d.contains(r.generators).all() and r.solution.inside.all()
    np.testing.assert_allclose(r.solution.sources, r.generators, atol=1e-12)
    assert (np.linalg.norm(r.generators - [-0.4, 0.4], axis=1) > 0.199).all()   # a polygon
    rep = tmp_path / "r.json"
    assert main(["gcvt", "--domain", "hole", "--dx", "0.04", "--K", "2", "--density",
                 "gauss:-0.4,0.4,0.1", "--init", "-0.4,0.7;0.5,0.5", "--report", str(rep),
                 "--quiet"]) == 0
    import json

    cent = np.array(json.loads(rep.read_text())["centroids"])
    assert d.contains(cent).all()


# -- 4. periodic seams ----------------------------------------------------------------------------
def test_points_by_a_periodic_seam_are_located(tmp_path):
    cyl = named_domain("cylinder", 0.1)
    pts = np.array([[3.14159, 0.0], [3.14159265358979, 0.5], [3.13, -0.93], [-3.14159, 0.3]])
    _, _, p, inside = cyl.mesh.locate(pts)
    assert inside.all()
    np.testing.assert_allclose(p, cyl.mesh.wrap(pts), atol=1e-12)
    # a source there is not moved (it was moved by 0.04 to the closest triangle on its side)
    s = EikonalSolver(cyl.mesh, cyl.metric)
    sol = s.solve(np.array([[3.1415, 0.3]]))
    assert sol.inside[0] and np.allclose(sol.sources[0], [3.1415, 0.3])
    tor = named_domain("torus", 0.1)
    assert tor.mesh.locate(np.array([[3.13, 0.0], [3.13, 3.13]]))[3].all()
    # the CLI no longer calls such a start "outside the domain"
    assert main(["gcvt", "--domain", "cylinder", "--dx", "0.1", "--K", "2", "--init",
                 "3.14159,0;-1,0.2", "--max-iter", "3", "--quiet"]) in (0, 3)
    # two starting points that coincide across the seam are refused
    with pytest.raises(DegenerateInputError, match="coincide"):
        gcvt(cyl, np.array([[np.pi - 1e-14, 0.2], [-np.pi, 0.2]]))


# -- 5, 6. tiny dx --------------------------------------------------------------------------------
def test_tiny_dx_is_refused_naming_dx(capsys):
    assert estimate_nodes(1.0, 1e-155) == NODES_SATURATE      # was an OverflowError
    assert estimate_nodes(1.0, 1e-300) == NODES_SATURATE      # was a ZeroDivisionError
    for name in ("square", "torus", "lshape"):
        with pytest.raises(InputError, match="dx"):
            named_domain(name, 1e-300)
    assert main(["gcvt", "--domain", "square", "--K", "3", "--dx", "1e-155", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--dx" in err and "Traceback" not in err
    # the mesher's node limit holds with --force too (the memory budget alone let it through)
    assert main(["gcvt", "--domain", "square", "--K", "3", "--dx", "1e-4", "--force",
                 "--quiet"]) == 2
    assert "--dx" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["disk", "hole"])
def test_disk_and_hole_check_dx_before_building_their_boundary(name):
    # at dx = 1e-6 the boundaries have 6e6 (disk) and 8e6 (hole) points: more than 100 MB
    # allocated before the size check refused them
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match="dx"):
            named_domain(name, 1e-6)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 5e6


# -- 7. parameters ---------------------------------------------------------------------------------
def test_power_tolerances_and_init_are_checked():
    d = named_domain("square", 0.1)
    y = np.array([[0.2, 0.3], [0.7, 0.6]])
    for p in (float("nan"), float("inf"), 0.0, -1.0, 0.5, 1e6):
        with pytest.raises(InputError, match="power"):
            gcvt(d, y, centroid="geodesic", power=p, max_iter=3)
        with pytest.raises(InputError, match="power"):
            power_diagram(d, y, [0.5, 0.5], centroid="geodesic", power=p, max_iter=3)
    with pytest.raises(TypeError, match="power"):
        gcvt(d, y, centroid="geodesic", power="2", max_iter=3)
    # the mean is the centroid of power 2 only
    with pytest.raises(InputError, match="power"):
        gcvt(d, y, centroid="mean", power=1.0)
    for bad in (-1.0, float("nan"), 0.0):
        with pytest.raises(InputError, match="tol"):
            power_diagram(d, y, [0.5, 0.5], tol=bad, max_iter=3)
        with pytest.raises(InputError, match="mass_tol"):
            power_diagram(d, y, [0.5, 0.5], mass_tol=bad, max_iter=3)
        with pytest.raises(InputError, match="tol"):
            gcvt(d, y, tol=bad)
    for count in (2.0, True, np.float64(3)):
        with pytest.raises(InputError, match=r"generators K .*shape \(K, 2\)"):
            gcvt(d, count)
    with pytest.raises(InputError, match=r"shape \(K, 2\)"):
        gcvt(d, np.array([0.2, 0.3]))


@pytest.mark.filterwarnings("ignore::sphcvt.errors.ConvergenceWarning")
def test_other_powers_move_every_generator():
    # the first quasi-Newton step is scaled by the Hessian of M d^p at the p-mean distance:
    # at p = 10 the former scale (F / M², right for p = 1) was 1e-8 of it and a cell's
    # generator never moved from its start
    d = named_domain("square", 0.05)
    y = np.array([[0.2, 0.3], [0.7, 0.6], [0.5, 0.9]])
    for p in (1.0, 4.0, 10.0):
        r = gcvt(d, y, centroid="geodesic", power=p, max_iter=50)
        assert r.converged
        assert (np.linalg.norm(r.generators - y, axis=1) > 0.01).all()
    # "auto" takes the mean for the Euclidean plane only at p = 2 (it minimises Σ |x - y|²)
    assert gcvt(d, y, power=1.0, max_iter=1).algorithm.startswith("algorithm 3")
    assert gcvt(d, y, max_iter=1).algorithm.startswith("algorithm 2")


# -- 8. exact initial values only where the source sees the node -------------------------------
def _lshape_exact(points, src):
    """The Euclidean distance in the L-shape from ``src`` (x > 0, y > 0, near the re-entrant
    corner (0, 0)): straight where visible, else around the corner."""
    out = np.linalg.norm(points - src, axis=1)
    qx, qy = points[:, 0], points[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        ycross = src[1] + (qy - src[1]) * (src[0] / (src[0] - qx))
    hidden = (qy < 0) & (qx <= 0) & (ycross < 0)
    out[hidden] = np.linalg.norm(src) + np.linalg.norm(points[hidden], axis=1)
    return out


@pytest.mark.parametrize("rings", [3, MAX_RINGS])
def test_initial_values_do_not_cut_the_re_entrant_corner(rings):
    src = np.array([0.06, 0.005])
    d = named_domain("lshape", 0.05)
    sol = EikonalSolver(d.mesh, rings=rings).solve(src[None])
    err = sol.values - _lshape_exact(d.mesh.points, src)
    # a monotone scheme from exact values is never below the distance (it was, by 0.039 with
    # 3 rings and 0.051 with 10: straight segments through the outside of the corner)
    assert err.min() > -1e-9
    assert err.max() < 0.5 * d.mesh.h_mean


def test_the_visibility_shortcut_changes_nothing():
    # nodes nearer the source than the boundary skip the walk: the same nodes and values as
    # walking for every node; the boundary distances are lower bounds
    sq = named_domain("square", 0.05).mesh
    x, y = sq.points.T
    exact = np.minimum.reduce([x, 1 - x, y, 1 - y])
    assert (sq.boundary_distance <= exact + 1e-12).all() and sq.boundary_distance.max() > 0.3
    assert np.isinf(named_domain("torus", 0.2).mesh.boundary_distance).all()
    for name, src in [("lshape", [0.03, 0.02]), ("hole", [-0.4, 0.62]),
                      ("cylinder", [3.1, 0.95]), ("lshape", [-0.5, 0.5])]:
        d = named_domain(name, 0.05)
        s = EikonalSolver(d.mesh, d.metric, rings=MAX_RINGS)
        m = d.mesh
        t, b, _, _ = m.locate(np.array([src]))
        args = (m.triangles, m.loc, m.star_ptr, m.star_tri, s.kinds, s.svals, s.gm, int(t[0]),
                b[0, 0], b[0, 1], b[0, 2], s.rings, s._mark)
        fast = _fmm.source_init_2d(*args, m.boundary_distance)
        walk = _fmm.source_init_2d(*args, np.zeros(m.n_nodes))
        for a, c in zip(fast, walk):
            np.testing.assert_array_equal(a, c)


def test_rings_are_bounded_and_found_once():
    m = named_domain("square", 0.1).mesh
    with pytest.raises(InputError, match="rings"):
        EikonalSolver(m, rings=MAX_RINGS + 1)
    with pytest.raises(TypeError, match="rings"):
        EikonalSolver(m, rings=2.5)
    # the rings are the breadth-first layers around the triangle, each node once
    mark = np.zeros(m.n_nodes, np.int8)
    t0 = 7
    nodes, parent, _ = _fmm._rings(m.triangles, m.star_ptr, m.star_tri, t0, 2, mark)
    assert len(np.unique(nodes)) == len(nodes) and not mark.any()
    layer = set(m.triangles[t0].tolist())
    seen = set(layer)
    for _ in range(2):
        nxt = set()
        for v in layer:
            for t in m.star_tri[m.star_ptr[v]:m.star_ptr[v + 1]]:
                nxt |= set(m.triangles[t].tolist())
        layer = nxt - seen
        seen |= nxt
    assert set(nodes.tolist()) == seen
    assert (parent[:3] == -1).all() and (parent[3:] >= 0).all()


# -- 9. capacities as shares ---------------------------------------------------------------------
def test_capacities_may_be_shares_of_the_mass():
    np.testing.assert_allclose(check_capacities([0.5, 0.3, 0.2], 3, 3.0), [1.5, 0.9, 0.6])
    np.testing.assert_allclose(check_capacities([1.5, 0.9, 0.6], 3, 3.0), [1.5, 0.9, 0.6])
    with pytest.raises(InputError, match="shares summing to 1"):
        check_capacities([1.0, 1.0, 0.5], 3, 3.0)


# -- 12. checkpoint signature of a plain function density ----------------------------------------
def _make_density():
    def rho(p):
        return 1.0 + p[:, 0] ** 2
    return rho


@pytest.mark.filterwarnings("ignore::sphcvt.errors.ConvergenceWarning")
def test_resume_with_a_plain_function_density(tmp_path):
    # a repr with the memory address differed in every process: a resume was always refused
    a, b = _make_density(), _make_density()   # as the same function in two processes
    assert _density_identity(a) == _density_identity(b) == \
        f"{__name__}._make_density.<locals>.rho"
    d = named_domain("lshape", 0.1)
    init = np.array([[-0.6, -0.6], [-0.4, -0.6], [-0.4, 0.0]])
    ck = tmp_path / "ck.npz"
    full = gcvt(d, init, density=a, max_iter=6, tol=1e-9)
    gcvt(d, init, density=a, max_iter=3, tol=1e-9, checkpoint=ck, checkpoint_every=3)
    again = gcvt(d, init, density=b, max_iter=6, tol=1e-9, checkpoint=ck, resume=True)
    np.testing.assert_array_equal(again.generators, full.generators)


# -- 13. the validation script -------------------------------------------------------------------
def _camilli_festa():
    spec = importlib.util.spec_from_file_location("_cf_validation",
                                                  ROOT / "validation" / "camilli_festa.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_validation_script_refuses_unknown_tests_and_writes_pngs_atomically(tmp_path,
                                                                            monkeypatch,
                                                                            capsys):
    cf = _camilli_festa()
    monkeypatch.setattr(sys, "argv", ["camilli_festa.py", "--only", "test3,test9"])
    with pytest.raises(SystemExit) as exc:
        cf.main()
    assert exc.value.code == 2 and "test9" in capsys.readouterr().err
    fig, ax = cf.plt.subplots()
    ax.plot([0, 1], [0, 1])
    cf.save_png(fig, tmp_path / "a.png")
    assert (tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]


def test_no_warning_leaks_from_the_checks():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InputError):
            named_domain("square", 1e-155)
