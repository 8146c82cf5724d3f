"""Algorithms 2, 3 and 4 of Camilli & Festa (2023).

* :func:`gcvt` -- geodesic centroidal Voronoi tessellation: (i) one multi-source solve labels
  every node (the paper solves K eikonal equations and takes the minimum; one march from all
  generators solves for that minimum directly, in O(n log n) whatever K.  It is not the
  minimum of K separate discrete solves node for node: a two-point update combines only nodes
  of one label, so next to the cell boundaries the values differ by O(h) and some nodes
  there change label -- measured 0.1-0.5 % of the nodes (Euclidean) and 0.4-1.7 % (Chebyshev)
  at dx = 0.01-0.04, values within 0.002-0.02), (ii) new centroids, by the weighted mean
  (Algorithm 2, ``centroid="mean"``) or by the geodesic descent step (Algorithm 3,
  ``centroid="geodesic"``); stop when max_k |μ_k^(n+1) - μ_k^(n)| < tol (default Δx / 10 as in Test 1).
* :func:`power_diagram` -- Algorithm 4: cells from u = min_k (d(μ_k, ·) - w_k), weights by
  Newton's ascent on the concave Lagrangian (gradient c_k - π(S_k)), centroids as above; stop
  when the centroids and the weights move less than tol.
"""

from __future__ import annotations

import numbers
import time
from dataclasses import dataclass, field

import numpy as np

from .._validate import as_generator, positive_float, positive_int
from ..errors import ConvergenceWarning, DegenerateInputError, InputError
from .cells import Partition, partition
from .centroids import check_power, geodesic_centroids, mean_centroids
from .domains import Domain
from .eikonal import EikonalSolution, EikonalSolver
from .hamiltonians import Euclidean, Hamiltonian, as_hamiltonian

__all__ = ["GCVTResult", "gcvt", "power_diagram", "initial_generators", "check_capacities",
           "check_generator_count"]


@dataclass
class GCVTResult:
    """Outcome of :func:`gcvt` or :func:`power_diagram`.

    Attributes
    ----------
    generators : (K, dim) float
        Final generators (= centroids at convergence), parameter coordinates on surfaces;
        points of the domain (a mean centroid in a hole is moved to the closest point of the
        mesh), the sources the final solve used (``solution.sources``).
    embedded : (K, 3) float or None
        The generators on the embedded surface.
    masses : (K,) float
        π(S_k) of the final cells.
    weights : (K,) float or None
        Power-diagram weights (None for Voronoi).
    energy : float
        The K-means functional Σ_k ∫_{S_k} ρ d(x, μ_k)² of the final cells (for a power
        diagram, of the cells of the returned weights, with d = u + w_k).
    iterations : int
    converged : bool
    movement : float
        max_k |μ^(n+1) - μ^(n)| of the last iteration.
    history : dict of lists
        ``energy``, ``movement`` (and ``mass_error`` for power diagrams) per iteration.
    trajectory : (iterations + 1, K, dim) float
    partition, solution
        The final cells and solve.
    """

    generators: np.ndarray
    embedded: np.ndarray | None
    masses: np.ndarray
    weights: np.ndarray | None
    energy: float
    iterations: int
    converged: bool
    movement: float
    history: dict = field(default_factory=dict)
    trajectory: np.ndarray | None = None
    partition: Partition | None = None
    solution: EikonalSolution | None = None
    algorithm: str = ""
    nodes: int = 0
    marches: int = 0
    seconds: float = 0.0
    message: str = ""


def _node_components(m) -> tuple[int, np.ndarray]:
    """Connected components of a mesh's node graph: their number and each node's label."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    t = m.triangles
    i = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    j = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    g = coo_matrix((np.ones(len(i)), (i, j)), shape=(m.n_nodes, m.n_nodes))
    return connected_components(g, directed=False)


def check_generator_count(m, K: int) -> tuple[int, np.ndarray]:
    """Refuse ``K`` generators that must leave cells empty or parts of the mesh ``m``
    unreached: more generators than nodes, or fewer than the mesh's connected components.
    Returns the components (:func:`_node_components`)."""
    if K > m.n_nodes:
        raise InputError(f"{K} generators on a mesh of {m.n_nodes} nodes: a cell needs at least "
                         "one node; use fewer generators or a finer mesh")
    count, label = _node_components(m)
    if count > K:
        raise InputError(f"{K} generators on a mesh of {count} connected components: each "
                         "component needs one")
    return count, label


def _check_generators(m, y: np.ndarray) -> np.ndarray:
    """:func:`check_generator_count` for the generators ``y``, and refuse a connected
    component of the mesh without one (its nodes would keep infinite distances and belong to
    no cell).  Returns ``y``."""
    count, label = check_generator_count(m, len(y))
    if count > 1:
        tri = m.locate(y)[0]
        have = np.unique(label[m.triangles[tri, 0]])
        empty = np.setdiff1d(np.arange(count), have)
        if len(empty):
            share = float(np.isin(label, empty).mean())
            raise InputError(f"the mesh has {count} connected components and {len(empty)} of "
                             f"them ({100 * share:.0f} % of the nodes) hold no generator: their "
                             "points would belong to no cell; give generators in every "
                             "component (--init) or use one component")
    return y


def initial_generators(domain: Domain, init, *, density=None, rng=0) -> np.ndarray:
    """Validated starting generators: ``init`` (K, dim) inside the domain and distinct, or an
    int K: K points drawn by the density (triangles by mass, then uniform in the triangle).
    Either way there are at most as many generators as mesh nodes and at least one in each
    connected component of the mesh."""
    m = domain.mesh
    if isinstance(init, (int, np.integer)) and not isinstance(init, bool):
        K = positive_int(init, name="K")
        count, label = check_generator_count(m, K)
        gen = as_generator(rng)
        rho = domain.node_density(density)
        tm = m.areas * rho[m.triangles].mean(axis=1)
        t = gen.choice(m.n_triangles, size=K, replace=K > m.n_triangles, p=tm / tm.sum())
        if count > 1:   # every component gets a draw (its own mass's pick), from the fullest
            comp = label[m.triangles[:, 0]]
            for c in np.setdiff1d(np.arange(count), comp[t]):
                mine = np.flatnonzero(comp == c)
                fullest = np.bincount(comp[t], minlength=count).argmax()
                t[np.flatnonzero(comp[t] == fullest)[0]] = gen.choice(
                    mine, p=tm[mine] / tm[mine].sum())
        r = gen.random((K, 2))
        flip = r.sum(axis=1) > 1
        r[flip] = 1 - r[flip]
        b = np.stack([1 - r.sum(axis=1), r[:, 0], r[:, 1]], axis=1)
        if m.dim == 2:
            return m.wrap(np.einsum("kj,kjd->kd", b, m.loc[t]))
        return m.locate(np.einsum("kj,kjd->kd", b, m.points[m.triangles[t]]))[2]
    if np.ndim(init) == 0:   # a count of another type (2.0, True, "3"): not K, not points
        raise InputError(f"init must be a number of generators K (an int) or the starting "
                         f"points, an array of shape (K, {m.dim}); got {init!r} "
                         f"({type(init).__name__})")
    y = np.asarray(init, dtype=float)
    if y.ndim != 2 or y.shape[1] != m.dim or len(y) < 1:
        raise InputError(f"init must be an array of shape (K, {m.dim}) of points (K >= 1), "
                         f"got shape {y.shape}")
    if not np.isfinite(y).all():
        raise InputError("init contains NaN or inf")
    inside = domain.contains(y)
    if not inside.all():
        i = int(np.flatnonzero(~inside)[0])
        raise InputError(f"init point {i} {y[i].tolist()} lies outside the domain "
                         f"{domain.name!r}")
    if len(y) > 1:
        from scipy.spatial import cKDTree

        tree = (cKDTree(m._box_coordinates(y), boxsize=m.period) if m.periodic else
                cKDTree(y))   # coincident across a periodic seam too
        pairs = tree.query_pairs(1e-12 * max(1.0, m.h_mean))
        if pairs:
            i, j = sorted(pairs)[0]
            raise DegenerateInputError(f"init points {i} and {j} coincide ({y[i].tolist()})")
    return _check_generators(m, m.wrap(y) if m.dim == 2 else m.locate(y)[2])


def _setup(domain, metric):
    if not isinstance(domain, Domain):
        raise TypeError(f"domain must be a Domain, got {type(domain).__name__}")
    if metric is None:
        h = domain.metric if domain.metric is not None else Euclidean()
    else:
        h = as_hamiltonian(metric)
        if domain.metric is not None and h is not domain.metric:
            raise InputError(f"domain {domain.name!r} comes with its own metric "
                             f"({domain.metric.name}); do not pass another")
    return EikonalSolver(domain.mesh, h), h


def _centroid_kind(centroid: str, domain: Domain, h: Hamiltonian, power: float = 2.0) -> str:
    """The centroid step: ``auto`` is the mean for the Euclidean metric on a planar domain and
    the CVT exponent 2 (the mean minimises Σ ρ |x - y|², no other power), else geodesic."""
    if centroid not in ("auto", "mean", "geodesic"):
        raise InputError(f"centroid must be 'auto', 'mean' or 'geodesic', got {centroid!r}")
    if centroid == "mean" and power != 2.0:
        raise InputError(f"centroid='mean' is the centroid of the power 2 (the CVT); power="
                         f"{power:g} needs centroid='geodesic' (or 'auto')")
    if centroid == "auto":
        planar = domain.mesh.dim == 2 and domain.metric is None
        return "mean" if planar and isinstance(h, Euclidean) and power == 2.0 else "geodesic"
    return centroid


def _signature(domain, solver, y0, init, rng, density, kind, power, tol,
               capacities=None) -> dict:
    """What a resume must match: the problem, and the start (the seed of a drawn start, a
    digest of the starting generators: a resume with another ``rng`` or ``init`` continued the
    saved run as if the first had been given)."""
    import hashlib

    from ..optimize.checkpoint import seed_of

    m = domain.mesh
    drawn = isinstance(init, numbers.Integral) and not isinstance(init, bool)
    return {"domain": domain.name, "nodes": m.n_nodes, "triangles": m.n_triangles,
            "mesh_sum": float(m.points.sum()), "K": len(y0), "metric": solver.hamiltonian.name,
            "density": _density_identity(density), "centroid": kind,
            "power": power, "tol": tol,
            "capacities": None if capacities is None else [float(c) for c in capacities],
            "seed": seed_of(rng) if drawn else None,
            "start_sha1": hashlib.sha1(np.ascontiguousarray(y0, dtype=np.float64).tobytes()
                                       ).hexdigest()[:16]}


def _density_identity(density) -> str | None:
    """A name for ``density`` that is the same in every process: its ``name`` (a library
    density, a :class:`~sphcvt.density.FunctionDensity`), the string itself, or else the
    module and qualified name of the callable (or of its type) -- never a repr that holds a
    memory address, which made every resume with a plain function refused."""
    if density is None or isinstance(density, str):
        return density
    name = getattr(density, "name", None)
    if isinstance(name, str):
        return name
    mod = getattr(density, "__module__", None) or type(density).__module__
    qual = getattr(density, "__qualname__", None) or type(density).__qualname__
    return f"{mod}.{qual}"


def _movement(mesh, a, b) -> float:
    d = mesh.min_image(a - b) if mesh.dim == 2 else a - b
    return float(np.linalg.norm(d, axis=1).max())


def _iterate(domain, y, w, step, *, tol, max_iter, progress, callback, checkpoint,
             checkpoint_every, resume, signature, method, hist_keys):
    """The Lloyd-type loop shared by Algorithms 2-4, with checkpoints.

    ``step(y, w) -> (y_new, w_new, record, marches, done)``; ``record`` holds one value per
    key of ``hist_keys``.  Checkpoints (every ``checkpoint_every`` iterations and every 60 s)
    hold the generators, weights, trajectory and histories: the iteration is a function of them
    only, so a resumed run repeats the uninterrupted one exactly.
    """
    from ..optimize.checkpoint import Checkpointer, check_checkpoint_args, restoring

    every, _ = check_checkpoint_args(checkpoint, checkpoint_every, resume)
    ck = Checkpointer(checkpoint, every, method=method, signature=signature,
                      newer_keys=("seed", "start_sha1"))
    traj = [y.copy()]
    hist = {k: [] for k in hist_keys}
    state = {"iteration": 0, "marches": 0, "converged": False, "movement": float("inf")}
    shape = y.shape
    if resume:
        st, arr = ck.load()
        with restoring(ck.path):
            state.update(st)
            y = arr["generators"].copy()
            w = arr["weights"].copy() if arr["weights"].size else None
            traj = list(arr["trajectory"])
            hist = {k: arr["hist_" + k].tolist() for k in hist_keys}
            if y.shape != shape or traj[0].shape != shape or (
                    w is not None and w.shape != shape[:1]):
                raise ValueError(f"generators of shape {y.shape}, trajectory of "
                                 f"{traj[0].shape}, expected {shape}")

    saved = [state["iteration"]]

    def save():
        saved[0] = state["iteration"]
        ck.save(state, {"generators": y, "weights": np.zeros(0) if w is None else w,
                        "trajectory": np.array(traj),
                        **{"hist_" + k: np.asarray(v, float) for k, v in hist.items()}})

    try:
        while not state["converged"] and state["iteration"] < max_iter:
            y_new, w_new, rec, mm, done = step(y, w)
            state["iteration"] += 1
            state["marches"] += mm
            state["movement"] = rec["movement"]
            for k in hist_keys:
                hist[k].append(rec[k])
            y, w = y_new, w_new
            traj.append(y.copy())
            if progress is not None:
                progress.update(1)
            if callback is not None:
                callback(state["iteration"], y.copy())
            state["converged"] = bool(done)
            if ck.due(state["iteration"]) or (state["converged"] and ck.enabled):
                save()
    except KeyboardInterrupt:
        if ck.enabled:
            save()
        raise
    if ck.enabled and not state["converged"] and state["iteration"] != saved[0]:
        save()   # stopped at max_iter: the last state, so that a raised max_iter resumes it
    return y, w, traj, hist, state


def gcvt(domain: Domain, init, *, metric=None, density=None, centroid: str = "auto",
         power: float = 2.0, tol: float | None = None, max_iter: int = 200, rng=0,
         progress=None, callback=None, checkpoint=None, checkpoint_every: int = 10,
         resume: bool = False) -> GCVTResult:
    """Geodesic CVT by Algorithm 2 (``centroid="mean"``) or Algorithm 3 (``"geodesic"``).

    Parameters
    ----------
    domain : Domain
    init : int or (K, dim) float
        K (random start by the density, seeded by ``rng``) or the starting generators.
    metric : Hamiltonian or str, optional
        For planar domains (default Euclidean); surfaces bring their metric.
    density : optional
        Anything :func:`sphcvt.density.as_density` takes; evaluated at (n, 2) parameter or
        (n, 3) surface points, per unit (surface) area.
    centroid : {"auto", "mean", "geodesic"}
        ``auto``: the mean for the Euclidean metric on a planar domain, else geodesic.
    power : float
        Exponent p of the centroid cost d^p, in [1, 16] (2: CVT; 1: the median-type cost of
        the paper's (5)); other than 2 it needs the geodesic centroid (``auto`` picks it).
    tol : float, optional
        Stop when no generator moves more than ``tol`` (default ``mesh.dx / 10``; > 0).
    max_iter : int
    progress : optional
        An object with ``update(n)`` (e.g. a tqdm bar), advanced once per iteration.
    callback : callable, optional
        ``callback(iteration, generators)`` after every iteration.
    checkpoint : path, optional
        Save the state here (atomically) every ``checkpoint_every`` iterations, every 60 s and
        on Ctrl-C; ``resume=True`` continues from it (same problem, checked).
    """
    t0 = time.perf_counter()
    power = check_power(power)
    solver, h = _setup(domain, metric)
    kind = _centroid_kind(centroid, domain, h, power)
    max_iter = positive_int(max_iter, name="max_iter", minimum=0) if max_iter else 0
    tol = _check_tol(tol, domain)
    y = initial_generators(domain, init, density=density, rng=rng)
    K = len(y)
    rho = domain.node_density(density)

    def step(y, w):
        sol = solver.solve(y)
        part = partition(solver, sol, rho, K)
        marches = 1
        if kind == "mean":
            y_new = mean_centroids(solver, part, y)
        else:
            y_new, e = geodesic_centroids(solver, part, y, power=power, tol=tol / 10)
            marches += e
        move = _movement(domain.mesh, y_new, y)
        return y_new, None, {"energy": part.energy(), "movement": move}, marches, move < tol

    sig = _signature(domain, solver, y, init, rng, density, kind, power, tol)
    y, _, traj, hist, state = _iterate(
        domain, y, None, step, tol=tol, max_iter=max_iter, progress=progress,
        callback=callback, checkpoint=checkpoint, checkpoint_every=checkpoint_every,
        resume=resume, signature=sig, method="gcvt", hist_keys=("energy", "movement"))
    it, marches, converged, move = (state["iteration"], state["marches"], state["converged"],
                                    state["movement"])
    sol = solver.solve(y)
    part = partition(solver, sol, rho, K)
    marches += 1
    msg = "converged" if converged else f"stopped after max_iter={max_iter} iterations"
    if not converged and max_iter:
        import warnings

        warnings.warn(f"gcvt: {msg} (movement {move:.3g} > tol {tol:.3g})", ConvergenceWarning,
                      stacklevel=2)
    return GCVTResult(y, domain.embedded(y) if domain.mesh.dim == 2 else None, part.masses,
                      None, part.energy(), it, converged, float(move), hist,
                      np.array(traj), part, sol,
                      "algorithm 2 (mean)" if kind == "mean" else "algorithm 3 (geodesic)",
                      domain.mesh.n_nodes, marches, time.perf_counter() - t0, msg)


def _check_tol(tol, domain: Domain) -> float:
    """The stopping tolerance on the generators' movement: default ``mesh.dx / 10``, else a
    finite number > 0 (naming ``tol``)."""
    return domain.mesh.dx / 10 if tol is None else positive_float(tol, name="tol")


def check_capacities(capacities, K: int, mass: float, *, rtol: float = 1e-3) -> np.ndarray:
    """Capacities as a (K,) array of positive numbers summing to the domain's mass.

    ``capacities`` are either the cells' masses, summing to ``mass`` (∫ ρ dA over the mesh)
    within ``rtol`` relative, or the cells' shares of it, summing to 1 within ``rtol``; either
    way they are rescaled to sum to ``mass`` exactly.  Any other sum is refused (a list that
    is neither is more likely a typo than a choice)."""
    c = np.asarray(capacities, dtype=float)
    if c.ndim != 1 or len(c) != K:
        raise InputError(f"capacities must be {K} numbers (one per generator), got shape {c.shape}")
    if not np.isfinite(c).all() or (c <= 0).any():
        raise InputError("capacities must be finite and > 0")
    total = float(c.sum())
    if abs(total - mass) > rtol * mass and abs(total - 1.0) > rtol:
        raise InputError(f"capacities sum to {total:.6g}, but the domain's mass is "
                         f"{mass:.6g}: give masses summing to it or shares summing to 1 "
                         f"(within {rtol:g} relative)")
    return c * (mass / total)


def _dual(part: Partition, w, c) -> float:
    """The concave Lagrangian in w: ∫ min_k (d_k - w_k) ρ + Σ w_k c_k (gradient c - π)."""
    ok = part.labels >= 0
    return float((part.own[ok] * part.values[ok]).sum() + (part.f_weight * part.f_value).sum()
                 + np.dot(w, c))


def _solve_weights(solver, y, w, c, rho, *, mass_tol, max_newton=8):
    """Newton's method with backtracking on the concave Lagrangian: w with π(S_k) = c_k.

    A weight difference w_k - w_j larger than d(y_j, y_k) empties cell j, so a step changes no
    weight by more than half the smallest generator distance; the outer iteration, which
    spreads the generators, carries on from where this stops.

    The weights are kept at mean 0 (the diagram does not change when every weight moves by
    the same amount): recentred before the first solve and after a revival of empty cells,
    and the Newton steps have mean 0, so the returned solve and partition are those of the
    returned weights (u + w_label = the distance to the cell's generator)."""
    K = len(y)
    marches = 0
    w = np.asarray(w, float) - float(np.mean(w))
    m = solver.mesh
    if K > 1:
        dy = y[:, None, :] - y[None, :, :]
        dy = m.min_image(dy) if m.dim == 2 else dy
        dist = np.linalg.norm(dy, axis=2)
        diam = 0.5 * float(dist[~np.eye(K, dtype=bool)].min())
    else:
        diam = 1.0
    sol = solver.solve(y, offsets=w)
    part = partition(solver, sol, rho, K)
    marches += 1
    for _ in range(max_newton):
        pi = part.masses
        r = c - pi
        err = float(np.max(np.abs(r) / c))
        if err < mass_tol:
            break
        empty = pi <= 0
        if empty.any():   # revive empty cells: make each generator win its own spot
            uk = _value_at(solver, sol, y[empty])
            w = w.copy()
            w[empty] = -uk + solver.mesh.h_mean
            w -= w.mean()
            sol = solver.solve(y, offsets=w)
            part = partition(solver, sol, rho, K)
            marches += 1
            continue
        J = part.mass_jacobian()
        tr = np.trace(J) / K
        A = J + np.outer(np.ones(K), np.ones(K)) * tr / K + 1e-9 * tr * np.eye(K)
        try:
            dw = np.linalg.solve(A, r)
        except np.linalg.LinAlgError:
            dw = r / np.maximum(np.diag(J), 1e-300)
        dw -= dw.mean()
        big = np.abs(dw).max()
        if big > diam:
            dw *= diam / big
        G = _dual(part, w, c)
        slope = float(r @ dw)
        t = 1.0
        while True:
            wt = w + t * dw
            sol_t = solver.solve(y, offsets=wt)
            part_t = partition(solver, sol_t, rho, K)
            marches += 1
            if _dual(part_t, wt, c) >= G + 1e-4 * t * slope or t < 1e-3:
                break
            t *= 0.5
        w, sol, part = wt, sol_t, part_t
    return w, sol, part, marches, float(np.max(np.abs(c - part.masses) / c))


def _value_at(solver, sol, pts):
    m = solver.mesh
    t, b, _, _ = m.locate(pts)
    return np.einsum("kj,kj->k", b, sol.values[m.triangles[t]])


def power_diagram(domain: Domain, init, capacities, *, metric=None, density=None,
                  weights=None, centroid: str = "auto", power: float = 2.0,
                  tol: float | None = None, mass_tol: float = 1e-4, max_iter: int = 200,
                  rng=0, progress=None, callback=None, checkpoint=None,
                  checkpoint_every: int = 10, resume: bool = False) -> GCVTResult:
    """Geodesic centroidal power diagram with capacity constraints (Algorithm 4).

    Parameters
    ----------
    capacities : (K,) float
        c_k > 0 with Σ c_k = ∫ ρ dA (the domain's mass), or shares of it with Σ c_k = 1
        (:func:`check_capacities`).
    weights : (K,) float, optional
        Starting weights (default 0; only their differences matter: they are recentred to
        mean 0, and so are the returned weights).
    mass_tol : float
        Relative accuracy max_k |π(S_k) - c_k| / c_k of the weight solve (> 0).
    power : float
        As :func:`gcvt` (geodesic centroids only).
    Other parameters as :func:`gcvt`.
    """
    t0 = time.perf_counter()
    power = check_power(power)
    solver, h = _setup(domain, metric)
    kind = _centroid_kind(centroid, domain, h, power)
    tol = _check_tol(tol, domain)
    mass_tol = positive_float(mass_tol, name="mass_tol")
    max_iter = positive_int(max_iter, name="max_iter", minimum=0) if max_iter else 0
    y = initial_generators(domain, init, density=density, rng=rng)
    K = len(y)
    rho = domain.node_density(density)
    c = check_capacities(capacities, K, domain.mass(density))
    w = np.zeros(K) if weights is None else np.asarray(weights, float).copy()
    if w.shape != (K,) or not np.isfinite(w).all():
        raise InputError(f"weights must be {K} finite numbers")

    def step(y, w):
        w_new, sol, part, marches, err = _solve_weights(solver, y, w, c, rho, mass_tol=mass_tol)
        if kind == "mean":
            y_new = mean_centroids(solver, part, y)
        else:
            y_new, e = geodesic_centroids(solver, part, y, power=power, tol=tol / 10)
            marches += e
        move = _movement(domain.mesh, y_new, y)
        dw = float(np.max(np.abs((w_new - w_new.mean()) - (w - w.mean()))))
        rec = {"energy": part.energy(w_new), "movement": move, "mass_error": err,
               "weight_change": dw}
        return y_new, w_new, rec, marches, max(move, dw) < tol and err < mass_tol

    sig = _signature(domain, solver, y, init, rng, density, kind, power, tol, c)
    y, w, traj, hist, state = _iterate(
        domain, y, w, step, tol=tol, max_iter=max_iter, progress=progress, callback=callback,
        checkpoint=checkpoint, checkpoint_every=checkpoint_every, resume=resume, signature=sig,
        method="power_diagram",
        hist_keys=("energy", "movement", "mass_error", "weight_change"))
    it, marches, converged, move = (state["iteration"], state["marches"], state["converged"],
                                    state["movement"])
    w, sol, part, mm, err = _solve_weights(solver, y, w, c, rho, mass_tol=mass_tol,
                                           max_newton=40)
    marches += mm   # w has mean 0 and part, sol are its diagram (_solve_weights)
    msg = "converged" if converged else f"stopped after max_iter={max_iter} iterations"
    if not converged and max_iter:
        import warnings

        warnings.warn(f"power_diagram: {msg}", ConvergenceWarning, stacklevel=2)
    return GCVTResult(y, domain.embedded(y) if domain.mesh.dim == 2 else None, part.masses, w,
                      part.energy(w), it, converged, float(move), hist, np.array(traj), part,
                      sol, "algorithm 4 (power)", domain.mesh.n_nodes, marches,
                      time.perf_counter() - t0, msg)
