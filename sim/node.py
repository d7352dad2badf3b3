"""``agv-nav sim``: the AGV simulator service (a thin Zenoh node over ``sim.Simulator``).

It owns the true world (static map + random obstacles unknown to the planner), publishes
the static map on ``agv/map`` (latched), each robot's ``odom`` and ``scan``, applies the
``cmd_vel`` it receives, and records the run to Rerun (``--record FILE.rrd``, ``--spawn``).

Clock (docs/services.md):

* lockstep (default): publish scan + odometry of step ``k``, wait for every robot's
  ``Twist`` with ``step == k`` (at most ``--step-timeout`` wall seconds; then it counts as
  missing and the simulator's watchdog applies), step, publish ``k + 1``. Deterministic
  for a seed and much faster than real time. A robot whose DWA has no liveliness token is
  not waited for, and while no mission runs the clock paces at real time, so an idle or
  controller-less simulator neither spins nor freezes.
* ``--realtime``: one step every ``dt`` of wall clock with the latest command.

A mission runs from a goal on ``agv/<robot>/goal`` to a ``reached`` / ``failed`` status (or
``--max-time``); its metrics (those of ``agv-nav run``) are published on
``agv/<robot>/summary`` and logged. The recording is finalized on normal exit, SIGTERM and
Ctrl-C. The node holds no algorithm: ``Simulator`` moves, senses and detects collisions.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import msgspec
import numpy as np

from messages.map import MapUpdate, OccupancyGrid
from messages.motion import Odometry, Scan, Twist
from messages.navigation import Goal, MissionSummary, NavStatus, Path
from services.core.args import xy_arg

log = logging.getLogger("agv_nav.sim")

SERVICE = "simulator"
# [s] Python's GIL switch interval (default 5 ms). A Zenoh callback thread waiting for the GIL
# while the main or control thread computes waits up to this long (STACK_NOTES 1.4): in the
# lockstep loop that is latency on every step.
_SWITCH_INTERVAL = 0.0005

__all__ = ["RobotSpec", "parse_robot", "metrics_dict", "add_arguments", "main"]


@dataclass(frozen=True)
class RobotSpec:
    robot_id: str
    x: float
    y: float
    theta: float | None  # None: along the first segment of the route to --goal


def parse_robot(text: str) -> RobotSpec:
    """``ID:X,Y[,THETA]`` -> ``RobotSpec`` (metres, radians)."""
    from messages.keys import valid_robot_id

    rid, sep, rest = text.partition(":")
    try:
        vals = [float(v) for v in rest.split(",")] if sep else []
    except ValueError:
        vals = []
    if not valid_robot_id(rid) or len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected ID:X,Y[,THETA] (metres, radians), got {text!r}")
    return RobotSpec(rid, vals[0], vals[1], vals[2] if len(vals) == 3 else None)


@dataclass
class _Mission:
    """Per-robot mission bookkeeping (trace for the metrics, events for the recording)."""

    goal: Goal
    k0: int
    wall0: float
    trace: Any
    collisions0: int
    paths: list[Path] = field(default_factory=list)
    latency_ms: list[float] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    cycle: tuple[float, float] | None = None  # [ms] the DWA's cycle median, p95 (from its status)
    missed: int = 0  # steps without a command for this step (lockstep) / without a fresh one
    # [s] summed over the mission: step, sense + publish, record + trace, wake-up after a command
    work: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    end: tuple[str, str] | None = None  # (status, reason) once over


@dataclass
class _Inbox:
    """What the Zenoh callbacks hand to the simulation loop (one lock, one condition)."""

    cond: threading.Condition = field(default_factory=threading.Condition)
    twists: dict[str, Twist] = field(default_factory=dict)
    twist_wall: dict[str, float] = field(default_factory=dict)
    fresh: set[str] = field(default_factory=set)  # robots with a command not yet applied
    events: list[tuple[str, Any]] = field(
        default_factory=list
    )  # ("goal"|"plan"|"status"|"debug"|"update", msg)

    def put_twist(self, t: Twist) -> None:
        with self.cond:
            self.twists[t.robot_id] = t
            self.twist_wall[t.robot_id] = time.perf_counter()
            self.fresh.add(t.robot_id)
            self.cond.notify_all()

    def put_event(self, kind: str, msg: Any) -> None:
        with self.cond:
            self.events.append((kind, msg))
            self.cond.notify_all()

    def take_events(self) -> list[tuple[str, Any]]:
        with self.cond:
            ev, self.events = self.events, []
            return ev


# ---------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from services.common.config import add_zenoh_arguments

    parser.add_argument("--map", default="paper25", help="bundled map name or map file (default: paper25)")
    parser.add_argument("--resolution", type=float, default=None, help="[m/cell] for image maps")
    parser.add_argument(
        "--robot",
        type=parse_robot,
        action="append",
        default=None,
        metavar="ID:X,Y[,THETA]",
        help="a robot and its start pose, repeatable (default: agv1:1.5,1.5)",
    )
    parser.add_argument(
        "--random-obstacles",
        type=int,
        default=0,
        metavar="N",
        help="N random obstacles on or near the route to --goal, unknown to the planner",
    )
    parser.add_argument(
        "--goal",
        type=xy_arg,
        default=None,
        metavar="X,Y",
        help="route end used to place random obstacles and to orient robots "
        "(default: 23.5,23.5 on paper25; other maps need it for --random-obstacles)",
    )
    parser.add_argument(
        "--planner",
        choices=("improved", "astar", "theta"),
        default="improved",
        help="planner of the route the random obstacles are placed near (default: improved)",
    )
    parser.add_argument("--obstacle-kind", choices=("cell", "disc"), default="cell")
    parser.add_argument("--obstacle-size", type=float, default=1.0, help="cells per side, or disc radius [m]")
    parser.add_argument(
        "--scenario",
        default=None,
        metavar="FILE",
        help="replay a scenario JSON (map, start, goal, obstacles; see docs/simulator.md)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the obstacles and any noise (default 0)")
    parser.add_argument("--radius", type=float, default=None, help="AGV footprint radius [m] (default 0.3)")
    parser.add_argument(
        "--cmd-timeout",
        type=float,
        default=None,
        help="watchdog [s]: brake to a stop without commands for this long (default 0.5)",
    )
    parser.add_argument("--realtime", action="store_true", help="step on the wall clock instead of lockstep")
    parser.add_argument(
        "--step-timeout",
        type=float,
        default=1.0,
        help="lockstep: longest wait [s, wall] for a command before it counts as missing",
    )
    parser.add_argument("--max-time", type=float, default=300.0, help="mission time limit [s, simulated]")
    parser.add_argument(
        "--plan-timeout",
        type=float,
        default=30.0,
        help="lockstep: longest wall time [s] the clock waits for a mission's first plan",
    )
    parser.add_argument("--once", action="store_true", help="exit after the first mission ends")
    parser.add_argument("--record", metavar="FILE.rrd", default=None, help="save a Rerun recording")
    parser.add_argument("--spawn", action="store_true", help="stream to a spawned Rerun viewer")
    add_zenoh_arguments(parser)


def _world(args: argparse.Namespace, radius: float) -> tuple[Any, list, list[RobotSpec], tuple | None, int]:
    """Map, obstacles, robots, route goal and reachability from the arguments (and a scenario)."""
    from services.global_planner import GlobalPlanner, PlanningError, load_map
    from sim.obstacles import load_scenario, random_obstacles
    from sim.runner import DEFAULT_GOAL, DEFAULT_START

    sc = load_scenario(args.scenario) if args.scenario else None
    map_name = sc.map if sc is not None and sc.map else args.map
    grid = load_map(map_name, resolution=args.resolution)
    paper = (grid.width, grid.height) == (25, 25) and str(map_name).startswith("paper25")
    robots = list(args.robot or [])
    if not robots:
        sx, sy = tuple(sc.start) if sc is not None else DEFAULT_START
        robots = [RobotSpec("agv1", sx, sy, None)]
    goal = args.goal or (tuple(sc.goal) if sc is not None else (DEFAULT_GOAL if paper else None))
    obstacles = list(sc.obstacles) if sc is not None else []
    route = None
    if goal is not None:
        try:
            gp = GlobalPlanner(grid, algorithm=args.planner, robot_radius=radius)
            route = [np.asarray(gp.plan((r.x, r.y), goal).waypoints, dtype=float) for r in robots]
        except PlanningError as exc:
            log.warning("no route from the robots to %s: %s", goal, exc)
    if args.random_obstacles > 0:
        if route is None:
            raise SystemExit(
                "agv-nav sim: --random-obstacles needs a reachable --goal X,Y to place them near"
            )
        r0 = robots[0]
        obstacles += random_obstacles(
            grid,
            route,
            args.random_obstacles,
            seed=args.seed,
            start_xy=(r0.x, r0.y),
            goal_xy=goal,
            kind=args.obstacle_kind,
            size=args.obstacle_size,
            robot_radius=radius,
        )
    fixed = []
    for k, r in enumerate(robots):
        th = r.theta
        if th is None:
            if route is not None and len(route[k]) > 1:
                d = route[k][1] - route[k][0]
                th = math.atan2(d[1], d[0])
            else:
                th = 0.0
        fixed.append(RobotSpec(r.robot_id, r.x, r.y, th))
    return grid, obstacles, fixed, goal, args.random_obstacles


def _log_obstacles(rec: Any, grid: Any, obstacles: list) -> None:
    from sim.obstacles import CellObstacle

    cells = [o for o in obstacles if isinstance(o, CellObstacle)]
    discs = [o for o in obstacles if not isinstance(o, CellObstacle)]
    res = grid.resolution
    if cells:
        rec.log_obstacles(
            np.array([[grid.origin_x + o.i * res, grid.origin_y + o.j * res] for o in cells]),
            np.array([[o.size * res, o.size * res] for o in cells]),
        )
    if discs:
        rec.log_obstacle_discs(np.array([[o.x, o.y] for o in discs]), np.array([o.r for o in discs]))


def _main(args: argparse.Namespace) -> int:
    from sim.params import SimParams

    sys.setswitchinterval(_SWITCH_INTERVAL)  # hand the GIL to a waiting Zenoh callback sooner
    sp = SimParams()
    if args.radius is not None:
        sp = msgspec.structs.replace(sp, robot_radius=float(args.radius))
    if args.cmd_timeout is not None:
        sp = msgspec.structs.replace(sp, cmd_timeout=float(args.cmd_timeout))
    rec = None
    made: dict[str, Any] = {}
    opener = None
    if args.record or args.spawn:
        ids = [r.robot_id for r in args.robot] if args.robot else ["agv1"]

        def open_recorder() -> None:
            """Import rerun and open the recording while the world is built (start-up time)."""
            try:
                from sim.recorder import Recorder

                made["rec"] = Recorder(ids, path=args.record, spawn=args.spawn, robot_radius=sp.robot_radius)
            except Exception as exc:  # reported in the main thread
                made["error"] = exc

        opener = threading.Thread(target=open_recorder, name="recorder-open", daemon=True)
        opener.start()
    try:
        grid, obstacles, robots, goal, _ = _world(args, sp.robot_radius)
    except (OSError, ValueError) as exc:
        raise SystemExit(f"agv-nav sim: {exc}") from exc
    finally:
        if opener is not None:
            opener.join()
    if "error" in made:
        raise SystemExit(f"agv-nav sim: cannot record: {made['error']}")
    rec = made.get("rec")
    if rec is not None:
        rec.log_map(grid.blocked, grid.resolution, grid.origin_x, grid.origin_y)
        _log_obstacles(rec, grid, obstacles)
    try:
        return _serve(args, sp, grid, obstacles, robots, rec)
    finally:
        if rec is not None:
            rec.close()
            log.info("recording closed: %s", args.record)


def _serve(
    args: argparse.Namespace, sp: Any, grid: Any, obstacles: list, robots: list[RobotSpec], rec: Any
) -> int:
    from services.common.health import HealthMonitor
    from services.common.pubsub import LATEST, declare_latched_publisher, declare_publisher, subscribe
    from services.common.session import Service
    from sim.metrics import Trace, compute_metrics
    from sim.simulator import Simulator
    from sim.world import World

    sim = Simulator(
        World(grid, obstacles), sp, robots={r.robot_id: (r.x, r.y, r.theta) for r in robots}, seed=args.seed
    )
    ids = [r.robot_id for r in robots]
    dt_ns = int(round(sp.dt * 1e9))
    with Service(SERVICE, args) as svc:
        s, keys, rej = svc.session, svc.keys, svc.rejections
        inbox = _Inbox()
        map_msg = OccupancyGrid.from_grid(grid, stamp_ns=time.time_ns())
        declare_latched_publisher(s, keys.map(), OccupancyGrid).put(map_msg)
        odom_pub = {r: declare_publisher(s, keys.odom(r), Odometry, LATEST) for r in ids}
        scan_pub = {r: declare_publisher(s, keys.scan(r), Scan, LATEST) for r in ids}
        # latched: a client that (re)connects after the mission ended still gets its summary
        sum_pub = {r: declare_latched_publisher(s, keys.summary(r), MissionSummary) for r in ids}
        health = HealthMonitor(s, keys)
        known = set(ids)

        def mine(kind: str):
            def cb(msg: Any) -> None:
                if msg.robot_id in known:
                    inbox.put_event(kind, msg)

            return cb

        def on_twist(t: Twist) -> None:
            if t.robot_id in known:
                inbox.put_twist(t)
            else:
                rej.reject("unknown_robot", f"cmd_vel for robot {t.robot_id!r}, simulated: {sorted(known)}")

        from messages.debug import DWADebug

        subscribe(s, keys.cmd_vel("*"), Twist, on_twist, rej, keys=keys, direct=True)  # the lockstep path

        from messages.codec import MessageError
        from services.common.boundary import check_goal  # imported now, not in the first goal's callback

        def on_goal(goal: Goal) -> None:
            try:  # the planner refuses these too: the running mission must go on
                check_goal(goal, grid, known_robots=known)
            except MessageError as err:
                rej.reject_error(err)
                return
            inbox.put_event("goal", goal)

        subscribe(s, keys.goal("*"), Goal, on_goal, rej, keys=keys)
        subscribe(s, keys.status("*"), NavStatus, mine("status"), rej, keys=keys)
        subscribe(s, keys.plan("*"), Path, mine("plan"), rej, keys=keys)
        if rec is not None:
            subscribe(s, keys.dwa_debug("*"), DWADebug, mine("debug"), rej, keys=keys)
            subscribe(s, keys.map_updates(), MapUpdate, lambda m: inbox.put_event("update", m), rej)
        log.info(
            "simulator ready: %s, %d random obstacles, robots %s, %s",
            grid.name or args.map,
            len(obstacles),
            ", ".join(ids),
            "real time" if args.realtime else "lockstep",
        )

        missions: dict[str, _Mission] = {}
        last_sub: dict[str, int] = {}
        last_state: dict[str, tuple[str, str]] = {}
        sensed: set[tuple[int, int]] = set()
        # [s] wall time each recent odometry sample went out, by robot and stamp: a Twist echoes
        # the stamp of the odometry it answers, so its latency is measured against that one
        sent_wall: dict[str, dict[int, float]] = {r: {} for r in ids}
        next_wall = time.perf_counter()
        done = 0

        def publish(k: int) -> dict[str, Any]:
            """Send scan + odometry of step ``k`` for every robot; return the scans (for the record)."""
            stamp = k * dt_ns if not args.realtime else time.time_ns()
            step = k if not args.realtime else -1
            scans = {}
            for r in ids:
                o = sim.odometry(r)
                sc = scans[r] = sim.scan(r)
                ang = np.asarray(sc.angles, dtype=float)
                inc = float(ang[1] - ang[0]) if len(ang) > 1 else 0.0
                rng = np.minimum(np.asarray(sc.ranges, dtype=float), sp.sensor.max_range)
                scan_pub[r].put(
                    Scan(
                        stamp_ns=stamp,
                        robot_id=r,
                        angle_min=float(ang[0] - o.theta) if len(ang) else 0.0,
                        angle_increment=inc,
                        range_max=float(sp.sensor.max_range),
                        ranges=rng.tolist(),
                        x=o.x,
                        y=o.y,
                        theta=o.theta,
                        step=step,
                    )
                )
                odom_pub[r].put(
                    Odometry(
                        stamp_ns=stamp,
                        robot_id=r,
                        x=o.x,
                        y=o.y,
                        theta=o.theta,
                        v=o.v,
                        w=o.w,
                        step=step,
                        collided=bool(
                            sim.collisions and sim.collisions[-1].robot == r and sim.collisions[-1].k == sim.k
                        ),
                    )
                )
                sent = sent_wall[r]
                sent[stamp] = time.perf_counter()
                if len(sent) > 64:
                    del sent[next(iter(sent))]
            return scans

        def bookkeeping(scans: dict[str, Any], stepped: list[str]) -> None:
            """Trace, time limits, collision events and the recording of the state just published.

            Runs after ``publish``, while the controllers compute: off the lockstep's critical path.
            """
            for r in ids:
                clear = sim.clearance(r)
                st = sim.state(r)
                m = missions.get(r)
                if r in stepped and m is not None:
                    m.trace.add(sim.t, st, clear)
                    if (sim.k - m.k0) * sp.dt >= args.max_time - 1e-9 and m.end is None:
                        finish(r, m, "timeout", f"no arrival within {args.max_time:g} s")
                if rec is not None:
                    rec.log_state(
                        sim.k,
                        sim.t,
                        r,
                        st.x,
                        st.y,
                        st.theta,
                        st.v,
                        st.w,
                        clearance=clear,
                        scan_xy=scans[r].points_xy,
                    )
            for c in sim.collisions:
                if c.k == sim.k:
                    event(c.robot, f"collision with {c.other} at ({c.x:.2f}, {c.y:.2f})", "ERROR")

        def event(r: str, text: str, level: str = "INFO", always: bool = False) -> None:
            """A text event: into the recording and the mission's summary."""
            if rec is not None:
                rec.log_event(sim.k, sim.t, f"{r}: {text}" if r else text, level)
            m = missions.get(r)
            if m is not None and (m.end is None or always):
                m.events.append(f"{sim.t:.1f} s: {text}"[:256])

        def finish(r: str, m: _Mission, status: str, reason: str, k_end: int | None = None) -> None:
            """End mission ``m``; ``k_end``: the step the deciding status answered (lockstep), so
            the metrics cover the same steps as ``agv-nav run`` (which stops at that step)."""
            nonlocal done
            event(r, f"mission {status} {reason}".strip(), "INFO" if status == "reached" else "WARN")
            m.end = (status, reason)
            first = m.paths[0] if m.paths else None
            if k_end is None or not (m.k0 <= k_end <= sim.k):
                k_end = sim.k
            n = k_end - m.k0 + 1
            for name in ("t", "x", "y", "theta", "v", "w", "clearance"):
                del getattr(m.trace, name)[n:]
            st = sim.state(r)
            metrics = compute_metrics(
                m.trace,
                reached=status == "reached",
                status=status,
                reason=reason,
                collisions=len(sim.collisions) - m.collisions0,
                time_to_goal=(k_end - m.k0) * sp.dt if status == "reached" else None,
                sim_time=(k_end - m.k0) * sp.dt,
                goal_error=math.hypot(st.x - m.goal.x, st.y - m.goal.y),
                path_length=float(first.length) if first else float("nan"),
                turning_points=int(first.turning_points) if first else 0,
                planning_time_ms=float(first.planning_time_ms) if first else 0.0,
                replan_time_ms=float(sum(p.planning_time_ms for p in m.paths[1:])),
                replans=max(len(m.paths) - 1, 0),
                wall_time_s=time.perf_counter() - m.wall0,
                planner=first.algorithm if first else "",
                seed=args.seed,
                obstacles=len(obstacles),
            )
            lat = np.asarray(m.latency_ms, dtype=float)
            if m.cycle is not None:  # the DWA's own cycle time, from its last status
                metrics = msgspec.structs.replace(
                    metrics, dwa_cycle_median_ms=m.cycle[0], dwa_cycle_p95_ms=m.cycle[1]
                )
            wall = time.perf_counter() - m.wall0
            speed = (sim.k - m.k0) * sp.dt / wall if wall > 0 else float("nan")
            extra = {
                "cmd_latency_median_ms": float(np.median(lat)) if len(lat) else float("nan"),
                "cmd_latency_p99_ms": float(np.percentile(lat, 99)) if len(lat) else float("nan"),
                "sim_speed": speed,
                "realtime": float(bool(args.realtime)),
                "k_end": float(sim.k),
                "k_start": float(m.k0),
                "missed_commands": float(m.missed),
                **{
                    f"sim_{name}_ms": 1e3 * m.work[i] / max(sim.k - m.k0, 1)
                    for i, name in enumerate(("step", "publish", "record", "wake"))
                },
            }
            sum_pub[r].put(
                MissionSummary(
                    stamp_ns=time.time_ns(),
                    robot_id=r,
                    reached=metrics.reached,
                    collisions=metrics.collisions,
                    steps=metrics.steps,
                    metrics=metrics_dict(metrics, extra),
                    events=m.events[-4000:],
                    reason=f"{status}: {reason}" if reason else status,
                    mission_id=m.goal.mission_id,
                )
            )
            log.info(
                "%s: mission %s%s after %.1f s simulated (%.2f s wall, %.0fx real time), %d collisions",
                r,
                status,
                f" ({reason})" if reason else "",
                (sim.k - m.k0) * sp.dt,
                wall,
                speed,
                metrics.collisions,
            )
            done += 1

        def start_mission(r: str, goal: Goal, how: str = "goal") -> _Mission:
            tr = Trace()
            m = missions[r] = _Mission(
                goal=goal, k0=sim.k, wall0=time.perf_counter(), trace=tr, collisions0=len(sim.collisions)
            )
            tr.add(sim.t, sim.state(r), sim.clearance(r))
            event(r, f"{how} ({goal.x:.2f}, {goal.y:.2f})")
            return m

        def handle_events() -> None:
            for kind, msg in inbox.take_events():
                r = msg.robot_id if hasattr(msg, "robot_id") else ""
                if kind == "goal":
                    m = missions.get(r)
                    same = m is not None and m.end is None and m.goal.mission_id == msg.mission_id
                    if same and msg.mission_id:
                        # its plan came first (goal and plan travel on different keys and callback
                        # threads) and started this very mission: keep it, with its plan
                        m.goal = msg
                        continue
                    start_mission(r, msg)
                elif kind == "plan":
                    m = missions.get(r)
                    if m is None or (msg.mission_id and msg.mission_id != m.goal.mission_id):
                        # a plan for a mission whose goal we missed (sent before we were up)
                        x, y = msg.waypoints[-1] if msg.waypoints else (float("nan"), float("nan"))
                        m = start_mission(
                            r,
                            Goal(stamp_ns=msg.stamp_ns, robot_id=r, x=x, y=y, mission_id=msg.mission_id),
                            "goal taken from its plan",
                        )
                    if (
                        m is not None
                        and m.end is None
                        and not any(p.seq == msg.seq and p.stamp_ns == msg.stamp_ns for p in m.paths)
                    ):
                        if not m.paths:
                            m.wall0 = time.perf_counter()  # the speed counts from the first plan
                        m.paths.append(msg)
                    if rec is not None:
                        rec.log_plan(sim.k, sim.t, r, msg.waypoints_array())
                    what = "plan received" if not m or len(m.paths) <= 1 else "replan received"
                    event(
                        r,
                        f"{what} #{msg.seq}: {len(msg.waypoints)} waypoints, {msg.length:.2f} m, "
                        f"{msg.turning_points} turning points",
                    )
                elif kind == "status":
                    m = missions.get(r)
                    if msg.source == "dwa" and msg.subtarget_index != last_sub.get(r, -1):
                        if last_sub.get(r, -1) >= 0 or msg.subtarget_index > 0:
                            event(r, f"sub-target switched to {msg.subtarget_index}")
                        last_sub[r] = msg.subtarget_index
                    if (
                        msg.state in ("recovering", "failed")
                        and msg.reason
                        and last_state.get(r) != (msg.state, msg.reason)
                    ):
                        event(r, f"{msg.source}: {msg.state} ({msg.reason})", "WARN")
                    last_state[r] = (msg.state, msg.reason)
                    med = getattr(msg, "cycle_ms_median", 0.0)
                    if m is not None and m.end is None and msg.source == "dwa" and med > 0:
                        m.cycle = (float(med), float(getattr(msg, "cycle_ms_p95", med)))
                    if m is not None and m.end is None and _ends(m, msg):
                        finish(r, m, msg.state, msg.reason, msg.step if msg.step >= 0 else None)
                elif kind == "debug" and rec is not None:
                    cand = msg.candidates_array()
                    rec.log_debug(sim.k, sim.t, r, list(cand), msg.chosen)
                elif kind == "update" and rec is not None:
                    new = {tuple(c) for c in msg.blocked} - sensed
                    sensed.difference_update({tuple(c) for c in msg.freed})
                    if new or msg.freed:
                        sensed.update(new)
                        cells = np.array(sorted(sensed), dtype=float).reshape(-1, 2)
                        rec.log_sensed(sim.k, sim.t, grid.cells_to_world(cells), grid.resolution)
                        event(msg.robot_id, f"replan: {len(new)} obstacle cells sensed by {msg.source}")

        def active() -> list[str]:
            return [r for r, m in missions.items() if m.end is None]

        bookkeeping(publish(sim.k), [])
        while svc.running:
            handle_events()
            if args.once and done and not active():
                break  # the summary went out at this step: the recording ends with it
            act = active()
            lock = not args.realtime and bool(act)
            if lock and any(
                not missions[r].paths
                and time.perf_counter() - missions[r].wall0 < args.plan_timeout
                and health.is_alive("planner")
                for r in act
            ):
                # lockstep: simulated time stands still until a new mission's first plan arrives, so
                # the planner's wall time does not show up as simulated waiting (as in agv-nav run)
                with inbox.cond:
                    if not inbox.events:
                        inbox.cond.wait(0.01)
                continue
            cmds: dict[str, tuple[float, float]] = {}
            k = sim.k
            if lock:
                waited = [r for r in act if health.is_alive(f"dwa.{r}")]
                deadline = time.perf_counter() + args.step_timeout
                with inbox.cond:
                    while svc.running and waited:
                        if all(r in inbox.fresh and inbox.twists[r].step == k for r in waited):
                            break
                        left = deadline - time.perf_counter()
                        if left <= 0:
                            break
                        inbox.cond.wait(min(left, 0.02))
                        waited = [r for r in waited if health.is_alive(f"dwa.{r}")]  # one died: stop waiting
                if not waited:  # no controller alive: let braking play out on the wall clock
                    next_wall = max(next_wall + sp.dt, time.perf_counter())
                    svc.wait(max(0.0, next_wall - time.perf_counter()))
            else:
                next_wall = max(next_wall + sp.dt, time.perf_counter() - sp.dt)
                svc.wait(max(0.0, next_wall - time.perf_counter()))
            with inbox.cond:
                for r in list(inbox.fresh):
                    t = inbox.twists[r]
                    if lock and t.step != k and t.step >= 0:
                        continue  # an answer to another step: not this step's command
                    cmds[r] = (t.v, t.w)
                    m = missions.get(r)
                    sent = sent_wall.get(r, {}).get(t.stamp_ns)
                    # while following a plan: an answer to odometry sent before the first plan
                    # arrived was held back by the DWA on purpose (it waits for the plan)
                    if m is not None and m.end is None and m.paths and sent is not None and sent >= m.wall0:
                        m.latency_ms.append((inbox.twist_wall[r] - sent) * 1e3)
                inbox.fresh.clear()
            for r in act:
                if r not in cmds:
                    missions[r].missed += 1  # no command for this step: the watchdog counts
            if not svc.running:
                break
            t0 = time.perf_counter()
            if lock and cmds:  # wake-up: from the last command's arrival to the loop going on
                wake = t0 - max(inbox.twist_wall.get(r, t0) for r in cmds)
                for r in act:
                    missions[r].work[3] += max(wake, 0.0)
            sim.step(cmds)
            t1 = time.perf_counter()
            scans = publish(sim.k)
            t2 = time.perf_counter()
            bookkeeping(scans, act)
            t3 = time.perf_counter()
            for r in act:  # where the simulator's own share of a step goes [s]
                w = missions[r].work
                w[0], w[1], w[2] = w[0] + t1 - t0, w[1] + t2 - t1, w[2] + t3 - t2
        health.undeclare()
    return 0


def _ends(m: _Mission, st: NavStatus) -> bool:
    """Does this status end mission ``m``? The planner's ``failed`` does; the DWA's ``reached``
    or ``failed`` only once it follows a plan of this mission (not a stale status of the last).
    """
    if st.state not in ("reached", "failed"):
        return False
    if st.source == "planner":
        return st.state == "failed"
    return bool(m.paths) and st.plan_seq >= m.paths[0].seq


def metrics_dict(metrics: Any, extra: dict[str, float] | None = None) -> dict[str, float]:
    """The numeric fields of ``sim.Metrics`` (+ ``extra``) as name -> float, finite values only.

    Booleans become 0/1; missing values (NaN, None) are left out: the wire carries only
    finite floats.
    """
    out: dict[str, float] = {}
    items = list(msgspec.structs.asdict(metrics).items()) + list((extra or {}).items())
    for k, v in items:
        if isinstance(v, bool):
            out[k] = float(v)
        elif isinstance(v, (int, float)) and math.isfinite(float(v)):
            out[k] = float(v)
    return out


def main(args: argparse.Namespace) -> int:
    """Run the service (``services.common.session.run_service``: a clean, prompt exit)."""
    from services.common.session import run_service

    return run_service(_main, args)
