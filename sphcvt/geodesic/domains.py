"""A :class:`Domain`: a mesh with its measure, optional metric and embedding; the paper's
domains by name."""

from __future__ import annotations

import numpy as np

from .._validate import positive_float
from ..density import as_density
from ..errors import InputError
from .hamiltonians import Hamiltonian, Riemannian
from .mesh import TriMesh

__all__ = ["Domain", "named_domain", "DOMAIN_NAMES", "surface_domain", "parameter_area"]

DOMAIN_NAMES = ("disk", "lshape", "hole", "square", "cylinder", "torus", "paraboloid",
                "developable")


class Domain:
    """Where a tessellation lives.

    Parameters
    ----------
    mesh : TriMesh
    metric : Hamiltonian, optional
        The metric the domain comes with (a parametric surface's induced metric); ``None`` for a
        planar domain (any metric may then be chosen per run).
    area_element : callable (m, 2) -> (m,), optional
        Surface area per unit parameter area (sqrt(det g) for a surface); default 1.
    embed : callable (m, 2) -> (m, 3), optional
        The parametrisation, for reporting embedded coordinates.
    name : str
    exact_area : float, optional
        The area of the exact domain, if known.
    """

    def __init__(self, mesh: TriMesh, *, metric: Hamiltonian | None = None, area_element=None,
                 embed=None, name: str = "mesh", exact_area: float | None = None) -> None:
        if not isinstance(mesh, TriMesh):
            raise TypeError(f"mesh must be a TriMesh, got {type(mesh).__name__}")
        self.mesh = mesh
        self.metric = metric
        self.area_element = area_element
        self.embed = embed
        self.name = name
        self.exact_area = exact_area
        w = np.ones(mesh.n_nodes) if area_element is None else np.asarray(
            area_element(mesh.points), float)
        if w.shape != (mesh.n_nodes,) or not np.isfinite(w).all() or (w <= 0).any():
            raise InputError("area_element must return positive finite values per node")
        self._area_w = w

    def __repr__(self) -> str:
        return f"Domain({self.name!r}, {self.mesh!r})"

    def node_density(self, density=None) -> np.ndarray:
        """ρ times the area element at the nodes (ρ validated by
        :func:`sphcvt.density.as_density`)."""
        rho = as_density(density)(self.mesh.points)
        if not (rho > 0).any():
            raise InputError("density is zero at every node of the domain")
        return rho * self._area_w

    def mass(self, density=None) -> float:
        """∫ ρ dA over the mesh (P1 interpolation of ρ and the area element)."""
        r = self.node_density(density)
        t = self.mesh.triangles
        return float((self.mesh.areas * r[t].mean(axis=1)).sum())

    def contains(self, y, *, tol: float = 1e-9) -> np.ndarray:
        """Whether points ``y`` (m, dim) lie in the (meshed) domain; for periodic directions
        the parameter bounds apply; on 3-d surface meshes, whether they lie near the surface."""
        m = self.mesh
        y = np.asarray(y, float)
        _, _, p, inside = m.locate(y)
        if m.dim == 3:   # within a quarter of an edge of the surface (then projected onto it)
            return np.linalg.norm(p - y, axis=1) <= 0.25 * m.h_mean
        if m.periodic:
            lo = m.origin
            hi = m.origin + m.period
            ok = np.ones(len(y), bool)
            for d in range(2):
                if m.period[d] > 0:
                    ok &= (y[:, d] >= lo[d] - tol) & (y[:, d] <= hi[d] + tol)
            return ok & inside
        return inside

    def embedded(self, y) -> np.ndarray | None:
        """Embedded coordinates (m, 3) of parameter points, if the domain has an embedding."""
        if self.embed is None:
            return None
        return np.asarray(self.embed(np.asarray(y, float)), float)


def surface_domain(surface, dx: float) -> Domain:
    """A :class:`Domain` for a :class:`~sphcvt.geodesic.manifolds.ParametricSurface`."""
    from .meshing import periodic_rectangle_mesh, rectangle_mesh

    if surface.periodic[0]:
        mesh = periodic_rectangle_mesh(dx, bounds=surface.bounds, periodic=surface.periodic)
    elif surface.periodic[1]:
        raise InputError("periodic in y only: swap the parameters")
    else:
        mesh = rectangle_mesh(dx, bounds=surface.bounds)
    return Domain(mesh, metric=Riemannian(surface.metric, name=f"riemann:{surface.name}"),
                  area_element=surface.area_element, embed=surface.embed, name=surface.name)


def _flat_areas() -> dict[str, float]:
    """The flat named domains' exact areas."""
    from .meshing import HOLE_AREA

    return {"disk": float(np.pi), "lshape": 3.0, "hole": float(HOLE_AREA), "square": 1.0}


def _surface_makers() -> dict:
    from . import manifolds

    return {"cylinder": manifolds.cylinder, "torus": manifolds.torus,
            "paraboloid": manifolds.hyperbolic_paraboloid, "developable": manifolds.developable}


def parameter_area(name: str, **params) -> float:
    """The area of the region a named domain's mesh covers, before any mesh is made.

    Parameters
    ----------
    name : str
        One of :data:`DOMAIN_NAMES`.
    **params
        The surface's parameters (``torus``: ``R``, ``r``).

    Returns
    -------
    float
        The flat domains' exact area; for a surface, the area of its parameter rectangle (a
        surface's mesh lives there: the torus's is [-π, π]² whatever ``R`` and ``r``), in the
        parameters' units squared.
    """
    flat = _flat_areas()
    if name in flat:
        return flat[name]
    makers = _surface_makers()
    if name not in makers:
        raise InputError(f"unknown domain {name!r}; choose from {', '.join(DOMAIN_NAMES)} or "
                         "mesh:FILE")
    x0, x1, y0, y1 = makers[name](**params).bounds
    return float((x1 - x0) * (y1 - y0))


def named_domain(name: str, dx: float, **params) -> Domain:
    """The paper's domains: ``disk`` (Test 1), ``hole`` (Test 2), ``lshape`` (Test 3),
    ``square`` ([0, 1]², Test 6), and the surfaces ``cylinder``, ``torus``, ``paraboloid``
    (Test 4) and ``developable`` (z = -x² over [-1, 1] × [0, 1]).

    ``params`` go to the surface's maker: ``torus`` takes ``R`` and ``r`` (default 1 and 0.5,
    the paper's; ``R > r > 0``)."""
    from . import meshing

    dx = positive_float(dx, name="dx")
    if params and name != "torus":
        raise InputError(f"domain {name!r} takes no parameters, got {sorted(params)}")
    flat = {"disk": meshing.disk_mesh, "lshape": meshing.lshape_mesh,
            "hole": meshing.hole_domain_mesh, "square": meshing.rectangle_mesh}
    if name in flat:
        return Domain(flat[name](dx), name=name, exact_area=_flat_areas()[name])
    makers = _surface_makers()
    if name in makers:
        return surface_domain(makers[name](**params), dx)
    raise InputError(f"unknown domain {name!r}; choose from {', '.join(DOMAIN_NAMES)} or "
                     "mesh:FILE")
