"""The distributed evaluator without a cluster: blocks in this process (issue 16).

Exactness against the serial evaluator, bitwise independence of the partition, the security
radius (a thin halo is detected and grown), the reductions, the partition, and the optimizers
driving a :class:`DistributedSphere` unchanged.  The Dask cluster tests are in
``test_distributed_dask.py``.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import sphcvt
from sphcvt.distributed import DistributedSphere, exact_sum, partition_points
from sphcvt.distributed.block import Block, canonical_triangles
from sphcvt.tessellation.exact import exact_partial, exact_value, tree_reduce
from sphcvt.optimize import StopRule, run

from conftest import assert_same_evaluation


def _edges(ev) -> set:
    e = np.sort(np.asarray(ev.edges), axis=1)
    return set(map(tuple, e.tolist()))


def _same_mesh(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two generator sets are the same mesh up to the order of their points (and a
    tiny rotation: the energy is invariant under rotations, so runs whose rounding differs
    drift apart along them): each point of ``a`` has its own nearest point of ``b``, far
    closer than the spacing, and the Delaunay edges correspond."""
    from scipy.spatial import cKDTree

    d, j = cKDTree(b).query(a)
    spacing = np.sqrt(4 * np.pi / len(a))
    if len(np.unique(j)) != len(a) or d.max() > 0.05 * spacing:
        return False
    check = sphcvt.Sphere().evaluator(None)
    ea = np.sort(j[check.evaluate(a).edges], axis=1)
    return set(map(tuple, ea.tolist())) == _edges(check.evaluate(b))


def _local(blocks, **kw):
    return DistributedSphere(1.0, blocks=blocks, min_cells=0, **kw)


@pytest.fixture(scope="module")
def points():
    return sphcvt.uniform_random(1500, np.random.default_rng(7))


# ---------------------------------------------------------------------------- reductions
def test_exact_sum_is_the_correctly_rounded_sum_in_any_order():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(20000) * np.exp(rng.uniform(-40, 40, 20000))
    assert exact_sum(x) == math.fsum(x.tolist())
    assert exact_sum(x[rng.permutation(len(x))]) == exact_sum(x)
    parts = [exact_partial(c) for c in np.array_split(x, 7)]
    assert exact_value(tree_reduce(parts, sum, fanin=2)) == math.fsum(x.tolist())
    assert exact_sum([5e-324, 1e-310, -3e-320]) == math.fsum([5e-324, 1e-310, -3e-320])
    with pytest.raises(ValueError):
        exact_sum([1.0, np.nan])


# ---------------------------------------------------------------------------- partition
def test_partition_balanced_compact_and_deterministic():
    rng = np.random.default_rng(1)
    z = sphcvt.Sphere().sample(6000, "exp6z2", rng)  # denser at the equator
    for B in (1, 2, 3, 7):
        p = partition_points(z, B)
        sizes = p.sizes()
        assert sizes.sum() == len(z) and sizes.max() - sizes.min() <= 3
        assert np.array_equal(np.sort(p.ids), np.arange(len(z)))
        q = partition_points(z, B)
        assert np.array_equal(p.ids, q.ids) and np.array_equal(p.ptr, q.ptr)
        for b in range(B):  # compact: the mean resultant length of a block's points is
            # that of a cap of its share of the sphere, 1 - 1/B, or more
            assert np.linalg.norm(z[p.owned(b)].mean(axis=0)) >= 0.9 * (1.0 - 1.0 / B)
    with pytest.raises(ValueError):
        partition_points(z[:3], 4)


def test_canonical_order_does_not_depend_on_the_input_order():
    z = sphcvt.uniform_random(200, np.random.default_rng(2))
    ev = sphcvt.Sphere().evaluator(None).evaluate(z)
    tr = ev.triangulation
    t1, n1 = canonical_triangles(tr.triangles, tr.neighbors)
    rng = np.random.default_rng(3)
    perm = rng.permutation(len(tr.triangles))
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    rot = rng.integers(0, 3, len(perm))
    idx = (rot[:, None] + np.arange(3)) % 3
    tri = np.take_along_axis(tr.triangles[perm], idx, axis=1)
    nbr = inv[np.take_along_axis(tr.neighbors[perm], idx, axis=1)]
    t2, n2 = canonical_triangles(np.ascontiguousarray(tri), np.ascontiguousarray(nbr))
    assert np.array_equal(t1, t2) and np.array_equal(n1, n2)
    assert (t1[:, 0] < t1[:, 1]).all() and (t1[:, 0] < t1[:, 2]).all()


# ---------------------------------------------------------------------------- exactness
@pytest.mark.parametrize("density", [None, "exp6z2"])
def test_equals_the_serial_evaluation(points, density):
    """Issue 16 asks for 1e-12; the evaluations are equal bitwise: every cell adds its fan
    triangles in compensated sums, each edge's arc moment is computed from one side fixed by
    the cells' numbers, each circumcentre from its triangle's largest angle, and the total
    energy is the correctly rounded sum -- so the order of the triangles (the serial repair's,
    a block's canonical one) no longer shows in any number."""
    serial = sphcvt.Sphere().evaluator(density, smooth=1e-3).evaluate(points)
    ev = _local(5, initial_halo=2.0).evaluator(density, smooth=1e-3).evaluate(points)
    assert_same_evaluation(ev, serial)
    assert _edges(ev) == _edges(serial)  # the same Delaunay topology
    # kite masses edge by edge (ours are sorted by (i, j)), equal bitwise too
    key = {tuple(e): k for e, k in zip(np.sort(serial.edges, axis=1).tolist(),
                                        serial.kite_mass)}
    mine = np.array([key[tuple(e)] for e in ev.edges.tolist()])
    assert np.array_equal(ev.kite_mass, mine)
    assert ev.r_rms == serial.r_rms


@pytest.mark.parametrize("density", [None, "exp6z2"])
def test_equals_the_serial_evaluation_near_a_minimum(density):
    """Near a minimum the gradient 2(m z - M) is a small difference of large terms: there
    the earlier, order-dependent sums disagreed by 1.25e-12 relative in the gradient at 2,562
    icosahedral cells and 3.7e-11 at 40,962 (measured); now bitwise, on a repaired
    triangulation as on a fresh one."""
    from sphcvt.grids.generate import polar_icosahedral

    z = run("plbfgs", polar_icosahedral(4), density,
            stop=StopRule(tol=1e-6, criterion="r_rms", max_evals=300)).points
    serial_ev = sphcvt.Sphere().evaluator(density, smooth=1e-3)
    dist_ev = _local(4).evaluator(density, smooth=1e-3)
    rng = np.random.default_rng(11)
    for step in range(3):  # the second and third evaluations repair their triangulations
        y = sphcvt.Sphere().project(z + 1e-6 * step * rng.standard_normal(z.shape))
        serial, ev = serial_ev.evaluate(y), dist_ev.evaluate(y)
        assert serial.r_rms < 1e-3  # near a minimum (polar_icosahedral(4): 1.7e-2)
        assert_same_evaluation(ev, serial)
    assert serial_ev.stats["repairs"] >= 1


@pytest.mark.parametrize("method", ["lbfgs", "plbfgs"])
def test_optimizer_runs_are_the_serial_runs(method):
    """With bitwise-equal evaluations (and a Laplacian assembled in canonical order) the
    distributed run takes the serial run's steps: the same points bitwise, so the converged
    mesh has the serial mesh's topology."""
    z = sphcvt.uniform_random(400, np.random.default_rng(8))
    stop = StopRule(tol=1e-6, max_evals=400)
    for density in (None, "exp6z2"):
        s = run(method, z, density, stop=stop)
        a = run(method, z, density, stop=stop, surface=_local(3))
        assert s.converged and a.converged
        assert a.evaluations == s.evaluations
        assert np.array_equal(a.points, s.points) and a.energy == s.energy


def test_bitwise_the_same_for_every_partition_and_history(points):
    ref = _local(1).evaluator(None).evaluate(points)
    moved = sphcvt.Sphere().project(points + 1e-3 * np.random.default_rng(4).standard_normal(
        points.shape))
    ref2 = _local(1).evaluator(None).evaluate(moved)
    for B in (2, 3, 7):
        surf = _local(B, initial_halo=1.5)
        ev = surf.evaluator(None)
        a = ev.evaluate(points)
        b = ev.evaluate(moved)  # repaired from the previous triangulation
        for x, y in ((a, ref), (b, ref2)):
            assert x.energy == y.energy
            assert np.array_equal(x.gradient, y.gradient)
            assert np.array_equal(x.moments.mass, y.moments.mass)
            assert np.array_equal(x.moments.first_moment, y.moments.first_moment)
            assert np.array_equal(x.areas, y.areas)
        assert np.array_equal(b.edges, ref2.edges) and np.array_equal(b.kite_mass, ref2.kite_mass)
        assert ev.stats["dask_blocks"] == B and ev.stats["repairs"] == 0
        assert sum(m["repairs"] for m in surf.memory()["blocks"]) >= 1  # a block repaired


def test_thin_halo_is_detected_and_grown(points):
    ref = _local(1).evaluator(None).evaluate(points)
    thin = _local(4, initial_halo=0.05)  # a twentieth of a spacing: far too thin
    ev = thin.evaluator(None).evaluate(points)
    info = thin.info()
    assert info["halo_retries"] >= 4  # every block found cells it could not prove exact
    assert np.array_equal(ev.gradient, ref.gradient) and ev.energy == ref.energy
    assert 0 < info["halo_fraction"] < 3  # grown, not the whole sphere in every block


def test_block_refuses_a_cell_its_halo_cannot_prove():
    z = sphcvt.uniform_random(800, np.random.default_rng(5))
    part = partition_points(z, 4)
    owned = part.owned(0)
    blk = Block(0, 1.0, owned, len(z))
    blk.configure("k", None, 4, 0.0)
    spacing = np.sqrt(4 * np.pi / len(z))
    # ghosts close the local hull: the generators nearest to well-spread directions
    ghosts = np.unique(np.argmax(sphcvt.fibonacci(96) @ z.T, axis=1))
    centre, cap = blk.plan_halo(z[owned], 0.2 * spacing)  # thin on purpose
    others = np.setdiff1d(np.arange(len(z)), owned)
    cand = others[np.linalg.norm(z[others] - centre, axis=1) <= cap]
    local, _ = blk.set_halo(z[owned], cand, z[cand], ghosts)
    out = blk.evaluate("k", 0, z[local], 0.0)
    assert out["status"] == "halo" and out["cells"] > 0
    # grown radii (from the failing cells' local Voronoi radii) and a new halo: exact
    for _ in range(6):
        centre, cap = blk.plan_halo(z[owned])
        cand = others[np.linalg.norm(z[others] - centre, axis=1) <= cap]
        local, _ = blk.set_halo(z[owned], cand, z[cand], ghosts)
        out = blk.evaluate("k", 1, z[local], 0.0)
        if out["status"] == "ok":
            break
    assert out["status"] == "ok"
    serial = sphcvt.Sphere().evaluator(None).evaluate(z)
    np.testing.assert_allclose(out["mass"], serial.moments.mass[owned], rtol=1e-12)
    # moving the points by more than the slack allows is refused, not silently wrong
    out2 = blk.evaluate("k", 2, z[local], 10.0)
    assert out2["status"] == "halo"


def test_small_sets_are_the_serial_evaluation(points):
    surf = DistributedSphere(1.0, min_cells=10_000)  # 1500 < min_cells: serial numbers
    ev = surf.evaluator(None).evaluate(points)
    serial = sphcvt.Sphere().evaluator(None).evaluate(points)
    assert ev.energy == serial.energy and np.array_equal(ev.gradient, serial.gradient)
    assert ev.triangulation is not None and surf.info() == {}


def test_pickles_as_a_sphere_and_signs_checkpoints_as_one():
    surf = _local(3)
    assert pickle.loads(pickle.dumps(surf)) == sphcvt.Sphere(1.0)
    assert surf.signature() == sphcvt.Sphere(1.0).signature()
    with pytest.raises(ValueError):
        DistributedSphere(1.0, preconditioner="everywhere")
    with pytest.raises(TypeError):
        DistributedSphere(1.0, client="tcp://nowhere:8786")


def test_points_in_one_hemisphere_fall_back_to_the_serial_diagram():
    rng = np.random.default_rng(6)
    z = sphcvt.uniform_random(400, rng)
    z[:, 2] = np.abs(z[:, 2]) + 0.05
    z /= np.linalg.norm(z, axis=1)[:, None]
    serial = sphcvt.Sphere().evaluator(None).evaluate(z)
    ev = _local(3).evaluator(None)
    out = ev.evaluate(z)
    assert out.energy == pytest.approx(serial.energy, rel=1e-12)
    assert ev.stats["distributed_core"] == 1


# ---------------------------------------------------------------------------- optimizers
def test_plbfgs_drives_it_unchanged_and_the_partition_does_not_matter():
    z = sphcvt.uniform_random(400, np.random.default_rng(8))
    stop = StopRule(tol=1e-6, max_evals=400)
    a = run("plbfgs", z, None, surface=_local(3, initial_halo=2.0), stop=stop)
    b = run("plbfgs", z, None, surface=_local(5, initial_halo=3.0), stop=stop)
    assert a.converged and b.converged
    assert np.array_equal(a.points, b.points) and a.iterations == b.iterations
    s = run("plbfgs", z, None, stop=stop)  # serial: the same minimum here
    assert a.energy == pytest.approx(s.energy, rel=1e-9)
    assert _same_mesh(a.points, s.points)


def test_blockwise_preconditioner_and_the_cascade():
    stop = StopRule(tol=1e-6, max_evals=600)
    surf = DistributedSphere(1.0, blocks=4, min_cells=600, preconditioner="blockwise")
    res = run("multilevel", 2562, None, surface=surf, stop=stop, rng=0)
    assert res.converged and len(res.points) == 2562
    assert res.info["levels"][-1]["n"] == 2562
    assert surf.info()["blocks"] == 4  # the fine level ran block by block
    pre = res.info["preconditioner"]
    assert pre["builds"] >= 1
    serial = run("multilevel", 2562, None, stop=stop, rng=0)
    # the same mesh as the serial cascade (block Jacobi takes other steps than the serial
    # global preconditioner, so not bitwise)
    assert _same_mesh(res.points, serial.points)
    assert res.energy == pytest.approx(serial.energy, rel=1e-9)


@pytest.mark.parametrize("n,density,tol", [(2562, None, 1e-6), (10242, "exp6z2", 1e-5)])
def test_the_cascade_is_the_serial_cascade(n, density, tol):
    """Refinement takes the edges in canonical order, so a distributed cascade (its fine
    levels in 4 blocks, the global preconditioner) ends on the serial cascade's points,
    bitwise -- the same mesh with the same numbering."""
    stop = StopRule(tol=tol, max_evals=2000)
    surf = DistributedSphere(1.0, blocks=4, min_cells=600)
    res = run("multilevel", n, density, surface=surf, stop=stop, rng=0)
    serial = run("multilevel", n, density, stop=stop, rng=0)
    assert len(res.info["levels"]) >= 2  # a cascade: refined at least once
    assert surf.info()["blocks"] == 4 and res.converged and serial.converged
    assert res.evaluations == serial.evaluations
    assert np.array_equal(res.points, serial.points) and res.energy == serial.energy


def test_auto_keeps_the_global_preconditioner_and_the_serial_counts():
    """'auto' applies the global graph-Laplacian preconditioner up to GLOBAL_PRECONDITIONER_MAX
    cells (2e7; it was 2e6, where a 2.6M-cell run took 38 evaluations blockwise against the
    serial 13, and a 10^7-cell run stalled), so a distributed P-L-BFGS run takes the serial
    run's evaluations; block Jacobi ('blockwise') is weaker and takes more."""
    from sphcvt.distributed.surface import GLOBAL_PRECONDITIONER_MAX
    from sphcvt.grids.generate import polar_icosahedral
    from sphcvt.optimize import StopRule, run

    auto = DistributedSphere(1.0, blocks=4, min_cells=0)
    assert auto.preconditioner_for(2_621_442) == "global"   # blockwise under the old 2e6
    assert auto.preconditioner_for(10_485_762) == "global"
    assert auto.preconditioner_for(GLOBAL_PRECONDITIONER_MAX + 1) == "blockwise"
    assert DistributedSphere(1.0, global_preconditioner_max=100).preconditioner_for(101) \
        == "blockwise"
    z = polar_icosahedral(4, radius=1.0)
    stop = StopRule(tol=1e-5, criterion="r_rms", max_evals=300)
    serial = run("plbfgs", z, None, stop=stop, rng=0)
    a = run("plbfgs", z, None, stop=stop, rng=0, surface=auto)
    block = run("plbfgs", z, None, stop=stop, rng=0,
                surface=DistributedSphere(1.0, blocks=4, min_cells=0,
                                          preconditioner="blockwise"))
    assert serial.converged and a.converged and block.converged
    assert a.evaluations == serial.evaluations
    assert block.evaluations > serial.evaluations
