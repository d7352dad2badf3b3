"""Which sensed points are new obstacles: the per-cycle classification of ``DWAController``.

A hit lies on (or just inside) an obstacle's surface. Within a hundredth of a cell of a
blocked cell of the static map it is the static map (nothing new); otherwise it is nudged by
1e-7 of a cell along the beam, so that a hit exactly on a cell face lands in the blocked
cell and not in the free one before it, while a hit already inside a cell (even next to its
corner) stays there. Reading, in numpy terms, for points ``xy`` seen from ``(sx, sy)``::

    rel = xy - (sx, sy); r = hypot(rel)                       # keep 0 < r <= range
    static = any(blocked[floor((xy + e - origin) / res)] for e in (0, (+-eps, +-eps)))
    ij = floor((xy + rel / r * 1e-7 res - origin) / res)       # the cell the hit is in
    new point  <=> in range, not static, ij on the map

One compiled pass over the points does it (it was a dozen numpy calls and a quarter of the
control cycle); the arithmetic is the same, operation for operation, so the cells are too.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["classify_hits"]


@numba.njit(cache=True)
def _classify(xy, sx, sy, rmax, blocked, ox, oy, res, eps, out_ij):  # pragma: no cover - compiled
    h, w = blocked.shape
    n = 0
    keep = np.zeros(xy.shape[0], dtype=np.bool_)
    nudge = 1e-7 * res
    for k in range(xy.shape[0]):
        x, y = xy[k, 0], xy[k, 1]
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        rx, ry = x - sx, y - sy
        r = math.hypot(rx, ry)
        if not (r <= rmax and r > 1e-9):
            continue
        static = False
        for q in range(5):
            if q == 0:
                px, py = x, y
            else:
                px = x + (eps if q < 3 else -eps)
                py = y + (eps if q % 2 == 1 else -eps)
            i = int(math.floor((px - ox) / res))
            j = int(math.floor((py - oy) / res))
            if 0 <= i < w and 0 <= j < h and blocked[j, i]:
                static = True
                break
        if static:
            continue
        i = int(math.floor((x + rx / r * nudge - ox) / res))
        j = int(math.floor((y + ry / r * nudge - oy) / res))
        if 0 <= i < w and 0 <= j < h:
            keep[k] = True
            out_ij[n, 0] = i
            out_ij[n, 1] = j
            n += 1
    return keep, n


def classify_hits(xy: np.ndarray, sx: float, sy: float, rmax: float, blocked: np.ndarray,
                  ox: float, oy: float, res: float) -> tuple[np.ndarray, np.ndarray]:
    """``(mask of the new-obstacle points of xy (N,), their cells (K, 2) int64 (i, j))``.

    ``xy`` (N, 2) [m] hit points, ``(sx, sy)`` [m] the sensor, ``rmax`` [m] the range kept,
    ``blocked`` the static map ``[j, i]`` with its origin and resolution [m/cell].
    """
    pts = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
    out = np.empty((len(pts), 2), dtype=np.int64)
    keep, n = _classify(pts, float(sx), float(sy), float(rmax), blocked, float(ox), float(oy),
                        float(res), 1e-2 * float(res), out)
    return keep, out[:n]
