"""Geometry the key-point kernels share: quadrants, pseudo-angles, node positions, tangency.

Kept apart so that the scan, the search and the update read the same definitions.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from services.core._line_kernels import EPS

QSX = np.array([1, -1, -1, 1], dtype=np.int64)  # quadrant k's x sign
QSY = np.array([1, 1, -1, -1], dtype=np.int64)  # and y sign


@numba.njit(cache=True, inline="always")
def first_crossing(o: float, s: int) -> tuple[int, float]:
    """The first lattice line at or beyond ``o`` in direction ``s`` (> 0: up) and its distance
    (0 when ``o`` lies within EPS of it)."""
    if s > 0:
        c = math.ceil(o)
        e = c - o
    else:
        c = math.floor(o)
        e = o - c
    if e < EPS:
        e = 0.0
    return c, e


@numba.njit(cache=True, inline="always")
def pa(x: float, y: float) -> float:
    """Pseudo-angle ``y / (x + y)`` in [0, 1] of a direction in a quadrant's own coordinates
    (x, y >= 0, not both 0): monotone in the angle and cheaper than ``atan2``."""
    return y / (x + y)


@numba.njit(cache=True, inline="always")
def pangle(dx: float, dy: float) -> float:
    """Pseudo-angle of the direction (dx, dy) in [0, 4): increases counter-clockwise from +x
    like the angle / 90 degrees, quadrant q (``floor``) = 0: dx > 0, dy >= 0; 1: dx <= 0, dy > 0;
    2: dx < 0, dy <= 0; 3: dx >= 0, dy < 0. Two whole-cell offsets have equal pseudo-angles
    exactly when they point the same way (a correctly rounded division of equal ratios)."""
    if dy >= 0.0 and dx > 0.0:
        return dy / (dx + dy)
    if dx <= 0.0 and dy > 0.0:
        return 1.0 + (-dx) / (dy - dx)
    if dy <= 0.0 and dx < 0.0:
        return 2.0 + (-dy) / (-dx - dy)
    return 3.0 + dx / (dx - dy)


@numba.njit(cache=True)
def node_pos(node, w, lattice):
    """Position (x, y) [cells] of node id ``node`` on a grid ``w`` cells wide (the ids of the package doc)."""
    if lattice:
        return float(node % (w + 1)), float(node // (w + 1))
    return node % w + 0.5, node // w + 0.5


@numba.njit(cache=True, inline="always")
def taut_at(role: int, dx: float, dy: float) -> bool:
    """The line of direction (dx, dy) through a key point does not cut into one of its obstacles."""
    p = dx * dy
    if p == 0.0:
        return True
    for k in range(4):
        if role & (1 << k):
            if QSX[k] * QSY[k] * p < 0.0:
                return True
    # obstacle beside the point (E/W, N/S): the line must be at least as steep as 45 degrees
    if role & 80 and abs(dy) >= abs(dx):
        return True
    if role & 160 and abs(dx) >= abs(dy):
        return True
    return False


@numba.njit(cache=True)
def taut_quadrants(role: int) -> int:
    """Quadrant mask of the directions leaving a key point tangentially (both neighbours of each role)."""
    if role & 240:
        return 15
    m = 0
    for k in range(4):
        if role & (1 << k):
            m |= 1 << ((k + 1) & 3)
            m |= 1 << ((k + 3) & 3)
    return m
