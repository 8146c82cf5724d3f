"""Property tests (issue 17): the MPAS builder and ``sphcvt check``, the regional cut and the
culler on hostile inputs.

* builder: any diagram of a hostile point set gives a mesh that ``check_mesh`` passes (no
  error) or a clear refusal (co-circular generators: zero-length edges);
* regional cut: random circles, ellipses and star-shaped polygons -- over the poles, across
  the dateline, tiny, huge -- give a mesh that passes ``check_mesh``, with ``bdyMaskCell`` 0 on
  exactly the cells whose centre is inside and 1..layers outside, or a clear refusal (no
  cell inside, every cell kept);
* culler: random masks (scattered cells, caps, all but one, one) give a mesh that passes
  ``check_mesh`` with the kept cells, or a clear refusal (nothing or everything removed).
"""

import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import sphcvt
from sphcvt.errors import ProjectionWarning, SphcvtError
from sphcvt.grids import build_mesh, check_mesh, cull_mesh, regional_mesh
from sphcvt.grids import regions as R

from _reliability import budget, record, refused, sphere_case, time_limit

GRID_FAMILIES = ("random", "n4", "platonic", "latlon", "hemisphere", "cap", "cluster",
                 "antipodal", "poles_dateline", "integer", "size_limit")


def _assert_checks(mesh, what):
    rep = check_mesh(mesh)
    assert rep["ok"], f"{what}: check_mesh errors {rep['errors']}: " + "; ".join(
        f"{k}: {rep['checks'][k].get('detail', '')}" for k in rep["errors"])
    return rep


@budget(0.4)
@given(sphere_case(families=GRID_FAMILIES, max_size=400))
def test_mpas_builder_and_check_hostile(case):
    with time_limit(), warnings.catch_warnings():
        warnings.simplefilter("ignore", ProjectionWarning)
        try:
            vor = sphcvt.SphereVoronoi(case.points, radius=case.radius)
            mesh = build_mesh(vor)
        except SphcvtError as exc:
            record("build_mesh+check", refused(exc))
            msg = str(exc)
            if "hemisphere" in msg:  # the reason must be true: an empty cap wider than 90°
                assert sphcvt.mesh_norm(case.points, radius=case.radius) >= np.pi / 2 - 1e-9
            elif "co-circular" in msg:
                assert _co_circular(case), f"{case.label()} refused: {exc}"
            else:
                assert not case.must_succeed, f"{case.label()} refused: {exc}"
            return
        width = np.sqrt(vor.areas)
        if width.max() / width.min() > 1e3 or _pair_conditioning(vor.points / case.radius) > 1e-10:
            # TRiSK antisymmetry and kite sums lose digits as (width ratio)^2 (1e-8 at a
            # ratio of 5e3; MPAS meshes stay below ~100), and the Voronoi vertices of two
            # generators d apart carry errors ~ eps / d (3e-9 of the kite sums at d = 1e-7,
            # found by the long profile): the checker reports it, and the export refuses to
            # write such a mesh -- never silently
            rep = check_mesh(mesh)
            assert set(rep["errors"]) <= {"trisk_antisymmetry", "kites_cell"}, rep["errors"]
            if rep["errors"]:
                from sphcvt.grids import MeshInvariantError, check_invariants

                with pytest.raises(MeshInvariantError):
                    check_invariants(mesh, raise_on_failure=True)
            record("build_mesh+check", "graded:" + ("refused" if rep["errors"] else "ok"))
            return
        rep = _assert_checks(mesh, case.label())
        assert rep["mesh"]["nCells"] == vor.n_cells
        np.testing.assert_allclose(mesh.fields["areaCell"].sum(),
                                   4 * np.pi * case.radius**2, rtol=1e-9)
        record("build_mesh+check", "ok")


def _pair_conditioning(unit: np.ndarray) -> float:
    """``eps / d_min``: the relative error of the Voronoi vertices of the closest pair."""
    from scipy.spatial import cKDTree

    d, _ = cKDTree(unit).query(unit, k=2)
    return float(np.finfo(float).eps / max(d[:, 1].min(), 1e-300))


def _co_circular(case) -> bool:
    """Families whose sets have four or more co-circular generators (zero-length edges)."""
    return case.family in ("platonic", "latlon", "integer", "poles_dateline", "hemisphere",
                           "antipodal", "n4", "cap", "cluster")


# ----------------------------------------------------------------------------- a global mesh
_MESHES = {}


def _global_mesh(level: int):
    """A quasi-uniform global mesh (bisected icosahedron, slightly perturbed so no four
    generators are co-circular, 162 / 642 / 2562 cells), built once per level."""
    if level not in _MESHES:
        pts = sphcvt.icosahedral(level)
        rng = np.random.default_rng(level)
        pts = pts + 1e-3 * rng.standard_normal(pts.shape) / 2**level
        vor = sphcvt.SphereVoronoi(pts, normalize=True)
        _MESHES[level] = build_mesh(vor)
    return _MESHES[level]


@st.composite
def regions(draw):
    kind = draw(st.sampled_from(["circle", "ellipse", "polygon", "polar_circle"]))
    lat = draw(st.sampled_from([90.0, -90.0, 0.0, 89.999]) | st.floats(-90, 90))
    lon = draw(st.sampled_from([180.0, -180.0, 0.0, 179.999]) | st.floats(-180, 180))
    size = draw(st.sampled_from([1.0, 50.0, 20000.0, 19000.0]) | st.floats(1.0, 15000.0))
    if kind in ("circle", "polar_circle"):
        if kind == "polar_circle":
            lat = 90.0 if lat >= 0 else -90.0
        return R.Circle(lat, lon, size)
    if kind == "ellipse":
        minor = draw(st.floats(0.05, 1.0)) * size
        return R.Ellipse(max(min(lat, 89.0), -89.0), lon, size, minor,
                         draw(st.floats(-180, 180)))
    # a star-shaped polygon around (lat, lon): k vertices at random angular radii
    k = draw(st.integers(3, 24))
    rad = np.radians(np.array(draw(st.lists(st.floats(0.3, 1.0), min_size=k, max_size=k)))
                     * min(size, 9000.0) / 6371.0)
    ang = np.sort(np.array(draw(st.lists(st.floats(0, 2 * np.pi), min_size=k, max_size=k,
                                         unique=True))))
    lat0, lon0 = np.radians(lat), np.radians(lon)
    plat = np.arcsin(np.sin(lat0) * np.cos(rad) + np.cos(lat0) * np.sin(rad) * np.cos(ang))
    plon = lon0 + np.arctan2(np.sin(ang) * np.sin(rad) * np.cos(lat0),
                             np.cos(rad) - np.sin(lat0) * np.sin(plat))
    plon = (np.degrees(plon) + 180) % 360 - 180
    return ("polygon", np.degrees(plat), plon, lat, lon)


@budget(0.4)
@given(region=regions(), level=st.sampled_from([2, 3]), layers=st.integers(1, 7))
def test_regional_cut_hostile(region, level, layers):
    mesh = _global_mesh(level)
    with time_limit():
        try:
            if isinstance(region, tuple):
                _, plat, plon, clat, clon = region
                region = R.SphericalPolygon(plat, plon, inside=(clat, clon))
            sub, info = regional_mesh(mesh, region, layers=layers)
        except SphcvtError as exc:
            record("regional_mesh", refused(exc))
            assert str(exc)
            return
        rep = _assert_checks(sub, f"region {region.describe()}")
        inside = R.select_cells(mesh, region)
        bdy = sub.fields["bdyMaskCell"]
        assert int((bdy == 0).sum()) == int(inside.sum())
        assert bdy.min() == 0 and bdy.max() <= layers
        cells = info["maps"]["cells"]
        assert (inside[cells] == (bdy == 0)).all()
        assert rep["mesh"]["nCells"] == len(cells) < mesh.n_cells
        record("regional_mesh", "ok")


@budget(0.4)
@given(level=st.sampled_from([2, 3]), kind=st.sampled_from(["random", "cap", "one", "all_but_one",
                                                             "none", "all"]),
       p=st.floats(0.01, 0.99), seed=st.integers(0, 2**32 - 1))
def test_culler_hostile(level, kind, p, seed):
    mesh = _global_mesh(level)
    n = mesh.n_cells
    rng = np.random.default_rng(seed)
    if kind == "random":
        cull = rng.random(n) < p
    elif kind == "cap":
        X = mesh.cell_xyz / np.linalg.norm(mesh.cell_xyz, axis=1)[:, None]
        c = rng.standard_normal(3)
        cull = X @ (c / np.linalg.norm(c)) > 1 - 2 * p
    else:
        cull = np.zeros(n, bool)
        if kind == "one":
            cull[rng.integers(n)] = True
        elif kind == "all_but_one":
            cull[:] = True
            cull[rng.integers(n)] = False
        elif kind == "all":
            cull[:] = True
    with time_limit():
        try:
            sub, info = cull_mesh(mesh, cull)
        except SphcvtError as exc:
            record("cull_mesh", refused(exc))
            assert not cull.any() or cull.all(), f"{kind} refused: {exc}"
            return
        assert cull.any() and not cull.all()
        _assert_checks(sub, f"cull {kind}")
        assert sub.n_cells == int((~cull).sum())
        record("cull_mesh", "ok")


@pytest.mark.parametrize("solid", ["cube", "dodecahedron"])
def test_builder_refuses_co_circular_generators(solid):
    """Regression (issue 17): a cube's or dodecahedron's generators (4 or 5 co-circular) gave
    an MPAS mesh with dvEdge = 0 and mixed edge orientations, silently."""
    from _reliability import platonic

    vor = sphcvt.SphereVoronoi(platonic(solid))
    with pytest.raises(sphcvt.DegenerateInputError, match="co-circular"):
        build_mesh(vor)


def test_regression_close_pairs_are_refused_by_the_export_not_written(tmp_path):
    # Found by the long profile (issue 17): 16 pairs of generators 1e-7 apart; their Voronoi
    # vertices carry ~eps / 1e-7 errors, so the kites miss areaCell by 3e-9 (tolerance 1e-9).
    # `sphcvt check` reports it and the MPAS writer refuses the mesh instead of writing it.
    from _reliability import make_sphere_case

    from sphcvt.grids import MeshInvariantError, write_mpas

    case = make_sphere_case("cluster", 0, radius=1.0, layout="c", size=80, scale=1e-7)
    mesh = build_mesh(sphcvt.SphereVoronoi(case.points, radius=1.0))
    assert _pair_conditioning(case.points) > 1e-10
    assert check_mesh(mesh)["errors"] == ["kites_cell"]
    with pytest.raises(MeshInvariantError, match="kites_cell"):
        write_mpas(mesh, tmp_path / "m.nc")
    assert not (tmp_path / "m.nc").exists()
