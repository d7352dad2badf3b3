"""``agv-nav run``: the hybrid A*-DWA (the paper's Fig. 9) in one process, and its metrics.

Plan once with the chosen global planner, hand the key-point path to the DWA, then loop at
the fixed step ``dt``: odometry and a range scan from the simulator, one DWA cycle, one
simulator step. When the controller asks for a new plan (it is blocked or makes no
progress) the cells it sensed since the last replan go to ``planner.update`` and the planner
replans from the current pose; when no path exists the controller is told so and the mission fails with
that reason. Nothing here imports zenoh or rerun: the Zenoh nodes wrap the same libraries.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import msgspec
import numpy as np

from services.core.args import xy_arg
from services.global_planner import registry
from services.global_planner.registry import add_tolerance_argument
from sim.metrics import Metrics, Trace, compute_metrics
from sim.obstacles import Obstacle, Scenario, goal_reachable, load_scenario, random_obstacles, save_scenario
from sim.params import SimParams
from sim.simulator import Simulator
from sim.world import World

__all__ = ["DEFAULT_START", "DEFAULT_GOAL", "run_mission", "add_arguments", "main"]

DEFAULT_START = (1.5, 1.5)  # [m] paper25, lower-left free cell centre
DEFAULT_GOAL = (23.5, 23.5)  # [m] paper25, upper-right
ROBOT = "agv1"


def run_mission(
    grid,
    start: tuple[float, float] = DEFAULT_START,
    goal: tuple[float, float] = DEFAULT_GOAL,
    *,
    obstacles: Sequence[Obstacle] = (),
    planner: str = registry.DEFAULT_ALGORITHM,
    heuristic: str | None = registry.HYBRID_HEURISTIC,
    keypoints: str = registry.DEFAULT_KEYPOINTS,
    tolerance: float | None = None,
    radius: float | None = None,
    max_time: float = 200.0,
    sim_params: SimParams | None = None,
    dwa_params=None,
    seed: int = 0,
    theta0: float | None = None,
    trace: Trace | None = None,
    check_reachable: bool = True,
) -> Metrics:
    """One mission on ``grid`` with ``obstacles`` unknown to the planner; returns its metrics.

    ``radius`` [m]: the AGV's disc footprint, used by the simulator, the DWA and the planner's
    inflation (default ``SimParams.robot_radius``). ``theta0`` [rad]: initial heading, by
    default along the first path segment. ``trace``: filled with the per-step samples.
    """
    from services.global_planner import GlobalPlanner, NoPath, PlanningError
    from services.local_dwa import DWAController, DWAParams, RobotState

    wall0 = time.perf_counter()
    sp = sim_params or SimParams()
    if radius is not None:
        sp = msgspec.structs.replace(sp, robot_radius=float(radius))
    r = sp.robot_radius
    tr = trace if trace is not None else Trace()
    base = {"planner": planner, "seed": seed, "obstacles": len(obstacles)}
    if check_reachable:
        base["goal_reachable"] = goal_reachable(grid, obstacles, start, goal, r)

    gp = GlobalPlanner(
        grid, algorithm=planner, heuristic=heuristic, keypoints=keypoints, robot_radius=r, tolerance=tolerance
    )
    try:
        first = gp.plan(start, goal)
    except PlanningError as exc:
        return Metrics(
            reached=False, status="failed", reason=exc.code, wall_time_s=time.perf_counter() - wall0, **base
        )
    tr.paths.append(np.asarray(first.waypoints, dtype=float).copy())
    path = np.asarray(first.waypoints, dtype=float)
    if theta0 is None:
        seg = path[1] - path[0] if len(path) > 1 else np.array([1.0, 0.0])
        theta0 = math.atan2(seg[1], seg[0])
    sim = Simulator(World(grid, obstacles), sp, robots={ROBOT: (start[0], start[1], theta0)}, seed=seed)
    ctrl = DWAController(grid, dwa_params or DWAParams(), robot_radius=r)
    ctrl.set_path(path)

    status, reason, t_goal = "timeout", f"no arrival within {max_time:g} s", None
    replans, replan_ms = 0, 0.0
    pending: list[np.ndarray] = []  # sensed cells not yet given to the planner
    k_max = int(math.ceil(max_time / sp.dt - 1e-9))
    tr.add(sim.t, sim.state(ROBOT), sim.clearance(ROBOT))
    while sim.k < k_max:
        odom = sim.odometry(ROBOT)
        scan = sim.scan(ROBOT)
        c0 = time.perf_counter()
        out = ctrl.step(RobotState(odom.x, odom.y, odom.theta, odom.v, odom.w), scan.points_xy)
        tr.cycle_ms.append((time.perf_counter() - c0) * 1e3)
        if out.state in ("reached", "failed"):
            status, reason = out.state, out.reason
            t_goal = sim.t if out.state == "reached" else None
            break
        # the controller reports each sensed cell once, in whatever cycle it first sees it:
        # keep them all for the planner, which takes them at the next replan
        cells = np.asarray(out.obstacle_cells, dtype=np.int64).reshape(-1, 2)
        inside = (
            (cells[:, 0] >= 0) & (cells[:, 0] < grid.width) & (cells[:, 1] >= 0) & (cells[:, 1] < grid.height)
        )
        cells = cells[inside]  # the map edge is a wall the planner knows already
        if len(cells):
            pending.append(cells)
        if out.replan:
            replans += 1
            try:
                if pending:
                    gp.update(blocked=np.unique(np.concatenate(pending), axis=0))
                    pending.clear()
                res = gp.plan_from((odom.x, odom.y), goal)
                replan_ms += res.planning_time_ms
                wp = np.array(res.waypoints, dtype=float)
                ctrl.set_path(wp)
                tr.paths.append(wp.copy())
            except NoPath:
                ctrl.fail("no_path")
                status, reason = "failed", "no_path"
                break
            except PlanningError as exc:
                ctrl.fail(exc.code)
                status, reason = "failed", exc.code
                break
        sim.step({ROBOT: (out.v, out.w)})
        tr.add(sim.t, sim.state(ROBOT), sim.clearance(ROBOT))

    final = sim.state(ROBOT)
    return compute_metrics(
        tr,
        reached=status == "reached",
        status=status,
        reason=reason,
        collisions=len(sim.collisions),
        time_to_goal=t_goal,
        sim_time=sim.t,
        goal_error=math.hypot(final.x - goal[0], final.y - goal[1]),
        path_length=float(first.length),
        turning_points=int(first.turning_points),
        planning_time_ms=float(first.planning_time_ms),
        replan_time_ms=replan_ms,
        replans=replans,
        wall_time_s=time.perf_counter() - wall0,
        **base,
    )


# -- command line ------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", default="paper25", help="bundled map name or a map file (default paper25)")
    parser.add_argument("--resolution", type=float, default=None, help="[m/cell] for image maps")
    parser.add_argument("--start", type=xy_arg, default=None, help=f"X,Y [m] (default {DEFAULT_START})")
    parser.add_argument("--goal", type=xy_arg, default=None, help=f"X,Y [m] (default {DEFAULT_GOAL})")
    parser.add_argument(
        "--theta", type=float, default=None, help="initial heading [rad] (default: along the path)"
    )
    parser.add_argument("--planner", choices=registry.algorithms(), default=registry.DEFAULT_ALGORITHM)
    parser.add_argument(
        "--heuristic",
        default=registry.HYBRID_HEURISTIC,
        choices=registry.HEURISTICS,
        help="planner heuristic (default: %(default)s, the paper's eq. 3, for every planner of the hybrid; "
        "euclidean gives the improved A* its shortest paths, but sharper turns for the DWA)",
    )
    parser.add_argument(
        "--keypoints",
        default=registry.DEFAULT_KEYPOINTS,
        choices=registry.KEYPOINT_MODES,
        help="key-point rule of the improved planner (default: %(default)s)",
    )
    add_tolerance_argument(parser)
    parser.add_argument(
        "--random-obstacles",
        type=int,
        default=0,
        metavar="N",
        help="N random obstacles on or near the planned route, unknown to the planner",
    )
    parser.add_argument("--obstacle-kind", choices=("cell", "disc", "moving"), default="cell")
    parser.add_argument("--obstacle-speed", type=float, default=0.3, help="[m/s] of moving discs")
    parser.add_argument("--obstacle-size", type=float, default=1.0, help="cells per side, or disc radius [m]")
    parser.add_argument("--seed", type=int, default=0, help="seed of the obstacles and of any noise")
    parser.add_argument(
        "--scenario", type=Path, default=None, help="replay a scenario JSON (map, start, goal, obstacles)"
    )
    parser.add_argument(
        "--save-scenario", type=Path, default=None, help="write the scenario run to this JSON file"
    )
    parser.add_argument("--radius", type=float, default=None, help="AGV footprint radius [m] (default 0.3)")
    parser.add_argument("--max-time", type=float, default=200.0, help="simulated time limit [s]")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _fmt(v) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.4g}"
    return "-" if v is None else str(v)


def main(args: argparse.Namespace) -> int:
    from services.global_planner import GlobalPlanner, PlanningError, load_map
    from sim.obstacles import ScenarioError

    try:
        sc = load_scenario(args.scenario) if args.scenario else None
        grid = load_map(args.map if sc is None or not sc.map else sc.map, resolution=args.resolution)
    except (ScenarioError, OSError, ValueError) as exc:
        print(f"agv-nav run: {exc}", file=sys.stderr)
        return 2
    start = args.start or (tuple(sc.start) if sc else DEFAULT_START)
    goal = args.goal or (tuple(sc.goal) if sc else DEFAULT_GOAL)
    sp = SimParams() if args.radius is None else SimParams(robot_radius=args.radius)
    obstacles: list[Obstacle] = list(sc.obstacles) if sc else []
    if args.random_obstacles > 0:
        try:
            route = (
                GlobalPlanner(
                    grid,
                    algorithm=args.planner,
                    heuristic=args.heuristic,
                    keypoints=args.keypoints,
                    robot_radius=sp.robot_radius,
                )
                .plan(start, goal)
                .waypoints
            )
        except PlanningError as exc:
            print(f"agv-nav run: no route to place obstacles on: {exc}", file=sys.stderr)
            return 1
        obstacles += random_obstacles(
            grid,
            route,
            args.random_obstacles,
            seed=args.seed,
            start_xy=start,
            goal_xy=goal,
            kind=args.obstacle_kind,
            size=args.obstacle_size,
            speed=args.obstacle_speed,
            robot_radius=sp.robot_radius,
        )
    if args.save_scenario:
        save_scenario(
            args.save_scenario,
            Scenario(
                map=args.map if sc is None else sc.map,
                start=start,
                goal=goal,
                seed=args.seed,
                reachable=goal_reachable(grid, obstacles, start, goal, sp.robot_radius),
                obstacles=obstacles,
            ),
        )
    try:
        m = run_mission(
            grid,
            start,
            goal,
            obstacles=obstacles,
            planner=args.planner,
            heuristic=args.heuristic,
            keypoints=args.keypoints,
            tolerance=args.tolerance,
            max_time=args.max_time,
            sim_params=sp,
            seed=args.seed,
            theta0=args.theta,
        )
    except ValueError as exc:  # e.g. the AGV's footprint overlaps an obstacle at the start
        print(f"agv-nav run: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(msgspec.json.encode(m).decode())
    else:
        width = max(len(k) for k in msgspec.structs.asdict(m))
        for k, v in msgspec.structs.asdict(m).items():
            print(f"{k:<{width}}  {_fmt(v)}")
    return 0 if m.reached else 1
