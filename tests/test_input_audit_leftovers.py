"""The audits' leftovers (stop 36): meshes that cross themselves, absurd multilevel depths,
the planar hex layout's arguments, tori too fine for the memory or the doubles, and the
quasi-Newton / conjugate-gradient runs with densities scaled by 1e+-200 (their inner products
had over- or underflowed)."""

import numpy as np
import pytest

import sphcvt
from sphcvt import TriangleMesh
from sphcvt.errors import InputError
from sphcvt.optimize import StopRule
from sphcvt.tessellation.bvh import TriangleBVH, triangles_intersect

TET_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
TET_F = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])


# --------------------------------------------------------------------------- self-intersection
def test_triangle_pairs_by_independent_cases():
    A = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    # pierces A's interior
    assert triangles_intersect(A, np.array([[0.2, 0.2, -1], [0.3, 0.2, 1], [0.2, 0.3, 1.0]]),
                               0.0)
    # above A, parallel
    assert not triangles_intersect(A, A + [0, 0, 1e-3], 0.0)
    # ... but within eps counts as contact
    assert triangles_intersect(A, A + [0, 0, 1e-3], 2e-3)
    # coplanar, overlapping / apart (the separating axis of the hypotenuse)
    assert triangles_intersect(A, A + [0.3, 0.3, 0], 0.0)
    assert not triangles_intersect(A, A + [0.6, 0.6, 0], 0.0)
    # crosses A's plane outside A (beyond the hypotenuse)
    assert not triangles_intersect(A, np.array([[0.8, 0.8, -1], [0.9, 0.8, 1],
                                                [0.8, 0.9, 1.0]]), 0.0)
    # a vertex touching A's interior
    assert triangles_intersect(A, np.array([[0.25, 0.25, 0], [0.3, 0.2, 1], [0.2, 0.3, 1.0]]),
                               1e-12)


def test_interpenetrating_tetrahedra_are_refused_naming_the_triangles():
    V = np.r_[TET_V, TET_V + 0.2]
    F = np.r_[TET_F, TET_F + 4]
    pairs = TriangleBVH(V, F).self_intersections(eps=1e-12)
    assert len(pairs) and (pairs[:, 0] < 4).all() and (pairs[:, 1] >= 4).all()
    with pytest.raises(InputError, match=r"crosses itself: triangles \d+ = \[.*\] and \d+"):
        TriangleMesh(V, F)
    # the same two apart: accepted (two components)
    m = TriangleMesh(np.r_[TET_V, TET_V + 5.0], F)
    assert m.info["components"] == 2


def test_a_folded_open_sheet_crossing_itself_is_refused():
    # a strip of 8 quads bent so that its far end passes through its first quad
    x = np.linspace(0, 1, 9)
    top = np.c_[x, np.zeros(9), np.zeros(9)]
    V = np.r_[top, top + [0, 1, 0]]
    V[8] = [0.5, 0.5, -0.5]
    V[17] = [0.5, 0.5, 0.5]
    V[7] = [0.5, 0.2, -0.5]   # the last quad's near corners, away from the first quad's
    V[16] = [0.5, 0.8, 0.5]
    F = [t for k in range(8) for t in ((k, k + 1, k + 10), (k, k + 10, k + 9))]
    with pytest.raises(InputError, match="crosses itself|folds back on itself"):
        TriangleMesh(V, np.array(F))


def test_embedded_meshes_pass_and_the_check_is_bounded():
    R = sphcvt.Torus(1.0, 0.3, resolution=0.05)
    V, F = R.mesh_arrays()
    assert len(TriangleBVH(V, F).self_intersections(eps=1e-9)) == 0
    TriangleMesh(V, F)   # the torus's own triangulation
    V2 = np.r_[TET_V, TET_V + 0.2, TET_V + 0.4, TET_V + 0.6]
    F2 = np.r_[TET_F, TET_F + 4, TET_F + 8, TET_F + 12]
    assert len(TriangleBVH(V2, F2).self_intersections(eps=0.0, limit=3)) == 3
    with pytest.raises(InputError, match="limit"):
        TriangleBVH(V2, F2).self_intersections(eps=0.0, limit=0)
    with pytest.raises(InputError, match="eps"):
        TriangleBVH(V2, F2).self_intersections(eps=-1.0)


# --------------------------------------------------------------------------- multilevel
def test_absurd_levels_are_answered_without_forming_four_to_the_levels():
    from sphcvt.optimize.multilevel import coarse_count

    import tracemalloc

    tracemalloc.start()   # 4^(10^9) alone is a 250 MB integer (0.9 GB and 52 s had been taken)
    try:
        assert coarse_count(1000, 10**9) == 12
        assert coarse_count(10**6, 10**7) == 12
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1e6
    # ordinary depths unchanged: (n - 2) / 4^levels + 2
    assert coarse_count(40962, 3) == 642
    assert coarse_count(40962, 0) == 40962


def test_surface_cascades_with_absurd_levels_stop_early():
    from sphcvt.optimize.multilevel import coarse_count

    sq = sphcvt.surfaces.Polygon.regular(4)
    calls = []
    refined_count = sq.refined_count

    def counted(n):
        calls.append(n)
        return refined_count(n)

    sq.refined_count = counted   # each cascade stops once past 3 n, not after 10^6 levels
    n0 = coarse_count(5000, 10**6, surface=sq)
    assert n0 == sq.min_points
    assert 0 < len(calls) < 2000
    del sq.refined_count
    # a depth that fits: the coarse count's cascade comes near the request
    from sphcvt.optimize.multilevel import _refined

    n1 = coarse_count(5000, 2, surface=sq)
    assert abs(_refined(n1, 2, sq) - 5000) <= abs(_refined(n1 + 1, 2, sq) - 5000)


# --------------------------------------------------------------------------- planar hex layout
def test_hex_generators_validate_their_arguments():
    from sphcvt.grids.planar import hex_generators

    p = hex_generators(3, 2, 1.0)
    assert p.shape == (6, 2)
    np.testing.assert_allclose(p[0], [0.5, np.sqrt(3) / 2])
    np.testing.assert_allclose(p[3], [1.0, np.sqrt(3)])
    for args, match in [((0, 2, 1.0), "nx"), ((3, -1, 1.0), "ny"), ((3, 2, 0.0), "dc"),
                        ((3, 2, np.nan), "dc"), ((3, 2, 1e308), "too large"),
                        ((10**9, 10**9, 1.0), "nx and ny")]:
        with pytest.raises(InputError, match=match):
            hex_generators(*args)
    with pytest.raises(TypeError):
        hex_generators(2.5, 2, 1.0)


# --------------------------------------------------------------------------- torus
@pytest.mark.parametrize("R, r, res", [(1e25, 1e-25, 0.14), (1.0, 1e-12, 0.14),
                                       (1.0, 0.999999, 0.14), (1.0, 0.3, 1e-6)])
def test_tori_too_fine_are_refused_before_allocating(R, r, res):
    with pytest.raises(InputError, match="triangles"):
        sphcvt.Torus(R, r, resolution=res)


def test_torus_memory_guard(monkeypatch):
    # resolution 0.02: 662,336 triangles, ~265 MB at TRIANGLE_BYTES (above the 64 MiB that
    # is never checked)
    monkeypatch.setenv("SPHCVT_MEMORY_LIMIT", "100M")
    with pytest.raises(InputError, match="resolution: the torus's triangulation of 662,336"):
        sphcvt.Torus(1.0, 0.3, resolution=0.02)
    monkeypatch.setenv("SPHCVT_MEMORY_LIMIT", "8G")
    assert sphcvt.Torus(1.0, 0.3, resolution=0.02).resolution == 0.02


# --------------------------------------------------------------------------- density scale
@pytest.mark.parametrize("method", ["lbfgs", "plbfgs", "pnlcg"])
@pytest.mark.parametrize("scale", [1e200, 1e-200])
def test_line_search_methods_do_not_depend_on_the_density_scale(method, scale):
    # the secant pairs' y^T y and the cubic's slopes had overflowed (1e200: L-BFGS took 94
    # evaluations against 53) or underflowed
    from sphcvt.optimize import lbfgs, nlcg

    f = {"lbfgs": lbfgs.lbfgs, "plbfgs": lbfgs.plbfgs, "pnlcg": nlcg.pnlcg}[method]
    p = sphcvt.uniform_random(200, 3)
    stop = StopRule(tol=1e-7)
    ref = f(p, stop=stop)
    res = f(p, scale, stop=stop)
    assert ref.converged and res.converged
    assert res.evaluations == ref.evaluations
    np.testing.assert_allclose(res.points, ref.points, rtol=0, atol=1e-7)


def test_two_triangles_folded_onto_each_other_are_refused():
    # neighbours are not tested for crossing: a flat fold across their edge had been accepted
    # (area 0.75 of a doubled-back sheet)
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, 0.5, 1e-9]])
    F = np.array([[0, 1, 2], [1, 0, 3]])
    with pytest.raises(InputError, match=r"folds back on itself: triangles 0 and 1"):
        TriangleMesh(V, F)
    V[3] = [0.5, -1.0, 0.0]      # the same two unfolded: a flat sheet
    assert TriangleMesh(V, F).area == pytest.approx(1.0)
    assert V.flags.writeable     # the caller's array stays theirs
    V[3] = [0.5, 0.9, 0.05]      # a sharp but open crease (about 3 degrees) is a surface
    TriangleMesh(V, F)
