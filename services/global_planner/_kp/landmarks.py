"""Landmarks: graph distances from a few far-apart nodes, which sharpen the search's H.

Built once per map (``landmark_distances``); a query picks the landmarks with the best
bounds (``landmark_bounds``). ``grid_detour`` tells whether the map is worth it.
"""

from __future__ import annotations

import numba
import numpy as np

from .._kernels import heap_pop, heap_push, heap_reserve


@numba.njit(cache=True)
def grid_detour(b, si, sj):
    """Mean detour of the free space seen from cell (si, sj): the sum of 4-connected
    breadth-first distances to every reachable free cell over the sum of their Manhattan
    distances (1.0: obstacles force no detour at all). A cheap test of whether graph
    distances can sharpen the straight-line heuristic (landmarks)."""
    h = b.shape[0]
    w = b.shape[1]
    d = np.full(h * w, -1, dtype=np.int64)
    q = np.empty(h * w, dtype=np.int64)
    d[sj * w + si] = 0
    q[0] = sj * w + si
    a = 0
    z = 1
    walked = 0
    straight = 0
    while a < z:
        c = q[a]
        a += 1
        j = c // w
        i = c % w
        walked += d[c]
        straight += abs(i - si) + abs(j - sj)
        for k in range(4):
            ii = i + (1 if k == 0 else -1 if k == 1 else 0)
            jj = j + (1 if k == 2 else -1 if k == 3 else 0)
            if 0 <= ii < w and 0 <= jj < h and not b[jj, ii] and d[jj * w + ii] < 0:
                d[jj * w + ii] = d[c] + 1
                q[z] = jj * w + ii
                z += 1
    if straight == 0:
        return 1.0
    return walked / straight


@numba.njit(cache=True, nogil=True)
def landmark_distances(ptr, cnt, pool_nb, pool_len, rflat, sources):
    """Dijkstra over the key-point graph from each source node: (L, N) distances."""
    n = ptr.shape[0]
    out = np.full((sources.shape[0], n), np.inf)
    cap = 1 << 16
    for li in range(sources.shape[0]):
        d = out[li]
        done = np.zeros(n, dtype=np.bool_)
        hk = np.empty(cap, dtype=np.float64)
        hv = np.empty(cap, dtype=np.int64)
        d[sources[li]] = 0.0
        size = heap_push(hk, hv, 0, 0.0, sources[li])
        while size > 0:
            u = hv[0]
            size = heap_pop(hk, hv, size)
            if done[u]:
                continue
            done[u] = True
            du = d[u]
            for e in range(ptr[u], ptr[u] + cnt[u]):
                v = pool_nb[e]
                if rflat[v] == 0 or done[v]:
                    continue
                nd = du + pool_len[e]
                if nd < d[v]:
                    d[v] = nd
                    hk, hv = heap_reserve(hk, hv, size)
                    size = heap_push(hk, hv, size, nd, v)
    return out


@numba.njit(cache=True, inline="always")
def _landmarks_via(lm, ids, cost):
    """(L,) distance from each landmark to a query point through its key points ``ids``."""
    nl = lm.shape[1]
    out = np.full(nl, np.inf)
    for k in range(ids.shape[0]):
        v = ids[k]
        for j in range(nl):
            c = lm[v, j] + cost[k]
            if c < out[j]:
                out[j] = c
    return out


@numba.njit(cache=True)
def landmark_bounds(lm, g_ids, g_cost, s_ids, s_cost, active):
    """The landmarks a query reads: (``lmg`` (L,) landmark -> goal through the goal's visible
    key points, ``sel``: the ``active`` landmarks with the best lower bounds on the
    start-goal distance, ``d(L, goal) - d(L, start)``, ties in landmark order)."""
    nl = lm.shape[1]
    lmg = _landmarks_via(lm, g_ids, g_cost)
    lms = _landmarks_via(lm, s_ids, s_cost)
    key = np.empty(nl, dtype=np.float64)
    for j in range(nl):
        finite = lmg[j] < np.inf and lms[j] < np.inf
        key[j] = -(lmg[j] - lms[j]) if finite else np.inf
    order = np.argsort(key, kind="mergesort")
    return lmg, order[: min(active, nl)].copy()
