"""NETCDF4/HDF5 files the library cannot finish opening are refused (issue 17's fuzzer found
one: mutant 1003 of ``fuzz_files("mpas_check", DIR, 2000, seed=2024)``, a corrupted copy of a
header declaring 10^11 cells, which keeps netCDF4.Dataset() in compiled code for > 20 min)."""

import time
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from sphcvt.errors import InputError
from sphcvt.grids.netcdf_guard import _is_hdf5, probe_open

HANG = Path(__file__).parent / "data" / "hdf5_open_hang.nc"


def test_a_file_that_never_opens_is_refused_in_time():
    t = time.perf_counter()
    with pytest.raises(InputError, match="did not finish opening"):
        probe_open(HANG, what="MPAS mesh", seconds=3)
    assert time.perf_counter() - t < 30


def test_intact_and_classic_files_pass(tmp_path):
    for fmt in ("NETCDF4", "NETCDF3_64BIT_OFFSET"):
        path = tmp_path / f"{fmt}.nc"
        with netCDF4.Dataset(path, "w", format=fmt) as ds:
            ds.createDimension("nCells", 3)
            ds.createVariable("x", "f8", ("nCells",))[:] = np.arange(3.0)
        assert _is_hdf5(str(path)) == (fmt == "NETCDF4")
        probe_open(path, seconds=30)  # no error
    junk = tmp_path / "junk.nc"
    junk.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)  # an HDF5 signature, then nothing
    probe_open(junk, seconds=30)  # the library's own error is left to the caller's open


SEGFAULT = Path(__file__).parent / "data" / "classic_header_segfault.nc"


def test_a_classic_header_that_crashes_the_library_is_refused_before_it_opens(tmp_path):
    # issue 17's long fuzz run: netCDF4.Dataset(SEGFAULT) kills the interpreter (signal 11)
    import subprocess
    import sys

    crash = subprocess.run([sys.executable, "-c", "import netCDF4, sys; "
                            "netCDF4.Dataset(sys.argv[1])", str(SEGFAULT)], capture_output=True)
    assert crash.returncode != 0  # the library itself does not survive it
    with pytest.raises(InputError, match="corrupt NetCDF header"):
        probe_open(SEGFAULT, what="cell-width file")
    grid = subprocess.run([sys.executable, "-m", "sphcvt", "grid", "--cell-width", str(SEGFAULT),
                           "--out", str(tmp_path / "g.nc")], capture_output=True, text=True)
    assert grid.returncode == 2 and "--cell-width" in grid.stderr and "corrupt" in grid.stderr
    check = subprocess.run([sys.executable, "-m", "sphcvt", "check", str(SEGFAULT)],
                           capture_output=True, text=True)
    assert check.returncode == 2 and "corrupt" in check.stderr
