"""The restricted Voronoi diagram engine, checked by invariants."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay, cKDTree

import sphcvt
from sphcvt import Polygon, Sphere, TriangleMesh
from sphcvt.tessellation.rvd import RVDEvaluator, restricted_voronoi

from conftest import random_sphere


def planar_mesh(poly: Polygon, n_inner: int = 200, seed: int = 0) -> TriangleMesh:
    pts = np.vstack([poly.vertices, poly.uniform(n_inner, np.random.default_rng(seed))])
    return TriangleMesh(np.column_stack([pts, np.zeros(len(pts))]), Delaunay(pts).simplices)


def icosphere(level: int) -> TriangleMesh:
    v = sphcvt.icosahedral(level)
    return TriangleMesh(v, ConvexHull(v).simplices)


@pytest.fixture(scope="module")
def hexagon():
    poly = Polygon.regular(6, 1.5)
    return poly, planar_mesh(poly)


def test_planar_mesh_reproduces_the_polygon_exactly(hexagon):
    poly, mesh = hexagon
    z2 = poly.sample(80, None, 1)
    z3 = np.column_stack([z2, np.zeros(len(z2))])
    # constant density: closed forms on both sides; 1 + x^2: degree 4 integrand, exact rules
    for density in (None, lambda x: 1.0 + x[:, 0] ** 2):
        a, b = mesh.evaluate(z3, density), poly.evaluate(z2, density)
        assert a.energy == pytest.approx(b.energy, rel=1e-13)
        np.testing.assert_allclose(a.areas, b.areas, rtol=0, atol=1e-14)
        np.testing.assert_allclose(a.moments.mass, b.moments.mass, rtol=0, atol=1e-14)
        np.testing.assert_allclose(a.moments.first_moment[:, :2], b.moments.first_moment,
                                   rtol=0, atol=1e-14)
        np.testing.assert_allclose(a.gradient[:, :2], b.gradient, rtol=0, atol=1e-14)
        assert np.abs(a.gradient[:, 2]).max() == 0.0
    # the graph Laplacian's adjacency, kite and boundary masses too (constant density)
    a, b = mesh.evaluate(z3), poly.evaluate(z2)
    np.testing.assert_array_equal(a.edges, b.edges)
    np.testing.assert_allclose(a.kite_mass, b.kite_mass, rtol=0, atol=1e-14)
    np.testing.assert_allclose(a.boundary_mass, b.boundary_mass, rtol=0, atol=1e-14)


def test_areas_add_up_and_pieces_lie_in_their_voronoi_cells(hexagon):
    _, mesh = hexagon
    rng = np.random.default_rng(2)
    for surface, z in ((mesh, mesh.sample(150, None, rng)),
                       (icosphere(3), icosphere(3).sample(300, None, rng))):
        d = surface.tessellate(z)
        assert d.areas.sum() == pytest.approx(surface.area, rel=1e-13)
        p = d.pieces
        owner = p.cell[np.repeat(np.arange(p.n_pieces), p.sizes)]
        dist, near = cKDTree(z).query(p.vertices)
        mine = np.linalg.norm(p.vertices - z[owner], axis=1)
        assert (mine <= dist + 1e-12 * surface.length_scale).all()
        assert (d.components == 1).all() and d.summary()["empty_cells"] == 0


def test_short_neighbour_lists_grow_to_the_same_diagram():
    mesh = icosphere(3)
    z = mesh.sample(400, None, 3)
    m = mesh.rvd_mesh()
    full = restricted_voronoi(m.vertices, m.triangles, z)
    short = restricted_voronoi(m.vertices, m.triangles, z, neighbours=2)
    assert short.rounds > 1  # the security radius sent some generators back for more
    area = lambda p: np.bincount(p.cell, weights=p.areas(), minlength=len(z))  # noqa: E731
    np.testing.assert_allclose(area(short), area(full), rtol=1e-12, atol=1e-15)
    a = RVDEvaluator(mesh, neighbours=2).evaluate(z)
    b = RVDEvaluator(mesh).evaluate(z)
    assert a.energy == pytest.approx(b.energy, rel=1e-13)


@pytest.mark.parametrize("density", [None, "exp6z2"])
def test_icosphere_mesh_converges_to_the_sphere_core_at_second_order(density):
    """Cell areas and energy of a fine icosphere mesh approach those of the sphere's exact
    Voronoi diagram like h^2: halving the mesh spacing divides the error by about 4."""
    z = sphcvt.fibonacci(40)
    exact = Sphere().evaluate(z, density)
    errors = []
    for level in (3, 4, 5):
        mesh = icosphere(level)
        ev = mesh.evaluate(mesh.project(z), density, degree=6)
        errors.append((np.abs(ev.areas - exact.areas).max() / exact.areas.mean(),
                       abs(ev.energy / exact.energy - 1)))
    errors = np.array(errors)
    assert errors[-1, 0] < 2e-3 and errors[-1, 1] < 2e-3
    ratios = errors[:-1] / errors[1:]
    assert ((ratios > 3.0) & (ratios < 5.5)).all(), ratios


def test_mesh_gradient_matches_finite_differences():
    mesh = icosphere(3)
    z = mesh.sample(60, None, 4)
    rng = np.random.default_rng(5)
    d = mesh.tangent(z, rng.standard_normal(z.shape))
    for density in (None, lambda x: np.exp(-2 * x[:, 0] ** 2)):
        ev = mesh.evaluator(density, degree=8)
        g = ev.evaluate(z).gradient
        # move within each generator's own triangle plane (the mesh is piecewise flat)
        h = 1e-6
        fd = (ev.evaluate(z + h * d).energy - ev.evaluate(z - h * d).energy) / (2 * h)
        assert fd == pytest.approx(np.sum(g * d), rel=1e-6)


def test_cells_of_several_pieces_are_reported():
    """Two parallel squares, generators only on the lower one: each generator's 3-D Voronoi
    cell takes half of each square -- two connected components per cell."""
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    V = np.vstack([np.column_stack([sq, np.zeros(4)]), np.column_stack([sq, np.full(4, 0.1)])])
    T = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    mesh = TriangleMesh(V, T)
    z = np.array([[0.25, 0.5, 0.0], [0.75, 0.5, 0.0]])
    d = mesh.tessellate(z)
    np.testing.assert_array_equal(d.components, [2, 2])
    np.testing.assert_allclose(d.areas, [1.0, 1.0], rtol=1e-14)
    assert d.summary()["multi_component_cells"] == 2
    assert len(d.cell(0)) >= 2


def test_pictures_of_restricted_cells(tmp_path):
    """The cells drawn off screen: neighbouring cells in distinct palette colours."""
    pytest.importorskip("pyvista")
    from sphcvt.plot.colours import is_proper_coloring, color_cells
    from sphcvt.plot.surface import render_surface

    torus = sphcvt.Torus(resolution=0.3)
    d = torus.tessellate(torus.sample(60, None, 6))
    assert is_proper_coloring(d, color_cells(d))
    img = render_surface(d, path=tmp_path / "t.png", window_size=(320, 240))
    assert img.shape == (240, 320, 3) and (tmp_path / "t.png").stat().st_size > 1000
    colours = np.unique(img.reshape(-1, 3) // 16, axis=0)
    assert len(colours) > 20  # shaded patches of several palette colours, not a blank frame
    with pytest.raises(TypeError, match="RestrictedVoronoi"):
        render_surface(sphcvt.Sphere().tessellate(sphcvt.fibonacci(20)))
