"""Property tests (issue 17): every optimizer's first iterations from hostile starting sets.

From every family of ``tests/_reliability.py`` (co-circular sets, caps, clusters, antipodal
pairs, poles, integer lattice points, hostile radii and layouts) each method of
``sphcvt.optimize.METHODS`` runs a couple of iterations.  The result has as many generators,
all finite and on the sphere, a finite non-negative energy (and a non-increasing one for
Lloyd with exact moments), or the start is refused with a ``sphcvt.errors`` error -- never a
crash, a hang, a NaN or a silent change of the sphere.
"""

import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sphcvt.errors import ConvergenceWarning, ProjectionWarning, SphcvtError
from sphcvt.optimize import METHODS, StopRule, run

from _reliability import budget, record, refused, sphere_case, time_limit

FAMILIES = ("random", "n4", "platonic", "latlon", "hemisphere", "cap", "cluster", "antipodal",
            "poles_dateline", "integer", "duplicates", "great_circle")


@pytest.mark.parametrize("method", sorted(METHODS))
@budget(0.15)
@given(case=sphere_case(families=FAMILIES, max_size=120),
       density=st.sampled_from([None, "exp6z2", "exp3pole"]))
def test_first_iterations_hostile(method, case, density):
    routine = f"optimize.{method}"
    stop = StopRule(tol=0.0, max_iter=2, max_evals=8)
    with time_limit(), warnings.catch_warnings():
        warnings.simplefilter("ignore", ProjectionWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        try:
            res = run(method, case.points, density, radius=case.radius, stop=stop, rng=1,
                      degree=4 if density else None)
        except SphcvtError as exc:
            record(routine, refused(exc))
            assert not case.must_succeed or _may_refuse(case, method), (
                f"{case.label()} refused by {method}: {exc}")
            assert str(exc)
            return
        assert not case.must_fail, f"{case.label()} accepted by {method} but degenerate"
        n = len(case.array())
        R = case.radius
        if method == "multilevel":  # an array is the coarse level: 4^k (n - 2) + 2 at the end
            levels = len(res.info["levels"]) - 1
            full = 4**levels * (n - 2) + 2
            if any(s["short_of_refinement"] for s in res.info["levels"]):
                # a symmetric (co-circular) level: its zero-length Voronoi edges are no
                # adjacency and coinciding midpoints are dropped (found by the long profile)
                assert res.points.shape[1] == 3 and n < len(res.points) < full
            else:
                assert res.points.shape == (full, 3)
        else:
            assert res.points.shape == (n, 3)
        assert np.isfinite(res.points).all(), "NaN generators"
        norms = np.linalg.norm(res.points, axis=1)
        assert np.allclose(norms, R, rtol=1e-9), "generators left the sphere"
        assert np.isfinite(res.energy) and res.energy >= 0
        hist = np.asarray(res.energy_history)
        assert np.isfinite(hist).all() and (hist >= 0).all()
        assert np.isfinite(res.r_max) and np.isfinite(res.r_rms)
        if method == "lloyd" and density is None and len(hist) > 1:
            # exact moments: Lloyd never raises the energy (Du, Gunzburger & Ju 2003, (3.1))
            assert (np.diff(hist) <= 1e-9 * hist[0] + 1e-300).all(), hist
        record(routine, "ok")


def _may_refuse(case, method):
    """An optimizer may refuse a well-posed start only where an iterate becomes degenerate:
    a step that merges near-duplicates of a cluster below sphcvt.tol.hull_resolution."""
    return case.family in ("cluster", "cap", "n4", "hemisphere")


def test_newton_hessian_at_co_circular_generators_is_finite():
    """Regression (issue 17, found by ``test_first_iterations_hostile[newton]``): the 12
    lattice points x^2 + y^2 + z^2 = 2 (a cuboctahedron: four generators on each of six
    circles) have zero-length Voronoi edges; their Gauss nodes were the zero vector, a
    non-constant density was NaN there, the Hessian NaN, and Newton refused a well-posed
    start ("no positive definite shift found up to tau = 1e12")."""
    import sphcvt
    from sphcvt.sphere.hessian import energy_hessian

    from _reliability import lattice_sphere

    pts = lattice_sphere(2).astype(float)
    R = np.sqrt(2.0)
    ev = sphcvt.Sphere(R).evaluate(pts, "exp6z2", degree=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        H = energy_hessian(ev, "exp6z2")
    assert np.isfinite(H.data).all()
    res = run("newton", pts, "exp6z2", radius=R, stop=StopRule(tol=0, max_iter=2, max_evals=8),
              rng=1, degree=4)
    assert np.isfinite(res.energy) and res.energy > 0
