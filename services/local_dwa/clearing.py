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
import numba
import numpy as np

__all__ = [
    "Beams",
    "ClearingParams",
    "SensedMemory",
    "cleared_by_scan",
    "cleared_by_scan_numpy",
    "GridGeometry",
]

_NO_CELLS = np.zeros((0, 2), dtype=np.int64)
_NO_CODES = np.zeros(0, dtype=np.int64)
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


class _Brackets(NamedTuple):
    """The beam side of ``cleared_by_scan``, computed once per ``Beams``."""

    a0: float  # [rad] the first beam's angle: bearings are taken relative to it
    rel: np.ndarray  # (B,) [rad] beam angles relative to a0 in [0, 2 pi), sorted
    reach: np.ndarray  # (B,) [m] of each bracket: the nearer of its two beams' reaches
    # (a bracket k spans the beams k and k + 1, wrapping around on a full circle; without a
    # full circle the last one holds -inf: a bearing past the last beam is never cleared)


_LAST_BRACKETS: list = [None, None]  # (beams, _Brackets) of the last scan seen: one scan is asked
# about twice per cycle (the memory's points, the node's reported cells)


@numba.njit(cache=True)
def _bracket_kernel(angles, ranges, hit, max_range):  # pragma: no cover - compiled
    """``(rel, reach)`` of ``_Brackets``: the numpy steps of ``cleared_by_scan_numpy``, in one pass."""
    b = angles.shape[0]
    a0 = angles[0]
    two_pi = 2 * math.pi
    rel0 = np.empty(b)
    reach0 = np.empty(b)
    for k in range(b):
        rel0[k] = (angles[k] - a0) % two_pi  # np.mod's arithmetic (fmod, then the sign fix)
        r = ranges[k]
        reach0[k] = (max_range if r > max_range else r) if hit[k] else max_range  # np.minimum: NaN stays
    order = np.argsort(rel0, kind="mergesort")  # stable
    rel = rel0[order]
    reach = reach0[order]
    gap = 0.0
    if b > 1:  # np.median of the gaps: the middle one, or the mean of the middle two
        gaps = np.sort(rel[1:] - rel[:-1])
        n = b - 1
        gap = gaps[n // 2] if n % 2 == 1 else (gaps[n // 2 - 1] + gaps[n // 2]) / 2
    full = b > 1 and two_pi - rel[b - 1] <= 1.5 * gap + 1e-12
    pair = np.empty(b)
    for k in range(b - 1):
        x, y = reach[k], reach[k + 1]
        pair[k] = x if (x <= y or x != x) else y  # np.minimum: NaN propagates
    if full:
        x, y = reach[b - 1], reach[0]
        pair[b - 1] = x if (x <= y or x != x) else y
    else:
        pair[b - 1] = -math.inf
    return rel, pair


@numba.njit(cache=True)
def _cleared_kernel(r, phi, a0, rel, pair, tolerance, max_range):  # pragma: no cover - compiled
    """Per point: the bracket of its bearing (``np.searchsorted(rel, ..., side="right") - 1``,
    at least 0), cleared when its range is below the bracket's reach less ``tolerance``."""
    n = r.shape[0]
    b = rel.shape[0]
    two_pi = 2 * math.pi
    out = np.zeros(n, dtype=np.bool_)
    for q in range(n):
        rq = r[q]
        if not (rq > 1e-9 and rq < max_range):
            continue
        x = (phi[q] - a0) % two_pi
        lo, hi = 0, b
        while lo < hi:  # the first beam whose bearing exceeds x
            mid = (lo + hi) // 2
            if rel[mid] <= x:
                lo = mid + 1
            else:
                hi = mid
        k = max(lo - 1, 0)
        out[q] = rq < pair[k] - tolerance
    return out


def _brackets(beams: Beams) -> _Brackets:
    """The beams sorted by bearing and the reach of each pair of neighbours (cached for the last
    ``Beams`` object: beams are not changed in place)."""
    if _LAST_BRACKETS[0] is beams:
        return _LAST_BRACKETS[1]
    angles = np.ascontiguousarray(beams.angles, dtype=np.float64)
    ranges = np.ascontiguousarray(beams.ranges, dtype=np.float64)
    hit = np.ascontiguousarray(beams.hit, dtype=np.bool_)
    rel, pair = _bracket_kernel(angles, ranges, hit, float(beams.max_range))
    out = _Brackets(float(angles[0]), rel, pair)
    _LAST_BRACKETS[0], _LAST_BRACKETS[1] = beams, out
    return out


def cleared_by_scan(points: np.ndarray, beams: Beams, tolerance: float) -> np.ndarray:
    """Mask (K,) of the points that both bracketing beams pass by more than ``tolerance``.

    A point outside the swept field of view, at the sensor, or beyond ``max_range`` is never
    cleared. Beams need not be evenly spaced; a full circle wraps around. Compiled; the same
    as ``cleared_by_scan_numpy`` (the ranges and bearings are numpy's ``hypot`` and ``arctan2``).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0 or len(beams.angles) == 0:
        return np.zeros(len(pts), dtype=bool)
    br = _brackets(beams)
    dx, dy = pts[:, 0] - beams.x, pts[:, 1] - beams.y
    return _cleared_kernel(
        np.hypot(dx, dy),
        np.arctan2(dy, dx),
        br.a0,
        br.rel,
        br.reach,
        float(tolerance),
        float(beams.max_range),
    )


def cleared_by_scan_numpy(points: np.ndarray, beams: Beams, tolerance: float) -> np.ndarray:
    """``cleared_by_scan`` in plain numpy (the reference the tests hold the kernels to)."""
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
    if len(code) == 0:
        return _NO_CELLS
    i, j = code // (2 * _OFFSET) - _OFFSET, code % (2 * _OFFSET) - _OFFSET
    return np.stack([i, j], axis=1).astype(np.int64)


@numba.njit(cache=True)
def _merge_kernel(
    codes, points, cells, cellc, seen, moving, new_codes, new_xy, new_cells, t
):  # pragma: no cover
    """``SensedMemory._remember`` after the lattice codes: refresh the known nodes in place (seen
    ``t``, not moving), merge the first hit of each new node into the sorted arrays.

    Returns the arrays (the same objects when no node is new). ``_merge_numpy`` is the reference.
    """
    n = codes.shape[0]
    order = np.argsort(new_codes, kind="mergesort")  # stable: the first hit of a node comes first
    fresh = np.empty(order.shape[0], dtype=np.int64)  # index of the hit, per new node (ascending code)
    nf = 0
    prev = 0
    for q in range(order.shape[0]):
        k = order[q]
        c = new_codes[k]
        if q > 0 and c == prev:
            continue
        prev = c
        lo, hi = 0, n
        while lo < hi:
            mid = (lo + hi) // 2
            if codes[mid] < c:
                lo = mid + 1
            else:
                hi = mid
        if lo < n and codes[lo] == c:
            seen[lo] = t
            moving[lo] = False  # re-flagged by the caller if a moving track still covers it
        else:
            fresh[nf] = k
            nf += 1
    if nf == 0:
        return codes, points, cells, cellc, seen, moving
    m = n + nf
    o_codes = np.empty(m, dtype=np.int64)
    o_points = np.empty((m, 2))
    o_cells = np.empty((m, 2), dtype=np.int64)
    o_cellc = np.empty(m, dtype=np.int64)
    o_seen = np.empty(m)
    o_moving = np.empty(m, dtype=np.bool_)
    a = 0
    b = 0
    for r in range(m):
        if b >= nf or (a < n and codes[a] < new_codes[fresh[b]]):
            o_codes[r] = codes[a]
            o_points[r, 0], o_points[r, 1] = points[a, 0], points[a, 1]
            o_cells[r, 0], o_cells[r, 1] = cells[a, 0], cells[a, 1]
            o_cellc[r], o_seen[r], o_moving[r] = cellc[a], seen[a], moving[a]
            a += 1
        else:
            k = fresh[b]
            o_codes[r] = new_codes[k]
            o_points[r, 0], o_points[r, 1] = new_xy[k, 0], new_xy[k, 1]
            i, j = new_cells[k, 0], new_cells[k, 1]
            o_cells[r, 0], o_cells[r, 1] = i, j
            o_cellc[r] = (i + _OFFSET) * (2 * _OFFSET) + (j + _OFFSET)
            o_seen[r], o_moving[r] = t, False
            b += 1
    return o_codes, o_points, o_cells, o_cellc, o_seen, o_moving


def _merge_numpy(codes, points, cells, cellc, seen, moving, new_codes, new_xy, new_cells, t):
    """``_merge_kernel`` in plain numpy (the reference the tests hold it to)."""
    new_codes, first = np.unique(new_codes, return_index=True)
    pos = np.searchsorted(codes, new_codes)
    known = pos < len(codes)
    known[known] = codes[pos[known]] == new_codes[known]
    seen[pos[known]] = t
    moving[pos[known]] = False
    fresh = first[~known]
    if len(fresh) == 0:
        return codes, points, cells, cellc, seen, moving
    allc = np.concatenate([codes, new_codes[~known]])
    order = np.argsort(allc, kind="stable")
    return (
        allc[order],
        np.vstack([points, new_xy[fresh]])[order],
        np.vstack([cells, new_cells[fresh]])[order],
        np.concatenate([cellc, _pack(new_cells[fresh])])[order],
        np.concatenate([seen, np.full(len(fresh), t)])[order],
        np.concatenate([moving, np.zeros(len(fresh), dtype=bool)])[order],
    )


@numba.njit(cache=True)
def _take_kernel(codes, points, cells, cellc, seen, moving, keep):  # pragma: no cover - compiled
    """The rows ``keep`` of every array of the memory (numpy's ``a[keep]`` of each, in one call)."""
    idx = np.flatnonzero(keep)
    m = idx.shape[0]
    o_points = np.empty((m, 2))
    o_cells = np.empty((m, 2), dtype=np.int64)
    for r in range(m):
        k = idx[r]
        o_points[r, 0], o_points[r, 1] = points[k, 0], points[k, 1]
        o_cells[r, 0], o_cells[r, 1] = cells[k, 0], cells[k, 1]
    return codes[idx], o_points, o_cells, cellc[idx], seen[idx], moving[idx]


@numba.njit(cache=True)
def _flag_kernel(points, discs, margin, moving):  # pragma: no cover - compiled
    """Flag (in place) the points within a disc's radius + ``margin``; ``_flag_numpy`` is the reference."""
    for k in range(points.shape[0]):
        if moving[k]:
            continue
        for d in range(discs.shape[0]):
            if math.hypot(points[k, 0] - discs[d, 0], points[k, 1] - discs[d, 1]) <= discs[d, 2] + margin:
                moving[k] = True
                break


def _flag_numpy(points: np.ndarray, discs: np.ndarray, margin: float, moving: np.ndarray) -> None:
    """``_flag_kernel`` in plain numpy (the reference the tests hold it to)."""
    d = np.hypot(points[:, None, 0] - discs[None, :, 0], points[:, None, 1] - discs[None, :, 1])
    moving |= (d <= discs[None, :, 2] + margin).any(axis=1)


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
        self._cellc = np.zeros(0, dtype=np.int64)  # the same cells packed (_pack)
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
        before = self._blocked
        gone = left = _NO_CODES
        if len(self._codes):
            cleared = cleared_by_scan(self._points, beams, self.p.hit_tolerance)
            keep = (t - self._seen) <= self.p.decay
            keep &= ~cleared
            if not keep.all():
                if cleared.any():
                    # the cells a beam proved empty (every static point of the cell cleared), apart
                    # from those that only aged out: a planner may unblock the first, not the second
                    static = ~self._moving
                    gone = np.unique(self._cellc[cleared & static])
                    if len(gone):
                        left = np.unique(self._cellc[~cleared & static])
                self._take(keep)
        if points is not None:
            self._remember(np.asarray(points, dtype=float).reshape(-1, 2), cells, float(t))
        if moving_discs is not None:
            self._flag_moving(np.asarray(moving_discs, dtype=float).reshape(-1, 3))
        static_c = self._cellc[~self._moving]
        self._blocked = np.unique(static_c) if len(static_c) > 1 else static_c
        if len(before) == len(self._blocked) and (before == self._blocked).all():  # no change
            self.freed_by_beams = _NO_CELLS
            return _NO_CELLS, _NO_CELLS
        freed = _minus(before, self._blocked)
        gone = _minus(gone, left)
        self.freed_by_beams = _unpack(np.intersect1d(gone, freed)) if len(gone) and len(freed) else _NO_CELLS
        return _unpack(_minus(self._blocked, before)), _unpack(freed)

    def clear(self) -> np.ndarray:
        """Forget everything; returns the cells that were blocked (now freed)."""
        freed = self.cells
        self._take(np.zeros(len(self._codes), dtype=bool))
        self._blocked = np.zeros(0, dtype=np.int64)
        return freed

    # -- internals -----------------------------------------------------------------------------
    def _take(self, keep: np.ndarray) -> None:
        (self._codes, self._points, self._cells, self._cellc, self._seen, self._moving) = _take_kernel(
            self._codes, self._points, self._cells, self._cellc, self._seen, self._moving, keep
        )

    def _remember(self, xy: np.ndarray, cells: np.ndarray | None, t: float) -> None:
        """Refresh the points the hits fall on; add the others (first hit of each lattice node)."""
        if len(xy) == 0:
            return
        if cells is None:
            cells = np.floor((xy - self._origin) / self._res).astype(np.int64)
        else:
            cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        ok = np.isfinite(xy).all(axis=1)
        if not ok.all():
            xy, cells = xy[ok], cells[ok]
            if len(xy) == 0:
                return
        lattice = np.round(xy / self.p.spacing).astype(np.int64)
        codes = (lattice[:, 0] + _OFFSET) * (2 * _OFFSET) + (lattice[:, 1] + _OFFSET)  # _pack
        (self._codes, self._points, self._cells, self._cellc, self._seen, self._moving) = _merge_kernel(
            self._codes,
            self._points,
            self._cells,
            self._cellc,
            self._seen,
            self._moving,
            codes,
            np.ascontiguousarray(xy),
            np.ascontiguousarray(cells),
            t,
        )

    def _flag_moving(self, discs: np.ndarray) -> None:
        if len(discs) == 0 or len(self._points) == 0:
            return
        _flag_kernel(self._points, np.ascontiguousarray(discs), self.p.moving_margin, self._moving)
