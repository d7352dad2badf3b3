"""Which cells a robot needs, and which cells are lanes: the geometry the traffic layer shares.

Pure numpy on the project's ``Grid`` (services/core/grid.py). The traffic service reserves
cells with it and every DWA computes its stop line with it, so both agree on what a cell of a
route is without sending routes around.

* ``footprint_cells``: the cells a disc robot overlaps now.
* ``route_cells``: the cells a disc swept along a polyline overlaps, each with the path length
  at which the disc first enters it and last leaves it.
* ``lane_cells``: the free cells where two robots cannot pass each other (a one-cell aisle),
  and the *controlled* cells: lanes plus the cells that open onto them (junctions and aisle
  mouths). Elsewhere, in open space, robots pass each other by local avoidance alone.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

# [m] a route's cells are those the robot's disc grown by this sweeps (the traffic layer reserves
# them, each DWA looks for its stop line among them: one value for both)
ROUTE_MARGIN = 0.1

__all__ = [
    "ROUTE_MARGIN",
    "RouteCells",
    "RouteTrack",
    "footprint_cells",
    "route_cells",
    "lane_cells",
    "lane_width_cells",
    "free_runs",
    "cell_ids",
    "polyline_points",
    "centre_in_lanes",
]


class RouteCells(NamedTuple):
    """The cells of a route, in the order the robot enters them: one entry per visit (a route
    through a bay and back enters some cells twice)."""

    cells: np.ndarray  # (N, 2) int (i, j)
    s_in: np.ndarray  # (N,) [m] path length where the footprint first touches the cell
    s_out: np.ndarray  # (N,) [m] path length where it last touches it
    length: float  # [m] of the polyline


def cell_ids(cells: np.ndarray, width: int) -> np.ndarray:
    """Flat ids ``i + j * width`` of ``(N, 2)`` cells (set operations on int arrays)."""
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    return c[:, 0] + c[:, 1] * int(width)


def polyline_points(waypoints: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``step`` [m] along a polyline (the ends included) and their path lengths."""
    wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if len(wp) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    seg = np.hypot(*(wp[1:] - wp[:-1]).T) if len(wp) > 1 else np.zeros(0)
    pts, ss = [wp[:1]], [np.zeros(1)]
    s0 = 0.0
    for a, b, L in zip(wp[:-1], wp[1:], seg, strict=True):
        n = max(int(math.ceil(L / step)), 1)
        t = np.arange(1, n + 1) / n
        pts.append(a + t[:, None] * (b - a))
        ss.append(s0 + t * L)
        s0 += L
    return np.concatenate(pts), np.concatenate(ss)


_OFFSETS: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}


def _offsets(radius: float, res: float) -> tuple[np.ndarray, np.ndarray]:
    key = (radius, res)
    off = _OFFSETS.get(key)
    if off is None:
        n = int(math.ceil(radius / res)) + 1
        r = np.arange(-n, n + 1)
        oi, oj = np.meshgrid(r, r, indexing="xy")
        off = _OFFSETS[key] = (oi.ravel(), oj.ravel())
    return off


def _near_cells(grid, pts: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """For each point, the cells whose square lies within ``radius`` of it: (point index, cell)."""
    res = grid.resolution
    oi, oj = _offsets(float(radius), float(res))
    ci = np.floor((pts[:, 0] - grid.origin_x) / res).astype(np.int64)
    cj = np.floor((pts[:, 1] - grid.origin_y) / res).astype(np.int64)
    ii = ci[:, None] + oi[None, :]
    jj = cj[:, None] + oj[None, :]
    # distance from the point to each candidate cell's square
    dx = np.maximum(np.abs(grid.origin_x + (ii + 0.5) * res - pts[:, None, 0]) - 0.5 * res, 0.0)
    dy = np.maximum(np.abs(grid.origin_y + (jj + 0.5) * res - pts[:, None, 1]) - 0.5 * res, 0.0)
    ok = (
        (dx * dx + dy * dy < radius * radius) & (ii >= 0) & (ii < grid.width) & (jj >= 0) & (jj < grid.height)
    )
    k, _ = np.nonzero(ok)
    return k, np.column_stack([ii[ok], jj[ok]])


def footprint_cells(grid, x: float, y: float, radius: float) -> np.ndarray:
    """``(K, 2)`` cells whose square a disc of ``radius`` at ``(x, y)`` overlaps.

    The cells and their order are ``_near_cells``'s for one point (the same float operations
    on the same candidates), in plain Python: every robot asks this every step, in the
    traffic layer and in its DWA, and a dozen numpy calls on 25 candidates cost more than
    the loop.
    """
    x, y, radius = float(x), float(y), float(radius)
    res = float(grid.resolution)
    ox, oy = float(grid.origin_x), float(grid.origin_y)
    n = int(math.ceil(radius / res)) + 1
    ci = math.floor((x - ox) / res)
    cj = math.floor((y - oy) / res)
    half, r2 = 0.5 * res, radius * radius
    w, h = grid.width, grid.height
    out = []
    for j in range(max(cj - n, 0), min(cj + n, h - 1) + 1):
        dy = max(abs(oy + (j + 0.5) * res - y) - half, 0.0)
        for i in range(max(ci - n, 0), min(ci + n, w - 1) + 1):
            dx = max(abs(ox + (i + 0.5) * res - x) - half, 0.0)
            if dx * dx + dy * dy < r2:
                out.append((i, j))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def centre_in_lanes(grid, pts: np.ndarray, controlled: np.ndarray) -> np.ndarray:
    """The points of a sampled polyline, those in ``controlled`` cells (lanes, junctions, mouths)
    moved across their direction of travel onto the cell's centre line.

    In a one-robot lane the walls keep the robot on the lane's centre, but a key-point path runs
    along the corners of the inflated obstacles: a line from an aisle's mouth to a point far
    along it lies off the centre, and the disc grown by the route margin then touches the
    crossing aisle at every junction, which joins all the aisle's stretches into one. A lane
    runs along the map's rows or columns, so the motion's main axis says which coordinate."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return pts
    res = grid.resolution
    ci = np.floor((pts[:, 0] - grid.origin_x) / res).astype(np.int64)
    cj = np.floor((pts[:, 1] - grid.origin_y) / res).astype(np.int64)
    inside = (ci >= 0) & (ci < grid.width) & (cj >= 0) & (cj < grid.height)
    ctl = np.zeros(len(pts), dtype=bool)
    ctl[inside] = np.asarray(controlled, dtype=bool)[cj[inside], ci[inside]]
    if not ctl.any():
        return pts
    d = np.empty_like(pts)
    d[1:-1] = pts[2:] - pts[:-2]
    d[0], d[-1] = pts[1] - pts[0], pts[-1] - pts[-2]
    along_x = np.abs(d[:, 0]) >= np.abs(d[:, 1])
    out = pts.copy()
    m = ctl & along_x
    out[m, 1] = grid.origin_y + (cj[m] + 0.5) * res
    m = ctl & ~along_x
    out[m, 0] = grid.origin_x + (ci[m] + 0.5) * res
    return out


def route_cells(
    grid, waypoints: np.ndarray, radius: float, step: float | None = None,
    controlled: np.ndarray | None = None,
) -> RouteCells:  # fmt: skip
    """The free cells a disc of ``radius`` overlaps along ``waypoints``, ordered by where it
    enters them. ``controlled``: the mask of ``lane_cells``; in those cells the disc is taken on
    the cell's centre line (``centre_in_lanes``, where the robot drives); path lengths stay those
    of the polyline.

    ``step`` [m]: the sampling of the polyline (default a quarter cell, at most 0.1 m).
    """
    step = step or min(0.1, 0.25 * grid.resolution)
    pts, s = polyline_points(waypoints, step)
    if len(pts) == 0:
        z = np.zeros(0)
        return RouteCells(np.zeros((0, 2), dtype=np.int64), z, z, 0.0)
    if controlled is not None:
        pts = centre_in_lanes(grid, pts, controlled)
    k, cells = _near_cells(grid, pts, float(radius))
    free = ~np.asarray(grid.blocked, dtype=bool)[cells[:, 1], cells[:, 0]]
    k, cells = k[free], cells[free]  # walls are nobody's to reserve
    ids = cell_ids(cells, grid.width)
    # one entry per visit: a route that comes back to a cell (by way of a bay) enters it twice
    o = np.lexsort((k, ids))
    ids, k = ids[o], k[o]
    new = np.ones(len(ids), dtype=bool)
    new[1:] = (ids[1:] != ids[:-1]) | (k[1:] - k[:-1] > 1)
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], len(ids)) - 1
    visit, s_in, s_out = ids[starts], s[k[starts]], s[k[ends]]
    order = np.lexsort((visit, s_in))
    visit, s_in, s_out = visit[order], s_in[order], s_out[order]
    out = np.column_stack([visit % grid.width, visit // grid.width]).astype(np.int64)
    return RouteCells(out, s_in, s_out, float(s[-1]))


def free_runs(free: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, the run of free cells along ``axis`` it belongs to: ``(label, length)`` (a label
    unique to the run; -1 and 0 on blocked cells)."""
    f = np.moveaxis(free, axis, -1)
    padded = np.concatenate([f, np.zeros(f.shape[:-1] + (1,), dtype=bool)], axis=-1).ravel()
    label = np.cumsum(~padded)  # every blocked cell (and row end) starts a new label
    counts = np.bincount(label[padded], minlength=int(label[-1]) + 1)
    shape = f.shape[:-1] + (f.shape[-1] + 1,)
    lab = np.where(padded, label, -1).reshape(shape)[..., :-1]
    length = np.where(padded, counts[label], 0).reshape(shape)[..., :-1]
    return np.moveaxis(lab, -1, axis), np.moveaxis(length, -1, axis)


def lane_width_cells(grid, radius: float, margin: float = 1.0) -> float:
    """The width [cells] a passage needs for two robots of ``radius`` to pass with ``margin``
    [m] to spare, ``2 * (2 radius) + margin``: a narrower free run makes a lane."""
    return (4.0 * float(radius) + float(margin)) / grid.resolution


def lane_cells(grid, radius: float, margin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(lane, controlled)``: boolean ``(height, width)`` masks of the free cells.

    A *lane* cell lies in a passage too narrow for two robots to pass each other with room to
    spare: the free run through it, across the map's rows or columns, is shorter than
    ``2 * (2 radius) + margin`` (2.2 m for the 0.3 m AGV: a 2 m passage is a lane; two AGVs
    meeting head-on there were measured stuck nose to nose).
    A *controlled* cell is a lane cell or a free cell next to one (a junction, an aisle's
    mouth): the traffic layer reserves those; it leaves open space to local avoidance.
    """
    free = ~np.asarray(grid.blocked, dtype=bool)
    need = lane_width_cells(grid, radius, margin)
    across_x = free_runs(free, axis=1)[1]  # run along the row: the width of a vertical passage
    across_y = free_runs(free, axis=0)[1]  # run along the column: the width of a horizontal passage
    lane = free & ((across_x < need) | (across_y < need))
    near = np.zeros_like(lane)
    near[1:, :] |= lane[:-1, :]
    near[:-1, :] |= lane[1:, :]
    near[:, 1:] |= lane[:, :-1]
    near[:, :-1] |= lane[:, 1:]
    return lane, free & (lane | near)


@numba.njit(cache=True)
def _nearest_between(samples, x, y, lo, hi):  # pragma: no cover - compiled
    """``(index, squared distance)`` of the sample in ``[lo, hi)`` nearest ``(x, y)``, the first
    of equals as ``np.argmin`` (-1, inf when the range is empty)."""
    k, best = -1, np.inf
    for i in range(lo, hi):
        dx = samples[i, 0] - x
        dy = samples[i, 1] - y
        d = dx * dx + dy * dy
        if d < best:
            k, best = i, d
    return k, best


@numba.njit(cache=True)
def _nearest_sample(samples, sample_s, s, x, y):  # pragma: no cover - compiled
    """Index of the sample nearest ``(x, y)`` among those from ``s - 0.5`` to ``s + 2.0`` [m] of
    path length; of all samples when that nearest one is more than 1.5 m away."""
    lo = np.searchsorted(sample_s, s - 0.5)
    hi = min(max(np.searchsorted(sample_s, s + 2.0), lo + 1), len(sample_s))
    k, best = _nearest_between(samples, x, y, lo, hi)
    if k < 0 or best > 1.5 * 1.5:
        k, best = _nearest_between(samples, x, y, 0, len(sample_s))
    return k


class RouteTrack:
    """A route's cells and a robot's progress along it, as the traffic layer and the DWA both
    see them: path length along the *plan* (not wherever local avoidance took the robot)."""

    def __init__(
        self, grid, waypoints: np.ndarray, radius: float, controlled: np.ndarray | None = None
    ) -> None:
        wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        self.grid = grid
        self.cells = route_cells(grid, wp, radius, controlled=controlled)
        self.ids = cell_ids(self.cells.cells, grid.width)
        self.samples, self.sample_s = polyline_points(wp, 0.1)
        self.length = self.cells.length
        self.s = 0.0

    def progress(self, x: float, y: float) -> float:
        """Update and return the progress [m]: the nearest sample near the last progress (a
        route may pass a place twice, by way of a bay); the whole route only when the robot is
        far from that stretch."""
        k = _nearest_sample(self.samples, self.sample_s, float(self.s), float(x), float(y))
        # between the samples: along the route's direction at the nearest one
        j = min(k + 1, len(self.samples) - 1)
        i = j - 1 if j > 0 else 0
        t = self.samples[j] - self.samples[i]
        L = float(np.hypot(*t))
        s = float(self.sample_s[k])
        if L > 1e-12:
            s += float((x - self.samples[k, 0]) * t[0] + (y - self.samples[k, 1]) * t[1]) / L
            s = min(max(s, float(self.sample_s[max(k - 1, 0)])), float(self.sample_s[j]))
        self.s = s
        return self.s

    def ahead(self) -> np.ndarray:
        """Indices of the cells still ahead of (or under) the robot."""
        return np.flatnonzero(self.cells.s_out >= self.s - 1e-9)

    def behind(self, radius_cells: float = 0.3) -> np.ndarray:
        """Mask of the cells touched only where the robot is now: behind it, not on its way."""
        c = self.cells
        return (c.s_in <= self.s + 1e-9) & (c.s_out <= self.s + radius_cells * self.grid.resolution)
