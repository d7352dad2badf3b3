"""Numba kernels of the grid searches (key-point A*, Theta*): a binary heap and the heuristics.

The line-check kernels they use live in the bottom layer, ``services/core/_line_kernels.py``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .registry import HEURISTICS as _NAMES


# -- binary heap with lazy deletion: parallel arrays (key, node), size in state[0] -------------
@numba.njit(cache=True, inline="always")
def heap_push(hk: np.ndarray, hv: np.ndarray, size: int, key: float, val: int) -> int:
    """Push ``(key, val)``; returns the new size (the arrays must have room)."""
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if hk[p] <= key:
            break
        hk[i] = hk[p]
        hv[i] = hv[p]
        i = p
    hk[i] = key
    hv[i] = val
    return size + 1


@numba.njit(cache=True)
def heap_reserve(hk: np.ndarray, hv: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The heap arrays with room for one more entry: the same ones, or copies of double size."""
    if size < hk.shape[0]:
        return hk, hv
    hk2 = np.empty(2 * hk.shape[0], dtype=hk.dtype)
    hv2 = np.empty(2 * hv.shape[0], dtype=hv.dtype)
    hk2[:size] = hk[:size]
    hv2[:size] = hv[:size]
    return hk2, hv2


@numba.njit(cache=True, inline="always")
def heap_pop(hk: np.ndarray, hv: np.ndarray, size: int) -> int:
    """Remove the root (read ``hk[0], hv[0]`` first); returns the new size."""
    size -= 1
    if size == 0:
        return 0
    key = hk[size]
    val = hv[size]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and hk[c + 1] < hk[c]:
            c += 1
        if hk[c] >= key:
            break
        hk[i] = hk[c]
        hv[i] = hv[c]
        i = c
    hk[i] = key
    hv[i] = val
    return size


@numba.njit(cache=True, inline="always")
def heuristic(kind: int, dx: float, dy: float) -> float:
    """H of the paper's eq. 3 (0: Manhattan), 1: Euclidean, 2: octile; ``dx, dy`` [cells]."""
    ax = abs(dx)
    ay = abs(dy)
    if kind == 0:
        return ax + ay
    if kind == 1:
        return math.sqrt(ax * ax + ay * ay)
    return max(ax, ay) + (math.sqrt(2.0) - 1.0) * min(ax, ay)


# name -> the ``kind`` of ``heuristic`` above, in the registry's order
HEURISTICS = {name: kind for kind, name in enumerate(_NAMES)}
