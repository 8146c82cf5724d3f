"""Order independence of the sphere engine's per-cell sums and of the graph Laplacian.

The serial evaluator and a distributed block see the same cells with their triangles in
different orders and rotations (the repair's order, a block's canonical one) and their edges
in either direction; issue 16 asks for the same numbers.  These tests shuffle the layout and
ask for bitwise equality.
"""

from __future__ import annotations

import numpy as np
import pytest

import sphcvt
from sphcvt.density import as_density
from sphcvt.optimize.preconditioners import graph_laplacian
from sphcvt.tessellation.engine import (DensityValues, sphere_constant_moments_tri,
                                        sphere_moments, triangle_edges)
from sphcvt.tessellation.kernels import circumcentres
from sphcvt.tessellation.triangle_rules import triangle_rule
from sphcvt.tolerances import tol


@pytest.fixture(scope="module")
def layout():
    z = sphcvt.uniform_random(3000, np.random.default_rng(5))
    tr = sphcvt.Sphere().evaluator(None).evaluate(z).triangulation
    return z, tr.triangles.astype(np.int64), tr.neighbors.astype(np.int64)


def _shuffled(tri, nbr, rng):
    """The same triangulation with its triangles permuted and each rotated at random."""
    perm = rng.permutation(len(tri))
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    idx = (rng.integers(0, 3, len(perm))[:, None] + np.arange(3)) % 3
    t2 = np.take_along_axis(tri[perm], idx, axis=1)
    n2 = inv[np.take_along_axis(nbr[perm], idx, axis=1)]
    return np.ascontiguousarray(t2), np.ascontiguousarray(n2)


def test_constant_moments_do_not_depend_on_the_triangle_order(layout):
    z, tri, nbr = layout
    v, ok = circumcentres(z, tri, tol.zero)
    assert ok
    a, fm = sphere_constant_moments_tri(z, v, tri, nbr)
    rng = np.random.default_rng(6)
    for _ in range(3):
        t2, n2 = _shuffled(tri, nbr, rng)
        v2, _ = circumcentres(z, t2, tol.zero)
        b, gm = sphere_constant_moments_tri(z, v2, t2, n2)
        assert np.array_equal(a, b) and np.array_equal(fm, gm)
    assert abs(a.sum() - 4 * np.pi) < 1e-12  # and still the sphere's area


def _clipped(x):
    """Constant below z = 0.3, varying above: cells there take the flat tier (closed forms
    with their sums folded before the energy), the others the interpolated / node tiers."""
    return np.where(x[:, 2] < 0.3, 1.0, 1.0 + 4.0 * (x[:, 2] - 0.3) ** 2)


@pytest.mark.parametrize("density", ["exp6z2", _clipped])
@pytest.mark.parametrize("smooth", [0.0, 1e-3])
def test_density_moments_do_not_depend_on_the_edge_order_or_direction(layout, smooth,
                                                                      density):
    z, tri, nbr = layout
    v, _ = circumcentres(z, tri, tol.zero)
    e4 = triangle_edges(tri, nbr)
    dens = as_density(density)
    kw = dict(radius=1.0, density=dens, rule=triangle_rule(6), values=DensityValues(dens),
              smooth=smooth)
    ref = sphere_moments(z, z, v, e4, **kw)
    rng = np.random.default_rng(7)
    perm = rng.permutation(len(e4))
    e = e4[perm].copy()
    flip = rng.random(len(e)) < 0.5  # the same edge seen from its other cell
    e[flip] = e[flip][:, [1, 0, 3, 2]]
    out = sphere_moments(z, z, v, np.ascontiguousarray(e), **kw)
    for x, y in zip(ref[:4], out[:4]):  # area, mass, first moment, energy
        assert np.array_equal(x, y)
    assert np.array_equal(ref[4][perm], out[4])  # kites follow their edges
    if density is _clipped and smooth > 0:  # the flat tier ran: its closed-form energies
        low = z[:, 2] < 0.2  # (cells well inside the constant part) equal the constant's
        const = sphere_moments(z, z, v, e4, radius=1.0, density=as_density(None))
        # to the rounding of 2m - 2 z.M (numpy's einsum there, a scalar loop here: ~1e-12);
        # the rule's nodes would miss the closed form by far more
        np.testing.assert_allclose(ref[3][low], const[3][low], rtol=1e-10, atol=0)
        nodes = sphere_moments(z, z, v, e4, radius=1.0, density=dens, rule=kw["rule"],
                               values=kw["values"], smooth=0.0)
        assert np.max(np.abs(nodes[3][low] / const[3][low] - 1)) > 1e-9


def test_graph_laplacian_does_not_depend_on_the_edge_order():
    rng = np.random.default_rng(8)
    n = 500
    edges = np.unique(np.sort(rng.integers(0, n, (3000, 2)), axis=1), axis=0)
    edges = edges[edges[:, 0] != edges[:, 1]]
    w = rng.random(len(edges)) * np.exp(rng.uniform(-5, 5, len(edges)))
    A = graph_laplacian(edges, w, n)
    perm = rng.permutation(len(edges))
    e2 = edges[perm].copy()
    flip = rng.random(len(e2)) < 0.5
    e2[flip] = e2[flip][:, ::-1]
    B = graph_laplacian(e2, w[perm], n)
    assert np.array_equal(A.indptr, B.indptr) and np.array_equal(A.indices, B.indices)
    assert np.array_equal(A.data, B.data)
    assert np.abs(A @ np.ones(n)).max() <= 1e-12 * np.abs(A.data).max()  # zero row sums
