"""What the DWA forgets: free-space clearing along the beams and expiry by age (issue 11).

A remembered sensed point is **cleared** when a later scan sees through it: both beams that
bracket its bearing reach farther than the point's range (by more than ``hit_tolerance``), a
miss counting as reaching ``max_range`` (the range-image form of free-space ray tracing).
Asking both neighbours, not only the nearest, keeps a wall seen at a grazing angle: between
two beams that hit such a wall, the nearer beam stops before the point and so vetoes the
clearing, while a walker that has gone leaves both beams free (the nearest beam alone frees
the cells of a wall the sensor drives along: the test of the walls shows it). A point is
**expired** when no hit has refreshed it for ``decay`` seconds. Points are merged on a
``spacing`` lattice exactly as ``rollout.ObstacleModel.add_points`` does (``round(xy /
spacing)``, first hit wins), so a memory can feed the same points to the rollouts.

Each point belongs to one grid cell; a cell is *blocked* while it holds at least one
remembered static point. ``SensedMemory.observe`` returns the cells that became blocked and
those that became free in that cycle: the ``blocked`` and ``freed`` of a ``MapUpdate``.
"""

from __future__ import annotations

import math
from typing import Annotated, NamedTuple, Protocol

import msgspec
import numpy as np

__all__ = ["Beams", "ClearingParams", "SensedMemory", "cleared_by_scan", "GridGeometry"]

_NO_CELLS = np.zeros((0, 2), dtype=np.int64)
_OFFSET = 1 << 30  # cell / lattice index -> non-negative, to pack (i, j) in one int64 (< 2^62)


class GridGeometry(Protocol):
    """What the memory needs of a grid (``services.core.grid.Grid`` has it)."""

    @property
    def resolution(self) -> float: ...  # [m/cell]
    @property
    def origin_x(self) -> float: ...  # [m]
    @property
    def origin_y(self) -> float: ...  # [m]


class ClearingParams(msgspec.Struct, frozen=True, kw_only=True):
    """Parameters of the sensed-point memory."""

    spacing: Annotated[float, msgspec.Meta(gt=0.0)] = 0.05  # [m] merge lattice, = ObstacleModel's default
    hit_tolerance: Annotated[float, msgspec.Meta(ge=0.0)] = 0.1  # [m] a beam must pass this far
    # beyond a point to clear it: about half a 0.2 m cell, or 3 sigma of a 0.03 m range noise
    decay: Annotated[float, msgspec.Meta(gt=0.0)] = 5.0  # [s] unseen for this long -> forgotten
    # (issue 11 asks for a configurable time; 5 s = 10 m of AGV travel at 1 m/s, Table 2 v_max)
    moving_margin: Annotated[float, msgspec.Meta(ge=0.0)] = 0.1  # [m] points within a moving
    # track's radius + this are the track's (flagged moving, never sent to the planner)


class Beams(NamedTuple):
    """One scan as the clearing sees it: sensor position, world angles, ranges, hit flags."""

    x: float  # [m] sensor position
    y: float  # [m]
    angles: np.ndarray  # (B,) [rad] world frame, in sweep order
    ranges: np.ndarray  # (B,) [m]; a miss reads max_range (or anything >= it)
    hit: np.ndarray  # (B,) bool
    max_range: float  # [m]

    @classmethod
    def from_scan(cls, scan, x: float, y: float, max_range: float) -> Beams:
        """From anything with ``angles``, ``ranges`` and ``hit`` (``sim.sensors.Scan``)."""
        angles = np.asarray(scan.angles, dtype=float)
        ranges = np.asarray(scan.ranges, dtype=float)
        return cls(float(x), float(y), angles, ranges, np.asarray(scan.hit, dtype=bool), float(max_range))


def cleared_by_scan(points: np.ndarray, beams: Beams, tolerance: float) -> np.ndarray:
    """Mask (K,) of the points that both bracketing beams pass by more than ``tolerance``.

    A point outside the swept field of view, at the sensor, or beyond ``max_range`` is never
    cleared. Beams need not be evenly spaced; a full circle wraps around.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    b = len(beams.angles)
    if len(pts) == 0 or b == 0:
        return np.zeros(len(pts), dtype=bool)
    reach = np.where(beams.hit, np.minimum(beams.ranges, beams.max_range), beams.max_range)
    a0 = float(beams.angles[0])
    rel = np.mod(beams.angles - a0, 2 * math.pi)
    order = np.argsort(rel, kind="stable")
    rel, reach = rel[order], reach[order]
    dx, dy = pts[:, 0] - beams.x, pts[:, 1] - beams.y
    r = np.hypot(dx, dy)
    phi = np.arctan2(dy, dx)
    lo = np.searchsorted(rel, np.mod(phi - a0, 2 * math.pi), side="right") - 1
    lo = np.clip(lo, 0, b - 1)
    hi = lo + 1
    gaps = np.diff(rel)
    gap = float(np.median(gaps)) if len(gaps) else 0.0
    full = b > 1 and 2 * math.pi - rel[-1] <= 1.5 * gap + 1e-12
    inside = hi < b
    if full:
        hi = np.where(inside, hi, 0)
        inside = np.ones(len(pts), dtype=bool)
    hi = np.minimum(hi, b - 1)
    ok = inside & (r > 1e-9) & (r < beams.max_range)
    return ok & (r < np.minimum(reach[lo], reach[hi]) - tolerance)


def _pack(ij: np.ndarray) -> np.ndarray:
    """(K, 2) int -> (K,) int64 codes, one per (i, j)."""
    ij = np.asarray(ij, dtype=np.int64).reshape(-1, 2)
    return (ij[:, 0] + _OFFSET) * (2 * _OFFSET) + (ij[:, 1] + _OFFSET)


def _minus(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The codes of sorted ``a`` not in sorted ``b`` (``np.setdiff1d`` without its sort)."""
    if len(a) == 0 or len(b) == 0:
        return a
    pos = np.minimum(np.searchsorted(b, a), len(b) - 1)
    return a[b[pos] != a]


def _unpack(code: np.ndarray) -> np.ndarray:
    i, j = code // (2 * _OFFSET) - _OFFSET, code % (2 * _OFFSET) - _OFFSET
    return np.stack([i, j], axis=1).astype(np.int64)


class SensedMemory:
    """Sensed points (merged on a lattice) with their cell, last-seen time and moving flag.

    Arrays are kept sorted by lattice code, so a new hit finds its point by binary search.
    """

    def __init__(self, grid: GridGeometry, params: ClearingParams | None = None) -> None:
        self.p = params or ClearingParams()
        self._res = float(grid.resolution)
        self._origin = np.array([float(grid.origin_x), float(grid.origin_y)])
        self._codes = np.zeros(0, dtype=np.int64)  # lattice codes, sorted
        self._points = np.zeros((0, 2))  # [m]
        self._cells = np.zeros((0, 2), dtype=np.int64)  # (i, j) of each point
        self._seen = np.zeros(0)  # [s] last time a hit refreshed the point
        self._moving = np.zeros(0, dtype=bool)
        self._blocked = np.zeros(0, dtype=np.int64)  # packed cells holding a static point, sorted
        # of the last observe's freed cells, those a beam proved empty (not just unseen for decay)
        self.freed_by_beams = np.zeros((0, 2), dtype=np.int64)

    # -- views ---------------------------------------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        """``(K, 2)`` every remembered point [m] (static and moving)."""
        return self._points

    @property
    def static_points(self) -> np.ndarray:
        """``(K', 2)`` the points not flagged moving [m]: what the static obstacle field may hold."""
        return self._points[~self._moving]

    @property
    def moving(self) -> np.ndarray:
        """``(K,)`` bool: the point belongs to a moving track."""
        return self._moving

    @property
    def last_seen(self) -> np.ndarray:
        """``(K,)`` [s] when each point was last hit."""
        return self._seen

    @property
    def cells(self) -> np.ndarray:
        """``(C, 2)`` int64 ``(i, j)``: the cells now blocked by a remembered static point."""
        return _unpack(self._blocked)

    def __len__(self) -> int:
        return len(self._codes)

    # -- the cycle -----------------------------------------------------------------------------
    def observe(
        self,
        beams: Beams,
        t: float,
        points: np.ndarray | None = None,
        cells: np.ndarray | None = None,
        moving_discs: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One cycle: clear along ``beams``, expire, remember ``points``; ``(added, freed)`` cells.

        ``points`` (N, 2) [m] are the hits to remember (the DWA passes its new-obstacle hits,
        those off the static map; default: none); ``cells`` (N, 2) their cells if the caller
        already has them (``sensing.classify_hits``), else ``floor((xy - origin) / res)``.
        ``moving_discs`` (M, 3) ``x, y, r`` [m] of the moving tracks: points inside (plus
        ``moving_margin``) are flagged moving and their cells are not reported blocked.
        ``t`` [s] is the scan's time. Returns two ``(K, 2)`` int64 ``(i, j)`` arrays.
        """
        cleared = cleared_by_scan(self._points, beams, self.p.hit_tolerance)
        keep = ~cleared & ((t - self._seen) <= self.p.decay)
        before_all = self._blocked
        if not keep.all():
            # the cells a beam proved empty (every static point of the cell cleared), apart from
            # those that only aged out: a planner may unblock the first, not the second
            gone = np.unique(_pack(self._cells[cleared & ~self._moving]))
            left = np.unique(_pack(self._cells[~cleared & ~self._moving]))
            self._take(keep)
        else:
            gone = left = np.zeros(0, dtype=np.int64)
        if points is not None:
            self._remember(np.asarray(points, dtype=float).reshape(-1, 2), cells, float(t))
        if moving_discs is not None:
            self._flag_moving(np.asarray(moving_discs, dtype=float).reshape(-1, 3))
        before = before_all
        self._blocked = np.unique(_pack(self._cells[~self._moving]))
        freed = _minus(before, self._blocked)
        self.freed_by_beams = _unpack(np.intersect1d(_minus(gone, left), freed))
        return _unpack(_minus(self._blocked, before)), _unpack(freed)

    def clear(self) -> np.ndarray:
        """Forget everything; returns the cells that were blocked (now freed)."""
        freed = self.cells
        self._take(np.zeros(len(self._codes), dtype=bool))
        self._blocked = np.zeros(0, dtype=np.int64)
        return freed

    # -- internals -----------------------------------------------------------------------------
    def _take(self, keep: np.ndarray) -> None:
        self._codes, self._points, self._cells = self._codes[keep], self._points[keep], self._cells[keep]
        self._seen, self._moving = self._seen[keep], self._moving[keep]

    def _remember(self, xy: np.ndarray, cells: np.ndarray | None, t: float) -> None:
        """Refresh the points the hits fall on; add the others (first hit of each lattice node)."""
        ok = np.isfinite(xy).all(axis=1)
        if cells is None:
            cells = np.floor((xy - self._origin) / self._res).astype(np.int64)
        else:
            cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        xy, cells = xy[ok], cells[ok]
        if len(xy) == 0:
            return
        codes = _pack(np.round(xy / self.p.spacing).astype(np.int64))
        codes, first = np.unique(codes, return_index=True)
        pos = np.searchsorted(self._codes, codes)
        known = pos < len(self._codes)
        known[known] = self._codes[pos[known]] == codes[known]
        self._seen[pos[known]] = t
        self._moving[pos[known]] = False  # re-flagged below if a moving track still covers it
        fresh = first[~known]
        if len(fresh) == 0:
            return
        allc = np.concatenate([self._codes, codes[~known]])
        order = np.argsort(allc, kind="stable")
        self._codes = allc[order]
        self._points = np.vstack([self._points, xy[fresh]])[order]
        self._cells = np.vstack([self._cells, cells[fresh]])[order]
        self._seen = np.concatenate([self._seen, np.full(len(fresh), t)])[order]
        self._moving = np.concatenate([self._moving, np.zeros(len(fresh), dtype=bool)])[order]

    def _flag_moving(self, discs: np.ndarray) -> None:
        if len(discs) == 0 or len(self._points) == 0:
            return
        p = self._points
        d = np.hypot(p[:, None, 0] - discs[None, :, 0], p[:, None, 1] - discs[None, :, 1])
        self._moving |= (d <= discs[None, :, 2] + self.p.moving_margin).any(axis=1)
