"""Input checks found missing by stop 36's audit of the public API (helper-64): flags read by
truthiness, complex values reduced to their real part, unchecked tolerances, conflicting
arguments, errors from deep inside numpy / netCDF4 that did not name the argument."""

import dataclasses

import numpy as np
import pytest

import sphcvt
from sphcvt.errors import InputError
from sphcvt.grids.check import check_mesh
from sphcvt.grids.invariants import check_invariants
from sphcvt.grids.mpas import build_mesh, write_mpas
from sphcvt.grids.partition import write_partitions
from sphcvt.grids.quality import quality_report
from sphcvt.interp.kernel import jacobi_kernel
from sphcvt.optimize import StopRule
from sphcvt.quadrature import Quadrature


@pytest.fixture(scope="module")
def mesh():
    return build_mesh(sphcvt.SphereVoronoi(sphcvt.icosahedral(2)))


def test_flags_are_bools(mesh):
    vor = sphcvt.SphereVoronoi(sphcvt.icosahedral(1))
    with pytest.raises(InputError, match="quality must be True or False"):
        build_mesh(vor, quality="no")
    with pytest.raises(InputError, match="ellipsoid must be True or False"):
        build_mesh(vor, ellipsoid="no")
    with pytest.raises(InputError, match="residuals must be True or False"):
        quality_report(mesh, residuals="no")
    with pytest.raises(InputError, match="raise_on_failure must be True or False"):
        check_invariants(mesh, raise_on_failure="no")
    with pytest.raises(InputError, match="chunk must be >= 1"):
        build_mesh(vor, chunk=0)


def test_build_mesh_refuses_density_and_width_together():
    from sphcvt.grids.resolution import quasi_uniform

    vor = sphcvt.SphereVoronoi(sphcvt.icosahedral(1))
    with pytest.raises(InputError, match="density and width were both given"):
        build_mesh(vor, density=1.0, width=quasi_uniform(1.0))


def test_quadrature_refuses_complex_and_callables():
    q = Quadrature(sphcvt.fibonacci(16), degree=3)
    with pytest.raises(TypeError, match="values must be real"):
        q.integrate(1j * np.ones(16))
    with pytest.raises(TypeError, match=r"f\(points\) must be real"):
        q(lambda x: 1j * x[:, 0])
    with pytest.raises(TypeError, match="got a callable"):
        q.integrate(lambda x: x[:, 0])
    with pytest.raises(TypeError, match="weights must be a numeric array"):
        Quadrature(sphcvt.fibonacci(16), ["a"] * 16)
    with pytest.raises(TypeError, match="weights must be real"):
        Quadrature(sphcvt.fibonacci(16), 1j * np.ones(16))
    assert q.integrate(np.ones(16)) == pytest.approx(4 * np.pi, rel=1e-12)


def test_tolerances_are_checked(mesh):
    for bad in (np.nan, -1.0, 0.0, 2.0):
        with pytest.raises(InputError, match="rtol"):
            check_invariants(mesh, rtol=bad)
        with pytest.raises(InputError, match="rtol"):
            check_mesh(mesh, rtol=bad)
    with pytest.raises(InputError, match="rows must be >= 1"):
        check_invariants(mesh, rows=0)
    assert check_invariants(mesh)["all_ok"]


def test_the_shared_tolerances_refuse_what_would_never_be_used():
    with pytest.raises(AttributeError, match="no tolerance 'on_sphre'"):
        sphcvt.tol.on_sphre = 1e-8
    with pytest.raises(TypeError, match="must be a real number"):
        sphcvt.tol.on_surface = "1e-8"
    for bad in (-1.0, np.nan, 1.5):
        with pytest.raises(ValueError, match=r"tol.duplicate must be in \[0, 1\)"):
            sphcvt.tol.duplicate = bad
    old = sphcvt.tol.on_surface
    try:
        sphcvt.tol.on_sphere = 1e-9  # the alias still sets on_surface
        assert sphcvt.tol.on_surface == 1e-9
    finally:
        sphcvt.tol.on_surface = old


def test_stop_rule_is_keyword_only_and_immutable():
    with pytest.raises(TypeError):
        StopRule(1e-3, "r_max")
    rule = StopRule(tol=1e-3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rule.criterion = "nonsense"
    assert dataclasses.replace(rule, tol=1e-4).tol == 1e-4
    with pytest.raises(TypeError, match="tol must be a number"):
        StopRule(tol="a")
    with pytest.raises(InputError, match="tol must be a finite number"):
        StopRule(tol=float("nan"))


def test_errors_name_the_argument(mesh, tmp_path):
    with pytest.raises(TypeError, match="mesh must be an MPASMesh"):
        check_invariants(3)
    with pytest.raises(TypeError, match="mesh must be an MPASMesh"):
        quality_report("x")
    with pytest.raises(TypeError, match="mesh_or_path must be an MPASMesh or a file path"):
        check_mesh(3)
    with pytest.raises(InputError, match="format must be one of"):
        write_mpas(mesh, tmp_path / "m.nc", format="foo")
    with pytest.raises(InputError, match="counts: task counts must be >= 2"):
        write_partitions(mesh, tmp_path, [0])
    with pytest.raises(InputError, match="counts 1000: more MPI tasks"):
        write_partitions(mesh, tmp_path, [1000])
    assert not any(tmp_path.iterdir())  # refused before anything was written
    ro = np.empty(3)
    ro.flags.writeable = False
    with pytest.raises(InputError, match="writeable"):
        jacobi_kernel(np.zeros(3), 3, out=ro)
    with pytest.raises(TypeError, match="t must be a numeric array"):
        jacobi_kernel([0.1, None], 3)


def test_scrip_and_ugrid_formats(mesh, tmp_path):
    from sphcvt.grids.scrip import write_scrip
    from sphcvt.grids.ugrid import write_ugrid

    with pytest.raises(InputError, match="format must be one of"):
        write_scrip(mesh, tmp_path / "s.nc", format="auto")
    with pytest.raises(InputError, match="format must be one of"):
        write_ugrid(mesh, tmp_path / "u.nc", format="NETCDF5")
    assert not any(tmp_path.iterdir())


def test_interpolator_fit_refuses_complex_and_callables():
    from sphcvt.interp import Interpolator

    it = Interpolator(sphcvt.fibonacci(16), 3)
    with pytest.raises(TypeError, match="values must be real"):
        it.fit(1j * np.ones(16))
    with pytest.raises(TypeError, match="got a callable"):
        it.fit(lambda x: x[:, 0])
    x = it.points
    assert it.fit(x[:, 2])(np.array([[0.0, 0.0, 1.0]]))[0] == pytest.approx(1.0, abs=1e-10)
