"""Regional (limited-area) meshes: the bdyMask layers checked against MPAS-Limited-Area's rules,
every region kind (convex or not, over a pole, across the dateline), errors, the CLI, and a
regional SCVT generated directly."""

import json
import os

import numpy as np
import pytest

from sphcvt.cli import main
from sphcvt.grids import write_mpas
from sphcvt.grids.check import check_mesh
from sphcvt.grids.mpas import read_mpas
from sphcvt.grids.region import regional_mesh, regional_scvt
from sphcvt.grids.regions import (Circle, Ellipse, LatitudeBand, LonLatPolygons,
                                  SphericalPolygon, read_geojson, read_pts, select_cells)
from sphcvt.errors import InputError

from _grids_helpers import small_mesh

pytest.importorskip("netCDF4")
X1 = os.path.join(os.path.dirname(__file__), "data", "x1.2562.grid.nc")


@pytest.fixture(scope="module")
def x1():
    return read_mpas(X1)


def _mpas_la_reference(mesh, inside, centre, layers=7):
    """MPAS-Limited-Area's marking, re-stated from its rules: inside cells 1, then for
    layer = 1..8 a depth-first walk from an inside cell through the cells marked 1..layer-1
    marks their unmarked neighbours ``layer``; masks are then shifted down by one (inside 0,
    rows 1..7), cells left unmarked are dropped; an edge/vertex takes the least mask of its
    kept cells."""
    f = mesh.fields
    n = mesh.n_cells
    coc, ne_c = f["cellsOnCell"], f["nEdgesOnCell"]
    mask = np.where(inside, 1, 0)
    # the walk starts at the cell nearest to the inside point (an interior cell; pass 1 then
    # marks nothing new, as upstream when the point is well inside)
    used = np.arange(coc.shape[1])[None, :] < ne_c[:, None]
    deep = inside & np.where(used, inside[np.where(coc >= 0, coc, 0)], True).all(axis=1)
    X = mesh.cell_xyz
    start = int(np.flatnonzero(deep)[np.argmax((X[deep] / np.linalg.norm(X[deep], axis=1)[:, None])
                                               @ centre)])
    for layer in range(1, layers + 2):
        stack = [start]
        seen = np.zeros(n, dtype=bool)
        seen[start] = True
        while stack:
            c = stack.pop()
            for j in range(ne_c[c]):
                d = coc[c, j]
                if d < 0:
                    continue
                if 1 <= mask[d] < layer and not seen[d]:
                    seen[d] = True
                    stack.append(d)
                elif mask[d] == 0:
                    mask[d] = layer
    kept = mask > 0
    cell = np.where(kept, mask - 1, -1)

    def least(idx):
        vals = np.where(idx >= 0, cell[np.where(idx >= 0, idx, 0)], -1)
        vals = np.where(vals >= 0, vals, 99)
        out = vals.min(axis=1)
        return np.where(out == 99, -1, out)

    return cell, least(f["cellsOnEdge"]), least(f["cellsOnVertex"])


@pytest.mark.parametrize("region", [Circle(40.0, -105.0, 1500.0),
                                    Ellipse(38.0, 138.0, 2500.0, 1200.0, 45.0)])
def test_layers_match_mpas_limited_area_rules(x1, region):
    sub, info = regional_mesh(x1, region, layers=7)
    maps = info["maps"]
    inside = select_cells(x1, region)
    # MPAS-Limited-Area's inside set is one flood-filled piece: compare on such regions
    from scipy.sparse.csgraph import connected_components
    from sphcvt.grids.subset import cell_adjacency

    ii = np.flatnonzero(inside)
    assert connected_components(cell_adjacency(x1)[ii][:, ii], directed=False)[0] == 1
    ref_c, ref_e, ref_v = _mpas_la_reference(x1, inside, region.centre)
    np.testing.assert_array_equal(np.flatnonzero(ref_c >= 0), maps["cells"])
    np.testing.assert_array_equal(sub["bdyMaskCell"], ref_c[maps["cells"]])
    np.testing.assert_array_equal(np.flatnonzero(ref_e >= 0), maps["edges"])
    np.testing.assert_array_equal(sub["bdyMaskEdge"], ref_e[maps["edges"]])
    np.testing.assert_array_equal(np.flatnonzero(ref_v >= 0), maps["vertices"])
    np.testing.assert_array_equal(sub["bdyMaskVertex"], ref_v[maps["vertices"]])
    counts = np.bincount(sub["bdyMaskCell"])
    assert len(counts) == 8 and (counts > 0).all()
    rep = check_mesh(sub)
    assert rep["ok"], rep["errors"]


def test_layer_k_cells_touch_layer_k_minus_1_only(x1):
    sub, _ = regional_mesh(x1, Circle(-30.0, 20.0, 2000.0), layers=5)
    f = sub.fields
    b = f["bdyMaskCell"]
    coc = f["cellsOnCell"]
    used = np.arange(coc.shape[1])[None, :] < f["nEdgesOnCell"][:, None]
    nb = np.where(used & (coc >= 0), b[np.where(coc >= 0, coc, 0)], 99)
    has = used & (coc >= 0)
    lowest = np.where(has, nb, 99).min(axis=1)
    assert (lowest[b > 0] == b[b > 0] - 1).all()
    highest = np.where(has, nb, -1).max(axis=1)
    assert (highest <= b + 1).all()
    # cells missing a neighbour are all in the outermost row
    missing = (used & (coc < 0)).any(axis=1)
    assert missing.any() and (b[missing] == 5).all()
    assert (f["boundaryCell"] == missing).all()


def test_reindexed_connectivity_maps_back(x1):
    sub, info = regional_mesh(x1, Circle(10.0, 80.0, 2500.0))
    m = info["maps"]
    f, g = sub.fields, x1.fields
    np.testing.assert_array_equal(f["xCell"], g["xCell"][m["cells"]])
    np.testing.assert_array_equal(sub.vertex_xyz, x1.vertex_xyz[m["vertices"]])
    np.testing.assert_array_equal(f["indexToCellID"], np.arange(sub.n_cells))
    # every (cell, vertex) and (cell, edge) pair of the region is one of the global mesh
    gcov = g["cellsOnVertex"]
    for c in range(0, sub.n_cells, 7):
        k = f["nEdgesOnCell"][c]
        gc = m["cells"][c]
        for v in m["vertices"][f["verticesOnCell"][c, :k]]:
            assert gc in gcov[v]
        for e in m["edges"][f["edgesOnCell"][c, :k]]:
            assert gc in g["cellsOnEdge"][e]
        across = f["cellsOnCell"][c, :k]
        assert set(m["cells"][across[across >= 0]]) <= set(g["cellsOnCell"][gc])


def _brute(mesh, region):
    X = mesh.cell_xyz
    return region.contains(X / np.linalg.norm(X, axis=1)[:, None])


@pytest.mark.parametrize("region", [
    # over the north pole (a 5-sided cap), across the dateline, and a non-convex "C"
    SphericalPolygon([65, 65, 65, 65, 65], [0, 72, 144, 216, 288], name="arctic"),
    SphericalPolygon([-15, -15, 15, 15], [165, -165, -165, 165], name="dateline"),
    SphericalPolygon([0, 0, 10, 10, 30, 30, 40, 40], [0, 40, 40, 10, 10, 40, 40, 0],
                     inside=(20, 5), name="C"),
])
def test_polygon_selection_equals_brute_force(region):
    m = small_mesh(4)
    fast = select_cells(m, region)
    np.testing.assert_array_equal(fast, _brute(m, region))
    assert 0 < fast.sum() < m.n_cells


def test_polar_and_dateline_regions_are_where_they_should_be():
    m = small_mesh(4)
    lat = np.degrees(m["latCell"])
    lon = (np.degrees(m["lonCell"]) + 180) % 360 - 180
    cap = select_cells(m, SphericalPolygon([65] * 5, [0, 72, 144, 216, 288]))
    assert cap[np.argmax(lat)] and (lat[cap] > 60).all()
    band = select_cells(m, SphericalPolygon([-15, -15, 15, 15], [165, -165, -165, 165]))
    assert (np.abs(lon[band]) > 160).all() and (np.abs(lat[band]) < 16).all()


def test_pts_files(tmp_path):
    p = tmp_path / "conus.custom.pts"
    p.write_text("Name: conus\nType: custom\nPoint: 40.0, -100.0\n50.0, -129.0\n50.0, -65.0\n"
                 "20.0, -65.0\n20.0, -129.0\n")
    r = read_pts(p)
    assert isinstance(r, SphericalPolygon) and r.name == "conus"
    # listed clockwise on the map, but the Point says which side is inside
    m = small_mesh(4)
    sel = select_cells(m, r)
    lat = np.degrees(m["latCell"])
    assert 0 < sel.sum() < 200 and (lat[sel] > 15).all() and (lat[sel] < 55).all()
    q = tmp_path / "japan.ellipse.pts"
    q.write_text("Name: japan\nType: ellipse\nPoint: 38.0, 138.0\nSemi-major-axis: 1580000\n"
                 "Semi-minor-axis: 1000000\nOrientation-angle: 45\n")
    e = read_pts(q)
    assert isinstance(e, Ellipse) and e.a == pytest.approx(1580.0) and e.theta == 45.0
    c = tmp_path / "india.circle.pts"
    c.write_text("Name: india\nType: circle\nPoint: 21, 79\nRadius: 2000\n")
    assert read_pts(c).radius_km == 2000.0
    ch = tmp_path / "tropics.channel.pts"
    ch.write_text("Name: tropics\nType: channel\nulat: 20\nllat: -20\n")
    assert isinstance(read_pts(ch), LatitudeBand)
    bad = tmp_path / "bad.pts"
    bad.write_text("Name: x\nType: blob\n")
    with pytest.raises(InputError, match="Type"):
        read_pts(bad)


def test_ellipse_orientation():
    # major axis along north-east: points 1200 km NE are in, 1200 km NW are out
    e = Ellipse(0.0, 0.0, 1500.0, 500.0, 45.0)
    d = 1200.0 / 6371.229
    ne = np.array([np.cos(d), np.sin(d) * np.sin(np.pi / 4), np.sin(d) * np.cos(np.pi / 4)])
    nw = ne * [1, -1, 1]
    assert e.contains(ne[None])[0] and not e.contains(nw[None])[0]


def _geojson(tmp_path, coords, name="r.geojson"):
    p = tmp_path / name
    p.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "test region"},
         "geometry": {"type": "Polygon", "coordinates": coords}}]}))
    return p


def test_geojson_dateline_pole_and_holes(tmp_path):
    m = small_mesh(4)
    lat = np.degrees(m["latCell"])
    lon = (np.degrees(m["lonCell"]) + 180) % 360 - 180
    # across the dateline written with a jump from 170 to -170
    r = read_geojson(_geojson(tmp_path, [[[170, -20], [-170, -20], [-170, 20], [170, 20],
                                          [170, -20]]]))
    sel = select_cells(m, r)
    np.testing.assert_array_equal(sel, (np.abs(lon) >= 170) & (np.abs(lat) <= 20)
                                  | (sel & False))
    assert r.name == "test_region"
    # a ring around the north pole, eastward: the polar cap
    ring = [[lo, 70.0] for lo in range(-180, 180, 30)] + [[-180, 70.0]]
    cap = select_cells(m, read_geojson(_geojson(tmp_path, [ring], "cap.geojson")))
    np.testing.assert_array_equal(cap, lat >= 70.0)
    # a hole
    box = [[-40, -40], [40, -40], [40, 40], [-40, 40], [-40, -40]]
    hole = [[-10, -10], [-10, 10], [10, 10], [10, -10], [-10, -10]]
    h = select_cells(m, read_geojson(_geojson(tmp_path, [box, hole], "hole.geojson")))
    inb = (np.abs(lon) <= 40) & (np.abs(lat) <= 40)
    inh = (np.abs(lon) < 10) & (np.abs(lat) < 10)
    assert (h == (inb & ~inh)).mean() > 0.99 and not (h & inh).any()


def test_self_intersecting_polygons_are_refused(tmp_path):
    with pytest.raises(InputError, match="intersects itself"):
        SphericalPolygon([0, 10, 0, 10], [0, 10, 10, 0])
    bow = [[0, 0], [10, 10], [10, 0], [0, 10], [0, 0]]
    with pytest.raises(InputError, match="intersects itself"):
        read_geojson(_geojson(tmp_path, [bow]))


def test_regions_keeping_all_or_no_cells_are_refused(x1):
    with pytest.raises(InputError, match="no cell"):
        regional_mesh(x1, Circle(0.0, 0.0, 10.0))
    with pytest.raises(InputError, match="every cell"):
        regional_mesh(x1, LatitudeBand(-89.0, 89.0))
    with pytest.raises(InputError, match="layers"):
        regional_mesh(x1, Circle(0.0, 0.0, 3000.0), layers=8)


def test_cli_region(tmp_path, capsys):
    out = tmp_path / "colorado.grid.nc"
    assert main(["region", X1, "--circle", "40,-105,1500", "--out", str(out),
                 "--partitions", "2,3", "--quiet"]) == 0
    assert out.exists() and (tmp_path / "colorado.graph.info").exists()
    assert (tmp_path / "colorado.graph.info.part.3").exists()
    back = read_mpas(out)
    assert back.radius == pytest.approx(1.0)  # NCAR's unit sphere kept
    assert set(np.unique(back["bdyMaskCell"])) == set(range(8))
    assert main(["check", str(out)]) == 0
    capsys.readouterr()
    # errors: exit 2 naming the flag
    assert main(["region", X1, "--circle", "40,-105"]) == 2
    assert "--circle" in capsys.readouterr().err
    assert main(["region", X1, "--circle", "40,-105,1500", "--layers", "9"]) == 2
    assert "--layers" in capsys.readouterr().err
    pts = tmp_path / "bow.pts"
    pts.write_text("Name: bow\nType: custom\nPoint: 5, 5\n0, 0\n10, 10\n0, 10\n10, 0\n")
    assert main(["region", X1, "--polygon", str(pts)]) == 2
    assert "--polygon" in capsys.readouterr().err
    assert main(["region", str(tmp_path / "nope.nc"), "--circle", "0,0,100"]) == 2
    assert main(["region", "--circle", "0,0,100"]) == 2  # neither GRID nor --scvt
    assert "--scvt" in capsys.readouterr().err
    lam = tmp_path / "lam.grid.nc"
    capsys.readouterr()
    # stopped by --max-evals before r_rms 1e-4: written, and said (exit 3, as sphcvt grid;
    # it had been exit 0 in silence)
    assert main(["region", "--scvt", "500,1500", "--circle", "45,10,1500", "--cells", "500",
                 "--max-evals", "4", "--out", str(lam), "--quiet"]) == 3
    assert "not converged" in capsys.readouterr().err
    assert main(["check", str(lam)]) == 0
    raw = tmp_path / "raw.grid.nc"   # the optimizer's generators as they are
    assert main(["region", "--scvt", "500,1500", "--circle", "45,10,1500", "--cells", "500",
                 "--max-evals", "4", "--out", str(raw), "--quiet", "--no-relax"]) == 3
    assert main(["check", str(raw)]) == 0
    done = tmp_path / "done.grid.nc"   # the default budget converges: exit 0
    assert main(["region", "--scvt", "500,1500", "--circle", "45,10,1500", "--cells", "500",
                 "--out", str(done), "--quiet"]) == 0


def test_regional_scvt_generated_directly():
    from sphcvt.optimize import StopRule

    region = Circle(45.0, 10.0, 1500.0)
    sub, info, grid = regional_scvt(region, 400.0, 1600.0, n_cells=600,
                                    stop=StopRule(tol=0.0, max_evals=6))
    from sphcvt.grids.resolution import achieved_width_km

    assert check_mesh(sub)["ok"]
    b = sub["bdyMaskCell"]
    width = sub["gridSpacing"] / 1000.0
    far = grid.points @ region.centre / grid.radius < np.cos(6000.0 / 6371.229)
    coarse = np.median(achieved_width_km(grid.diagram)[far])
    assert np.median(width[b == 0]) < 0.5 * coarse
    assert info["inside_cells"] > 20 and set(np.unique(b)) == set(range(8))


def test_a_southern_or_western_first_coordinate_is_a_value_not_an_option(tmp_path):
    # argparse takes "-33.9,151.2,2000" for an option ("expected one argument"); every sphcvt
    # parser takes a word starting with -<digit> or -.<digit> for a value, abbreviated flags
    # (--ref, --circ) included
    from sphcvt.cli import build_parser

    path = tmp_path / "m.nc"
    write_mpas(small_mesh(3), path)
    for spec in (["--circle", "-33.9,151.2,3000"], ["--ellipse", "-33.9,-151.2,3000,2000"],
                 ["--circ", "-33.9,151.2,3000"], ["--ell", "-.5,-151.2,3000,2000"]):
        out = tmp_path / "r.nc"
        assert main(["region", str(path), *spec, "--out", str(out)]) == 0
        assert read_mpas(out).n_cells > 0
        out.unlink()
    parser = build_parser()
    for flag in ("--refine", "--ref"):
        args = parser.parse_args(["grid", flag, "-33.9,151.2,1000,50,200"])
        assert args.refine == "-33.9,151.2,1000,50,200"
    # a flag that takes no value still refuses a stray negative number
    with pytest.raises(SystemExit) as e:
        parser.parse_args(["grid", "--resolution", "480km", "--force", "-5"])
    assert e.value.code == 2
    # an option's value can still be another option's name only where argparse allows it
    with pytest.raises(SystemExit):
        parser.parse_args(["grid", "--refine", "--force"])


def test_a_geojson_with_a_bom_and_a_slash_in_its_name(tmp_path, monkeypatch):
    # geojson.io / Excel-style files with a byte-order mark are read; a region name with a
    # path separator gives a file name in the working folder, not a new folder
    gj = {"type": "Feature", "properties": {"name": "My Region/US"},
          "geometry": {"type": "Polygon", "coordinates": [[[-110, 30], [-90, 30], [-90, 45],
                                                           [-110, 45], [-110, 30]]]}}
    path = tmp_path / "r.geojson"
    path.write_text(json.dumps(gj), encoding="utf-8-sig")
    mesh = tmp_path / "m.nc"
    write_mpas(small_mesh(3), mesh)
    monkeypatch.chdir(tmp_path)
    assert main(["region", str(mesh), "--polygon", str(path)]) == 0
    written = sorted(p.name for p in tmp_path.glob("*.grid.nc"))
    assert len(written) == 1 and "/" not in written[0] and written[0].startswith("My_Region")
    assert not (tmp_path / "My Region").exists()


def test_a_region_holding_most_of_the_mesh_is_warned_about(tmp_path, capsys):
    # the band |lat| < 60 minus a thin gap at the antimeridian: 85 % of the sphere
    south = [[lon, -60] for lon in range(-175, 176, 5)]
    north = [[lon, 60] for lon in range(175, -176, -5)]
    gj = {"type": "Polygon", "coordinates": [south + north + [south[0]]]}
    path = tmp_path / "big.geojson"
    path.write_text(json.dumps(gj))
    mesh = tmp_path / "m.nc"
    write_mpas(small_mesh(3), mesh)
    assert main(["region", str(mesh), "--polygon", str(path), "--layers", "1",
                 "--out", str(tmp_path / "r.nc")]) == 0
    assert "more than half the mesh" in capsys.readouterr().err


def test_geojson_rings_along_the_antimeridian_and_pts_units(tmp_path):
    # the audit of stop 32: a ring whose side runs from -180 to 180 (Natural Earth's
    # Antarctica, a polar-cap box) was unwrapped as a dateline crossing and selected the rest
    # of the globe; .pts lengths with explicit units ("1580 km", "385500m") were read in the
    # wrong unit; a byte-order mark hid the first key
    import json

    from sphcvt.density import lonlat_to_xyz
    from sphcvt.grids.regions import read_geojson, read_pts

    lon = np.linspace(-180, 180, 73)
    lat = -70 + 3 * np.sin(np.radians(3 * lon))
    ring = [[float(a), float(b)] for a, b in zip(lon, lat)] + [[180.0, -90.0], [-180.0, -90.0],
                                                              [-180.0, float(lat[0])]]
    (tmp_path / "ant.geojson").write_text(json.dumps({"type": "Polygon",
                                                      "coordinates": [ring]}))
    (tmp_path / "cap.geojson").write_text(json.dumps({"type": "Polygon", "coordinates": [[
        [-180, -90], [180, -90], [180, -60], [-180, -60], [-180, -90]]]}))
    p = lonlat_to_xyz(np.array([0.0, 100.0, 0.0, -150.0]), np.array([-85.0, -75.0, 0.0, 60.0]))
    np.testing.assert_array_equal(read_geojson(tmp_path / "ant.geojson").contains(p),
                                  [True, True, False, False])
    np.testing.assert_array_equal(read_geojson(tmp_path / "cap.geojson").contains(p),
                                  [True, True, False, False])
    # a ring crossing the dateline (170 -> -170) is still unwrapped
    (tmp_path / "dl.geojson").write_text(json.dumps({"type": "Polygon", "coordinates": [[
        [170, -10], [-170, -10], [-170, 10], [170, 10], [170, -10]]]}))
    q = lonlat_to_xyz(np.array([180.0, 0.0]), np.array([0.0, 0.0]))
    np.testing.assert_array_equal(read_geojson(tmp_path / "dl.geojson").contains(q),
                                  [True, False])
    e = tmp_path / "japan.ellipse.pts"
    e.write_text("Name: japan\nType: ellipse\nPoint: 38.0, 138.0\nSemi-major-axis: 1580 km\n"
                 "Semi-minor-axis: 1000000\nOrientation-angle: 45\n")
    d = read_pts(e).describe()
    assert d["semi_major_km"] == 1580.0 and d["semi_minor_km"] == 1000.0
    c = tmp_path / "c.circle.pts"
    c.write_text("\ufeffName: colorado\nType: circle\nPoint: 38.9, -105.7\nRadius: 385500m\n",
                 encoding="utf-8")
    d = read_pts(c).describe()
    assert d["radius_km"] == 385.5 and d["name"] == "colorado"
    c.write_text("Type: circle\nPoint: 38.9, -105.7\nRadius: 385.5 km\n")
    assert read_pts(c).describe()["radius_km"] == 385.5
