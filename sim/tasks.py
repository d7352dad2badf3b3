"""A stream of pick-and-drop tasks for a fleet: stations on a map, and who goes where next.

Part of the simulated world (``SimCore`` feeds each robot its next goal the moment its last one
ends), so that a fleet run stays a pure function of (map, robots, seed). Pure: no transport.

* ``Stations``: pick stations (where loads wait), drop stations (where they go), parking cells
  (where robots start). ``stations_from_map`` derives them from a map; ``load_stations`` reads
  them from a JSON file ``{"picks": [[x, y], ...], "drops": [...], "parking": [...]}`` [m].
* ``TaskStream``: per robot, a task is a pick goal then a drop goal; it is finished when the
  drop is reached. A failed pick or drop abandons the task, and the next goal is a new pick.
  No robot is sent where another robot's current goal is.
"""

from __future__ import annotations

import json
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy import ndimage

from services.core.grid import Grid, inflate

__all__ = [
    "Stations",
    "StationError",
    "TaskGoal",
    "TaskStream",
    "stations_from_map",
    "load_stations",
    "stations_for",
    "PICK",
    "DROP",
]

PICK, DROP = "pick", "drop"
PICK_SPACING = 2.0  # [m] between two pick stations (a robot's footprint plus one to pass it)
DROP_SPACING = 3.0  # [m] between two drop stations
PARK_SPACING = 2.0  # [m] between two parking cells (robots start apart)
OPEN_CLEARANCE = 3.0  # [cells] an open area: this far from any obstacle (or the map's edge)
GOAL_GAP = 1.5  # [m] no goal this close to another robot's current goal (a neighbouring cell)


class StationError(ValueError):
    """Stations that cannot be used on this map; the message says which and why."""


Point = tuple[float, float]


@dataclass(frozen=True)
class Stations:
    """Pick, drop and parking points [m] (cell centres when derived from a map)."""

    picks: list[Point]
    drops: list[Point]
    parking: list[Point]

    def to_json(self) -> str:
        return json.dumps({"picks": self.picks, "drops": self.drops, "parking": self.parking})


# -- from a map --------------------------------------------------------------------------------
def _reachable(grid: Grid, robot_radius: float) -> np.ndarray:
    """The largest 4-connected region of cells a disc of ``robot_radius`` can stand on."""
    free = ~inflate(grid.blocked, robot_radius, grid.resolution)
    labels, n = ndimage.label(free, structure=ndimage.generate_binary_structure(2, 1))
    if n == 0:
        raise StationError(f"{grid.name or 'map'}: no free cell for a robot of radius {robot_radius:g} m")
    sizes = np.bincount(labels.ravel())[1:]
    return labels == 1 + int(np.argmax(sizes))


def _clearance(grid: Grid) -> np.ndarray:
    """[cells] from each cell centre to the nearest blocked cell centre or past the map's edge."""
    padded = np.pad(~grid.blocked, 1, constant_values=False)
    return ndimage.distance_transform_edt(padded)[1:-1, 1:-1]


def _narrow(grid: Grid) -> np.ndarray:
    """Free cells between two obstacles on opposite sides: one-cell aisles (map edge counts)."""
    b = np.pad(grid.blocked, 1, constant_values=True)
    up, down, left, right = b[2:, 1:-1], b[:-2, 1:-1], b[1:-1, :-2], b[1:-1, 2:]
    return ~grid.blocked & ((up & down) | (left & right))


def _thin(cells: np.ndarray, spacing: float) -> np.ndarray:
    """Greedy, in the given order: keep a cell when no kept cell is closer than ``spacing``."""
    kept: list[np.ndarray] = []
    for c in cells:
        if not kept or np.min(np.hypot(*(np.asarray(kept) - c).T)) >= spacing - 1e-9:
            kept.append(c)
    return np.asarray(kept, dtype=float).reshape(-1, 2)


def _centres(grid: Grid, cells: np.ndarray) -> list[Point]:
    return [(float(x), float(y)) for x, y in grid.cells_to_world(cells)]


def _cells(mask: np.ndarray) -> np.ndarray:
    """``(i, j)`` of the set cells, row by row (row-major: deterministic)."""
    j, i = np.nonzero(mask)
    return np.stack([i, j], axis=1).astype(float)


def _far_from(cells: np.ndarray, others: np.ndarray, gap: float) -> np.ndarray:
    if len(others) == 0 or len(cells) == 0:
        return cells
    d = np.hypot(cells[:, None, 0] - others[None, :, 0], cells[:, None, 1] - others[None, :, 1])
    return cells[d.min(axis=1) >= gap]


def stations_from_map(grid: Grid, robot_radius: float) -> Stations:
    """Stations of a map, every one reachable from every other by a disc of ``robot_radius``.

    A map with one-cell aisles (a warehouse: shelf blocks with aisles between them) gets its
    picks in the aisles, beside the shelves, 2 m apart; its drops in the open areas at its left
    and right ends (the outermost columns at least three cells from any obstacle), 3 m apart;
    its parking cells four columns further in, 2 m apart. Any other map: cells at least two
    cells from any obstacle, 3 m apart, dealt out in turn as pick, drop, parking.
    """
    res = grid.resolution
    reach = _reachable(grid, robot_radius)
    clear = _clearance(grid)
    aisles = reach & _narrow(grid)
    open_ = reach & (clear >= OPEN_CLEARANCE)
    if aisles.sum() >= 0.1 * reach.sum() and open_.any():
        picks = _thin(_cells(aisles), PICK_SPACING / res)
        cols = np.nonzero(open_.any(axis=0))[0]
        lo, hi = int(cols.min()), int(cols.max())
        ends = np.zeros_like(open_)
        ends[:, [lo, hi]] = True
        drops = _thin(_cells(open_ & ends), DROP_SPACING / res)
        inner = np.zeros_like(open_)
        inner[:, [min(lo + 4, hi), max(hi - 4, lo)]] = True
        parking = _thin(_far_from(_cells(open_ & inner), drops, GOAL_GAP / res), PARK_SPACING / res)
    else:
        spread = _thin(_cells(reach & (clear >= 2.0)), DROP_SPACING / res)
        if len(spread) < 3:
            spread = _thin(_cells(reach), PARK_SPACING / res)
        picks, drops, parking = spread[0::3], spread[1::3], spread[2::3]
    st = Stations(_centres(grid, picks), _centres(grid, drops), _centres(grid, parking))
    if not st.picks or not st.drops or not st.parking:
        raise StationError(
            f"{grid.name or 'map'}: found {len(st.picks)} picks, {len(st.drops)} drops and "
            f"{len(st.parking)} parking cells; give a stations file"
        )
    return st


# -- from a file -------------------------------------------------------------------------------
def load_stations(path: str | Path, grid: Grid, robot_radius: float) -> Stations:
    """Read ``{"picks": [[x, y], ...], "drops": [...], "parking": [...]}`` [m] and check every
    point: on the map, where a robot of ``robot_radius`` fits, all reachable from each other.
    ``parking`` may be left out: then the map's own parking cells (``stations_from_map``)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise StationError(f"{path}: cannot read the stations file ({exc.strerror or exc})") from exc
    except ValueError as exc:
        raise StationError(f"{path}: not JSON ({exc})") from exc
    if not isinstance(doc, dict):
        raise StationError(f"{path}: expected an object with picks, drops and parking")
    unknown = sorted(set(doc) - {"picks", "drops", "parking"})
    if unknown:
        raise StationError(f"{path}: unknown keys {unknown} (expected picks, drops, parking)")
    reach = _reachable(grid, robot_radius)
    got: dict[str, list[Point]] = {}
    for key in ("picks", "drops", "parking"):
        if key not in doc:
            if key == "parking":
                got[key] = stations_from_map(grid, robot_radius).parking
                continue
            raise StationError(f"{path}: no {key!r} list")
        pts = doc[key]
        if not isinstance(pts, list) or not pts:
            raise StationError(f"{path}: {key!r} must be a non-empty list of [x, y] points")
        got[key] = [_check_point(path, f"{key}[{n}]", p, grid, reach) for n, p in enumerate(pts)]
    return Stations(got["picks"], got["drops"], got["parking"])


def _check_point(path: Path, where: str, p: object, grid: Grid, reach: np.ndarray) -> Point:
    vals = p if isinstance(p, list) and len(p) == 2 else []
    nums = [float(v) for v in vals if isinstance(v, int | float) and not isinstance(v, bool)]
    if len(nums) != 2 or not all(math.isfinite(v) for v in nums):
        raise StationError(f"{path}: {where} must be [x, y] in metres, got {p!r}")
    x, y = nums
    i, j = grid.world_to_cell(x, y)
    if not grid.in_bounds(i, j):
        raise StationError(f"{path}: {where} ({x:g}, {y:g}) is off the map")
    if grid.blocked[j, i]:
        raise StationError(f"{path}: {where} ({x:g}, {y:g}) is inside an obstacle")
    if not reach[j, i]:
        raise StationError(
            f"{path}: {where} ({x:g}, {y:g}) is too close to an obstacle for the robot, or cut off "
            "from the map's main free area"
        )
    return x, y


def stations_for(source: str, grid: Grid, robot_radius: float) -> Stations:
    """``--tasks``: ``auto`` (from the map) or a stations file."""
    if source == "auto":
        return stations_from_map(grid, robot_radius)
    return load_stations(source, grid, robot_radius)


# -- the stream --------------------------------------------------------------------------------
class TaskGoal(NamedTuple):
    """A robot's next goal: where, what kind (pick/drop), which task."""

    x: float
    y: float
    kind: str
    task_id: str


class TaskStream:
    """Per robot: pick, drop, pick, drop, ... at random stations, deterministic per seed.

    Each robot draws from its own generator (seeded by ``seed`` and its id), among the stations
    at least ``gap`` [m] from every other robot's current goal and from its own last one.
    ``end_goal(robot, reached)`` reports how the current goal ended; ``next_goal(robot)`` gives
    the next (a drop after a reached pick, else a new task's pick).
    """

    def __init__(self, stations: Stations, robot_ids: Sequence[str], seed: int = 0, gap: float = GOAL_GAP):
        self.stations = stations
        self.ids = list(dict.fromkeys(robot_ids))
        self.seed = int(seed)
        self.gap = float(gap)
        n = len(self.ids)
        if len(stations.picks) < n or len(stations.drops) < n:
            raise StationError(
                f"{n} robots need at least {n} picks and {n} drops, got {len(stations.picks)} and "
                f"{len(stations.drops)}"
            )
        self._rng = {
            r: np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(r.encode())]) for r in self.ids
        }
        self._pts = {PICK: np.asarray(stations.picks, float), DROP: np.asarray(stations.drops, float)}
        self._current: dict[str, TaskGoal] = {}
        self._last: dict[str, TaskGoal] = {}
        self._drop_for: dict[str, str] = {}  # robot -> the task whose pick it reached
        self._count = dict.fromkeys(self.ids, 0)

    def current(self, robot: str) -> TaskGoal | None:
        return self._current.get(robot)

    def end_goal(self, robot: str, reached: bool) -> None:
        """The robot's current goal ended (``reached`` or not): it no longer holds its station."""
        g = self._current.pop(robot, None)
        if g is None:
            return
        self._last[robot] = g
        if reached and g.kind == PICK:
            self._drop_for[robot] = g.task_id
        else:
            self._drop_for.pop(robot, None)

    def next_goal(self, robot: str) -> TaskGoal:
        """The robot's next goal; a current goal not ended yet counts as abandoned."""
        if robot not in self._rng:
            raise KeyError(f"robot {robot!r} is not in this task stream ({', '.join(self.ids)})")
        if robot in self._current:
            self.end_goal(robot, reached=False)
        task = self._drop_for.pop(robot, None)
        kind = DROP if task is not None else PICK
        if task is None:
            self._count[robot] += 1
            task = f"{robot}-t{self._count[robot]}"
        pts = self._pts[kind]
        x, y = pts[self._draw(robot, pts)]
        g = self._current[robot] = TaskGoal(float(x), float(y), kind, task)
        return g

    def _draw(self, robot: str, pts: np.ndarray) -> int:
        taken = [(g.x, g.y) for r, g in self._current.items() if r != robot]
        last = self._last.get(robot)
        near = np.zeros(len(pts), dtype=bool)
        for x, y in taken + ([(last.x, last.y)] if last is not None else []):
            near |= np.hypot(pts[:, 0] - x, pts[:, 1] - y) < self.gap
        ok = np.nonzero(~near)[0]
        if len(ok) == 0:  # crowded: only the very stations others are sent to are out
            same = np.zeros(len(pts), dtype=bool)
            for x, y in taken:
                same |= np.hypot(pts[:, 0] - x, pts[:, 1] - y) < 1e-6
            ok = np.nonzero(~same)[0]
        return int(ok[self._rng[robot].integers(len(ok))])
