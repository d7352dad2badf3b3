"""The conservative line check (the paper's Bresenham check of section 2.2, made exact).

The paper screens child nodes with Bresenham's line algorithm. Bresenham visits one cell per
column, so a line can slip between two diagonally touching obstacles or clip the corner of a
cell it never "visits". Here the check is exact and conservative, in continuous cell units
(cell ``(i, j)`` spans ``[i, i+1) x [j, j+1)``, ``blocked[j, i]``, outside the map blocked):

* a segment never enters the interior of a blocked cell;
* it never runs along an edge shared by two blocked cells;
* it never passes through a lattice point between two diagonally touching blocked cells;
* touching the corner of a single blocked cell, or running along the edge of a blocked cell
  whose other side is free, is allowed (the exact any-angle rule: a zero-radius robot in the
  inflated map grazes the obstacle but does not overlap it);
* leaving the map is not free (cells outside count as blocked).

Coordinates within 1e-9 cell of a grid line count as on it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import _line_kernels as _k

__all__ = ["segment_free", "path_free", "segments_free", "point_free"]


def _grid(blocked: np.ndarray) -> np.ndarray:
    b = np.asarray(blocked)
    if b.ndim != 2:
        raise ValueError(f"blocked must be a 2-D array, got shape {b.shape}")
    if b.dtype != np.bool_ or not b.flags.c_contiguous:
        b = np.ascontiguousarray(b, dtype=bool)
    return b


def _point(name: str, p: Sequence[float] | np.ndarray) -> tuple[float, float]:
    a = np.asarray(p, dtype=float).reshape(-1)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be two finite numbers (x, y) in cell units, got {p!r}")
    return float(a[0]), float(a[1])


def point_free(blocked: np.ndarray, p: Sequence[float]) -> bool:
    """True when the point ``p`` (x, y) [cells] is free under the rule above."""
    x, y = _point("p", p)
    return not _k.point_blocked(_grid(blocked), x, y)


def segment_free(blocked: np.ndarray, p0: Sequence[float], p1: Sequence[float]) -> bool:
    """True when the straight segment ``p0 -> p1`` (x, y) [cells] is free (conservative rule)."""
    x0, y0 = _point("p0", p0)
    x1, y1 = _point("p1", p1)
    return bool(_k.segment_free(_grid(blocked), x0, y0, x1, y1))


def path_free(blocked: np.ndarray, points: np.ndarray | Sequence[Sequence[float]]) -> bool:
    """True when every segment of the polyline ``points`` ((N, 2) [cells]) is free."""
    pts = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
    if not np.all(np.isfinite(pts)):
        raise ValueError("path points must be finite")
    return bool(_k.path_free(_grid(blocked), pts))


def segments_free(blocked: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Vectorised ``segment_free``: (N, 2) starts and ends [cells] -> (N,) bool."""
    a = np.ascontiguousarray(np.asarray(p0, dtype=float).reshape(-1, 2))
    c = np.ascontiguousarray(np.asarray(p1, dtype=float).reshape(-1, 2))
    if a.shape != c.shape:
        raise ValueError(f"p0 and p1 must have the same shape, got {a.shape} and {c.shape}")
    return _k.segments_free(_grid(blocked), a, c)
