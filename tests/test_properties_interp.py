"""Property tests (issue 17): mesh norm, Lebesgue constant and interpolatory weights on hostile
node sets.

* mesh norm: ``0 < h <= π``, ``h >= h_sampled``, and the returned farthest point is ``h`` from
  its nearest node;
* Lebesgue constant: finite, ``refined >= sampled``, and ``>= 1`` when the nodes are among the
  samples (every Lagrange basis is 1 at its node); a Gram matrix with ``cond(G) > COND_WARN``
  always warns (never silent);
* interpolatory weights at ``k = (n+1)^2`` nodes (the size limit): ``Σ w = 4π`` and the
  degree-1 moments vanish, to ``cond(G)`` times rounding, unless the call warned; one node more
  than ``(n+1)^2`` is refused.

Points off the unit sphere (the interpolation routines take unit vectors) must be refused with
a ``sphcvt.errors`` error.
"""

import math
import warnings

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import sphcvt
from sphcvt.errors import (DegenerateInputError, IllConditionedWarning, InputError,
                           ProjectionWarning, SphcvtError)
from sphcvt.interp.gram import COND_WARN

from _reliability import budget, record, refused, sphere_case, time_limit

INTERP_FAMILIES = ("random", "n4", "platonic", "latlon", "hemisphere", "cap", "cluster",
                   "antipodal", "poles_dateline", "integer", "duplicates", "great_circle")


@budget(0.5)
@given(sphere_case(max_size=300))
def test_mesh_norm_hostile(case):
    with time_limit(), warnings.catch_warnings():
        warnings.simplefilter("ignore", ProjectionWarning)
        try:
            h, x = sphcvt.mesh_norm(case.points, radius=case.radius, return_point=True)
        except SphcvtError as exc:
            record("mesh_norm", refused(exc))
            assert not case.must_succeed, f"{case.label()} refused: {exc}"
            # defined for every point set on the sphere: duplicates, one circle, 1-3 points
            assert not isinstance(exc, DegenerateInputError), f"{case.label()} refused: {exc}"
            return
        assert np.isfinite(h) and 0 < h <= np.pi
        u = case.array() / np.linalg.norm(case.array(), axis=1)[:, None]
        ang = np.arctan2(np.linalg.norm(np.cross(u, x), axis=1), u @ x)  # accurate near pi
        assert abs(ang.min() - h) <= 1e-9 * max(1.0, h), (ang.min(), h)
        hs = sphcvt.mesh_norm_sampled(case.points, radius=case.radius, samples=2000)
        assert hs <= h + 1e-9, (hs, h)
        record("mesh_norm", "ok")


def _duplicates(nodes) -> bool:
    """Whether two nodes are closer than sphcvt.tol.duplicate (a singular Gram matrix)."""
    from scipy.spatial import cKDTree

    u = nodes / np.linalg.norm(nodes, axis=1)[:, None]
    return len(u) > 1 and len(cKDTree(u).query_pairs(sphcvt.tol.duplicate)) > 0


def _not_unisolvent(nodes, degree) -> bool:
    """Whether the Gram matrix of the nodes is rank-deficient at this degree, computed
    independently (Legendre series of the reproducing kernel, numpy's SVD rank)."""
    from scipy.special import eval_legendre

    u = nodes / np.linalg.norm(nodes, axis=1)[:, None]
    t = np.clip(u @ u.T, -1.0, 1.0)
    g = sum((2 * l + 1) / (4 * np.pi) * eval_legendre(l, t) for l in range(degree + 1))
    return np.linalg.matrix_rank(g) < len(u)


def _nodes(case, k):
    """The first k points of a case, as unit vectors (a strided view: non-contiguous)."""
    a = case.array()
    return (a / np.linalg.norm(a, axis=1)[:, None])[:k]


@budget(0.5)
@given(case=sphere_case(families=INTERP_FAMILIES, max_size=60, radii=(1.0,)),
       degree=st.integers(0, 6), scaled=st.booleans(), fill=st.floats(0.3, 1.0))
def test_lebesgue_constant_hostile(case, degree, scaled, fill):
    dim = (degree + 1) ** 2
    k = max(1, min(len(case.array()), int(round(fill * dim))))
    nodes = _nodes(case, k)
    if scaled:
        nodes = nodes * 6.4e6  # not unit vectors: must be refused
    fib = sphcvt.fibonacci(300)
    samples = np.vstack([fib, nodes / np.linalg.norm(nodes, axis=1)[:, None]])
    with time_limit(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            res = sphcvt.lebesgue_constant(nodes, degree, samples=samples, n_starts=3,
                                           max_iter=8)
        except SphcvtError as exc:
            record("lebesgue_constant", refused(exc))
            assert scaled or case.must_fail or _duplicates(nodes) or (
                isinstance(exc, DegenerateInputError) and _not_unisolvent(nodes, degree)), (
                f"{case.label()} k={k} n={degree} refused: {exc}")
            return
        assert not scaled, "points off the unit sphere accepted"
        warned = any(issubclass(w.category, IllConditionedWarning) for w in caught)
        assert np.isfinite(res.sampled) and np.isfinite(res.refined)
        assert res.refined >= res.sampled
        if np.isfinite(res.cond) and res.cond > 10 * COND_WARN:
            assert warned, f"cond(G) = {res.cond:.2e} without a warning"
        if not warned:
            assert res.sampled >= 1 - 1e-8, res.sampled
        record("lebesgue_constant", "ok")


@budget(0.5)
@given(case=sphere_case(families=INTERP_FAMILIES, max_size=60, radii=(1.0,)),
       degree=st.integers(0, 6), extra=st.booleans())
def test_interpolatory_weights_hostile(case, degree, extra):
    # every case counts: the degree drawn, or the largest that the case's points allow
    # ((n+1)^2 + extra nodes; every family has at least 4 points, so degree >= 0)
    degree = min(degree, math.isqrt(len(case.array()) - int(extra)) - 1)
    dim = (degree + 1) ** 2
    nodes = _nodes(case, dim + int(extra))
    assert len(nodes) == dim + int(extra)
    with time_limit(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            w = sphcvt.interpolatory_weights(nodes, degree)
        except SphcvtError as exc:
            record("interpolatory_weights", refused(exc))
            assert extra or case.must_fail or _duplicates(nodes) or (
                isinstance(exc, DegenerateInputError) and _not_unisolvent(nodes, degree)), (
                f"{case.label()} n={degree} refused: {exc}")
            if extra and not _duplicates(nodes):
                assert isinstance(exc, InputError) and "dimension" in str(exc)
            return
        assert not extra, "more nodes than (n+1)^2 accepted"
        warned = any(issubclass(c.category, IllConditionedWarning) for c in caught)
        assert np.isfinite(w).all()
        ip = sphcvt.Interpolator(nodes, degree) if not warned else None
        if ip is not None:
            cond = ip.cond
            assert cond <= 10 * COND_WARN, f"cond(G) = {cond:.2e} without a warning"
            err = 1e-11 + cond * 1e-14
            assert abs(w.sum() - 4 * np.pi) <= err * 4 * np.pi, (w.sum(), cond)
            if degree >= 1:
                assert np.abs(w @ nodes).max() <= err * 4 * np.pi
        record("interpolatory_weights", "ok")
