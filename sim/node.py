"""``agv-nav sim``: the AGV simulator service, a thin Zenoh node over ``sim.core.SimCore``.

It owns the true world (static map + obstacles unknown to the planner), publishes the static
map on ``agv/map`` (latched), each robot's ``odom`` and ``scan``, applies the ``cmd_vel`` it
receives, and records the run to Rerun (``--record FILE.rrd``, ``--spawn``, ``--serve``,
``--connect-viewer URL``; ``--memory-limit`` / ``--viewer-memory-limit`` bound what a live viewer
holds, ``sim.recorder``). The world comes built (``services/scenario.py``: the same for
``agv-nav run``, ``sim`` and ``demo``).

Clock (docs/services.md, "Lockstep: a virtual clock"):

* lockstep (default): the core publishes step ``k``; this node waits until every robot with a
  live DWA answered step ``k`` under the plan it names (``SimCore.answered``), then steps.
  ``--step-timeout`` wall seconds only detect a dead or wedged controller: the step then goes
  on without its command (the watchdog applies) and the run says it is no longer
  reproducible. A mission's first step waits for its first plan. Between missions the clock
  stands still and the current step is published again at 10 Hz of wall clock.
* ``--realtime``: one step every ``dt`` of wall clock with the latest command.

A mission runs from a goal on ``agv/<robot>/goal`` to a ``reached`` / ``failed`` status (or
``--max-time``); its metrics (those of ``agv-nav run``) are published on
``agv/<robot>/summary`` and logged. The recording is finalized on normal exit, SIGTERM and
Ctrl-C.

``--tasks auto|FILE.json`` (``sim/tasks.py``): the simulator feeds every robot pick and drop
goals itself (published on ``agv/<robot>/goal`` like any client's), from the moment the planner
and every robot's DWA are up until ``--duration`` simulated seconds; then it writes the fleet
report (``--report FILE.json``) and exits.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from typing import Any

from messages.debug import DWADebug
from messages.map import MapUpdate, OccupancyGrid
from messages.motion import Odometry, Scan, Twist
from messages.navigation import Goal, MissionSummary, NavStatus, Path
from messages.perception import Tracks
from messages.traffic import TrafficState
from sim.core import RobotSpec, SimCore, log_world, metrics_dict

log = logging.getLogger("agv_nav.sim")

SERVICE = "simulator"
# [s] Python's GIL switch interval (default 5 ms). A Zenoh callback thread waiting for the GIL
# while the main or control thread computes waits up to this long (STACK_NOTES 1.4): in the
# lockstep loop that is latency on every step.
_SWITCH_INTERVAL = 0.0005
_IDLE_REPUBLISH = 0.1  # [s] wall clock: lockstep between missions, the step is published again

__all__ = ["RobotSpec", "parse_robot", "metrics_dict", "add_node_arguments", "serve"]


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


# ---------------------------------------------------------------------------------------------
def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    """The simulator service's own options (the world's are ``services.scenario``'s)."""
    from services.common.config import add_zenoh_arguments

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
        default=10.0,
        help="lockstep: longest wall wait [s] for a live controller's command before the step goes on "
        "without it (a dead or wedged node; the run is then no longer reproducible)",
    )
    parser.add_argument("--max-time", type=float, default=300.0, help="mission time limit [s, simulated]")
    parser.add_argument(
        "--plan-timeout",
        type=float,
        default=30.0,
        help="lockstep: longest wall time [s] the clock waits for a mission's first plan",
    )
    parser.add_argument("--once", action="store_true", help="exit after the first mission ends")
    parser.add_argument(
        "--tasks",
        metavar="auto|FILE.json",
        default=None,
        help="feed every robot pick and drop goals: stations from the map (auto) or a JSON file "
        '{"picks": [[x, y], ...], "drops": [...], "parking": [...]} (docs/fleet.md)',
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="SECONDS",
        help="with --tasks: end the run after this much simulated time (default: run until stopped)",
    )
    parser.add_argument(
        "--report", metavar="FILE.json", default=None, help="with --tasks: write the fleet report here"
    )
    parser.add_argument(
        "--ready-timeout",
        type=float,
        default=120.0,
        help="with --tasks: longest wall wait [s] for the planner and every DWA before the first goals",
    )
    parser.add_argument(
        "--trace", metavar="FILE.json", default=None, help="write each ended mission's per-step trace (JSON)"
    )
    _add_recording_arguments(parser)
    add_zenoh_arguments(parser)


# Defaults of the recording options; sim.recorder's own (DEFAULT_*) are the same, and a unit
# test holds them equal: importing the recorder here would import rerun for every node start.
_SERVE_PORT = 9877
_MEMORY_LIMIT = "1GiB"
_VIEWER_MEMORY_LIMIT = "25%"


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 < port < 65536:
        raise argparse.ArgumentTypeError(f"expected a TCP port 1..65535, got {text!r}")
    return port


def _memory_limit(text: str) -> str:
    from sim.recorder import check_memory_limit  # imports rerun: only when the option is given

    try:
        return check_memory_limit(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def _viewer_url(text: str) -> str:
    from sim.recorder import check_viewer_url

    try:
        return check_viewer_url(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def _add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("recording (Rerun)")
    g.add_argument("--record", metavar="FILE.rrd", default=None, help="save a Rerun recording")
    g.add_argument("--spawn", action="store_true", help="stream to a spawned Rerun viewer")
    g.add_argument(
        "--serve",
        action="store_true",
        help="serve the recording live from this process over gRPC; view it with "
        "`rerun rerun+http://127.0.0.1:PORT/proxy` (the URL is logged); a viewer that connects "
        "late gets the buffered history, bounded by --memory-limit",
    )
    g.add_argument(
        "--serve-port",
        type=_port,
        default=_SERVE_PORT,
        metavar="PORT",
        help=f"--serve's port (default {_SERVE_PORT}: beside the 9876 a local viewer or --spawn uses)",
    )
    g.add_argument(
        "--serve-bind",
        default="127.0.0.1",
        metavar="ADDR",
        help="--serve's address (default 127.0.0.1, this machine only; 0.0.0.0 for every interface)",
    )
    g.add_argument(
        "--connect-viewer",
        type=_viewer_url,
        default=None,
        metavar="URL",
        help="stream to a Rerun viewer already running, e.g. rerun+http://127.0.0.1:9876/proxy "
        "(that viewer's own --memory-limit bounds it)",
    )
    g.add_argument(
        "--memory-limit",
        type=_memory_limit,
        default=None,
        metavar="SIZE",
        help=f"most memory the gRPC buffer of --serve (in this process) or of a --spawn'ed viewer "
        f"holds, e.g. 2GiB, 500MB or 25%% of the RAM; beyond it the oldest data is dropped, static data "
        f"(the map) never (default {_MEMORY_LIMIT}, Rerun's own: an absolute size, so the simulator's "
        f"footprint does not depend on the machine's RAM)",
    )
    g.add_argument(
        "--viewer-memory-limit",
        type=_memory_limit,
        default=None,
        metavar="SIZE",
        help="most memory a --spawn'ed viewer keeps of the recording before it drops the oldest "
        f"(default {_VIEWER_MEMORY_LIMIT.replace('%', '%%')} of the RAM: a viewer is a desktop process, "
        "a quarter leaves room for the simulator and services beside it)",
    )


def _recording_options(args: argparse.Namespace) -> dict[str, Any] | None:
    """The Recorder's sink options from the command line, ``None`` without any sink.

    A limit given for a sink that has none is an error rather than silently ignored."""
    serve = bool(getattr(args, "serve", False))
    spawn = bool(args.spawn)
    url = getattr(args, "connect_viewer", None)
    mem = getattr(args, "memory_limit", None)
    vmem = getattr(args, "viewer_memory_limit", None)
    if mem is not None and not (serve or spawn):
        raise SystemExit(
            "agv-nav sim: --memory-limit bounds the buffer of --serve or of a --spawn'ed viewer; "
            "a viewer reached with --connect-viewer is bounded by its own --memory-limit"
        )
    if vmem is not None and not spawn:
        raise SystemExit("agv-nav sim: --viewer-memory-limit bounds a --spawn'ed viewer only")
    if not (args.record or spawn or serve or url):
        return None
    return {
        "path": args.record,
        "spawn": spawn,
        "serve": serve,
        "serve_port": getattr(args, "serve_port", _SERVE_PORT),
        "serve_bind": getattr(args, "serve_bind", "127.0.0.1"),
        "connect": url,
        "memory_limit": mem or _MEMORY_LIMIT,
        "viewer_memory_limit": vmem or _VIEWER_MEMORY_LIMIT,
    }


def serve(args: argparse.Namespace, world: Any) -> int:
    """Run the service on ``world`` (``services.scenario.WorldSpec``) with a clean, prompt exit."""
    from services.common.session import run_service

    return run_service(lambda a: _main(a, world), args)


def _main(args: argparse.Namespace, world: Any) -> int:
    import msgspec

    from sim.params import SimParams

    sys.setswitchinterval(_SWITCH_INTERVAL)  # hand the GIL to a waiting Zenoh callback sooner
    sp = SimParams()
    if getattr(args, "radius", None) is not None:
        sp = msgspec.structs.replace(sp, robot_radius=float(args.radius))
    if args.cmd_timeout is not None:
        sp = msgspec.structs.replace(sp, cmd_timeout=float(args.cmd_timeout))
    rec = None
    opts = _recording_options(args)
    if opts is not None:
        try:
            from sim.recorder import Recorder

            rec = Recorder([r.robot_id for r in world.robots], robot_radius=sp.robot_radius, **opts)
        except Exception as exc:
            raise SystemExit(f"agv-nav sim: cannot record: {exc}") from exc
        log_world(rec, world.grid, world.obstacles)
    try:
        return _serve(args, sp, world, rec)
    finally:
        if rec is not None:
            rec.close()
            log.info("recording closed: %s", args.record or rec.url or args.connect_viewer or "viewer")


def _serve(args: argparse.Namespace, sp: Any, world: Any, rec: Any) -> int:
    from messages.codec import MessageError
    from services.common.boundary import check_goal
    from services.common.health import HealthMonitor
    from services.common.pubsub import (
        LATEST,
        LOCKSTEP,
        RELIABLE,
        declare_latched_publisher,
        declare_publisher,
        subscribe,
    )
    from services.common.session import Service

    grid, ids = world.grid, [r.robot_id for r in world.robots]
    tasks = _task_stream(args, world, ids, sp.robot_radius)
    with Service(SERVICE, args) as svc:
        s, keys, rej = svc.session, svc.keys, svc.rejections
        qos = LATEST if args.realtime else LOCKSTEP
        odom_pub = {r: declare_publisher(s, keys.odom(r), Odometry, qos) for r in ids}
        scan_pub = {r: declare_publisher(s, keys.scan(r), Scan, qos) for r in ids}
        # latched: a client that (re)connects after the mission ended still gets its summary
        sum_pub = {r: declare_latched_publisher(s, keys.summary(r), MissionSummary) for r in ids}
        # the goals of the task stream and of the traffic layer's moves of idle robots
        goal_pub = {r: declare_publisher(s, keys.goal(r), Goal, RELIABLE) for r in ids}
        core = SimCore(
            grid,
            world.obstacles,
            world.robots,
            sp,
            seed=world.seed,
            max_time=args.max_time,
            realtime=args.realtime,
            publish_odom=lambda o: odom_pub[o.robot_id].put(o),
            publish_scan=lambda m: scan_pub[m.robot_id].put(m),
            publish_summary=lambda m: sum_pub[m.robot_id].put(m),
            on_result=lambda res: _write_trace(args.trace, res),
            recorder=rec,
            check_reachable=True,
            log=log.info,
            tasks=tasks,
            duration=args.duration,
            publish_goal=lambda g: goal_pub[g.robot_id].put(g),
        )
        declare_latched_publisher(s, keys.map(), OccupancyGrid).put(core.map_message())
        health = HealthMonitor(s, keys)
        known = set(ids)

        def mine(handler):
            def cb(msg: Any) -> None:
                if msg.robot_id in known:
                    handler(msg)

            return cb

        def on_twist(t: Twist) -> None:
            if t.robot_id in known:
                core.on_twist(t)
            else:
                rej.reject("unknown_robot", f"cmd_vel for robot {t.robot_id!r}, simulated: {sorted(known)}")

        def on_goal(goal: Goal) -> None:
            try:  # the planner refuses these too: the running mission must go on
                check_goal(goal, grid, known_robots=known)
            except MessageError as err:
                rej.reject_error(err)
                return
            core.on_goal(goal)

        subscribe(s, keys.cmd_vel("*"), Twist, on_twist, rej, keys=keys, direct=True)  # the lockstep path
        subscribe(s, keys.goal("*"), Goal, on_goal, rej, keys=keys)
        # direct, like the commands: a status arrives ahead of its step's command (docs/services.md)
        subscribe(s, keys.status("*"), NavStatus, mine(core.on_status), rej, keys=keys, direct=True)
        subscribe(s, keys.plan("*"), Path, mine(core.on_plan), rej, keys=keys)
        if rec is not None:
            subscribe(s, keys.dwa_debug("*"), DWADebug, mine(core.on_debug), rej, keys=keys)
            subscribe(s, keys.tracks("*"), Tracks, mine(core.on_tracks), rej, keys=keys)
        # the traffic layer's "move" directives start missions; its reservations are recorded
        subscribe(s, keys.traffic(), TrafficState, core.on_traffic, rej, direct=True)
        subscribe(s, keys.map_updates(), MapUpdate, core.on_update, rej)
        log.info(
            "simulator ready: %s, %d obstacles, robots %s, %s",
            grid.name or world.map_name,
            len(world.obstacles),
            ", ".join(ids),
            "real time" if args.realtime else "lockstep",
        )
        core.start()
        _loop(args, sp, core, health, svc)
        health.undeclare()
        if tasks is not None:
            _report(args, core)
    return 0


def _task_stream(args: argparse.Namespace, world: Any, ids: list[str], radius: float) -> Any:
    """``--tasks``: the task stream of this world (None without)."""
    if not getattr(args, "tasks", None):
        if getattr(args, "duration", None) is not None:
            raise SystemExit("agv-nav sim: --duration needs --tasks")
        return None
    from sim.tasks import StationError, TaskStream, stations_for

    try:
        return TaskStream(stations_for(args.tasks, world.grid, radius), ids, seed=world.seed)
    except StationError as exc:
        raise SystemExit(f"agv-nav sim: {exc}") from exc


def _report(args: argparse.Namespace, core: SimCore) -> None:
    """The fleet report: logged, and written to ``--report``."""
    import json

    rep = core.fleet_report()
    rtf = rep["realtime_factor"]
    log.info(
        "task stream %s: %d tasks finished, %d failed in %.0f s simulated (%.0f tasks/h, %s x real time), "
        "%d collisions",
        "ended" if core.over else "stopped",
        rep["tasks"],
        rep["failed"],
        rep["sim_time_s"],
        rep["throughput_per_h"],
        f"{rtf:.1f}" if rtf else "-",
        rep["collisions"],
    )
    rep["completed"] = bool(core.over)
    if args.report:
        with open(args.report, "w") as fh:
            json.dump(rep, fh, indent=1)


def _fleet_ready(core: SimCore, health: Any, deadline: float) -> bool:
    """Are the planner and every robot's DWA up (or has the wait run out)?"""
    missing = [s for s in ("planner", *(f"dwa.{r}" for r in core.ids)) if not health.is_alive(s)]
    if not missing:
        return True
    if time.perf_counter() >= deadline:
        log.warning("task stream: starting without %s (not up in time)", ", ".join(missing))
        return True
    return False


def _write_trace(path: str | None, res: Any) -> None:
    """``--trace``: the mission's trace and metrics (one file, the newest mission's)."""
    if path:
        from sim.metrics import save_trace

        save_trace(path, res.trace, res.metrics, res.robot_id, res.summary.mission_id)


def _await_traffic(core: SimCore, health: Any, svc: Any, timeout: float) -> None:
    """Lockstep: hold the traffic layer's state of step ``k - 1`` before ``close_step`` (its
    "move" directives start missions at step ``k``). Every controller drove step ``k`` under that
    state, so it is on its way; only a traffic layer that was heard and is alive is waited for."""
    if core.traffic_step < 0 or core.k < 1:  # no traffic layer heard (lockstep steps are >= 0)
        return
    deadline = time.perf_counter() + timeout
    while svc.running and core.traffic_step < core.k - 1 and health.is_alive("traffic"):
        if time.perf_counter() >= deadline:
            log.warning("no traffic state of step %d within %g s: the step goes on without it",
                        core.k - 1, timeout)  # fmt: skip
            return
        core.wait(0.01)
        core.handle_events()


def _loop(args: argparse.Namespace, sp: Any, core: SimCore, health: Any, svc: Any) -> None:
    """The clock: lockstep (wait for every live controller's answer) or real time."""
    next_wall = time.perf_counter()
    last_pub = time.perf_counter()
    warned: set[str] = set()
    ready = core.tasks is None
    ready_by = time.perf_counter() + getattr(args, "ready_timeout", 0.0)
    while svc.running:
        core.handle_events()
        act, ended = core.active(), core.done
        if core.over:
            break  # the task stream's run ended: the last summaries went out at this step
        if args.once and core.done and not act:
            break  # the summary went out at this step: the recording ends with it
        if not ready:  # the first task goals wait for the planner and every robot's DWA
            ready = _fleet_ready(core, health, ready_by)
            if not ready:
                if time.perf_counter() - last_pub >= _IDLE_REPUBLISH:
                    core.republish()  # a late planner learns where the robots are
                    last_pub = time.perf_counter()
                core.wait(0.02)
                continue
        if args.realtime:
            next_wall = max(next_wall + sp.dt, time.perf_counter() - sp.dt)
            svc.wait(max(0.0, next_wall - time.perf_counter()))
            core.close_step()
            core.advance(core.take_commands(lockstep=False))
            continue
        if not act and core.tasks is not None:  # between task goals: the next ones start now
            core.close_step()
            continue
        if not act and core.world_moves:  # between missions a moving world stands still, so
            # that the next mission starts from the same world however late its goal comes
            if time.perf_counter() - last_pub >= _IDLE_REPUBLISH:
                core.republish()
                last_pub = time.perf_counter()
            core.wait(0.01)
            continue
        if not act:  # a static world: the clock paces at real time (robots brake to rest)
            next_wall = max(next_wall + sp.dt, time.perf_counter() - sp.dt)
            svc.wait(max(0.0, next_wall - time.perf_counter()))
            if core.close_step():  # the traffic layer moved an idle robot: a mission again
                continue
            core.advance(core.take_commands(lockstep=False))
            last_pub = time.perf_counter()
            continue
        waiting = [
            r
            for r in act
            if core.awaiting_plan(r)
            and time.perf_counter() - core.missions[r].wall0 < args.plan_timeout
            and health.is_alive("planner")
        ]
        if waiting:  # a mission's first step waits for its first plan
            core.wait(0.01)
            continue
        waited = [r for r in act if health.is_alive(f"dwa.{r}")]
        deadline = time.perf_counter() + args.step_timeout
        while svc.running and waited and not all(core.answered(r) for r in waited):
            left = deadline - time.perf_counter()
            if left <= 0:
                late = [r for r in waited if not core.answered(r)]
                for r in set(late) - warned:
                    log.warning(
                        "%s: no command for step %d within %g s: the step goes on without it; this run "
                        "is no longer reproducible",
                        r,
                        core.k,
                        args.step_timeout,
                    )
                warned.update(late)
                break
            with core.cond:
                core.cond.wait(min(left, 0.02))
            core.handle_events()
            waited = [r for r in waited if health.is_alive(f"dwa.{r}") and r in core.active()]
        if not svc.running:
            break
        core.handle_events()  # what came with the commands: a status that ends a mission
        if core.active() != act or core.done != ended:
            continue  # a mission ended at this step: its robot's command is not applied
        _await_traffic(core, health, svc, args.step_timeout)
        if core.close_step():
            continue  # task goals ended or started at this step: their robots answer it anew
        if not waited:  # no controller alive: let braking play out on the wall clock
            next_wall = max(next_wall + sp.dt, time.perf_counter())
            svc.wait(max(0.0, next_wall - time.perf_counter()))
        t_last = core.last_command_wall(waited)
        core.advance(core.take_commands(lockstep=True), wake=time.perf_counter() - t_last if t_last else 0.0)
        last_pub = time.perf_counter()
