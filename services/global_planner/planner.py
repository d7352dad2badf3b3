"""``GlobalPlanner``: one facade over traditional A*, the improved key-point A* and Theta*.

It owns the raw grid (with the sensed updates) and its inflated copy (the configuration space
of a disc AGV, paper 1.1), keeps the per-map preprocessing (the key-point graph, built once
at construction for ``algorithm="improved"``), validates requests, converts world metres to
cell units and back, and returns one result type for every algorithm: the waypoints start,
turning points, goal (collinear cell steps compressed away).

``update`` applies cells that became blocked or free (random obstacles reported by sensors):
it re-inflates only a window around the changed cells, hands the changed inflated cells to
the key-point graph, and the next ``plan`` uses them.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from services.core.grid import Grid, inflation_kernel

from .astar import HEURISTICS, astar_free, compress_path, path_length, warm_up
from .errors import BadRequest, GoalOccupied, OutOfBounds, StartOccupied

__all__ = [
    "ALGORITHMS",
    "DEFAULT_HEURISTIC",
    "DEFAULT_TOLERANCE",
    "KEYPOINT_MODES",
    "GlobalPlanner",
    "PlanResult",
    "count_turning_points",
]

ALGORITHMS = ("improved", "astar", "theta")
KEYPOINT_MODES = ("cells", "corners", "paper")
# heuristic=None picks these: the paper's Manhattan (eq. 3) for the traditional A* it compares
# against; Euclidean for the any-angle searches, where it is admissible and consistent, so their
# paths never exceed the octile optimum (Manhattan does: up to 10 % over it on random512-10-0)
DEFAULT_HEURISTIC = {"improved": "euclidean", "astar": "manhattan", "theta": "euclidean"}
# tolerance=None picks this for the improved A* with the Euclidean heuristic: its search
# inflates H by (1 + tolerance) (weighted A*), so a path is at most 0.1 % longer than the
# shortest through the key points, for 1.2-2x fewer expansions on cluttered and room maps.
# With Manhattan or octile (inadmissible: already a weighted search) None means 0: the paper's
# improved A* runs as written
DEFAULT_TOLERANCE = 0.001


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned path: waypoints in metres (start, turning points, goal) and its figures."""

    waypoints: np.ndarray  # (N, 2) float [m], read-only
    length: float  # [m]
    turning_points: int  # interior waypoints where the heading changes
    expanded: int  # search nodes expanded
    planning_time_ms: float  # [ms] wall clock of the search incl. conversions
    algorithm: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (the CLI's and the nodes' ``ok`` reply)."""
        return {
            "ok": True,
            "algorithm": self.algorithm,
            "waypoints": [[float(x), float(y)] for x, y in self.waypoints],
            "length": float(self.length),
            "turning_points": int(self.turning_points),
            "expanded": int(self.expanded),
            "planning_time_ms": float(self.planning_time_ms),
        }


def count_turning_points(points: np.ndarray, tol: float = 1e-9) -> int:
    """Interior points of a polyline where the heading changes (by more than ``tol`` rad)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    seg = np.diff(pts, axis=0)
    seg = seg[np.hypot(seg[:, 0], seg[:, 1]) > 0]
    if len(seg) < 2:
        return 0
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    turn = np.abs((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi)
    return int(np.count_nonzero(turn > tol))


def _cells(name: str, cells: Any, grid: Grid) -> np.ndarray:
    if cells is None:
        return np.zeros((0, 2), dtype=np.int64)
    arr = np.asarray(cells)
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise BadRequest(f"{name} must be a (K, 2) array of (i, j) cells, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise BadRequest(f"{name} must hold integer (i, j) cells")
    arr = arr.astype(np.int64)
    bad = (arr[:, 0] < 0) | (arr[:, 0] >= grid.width) | (arr[:, 1] < 0) | (arr[:, 1] >= grid.height)
    if bad.any():
        i, j = arr[np.argmax(bad)]
        raise OutOfBounds(f"{name} cell ({i}, {j}) is outside the {grid.width} x {grid.height} grid")
    return arr


def _non_negative(name: str, value: Any, unit: str) -> float:
    """``value`` as a finite float >= 0, or ``BadRequest`` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BadRequest(f"{name} must be a number >= 0{unit}, got {value!r}") from None
    if not math.isfinite(v) or v < 0:
        raise BadRequest(f"{name} must be a finite number >= 0{unit}, got {value!r}")
    return v


@functools.cache
def _warm_up(algorithm: str, keypoints: str, heuristic: str) -> None:
    """Load the compiled kernels once per process (numba's cache: 0.05-0.2 s) on an 8 x 8 grid,
    so that the first real ``plan`` is not slowed by it."""
    b = np.zeros((8, 8), dtype=bool)
    b[3:5, 3:5] = True  # a block on the diagonal: the search must turn at a key point
    if algorithm == "astar":
        warm_up()
    elif algorithm == "theta":
        from .theta import theta_star

        theta_star(b, (0, 0), (7, 7), heuristic)
    else:
        from .improved import KeyPointGraph

        KeyPointGraph(b, mode=keypoints).search((0.5, 0.5), (7.5, 7.5), heuristic)
    compress_path(np.zeros((3, 2)))


class GlobalPlanner:
    """Plan on a static map with sensed updates; see the module docstring.

    ``algorithm``: ``"improved"`` (paper 2.1-2.3, key-point A*), ``"astar"`` (paper 1.2) or
    ``"theta"`` (Theta*, any-angle baseline). ``heuristic``: ``"manhattan"`` (the paper's
    eq. 3; inadmissible with diagonal or any-angle moves, so paths may be slightly longer),
    ``"euclidean"``, ``"octile"``, or ``None``: ``DEFAULT_HEURISTIC[algorithm]``.
    ``keypoints`` (improved only): ``"cells"`` (key points at cell centres diagonally off
    the inflated obstacle corners), ``"corners"`` (at the corners themselves: exact
    any-angle shortest paths with ``tolerance=0``) or ``"paper"`` (the literal Fig. 4 rule,
    incomplete in narrow passages). ``robot_radius`` [m]: inflation radius (circumscribed).
    ``tolerance`` (improved only): the search's H is weighted by ``1 + tolerance`` (weighted
    A*), so with the Euclidean heuristic a path is at most ``1 + tolerance`` times the shortest
    one through the key points; ``0`` for the exact optimum, ``None``: ``DEFAULT_TOLERANCE``
    with the Euclidean heuristic, 0 with the others.
    Larger values trade length for speed where the Euclidean bound is tight (cluttered maps:
    ``docs/improved-astar.md``).
    """

    def __init__(
        self,
        grid: Grid,
        algorithm: str = "improved",
        heuristic: str | None = None,
        keypoints: str = "cells",
        robot_radius: float = 0.0,
        tolerance: float | None = None,
    ) -> None:
        if not isinstance(grid, Grid):
            raise BadRequest(f"grid must be a Grid, got {type(grid).__name__}")
        if algorithm not in ALGORITHMS:
            raise BadRequest(f"unknown algorithm {algorithm!r}; expected one of {', '.join(ALGORITHMS)}")
        if heuristic is None:
            heuristic = DEFAULT_HEURISTIC[algorithm]
        if heuristic not in HEURISTICS:
            raise BadRequest(f"unknown heuristic {heuristic!r}; expected one of {', '.join(HEURISTICS)}")
        if keypoints not in KEYPOINT_MODES:
            raise BadRequest(
                f"unknown keypoints mode {keypoints!r}; expected one of {', '.join(KEYPOINT_MODES)}"
            )
        radius = _non_negative("robot_radius", robot_radius, " m")
        if tolerance is None:
            tolerance = DEFAULT_TOLERANCE if (algorithm, heuristic) == ("improved", "euclidean") else 0.0
        tol = _non_negative("tolerance", tolerance, "")
        if tol > 0 and algorithm != "improved":
            raise BadRequest(f"tolerance applies to the improved planner only, not to {algorithm!r}")
        self.algorithm = algorithm
        self.heuristic = heuristic
        self.tolerance = tol
        self.keypoints = keypoints
        self.robot_radius = radius
        self._kernel = inflation_kernel(radius, grid.resolution)
        self._raw = grid.blocked.copy()  # never mutate the caller's array
        self._grid = grid.with_blocked(self._raw)
        self._infl = np.ascontiguousarray(self._inflate(self._raw))
        self._inflated = grid.with_blocked(self._infl)
        self._free = np.ascontiguousarray(~self._infl, dtype=np.uint8)  # A*'s view, kept in step
        self._graph: Any = None
        t0 = time.perf_counter()
        _warm_up(algorithm, keypoints, heuristic)
        if algorithm == "improved":
            from .improved import KeyPointGraph

            self._graph = KeyPointGraph(self._infl, mode=keypoints)
        self.preprocessing_ms = (time.perf_counter() - t0) * 1e3

    # -- state ----------------------------------------------------------------------------------
    @property
    def grid(self) -> Grid:
        """The raw grid including every update."""
        return self._grid

    @property
    def inflated(self) -> Grid:
        """The inflated grid (configuration space) the planner searches."""
        return self._inflated

    def _inflate(self, raw: np.ndarray) -> np.ndarray:
        if self._kernel.sum() <= 1:
            return raw.copy()
        return ndimage.binary_dilation(raw, structure=self._kernel)

    # -- planning -------------------------------------------------------------------------------
    def _to_cell_units(self, name: str, xy: Any) -> tuple[tuple[float, float], tuple[float, float]]:
        """Validate a point [m]; return it and its position in cell units."""
        try:
            if isinstance(xy, str | bytes) or len(xy) != 2:
                raise BadRequest(f"{name} must be two numbers (x, y) in metres, got {xy!r}")
            x, y = float(xy[0]), float(xy[1])
        except (TypeError, ValueError):
            raise BadRequest(f"{name} must be two numbers (x, y) in metres, got {xy!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise BadRequest(f"{name} must be finite, got ({x}, {y})")
        g = self._grid
        cu = ((x - g.origin_x) / g.resolution, (y - g.origin_y) / g.resolution)
        if not (0 <= cu[0] < g.width and 0 <= cu[1] < g.height):
            x0, y0 = g.origin_x, g.origin_y
            x1, y1 = x0 + g.size_m[0], y0 + g.size_m[1]
            raise OutOfBounds(
                f"{name} ({x:g}, {y:g}) m is outside the map [{x0:g}, {x1:g}) x [{y0:g}, {y1:g}) m"
            )
        return (x, y), cu

    def plan(self, start_xy: Any, goal_xy: Any) -> PlanResult:
        """Plan from ``start_xy`` to ``goal_xy`` [m]; raises a ``PlanningError`` subclass."""
        t0 = time.perf_counter()
        sm, s = self._to_cell_units("start", start_xy)
        gm, g = self._to_cell_units("goal", goal_xy)
        sij = (int(s[0]), int(s[1]))
        gij = (int(g[0]), int(g[1]))
        if self._infl[sij[1], sij[0]]:
            raise StartOccupied(f"start ({sm[0]:g}, {sm[1]:g}) m {self._why_blocked(sij)}")
        if self._infl[gij[1], gij[0]]:
            raise GoalOccupied(f"goal ({gm[0]:g}, {gm[1]:g}) m {self._why_blocked(gij)}")
        if self.algorithm == "improved":
            pts, expanded = self._graph.search(s, g, self.heuristic, 1.0 + self.tolerance)  # a fresh array
            pts[0], pts[-1] = s, g
        else:
            if self.algorithm == "astar":
                cells, expanded = astar_free(self._free, sij, gij, HEURISTICS[self.heuristic])
                centres = np.asarray(cells, dtype=float).reshape(-1, 2) + 0.5
            else:
                from .theta import theta_star  # returns cell-centre points already

                centres, expanded = theta_star(self._infl, sij, gij, self.heuristic)
                centres = np.asarray(centres, dtype=float).reshape(-1, 2)
            # exact start -> its cell centre -> ... -> goal cell centre -> exact goal: each end
            # segment stays inside its own (free) cell
            pts = np.vstack([s, centres, g])
        pts = compress_path(pts)
        wp = np.array((self._grid.origin_x, self._grid.origin_y)) + pts * self._grid.resolution
        wp.flags.writeable = False
        elapsed = (time.perf_counter() - t0) * 1e3
        return PlanResult(
            waypoints=wp,
            length=path_length(wp),
            turning_points=max(len(wp) - 2, 0),  # compress_path keeps only turning points
            expanded=int(expanded),
            planning_time_ms=elapsed,
            algorithm=self.algorithm,
        )

    def plan_from(self, start_xy: Any, goal_xy: Any) -> PlanResult:
        """Plan for a robot standing at ``start_xy``: like ``plan``, except that a start inside
        the robot-radius margin of an obstacle (a robot that stopped close to a sensed obstacle)
        plans from the nearest free neighbouring cell and puts the true start first, so the
        controller starts from where the robot is. A start inside an obstacle itself still
        raises ``StartOccupied``.
        """
        try:
            return self.plan(start_xy, goal_xy)
        except StartOccupied:
            sm, s = self._to_cell_units("start", start_xy)
            i, j = int(s[0]), int(s[1])
            if self._raw[j, i]:
                raise
            best: tuple[float, tuple[float, float]] | None = None
            for dj in (-1, 0, 1):
                for di in (-1, 0, 1):
                    a, b = i + di, j + dj
                    if 0 <= a < self._grid.width and 0 <= b < self._grid.height and not self._infl[b, a]:
                        cx, cy = self._grid.cell_center(a, b)
                        d = math.hypot(float(cx) - sm[0], float(cy) - sm[1])
                        if best is None or d < best[0]:
                            best = (d, (float(cx), float(cy)))
            if best is None:
                raise
            res = self.plan(best[1], goal_xy)
        wp = np.vstack([np.asarray(sm, dtype=float)[None, :], res.waypoints])
        wp = compress_path(wp)
        wp.flags.writeable = False
        return PlanResult(
            waypoints=wp,
            length=path_length(wp),
            turning_points=count_turning_points(wp),
            expanded=res.expanded,
            planning_time_ms=res.planning_time_ms,
            algorithm=res.algorithm,
        )

    def _why_blocked(self, ij: tuple[int, int]) -> str:
        if self._raw[ij[1], ij[0]]:
            return f"is in an obstacle (cell {ij})"
        return f"is closer than the robot radius {self.robot_radius:g} m to an obstacle (cell {ij})"

    # -- map updates ----------------------------------------------------------------------------
    def update(self, blocked: Any = None, freed: Any = None) -> np.ndarray:
        """Apply raw cells ``(i, j)`` that became blocked / free; re-inflate locally.

        Returns the ``(K, 2)`` inflated cells whose state changed (also passed to the key-point
        graph). A cell listed in both is blocked (the safer reading of contradictory reports).
        """
        add = _cells("blocked", blocked, self._grid)
        rem = _cells("freed", freed, self._grid)
        touched = np.vstack([rem, add])
        if len(touched) == 0:
            return np.zeros((0, 2), dtype=np.int64)
        old_raw = self._raw[touched[:, 1], touched[:, 0]].copy()
        self._raw[rem[:, 1], rem[:, 0]] = False
        self._raw[add[:, 1], add[:, 0]] = True
        really = touched[old_raw != self._raw[touched[:, 1], touched[:, 0]]]
        if len(really) == 0:
            return np.zeros((0, 2), dtype=np.int64)
        changed = self._reinflate_locally(np.unique(really, axis=0))
        if len(changed) and self._graph is not None:
            self._graph.update(changed, self._infl)
        return changed

    def _reinflate_locally(self, cells: np.ndarray) -> np.ndarray:
        """Recompute the inflated grid in windows around ``cells``; return the cells that flipped.

        A raw cell affects inflated cells within the kernel's half-width ``n``; those depend on
        raw cells within ``2 n``. Nearby cells share one window (their bounding box) when that
        is no larger than separate windows.
        """
        n = self._kernel.shape[0] // 2 if self._kernel.sum() > 1 else 0
        hgt, wid = self._raw.shape
        lo, hi = cells.min(axis=0), cells.max(axis=0)
        side = 2 * n + 1
        if np.prod(hi - lo + side) <= len(cells) * side * side:
            groups = [(lo, hi)]
        else:
            groups = [(c, c) for c in cells]
        out = []
        for glo, ghi in groups:
            i0, j0 = max(int(glo[0]) - n, 0), max(int(glo[1]) - n, 0)
            i1, j1 = min(int(ghi[0]) + n + 1, wid), min(int(ghi[1]) + n + 1, hgt)
            if n == 0:
                new = self._raw[j0:j1, i0:i1].copy()
            else:
                pi0, pj0 = max(i0 - n, 0), max(j0 - n, 0)
                pi1, pj1 = min(i1 + n, wid), min(j1 + n, hgt)
                dil = ndimage.binary_dilation(self._raw[pj0:pj1, pi0:pi1], structure=self._kernel)
                new = dil[j0 - pj0 : j1 - pj0, i0 - pi0 : i1 - pi0]
            old = self._infl[j0:j1, i0:i1]
            jj, ii = np.nonzero(new != old)
            if len(jj):
                old[jj, ii] = new[jj, ii]
                self._free[j0:j1, i0:i1][jj, ii] = ~new[jj, ii]
                out.append(np.stack([ii + i0, jj + j0], axis=1))
        if not out:
            return np.zeros((0, 2), dtype=np.int64)
        return np.unique(np.vstack(out), axis=0).astype(np.int64)
