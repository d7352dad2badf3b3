"""The shadow set of a visibility scan: sorted disjoint open intervals of pseudo-angles.

A scan walks a quadrant ring by ring (Chebyshev rings around the origin ``o``) and keeps the
directions shadowed by blocked cells already passed as intervals of ``t = y' / (x' + y')``
(monotone in the angle, in the quadrant's own coordinates ``x' = sx (x - ox)``,
``y' = sy (y - oy)``); the scan and the update's visibility test share these routines.
"""

from __future__ import annotations

import math

import numba
import numpy as np

IV_CAP = 4096  # shadow intervals per quadrant; beyond it a shadow is dropped (pruning only)


@numba.njit(cache=True)
def iv_insert(lo: np.ndarray, hi: np.ndarray, n: int, a: float, c: float) -> int:
    """Union the open interval (a, c) into the sorted disjoint set; returns the new size."""
    # first interval ending after a (binary search: hi is sorted too)
    i = 0
    k = n
    while i < k:
        m = (i + k) >> 1
        if hi[m] <= a:
            i = m + 1
        else:
            k = m
    if i < n and lo[i] <= a and c <= hi[i]:
        return n  # already inside one shadow
    j = i
    while j < n and lo[j] < c:
        if lo[j] < a:
            a = lo[j]
        if hi[j] > c:
            c = hi[j]
        j += 1
    if j - i == 1:
        lo[i] = a
        hi[i] = c
        return n
    if j == i:
        if n >= lo.shape[0]:
            return n
        for k in range(n, i, -1):
            lo[k] = lo[k - 1]
            hi[k] = hi[k - 1]
        lo[i] = a
        hi[i] = c
        return n + 1
    lo[i] = a
    hi[i] = c
    shift = j - i - 1
    for k in range(j, n):
        lo[k - shift] = lo[k]
        hi[k - shift] = hi[k]
    return n - shift


@numba.njit(cache=True)
def iv_inside(lo: np.ndarray, hi: np.ndarray, n: int, t: float) -> bool:
    """True when t lies strictly inside one interval (binary search)."""
    a = 0
    b = n
    while a < b:
        m = (a + b) >> 1
        if lo[m] < t:
            a = m + 1
        else:
            b = m
    k = a - 1
    return k >= 0 and t < hi[k]


@numba.njit(cache=True)
def iv_near_end(lo: np.ndarray, hi: np.ndarray, n: int, t: float, tol: float) -> bool:
    """True when t (outside every interval) is within tol of an interval end."""
    a = 0
    b = n
    while a < b:
        m = (a + b) >> 1
        if lo[m] < t:
            a = m + 1
        else:
            b = m
    if a - 1 >= 0 and t - hi[a - 1] <= tol:
        return True
    return a < n and lo[a] - t <= tol


@numba.njit(cache=True)
def iv_full(lo: np.ndarray, hi: np.ndarray, n: int) -> bool:
    """The shadows cover every direction of the quadrant, leaving no gap, not even one of
    zero width: a line through the point where two shadows touch (a graze) may see on."""
    return n == 1 and lo[0] <= 0.0 and hi[0] >= 1.0


@numba.njit(cache=True)
def gaps(lo: np.ndarray, hi: np.ndarray, n: int, gl: np.ndarray, gh: np.ndarray) -> int:
    """The closed gaps between the shadows that meet [0, 1]; returns their number."""
    m = 0
    prev = -3.0
    for k in range(n + 1):
        nxt = lo[k] if k < n else 3.0
        if nxt >= 0.0 and prev <= 1.0 and nxt >= prev:
            gl[m] = max(prev, 0.0)
            gh[m] = min(nxt, 1.0)
            m += 1
        if k < n:
            prev = hi[k]
    return m


@numba.njit(cache=True)
def ring_ranges(g0: float, g1: float, ex: float, ey: float, r: int):
    """Positions of ring r whose cell or point may lie in pseudo-angles [g0, g1] (padded).

    Top row (a, r), a in [amin, amax]; right column (r, b), b in [bmin, bmax]. A feature of
    the top row spans x' in [ex + a - 1, ex + a], y' in [ey + r - 1, ey + r]; t = y' / (x' + y')
    is in the gap when x' lies between y' (1 - g1) / g1 and y' (1 - g0) / g0.
    """
    g0 -= 1e-9
    g1 += 1e-9
    ylo = ey + r - 1.0
    yhi = ey + r
    xlo = ex + r - 1.0
    xhi = ex + r
    if g1 >= 1.0 or ylo <= 0.0:
        amin = 0
    elif g1 <= 0.0:
        amin = r + 1
    else:
        amin = max(0, int(math.floor(ylo * (1.0 - g1) / g1 - ex)) - 1)
    if g0 <= 0.0:
        amax = r
    else:
        amax = min(r, int(math.ceil(yhi * (1.0 - g0) / g0 - ex + 1.0)) + 1)
    if g0 <= 0.0 or xlo <= 0.0:
        bmin = 0
    elif g0 >= 1.0:
        bmin = r
    else:
        bmin = max(0, int(math.floor(xlo * g0 / (1.0 - g0) - ey)) - 1)
    if g1 >= 1.0:
        bmax = r - 1
    else:
        bmax = min(r - 1, int(math.ceil(xhi * g1 / (1.0 - g1) - ey + 1.0)) + 1)
    if amax < amin:
        amax = amin - 1  # empty top row: the combined index runs over the column only
    return amin, amax, bmin, bmax


@numba.njit(cache=True, nogil=True)
def scan_scratch():  # pragma: no cover - compiled
    """The interval scratch arrays of one scan (one per thread): ``lo, hi`` (IV_CAP) and
    ``gl, gh`` (IV_CAP + 1), as ``scan_visible`` takes them."""
    return (np.empty(IV_CAP, dtype=np.float64), np.empty(IV_CAP, dtype=np.float64),
            np.empty(IV_CAP + 1, dtype=np.float64), np.empty(IV_CAP + 1, dtype=np.float64))


@numba.njit(cache=True, nogil=True)
def no_windows():  # pragma: no cover - compiled
    """``scan_visible``'s angular windows ``wl, wh, nw`` meaning "none: scan whole quadrants"."""
    wl = np.empty((4, 1), dtype=np.float64)
    return wl, np.empty((4, 1), dtype=np.float64), np.full(4, -1, dtype=np.int64)
