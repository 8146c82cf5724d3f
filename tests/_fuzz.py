"""Fuzzed readers (issue 17): valid seed files, their mutations, and a crash-proof runner.

Readers (``READERS``): point files (``.npy``, ``.npz``, text with 3-4 columns, through
``sphcvt voronoi``), cell-width NetCDF (:func:`sphcvt.grids.from_netcdf`), MPAS / SCRIP /
UGRID meshes given to ``sphcvt check`` (:func:`sphcvt.grids.check_mesh` and the command),
``.pts`` / GeoJSON regions (:func:`sphcvt.grids.regions.read_region`), mesh files for the
surface backend (:func:`sphcvt.geodesic.meshing.load_mesh`, meshio formats and ``.npz``).

Mutations: flipped, inserted and zeroed bytes, truncation, and structural ones written on
purpose -- wrong dtypes, missing variables, wrong shapes, NaN/inf, absurd dimensions (a
header claiming 10^12 cells) -- for each seed.

Every file is read in a worker process (``python -m _fuzz worker JOBS RESULTS``) under an
address-space limit (4 GiB: an absurd header that is *allocated* fails as a MemoryError) and a
per-file alarm; each job is logged before it starts, so a crash of the interpreter (a signal)
names the file that caused it and the run goes on with the next one.  Outcomes:

``ok``          the reader returned (or the command exited 0/1);
``refused``     a clear error: a ``sphcvt.errors`` type or FileNotFoundError (the command:
                exit 2 with one line ``sphcvt CMD: error: ...``);
``failure:...`` anything else: another exception (a traceback), a MemoryError, a hang, a
                crash, several lines of error output.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import resource
import signal
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

READERS = ("points", "cellwidth", "mpas_check", "regions", "surface_mesh", "checkpoint",
           "trimesh")

#: address-space limit of the worker (bytes)
WORKER_MEMORY = 4 * 2**30
#: seconds per file
FILE_SECONDS = 60


# ================================================================================ seed files
def _unit(x):
    return x / np.linalg.norm(x, axis=1)[:, None]


def make_seeds(reader: str, folder: Path) -> list[Path]:
    """Valid files for ``reader`` (and a few structurally wrong ones) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    out = []
    if reader == "points":
        pts = _unit(rng.standard_normal((40, 3)))
        np.save(folder / "p.npy", pts)
        np.savez(folder / "p.npz", points=pts)
        np.savetxt(folder / "p.txt", pts, fmt="%.17g")
        np.savetxt(folder / "p.csv", pts, fmt="%.17g", delimiter=",")
        np.savetxt(folder / "p4.txt", np.hstack([pts, np.ones((40, 1))]), fmt="%.17g")
        out += [folder / n for n in ("p.npy", "p.npz", "p.txt", "p.csv", "p4.txt")]
        # structural: wrong dtypes, shapes, values, absurd headers
        special = {
            "obj.npy": lambda p: np.save(p, np.array([{"a": 1}] * 3, dtype=object),
                                         allow_pickle=True),
            "complex.npy": lambda p: np.save(p, pts.astype(complex)),
            "bool.npy": lambda p: np.save(p, pts > 0),
            "int.npy": lambda p: np.save(p, (pts * 5).astype(np.int8)),
            "str.npy": lambda p: np.save(p, pts.astype(str)),
            "shape2.npy": lambda p: np.save(p, pts[:, :2]),
            "shape3d.npy": lambda p: np.save(p, pts.reshape(2, 20, 3)),
            "empty.npy": lambda p: np.save(p, np.zeros((0, 3))),
            "nan.npy": lambda p: np.save(p, np.where(rng.random(pts.shape) < 0.1, np.nan, pts)),
            "inf.npy": lambda p: np.save(p, np.where(rng.random(pts.shape) < 0.1, np.inf, pts)),
            "zeros.npy": lambda p: np.save(p, np.zeros((10, 3))),
            "f16.npy": lambda p: np.save(p, pts.astype(np.float16)),
            "huge.npy": lambda p: p.write_bytes(_npy_header((10**12, 3)) + b"\0" * 64),
            "big.npy": lambda p: p.write_bytes(_npy_header((3 * 10**8, 3)) + b"\0" * 64),
            "neg.npy": lambda p: p.write_bytes(_npy_header((-5, 3)) + b"\0" * 64),
            "text.npy": lambda p: p.write_text("1 2 3\n4 5 6\n"),
            "ragged.txt": lambda p: p.write_text("1 2 3\n4 5\n6 7 8 9 10\n"),
            "words.txt": lambda p: p.write_text("x y z\nnan inf -inf\n1e999 2 3\n"),
            "cols5.txt": lambda p: np.savetxt(p, rng.random((5, 5))),
            "cols2.txt": lambda p: np.savetxt(p, rng.random((5, 2))),
            "utf.txt": lambda p: p.write_bytes("é ü 漢字\n".encode() * 10),
            "latin1.txt": lambda p: p.write_bytes(bytes(range(128, 256)) * 4),
            "comma.csv": lambda p: p.write_text("1,2\n3,4,5\n,,,\n"),
            "onlycomment.txt": lambda p: p.write_text("# nothing\n# here\n"),
            "bigexp.txt": lambda p: p.write_text("1e308 1e308 1e308\n1e-320 0 0\n"),
            "zip.npz": lambda p: p.write_bytes(b"PK\x03\x04" + os.urandom(100)),
            "multi.npz": lambda p: np.savez(p, a=pts, b=pts),
            "nc.npy": lambda p: p.write_bytes(b"CDF\x01" + os.urandom(60)),
        }
        for name, make in special.items():
            path = folder / name
            make(path)
            out.append(path)
    elif reader == "cellwidth":
        out += _cellwidth_seeds(folder, rng)
    elif reader == "mpas_check":
        out += _mesh_seeds(folder)
    elif reader == "regions":
        (folder / "custom.pts").write_text(
            "Name: box\nType: custom\nPoint: 40.0, -100.0\n30.0, -110.0\n30.0, -90.0\n"
            "50.0, -90.0\n50.0, -110.0\n")
        (folder / "circle.pts").write_text("Name: c\nType: circle\nPoint: 10, 20\n"
                                           "radius: 500\n")
        (folder / "ellipse.pts").write_text(
            "Name: e\nType: ellipse\nPoint: 10, 20\nSemi-major-axis: 800000\n"
            "Semi-minor-axis: 300000\nOrientation-angle: 30\n")
        (folder / "channel.pts").write_text("Name: ch\nType: channel\nulat: 30\nllat: -20\n")
        gj = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties":
              {"name": "box"}, "geometry": {"type": "Polygon", "coordinates": [
                  [[-10, -10], [10, -10], [10, 10], [-10, 10], [-10, -10]],
                  [[-2, -2], [-2, 2], [2, 2], [2, -2], [-2, -2]]]}}]}
        (folder / "box.geojson").write_text(json.dumps(gj))
        multi = {"type": "MultiPolygon", "coordinates": [
            [[[170, 60], [-170, 60], [-170, 70], [170, 70], [170, 60]]],
            [[[0, 80], [120, 80], [-120, 80], [0, 80]]]]}
        (folder / "multi.geojson").write_text(json.dumps(multi))
        special = {
            "nan.geojson": '{"type": "Polygon", "coordinates": [[[NaN, 0], [1, 0], [1, 1], '
                           '[NaN, 0]]]}',
            "inf.geojson": '{"type": "Polygon", "coordinates": [[[1e999, 0], [1, 0], [1, 1],'
                           ' [0, 0]]]}',
            "strcoord.geojson": '{"type": "Polygon", "coordinates": [[["a", "b"], [1, 0], '
                                '[1, 1]]]}',
            "flat.geojson": '{"type": "Polygon", "coordinates": [1, 2, 3]}',
            "deep.geojson": '{"type": "Polygon", "coordinates": [[[[[1, 2]]]]]}',
            "null.geojson": '{"type": "Feature", "geometry": null}',
            "list.geojson": '[1, 2, 3]',
            "number.geojson": '42',
            "huge.geojson": '{"type": "Polygon", "coordinates": [[[0, 0], [1000, 0], '
                            '[0, 1000], [0, 0]]]}',
            "two.geojson": '{"type": "Polygon", "coordinates": [[[0, 0], [1, 1], [0, 0]]]}',
            "selfx.geojson": '{"type": "Polygon", "coordinates": [[[0, 0], [10, 10], '
                             '[10, 0], [0, 10], [0, 0]]]}',
            "recursive.geojson": '{"type": "GeometryCollection", "geometries": ' * 200
                                 + '{}' + '}' * 200,
            "nopoint.pts": "Type: circle\nradius: 10\n",
            "badtype.pts": "Type: hexagon\n",
            "badnum.pts": "Type: circle\nPoint: a, b\nradius: x\n",
            "nanpts.pts": "Type: custom\nPoint: nan, nan\nnan, 0\n1, inf\n2, 2\n",
            "lat999.pts": "Type: custom\n999, 0\n0, 999\n-999, -999\n",
            "negradius.pts": "Type: circle\nPoint: 0, 0\nradius: -5\n",
            "channelbad.pts": "Type: channel\nulat: -30\nllat: 30\n",
            "ellipse0.pts": "Type: ellipse\nPoint: 0, 0\nSemi-major-axis: 0\n"
                            "Semi-minor-axis: 0\n",
            "binary.pts": None,
            "empty.pts": "",
        }
        for name, text in special.items():
            path = folder / name
            if text is None:
                path.write_bytes(os.urandom(300))
            else:
                path.write_text(text)
        out += sorted(folder.iterdir())
    elif reader == "surface_mesh":
        out += _surface_mesh_seeds(folder)
    elif reader == "checkpoint":
        out += _checkpoint_seeds(folder)
    elif reader == "trimesh":
        out += _trimesh_seeds(folder)
    else:
        raise ValueError(reader)
    return out


def _npy_header(shape) -> bytes:
    header = repr({"descr": "<f8", "fortran_order": False, "shape": tuple(shape)}).encode()
    pad = 64 - (10 + len(header) + 1) % 64
    header = header + b" " * pad + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header


def _cellwidth_seeds(folder: Path, rng) -> list[Path]:
    import netCDF4

    out = []

    def write(name, fmt="NETCDF3_64BIT_OFFSET", nlon=24, nlat=12, var="cellWidth",
              dtype="f8", dims=("lat", "lon"), units="km", values=None, drop=(),
              lon2d=False):
        p = folder / name
        with netCDF4.Dataset(p, "w", format=fmt) as ds:
            ds.createDimension("lon", nlon)
            ds.createDimension("lat", nlat)
            if "lon" not in drop:
                v = ds.createVariable("lon", "f8", ("lat", "lon") if lon2d else ("lon",))
                v[:] = (np.linspace(-180, 180, nlon, endpoint=False)[None, :] * np.ones((nlat, 1))
                        if lon2d else np.linspace(-180, 180, nlon, endpoint=False))
            if "lat" not in drop:
                ds.createVariable("lat", "f8", ("lat",))[:] = np.linspace(-90, 90, nlat)
            if var not in drop:
                w = ds.createVariable(var, dtype, dims)
                if units is not None:
                    w.units = units
                shape = tuple(nlat if d == "lat" else nlon for d in dims)
                w[:] = (values if values is not None else
                        30 + 100 * rng.random(shape)).astype(dtype) if dtype != "S1" else \
                    np.full(shape, b"x")
        out.append(p)

    write("cw.nc")
    write("cw4.nc", fmt="NETCDF4")
    write("cw_lonlat.nc", dims=("lon", "lat"))
    write("cw_m.nc", units="m", values=30000 + 1000 * rng.random((12, 24)))
    write("cw_int.nc", dtype="i4")
    write("cw_char.nc", dtype="S1")
    write("cw_f4.nc", dtype="f4")
    write("cw_units.nc", units="furlongs")
    write("cw_nounits.nc", units=None)
    write("cw_nan.nc", values=np.where(rng.random((12, 24)) < 0.2, np.nan, 50.0))
    write("cw_neg.nc", values=-np.ones((12, 24)))
    write("cw_zero.nc", values=np.zeros((12, 24)))
    write("cw_inf.nc", values=np.full((12, 24), np.inf))
    write("cw_nolon.nc", drop=("lon",))
    write("cw_novar.nc", drop=("cellWidth",))
    write("cw_1d.nc", dims=("lon",))
    write("cw_lon2d.nc", lon2d=True)
    write("cw_one.nc", nlon=1, nlat=1)
    write("cw_cdf5.nc", fmt="NETCDF3_64BIT_DATA")
    # absurd dimensions in the header (the data are not there)
    for src, name, dim, n in (("cw.nc", "cw_huge_lon.nc", "lon", 2**31 - 1),
                              ("cw_cdf5.nc", "cw_huge5.nc", "lon", 10**12),
                              ("cw_cdf5.nc", "cw_huge5_lat.nc", "lat", 10**12),
                              ("cw.nc", "cw_big_lon.nc", "lon", 10**8),
                              ("cw_cdf5.nc", "cw_big5.nc", "lat", 10**9)):
        data = patch_netcdf3_dim((folder / src).read_bytes(), dim, n)
        (folder / name).write_bytes(data)
        out.append(folder / name)
    return out


def patch_netcdf3_dim(data: bytes, name: str, length: int) -> bytes:
    """A classic (CDF-1/2/5) NetCDF header with dimension ``name`` set to ``length``."""
    cdf5 = data[3] == 5
    isz = 8 if cdf5 else 4
    fmt = ">q" if cdf5 else ">i"
    nb = name.encode()
    key = struct.pack(fmt, len(nb)) + nb
    i = data.find(key)
    if i < 0:
        raise ValueError(f"no dimension {name!r}")
    j = i + isz + len(nb)
    j += (-len(nb)) % 4  # names are padded to 4 bytes
    if not cdf5:
        length = min(length, 2**31 - 1)
    return data[:j] + struct.pack(fmt, length) + data[j + isz:]


_MESH_CACHE = {}


def _small_mesh():
    if "mesh" not in _MESH_CACHE:
        import sphcvt
        from sphcvt.grids import build_mesh

        pts = sphcvt.icosahedral(2)
        pts = pts + 1e-3 * np.random.default_rng(1).standard_normal(pts.shape)
        _MESH_CACHE["mesh"] = build_mesh(sphcvt.SphereVoronoi(pts, normalize=True))
    return _MESH_CACHE["mesh"]


def write_small_mpas(path: Path, **kw) -> Path:
    """The fuzzer's small valid MPAS mesh (a perturbed 162-cell icosahedral grid)."""
    from sphcvt.grids import write_mpas

    write_mpas(_small_mesh(), path, **kw)
    return path


def _mesh_seeds(folder: Path) -> list[Path]:
    import shutil

    import netCDF4

    from sphcvt.grids import write_mpas, write_scrip, write_ugrid

    mesh = _small_mesh()
    out = []
    write_mpas(mesh, folder / "m.nc")
    write_mpas(mesh, folder / "m4.nc", format="NETCDF4")
    write_scrip(mesh, folder / "scrip.nc")
    write_ugrid(mesh, folder / "ugrid.nc")
    out += [folder / n for n in ("m.nc", "m4.nc", "scrip.nc", "ugrid.nc")]
    out.append(_esmf_seed(mesh, folder / "esmf.nc"))
    ncar = Path(__file__).parent / "data" / "x1.2562.grid.nc"
    if ncar.exists():
        shutil.copy(ncar, folder / "ncar.nc")
        out.append(folder / "ncar.nc")
    # structural: each required variable missing, index variables as floats / out of range,
    # dimensions patched to absurd sizes
    from sphcvt.grids.mpas import REQUIRED

    src = netCDF4.Dataset(folder / "m.nc")
    try:
        for k, drop in enumerate(REQUIRED[::3]):
            p = folder / f"drop_{drop}.nc"
            _copy_nc(src, p, drop=drop)
            out.append(p)
        p = folder / "float_index.nc"
        _copy_nc(src, p, retype={"cellsOnEdge": "f8", "edgesOnCell": "f4"})
        out.append(p)
        p = folder / "bad_index.nc"
        _copy_nc(src, p, change={"cellsOnCell": lambda a: a * 1000 - 7,
                                 "nEdgesOnCell": lambda a: a + 50})
        out.append(p)
        p = folder / "neg_nedges.nc"
        _copy_nc(src, p, change={"nEdgesOnCell": lambda a: -a})
        out.append(p)
        p = folder / "nan_coords.nc"
        _copy_nc(src, p, change={"xCell": lambda a: a * np.nan, "dvEdge": lambda a: a * 0})
        out.append(p)
        p = folder / "wrong_shape.nc"
        _copy_nc(src, p, reshape="verticesOnEdge")
        out.append(p)
        p = folder / "char_var.nc"
        _copy_nc(src, p, retype={"areaCell": "S1"})
        out.append(p)
    finally:
        src.close()
    p = folder / "huge4_cells.nc"
    write_huge4(p)
    out.append(p)
    write_mpas(mesh, folder / "m5.nc", format="NETCDF3_64BIT_DATA")
    for src_name, name, dim, n in (("m.nc", "huge_cells.nc", "nCells", 2**31 - 1),
                                   ("m5.nc", "huge5_cells.nc", "nCells", 10**12),
                                   ("m5.nc", "huge5_edges.nc", "nEdges", 10**12),
                                   ("m.nc", "huge_maxedges.nc", "maxEdges", 2**31 - 1),
                                   ("m.nc", "big_cells.nc", "nCells", 10**8),
                                   ("m5.nc", "big5_cells.nc", "nCells", 3 * 10**8),
                                   ("m.nc", "zero_cells.nc", "nCells", 0)):
        data = patch_netcdf3_dim((folder / src_name).read_bytes(), dim, n)
        (folder / name).write_bytes(data)
        out.append(folder / name)
    return out


def _esmf_seed(mesh, path: Path) -> Path:
    """The small mesh as an ESMF unstructured file (1-based elementConn, as ESMF writes)."""
    import netCDF4

    f = mesh.fields
    with netCDF4.Dataset(path, "w", format="NETCDF3_64BIT_OFFSET") as ds:
        ds.createDimension("nodeCount", mesh.n_vertices)
        ds.createDimension("elementCount", mesh.n_cells)
        ds.createDimension("maxNodePElement", mesh.max_edges)
        ds.createDimension("coordDim", 2)
        v = ds.createVariable("nodeCoords", "f8", ("nodeCount", "coordDim"))
        v[:] = np.degrees(np.stack([f["lonVertex"], f["latVertex"]], axis=1))
        v.units = "degrees"
        c = ds.createVariable("elementConn", "i4", ("elementCount", "maxNodePElement"),
                              fill_value=-1)
        voc = f["verticesOnCell"]
        c[:] = np.where(voc >= 0, voc + 1, -1)
        c.start_index = 1
        ds.createVariable("numElementConn", "i4", ("elementCount",))[:] = f["nEdgesOnCell"]
        v = ds.createVariable("centerCoords", "f8", ("elementCount", "coordDim"))
        v[:] = np.degrees(np.stack([f["lonCell"], f["latCell"]], axis=1))
        v.units = "degrees"
        a = ds.createVariable("elementArea", "f8", ("elementCount",))
        a[:] = f["areaCell"] / mesh.radius**2
        a.units = "radians^2"
        ds.createVariable("elementMask", "i4", ("elementCount",))[:] = 1
    return path


def write_huge4(p: Path) -> None:
    """A NETCDF4 MPAS header that honestly claims 10^11 cells (HDF5 stores no unwritten
    chunks, so the file is small): reading it would allocate terabytes."""
    import netCDF4

    from sphcvt.grids.mpas import REQUIRED

    with netCDF4.Dataset(p, "w", format="NETCDF4") as ds:
        for d, n in (("nCells", 10**11), ("nEdges", 3 * 10**11), ("nVertices", 2 * 10**11),
                     ("maxEdges", 6), ("maxEdges2", 12), ("vertexDegree", 3),
                     ("TWO", 2)):
            ds.createDimension(d, n)
        ds.on_a_sphere = "YES"
        ds.sphere_radius = 1.0
        for name in REQUIRED:
            dims = {"Cell": ("nCells",), "Edge": ("nEdges",), "Vertex": ("nVertices",)}[
                next(k for k in ("Vertex", "Edge", "Cell") if name.endswith(k))]
            second = {"cellsOnCell": "maxEdges", "edgesOnCell": "maxEdges",
                      "verticesOnCell": "maxEdges", "cellsOnEdge": "TWO",
                      "verticesOnEdge": "TWO", "cellsOnVertex": "vertexDegree",
                      "edgesOnVertex": "vertexDegree"}.get(name)
            dims = dims + ((second,) if second else ())
            ds.createVariable(name, "i4" if name[0] in "nce" or name.startswith("vert")
                              else "f8", dims, chunksizes=tuple(
                                  min(1024, len(ds.dimensions[d])) for d in dims))


def _copy_nc(src, path, *, drop=None, retype=None, change=None, reshape=None):
    import netCDF4

    retype = retype or {}
    change = change or {}
    src.set_auto_mask(False)
    with netCDF4.Dataset(path, "w", format=src.data_model) as dst:
        for d, dim in src.dimensions.items():
            dst.createDimension(d, None if dim.isunlimited() else len(dim))
        if reshape:
            dst.createDimension("extra7", 7)
        for k in src.ncattrs():
            dst.setncattr(k, src.getncattr(k))
        for name, var in src.variables.items():
            if name == drop:
                continue
            dt = retype.get(name, var.dtype)
            dims = var.dimensions
            data = var[:]
            if name == reshape:
                dims = (dims[0], "extra7")
                data = np.zeros((data.shape[0], 7), data.dtype)
            v = dst.createVariable(name, dt, dims)
            if name in change:
                data = change[name](np.asarray(data))
            if dt == "S1":
                v[:] = np.full(v.shape, b"z")
            else:
                v[:] = np.asarray(data).astype(dt)


def _surface_mesh_seeds(folder: Path) -> list[Path]:
    import meshio

    k = 6
    x, y = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k))
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(k * k)], axis=1)
    idx = np.arange(k * k).reshape(k, k)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    tri = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    m = meshio.Mesh(pts, [("triangle", tri)])
    out = []
    for ext in (".obj", ".vtk", ".vtu", ".msh", ".off", ".ply", ".stl", ".xdmf"):
        p = folder / f"sq{ext}"
        try:
            if ext == ".msh":
                meshio.write(p, m, file_format="gmsh22", binary=False)
            elif ext == ".stl":
                meshio.write(p, m, binary=False)
            else:
                meshio.write(p, m)
        except Exception:
            continue
        out.append(p)
    np.savez(folder / "sq.npz", points=pts[:, :2], triangles=tri)
    np.savez(folder / "bad_idx.npz", points=pts[:, :2], triangles=tri + 1000)
    np.savez(folder / "neg_idx.npz", points=pts[:, :2], triangles=tri - 50)
    np.savez(folder / "float_tri.npz", points=pts[:, :2], triangles=tri + 0.5)
    np.savez(folder / "nan_pts.npz", points=pts[:, :2] * np.nan, triangles=tri)
    np.savez(folder / "no_tri.npz", points=pts[:, :2])
    np.savez(folder / "shape.npz", points=pts[:, :1], triangles=tri[:, :2])
    np.savez(folder / "degenerate.npz", points=np.zeros((36, 2)), triangles=tri)
    np.savez(folder / "empty.npz", points=np.zeros((0, 2)), triangles=np.zeros((0, 3), int))
    np.savez(folder / "obj.npz", points=np.array([None] * 6, dtype=object), triangles=tri)
    (folder / "huge.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999\n")
    (folder / "words.obj").write_text("v a b c\nf x y z\n")
    out += sorted(p for p in folder.glob("*.npz")) + [folder / "huge.obj", folder / "words.obj"]
    return out


def _trimesh_seeds(folder: Path) -> list[Path]:
    """Meshes for ``--surface mesh:FILE`` (TriangleMesh.read): the flat square's files and a
    closed surface (a subdivided octahedron on the unit sphere) in meshio's formats."""
    import meshio

    out = [p for p in _surface_mesh_seeds(folder) if p.suffix != ".npz"]
    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
    T = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5],
                  [3, 1, 5], [0, 3, 5]])
    for _ in range(2):  # midpoint subdivision, projected
        edges = {}
        V = list(V)
        newT = []
        for a, b, c in T:
            mids = []
            for i, j in ((a, b), (b, c), (c, a)):
                key = (min(i, j), max(i, j))
                if key not in edges:
                    m = (np.asarray(V[i]) + np.asarray(V[j])) / 2
                    V.append(m / np.linalg.norm(m))
                    edges[key] = len(V) - 1
                mids.append(edges[key])
            ab, bc, ca = mids
            newT += [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
        V, T = np.array(V), np.array(newT)
    m = meshio.Mesh(V, [("triangle", T)])
    for ext in (".obj", ".ply", ".stl", ".off", ".vtk"):
        p = folder / f"ball{ext}"
        try:
            meshio.write(p, m, binary=False) if ext == ".stl" else meshio.write(p, m)
        except Exception:
            continue
        out.append(p)
    # files meshio refuses, read by the fallback readers (TriangleMesh.read): quadrilateral
    # OFF, an OBJ whose normals are indexed apart, legacy VTK POLYDATA and XML .vtp
    cube_v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1),
              (0, 1, 1)]
    cube_q = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    (folder / "cubeq.off").write_text(
        "OFF\n8 6 0\n" + "".join(f"{x} {y} {z}\n" for x, y, z in cube_v)
        + "".join(f"4 {' '.join(map(str, q))}\n" for q in cube_q))
    (folder / "cubevn.obj").write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in cube_v) + "vn 0 0 1\n"
        + "".join("f " + " ".join(f"{i + 1}//1" for i in q) + "\n" for q in cube_q))
    out += [folder / "cubeq.off", folder / "cubevn.obj"]
    try:
        import pyvista as pv

        cube = pv.PolyData(np.array(cube_v, float), np.hstack([[4, *q] for q in cube_q]))
        for ext in (".vtk", ".vtp"):
            cube.save(folder / f"cubepoly{ext}", binary=False)
            out.append(folder / f"cubepoly{ext}")
    except ImportError:
        pass
    return out


#: the ``sphcvt ccvt`` run whose checkpoints the checkpoint reader resumes (method from the name)
CKPT_RUN = ["-n", "40", "--seed", "3", "--max-iter", "4", "--checkpoint-every", "1", "--quiet",
            "--no-progress"]
CKPT_METHODS = ("lloyd", "lbfgs", "multilevel")


def _checkpoint_seeds(folder: Path, methods=CKPT_METHODS) -> list[Path]:
    """Checkpoints of short ``sphcvt ccvt`` runs (one per method of ``methods``, which must
    include lbfgs) and structurally wrong variants of the lbfgs one."""
    import shutil

    out = []
    for m in methods:
        p = folder / f"ck_{m}.npz"
        rc = _cli(["ccvt", *CKPT_RUN, "--method", m, "--checkpoint", str(p)])
        if rc != "ok" or not p.exists():
            raise RuntimeError(f"could not make the {m} checkpoint: {rc}")
        out.append(p)
    # structural: an .npz without the header, a header that is not JSON / not a dict,
    # another version, arrays missing, arrays of the wrong shape
    base = folder / "ck_lbfgs.npz"
    with np.load(base) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(bytes(arrays["__meta__"]).decode())
    enc = lambda obj: np.frombuffer(json.dumps(obj).encode(), dtype=np.uint8)  # noqa: E731
    variants = {
        "ck_lbfgs_nometa.npz": {k: v for k, v in arrays.items() if k != "__meta__"},
        "ck_lbfgs_badjson.npz": {**arrays, "__meta__": np.frombuffer(b"{not json", np.uint8)},
        "ck_lbfgs_list.npz": {**arrays, "__meta__": enc([1, 2])},
        "ck_lbfgs_version.npz": {**arrays, "__meta__": enc({**meta, "version": 99})},
        "ck_lbfgs_nostate.npz": {**arrays, "__meta__": enc({k: v for k, v in meta.items()
                                                            if k != "state"})},
        "ck_lbfgs_badstate.npz": {**arrays, "__meta__": enc({**meta, "state": [1]})},
        "ck_lbfgs_empty.npz": {"__meta__": arrays["__meta__"]},
        "ck_lbfgs_shape.npz": {k: (v[:3] if v.ndim and k != "__meta__" else v)
                               for k, v in arrays.items()},
        "ck_lbfgs_nan.npz": {k: (v * np.nan if v.dtype.kind == "f" else v)
                             for k, v in arrays.items()},
        "ck_lbfgs_types.npz": {k: (v.astype(str) if k != "__meta__" else v)
                               for k, v in arrays.items()},
    }
    for name, arrs in variants.items():
        np.savez(folder / name, **arrs)
        out.append(folder / name)
    shutil.copy(base, folder / "ck_lbfgs_copy.npz")
    (folder / "ck_lbfgs_text.npz").write_text("points 1 2 3\n")
    out += [folder / "ck_lbfgs_copy.npz", folder / "ck_lbfgs_text.npz"]
    return out


# ================================================================================ mutations
def mutate(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """One random mutation of ``data``: ``(mutated, description)``."""
    n = len(data)
    kind = rng.choice(["flip", "flip", "truncate", "insert", "zero", "dup", "header"])
    b = bytearray(data)
    if n == 0:
        return bytes(rng.integers(0, 256, 16, dtype=np.uint8)), "random"
    if kind == "flip":
        k = int(rng.integers(1, 9))
        for i in rng.integers(0, n, k):
            b[i] ^= 1 << int(rng.integers(0, 8))
        return bytes(b), f"flip {k} bits"
    if kind == "truncate":
        cut = int(rng.integers(0, n))
        return bytes(b[:cut]), f"truncate at {cut}/{n}"
    if kind == "insert":
        i = int(rng.integers(0, n))
        junk = bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))
        return bytes(b[:i]) + junk + bytes(b[i:]), f"insert {len(junk)} at {i}"
    if kind == "zero":
        i = int(rng.integers(0, n))
        k = int(rng.integers(1, 256))
        b[i:i + k] = bytes(min(k, n - i))
        return bytes(b), f"zero {k} at {i}"
    if kind == "dup":
        i, j = sorted(int(x) for x in rng.integers(0, n, 2))
        return bytes(b[:j]) + bytes(b[i:j]) + bytes(b[j:]), f"duplicate [{i}:{j}]"
    # the header: the first 512 bytes get random bytes
    h = min(n, 512)
    for i in rng.integers(0, h, int(rng.integers(1, 6))):
        b[i] = int(rng.integers(0, 256))
    return bytes(b), "header bytes"


def fuzz_files(reader: str, folder: Path, count: int, seed: int = 0) -> list[dict]:
    """The seeds of ``reader`` plus mutations, ``count`` files in all; job dicts."""
    seeds = make_seeds(reader, folder / "seeds")
    jobs = [{"reader": reader, "path": str(p), "how": "seed"} for p in seeds]
    rng = np.random.default_rng(seed)
    mut = folder / "mutants"
    mut.mkdir(parents=True, exist_ok=True)
    i = 0
    while len(jobs) < count:
        src = seeds[int(rng.integers(len(seeds)))]
        data, how = mutate(src.read_bytes(), rng)
        p = mut / f"{i:05d}-{src.name}"
        p.write_bytes(data)
        jobs.append({"reader": reader, "path": str(p), "how": f"{src.name}: {how}"})
        i += 1
    return jobs[:max(count, len(seeds))]


# ================================================================================ reading
def _clear_types():
    from sphcvt.errors import SphcvtError

    return (SphcvtError, FileNotFoundError)


def read_one(reader: str, path: str) -> str:
    """Read ``path`` with ``reader`` in this process; the outcome label."""
    import warnings

    clear = _clear_types()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if reader == "crash":  # the runner's own test: the interpreter dies
                os.kill(os.getpid(), signal.SIGSEGV)
            if reader == "points":
                return _cli(["voronoi", path, "--normalize", "--json"])
            if reader == "cellwidth":
                from sphcvt.grids import from_netcdf

                cw = from_netcdf(path)
                v = cw(np.array([0.0, 10.0]), np.array([0.0, 45.0]))
                if not np.isfinite(v).all() or (np.asarray(v) <= 0).any():
                    return "failure:bad widths accepted"
                return "ok"
            if reader == "mpas_check":  # the command (check_mesh behind it)
                return _cli(["check", path, "--json"])
            if reader == "regions":
                from sphcvt.grids.regions import read_region

                reg = read_region(path)
                u = _unit(np.random.default_rng(0).standard_normal((50, 3)))
                inside = np.asarray(reg.contains(u))
                if inside.shape != (50,):
                    return "failure:contains shape"
                return "ok"
            if reader == "checkpoint":  # resume from it
                name = Path(path).name
                method = next(m for m in CKPT_METHODS if f"ck_{m}" in name)
                return _cli(["ccvt", *CKPT_RUN, "--method", method, "--max-iter", "6",
                             "--checkpoint", path, "--resume"])
            if reader == "trimesh":  # read, then a CCVT's first iterations on it
                return _cli(["ccvt", "--surface", f"mesh:{path}", "-n", "12", "--seed", "1",
                             "--max-iter", "2", "--quiet", "--no-progress"])
            if reader == "surface_mesh":
                from sphcvt.geodesic.meshing import load_mesh

                load_mesh(path)
                return "ok"
    except clear:
        return "refused"
    except MemoryError:
        return "failure:MemoryError (allocated what the header claimed)"
    except RecursionError:
        return "failure:RecursionError"
    except Exception as exc:  # noqa: BLE001 - that is the point
        return f"failure:{type(exc).__name__}: {str(exc)[:200]}"
    raise ValueError(reader)


def _cli(argv: list[str]) -> str:
    """``sphcvt ARGV`` in this process: exit 0/1/3 ok, 2 with one error line refused."""
    from sphcvt.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse
            rc = exc.code
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    errors = [ln for ln in lines if ": error: " in ln]
    if rc in (0, 1, 3):  # 1: `check` found faults; 3: `ccvt` did not converge (results kept)
        return "ok"
    if rc == 2 and len(errors) == 1 and errors[0].startswith(f"sphcvt {argv[0]}: error: "):
        return "refused"
    return f"failure:exit {rc}: {err.getvalue()[-300:]}"


# ================================================================================ the runner
def run_jobs(jobs: list[dict], *, workdir: Path, timeout: float = FILE_SECONDS) -> list[dict]:
    """Read every job in worker processes; a crash or hang ends that job as a failure and the
    run goes on.  Returns the jobs with ``outcome``."""
    done: dict[int, str] = {}
    todo = list(range(len(jobs)))
    env = dict(os.environ)
    here = str(Path(__file__).parent)
    env["PYTHONPATH"] = os.pathsep.join([here] + [p for p in env.get("PYTHONPATH", "").split(
        os.pathsep) if p])
    while todo:
        jf = workdir / "jobs.json"
        rf = workdir / "results.jsonl"
        jf.write_text(json.dumps([dict(jobs[i], index=i) for i in todo]))
        rf.write_text("")
        with open(workdir / "worker.err", "wb") as err:  # a file: a pipe could fill up
            proc = _watch(subprocess.Popen(
                [sys.executable, "-m", "_fuzz", "worker", str(jf), str(rf), str(timeout)],
                env=env, cwd=workdir, stdout=subprocess.DEVNULL, stderr=err), rf,
                2 * timeout + 30, workdir / "worker.err")
        started = None
        for line in rf.read_text().splitlines():
            rec = json.loads(line)
            if "outcome" in rec:
                done[rec["index"]] = rec["outcome"]
                started = None
            else:
                started = rec["index"]
        if started is not None:  # the worker died on this one (or hung and was killed)
            sig = -proc.returncode if proc.returncode < 0 else proc.returncode
            what = "hang in compiled code" if proc.stderr == b"(killed: hang)" else "crash"
            done[started] = f"failure:{what} (worker exit {proc.returncode}, signal {sig})"
        elif proc.returncode != 0 and len(done) < len(jobs):
            raise RuntimeError(f"fuzz worker failed: {proc.stderr.decode()[-2000:]}")
        todo = [i for i in todo if i not in done]
    return [dict(j, outcome=done[i]) for i, j in enumerate(jobs)]


class _Done:
    def __init__(self, returncode, stderr):
        self.returncode, self.stderr = returncode, stderr


def _watch(proc, results: Path, limit: float, errfile: Path) -> _Done:
    """Wait for the worker; kill it when its results file has not grown for ``limit``
    seconds (a hang in compiled code, which the worker's own alarm cannot interrupt)."""
    import time

    last, size = time.monotonic(), -1
    while proc.poll() is None:
        time.sleep(0.5)
        now_size = results.stat().st_size if results.exists() else 0
        if now_size != size:
            last, size = time.monotonic(), now_size
        elif time.monotonic() - last > limit:
            proc.kill()
            proc.wait()
            return _Done(-signal.SIGKILL, b"(killed: hang)")
    return _Done(proc.returncode, errfile.read_bytes())


def _worker(jobs_file: str, results_file: str, timeout: str) -> None:
    resource.setrlimit(resource.RLIMIT_AS, (WORKER_MEMORY, WORKER_MEMORY))
    jobs = json.loads(Path(jobs_file).read_text())
    seconds = float(timeout)

    class Hang(Exception):
        pass

    def alarm(signum, frame):
        raise Hang()

    signal.signal(signal.SIGALRM, alarm)
    with open(results_file, "a") as fh:
        for job in jobs:
            fh.write(json.dumps({"index": job["index"]}) + "\n")
            fh.flush()
            signal.alarm(int(seconds))
            try:
                outcome = read_one(job["reader"], job["path"])
            except Hang:
                outcome = f"failure:hang (> {seconds:g} s)"
            finally:
                signal.alarm(0)
            fh.write(json.dumps({"index": job["index"], "outcome": outcome}) + "\n")
            fh.flush()


def fuzz(reader: str, count: int, *, seed: int = 0, workdir: Path | None = None) -> list[dict]:
    """Make ``count`` files for ``reader`` and read them all; the jobs with outcomes."""
    with contextlib.ExitStack() as stack:
        if workdir is None:
            workdir = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        workdir = Path(workdir)
        jobs = fuzz_files(reader, workdir / reader, count, seed)
        return run_jobs(jobs, workdir=workdir)


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "worker":
        _worker(*sys.argv[2:5])
