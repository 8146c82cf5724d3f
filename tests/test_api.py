"""The public API: every exported name resolves, heavy extras are not imported eagerly, and
the optimizers know surfaces only through the Surface interface."""

import ast
import subprocess
import sys
from pathlib import Path

import sphcvt


def test_all_names_resolve():
    for name in sphcvt.__all__:
        assert getattr(sphcvt, name) is not None, name


def test_every_lazy_name_is_exported():
    # the names sphcvt imports on first use are its public API (stop 36's audit: eleven of them,
    # the Section 5 tools and gcvt / power_diagram among them, were missing from __all__)
    assert set(sphcvt._LAZY) <= set(sphcvt.__all__)


def test_import_is_light():
    code = ("import sys, sphcvt; heavy = [m for m in ('numba', 'pyvista', 'matplotlib', 'netCDF4', "
            "'xarray', 'uxarray', 'colour', 'vtk', 'dask', 'distributed') if m in sys.modules]; "
            "print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_no_optimizer_module_imports_the_sphere_package():
    """Issue 11: every optimizer goes through ``surface.evaluator``; none imports
    ``sphcvt.sphere`` (at module level or inside a function)."""
    root = Path(sphcvt.__file__).parent / "optimize"
    offenders = []
    for path in sorted(root.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                mod = "." * node.level + (node.module or "")
                if mod in ("..sphere", "sphcvt.sphere") or mod.startswith(("..sphere.",
                                                                             "sphcvt.sphere.")):
                    offenders.append(f"{path.name}:{node.lineno} {mod}")
            elif isinstance(node, ast.Import):
                offenders += [f"{path.name}:{node.lineno} {a.name}" for a in node.names
                              if a.name.startswith("sphcvt.sphere")]
    assert offenders == []
