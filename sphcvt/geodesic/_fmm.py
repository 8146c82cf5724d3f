"""Compiled kernels: the semi-Lagrangian fast-marching solver and the cell partition.

The scheme is eq. (28) of Camilli & Festa (2023) with the characteristic foot constrained to the
edge opposite the node in each triangle of its star (the variable-``h`` form of the
semi-Lagrangian scheme, monotone and consistent):

    U_i = min over triangles (i, a, b) and λ in [0, 1] of
          λ U_a + (1 - λ) U_b + ‖X_i - (λ X_a + (1 - λ) X_b)‖_C(X_i),

evaluated in fast-marching order (each node accepted once, updated only from accepted nodes), so
the acceptance order is a topological order of the update graph: that is what makes the
reverse (adjoint) sweep of :func:`cell_objective` exact.  All sources march together; a node
takes the label of the source whose value reached it, and a two-point update only combines
nodes of one label (a node's value is then a value of its own generator's distance function).

Everything is written against per-triangle local 2-d coordinates ``loc`` (T, 3, 2): translated
parameter coordinates on planar and periodic meshes, an isometric unfolding of each triangle on
3-d surface meshes.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..tessellation.bvh import closest_point_triangle

FAR, TRIAL, ACCEPTED = 0, 1, 2
INF = np.inf

_jit = nb.njit(cache=True, nogil=True)


@nb.njit(cache=True, nogil=True, inline="always")
def _gauge(kind, s, g0, g1, g2, vx, vy):
    if kind == 0:
        q = g0 * vx * vx + 2.0 * g1 * vx * vy + g2 * vy * vy
        return math.sqrt(q) if q > 0.0 else 0.0
    ax = abs(vx)
    ay = abs(vy)
    if kind == 2:
        return ax + ay
    if kind == 3:
        return ax if ax > ay else ay
    m = ax if ax > ay else ay
    if m == 0.0:
        return 0.0
    return m * ((ax / m) ** s + (ay / m) ** s) ** (1.0 / s)


@nb.njit(cache=True, nogil=True)
def _gauge_grad(kind, s, g0, g1, g2, vx, vy):
    """A (sub)gradient of the gauge at v (zero at v = 0)."""
    if kind == 0:
        q = g0 * vx * vx + 2.0 * g1 * vx * vy + g2 * vy * vy
        if q <= 0.0:
            return 0.0, 0.0
        r = math.sqrt(q)
        return (g0 * vx + g1 * vy) / r, (g1 * vx + g2 * vy) / r
    sx = 1.0 if vx > 0 else (-1.0 if vx < 0 else 0.0)
    sy = 1.0 if vy > 0 else (-1.0 if vy < 0 else 0.0)
    if kind == 2:
        return sx, sy
    ax = abs(vx)
    ay = abs(vy)
    if kind == 3:
        if ax > ay:
            return sx, 0.0
        if ay > ax:
            return 0.0, sy
        return 0.5 * sx, 0.5 * sy
    m = ax if ax > ay else ay
    if m == 0.0:
        return 0.0, 0.0
    px = (ax / m) ** (s - 1.0)
    py = (ay / m) ** (s - 1.0)
    nrm = ((ax / m) ** s + (ay / m) ** s) ** ((s - 1.0) / s)
    return sx * px / nrm, sy * py / nrm


@nb.njit(cache=True, nogil=True, inline="always")
def _f2(kind, s, g0, g1, g2, ebx, eby, ex, ey, ua, ub, lam):
    return ub + lam * (ua - ub) + _gauge(kind, s, g0, g1, g2, ebx - lam * ex, eby - lam * ey)


@nb.njit(cache=True, nogil=True)
def _upd2(kind, s, g0, g1, g2, ebx, eby, ex, ey, ua, ub):
    """min over λ in [0, 1] of ub + λ (ua - ub) + ‖e_b - λ e‖ (e_b = X_i - X_b, e = X_a - X_b).

    Returns (value, λ).  The function is convex in λ: closed forms for the quadratic gauge,
    breakpoints for s = 1 and s = ∞, bisection on the derivative otherwise.
    """
    d = ua - ub
    if kind == 0:
        A = g0 * ex * ex + 2.0 * g1 * ex * ey + g2 * ey * ey
        B = g0 * ex * ebx + g1 * (ex * eby + ey * ebx) + g2 * ey * eby
        C = g0 * ebx * ebx + 2.0 * g1 * ebx * eby + g2 * eby * eby
        if A <= 0.0:
            lam = 0.0
        elif d * d >= A:
            lam = 0.0 if d > 0 else 1.0
        else:
            disc = A * C - B * B
            if disc < 0.0:
                disc = 0.0
            sd = math.sqrt(disc)
            sa = math.sqrt(A - d * d)
            lam = B / A - d * sd / (A * sa)
            if lam <= 0.0:
                lam = 0.0
            elif lam >= 1.0:
                lam = 1.0
            else:   # the minimum in closed form: ub + λ d + ‖e_b - λ e‖ at this λ
                return ub + (d * B + sd * sa) / A, lam
        return _f2(kind, s, g0, g1, g2, ebx, eby, ex, ey, ua, ub, lam), lam
    best = _f2(kind, s, g0, g1, g2, ebx, eby, ex, ey, ua, ub, 0.0)
    blam = 0.0
    v = _f2(kind, s, g0, g1, g2, ebx, eby, ex, ey, ua, ub, 1.0)
    if v < best:
        best = v
        blam = 1.0
    if kind == 2 or kind == 3:
        for c in range(2):
            if kind == 2:
                num = ebx if c == 0 else eby
                den = ex if c == 0 else ey
            else:
                num = ebx - eby if c == 0 else ebx + eby
                den = ex - ey if c == 0 else ex + ey
            if den != 0.0:
                lam = num / den
                if 0.0 < lam < 1.0:
                    v = _f2(kind, s, g0, g1, g2, ebx, eby, ex, ey, ua, ub, lam)
                    if v < best:
                        best = v
                        blam = lam
        return best, blam
    # general s: bisection on f'(λ) = d - ∇‖w‖·e, increasing in λ
    gx, gy = _gauge_grad(kind, s, g0, g1, g2, ebx, eby)
    if d - (gx * ex + gy * ey) >= 0.0:
        return best, blam
    gx, gy = _gauge_grad(kind, s, g0, g1, g2, ebx - ex, eby - ey)
    if d - (gx * ex + gy * ey) <= 0.0:
        return best, blam
    lo = 0.0
    hi = 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        gx, gy = _gauge_grad(kind, s, g0, g1, g2, ebx - mid * ex, eby - mid * ey)
        if d - (gx * ex + gy * ey) < 0.0:
            lo = mid
        else:
            hi = mid
    lam = 0.5 * (lo + hi)
    v = _f2(kind, s, g0, g1, g2, ebx, eby, ex, ey, ua, ub, lam)
    if v < best:
        best = v
        blam = lam
    return best, blam


@nb.njit(cache=True, nogil=True, inline="always")
def _component_update(kind, s, g0, g1, g2, lix, liy, lax, lay, lbx, lby, ua, ub, two):
    """One component of the Hamiltonian: the update of the node at ``li`` from the node at
    ``la`` (value ua) alone, or, with ``two``, from the edge to the node at ``lb`` (value ub).
    Returns (value, λ) (λ = 1: from ``la`` alone).  Scalars only (an array argument of an
    inlined helper is reference-counted on every call)."""
    if not two:   # the two-point update includes this endpoint (λ = 1)
        return ua + _gauge(kind, s, g0, g1, g2, lix - lax, liy - lay), 1.0
    return _upd2(kind, s, g0, g1, g2, lix - lbx, liy - lby, lax - lbx, lay - lby, ua, ub)


@nb.njit(cache=True, nogil=True, inline="always")
def _tri_update(kinds, svals, gm, gi, loc, t, ji, ja, jb, ua, ub, two):
    """The scheme's update of the node at position ``ji`` of triangle ``t`` from the node at
    ``ja`` (value ua) alone, or, with ``two``, from the edge to the node at ``jb`` (value ub):
    the minimum over the Hamiltonian's components.  Returns (value, λ) (λ = 1: from ``ja``
    alone)."""
    best = INF
    blam = 1.0
    for c in range(len(kinds)):
        v, lam = _component_update(kinds[c], svals[c], gm[c, gi, 0], gm[c, gi, 1], gm[c, gi, 2],
                                   loc[t, ji, 0], loc[t, ji, 1], loc[t, ja, 0], loc[t, ja, 1],
                                   loc[t, jb, 0], loc[t, jb, 1], ua, ub, two)
        if v < best:
            best = v
            blam = lam
    return best, blam


@nb.njit(cache=True, nogil=True, inline="always")
def _sift_up(heap, hkey, hpos, node, k, i):
    """Put ``node`` with key ``k`` at heap position ``i`` or above.  A 4-ary heap (children of
    ``i``: ``4 i + 1 .. 4 i + 4``; half the levels of a binary one) whose keys live beside the
    nodes, so comparisons read one contiguous array."""
    while i > 0:
        p = (i - 1) >> 2
        kp = hkey[p]
        if kp <= k:
            break
        pn = heap[p]
        heap[i] = pn
        hkey[i] = kp
        hpos[pn] = i
        i = p
    heap[i] = node
    hkey[i] = k
    hpos[node] = i


@nb.njit(cache=True, nogil=True, inline="always")
def _sift_down(heap, hkey, hpos, node, k, i, size):
    while True:
        c0 = 4 * i + 1
        if c0 >= size:
            break
        c = c0
        kc = hkey[c0]
        e = c0 + 4 if c0 + 4 < size else size
        for cc in range(c0 + 1, e):
            if hkey[cc] < kc:
                c = cc
                kc = hkey[cc]
        if kc >= k:
            break
        heap[i] = heap[c]
        hkey[i] = kc
        hpos[heap[i]] = i
        i = c
    heap[i] = node
    hkey[i] = k
    hpos[node] = i


@_jit
def march(tri, loc, star_ptr, star_tri, star_j, kinds, svals, gm, src_nodes, src_vals,
          src_labs, need, n_need, track, u, state, lab, pa, pb, pl, order, hpos, heap, hkey,
          touched):
    """Fast marching from several sources at once.

    ``star_j[q]`` is the position of node ``a`` in triangle ``star_tri[q]`` of its star.
    ``u``, ``state``, ``lab``, ``pa``, ``pb``, ``pl``, ``hpos`` must come in reset (inf, FAR, -1,
    -1, -1, 1, -1); ``heap`` and ``hkey`` are work space.  ``pa``, ``pb``, ``pl`` (each node's
    update stencil, for the reverse sweep) are written only with ``track``.  With ``n_need > 0``
    the march stops once every node with ``need > 0`` is accepted.  Returns (n_accepted,
    n_touched); ``order[:n_accepted]`` is the acceptance order, ``touched[:n_touched]`` every
    node whose state changed (for a cheap reset).
    """
    per_node = gm.shape[1] > 1
    nk = len(kinds)
    k0 = kinds[0] if nk > 0 else 0
    s0 = svals[0] if nk > 0 else 0.0
    hsize = 0
    nt = 0
    for q in range(len(src_nodes)):
        v = src_nodes[q]
        if src_vals[q] < u[v]:
            if state[v] == FAR:
                touched[nt] = v
                nt += 1
                state[v] = TRIAL
            u[v] = src_vals[q]
            lab[v] = src_labs[q]
            if track:
                pa[v] = -1
                pb[v] = -1
                pl[v] = 1.0
            if hpos[v] < 0:
                hsize += 1
                _sift_up(heap, hkey, hpos, v, u[v], hsize - 1)
            else:
                _sift_up(heap, hkey, hpos, v, u[v], hpos[v])
    nacc = 0
    remaining = n_need
    while hsize > 0:
        a = heap[0]
        hpos[a] = -1
        hsize -= 1
        if hsize > 0:
            _sift_down(heap, hkey, hpos, heap[hsize], hkey[hsize], 0, hsize)
        state[a] = ACCEPTED
        order[nacc] = a
        nacc += 1
        if n_need > 0 and need[a] > 0.0:
            remaining -= 1
            if remaining == 0:
                break
        ua = u[a]
        la = lab[a]
        for q in range(star_ptr[a], star_ptr[a + 1]):
            t = star_tri[q]
            ja = np.int64(star_j[q])
            for k in range(1, 3):
                ji = (ja + k) % 3
                i = tri[t, ji]
                if state[i] == ACCEPTED:
                    continue
                jb = 3 - ja - ji
                b = tri[t, jb]
                two = state[b] == ACCEPTED and lab[b] == la
                gi = i if per_node else 0
                if nk == 1:  # the usual case, without the arrays' reference counts
                    best, blam = _component_update(
                        k0, s0, gm[0, gi, 0], gm[0, gi, 1], gm[0, gi, 2], loc[t, ji, 0],
                        loc[t, ji, 1], loc[t, ja, 0], loc[t, ja, 1], loc[t, jb, 0],
                        loc[t, jb, 1], ua, u[b], two)
                else:
                    best, blam = _tri_update(kinds, svals, gm, gi, loc, t, ji, ja, jb, ua,
                                             u[b], two)
                if best < u[i]:
                    if state[i] == FAR:
                        touched[nt] = i
                        nt += 1
                        state[i] = TRIAL
                    u[i] = best
                    lab[i] = la
                    if track:
                        pa[i] = a
                        pb[i] = b if two else -1
                        pl[i] = blam
                    if hpos[i] < 0:
                        hsize += 1
                        _sift_up(heap, hkey, hpos, i, best, hsize - 1)
                    else:
                        _sift_up(heap, hkey, hpos, i, best, hpos[i])
    # nodes left in the heap after an early stop
    for q in range(hsize):
        hpos[heap[q]] = -1
    return nacc, nt


@_jit
def reset(touched, nt, u, state, lab, pa, pb, pl, abar):
    for q in range(nt):
        v = touched[q]
        u[v] = INF
        state[v] = FAR
        lab[v] = -1
        pa[v] = -1
        pb[v] = -1
        pl[v] = 1.0
        abar[v] = 0.0


@_jit
def cell_objective(tri, loc, star_ptr, star_tri, star_j, kinds, svals, gm, src_nodes,
                   src_vals, src_grad, need, n_need, power, u, state, lab, pa, pb, pl, order,
                   hpos, heap, hkey, touched, abar):
    """F(Y) = Σ_v need[v] u_Y(v)^power from one source Y (initial values ``src_vals`` at
    ``src_nodes`` with derivatives ``src_grad`` (S, D) with respect to Y), and its gradient
    by the reverse sweep.  Buffers are reset before returning."""
    labs = np.zeros(len(src_nodes), dtype=np.int64)
    nacc, nt = march(tri, loc, star_ptr, star_tri, star_j, kinds, svals, gm, src_nodes,
                     src_vals, labs, need, n_need, True, u, state, lab, pa, pb, pl, order, hpos,
                     heap, hkey, touched)
    D = src_grad.shape[1]
    grad = np.zeros(D)
    F = 0.0
    got = 0
    for idx in range(nacc):
        v = order[idx]
        w = need[v]
        if w > 0.0:
            got += 1
            uv = u[v]
            if power == 2.0:
                F += w * uv * uv
                abar[v] = 2.0 * w * uv
            else:
                F += w * uv ** power
                abar[v] = power * w * uv ** (power - 1.0) if uv > 0 else 0.0
    if got < n_need:
        reset(touched, nt, u, state, lab, pa, pb, pl, abar)
        return INF, grad
    for idx in range(nacc - 1, -1, -1):
        i = order[idx]
        g = abar[i]
        if g == 0.0:
            continue
        if pa[i] >= 0:
            abar[pa[i]] += pl[i] * g
            if pb[i] >= 0:
                abar[pb[i]] += (1.0 - pl[i]) * g
    for q in range(len(src_nodes)):
        v = src_nodes[q]
        if pa[v] == -1 and u[v] == src_vals[q]:
            for d in range(D):
                grad[d] += abar[v] * src_grad[q, d]
    reset(touched, nt, u, state, lab, pa, pb, pl, abar)
    return F, grad


@nb.njit(cache=True, nogil=True)
def _rings(tri, star_ptr, star_tri, t0, rings, mark):
    """The vertices of triangle ``t0`` and ``rings`` rings of neighbours around them, in
    breadth-first order, each with the node it was reached from and the triangle holding both
    (-1 for the vertices of ``t0``).  ``mark`` (N,) int8 must come in zero; it marks the nodes
    found (one look-up a candidate, so the search is linear in the nodes it visits) and is
    zero again on return."""
    cap = 64
    nodes = np.empty(cap, dtype=np.int64)
    parent = np.empty(cap, dtype=np.int64)
    via = np.empty(cap, dtype=np.int64)
    n = 0
    for j in range(3):
        v = tri[t0, j]
        if mark[v]:
            continue
        mark[v] = 1
        nodes[n] = v
        parent[n] = -1
        via[n] = -1
        n += 1
    lo = 0
    for _ in range(rings):
        hi = n
        for r0 in range(lo, hi):
            v = nodes[r0]
            for q in range(star_ptr[v], star_ptr[v + 1]):
                t = star_tri[q]
                for k in range(3):
                    w = tri[t, k]
                    if mark[w]:
                        continue
                    if n == cap:
                        cap *= 2
                        a = np.empty(cap, dtype=np.int64)
                        b = np.empty(cap, dtype=np.int64)
                        c = np.empty(cap, dtype=np.int64)
                        a[:n] = nodes[:n]
                        b[:n] = parent[:n]
                        c[:n] = via[:n]
                        nodes, parent, via = a, b, c
                    mark[w] = 1
                    nodes[n] = w
                    parent[n] = r0
                    via[n] = t
                    n += 1
        lo = hi
    for r in range(n):
        mark[nodes[r]] = 0
    return nodes[:n], parent[:n], via[:n]


#: barycentric slack of :func:`_segment_in_mesh` (a segment grazing a vertex or running along
#: an edge stays inside)
_SEG_EPS = 1e-9
#: triangles a segment may cross before :func:`_segment_in_mesh` gives up (and reports it
#: outside: the node is then left to the march)
_SEG_STEPS = 512


@nb.njit(cache=True, nogil=True, inline="always")
def _seg_interval(loc, t, px, py, vx, vy):
    """The parameters s in [0, 1] for which P + s v lies in triangle ``t`` (its local frame),
    with a slack of ``_SEG_EPS`` in barycentric coordinates: (lo, hi), empty when lo > hi."""
    x0 = loc[t, 0, 0]
    y0 = loc[t, 0, 1]
    e1x = loc[t, 1, 0] - x0
    e1y = loc[t, 1, 1] - y0
    e2x = loc[t, 2, 0] - x0
    e2y = loc[t, 2, 1] - y0
    det = e1x * e2y - e1y * e2x
    dx = px - x0
    dy = py - y0
    b1 = (dx * e2y - dy * e2x) / det
    b2 = (e1x * dy - e1y * dx) / det
    d1 = (vx * e2y - vy * e2x) / det
    d2 = (e1x * vy - e1y * vx) / det
    lo = 0.0
    hi = 1.0
    for j in range(3):
        if j == 0:
            b = 1.0 - b1 - b2
            d = -d1 - d2
        elif j == 1:
            b = b1
            d = d1
        else:
            b = b2
            d = d2
        if d > 0.0:
            s = (-_SEG_EPS - b) / d
            if s > lo:
                lo = s
        elif d < 0.0:
            s = (b + _SEG_EPS) / (-d)
            if s < hi:
                hi = s
        elif b < -_SEG_EPS:
            return 2.0, -1.0
    return lo, hi


@nb.njit(cache=True, nogil=True)
def _segment_in_mesh(tri, loc, star_ptr, star_tri, t0, yx, yy, vx, vy):
    """Whether the straight segment Y + s v, s in [0, 1], lies in the mesh (Y in triangle
    ``t0``; Y and v in ``t0``'s local frame).  A walk through the triangles the segment
    crosses: from the current triangle to the triangle sharing a vertex with it that holds the
    segment furthest on (vertex neighbours too, so that a segment through a vertex goes on);
    the segment leaves the mesh where no such triangle continues it.  The frames of
    neighbouring triangles differ by a translation (a period across a seam), found from the
    shared vertex."""
    t = t0
    ox = 0.0
    oy = 0.0
    lo, hi = _seg_interval(loc, t, yx, yy, vx, vy)
    if lo > 1e-12:   # Y not in t0 (cannot happen for a located point): no claim
        return False
    for _ in range(_SEG_STEPS):
        if hi >= 1.0 - 1e-12:
            return True
        best_t = -1
        best_hi = hi + 1e-12
        bx = 0.0
        by = 0.0
        for j in range(3):
            a = tri[t, j]
            for q in range(star_ptr[a], star_ptr[a + 1]):
                t2 = star_tri[q]
                if t2 == t:
                    continue
                j2 = 0
                if tri[t2, 1] == a:
                    j2 = 1
                elif tri[t2, 2] == a:
                    j2 = 2
                ox2 = ox + loc[t2, j2, 0] - loc[t, j, 0]
                oy2 = oy + loc[t2, j2, 1] - loc[t, j, 1]
                lo2, hi2 = _seg_interval(loc, t2, yx + ox2, yy + oy2, vx, vy)
                if lo2 <= hi + 1e-12 and hi2 > best_hi:
                    best_t = t2
                    best_hi = hi2
                    bx = ox2
                    by = oy2
        if best_t < 0:
            return False
        t = best_t
        hi = best_hi
        ox = bx
        oy = by
    return False


@nb.njit(cache=True, nogil=True, inline="always")
def _pos(tri, t, v):
    if tri[t, 0] == v:
        return 0
    if tri[t, 1] == v:
        return 1
    return 2


@_jit
def source_init_2d(tri, loc, star_ptr, star_tri, kinds, svals, gm, t0, b0, b1, b2, rings, mark,
                   bdist):
    """Initial values of the distance from Y = Σ b_j X_j (in triangle ``t0``) at the vertices of
    ``t0`` and at the nodes of ``rings`` rings of neighbours around them that Y sees (the
    straight segment Y-X_w lies in the mesh, :func:`_segment_in_mesh`; a node behind a
    re-entrant corner or a hole is left to the march): the gauge of X_w - Y (metric at the
    midpoint of Y and X_w), and its derivative with respect to Y.  The vectors X_w - Y are
    accumulated through triangle-local frames (so they are right across periodic seams).  Exact
    values near the source remove the largest error of fast marching (the wavefront is most
    curved there) and make the discrete distance a smoother function of Y.

    A per-node metric enters as the mean of its value at X_w and its linear interpolant at Y
    (g_Y = Σ b_j g(X_j)); the derivative includes that of g_Y with respect to Y (the
    barycentric coordinates' gradients), so it is the exact gradient of these values.
    ``mark`` is :func:`_rings`' work array; ``bdist`` (N,) lower bounds of the nodes' distances
    to the mesh's boundary (:attr:`TriMesh.boundary_distance`): a node closer to Y than Y is to
    the boundary is seen without the walk."""
    per_node = gm.shape[1] > 1
    C = len(kinds)
    yx = b0 * loc[t0, 0, 0] + b1 * loc[t0, 1, 0] + b2 * loc[t0, 2, 0]
    yy = b0 * loc[t0, 0, 1] + b1 * loc[t0, 1, 1] + b2 * loc[t0, 2, 1]
    nodes, parent, via = _rings(tri, star_ptr, star_tri, t0, rings, mark)
    n = len(nodes)
    vx = np.empty(n)
    vy = np.empty(n)
    for r in range(n):
        if parent[r] < 0:
            vx[r] = loc[t0, r, 0] - yx
            vy[r] = loc[t0, r, 1] - yy
        else:
            t = via[r]
            kw = _pos(tri, t, nodes[r])
            kv = _pos(tri, t, nodes[parent[r]])
            vx[r] = loc[t, kw, 0] - loc[t, kv, 0] + vx[parent[r]]
            vy[r] = loc[t, kw, 1] - loc[t, kv, 1] + vy[parent[r]]
    keep = np.ones(n, dtype=np.bool_)
    clear = -INF   # Y's distance to the boundary is at least this
    for r in range(3):
        c_ = bdist[nodes[r]] - math.sqrt(vx[r] * vx[r] + vy[r] * vy[r])
        if c_ > clear:
            clear = c_
    clear2 = clear * clear * (1.0 - 1e-12) if clear > 0.0 else 0.0
    for r in range(3, n):   # the vertices of t0 (the first three) see Y
        if vx[r] * vx[r] + vy[r] * vy[r] < clear2:
            continue
        keep[r] = _segment_in_mesh(tri, loc, star_ptr, star_tri, t0, yx, yy, vx[r], vy[r])
    # a per-node metric is taken at the midpoint of the segment Y-X_w (the mean of its values
    # at Y and X_w: O(r^3) accurate instead of O(r^2) for the metric frozen at one end)
    gy_ = np.zeros((C, 3))
    dgx = np.zeros((C, 3))   # d g_Y / d Y_x, d g_Y / d Y_y
    dgy = np.zeros((C, 3))
    if per_node:
        e1x = loc[t0, 1, 0] - loc[t0, 0, 0]
        e1y = loc[t0, 1, 1] - loc[t0, 0, 1]
        e2x = loc[t0, 2, 0] - loc[t0, 0, 0]
        e2y = loc[t0, 2, 1] - loc[t0, 0, 1]
        det = e1x * e2y - e1y * e2x
        # Y = X_0 + b1 e1 + b2 e2: grad b1 = (e2y, -e2x) / det, grad b2 = (-e1y, e1x) / det
        db1x = e2y / det
        db1y = -e2x / det
        db2x = -e1y / det
        db2y = e1x / det
        for c in range(C):
            for d in range(3):
                q0 = gm[c, tri[t0, 0], d]
                q1 = gm[c, tri[t0, 1], d]
                q2 = gm[c, tri[t0, 2], d]
                gy_[c, d] = b0 * q0 + b1 * q1 + b2 * q2
                dgx[c, d] = (q1 - q0) * db1x + (q2 - q0) * db2x
                dgy[c, d] = (q1 - q0) * db1y + (q2 - q0) * db2y
    nk = 0
    for r in range(n):
        if keep[r]:
            nk += 1
    out_nodes = np.empty(nk, dtype=np.int64)
    vals = np.empty(nk)
    grads = np.empty((nk, 2))
    i = 0
    for r in range(n):
        if not keep[r]:
            continue
        w = nodes[r]
        best = INF
        bgx = 0.0
        bgy = 0.0
        for c in range(C):
            if per_node:
                g0 = 0.5 * (gm[c, w, 0] + gy_[c, 0])
                g1 = 0.5 * (gm[c, w, 1] + gy_[c, 1])
                g2 = 0.5 * (gm[c, w, 2] + gy_[c, 2])
            else:
                g0 = gm[c, 0, 0]
                g1 = gm[c, 0, 1]
                g2 = gm[c, 0, 2]
            val = _gauge(kinds[c], svals[c], g0, g1, g2, vx[r], vy[r])
            if val < best:
                best = val
                gx, gy = _gauge_grad(kinds[c], svals[c], g0, g1, g2, vx[r], vy[r])
                bgx = -gx
                bgy = -gy
                if per_node and kinds[c] == 0 and val > 0.0:
                    # d sqrt(v' g v) / d g = (vx², 2 vx vy, vy²) / (2 val), g = (g_w + g_Y) / 2
                    cx = vx[r] * vx[r] / (4.0 * val)
                    cxy = vx[r] * vy[r] / (2.0 * val)
                    cy = vy[r] * vy[r] / (4.0 * val)
                    bgx += cx * dgx[c, 0] + cxy * dgx[c, 1] + cy * dgx[c, 2]
                    bgy += cx * dgy[c, 0] + cxy * dgy[c, 1] + cy * dgy[c, 2]
        out_nodes[i] = w
        vals[i] = best
        grads[i, 0] = bgx
        grads[i, 1] = bgy
        i += 1
    return out_nodes, vals, grads


@nb.njit(cache=True, nogil=True)
def _extend(v, k, tri, loc, star_ptr, star_tri, kinds, svals, gm, u, lab):
    """The value at node v of label k's distance, from v's k-labelled neighbours (one layer)."""
    per_node = gm.shape[1] > 1
    gi = v if per_node else 0
    best = INF
    for q in range(star_ptr[v], star_ptr[v + 1]):
        t = star_tri[q]
        jv = 0
        if tri[t, 1] == v:
            jv = 1
        elif tri[t, 2] == v:
            jv = 2
        for kk in range(1, 3):
            ja = (jv + kk) % 3
            a = tri[t, ja]
            if lab[a] != k:
                continue
            jb = 3 - jv - ja
            b = tri[t, jb]
            val, _ = _tri_update(kinds, svals, gm, gi, loc, t, jv, ja, jb, u[a], u[b],
                                 lab[b] == k)
            if val < best:
                best = val
    return best


@nb.njit(cache=True, nogil=True, inline="always")
def _lin(c, p):
    return c[0] * p[0] + c[1] * p[1] + c[2] * p[2]


@_jit
def partition(tri, loc, star_ptr, star_tri, kinds, svals, gm, u, lab, rho):
    """Split every triangle among the labels by the piecewise-linear minimum of the labels'
    distance interpolants, and integrate ρ φ_v over each piece.

    ``rho`` (N,) is the density times the area element at the nodes (interpolated linearly).
    Returns ``own`` (N,): ∫ ρ φ_v over the part of the star of v in v's own cell; the
    foreign entries ``(node, label, weight, value)`` for (node, cell) pairs across cell
    boundaries (``value`` the extended distance of that cell at the node); and the boundary
    entries ``(k, j, b_kj)`` with b_kj = ∫_{Γ_kj} ρ / |∇(u_k - u_j)| ds, the derivative of cell
    k's mass with respect to the weight of cell j (with the sign -), used by Newton's method on
    power-diagram weights.
    """
    N = len(u)
    T = len(tri)
    own = np.zeros(N)
    n_mixed = 0
    for t in range(T):
        l0 = lab[tri[t, 0]]
        if l0 != lab[tri[t, 1]] or l0 != lab[tri[t, 2]]:
            n_mixed += 1
    f_node = np.empty(9 * n_mixed, dtype=np.int64)
    f_lab = np.empty(9 * n_mixed, dtype=np.int64)
    f_w = np.empty(9 * n_mixed)
    f_val = np.empty(9 * n_mixed)
    b_k = np.empty(9 * n_mixed, dtype=np.int64)
    b_j = np.empty(9 * n_mixed, dtype=np.int64)
    b_v = np.empty(9 * n_mixed)
    nf = 0
    nb_ = 0
    P = np.empty((8, 3))
    E = np.empty(8, dtype=np.int64)
    Q = np.empty((8, 3))
    F = np.empty(8, dtype=np.int64)
    vals = np.empty((3, 3))
    labs = np.empty(3, dtype=np.int64)
    coef = np.empty(3)
    for t in range(T):
        v0 = tri[t, 0]
        v1 = tri[t, 1]
        v2 = tri[t, 2]
        x0 = loc[t, 0, 0]
        y0 = loc[t, 0, 1]
        e1x = loc[t, 1, 0] - x0
        e1y = loc[t, 1, 1] - y0
        e2x = loc[t, 2, 0] - x0
        e2y = loc[t, 2, 1] - y0
        det = e1x * e2y - e1y * e2x
        area = 0.5 * abs(det)
        rh0 = rho[v0]
        rh1 = rho[v1]
        rh2 = rho[v2]
        l0 = lab[v0]
        l1 = lab[v1]
        l2 = lab[v2]
        if l0 == l1 and l0 == l2:
            own[v0] += area * (2.0 * rh0 + rh1 + rh2) / 12.0
            own[v1] += area * (rh0 + 2.0 * rh1 + rh2) / 12.0
            own[v2] += area * (rh0 + rh1 + 2.0 * rh2) / 12.0
            continue
        # distinct labels
        nl = 0
        for j in range(3):
            lj = lab[tri[t, j]]
            found = False
            for r in range(nl):
                if labs[r] == lj:
                    found = True
            if not found:
                labs[nl] = lj
                nl += 1
        for r in range(nl):
            for j in range(3):
                v = tri[t, j]
                if lab[v] == labs[r]:
                    vals[r, j] = u[v]
                else:
                    vals[r, j] = _extend(v, labs[r], tri, loc, star_ptr, star_tri, kinds, svals,
                                         gm, u, lab)
        for r in range(nl):
            # the polygon of label r, in barycentric coordinates
            P[0, 0] = 1.0; P[0, 1] = 0.0; P[0, 2] = 0.0
            P[1, 0] = 0.0; P[1, 1] = 1.0; P[1, 2] = 0.0
            P[2, 0] = 0.0; P[2, 1] = 0.0; P[2, 2] = 1.0
            E[0] = -1; E[1] = -1; E[2] = -1
            m = 3
            for r2 in range(nl):
                if r2 == r or m == 0:
                    continue
                for j in range(3):
                    coef[j] = vals[r, j] - vals[r2, j]
                    if not np.isfinite(coef[j]):
                        coef[j] = 1e300 if vals[r, j] > vals[r2, j] else -1e300
                mm = 0
                for idx in range(m):
                    nx = (idx + 1) % m
                    fc = _lin(coef, P[idx])
                    fn = _lin(coef, P[nx])
                    if fc <= 0.0:
                        Q[mm, :] = P[idx]
                        F[mm] = E[idx]
                        mm += 1
                        if fn > 0.0:
                            s_ = fc / (fc - fn)
                            Q[mm, :] = P[idx] + s_ * (P[nx] - P[idx])
                            F[mm] = labs[r2]
                            mm += 1
                    elif fn <= 0.0:
                        s_ = fc / (fc - fn)
                        Q[mm, :] = P[idx] + s_ * (P[nx] - P[idx])
                        F[mm] = E[idx]
                        mm += 1
                m = mm
                for idx in range(m):
                    P[idx, :] = Q[idx]
                    E[idx] = F[idx]
            if m < 3:
                continue
            w0 = 0.0
            w1 = 0.0
            w2 = 0.0
            for idx in range(1, m - 1):
                # fan triangle (P0, P_idx, P_idx+1); reference area from (b1, b2)
                a1 = P[idx, 1] - P[0, 1]
                a2 = P[idx, 2] - P[0, 2]
                c1 = P[idx + 1, 1] - P[0, 1]
                c2 = P[idx + 1, 2] - P[0, 2]
                aphys = abs(a1 * c2 - a2 * c1) * area  # 2 |T| * (ref area = |det| / 2)
                for e in range(3):
                    if e == 0:
                        p_ = 0.5 * (P[0] + P[idx])
                    elif e == 1:
                        p_ = 0.5 * (P[idx] + P[idx + 1])
                    else:
                        p_ = 0.5 * (P[idx + 1] + P[0])
                    rr = (rh0 * p_[0] + rh1 * p_[1] + rh2 * p_[2]) * aphys / 3.0
                    w0 += rr * p_[0]
                    w1 += rr * p_[1]
                    w2 += rr * p_[2]
            for j in range(3):
                wj = w0 if j == 0 else (w1 if j == 1 else w2)
                v = tri[t, j]
                if lab[v] == labs[r]:
                    own[v] += wj
                elif wj > 0.0:
                    f_node[nf] = v
                    f_lab[nf] = labs[r]
                    f_w[nf] = wj
                    f_val[nf] = vals[r, j]
                    nf += 1
            # boundary pieces
            for idx in range(m):
                if E[idx] < 0:
                    continue
                nx = (idx + 1) % m
                r2 = 0
                for q in range(nl):
                    if labs[q] == E[idx]:
                        r2 = q
                dx = (P[nx, 1] - P[idx, 1]) * e1x + (P[nx, 2] - P[idx, 2]) * e2x
                dy = (P[nx, 1] - P[idx, 1]) * e1y + (P[nx, 2] - P[idx, 2]) * e2y
                length = math.sqrt(dx * dx + dy * dy)
                if length == 0.0:
                    continue
                f0 = vals[r, 0] - vals[r2, 0]
                f1 = vals[r, 1] - vals[r2, 1] - f0
                f2 = vals[r, 2] - vals[r2, 2] - f0
                # gradient: [e1; e2] g = [f1; f2]
                gx = (f1 * e2y - f2 * e1y) / det
                gy = (e1x * f2 - e2x * f1) / det
                gn = math.sqrt(gx * gx + gy * gy)
                if not (gn > 0.0) or not np.isfinite(gn):
                    continue
                pm = 0.5 * (P[idx] + P[nx])
                rm = rh0 * pm[0] + rh1 * pm[1] + rh2 * pm[2]
                b_k[nb_] = labs[r]
                b_j[nb_] = E[idx]
                b_v[nb_] = rm * length / gn
                nb_ += 1
    return (own, f_node[:nf].copy(), f_lab[:nf].copy(), f_w[:nf].copy(), f_val[:nf].copy(),
            b_k[:nb_].copy(), b_j[:nb_].copy(), b_v[:nb_].copy())


@_jit
def locate_candidates(loc, cand, y, period):
    """Best triangle among ``cand`` for the planar point ``y`` (periodic images): the first
    containing triangle, else the closest.

    Returns (triangle, b0, b1, b2, inside, squared distance)."""
    best_t = -1
    best_d = INF
    bb0 = bb1 = bb2 = 0.0
    for q in range(len(cand)):
        t = cand[q]
        cx = (loc[t, 0, 0] + loc[t, 1, 0] + loc[t, 2, 0]) / 3.0
        cy = (loc[t, 0, 1] + loc[t, 1, 1] + loc[t, 2, 1]) / 3.0
        yx = y[0]
        yy = y[1]
        if period[0] > 0:
            yx = cx + (yx - cx) - period[0] * np.round((yx - cx) / period[0])
        if period[1] > 0:
            yy = cy + (yy - cy) - period[1] * np.round((yy - cy) / period[1])
        e1x = loc[t, 1, 0] - loc[t, 0, 0]
        e1y = loc[t, 1, 1] - loc[t, 0, 1]
        e2x = loc[t, 2, 0] - loc[t, 0, 0]
        e2y = loc[t, 2, 1] - loc[t, 0, 1]
        dx = yx - loc[t, 0, 0]
        dy = yy - loc[t, 0, 1]
        det = e1x * e2y - e1y * e2x
        b1 = (dx * e2y - dy * e2x) / det
        b2 = (e1x * dy - e1y * dx) / det
        b0 = 1.0 - b1 - b2
        if b0 >= -1e-9 and b1 >= -1e-9 and b2 >= -1e-9:
            b0 = max(b0, 0.0)
            b1 = max(b1, 0.0)
            b2 = max(b2, 0.0)
            s = b0 + b1 + b2
            return t, b0 / s, b1 / s, b2 / s, True, 0.0
        u0, u1, u2 = closest_point_triangle(loc[t, 0, 0], loc[t, 0, 1], 0.0, loc[t, 1, 0],
                                            loc[t, 1, 1], 0.0, loc[t, 2, 0], loc[t, 2, 1], 0.0,
                                            yx, yy, 0.0)
        qx = u0 * loc[t, 0, 0] + u1 * loc[t, 1, 0] + u2 * loc[t, 2, 0]
        qy = u0 * loc[t, 0, 1] + u1 * loc[t, 1, 1] + u2 * loc[t, 2, 1]
        d = (qx - yx) ** 2 + (qy - yy) ** 2
        if d < best_d:
            best_d = d
            best_t = t
            bb0, bb1, bb2 = u0, u1, u2
    return best_t, bb0, bb1, bb2, False, best_d


@_jit
def source_init_3d(tri, pts, star_ptr, star_tri, t0, yx, yy, yz, rings, mark):
    """Euclidean (chord) distances from a point Y of triangle ``t0`` of a 3-d surface mesh to
    the vertices of ``t0`` and ``rings`` rings around them, with d/dY (``mark``: the work
    array of :func:`_rings`)."""
    nodes, _, _ = _rings(tri, star_ptr, star_tri, t0, rings, mark)
    n = len(nodes)
    vals = np.empty(n)
    grads = np.zeros((n, 3))
    for r in range(n):
        w = nodes[r]
        dx = pts[w, 0] - yx
        dy = pts[w, 1] - yy
        dz = pts[w, 2] - yz
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        vals[r] = d
        if d > 0:
            grads[r, 0] = -dx / d
            grads[r, 1] = -dy / d
            grads[r, 2] = -dz / d
    return nodes.copy(), vals, grads
