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

from . import registry
from .astar import compress_path, path_length
from .errors import BadRequest, GoalOccupied, OutOfBounds, StartOccupied
from .registry import DEFAULT_KEYPOINTS, DEFAULT_TOLERANCE, HEURISTICS, KEYPOINT_MODES, Search

__all__ = [
    "ALGORITHMS",
    "DEFAULT_HEURISTIC",
    "DEFAULT_TOLERANCE",
    "KEYPOINT_MODES",
    "GlobalPlanner",
    "PlanResult",
    "count_turning_points",
]

# views of the planner registry (services/global_planner/registry.py), the one source
ALGORITHMS = registry.algorithms()
DEFAULT_HEURISTIC = {name: spec.heuristic for name, spec in registry.PLANNERS.items()}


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
    search = registry.get(algorithm).factory(b, (~b).astype(np.uint8), keypoints)
    search.search((0.5, 0.5), (7.5, 7.5), (0, 0), (7, 7), heuristic, 1.0)
    compress_path(np.zeros((3, 2)))


class GlobalPlanner:
    """Plan on a static map with sensed updates; see the module docstring.

    ``algorithm``: a name of the planner registry (``registry.PLANNERS``): ``"improved"``
    (paper 2.1-2.3, key-point A*), ``"astar"`` (paper 1.2) or ``"theta"`` (Theta*, any-angle
    baseline). ``heuristic``: ``"manhattan"`` (the paper's eq. 3; inadmissible with diagonal or
    any-angle moves, so paths may be slightly longer), ``"euclidean"``, ``"octile"``, or
    ``None``: the registry's default of the algorithm.
    ``keypoints`` (improved only): ``"cells"`` (key points at cell centres diagonally off
    the inflated obstacle corners), ``"corners"`` (at the corners themselves: exact
    any-angle shortest paths with ``tolerance=0``) or ``"paper"`` (the literal Fig. 4 rule,
    incomplete in narrow passages). ``robot_radius`` [m]: inflation radius (circumscribed).
    ``tolerance`` (improved only): the search's H is weighted by ``1 + tolerance`` (weighted
    A*), so with the Euclidean heuristic a path is at most ``1 + tolerance`` times the shortest
    one through the key points; ``0`` for the exact optimum, ``None``: the registry's rule
    (``DEFAULT_TOLERANCE`` with the Euclidean heuristic, 0 with the others).
    Larger values trade length for speed where the Euclidean bound is tight (cluttered maps:
    ``docs/improved-astar.md``).
    """

    def __init__(
        self,
        grid: Grid,
        algorithm: str = "improved",
        heuristic: str | None = None,
        keypoints: str = DEFAULT_KEYPOINTS,
        robot_radius: float = 0.0,
        tolerance: float | None = None,
    ) -> None:
        if not isinstance(grid, Grid):
            raise BadRequest(f"grid must be a Grid, got {type(grid).__name__}")
        spec = self._spec(algorithm)
        if heuristic is None:
            heuristic = spec.heuristic
        if heuristic not in HEURISTICS:
            raise BadRequest(f"unknown heuristic {heuristic!r}; expected one of {', '.join(HEURISTICS)}")
        if keypoints not in KEYPOINT_MODES:
            raise BadRequest(
                f"unknown keypoints mode {keypoints!r}; expected one of {', '.join(KEYPOINT_MODES)}"
            )
        radius = _non_negative("robot_radius", robot_radius, " m")
        if tolerance is None:
            tolerance = spec.default_tolerance(heuristic)
        tol = _non_negative("tolerance", tolerance, "")
        if tol > 0 and not spec.weighted:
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
        # algorithm -> its search on this map; others than our own are built on first request
        self._searches: dict[str, Search] = {}
        t0 = time.perf_counter()
        self._search(algorithm)
        self.preprocessing_ms = (time.perf_counter() - t0) * 1e3

    @staticmethod
    def _spec(algorithm: str) -> registry.PlannerSpec:
        if algorithm not in registry.PLANNERS:
            names = ", ".join(registry.PLANNERS)
            raise BadRequest(f"unknown algorithm {algorithm!r}; expected one of {names}")
        return registry.PLANNERS[algorithm]

    def _search(self, algorithm: str) -> Search:
        """The search of ``algorithm`` on this map (its preprocessing runs once, on first use)."""
        search = self._searches.get(algorithm)
        if search is None:
            heuristic = self.heuristic if algorithm == self.algorithm else self._spec(algorithm).heuristic
            _warm_up(algorithm, self.keypoints, heuristic)
            search = self._spec(algorithm).factory(self._infl, self._free, self.keypoints)
            self._searches[algorithm] = search
        return search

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

    def plan(self, start_xy: Any, goal_xy: Any, algorithm: str = "") -> PlanResult:
        """Plan from ``start_xy`` to ``goal_xy`` [m]; raises a ``PlanningError`` subclass.

        ``algorithm``: another registered planner for this request (a goal's or a query's
        choice), with that planner's default heuristic and tolerance; ``""``: this planner's own.
        """
        t0 = time.perf_counter()
        algorithm = algorithm or self.algorithm
        if algorithm == self.algorithm:
            heuristic, tolerance = self.heuristic, self.tolerance
        else:
            spec = self._spec(algorithm)
            heuristic, tolerance = spec.heuristic, spec.default_tolerance(spec.heuristic)
        search = self._search(algorithm)
        sm, s = self._to_cell_units("start", start_xy)
        gm, g = self._to_cell_units("goal", goal_xy)
        sij = (int(s[0]), int(s[1]))
        gij = (int(g[0]), int(g[1]))
        if self._infl[sij[1], sij[0]]:
            raise StartOccupied(f"start ({sm[0]:g}, {sm[1]:g}) m {self._why_blocked(sij)}")
        if self._infl[gij[1], gij[0]]:
            raise GoalOccupied(f"goal ({gm[0]:g}, {gm[1]:g}) m {self._why_blocked(gij)}")
        pts, expanded = search.search(s, g, sij, gij, heuristic, 1.0 + tolerance)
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
            algorithm=algorithm,
        )

    def plan_from(self, start_xy: Any, goal_xy: Any, algorithm: str = "") -> PlanResult:
        """Plan for a robot standing at ``start_xy``: like ``plan``, except that a start inside
        the robot-radius margin of an obstacle (a robot that stopped close to a sensed obstacle)
        plans from the nearest free neighbouring cell and puts the true start first, so the
        controller starts from where the robot is. A start inside an obstacle itself still
        raises ``StartOccupied``.
        """
        try:
            return self.plan(start_xy, goal_xy, algorithm)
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
            res = self.plan(best[1], goal_xy, algorithm)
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
    def raw_blocked(self, cells: np.ndarray) -> np.ndarray:
        """``(K,)`` bool: is each raw cell ``(i, j)`` (on the grid) blocked now, sensed ones included?"""
        c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        return self._raw[c[:, 1], c[:, 0]].copy()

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
        if len(changed):
            for search in self._searches.values():
                search.update(changed, self._infl)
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
