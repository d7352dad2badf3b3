"""A* over the key-point graph (paper 2.3, Fig. 7).

One ``search`` call plans one query on the graph ``build.py`` made: the start and goal joined
to it (``scan.side_points``, or lazily by the expanded nodes), H optionally raised by
landmarks (``landmarks.py``), taut turns only (``prune``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._kernels import heap_pop, heap_push, heuristic, segment_free
from .common import QSX, QSY, pangle, taut_at
from .scan import side_points
from .shadows import scan_scratch


@numba.njit(cache=True, inline="always")
def _h(hkind, dx, dy, lm, lmg, sel, v):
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
def search(
    rflat,
    w,
    lattice,
    ptr,
    cnt,
    pool_nb,
    pool_len,
    pool_d,
    s_ids,
    s_cost,
    s_via,
    g_ids,
    g_cost,
    g_via,
    direct,
    direct_via,
    gx,
    gy,
    hkind,
    g,
    parent,
    via,
    seen,
    closed,
    gstamp,
    gcost,
    gvia,
    sv,
    hk,
    hv,
    path,
    prune,
    lm,
    lmg,
    sel,
    nxy,
    b,
    lazy,
    gcx,
    gcy,
    gcd,
    hw,
    lazy_cap,
    roles,
    stamp,
    scan_sv,
):
    """A* over the key-point graph (paper 2.3, Fig. 7): G Euclidean (eq. 2), H by ``hkind`` (eq. 3).

    Virtual start: its successors are ``s_ids`` at ``s_cost``; ``g_ids`` reach the goal at
    ``g_cost``; ``direct`` (inf if none) is the start-goal cost. Returns (status, expanded,
    path length in ``path`` ids, goal-side via flag, start-side via flag of the first node):
    status 1 found, 0 no path, -1 heap full (caller grows it and retries).

    ``prune``: only follow edges that turn around the node's own obstacle (a shortest path
    is taut: it bends toward the corner it wraps, never away from it). Exact for an admissible
    heuristic in corners mode; the caller re-runs without it if it finds nothing.

    ``nxy`` (N, 2): node positions [cells] (a lookup is cheaper than the id division).
    ``lm`` (N, L) graph distances from L landmarks and ``lmg`` (L,) their distances to the
    goal: H is raised to max over the landmarks ``sel`` of (lmg - lm[v, :]) (the triangle
    inequality, still admissible and consistent: a maximum of consistent bounds), used with
    the Euclidean heuristic only; an empty ``sel`` disables it.

    ``lazy``: ``g_ids`` is not given; instead each expanded node tests its own line to the goal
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
    size = 0
    expanded = 0
    best = direct
    best_par = -1
    best_via = direct_via
    rs = np.empty(8, dtype=np.int64)
    re = np.empty(8, dtype=np.int64)
    wlo = np.empty(8, dtype=np.float64)
    whi = np.empty(8, dtype=np.float64)
    for k in range(g_ids.shape[0]):
        v = g_ids[k]
        gstamp[v] = sv
        gcost[v] = g_cost[k]
        gvia[v] = g_via[k]
    for k in range(s_ids.shape[0]):
        v = s_ids[k]
        if seen[v] != sv or s_cost[k] < g[v]:
            seen[v] = sv
            g[v] = s_cost[k]
            parent[v] = -1
            via[v] = s_via[k]
            vx, vy = (nxy[v, 0], nxy[v, 1])
            if size >= hk.shape[0]:
                return -1, expanded, 0, 0, 0
            size = heap_push(hk, hv, size, g[v] + hw * _h(hkind, gx - vx, gy - vy, lm, lmg, sel, v), v)
    goal = -2
    if best < np.inf:
        size = heap_push(hk, hv, size, best, goal)
    while size > 0:
        f = hk[0]
        u = hv[0]
        size = heap_pop(hk, hv, size)
        if u == goal:
            if f > best:
                continue
            # reconstruct: goal <- best_par <- ... <- start
            n = 0
            x = best_par
            sv_first = 0
            while x >= 0:
                path[n] = x
                n += 1
                sv_first = via[x]
                x = parent[x]
            return 1, expanded, n, best_via, sv_first
        if closed[u] == sv:
            continue
        closed[u] = sv
        expanded += 1
        if lazy and expanded > lazy_cap:  # a long search: scan the goal once from now on
            lo_, hi_, gl_, gh_ = scan_scratch()
            gi, gk, gv, _ = side_points(
                b, roles, lattice, gx, gy, gcx, gcy, gcd >= 0.0, path, stamp, scan_sv, lo_, hi_, gl_, gh_, nxy
            )
            for k in range(gi.shape[0]):
                v = gi[k]
                gstamp[v] = sv
                gcost[v] = gk[k]
                gvia[v] = gv[k]
            lazy = False
        gu = g[u]
        # u's own connection to the goal: straight, or (cells, paper) through the goal's cell centre
        cand = np.inf
        cvia = 0
        if lazy:
            ux, uy = (nxy[u, 0], nxy[u, 1])
            ru = rflat[u]
            c = gu + math.sqrt((gx - ux) ** 2 + (gy - uy) ** 2)
            if c < best and taut_at(ru, gx - ux, gy - uy) and segment_free(b, ux, uy, gx, gy):
                cand = c
            if gcd >= 0.0:
                c = gu + math.sqrt((gcx - ux) ** 2 + (gcy - uy) ** 2) + gcd
                ok = c < min(best, cand) and taut_at(ru, gcx - ux, gcy - uy)
                if ok and segment_free(b, ux, uy, gcx, gcy):
                    cand = c
                    cvia = 1
        elif gstamp[u] == sv:
            cand = gu + gcost[u]
            cvia = gvia[u]
        if cand < best:
            best = cand
            best_par = u
            best_via = cvia
            if size >= hk.shape[0]:
                return -1, expanded, 0, 0, 0
            size = heap_push(hk, hv, size, cand, goal)
        p0 = ptr[u]
        p1 = p0 + cnt[u]
        turn = prune and parent[u] >= 0
        dix = 0.0
        diy = 0.0
        left = False  # turning left (cross > 0) wraps one of u's obstacles
        right = False
        nr = 1  # edges looked at: the ranges [rs[k], re[k])
        rs[0] = p0
        re[0] = p1
        if turn:
            ux, uy = (nxy[u, 0], nxy[u, 1])
            qx, qy = (nxy[parent[u], 0], nxy[parent[u], 1])
            dix = ux - qx
            diy = uy - qy
            ru = rflat[u]
            for k in range(4):
                if ru & (1 << k):
                    a = dix * QSY[k] - diy * QSX[k]
                    if a > 0.0:
                        left = True
                    elif a < 0.0:
                        right = True
            if ru < 16 and p1 - p0 > 12:  # short lists: the exact test alone is cheaper
                # obstacle quadrant k spans pseudo-angles (k, k + 1): a taut turn around it
                # stays in the incoming direction's quadrant, up to the obstacle's near side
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
        for ri in range(nr):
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
                    vx, vy = (nxy[v, 0], nxy[v, 1])
                    if size >= hk.shape[0]:
                        return -1, expanded, 0, 0, 0
                    size = heap_push(hk, hv, size, ng + hw * _h(hkind, gx - vx, gy - vy, lm, lmg, sel, v), v)
    if best < np.inf:  # only the direct connection was left in the heap
        n = 0
        x = best_par
        sv_first = 0
        while x >= 0:
            path[n] = x
            n += 1
            sv_first = via[x]
            x = parent[x]
        return 1, expanded, n, best_via, sv_first
    return 0, expanded, 0, 0, 0
