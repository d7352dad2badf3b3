"""Traditional A* on the 8-connected grid (paper 1.2), with a numba kernel for the hot loop.

The search, as the paper describes it (Fig. 3) and as ``astar_python`` writes it plainly:

* ``F(n) = G(n) + H(n)`` (eq. 1); ``G`` accumulates Euclidean step lengths (eq. 2): 1 for an
  orthogonal step, sqrt(2) for a diagonal one; ``H`` is Manhattan by default (eq. 3), or
  Euclidean, or octile (``max + (sqrt 2 - 1) min``).
* Children are the 8 neighbours (Fig. 2) that are free; a diagonal step also needs both
  orthogonal neighbours free (no corner cutting, the Moving AI rule).
* The open list is a binary heap ordered by ``F`` then ``H`` (ties go to the node nearer the
  goal); a node is expanded once (closed list, no re-opening); the goal is accepted when it is
  popped, so with an admissible and consistent heuristic (octile, Euclidean) the path is the
  exact 8-connected optimum.
* Manhattan overestimates a diagonal move (2 instead of sqrt 2): it is inadmissible here, so
  with the paper's H the search is greedier, expands fewer nodes, and may return a path a few
  percent longer than the optimum. ``agv-nav bench planners`` measures both.

``astar`` runs the numba kernel ``_search`` (same algorithm, arrays instead of dicts and a
hand-written heap) and returns the same path as ``astar_python``, which the tests check.
"""

from __future__ import annotations

import heapq
import math

import numba
import numpy as np

from .errors import BadRequest, GoalOccupied, NoPath, OutOfBounds, StartOccupied
from .registry import HEURISTICS as _NAMES

__all__ = ["HEURISTICS", "astar", "astar_free", "astar_python", "compress_path", "path_length", "warm_up"]

# name -> kind of ``_h`` (the registry's order: 0 Manhattan, 1 Euclidean, 2 octile)
HEURISTICS: dict[str, int] = {name: kind for kind, name in enumerate(_NAMES)}
SQRT2 = math.sqrt(2.0)
# neighbour offsets (di, dj): 4 orthogonal then 4 diagonal; the order fixes tie-breaking
_DI = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_DJ = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)
_COST = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2])


@numba.njit(cache=True, inline="always")
def _h(kind: int, i: int, j: int, gi: int, gj: int) -> float:
    dx = abs(i - gi)
    dy = abs(j - gj)
    if kind == 0:
        return float(dx + dy)  # eq. 3
    if kind == 1:
        return math.sqrt(dx * dx + dy * dy)
    lo = min(dx, dy)
    return float(max(dx, dy)) + (math.sqrt(2.0) - 1.0) * lo


@numba.njit(cache=True, inline="always")
def _less(f: np.ndarray, h: np.ndarray, s: np.ndarray, a: int, b: int) -> bool:
    """Heap order: F, then H, then insertion sequence (keeps the result deterministic)."""
    if f[a] != f[b]:
        return f[a] < f[b]
    if h[a] != h[b]:
        return h[a] < h[b]
    return s[a] < s[b]


@numba.njit(cache=True)
def _search(free, si, sj, gi, gj, kind, di, dj, cost):  # pragma: no cover - compiled
    """Array A*: returns (parent index per cell, G of the goal or -1, nodes expanded)."""
    hgt, wid = free.shape
    n = hgt * wid
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int32)  # int32: half the memory on large maps
    closed = np.zeros(n, dtype=np.uint8)
    cap = 1024
    hf = np.empty(cap)
    hh = np.empty(cap)
    hs = np.empty(cap, dtype=np.int64)
    hn = np.empty(cap, dtype=np.int64)
    size = 0
    seq = 0
    start = sj * wid + si
    goal = gj * wid + gi
    g[start] = 0.0
    h0 = _h(kind, si, sj, gi, gj)
    hf[0] = h0
    hh[0] = h0
    hs[0] = 0
    hn[0] = start
    size = 1
    seq = 1
    expanded = 0
    while size > 0:
        node = hn[0]
        # pop: move the last entry to the root and sift it down
        size -= 1
        if size > 0:
            hf[0] = hf[size]
            hh[0] = hh[size]
            hs[0] = hs[size]
            hn[0] = hn[size]
            k = 0
            while True:
                c = 2 * k + 1
                if c >= size:
                    break
                if c + 1 < size and _less(hf, hh, hs, c + 1, c):
                    c += 1
                if not _less(hf, hh, hs, c, k):
                    break
                hf[k], hf[c] = hf[c], hf[k]
                hh[k], hh[c] = hh[c], hh[k]
                hs[k], hs[c] = hs[c], hs[k]
                hn[k], hn[c] = hn[c], hn[k]
                k = c
        if closed[node]:
            continue  # a stale duplicate
        closed[node] = 1
        expanded += 1
        if node == goal:
            return parent, g[goal], expanded
        ni = node % wid
        nj = node // wid
        for d in range(8):
            ci = ni + di[d]
            cj = nj + dj[d]
            if ci < 0 or cj < 0 or ci >= wid or cj >= hgt or not free[cj, ci]:
                continue
            if d >= 4 and not (free[nj, ci] and free[cj, ni]):
                continue  # no corner cutting
            child = cj * wid + ci
            if closed[child]:
                continue
            ng = g[node] + cost[d]
            if ng >= g[child]:
                continue
            g[child] = ng
            parent[child] = node
            hc = _h(kind, ci, cj, gi, gj)
            if size == cap:  # grow the heap arrays
                cap *= 2
                nf = np.empty(cap)
                nh = np.empty(cap)
                ns = np.empty(cap, dtype=np.int64)
                nn = np.empty(cap, dtype=np.int64)
                nf[:size] = hf[:size]
                nh[:size] = hh[:size]
                ns[:size] = hs[:size]
                nn[:size] = hn[:size]
                hf, hh, hs, hn = nf, nh, ns, nn
            k = size
            hf[k] = ng + hc
            hh[k] = hc
            hs[k] = seq
            hn[k] = child
            seq += 1
            size += 1
            while k > 0:  # sift up
                p = (k - 1) // 2
                if not _less(hf, hh, hs, k, p):
                    break
                hf[k], hf[p] = hf[p], hf[k]
                hh[k], hh[p] = hh[p], hh[k]
                hs[k], hs[p] = hs[p], hs[k]
                hn[k], hn[p] = hn[p], hn[k]
                k = p
    return parent, -1.0, expanded


@numba.njit(cache=True)
def _backtrack(parent, start, goal, wid):  # pragma: no cover - compiled
    """Follow parent pointers from the goal; ``(M, 2)`` int64 ``(i, j)`` cells, start first."""
    m = 1
    node = goal
    while node != start:
        node = parent[node]
        m += 1
    out = np.empty((m, 2), dtype=np.int64)
    node = goal
    for k in range(m - 1, -1, -1):
        out[k, 0] = node % wid
        out[k, 1] = node // wid
        node = parent[node]
    return out


def _check(blocked: np.ndarray, start_ij, goal_ij, heuristic: str) -> tuple[int, int, int, int, int]:
    if heuristic not in HEURISTICS:
        raise BadRequest(f"unknown heuristic {heuristic!r}; expected one of {', '.join(HEURISTICS)}")
    if blocked.ndim != 2:
        raise BadRequest(f"blocked must be a 2-D array, got shape {blocked.shape}")
    hgt, wid = blocked.shape
    si, sj = (int(v) for v in start_ij)
    gi, gj = (int(v) for v in goal_ij)
    for name, (i, j) in (("start", (si, sj)), ("goal", (gi, gj))):
        if not (0 <= i < wid and 0 <= j < hgt):
            raise OutOfBounds(f"{name} cell ({i}, {j}) is outside the {wid} x {hgt} grid")
    if blocked[sj, si]:
        raise StartOccupied(f"start cell ({si}, {sj}) is blocked")
    if blocked[gj, gi]:
        raise GoalOccupied(f"goal cell ({gi}, {gj}) is blocked")
    return si, sj, gi, gj, HEURISTICS[heuristic]


def astar(
    blocked: np.ndarray, start_ij: tuple[int, int], goal_ij: tuple[int, int], heuristic: str = "manhattan"
) -> tuple[np.ndarray, int]:
    """8-connected A* from cell ``start_ij`` to ``goal_ij`` (``(i, j)`` = (col, row)).

    Returns ``(cells, expanded)``: the ``(M, 2)`` int64 ``(i, j)`` cells of the path, start and
    goal included, and the number of nodes expanded. Raises ``NoPath`` when none exists.
    """
    blocked = np.asarray(blocked, dtype=bool)
    si, sj, gi, gj, kind = _check(blocked, start_ij, goal_ij, heuristic)
    return astar_free(np.ascontiguousarray(~blocked, dtype=np.uint8), (si, sj), (gi, gj), kind)


def astar_free(
    free: np.ndarray, start_ij: tuple[int, int], goal_ij: tuple[int, int], kind: int
) -> tuple[np.ndarray, int]:
    """``astar`` without the checks, on a C-contiguous uint8 ``free`` grid (1 = free).

    For callers that keep the free grid between queries (the planner facade); ``kind`` is
    ``HEURISTICS[name]``; start and goal must be free cells.
    """
    (si, sj), (gi, gj) = start_ij, goal_ij
    wid = free.shape[1]
    parent, cost, expanded = _search(free, si, sj, gi, gj, kind, _DI, _DJ, _COST)
    if cost < 0:
        raise NoPath(f"no path from cell ({si}, {sj}) to cell ({gi}, {gj}) ({expanded} nodes expanded)")
    return _backtrack(parent, sj * wid + si, gj * wid + gi, wid), int(expanded)


def warm_up() -> None:
    """Load the compiled kernel (about 0.2 s from numba's cache) so the first plan is not slow."""
    astar(np.zeros((1, 2), dtype=bool), (0, 0), (1, 0))
    compress_path(np.zeros((3, 2)))
    path_length(np.zeros((2, 2)))


def astar_python(
    blocked: np.ndarray, start_ij: tuple[int, int], goal_ij: tuple[int, int], heuristic: str = "manhattan"
) -> tuple[np.ndarray, int]:
    """The same search in plain Python with ``heapq``: the readable reference of ``astar``."""
    blocked = np.asarray(blocked, dtype=bool)
    si, sj, gi, gj, kind = _check(blocked, start_ij, goal_ij, heuristic)
    hgt, wid = blocked.shape

    def h(i: int, j: int) -> float:
        dx, dy = abs(i - gi), abs(j - gj)
        if kind == 0:
            return float(dx + dy)
        if kind == 1:
            return math.sqrt(dx * dx + dy * dy)
        return float(max(dx, dy)) + (SQRT2 - 1.0) * min(dx, dy)

    free = ~blocked
    g = {(si, sj): 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    closed: set[tuple[int, int]] = set()
    seq = 0
    open_ = [(h(si, sj), h(si, sj), seq, (si, sj))]
    expanded = 0
    while open_:
        _, _, _, node = heapq.heappop(open_)
        if node in closed:
            continue
        closed.add(node)
        expanded += 1
        if node == (gi, gj):
            chain = [node]
            while chain[-1] != (si, sj):
                chain.append(parent[chain[-1]])
            return np.array(chain[::-1], dtype=np.int64), expanded
        ni, nj = node
        for d in range(8):
            ci, cj = ni + int(_DI[d]), nj + int(_DJ[d])
            if not (0 <= ci < wid and 0 <= cj < hgt) or not free[cj, ci]:
                continue
            if d >= 4 and not (free[nj, ci] and free[cj, ni]):
                continue
            if (ci, cj) in closed:
                continue
            ng = g[node] + float(_COST[d])
            if ng >= g.get((ci, cj), math.inf):
                continue
            g[(ci, cj)] = ng
            parent[(ci, cj)] = node
            hc = h(ci, cj)
            seq += 1
            heapq.heappush(open_, (ng + hc, hc, seq, (ci, cj)))
    raise NoPath(f"no path from cell ({si}, {sj}) to cell ({gi}, {gj}) ({expanded} nodes expanded)")


@numba.njit(cache=True)
def _compress(pts, tol):  # pragma: no cover - compiled
    """Keep mask of ``compress_path`` over ``pts`` with repeated points already merged."""
    n = pts.shape[0]
    q = np.empty_like(pts)
    m = 0
    for k in range(n):  # merge runs of repeated points
        if m == 0 or pts[k, 0] != q[m - 1, 0] or pts[k, 1] != q[m - 1, 1]:
            q[m, 0] = pts[k, 0]
            q[m, 1] = pts[k, 1]
            m += 1
    if m == 1:  # start == goal: keep both ends
        out = np.empty((2, 2))
        out[0] = q[0]
        out[1] = q[0]
        return out
    keep = np.zeros(m, dtype=np.bool_)
    keep[0] = True
    keep[m - 1] = True
    for k in range(1, m - 1):
        ux = q[k, 0] - q[k - 1, 0]
        uy = q[k, 1] - q[k - 1, 1]
        vx = q[k + 1, 0] - q[k, 0]
        vy = q[k + 1, 1] - q[k, 1]
        cross = ux * vy - uy * vx
        scale = max(1.0, math.sqrt(ux * ux + uy * uy) * math.sqrt(vx * vx + vy * vy))
        keep[k] = abs(cross) > tol * scale or ux * vx + uy * vy < 0.0
    return q[:m][keep]


def compress_path(points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Drop repeated points and interior points on the straight line through their neighbours.

    Keeps the first and last point; the result is start, turning points, goal. A point is
    kept when the cross product of its incoming and outgoing steps is non-zero (relative to
    their lengths, i.e. the heading turns by more than about ``tol`` rad) or when the path
    reverses there. Every interior point of the result is therefore a turning point.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) <= 2:
        return pts.copy()
    return _compress(pts, tol)


@numba.njit(cache=True)
def _length(pts):  # pragma: no cover - compiled
    total = 0.0
    for k in range(1, pts.shape[0]):
        total += math.hypot(pts[k, 0] - pts[k - 1, 0], pts[k, 1] - pts[k - 1, 1])
    return total


def path_length(points: np.ndarray) -> float:
    """Sum of the segment lengths of a polyline (same unit as the points)."""
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    return float(_length(pts))
