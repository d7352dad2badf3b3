"""``agv-nav run``: the hybrid A*-DWA (the paper's Fig. 9) in one process, and its metrics.

This is the multi-process stack in one process: the planner's ``PlannerCore``, the DWA's
``DWACore`` and the simulator's ``SimCore`` meet on an in-memory bus (``services/bus.py``)
with the same key expressions, messages and lockstep protocol as over Zenoh, only with
synchronous delivery. No decision is made here: the cores plan, control, replan, hand off
sensed obstacles and judge the mission exactly as the Zenoh nodes do, so a lockstep run of
the stack gives the same pose trace as this one (tests/integration/test_equivalence.py).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence

import msgspec

from messages.keys import Keys
from messages.map import MapUpdate, OccupancyGrid
from messages.motion import Odometry, Scan, Twist
from messages.navigation import Goal, NavStatus, Path, PlanReply, PlanRequest
from messages.traffic import TrafficState
from services.bus import InMemoryBus
from services.core.args import xy_arg
from services.global_planner import registry
from services.global_planner.registry import add_tolerance_argument
from services.scenario import DEFAULT_GOAL, DEFAULT_START, add_world_arguments, world_from_args
from sim.core import RobotSpec, SimCore
from sim.metrics import TRACE_FIELDS, Metrics, Trace
from sim.obstacles import Obstacle
from sim.params import SimParams
from sim.tasks import TaskStream

__all__ = ["DEFAULT_START", "DEFAULT_GOAL", "ROBOT", "InProcessStack", "run_mission", "add_arguments", "main"]

ROBOT = "agv1"


class StackError(RuntimeError):
    """A core did not answer a step in process, where every answer is synchronous: a bug."""


class InProcessStack:
    """The planner, one DWA per robot and the simulator, as cores on one in-memory bus.

    The wiring is the nodes' own: the same keys, the same subscriptions, in the order a message
    reaches them over Zenoh. ``goal`` sends a goal as any client would; ``drive`` runs the
    lockstep clock until no mission runs.
    """

    def __init__(
        self,
        grid,
        robots: Sequence[RobotSpec],
        *,
        obstacles: Sequence[Obstacle] = (),
        planner: str = "improved",
        heuristic: str | None = "manhattan",
        keypoints: str | None = None,
        tolerance: float | None = None,
        sim_params: SimParams | None = None,
        dwa_params=None,
        seed: int = 0,
        max_time: float = 200.0,
        check_reachable: bool = True,
        traffic: bool = False,
        traffic_params=None,
        tasks: TaskStream | None = None,
        duration: float | None = None,
    ) -> None:
        """``tasks``: a task stream the simulator feeds the robots from until ``duration`` [s,
        simulated] (``drive`` then runs until the duration)."""
        from services.global_planner.node import PlannerCore
        from services.local_dwa.node import DWACore

        sp = sim_params or SimParams()
        r = sp.robot_radius
        self.keys = keys = Keys()
        self.bus = bus = InMemoryBus()
        pkw = {} if keypoints is None else {"keypoints": keypoints}
        self.planner = pcore = PlannerCore(
            lambda p: bus.publish(keys.plan(p.robot_id), p, True),
            lambda st: bus.publish(keys.status(st.robot_id), st),
            algorithm=planner,
            heuristic=heuristic,
            tolerance=tolerance,
            robot_radius=r,
            **pkw,
        )
        self.sim = score = SimCore(
            grid,
            obstacles,
            list(robots),
            sp,
            seed=seed,
            max_time=max_time,
            publish_odom=lambda o: bus.publish(keys.odom(o.robot_id), o),
            publish_scan=lambda m: bus.publish(keys.scan(m.robot_id), m),
            publish_summary=lambda m: bus.publish(keys.summary(m.robot_id), m, True),
            check_reachable=check_reachable,
            tasks=tasks,
            duration=duration,
            publish_goal=lambda g: bus.publish(keys.goal(g.robot_id), g),
        )
        # the subscriptions of the nodes, in the order a goal reaches them over Zenoh
        bus.subscribe(keys.cmd_vel("*"), Twist, score.on_twist)
        bus.subscribe(keys.goal("*"), Goal, score.on_goal)
        bus.subscribe(keys.status("*"), NavStatus, score.on_status)
        bus.subscribe(keys.plan("*"), Path, score.on_plan)
        bus.subscribe(keys.map_updates(), MapUpdate, score.on_update)
        self.traffic = None
        if traffic:  # before the DWAs: a step's odometry reaches the traffic layer first, as the
            # node's direct subscription does; either way the DWAs drive under the step before
            from services.traffic.node import TrafficService

            self.traffic = TrafficService(
                lambda m: bus.publish(keys.traffic(), m), robot_radius=r, params=traffic_params,
                dt=sp.dt,
            )  # fmt: skip
            bus.subscribe(keys.map(), OccupancyGrid, self.traffic.on_map, latched=True)
            bus.subscribe(keys.plan("*"), Path, self.traffic.on_plan, latched=True)
            bus.subscribe(keys.odom("*"), Odometry, self.traffic.on_odom)
            bus.subscribe(keys.traffic(), TrafficState, score.on_traffic)  # its "move" directives
        self.dwa: dict[str, DWACore] = {}
        for spec in robots:
            self.dwa[spec.robot_id] = self._dwa(DWACore, spec.robot_id, r, dwa_params)
        bus.subscribe(keys.map(), OccupancyGrid, pcore.on_map, latched=True)
        bus.subscribe(keys.map_updates(), MapUpdate, pcore.on_update)
        bus.subscribe(keys.odom("*"), Odometry, pcore.on_odom)
        bus.subscribe(keys.goal("*"), Goal, pcore.on_goal)
        bus.serve(keys.planner_plan(), PlanRequest, pcore.on_request, PlanReply)
        bus.publish(keys.map(), score.map_message(), latched=True)
        score.start()

    def _dwa(self, cls, robot: str, radius: float, params):
        bus, keys = self.bus, self.keys
        scans: dict[str, Scan] = {}

        def ask(req: PlanRequest) -> PlanReply | None:
            return bus.query(keys.planner_plan(), req)

        core = cls(
            robot,
            bus.publisher(keys.cmd_vel(robot)),
            bus.publisher(keys.status(robot)),
            bus.publisher(keys.dwa_debug(robot)),
            bus.publisher(keys.map_updates()),
            lambda req: core.on_reply(ask(req)),
            robot_radius=radius,
            params=params,
            debug_every=0,
            ask_plan=ask,
            publish_tracks=bus.publisher(keys.tracks(robot)),
        )

        def on_odom(odom: Odometry) -> None:
            if core.holding(odom):
                raise StackError(
                    f"step {odom.step} runs under plan #{odom.plan_seq}, which {robot} never got"
                )
            if core.traffic_behind(odom):
                raise StackError(f"step {odom.step}: the traffic layer did not decide step {odom.step - 1}")
            core.step(odom, scans.get(robot))

        bus.subscribe(keys.map(), OccupancyGrid, core.on_map, latched=True)
        bus.subscribe(keys.plan(robot), Path, core.on_plan, latched=True)
        bus.subscribe(keys.goal(robot), Goal, core.on_goal)
        bus.subscribe(keys.status(robot), NavStatus, core.on_planner_status)
        bus.subscribe(keys.scan(robot), Scan, lambda m: scans.__setitem__(robot, m))
        bus.subscribe(keys.odom("*"), Odometry, core.on_peer_odom)  # before its own: as the node does
        bus.subscribe(keys.traffic(), TrafficState, core.on_traffic)
        bus.subscribe(keys.odom(robot), Odometry, on_odom)
        return core

    def goal(self, robot: str, xy: Sequence[float], mission_id: str = "run") -> None:
        """Send a goal, as ``agv-nav goal`` does."""
        self.bus.publish(
            self.keys.goal(robot),
            Goal(stamp_ns=0, robot_id=robot, x=float(xy[0]), y=float(xy[1]), mission_id=mission_id),
        )

    def drive(self, on_step: Callable[[SimCore], None] | None = None) -> None:
        """Run the lockstep clock until no mission runs; ``on_step(core)`` after every step."""
        drive(self.sim, on_step)


def run_mission(
    grid,
    start: tuple[float, float] = DEFAULT_START,
    goal: tuple[float, float] = DEFAULT_GOAL,
    *,
    obstacles: Sequence[Obstacle] = (),
    planner: str = registry.DEFAULT_ALGORITHM,
    heuristic: str | None = registry.HYBRID_HEURISTIC,
    keypoints: str | None = None,
    tolerance: float | None = None,
    radius: float | None = None,
    max_time: float = 200.0,
    sim_params: SimParams | None = None,
    dwa_params=None,
    seed: int = 0,
    theta0: float | None = None,
    trace: Trace | None = None,
    check_reachable: bool = True,
    robot: str = ROBOT,
) -> Metrics:
    """One mission on ``grid`` with ``obstacles`` unknown to the planner; returns its metrics.

    ``radius`` [m]: the AGV's disc footprint, used by the simulator, the DWA and the planner's
    inflation (default ``SimParams.robot_radius``). ``theta0`` [rad]: initial heading, by
    default along the first segment of the planner's route. ``keypoints``: the improved
    planner's key-point mode (None: the planner service's default). ``trace``: filled with the
    per-step samples.
    """
    from services.global_planner import PlanningError
    from services.scenario import heading_along, moving_world, route

    wall0 = time.perf_counter()
    sp = sim_params or SimParams()
    if radius is not None:
        sp = msgspec.structs.replace(sp, robot_radius=float(radius))
    r = sp.robot_radius
    base = {"planner": planner, "seed": seed, "obstacles": len(obstacles)}
    kp = {} if keypoints is None else {"keypoints": keypoints}
    try:  # the route on the static map: the start heading, and a start or goal the planner refuses
        # (the stack rejects such a goal at its boundary and starts no mission; here it is an outcome)
        first = route(grid, start, goal, r, algorithm=planner, heuristic=heuristic, tolerance=tolerance, **kp)
    except PlanningError as exc:
        wall = time.perf_counter() - wall0
        return Metrics(reached=False, status="failed", reason=exc.code, wall_time_s=wall, **base)
    if theta0 is None:
        theta0 = heading_along(first)
    if dwa_params is None and moving_world(obstacles):  # as agv-nav demo does for its DWA
        from services.local_dwa import DWAParams

        dwa_params = DWAParams(moving_world=True)
    stack = InProcessStack(
        grid, [RobotSpec(robot, float(start[0]), float(start[1]), float(theta0))], obstacles=obstacles,
        planner=planner, heuristic=heuristic, keypoints=keypoints, tolerance=tolerance, sim_params=sp,
        dwa_params=dwa_params, seed=seed, max_time=max_time, check_reachable=check_reachable,
    )  # fmt: skip
    stack.goal(robot, goal)
    stack.drive()
    if not stack.sim.results:
        raise StackError("the mission never started")
    res = stack.sim.results[-1]
    tr = res.trace
    tr.cycle_ms[:] = stack.dwa[robot].cycle_ms
    if trace is not None:
        for name in (*TRACE_FIELDS, "cycle_ms", "paths"):
            getattr(trace, name)[:] = getattr(tr, name)
    return msgspec.structs.replace(res.metrics, wall_time_s=time.perf_counter() - wall0, planner=planner)


def drive(core: SimCore, on_step: Callable[[SimCore], None] | None = None) -> None:
    """The lockstep loop in process: every answer to step ``k`` is in when ``publish`` returns.
    ``on_step(core)``: called after each step (a figure's extra samples, say). With a task
    stream, until its run is over."""
    while True:
        core.handle_events()
        if core.close_step():
            continue  # task goals ended or started: their plans and answers are events now
        act = core.active()
        if not act:
            return
        late = [r for r in act if not core.answered(r)]
        if late:
            raise StackError(f"no command for step {core.k} from {', '.join(late)}")
        core.advance(core.take_commands(lockstep=True))
        if on_step is not None:
            on_step(core)


# -- command line ------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_world_arguments(parser)
    parser.add_argument("--start", type=xy_arg, default=None, help=f"X,Y [m] (default {DEFAULT_START})")
    parser.add_argument("--goal", type=xy_arg, default=None, help=f"X,Y [m] (default {DEFAULT_GOAL})")
    parser.add_argument(
        "--theta", type=float, default=None, help="initial heading [rad] (default: along the path)"
    )
    add_tolerance_argument(parser)
    parser.add_argument("--max-time", type=float, default=200.0, help="simulated time limit [s]")
    parser.add_argument(
        "--trace", metavar="FILE.json", default=None, help="write the mission's per-step trace (JSON)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _fmt(v) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.4g}"
    return "-" if v is None else str(v)


def main(args: argparse.Namespace) -> int:
    from services.scenario import WorldError

    start = args.start
    try:
        world = world_from_args(
            args, [(ROBOT, start[0] if start else None, start[1] if start else None, args.theta)]
        )
    except WorldError as exc:
        print(f"agv-nav run: {exc}", file=sys.stderr)
        return 2 if "no route" not in str(exc) else 1
    except ValueError as exc:
        print(f"agv-nav run: {exc}", file=sys.stderr)
        return 2
    r0 = world.robots[0]
    goal = world.goal or DEFAULT_GOAL
    sp = SimParams() if args.radius is None else SimParams(robot_radius=args.radius)
    tr = Trace()
    try:
        m = run_mission(
            world.grid,
            (r0.x, r0.y),
            goal,
            obstacles=world.obstacles,
            planner=args.planner,
            heuristic=args.heuristic,
            keypoints=args.keypoints,
            tolerance=args.tolerance,
            max_time=args.max_time,
            sim_params=sp,
            seed=world.seed,
            theta0=r0.theta,
            trace=tr,
        )
    except ValueError as exc:  # e.g. the AGV's footprint overlaps an obstacle at the start
        print(f"agv-nav run: {exc}", file=sys.stderr)
        return 2
    if args.trace:
        from sim.metrics import save_trace

        save_trace(args.trace, tr, m, ROBOT, "run")
    if args.json:
        print(msgspec.json.encode(m).decode())
    else:
        width = max(len(k) for k in msgspec.structs.asdict(m))
        for k, v in msgspec.structs.asdict(m).items():
            print(f"{k:<{width}}  {_fmt(v)}")
    return 0 if m.reached else 1
