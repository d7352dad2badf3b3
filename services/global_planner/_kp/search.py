"""A* over the key-point graph (paper 2.3, Fig. 7).

One ``search`` call plans one query on the graph ``build.py`` made: the start and goal joined
to it (``scan.side_points``, or lazily by the expanded nodes), H optionally raised by
landmarks (``landmarks.py``), taut turns only (``prune``).

The steps that run once per query (goal side, start push, lazy goal scan, path trace) are
kernels of their own and take the argument tuples whole (inlining them, ``inline="always"``,
cost more compile time: numba types an inlined body again at each call site). Those that
run per expansion (lazy goal link, taut edge ranges) take single arrays and scalars and are
inlined, and the relaxation stays in the loop: passing the tuples to a kernel called per
expansion made the search up to twice as slow on random 256 x 256 grids (every array handed
over is reference counted), while unpacking them once at the top costs nothing measurable.

The arguments come grouped in plain tuples: numba's dispatcher types plain tuples of arrays
on its fast path, named tuples on a slower one (a call with five arrays: 1.7 against 4.4 us).

* ``graph``: ``(b, roles, lattice, rflat, nxy, ptr, cnt, pool_nb, pool_len, pool_d)``: the
  inflated grid, the key-point roles (2-D and flat), corners mode or not, node positions
  [cells] (N, 2) (a lookup is cheaper than the id division), and the edge pool: node ``u``'s
  edges are ``ptr[u]`` to ``ptr[u] + cnt[u]``, far node, length and offset (dx, dy), sorted by
  the pseudo-angle of the offset.
* ``state``: ``(g, parent, via, seen, closed, gstamp, gcost, gvia, hk, hv, path, stamp)``: the
  per-query arrays, reused from query to query (entries count only where their stamp
  array holds ``sv``), the heap ``hk, hv``, the path out and the scan stamps.
* ``start``, ``goal``: ``(ids, cost, via)``: the key points a query point joins, at what cost,
  and whether through its cell centre (``scan.side_points``); ``goal`` is empty when lazy.
* ``query``: ``(gx, gy, gcx, gcy, gcd, direct, hkind, hw, lazy, lazy_cap)``: the goal, its cell
  centre ``gcd`` away (``gcd < 0``: none), the cost of the start-goal connection that bypasses
  the graph (inf if none), H's kind and weight, and the lazy goal connection (below).
* ``marks``: ``(lm, lmg, sel)``: landmark distances (N, L), the landmarks' distances to the
  goal (L,) and the landmarks this query reads (``landmarks.landmark_bounds``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from services.core._line_kernels import segment_free

from .._kernels import heap_pop, heap_push, heuristic
from .common import QSX, QSY, pangle, taut_at
from .scan import side_points
from .shadows import scan_scratch

HEAP_FULL = -1  # a step's size result when the heap has no room left (the caller grows it)


@numba.njit(cache=True, inline="always")
def _h(hkind, dx, dy, lm, lmg, sel, v):
    """H of node ``v`` at offset (dx, dy) from the goal, raised by the landmarks ``sel``."""
    h = heuristic(hkind, dx, dy)
    for j in range(sel.shape[0]):
        k = sel[j]
        a = lmg[k]
        c = lm[v, k]
        if a == np.inf or c == np.inf:
            if a != c:
                return np.inf  # v and the goal lie in different components
            continue
        # only L -> goal minus L -> v: the graph distance to v over-estimates the true one
        # (its last edge must be tangent at v), which keeps this bound and never the reverse
        if a - c > h:
            h = a - c
    return h


@numba.njit(cache=True, inline="always")
def _first_angle_at(pool_d, a, b, t):
    """First edge in [a, b) (sorted by pseudo-angle) whose direction's pseudo-angle is >= t."""
    while a < b:
        m = (a + b) >> 1
        if pangle(float(pool_d[m, 0]), float(pool_d[m, 1])) < t:
            a = m + 1
        else:
            b = m
    return a


@numba.njit(cache=True)
def _mark_goal_side(ids, cost, vias, gstamp, gcost, gvia, sv):
    """Store the goal's key points ``ids`` with their costs to the goal, stamped ``sv``."""
    for k in range(ids.shape[0]):
        v = ids[k]
        gstamp[v] = sv
        gcost[v] = cost[k]
        gvia[v] = vias[k]


@numba.njit(cache=True)
def _trace(best_par, parent, via, path):
    """The path's nodes from ``best_par`` back to the start into ``path`` (goal side first):
    (count, start-side via flag of the first node)."""
    n = 0
    x = best_par
    sv_first = 0
    while x >= 0:
        path[n] = x
        n += 1
        sv_first = via[x]
        x = parent[x]
    return n, sv_first


@numba.njit(cache=True)
def _push_start(graph, state, start, query, marks, sv):
    """Open the start's key points (the virtual start's successors): the heap size, or HEAP_FULL."""
    _, _, _, _, nxy, _, _, _, _, _ = graph
    g, parent, via, seen, _, _, _, _, hk, hv, _, _ = state
    ids, cost, vias = start
    gx, gy, _, _, _, _, hkind, hw, _, _ = query
    lm, lmg, sel = marks
    size = 0
    for k in range(ids.shape[0]):
        v = ids[k]
        if seen[v] != sv or cost[k] < g[v]:
            seen[v] = sv
            g[v] = cost[k]
            parent[v] = -1
            via[v] = vias[k]
            if size >= hk.shape[0]:
                return HEAP_FULL
            key = g[v] + hw * _h(hkind, gx - nxy[v, 0], gy - nxy[v, 1], lm, lmg, sel, v)
            size = heap_push(hk, hv, size, key, v)
    return size


@numba.njit(cache=True)
def _scan_goal(graph, state, query, sv, scan_sv):
    """The lazy search's switch: scan the goal once and store its key points' goal costs
    (``side_points`` with scan stamps ``scan_sv + 1``, ``+ 2``; ``path`` is its scratch)."""
    b, roles, lattice, _, nxy, _, _, _, _, _ = graph
    _, _, _, _, _, gstamp, gcost, gvia, _, _, path, stamp = state
    gx, gy, gcx, gcy, gcd, _, _, _, _, _ = query
    lo, hi, gl, gh = scan_scratch()
    gi, gk, gv, _ = side_points(b, roles, lattice, gx, gy, gcx, gcy, gcd >= 0.0, path, stamp, scan_sv,
                                lo, hi, gl, gh, nxy)
    _mark_goal_side(gi, gk, gv, gstamp, gcost, gvia, sv)


@numba.njit(cache=True, inline="always")
def _lazy_goal_link(b, ru, ux, uy, gu, best, gx, gy, gcx, gcy, gcd):
    """A lazy search's link from node ``u`` (role ``ru``, at ``ux, uy``, reached at ``gu``) to
    the goal: (cost, via-centre flag), inf if none cheaper than ``best``. The straight line
    (tangent at ``u``, as the goal's scan would accept it, then the exact check on ``b``) or,
    when ``gcd >= 0`` (cells, paper), the line to the goal's cell centre ``gcd`` from the goal."""
    cand = np.inf
    cvia = 0
    c = gu + math.sqrt((gx - ux) ** 2 + (gy - uy) ** 2)
    if c < best and taut_at(ru, gx - ux, gy - uy) and segment_free(b, ux, uy, gx, gy):
        cand = c
    if gcd >= 0.0:
        c = gu + math.sqrt((gcx - ux) ** 2 + (gcy - uy) ** 2) + gcd
        ok = c < min(best, cand) and taut_at(ru, gcx - ux, gcy - uy)
        if ok and segment_free(b, ux, uy, gcx, gcy):
            cand = c
            cvia = 1
    return cand, cvia


@numba.njit(cache=True, inline="always")
def _taut_ranges(u, pu, rflat, nxy, pool_d, p0, p1, rs, re, wlo, whi):
    """The edges of ``u`` (pool ``[p0, p1)``) a taut path entering from ``pu`` may leave by.

    Returns ``(nr, dix, diy, left, right)``: the edge ranges ``[rs[k], re[k])``, the incoming
    direction and which turns (left: cross > 0) wrap one of ``u``'s obstacles; the caller
    applies that exact test to each edge of the ranges. Long lists are narrowed to the
    pseudo-angle windows of the taut turns by binary search (obstacle quadrant k spans
    pseudo-angles (k, k + 1): a taut turn around it stays in the incoming direction's
    quadrant, up to the obstacle's near side); short ones are not (the test alone is cheaper).
    """
    rs[0] = p0
    re[0] = p1
    ux, uy = (nxy[u, 0], nxy[u, 1])
    qx, qy = (nxy[pu, 0], nxy[pu, 1])
    dix = ux - qx
    diy = uy - qy
    ru = rflat[u]
    left = False
    right = False
    for k in range(4):
        if ru & (1 << k):
            a = dix * QSY[k] - diy * QSX[k]
            if a > 0.0:
                left = True
            elif a < 0.0:
                right = True
    if not (ru < 16 and p1 - p0 > 12):
        return 1, dix, diy, left, right
    pin = pangle(dix, diy)
    nwin = 0
    for k in range(4):
        if ru & (1 << k):
            a = dix * QSY[k] - diy * QSX[k]
            if a > 0.0:
                lo = pin
                hi = float(k)
            elif a < 0.0:
                lo = float((k + 1) & 3)
                hi = pin
            else:
                continue
            if hi < lo:
                hi += 4.0
            wlo[nwin] = lo
            whi[nwin] = min(hi, 4.0)
            nwin += 1
            if hi + 1e-9 >= 4.0:  # the window wraps past +x
                wlo[nwin] = 0.0
                whi[nwin] = hi - 4.0
                nwin += 1
    if nwin == 0:  # straight on only
        wlo[0] = pin
        whi[0] = pin
        nwin = 1
    for k in range(1, nwin):  # sort the windows by their lower end
        x0 = wlo[k]
        x1 = whi[k]
        c = k
        while c > 0 and wlo[c - 1] > x0:
            wlo[c] = wlo[c - 1]
            whi[c] = whi[c - 1]
            c -= 1
        wlo[c] = x0
        whi[c] = x1
    nr = 0
    k = 0
    while k < nwin:  # merged windows -> edge ranges (binary search)
        lo = wlo[k]
        hi = whi[k]
        k += 1
        while k < nwin and wlo[k] <= hi + 2e-9:
            hi = max(hi, whi[k])
            k += 1
        a = _first_angle_at(pool_d, p0, p1, lo - 1e-9)
        z = _first_angle_at(pool_d, a, p1, hi + 1e-9)
        if z > a:
            rs[nr] = a
            re[nr] = z
            nr += 1
    return nr, dix, diy, left, right


@numba.njit(cache=True)
def search(graph, state, start, goal, query, marks, prune, sv, scan_sv):
    """A* over the key-point graph (paper 2.3, Fig. 7): G Euclidean (eq. 2), H by ``hkind`` (eq. 3).

    The argument tuples are described in the module doc; ``sv`` is this query's stamp.
    Virtual start: its successors are the ``start`` key points at their costs; the ``goal``
    key points reach the goal at theirs; ``direct`` is the start-goal cost outside the graph.
    Returns (status, expanded, path length in ``path`` ids, goal-side via flag, start-side via
    flag of the first node): status 1 found, 0 no path, -1 heap full (caller grows it and
    retries).

    ``prune``: only follow edges that turn around the node's own obstacle (a shortest path
    is taut: it bends toward the corner it wraps, never away from it). Exact for an admissible
    heuristic in corners mode; the caller re-runs without it if it finds nothing.

    ``marks``: H is raised to max over the landmarks ``sel`` of (lmg - lm[v, :]) (the triangle
    inequality, still admissible and consistent: a maximum of consistent bounds), used with
    the Euclidean heuristic only; an empty ``sel`` disables it.

    ``lazy``: ``goal`` is not given; instead each expanded node tests its own line to the goal
    (tangent at the node, as the goal's scan would accept it, then the exact line check on
    ``b``) and, when ``gcd >= 0``, to the goal cell's centre ``(gcx, gcy)``, which lies ``gcd``
    from the goal. Only expanded nodes are ever connected, so this gives the same goal costs
    as a scan from the goal, at the price of a line check per expansion that could still
    improve the best cost (most stop within a few cells) instead of a scan of the goal's whole
    visible area.

    ``lazy_cap``: after this many expansions a lazy search scans the goal (``side_points``
    with ``roles``, ``stamp`` and scan stamps ``scan_sv + 1``, ``+ 2``; ``path`` is its scratch
    until the end) and reads the goal costs of the nodes it expands from then on from it: the
    same costs, so the same result; the line checks of a long lazy search cost more than one
    scan of the goal (random512 cells: 2 ms of line checks against a 50 us scan).

    ``hw`` >= 1 weights H in the queue's key (weighted A*, nodes not reopened): with the
    Euclidean heuristic the path found is at most ``hw`` times the shortest one (Likhachev,
    Gordon and Thrun, ARA*, 2003: a consistent H keeps that bound without re-expansions);
    ``hw = 1`` is plain A*.
    """
    b, _, _, rflat, nxy, ptr, cnt, pool_nb, pool_len, pool_d = graph
    g, parent, via, seen, closed, gstamp, gcost, gvia, hk, hv, path, _ = state
    gx, gy, gcx, gcy, gcd, direct, hkind, hw, lazy, lazy_cap = query
    lm, lmg, sel = marks
    expanded = 0
    best = direct
    best_par = -1
    best_via = 0
    rs = np.empty(8, dtype=np.int64)  # the edge ranges of a taut turn (``_taut_ranges``)
    re = np.empty(8, dtype=np.int64)
    wlo = np.empty(8, dtype=np.float64)
    whi = np.empty(8, dtype=np.float64)
    _mark_goal_side(goal[0], goal[1], goal[2], gstamp, gcost, gvia, sv)
    size = _push_start(graph, state, start, query, marks, sv)
    if size == HEAP_FULL:
        return -1, expanded, 0, 0, 0
    goal_id = -2
    if best < np.inf:
        size = heap_push(hk, hv, size, best, goal_id)
    while size > 0:
        f = hk[0]
        u = hv[0]
        size = heap_pop(hk, hv, size)
        if u == goal_id:
            if f > best:
                continue
            n, sv_first = _trace(best_par, parent, via, path)  # goal <- best_par <- ... <- start
            return 1, expanded, n, best_via, sv_first
        if closed[u] == sv:
            continue
        closed[u] = sv
        expanded += 1
        if lazy and expanded > lazy_cap:  # a long search: scan the goal once from now on
            _scan_goal(graph, state, query, sv, scan_sv)
            lazy = False
        gu = g[u]
        if lazy:
            cand, cvia = _lazy_goal_link(b, rflat[u], nxy[u, 0], nxy[u, 1], gu, best, gx, gy, gcx, gcy, gcd)
        elif gstamp[u] == sv:
            cand, cvia = gu + gcost[u], gvia[u]
        else:
            cand, cvia = np.inf, 0
        if cand < best:
            best = cand
            best_par = u
            best_via = cvia
            if size >= hk.shape[0]:
                return -1, expanded, 0, 0, 0
            size = heap_push(hk, hv, size, cand, goal_id)
        p0 = ptr[u]
        p1 = p0 + cnt[u]
        turn = prune and parent[u] >= 0
        if turn:
            nr, dix, diy, left, right = _taut_ranges(u, parent[u], rflat, nxy, pool_d, p0, p1,
                                                     rs, re, wlo, whi)
        else:
            nr, dix, diy, left, right = 1, 0.0, 0.0, False, False
            rs[0] = p0
            re[0] = p1
        for ri in range(nr):  # relax u's edges
            for e in range(rs[ri], re[ri]):
                if turn:  # the taut test first: it reads the pool only, not the far node
                    dox = float(pool_d[e, 0])
                    doy = float(pool_d[e, 1])
                    cr = dix * doy - diy * dox
                    if cr == 0.0:
                        if dix * dox + diy * doy <= 0.0:
                            continue
                    elif not (left if cr > 0.0 else right):
                        continue
                v = pool_nb[e]
                if rflat[v] == 0 or closed[v] == sv:
                    continue
                ng = gu + pool_len[e]
                if seen[v] != sv or ng < g[v]:
                    seen[v] = sv
                    g[v] = ng
                    parent[v] = u
                    if size >= hk.shape[0]:
                        return -1, expanded, 0, 0, 0
                    key = ng + hw * _h(hkind, gx - nxy[v, 0], gy - nxy[v, 1], lm, lmg, sel, v)
                    size = heap_push(hk, hv, size, key, v)
    if best < np.inf:  # only the direct connection was left in the heap
        n, sv_first = _trace(best_par, parent, via, path)
        return 1, expanded, n, best_via, sv_first
    return 0, expanded, 0, 0, 0
