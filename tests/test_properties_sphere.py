"""Property tests (issue 17): SphereVoronoi and cell moments on hostile point sets.

Every case is a point set of one of the issue's families on a sphere of a hostile radius in a
hostile layout (``tests/_reliability.py``).  The routine either gives the right answer by its
invariants or refuses with a ``sphcvt.errors`` error -- never a crash, a hang, a NaN or a
silently wrong answer.  Well-posed inputs (``must_succeed``) must not be refused; degenerate
ones (``must_fail``: duplicates below ``sphcvt.tol.duplicate``, all points on one circle) must
be.  ``HYPOTHESIS_PROFILE=long`` runs 10^4 cases per routine.
"""

import warnings

import numpy as np
import pytest
from hypothesis import given

import sphcvt
from sphcvt.errors import ProjectionWarning, SphcvtError

from _reliability import (budget, check_voronoi, make_sphere_case, record, refused,
                          sphere_case, time_limit)


def _voronoi(case):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ProjectionWarning)  # float32 input: projected, said
        return sphcvt.SphereVoronoi(case.points, radius=case.radius)


def _voronoi_property(case, routine="SphereVoronoi"):
    """Build the diagram and check it, or check the refusal; returns the diagram or None."""
    with time_limit():
        try:
            vor = _voronoi(case)
        except SphcvtError as exc:
            record(routine, refused(exc))
            assert not case.must_succeed, f"{case.label()} refused: {exc}"
            assert str(exc)
            return None
        assert not case.must_fail, f"{case.label()} accepted but degenerate"
        check_voronoi(vor)
        record(routine, "ok")
        return vor


@budget(1.0)
@given(sphere_case())
def test_sphere_voronoi_hostile(case):
    _voronoi_property(case)


@budget(0.5)
@given(sphere_case(families=("random", "platonic", "latlon", "integer", "antipodal",
                             "poles_dateline", "hemisphere", "cluster", "cap", "n4")))
def test_cell_moments_hostile(case):
    """Constant density: Σ m = 4πR², Σ M = 0 (the sphere's centroid), E_i >= 0,
    E_i = 2R² m_i - 2 z_i·M_i, |c_i| <= R; a variable density: finite, m_i >= 0, E_i >= 0."""
    with time_limit():
        try:
            vor = _voronoi(case)
        except SphcvtError as exc:
            record("cell_moments", refused(exc))
            assert not case.must_succeed, f"{case.label()} refused: {exc}"
            return
        R = vor.radius
        area = 4 * np.pi * R * R
        mom = sphcvt.cell_moments(vor)
        assert np.isfinite(mom.mass).all() and np.isfinite(mom.first_moment).all()
        assert np.isfinite(mom.energy).all()
        assert abs(mom.mass.sum() / area - 1) <= 1e-9
        assert np.abs(mom.first_moment.sum(axis=0)).max() <= 1e-9 * R * area
        assert (mom.mass >= -1e-12 * area).all()
        assert (mom.energy >= -1e-12 * R * R * mom.mass - 1e-300).all(), mom.energy.min()
        # |c_i| <= R, to the rounding of the closed form: Σ_e θ_e n_e cancels down to the
        # cell's area, so the relative error is ~eps / (cell width / R)
        c = mom.first_moment / np.maximum(mom.mass, 1e-300)[:, None]
        width = np.sqrt(np.maximum(mom.mass, 1e-300)) / R
        assert (np.linalg.norm(c, axis=1) <= R * (1 + 1e-12 + 100 * 2.2e-16 / width)).all()
        for density in ("exp6z2", lambda x: 1.0 + (x[:, 0] / np.linalg.norm(x, axis=1)) ** 2):
            m2 = sphcvt.cell_moments(vor, density, degree=4)
            assert np.isfinite(m2.mass).all() and np.isfinite(m2.energy).all()
            assert (m2.mass >= 0).all() and (m2.energy >= -1e-12 * R * R * m2.mass).all()
        record("cell_moments", "ok")


# --------------------------------------------------------------------------- regressions
def test_regression_cases_from_tests_data():
    """Inputs the property tests found once, written out in tests/data/regressions.json."""
    import json
    from pathlib import Path

    path = Path(__file__).parent / "data" / "regressions.json"
    cases = [c for c in json.loads(path.read_text()) if c["routine"] == "SphereVoronoi"]
    for c in cases:
        case = make_sphere_case(**c["case"])
        assert _voronoi_property(case, routine="regression") is not None or not case.must_succeed


@pytest.mark.parametrize("layout", ["c", "fortran", "strided", "reversed", "readonly",
                                    "float32", "list"])
def test_layouts_give_the_same_diagram(layout):
    """Any layout of the same numbers gives the same areas (float32: to its rounding)."""
    ref = make_sphere_case("random", 7, size=200, layout="c")
    case = make_sphere_case("random", 7, size=200, layout=layout)
    a = _voronoi(ref).areas
    b = _voronoi(case).areas
    if layout == "reversed":
        b = b[::-1]
    tol = 1e-5 if layout == "float32" else 1e-12
    np.testing.assert_allclose(b, a, rtol=tol, atol=tol * a.max())
    if layout == "readonly":
        assert not case.points.flags.writeable  # the input was not touched


@pytest.mark.parametrize("seed,m", [(0, 1), (2, 3), (5, 9), (8, 25), (11, 81)])
def test_integer_lattice_points(seed, m):
    """Integer input (int32, int64) on the sphere of radius sqrt(m): co-spherical, many
    co-circular; equal cells by symmetry where the lattice set is one orbit."""
    case = make_sphere_case("integer", seed)
    assert case.params["m"] == m and case.array().dtype == float
    assert np.asarray(case.points).dtype.kind == "i"
    vor = _voronoi(case)
    check_voronoi(vor)
    if m in (1, 3):  # octahedron, cube: one orbit
        np.testing.assert_allclose(vor.areas, vor.areas.mean(), rtol=1e-12)
