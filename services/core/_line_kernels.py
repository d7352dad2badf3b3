"""Numba kernels of the conservative line check, shared by the planners (and any other user).

Everything is in continuous cell units: cell ``(i, j)`` is the square ``[i, i+1] x [j, j+1]``
and ``blocked[j, i]`` tells whether it is an obstacle. Cells outside the map count as blocked.

The point rule (``point_blocked``) is the conservative any-angle rule of ``geometry.py``:

* a point inside a cell is blocked when that cell is blocked;
* a point on an edge (not a vertex) is blocked when *both* cells sharing the edge are blocked;
* a lattice point is blocked when two *diagonally* opposite cells around it are both blocked
  (the squeeze between diagonally touching obstacles; three or four blocked cells include such
  a pair).

A segment is free when none of its points is blocked. ``segment_free`` checks that exactly: it
visits the segment's crossings with the grid lines in order and tests each crossing and the
midpoint of every piece between two crossings (a piece lies in one cell, or along one edge).
Coordinates within ``EPS`` of a grid line count as on it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

EPS = 1e-9  # [cells] snapping tolerance onto grid lines
T_EPS = 1e-12  # [-] two crossings closer than this along a segment are one (a lattice point)


@numba.njit(cache=True, inline="always")
def cell_blocked(b: np.ndarray, i: int, j: int) -> bool:
    """``b[j, i]``, with every cell outside the map blocked."""
    if i < 0 or j < 0 or j >= b.shape[0] or i >= b.shape[1]:
        return True
    return b[j, i]


@numba.njit(cache=True)
def point_blocked(b: np.ndarray, px: float, py: float) -> bool:
    """The conservative point rule (module docstring) at ``(px, py)`` [cells]."""
    rx = math.floor(px + 0.5)
    ry = math.floor(py + 0.5)
    on_x = abs(px - rx) < EPS
    on_y = abs(py - ry) < EPS
    if on_x and on_y:
        k = int(rx)
        m = int(ry)
        sw = cell_blocked(b, k - 1, m - 1)
        se = cell_blocked(b, k, m - 1)
        nw = cell_blocked(b, k - 1, m)
        ne = cell_blocked(b, k, m)
        return (sw and ne) or (nw and se)
    if on_x:
        k = int(rx)
        j = int(math.floor(py))
        return cell_blocked(b, k - 1, j) and cell_blocked(b, k, j)
    if on_y:
        m = int(ry)
        i = int(math.floor(px))
        return cell_blocked(b, i, m - 1) and cell_blocked(b, i, m)
    return cell_blocked(b, int(math.floor(px)), int(math.floor(py)))


@numba.njit(cache=True, inline="always")
def _next_line(a0: float, d: float) -> tuple[int, float]:
    """Step sign of a segment along one axis (``d`` its extent) and the first grid line beyond
    ``a0`` in that direction; ``(0, 0.0)`` when the segment does not move along the axis."""
    if d > EPS:
        return 1, math.floor(a0 + EPS) + 1.0
    if d < -EPS:
        return -1, math.ceil(a0 - EPS) - 1.0
    return 0, 0.0


@numba.njit(cache=True)
def segment_free(b: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> bool:
    """True when no point of the closed segment ``(x0, y0)-(x1, y1)`` is blocked.

    Pure reading: ``all(not point_blocked(p) for p in crossings + piece midpoints)``. The
    crossings with ``x = integer`` lie at ``t = (X - x0) / dx``; they and the crossings with
    ``y = integer`` are merged in increasing ``t`` (a near-tie is a lattice point), so the
    cost is ``O(|dx| + |dy|)`` and the walk stops at the first blocked point.
    """
    if point_blocked(b, x0, y0) or point_blocked(b, x1, y1):
        return False
    dx = x1 - x0
    dy = y1 - y0
    sx, nx = _next_line(x0, dx)  # next vertical grid line X along the segment, and its step
    sy, ny = _next_line(y0, dy)
    inf = 2.0
    tx = (nx - x0) / dx if sx != 0 else inf
    ty = (ny - y0) / dy if sy != 0 else inf
    t_prev = 0.0
    while True:
        t = min(tx, ty)
        if t >= 1.0 - T_EPS:
            break
        # the piece before this crossing lies in one cell or along one edge
        tm = 0.5 * (t_prev + t)
        if point_blocked(b, x0 + tm * dx, y0 + tm * dy):
            return False
        if abs(tx - ty) < T_EPS:
            px, py = nx, ny
            nx += sx
            ny += sy
            tx = (nx - x0) / dx
            ty = (ny - y0) / dy
        elif tx < ty:
            px, py = nx, y0 + tx * dy
            nx += sx
            tx = (nx - x0) / dx
        else:
            px, py = x0 + ty * dx, ny
            ny += sy
            ty = (ny - y0) / dy
        if point_blocked(b, px, py):
            return False
        t_prev = t
    tm = 0.5 * (t_prev + 1.0)
    return not point_blocked(b, x0 + tm * dx, y0 + tm * dy)


@numba.njit(cache=True)
def path_free(b: np.ndarray, pts: np.ndarray) -> bool:
    """Every segment of the polyline ``pts`` ((N, 2) cells) is free; a single point must be."""
    n = pts.shape[0]
    if n == 0:
        return False
    if n == 1:
        return not point_blocked(b, pts[0, 0], pts[0, 1])
    for k in range(n - 1):
        if not segment_free(b, pts[k, 0], pts[k, 1], pts[k + 1, 0], pts[k + 1, 1]):
            return False
    return True


@numba.njit(cache=True)
def segments_free(b: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Vectorised ``segment_free`` over (N, 2) start and end points."""
    n = p0.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for k in range(n):
        out[k] = segment_free(b, p0[k, 0], p0[k, 1], p1[k, 0], p1[k, 1])
    return out
