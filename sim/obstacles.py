"""Random obstacles (the grey cells of the paper's Fig. 1) and scenario files.

Random obstacles are static, unknown to the global planner, and placed with a seed on or
near the planned route, so that the AGV meets them and must rely on the DWA (and on sensed
obstacles fed back to the planner). They are never placed on or near the start or goal and
never so that they wall the start in. Whether the goal stays reachable is recorded per
scenario (``Scenario.reachable``), so benchmarks can report unreachable seeds apart.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import msgspec
import numpy as np
from scipy import ndimage

from services.core.grid import Grid, inflate
from services.core.limits import ROBOT_RADIUS

__all__ = [
    "CellObstacle",
    "DiscObstacle",
    "MovingDisc",
    "Walker",
    "Obstacle",
    "Scenario",
    "random_obstacles",
    "random_walkers",
    "goal_reachable",
    "blocked_with",
    "save_scenario",
    "load_scenario",
    "ScenarioError",
]


class CellObstacle(msgspec.Struct, frozen=True, kw_only=True, tag="cell", tag_field="kind"):
    """A square block of ``size x size`` grid cells whose lower-left cell is ``(i, j)``."""

    i: int
    j: int
    size: int = msgspec.field(default=1)


class DiscObstacle(msgspec.Struct, frozen=True, kw_only=True, tag="disc", tag_field="kind"):
    """A disc of radius ``r`` metres centred at ``(x, y)`` metres."""

    x: float
    y: float
    r: float


class MovingDisc(msgspec.Struct, frozen=True, kw_only=True, tag="moving", tag_field="kind"):
    """A disc of radius ``r`` [m] starting at ``(x, y)`` [m] with constant velocity
    ``(vx, vy)`` [m/s], bouncing off the map, the other obstacles and the robots."""

    x: float
    y: float
    r: float
    vx: float = 0.0
    vy: float = 0.0


WALKER_MODES = ("wander", "cross")


class Walker(msgspec.Struct, frozen=True, kw_only=True, tag="walker", tag_field="kind"):
    """A person-like disc of radius ``r`` [m] starting at ``(x, y)`` [m], walking at ``speed``
    [m/s] along routes that avoid the static world (``sim.walkers``).

    ``mode="wander"``: to random waypoints drawn from ``seed`` (or, when ``waypoints`` is given,
    to those in turn). ``mode="cross"``: back and forth between the two ``waypoints``, the ends
    of a segment across the AGV's route, the first one first. It stands still while its next
    position would overlap a robot or another obstacle, and gives the waypoint up after
    ``patience`` [s] of waiting.
    """

    x: float
    y: float
    r: float = 0.3  # [m] a person's shoulder half-width, about
    speed: float = 0.8  # [m/s] walking pace (issue #11: 0.3-1.2)
    mode: str = "wander"
    seed: int = 0
    waypoints: list[tuple[float, float]] = msgspec.field(default_factory=list)  # [m]
    patience: float = 3.0  # [s] waiting before the waypoint is given up


Obstacle = CellObstacle | DiscObstacle | MovingDisc | Walker
MOVING = (MovingDisc, Walker)  # the obstacles that move by themselves


class Scenario(msgspec.Struct, frozen=True, kw_only=True):
    """Everything needed to replay a mission exactly: map name, start, goal, obstacles."""

    map: str = ""
    start: tuple[float, float] = (0.0, 0.0)  # [m]
    goal: tuple[float, float] = (0.0, 0.0)  # [m]
    seed: int | None = None
    reachable: bool | None = None  # goal reachable from start in the true world (None = unknown)
    obstacles: list[Obstacle] = msgspec.field(default_factory=list)
    version: int = 1
    theta: float | None = None  # [rad] start heading (None: along the first segment of the route)


class ScenarioError(ValueError):
    """A scenario file that cannot be read; the message names the file and the field."""


def _check_obstacle(o: Obstacle, where: str) -> None:
    if isinstance(o, CellObstacle):
        if o.size < 1:
            raise ScenarioError(f"{where}: cell obstacle size must be >= 1, got {o.size}")
    elif not (math.isfinite(o.x) and math.isfinite(o.y) and math.isfinite(o.r) and o.r > 0):
        raise ScenarioError(f"{where}: disc obstacle needs finite x, y and r > 0, got {o}")
    elif isinstance(o, MovingDisc) and not (math.isfinite(o.vx) and math.isfinite(o.vy)):
        raise ScenarioError(f"{where}: moving disc needs a finite velocity, got {o}")
    elif isinstance(o, Walker):
        if o.mode not in WALKER_MODES:
            raise ScenarioError(f"{where}: walker mode must be 'wander' or 'cross', got {o.mode!r}")
        if not (math.isfinite(o.speed) and o.speed > 0 and math.isfinite(o.patience) and o.patience >= 0):
            raise ScenarioError(f"{where}: walker needs a finite speed > 0 and patience >= 0, got {o}")
        if o.mode == "cross" and len(o.waypoints) != 2:
            raise ScenarioError(f"{where}: a crossing walker needs 2 waypoints, got {len(o.waypoints)}")
        if not all(math.isfinite(v) for p in o.waypoints for v in p):
            raise ScenarioError(f"{where}: walker waypoints must be finite, got {o.waypoints}")


def blocked_with(grid: Grid, obstacles: Sequence[Obstacle]) -> np.ndarray:
    """The static map's cells plus every cell obstacle (discs are not rasterised here)."""
    b = grid.blocked.copy()
    for o in obstacles:
        if isinstance(o, CellObstacle):
            j0, i0 = max(o.j, 0), max(o.i, 0)
            b[j0 : max(o.j + o.size, 0), i0 : max(o.i + o.size, 0)] = True
    return b


def _rasterise_discs(
    grid: Grid, blocked: np.ndarray, obstacles: Sequence[Obstacle], moving: bool = False
) -> np.ndarray:
    """Cells whose square touches a disc obstacle, added to ``blocked`` (for reachability:
    moving discs only with ``moving=True``, as they do not stay where they start)."""
    b = blocked.copy()
    res = grid.resolution
    for o in obstacles:
        if not (isinstance(o, DiscObstacle) or (moving and isinstance(o, MOVING))):
            continue
        i0, j0 = grid.world_to_cell(o.x - o.r, o.y - o.r)
        i1, j1 = grid.world_to_cell(o.x + o.r, o.y + o.r)
        ii, jj = np.meshgrid(
            np.arange(max(i0, 0), min(i1, grid.width - 1) + 1),
            np.arange(max(j0, 0), min(j1, grid.height - 1) + 1),
        )
        cx, cy = grid.cell_center(ii, jj)
        dx = np.maximum(np.abs(o.x - cx) - res / 2, 0.0)
        dy = np.maximum(np.abs(o.y - cy) - res / 2, 0.0)
        hit = np.hypot(dx, dy) < o.r
        b[jj[hit], ii[hit]] = True
    return b


def _free_component(free: np.ndarray, cell: tuple[int, int]) -> np.ndarray:
    """Cells reachable from ``cell``: 8-connected moves that never cut a blocked corner.

    A diagonal move is allowed only when both orthogonal neighbours are free, and then the
    same two cells are already joined through either neighbour: the components are exactly
    the 4-connected ones.
    """
    i, j = cell
    h, w = free.shape
    if not (0 <= i < w and 0 <= j < h) or not free[j, i]:
        return np.zeros_like(free)
    labels, _ = ndimage.label(free, structure=ndimage.generate_binary_structure(2, 1))
    return labels == labels[j, i]


def goal_reachable(grid: Grid, obstacles: Sequence[Obstacle], start_xy, goal_xy, robot_radius: float) -> bool:
    """True when a disc of ``robot_radius`` can go from start to goal in the true world.

    Grid connectivity on the true occupancy (static map, cell obstacles, rasterised discs)
    inflated by the radius, 8-connected, diagonal moves only between two free orthogonal cells.
    """
    truth = _rasterise_discs(grid, blocked_with(grid, obstacles), obstacles)
    free = ~inflate(truth, robot_radius, grid.resolution)
    comp = _free_component(free, grid.world_to_cell(*start_xy))
    gi, gj = grid.world_to_cell(*goal_xy)
    return bool(grid.in_bounds(gi, gj) and comp[gj, gi])


def _route_points(routes, step: float) -> np.ndarray:
    """Points every ``step`` metres along one polyline (N, 2) or a list of them."""
    if isinstance(routes, np.ndarray) and routes.ndim == 2:
        routes = [routes]
    pts = []
    for r in routes:
        r = np.asarray(r, dtype=float).reshape(-1, 2)
        for a, b in zip(r[:-1], r[1:], strict=True):
            n = max(int(np.ceil(np.hypot(*(b - a)) / step)), 1)
            s = np.arange(n)[:, None] / n
            pts.append(a + s * (b - a))
        pts.append(r[-1:])
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def random_obstacles(
    grid: Grid,
    route,
    count: int,
    *,
    seed: int,
    start_xy,
    goal_xy,
    kind: str = "cell",
    size: float = 1,
    speed: float = 0.3,
    spread: float = 1.0,
    keep_out: float = 2.0,
    robot_radius: float = ROBOT_RADIUS,
    min_start_region: int = 12,
    max_tries: int = 2000,
) -> list[Obstacle]:
    """Place ``count`` random obstacles on or near ``route`` (the paper's grey cells).

    ``route``: the planned polyline (N, 2) metres, or a list of polylines (obstacles are then
    spread over all of them). Each obstacle is centred on a point drawn uniformly along the
    route plus a uniform offset of up to ``spread`` metres in x and y. ``kind="cell"`` makes
    ``size x size`` cell blocks, ``kind="disc"`` discs of radius ``size`` metres,
    ``kind="moving"`` such discs moving at ``speed`` [m/s] in a random direction. Rejected:
    overlap with the static map or another obstacle, any part closer than ``keep_out`` metres
    to the start or goal, and placements that leave the start fewer than ``min_start_region``
    free cells to move in (never enclose the start). The goal may become unreachable: check
    with ``goal_reachable``. Fewer than ``count`` obstacles come back only when ``max_tries``
    candidates were not enough.
    """
    if kind not in ("cell", "disc", "moving"):
        raise ValueError(f"obstacle kind must be 'cell', 'disc' or 'moving', got {kind!r}")
    if count < 0 or size <= 0:
        raise ValueError(f"need count >= 0 and size > 0, got count={count}, size={size}")
    rng = np.random.default_rng(seed)
    pts = _route_points(route, 0.25 * grid.resolution)
    if len(pts) == 0:
        raise ValueError("random_obstacles needs a route with at least one point")
    res = grid.resolution
    start, goal = np.asarray(start_xy, float), np.asarray(goal_xy, float)
    placed: list[Obstacle] = []
    occupied = grid.blocked.copy()  # static map + placed static obstacles, rasterised
    taken = occupied.copy()  # ... and the moving discs' starting cells
    for _ in range(max_tries):
        if len(placed) >= count:
            break
        c = pts[rng.integers(len(pts))] + rng.uniform(-spread, spread, 2)
        if kind == "cell":
            n = max(int(round(size)), 1)
            i, j = grid.world_to_cell(c[0] - (n - 1) * res / 2, c[1] - (n - 1) * res / 2)
            if i < 0 or j < 0 or i + n > grid.width or j + n > grid.height:
                continue
            cand: Obstacle = CellObstacle(i=i, j=j, size=n)
            lo = np.array(grid.cell_center(i, j)) - res / 2
            hi = lo + n * res
            gap = min(np.hypot(*np.maximum(np.maximum(lo - q, q - hi), 0.0)) for q in (start, goal))
        else:
            if not grid.contains(*c):
                continue
            if kind == "disc":
                cand = DiscObstacle(x=float(c[0]), y=float(c[1]), r=float(size))
            else:
                a = rng.uniform(-np.pi, np.pi)
                cand = MovingDisc(
                    x=float(c[0]),
                    y=float(c[1]),
                    r=float(size),
                    vx=speed * float(np.cos(a)),
                    vy=speed * float(np.sin(a)),
                )
            gap = min(np.hypot(*(c - start)), np.hypot(*(c - goal))) - size
        if gap < keep_out:
            continue
        mask = _rasterise_discs(
            grid, blocked_with(grid.with_blocked(np.zeros_like(occupied)), [cand]), [cand], moving=True
        )
        if (mask & taken).any():
            continue
        if isinstance(cand, MovingDisc):  # passes through: it never walls anything in for good
            placed.append(cand)
            taken |= mask
            continue
        free = ~inflate(occupied | mask, robot_radius, res)
        if _free_component(free, grid.world_to_cell(*start)).sum() < min_start_region:
            continue
        placed.append(cand)
        occupied |= mask
        taken |= mask
    return placed


def _segment_gap(a: np.ndarray, b: np.ndarray, q: np.ndarray) -> float:
    """[m] distance from point ``q`` to the segment ``a``-``b``."""
    ab = b - a
    t = float(np.clip(np.dot(q - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.hypot(*(a + t * ab - q)))


def random_walkers(
    grid: Grid,
    route,
    count: int,
    *,
    seed: int,
    start_xy,
    goal_xy,
    mode: str = "wander",
    speed_range: tuple[float, float] = (0.3, 1.2),
    radius: float = 0.3,
    keep_out: float = 2.0,
    obstacles: Sequence[Obstacle] = (),
    cross_length: tuple[float, float] = (3.0, 6.0),
    robot_radius: float = 0.3,
    max_tries: int = 2000,
) -> list[Walker]:
    """Place ``count`` walkers (issue #11), each with its own seed and a speed drawn uniformly
    from ``speed_range`` [m/s].

    ``mode="wander"``: start on a free cell centre anywhere on the map (``route`` unused).
    ``mode="cross"``: a segment of ``cross_length`` [m] (drawn, then cut 5 cm before the static
    world) perpendicular to ``route`` at a point drawn along it; it must reach at least
    ``robot_radius + radius + 0.2`` m to either side so the walker really leaves the AGV's lane;
    the walker starts somewhere on it. Rejected: anything within ``keep_out`` [m] (plus the
    radius) of the start or goal, overlap with ``obstacles`` (static ones are walls, moving ones
    are where they start) or with an earlier walker. Fewer than ``count`` come back only when
    ``max_tries`` candidates were not enough.
    """
    from sim.walkers import WalkGraph
    from sim.world import World

    if mode not in WALKER_MODES:
        raise ValueError(f"walker mode must be 'wander' or 'cross', got {mode!r}")
    lo, hi = (float(v) for v in speed_range)
    if count < 0 or radius <= 0 or not 0 < lo <= hi:
        raise ValueError(
            f"need count >= 0, radius > 0 and 0 < speed lo <= hi, got {count}, {radius}, {speed_range}"
        )
    rng = np.random.default_rng(seed)
    static = [o for o in obstacles if not isinstance(o, MOVING)]
    world = World(grid, static)
    graph = WalkGraph(grid, _rasterise_discs(grid, world.truth, static), radius)
    cells = graph.ids
    pts = _route_points(route, 0.25 * grid.resolution) if mode == "cross" else np.zeros((0, 2))
    if mode == "cross" and len(pts) < 3:
        raise ValueError("crossing walkers need a route of some length")
    if mode == "wander" and len(cells) == 0:
        return []
    ends = [np.asarray(start_xy, float), np.asarray(goal_xy, float)]
    taken = [(o.x, o.y, o.r) for o in obstacles if isinstance(o, MOVING)]
    side_min = robot_radius + radius + 0.2
    placed: list[Walker] = []

    def clear(p: np.ndarray) -> bool:  # 5 cm to spare, so the segment passes World.segment_clear
        return bool(world.distance(p[None, :], reach=radius + 0.1)[0] >= radius + 0.05)

    for _ in range(max_tries):
        if len(placed) >= count:
            break
        wps: list[tuple[float, float]] = []
        if mode == "wander":
            p = np.array(graph.centre(int(cells[rng.integers(len(cells))])))
            if min(np.hypot(*(p - q)) for q in ends) < keep_out + radius:
                continue
        else:
            k = int(rng.integers(1, len(pts) - 1))
            t = pts[k + 1] - pts[k - 1]
            if np.hypot(*t) < 1e-9:
                continue
            n = np.array([-t[1], t[0]]) / np.hypot(*t)
            half = rng.uniform(*cross_length) / 2
            reach = []  # [m] how far the segment goes to either side of the route
            for sgn in (1.0, -1.0):
                s, step = 0.0, 0.05
                while s + step <= half and clear(pts[k] + sgn * (s + step) * n):
                    s += step
                reach.append(s)
            if min(reach) < side_min or not clear(pts[k]):
                continue
            a, b = pts[k] + reach[0] * n, pts[k] - reach[1] * n
            if min(_segment_gap(a, b, q) for q in ends) < keep_out + radius:
                continue
            p = a + rng.uniform() * (b - a)
            first, second = (a, b) if rng.uniform() < 0.5 else (b, a)
            wps = [(float(first[0]), float(first[1])), (float(second[0]), float(second[1]))]
        if any(np.hypot(p[0] - x, p[1] - y) < radius + r + 0.1 for x, y, r in taken):
            continue
        speed = float(rng.uniform(lo, hi)) if hi > lo else lo
        w = Walker(
            x=float(p[0]), y=float(p[1]), r=float(radius), speed=speed, mode=mode,
            seed=int(rng.integers(2**31)), waypoints=wps,
        )  # fmt: skip
        placed.append(w)
        taken.append((w.x, w.y, w.r))
    return placed


def save_scenario(path: str | Path, scenario: Scenario) -> None:
    """Write a scenario as JSON (human-readable, replays exactly with ``load_scenario``)."""
    Path(path).write_bytes(msgspec.json.format(msgspec.json.encode(scenario), indent=2) + b"\n")


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario JSON file; errors name the file and the offending field."""
    p = Path(path)
    try:
        sc = msgspec.json.decode(p.read_bytes(), type=Scenario)
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read scenario file: {exc.strerror}") from exc
    except msgspec.DecodeError as exc:
        raise ScenarioError(f"{p}: invalid scenario: {exc}") from exc
    for k, o in enumerate(sc.obstacles):
        _check_obstacle(o, f"{p}: $.obstacles[{k}]")
    return sc
