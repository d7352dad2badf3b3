"""The world of a mission, built once for every command: ``agv-nav run``, ``sim`` and ``demo``.

A world is a map, robots with start poses, a goal and the obstacles unknown to the planner.
Random obstacles are placed on or near the route that the hybrid's own planner plans on the
static map (``place_obstacles``: one placement function, the planner service's defaults), and
a robot without a heading starts along the first segment of that route. The same seed thus
gives the same world in process and in the multi-process stack. A world can be saved as a
scenario file and replayed exactly (``--save-scenario``, ``--scenario``): the file records the
obstacles and the start heading, so a replay needs no planner to rebuild it.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from services.global_planner import registry
from sim.core import RobotSpec
from sim.obstacles import (
    Obstacle,
    Scenario,
    goal_reachable,
    load_scenario,
    random_obstacles,
    random_walkers,
    save_scenario,
)
from sim.params import SimParams

__all__ = [
    "DEFAULT_START",
    "DEFAULT_GOAL",
    "PLACEMENT",
    "OBSTACLE_KINDS",
    "WALKER_SPEEDS",
    "parse_speed",
    "WorldSpec",
    "route",
    "place_obstacles",
    "add_world_arguments",
    "world_from_args",
]

DEFAULT_START = (1.5, 1.5)  # [m] paper25, lower-left free cell centre
DEFAULT_GOAL = (23.5, 23.5)  # [m] paper25, upper-right
# the planner settings the placement route is planned with: those of the planner service and
# of agv-nav run (the improved A* with the paper's Manhattan H, eq. 3), from the planner registry
PLACEMENT = {
    "algorithm": registry.DEFAULT_ALGORITHM,
    "heuristic": registry.HYBRID_HEURISTIC,
    "keypoints": registry.DEFAULT_KEYPOINTS,
}
# --obstacle-kind: random_obstacles' kinds, then walkers (wandering, crossing the route)
OBSTACLE_KINDS = ("cell", "disc", "moving", "walker", "walker-cross")
WALKER_KINDS = {"walker": "wander", "walker-cross": "cross"}
WALKER_SPEEDS = (0.3, 1.2)  # [m/s] walkers' default speed range (issue #11)
WALKER_RADIUS = 0.3  # [m] walkers' default radius
DISC_SPEED = 0.3  # [m/s] moving discs' default speed


@dataclass(frozen=True)
class WorldSpec:
    """What the simulator needs: the static map, the true obstacles, the robots, the goal."""

    grid: Any
    map_name: str
    obstacles: list[Obstacle]
    robots: list[RobotSpec]
    goal: tuple[float, float] | None
    seed: int

    def scenario(self) -> Scenario:
        """The world as a scenario (the first robot's start and heading)."""
        r0 = self.robots[0]
        goal = self.goal if self.goal is not None else (r0.x, r0.y)
        return Scenario(
            map=self.map_name,
            start=(r0.x, r0.y),
            goal=goal,
            seed=self.seed,
            reachable=goal_reachable(self.grid, self.obstacles, (r0.x, r0.y), goal, SimParams().robot_radius),
            obstacles=self.obstacles,
            theta=r0.theta,
        )


def moving_world(obstacles: Sequence[Obstacle]) -> bool:
    """Does the world hold moving obstacles (the DWA then clears, tracks and predicts)?"""
    from sim.obstacles import MovingDisc, Walker

    return any(isinstance(o, MovingDisc | Walker) for o in obstacles)


def route(
    grid: Any, start: Sequence[float], goal: Sequence[float], robot_radius: float, **planner: Any
) -> np.ndarray:
    """The planner's route ``(N, 2)`` [m] on the static map (``PLACEMENT`` unless overridden)."""
    from services.global_planner import GlobalPlanner

    kw = {**PLACEMENT, **{k: v for k, v in planner.items() if v is not None}}
    return np.asarray(
        GlobalPlanner(grid, robot_radius=robot_radius, **kw).plan(start, goal).waypoints, dtype=float
    )


def heading_along(path: np.ndarray) -> float:
    """[rad] the direction of a path's first segment (0 for a single point)."""
    if len(path) < 2:
        return 0.0
    d = path[1] - path[0]
    return math.atan2(d[1], d[0])


def place_obstacles(
    grid: Any,
    routes: Sequence[np.ndarray],
    count: int,
    *,
    seed: int,
    start: Sequence[float],
    goal: Sequence[float],
    kind: str = "cell",
    size: float | None = None,
    speed: float | tuple[float, float] | None = None,
    robot_radius: float | None = None,
) -> list[Obstacle]:
    """``count`` random obstacles on or near ``routes`` (``sim.obstacles.random_obstacles``), or
    walkers (``random_walkers``: ``kind`` "walker" wanders, "walker-cross" crosses the routes).

    ``size``: cells per side, disc or walker radius [m] (default 1 for cells and discs, 0.3 m
    for walkers). ``speed`` [m/s]: one value, or for walkers a range ``(lo, hi)`` drawn per walker
    (default 0.3 for moving discs, 0.3-1.2 for walkers).
    """
    r = SimParams().robot_radius if robot_radius is None else robot_radius
    if kind in WALKER_KINDS:
        speeds = speed if isinstance(speed, tuple) else WALKER_SPEEDS if speed is None else (speed, speed)
        return list(
            random_walkers(
                grid, list(routes), count, seed=seed, start_xy=tuple(start), goal_xy=tuple(goal),
                mode=WALKER_KINDS[kind], speed_range=(float(speeds[0]), float(speeds[1])),
                radius=WALKER_RADIUS if size is None else size, robot_radius=r,
            )
        )  # fmt: skip
    if speed is None:
        v = DISC_SPEED
    elif isinstance(speed, int | float):
        v = float(speed)
    elif speed[0] == speed[1]:
        v = float(speed[0])
    else:
        raise ValueError(f"{kind} obstacles take one speed, not a range {speed[0]:g}-{speed[1]:g}")
    return random_obstacles(
        grid, list(routes), count, seed=seed, start_xy=tuple(start), goal_xy=tuple(goal),
        kind=kind, size=1.0 if size is None else size, speed=v, robot_radius=r,
    )  # fmt: skip


def parse_speed(text: str) -> tuple[float, float]:
    """``--obstacle-speed``: ``V`` or ``LO-HI`` [m/s], positive, ``LO <= HI``."""
    parts = text.split("-")
    try:
        lo, hi = (float(parts[0]), float(parts[-1])) if len(parts) <= 2 else (math.nan, math.nan)
    except ValueError:
        lo = hi = math.nan
    if not (0 < lo <= hi < math.inf):
        raise argparse.ArgumentTypeError(f"speed must be V or LO-HI in m/s with 0 < LO <= HI, got {text!r}")
    return lo, hi


# -- command line ------------------------------------------------------------------------------
def add_world_arguments(parser: argparse.ArgumentParser) -> None:
    """The world options shared by ``agv-nav run``, ``sim`` and ``demo``."""
    parser.add_argument("--map", default="paper25", help="bundled map name or a map file (default paper25)")
    parser.add_argument("--resolution", type=float, default=None, help="[m/cell] for image maps")
    parser.add_argument(
        "--random-obstacles",
        type=int,
        default=0,
        metavar="N",
        help="N random obstacles on or near the planned route, unknown to the planner",
    )
    parser.add_argument(
        "--obstacle-kind",
        choices=OBSTACLE_KINDS,
        default="cell",
        help="cell blocks, discs, moving discs, walkers wandering the free space, or walkers crossing "
        "the planned route (default cell)",
    )
    parser.add_argument(
        "--obstacle-speed",
        type=parse_speed,
        default=None,
        metavar="V|LO-HI",
        help=f"[m/s] of moving discs (default {DISC_SPEED:g}) or walkers, a range drawn per walker "
        f"(default {WALKER_SPEEDS[0]:g}-{WALKER_SPEEDS[1]:g})",
    )
    parser.add_argument(
        "--obstacle-size",
        type=float,
        default=None,
        help=f"cells per side, or disc radius [m] (default 1), or walker radius [m] "
        f"(default {WALKER_RADIUS:g})",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the obstacles and of any noise")
    parser.add_argument(
        "--scenario", type=Path, default=None, help="replay a scenario JSON (map, start, goal, obstacles)"
    )
    parser.add_argument(
        "--save-scenario", type=Path, default=None, help="write the world (a scenario JSON) to this file"
    )
    parser.add_argument(
        "--planner",
        choices=registry.algorithms(),
        default=PLACEMENT["algorithm"],
        help=f"global planner (default {PLACEMENT['algorithm']}); also plans the route random obstacles "
        "are placed near",
    )
    parser.add_argument(
        "--heuristic",
        default=PLACEMENT["heuristic"],
        choices=registry.HEURISTICS,
        help=f"planner heuristic (default: {PLACEMENT['heuristic']}, the paper's eq. 3; euclidean gives the "
        "improved A* its shortest paths, but sharper turns for the DWA)",
    )
    parser.add_argument("--radius", type=float, default=None, help="AGV footprint radius [m] (default 0.3)")
    registry.add_keypoints_argument(parser)


class WorldError(ValueError):
    """A world that cannot be built from the arguments; the message says why."""


def world_from_args(
    args: argparse.Namespace, robots: Sequence[tuple[str, float | None, float | None, float | None]] = ()
) -> WorldSpec:
    """Build the world of ``args`` (``add_world_arguments``); ``robots``: ``(id, x, y, theta)``
    with None for "from the scenario or the default". Writes ``--save-scenario``."""
    from services.global_planner import PlanningError, load_map
    from sim.obstacles import ScenarioError

    try:
        sc = load_scenario(args.scenario) if args.scenario else None
        map_name = sc.map if sc is not None and sc.map else args.map
        grid = load_map(map_name, resolution=args.resolution)
    except (ScenarioError, OSError, ValueError) as exc:  # ValueError: a map file the loaders refuse
        raise WorldError(str(exc)) from exc
    paper = (grid.width, grid.height) == (25, 25) and str(map_name).startswith("paper25")
    radius = args.radius if args.radius is not None else SimParams().robot_radius
    goal = getattr(args, "goal", None) or (
        tuple(sc.goal) if sc is not None else (DEFAULT_GOAL if paper else None)
    )
    specs = list(robots) or [("agv1", None, None, None)]
    starts = []
    for k, (rid, x, y, th) in enumerate(specs):
        if x is None or y is None:
            x, y = tuple(sc.start) if sc is not None else DEFAULT_START
            if th is None and sc is not None and k == 0:
                th = sc.theta
        starts.append((rid, float(x), float(y), th))
    obstacles: list[Obstacle] = list(sc.obstacles) if sc is not None else []
    routes: list[np.ndarray] = []
    keypoints = getattr(args, "keypoints", None)  # agv-nav run's; None: the registry's default
    planner = {"algorithm": args.planner, "heuristic": args.heuristic, "keypoints": keypoints}
    need_route = args.random_obstacles > 0 or any(th is None for *_, th in starts)
    if goal is not None and need_route:
        try:
            routes = [route(grid, (x, y), goal, radius, **planner) for _, x, y, _ in starts]
        except PlanningError as exc:
            if args.random_obstacles > 0:
                raise WorldError(f"no route to place obstacles on: {exc}") from exc
    if args.random_obstacles > 0:
        if not routes:
            raise WorldError("--random-obstacles needs a reachable --goal X,Y to place them near")
        try:
            obstacles += place_obstacles(
                grid, routes, args.random_obstacles, seed=args.seed, start=starts[0][1:3], goal=goal,
                kind=args.obstacle_kind, size=args.obstacle_size, speed=args.obstacle_speed,
                robot_radius=radius,
            )  # fmt: skip
        except ValueError as exc:
            raise WorldError(str(exc)) from exc
    fixed = [
        RobotSpec(rid, x, y, th if th is not None else (heading_along(routes[k]) if routes else 0.0))
        for k, (rid, x, y, th) in enumerate(starts)
    ]
    seed = args.seed if sc is None or sc.seed is None or args.random_obstacles > 0 else sc.seed
    world = WorldSpec(grid, str(map_name), obstacles, fixed, tuple(goal) if goal else None, int(seed))
    if getattr(args, "save_scenario", None):
        save_scenario(args.save_scenario, world.scenario())
    return world
