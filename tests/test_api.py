"""The public API: every exported name resolves, heavy extras are not imported eagerly."""

import subprocess
import sys

import sphcvt


def test_all_names_resolve():
    for name in sphcvt.__all__:
        assert getattr(sphcvt, name) is not None, name


def test_import_is_light():
    code = ("import sys, sphcvt; heavy = [m for m in ('pyvista', 'matplotlib', 'netCDF4', "
            "'xarray', 'uxarray', 'colour', 'vtk') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"
