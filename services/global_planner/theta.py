"""Theta* (Daniel, Nash, Koenig, Felner 2010): any-angle A* on the 8-connected grid of cell centres.

The comparator for the paper's unnamed "Reference [18]". Nodes are free cells, moves go to
the 8 neighbours without cutting corners (a diagonal step needs both orthogonal neighbours
free). When a neighbour ``v`` of the expanded cell ``u`` is in line of sight of ``u``'s
parent, ``v`` takes that parent directly (path 2 of the paper: G = G(parent) + |parent v|),
otherwise ``u`` (path 1). The line of sight is the conservative check of ``los.py``. G is
Euclidean; H Euclidean by default (``manhattan`` and ``octile`` are accepted too).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from services.core._line_kernels import segment_free

from ._kernels import HEURISTICS, heap_pop, heap_push, heap_reserve, heuristic
from .errors import NoPath

__all__ = ["theta_star"]

_DI = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_DJ = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)


@numba.njit(cache=True)
def _theta_kernel(b, si, sj, gi, gj, hkind):
    """Returns (path cell ids goal -> start, expanded); empty path when the goal is unreachable."""
    h, w = b.shape
    n = h * w
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    cap = 1024
    hk = np.empty(cap, dtype=np.float64)
    hv = np.empty(cap, dtype=np.int64)
    s = sj * w + si
    goal = gj * w + gi
    g[s] = 0.0
    parent[s] = s
    size = heap_push(hk, hv, 0, heuristic(hkind, gi - si, gj - sj), s)
    expanded = 0
    found = False
    while size > 0:
        u = hv[0]
        size = heap_pop(hk, hv, size)
        if closed[u]:
            continue
        closed[u] = True
        expanded += 1
        if u == goal:
            found = True
            break
        ui = u % w
        uj = u // w
        p = parent[u]
        pi = p % w
        pj = p // w
        for k in range(8):
            vi = ui + _DI[k]
            vj = uj + _DJ[k]
            if vi < 0 or vj < 0 or vi >= w or vj >= h or b[vj, vi]:
                continue
            if k >= 4 and (b[uj, vi] or b[vj, ui]):
                continue  # no corner cutting
            v = vj * w + vi
            if closed[v]:
                continue
            if p != u and segment_free(b, pi + 0.5, pj + 0.5, vi + 0.5, vj + 0.5):
                cand = g[p] + math.sqrt((vi - pi) ** 2 + (vj - pj) ** 2)
                par = p
            else:
                cand = g[u] + (1.4142135623730951 if k >= 4 else 1.0)
                par = u
            if cand < g[v]:
                g[v] = cand
                parent[v] = par
                hk, hv = heap_reserve(hk, hv, size)
                size = heap_push(hk, hv, size, cand + heuristic(hkind, gi - vi, gj - vj), v)
    if not found:
        return np.empty(0, dtype=np.int64), expanded
    m = 1
    x = goal
    while x != s:
        x = parent[x]
        m += 1
    path = np.empty(m, dtype=np.int64)
    x = goal
    for k in range(m):
        path[k] = x
        x = parent[x]
    return path, expanded


def theta_star(blocked: np.ndarray, start_ij: tuple[int, int], goal_ij: tuple[int, int],
               heuristic: str = "euclidean") -> tuple[np.ndarray, int]:
    """Theta* from cell ``start_ij`` to cell ``goal_ij`` (``(i, j)``) on ``blocked[j, i]``.

    Returns ``(points, expanded)``: (N, 2) cell-centre points [cells] from start to goal, and
    the nodes expanded. Raises ``NoPath`` when the goal cannot be reached, ``ValueError`` on
    bad input (unknown heuristic, cells outside the grid or blocked).
    """
    if heuristic not in HEURISTICS:
        raise ValueError(f"unknown heuristic {heuristic!r}; expected one of {', '.join(HEURISTICS)}")
    b = np.ascontiguousarray(blocked, dtype=bool)
    if b.ndim != 2:
        raise ValueError(f"blocked must be a 2-D array, got shape {b.shape}")
    h, w = b.shape
    for name, (i, j) in (("start", start_ij), ("goal", goal_ij)):
        if not (0 <= i < w and 0 <= j < h):
            raise ValueError(f"{name} cell ({i}, {j}) lies outside the {w} x {h} grid")
        if b[j, i]:
            raise ValueError(f"{name} cell ({i}, {j}) is blocked")
    (si, sj), (gi, gj) = (int(start_ij[0]), int(start_ij[1])), (int(goal_ij[0]), int(goal_ij[1]))
    path, expanded = _theta_kernel(b, si, sj, gi, gj, HEURISTICS[heuristic])
    if len(path) == 0:
        raise NoPath(f"no path from cell ({si}, {sj}) to cell ({gi}, {gj}) ({expanded} cells expanded)")
    ids = path[::-1]
    pts = np.stack([ids % w + 0.5, ids // w + 0.5], axis=-1)
    return pts, int(expanded)
