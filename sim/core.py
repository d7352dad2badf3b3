"""``SimCore``: every decision of the simulator service, free of transport.

The Zenoh node (``sim/node.py``) and the in-process runner (``services/runner.py``) drive the
same core: messages in (``on_goal``, ``on_plan``, ``on_status``, ``on_twist``, ...), messages
out (the ``publish_*`` callables), and one step of the virtual clock at a time
(``handle_events``, ``answered``, ``take_commands``, ``advance``). What the core decides:
when a mission starts and ends, which command answers which step, the mission's trace and
metrics, its summary. What it leaves to the transport: how long to wait.

The lockstep protocol (docs/services.md): step ``k`` is published (scan, then odometry, both
stamped ``k * dt`` and carrying the ``plan_seq`` the step runs under); it closes when every
waited robot's ``Twist`` for step ``k`` has come, computed under at least that plan, and the
simulator holds every plan a command names (a replan made during step ``k`` is part of step
``k``). A mission's first step waits for its first plan and is published again with it.

Inputs may come from any thread; the loop methods run on one. ``wait`` lets a transport sleep
until an input arrives.

A task stream (``tasks``, ``sim/tasks.py``) makes the core feed each robot its next goal: when a
mission ends, the robot is due, and ``close_step`` (called by the transport once every answer
to step ``k`` is in, right before ``advance``) publishes the due robots' goals and starts their
missions at step ``k``; it also ends missions at their time limit, and at ``duration`` ends
every mission and the run (``over``). Without a task stream ``close_step`` does nothing.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import msgspec
import numpy as np

from messages.map import MapUpdate
from messages.motion import Odometry, Scan, Twist
from messages.navigation import Goal, MissionSummary, NavStatus, Path
from messages.traffic import is_move_mission, move_mission_id
from sim.metrics import TRACE_FIELDS, Metrics, Trace, compute_metrics
from sim.obstacles import MOVING, CellObstacle, Obstacle, goal_reachable
from sim.params import SimParams
from sim.simulator import Simulator
from sim.tasks import DROP, PICK, TaskGoal, TaskStream
from sim.world import World

__all__ = ["RobotSpec", "SimCore", "MissionResult", "metrics_dict", "ends_mission"]


@dataclass(frozen=True)
class RobotSpec:
    """A robot and its start pose [m, m, rad]."""

    robot_id: str
    x: float
    y: float
    theta: float | None  # None: along the first segment of its route (resolved by the world builder)


@dataclass
class _Mission:
    """Per-robot mission bookkeeping (trace for the metrics, events for the summary)."""

    goal: Goal
    k0: int
    wall0: float
    trace: Trace
    reachable: bool | None
    paths: list[Path] = field(default_factory=list)
    latency_ms: list[float] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    cycle: tuple[float, float] | None = None  # [ms] the DWA's cycle median, p95 (from its status)
    missed: int = 0  # steps without a command for this step (lockstep) / without a fresh one
    # [s] summed over the mission: step, sense + publish, record + trace, wake-up after a command
    work: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    end: tuple[str, str] | None = None  # (status, reason) once over


@dataclass
class _Tally:
    """A robot's task counts in a task-stream run."""

    tasks: int = 0  # tasks finished (drop reached)
    failed: int = 0  # tasks given up: a pick or drop that failed or timed out, or was replaced
    goals: int = 0  # goals reached (picks and drops)
    task_times: list[float] = field(default_factory=list)  # [s] pick start to drop reached
    driven: float = 0.0  # [m]


_INSTANT_FAILURES = 3  # a robot whose goals fail at once this many times in a row gets no more


@dataclass(frozen=True)
class MissionResult:
    """An ended mission: its metrics and its per-step trace (the runner returns these)."""

    robot_id: str
    metrics: Metrics
    trace: Trace
    summary: MissionSummary


def ends_mission(m: _Mission, st: NavStatus) -> bool:
    """Does this status end mission ``m``? The planner's ``failed`` does; the DWA's ``reached``
    or ``failed`` only once it follows a plan of this mission (not a stale status of the last).
    """
    if st.state not in ("reached", "failed"):
        return False
    if st.mission_id and m.goal.mission_id and st.mission_id != m.goal.mission_id:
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


_NOOP = lambda *a, **k: None  # noqa: E731


class SimCore:
    """The simulator service's logic; see the module docstring."""

    def __init__(
        self,
        grid: Any,
        obstacles: Sequence[Obstacle],
        robots: Sequence[RobotSpec],
        params: SimParams | None = None,
        *,
        seed: int = 0,
        max_time: float = 300.0,
        realtime: bool = False,
        publish_odom: Callable[[Odometry], None] = _NOOP,
        publish_scan: Callable[[Scan], None] = _NOOP,
        publish_summary: Callable[[MissionSummary], None] = _NOOP,
        on_result: Callable[[MissionResult], None] = _NOOP,
        recorder: Any = None,
        check_reachable: bool = False,
        log: Callable[[str], None] = _NOOP,
        clock: Callable[[], float] = time.perf_counter,
        tasks: TaskStream | None = None,
        duration: float | None = None,
        publish_goal: Callable[[Goal], None] = _NOOP,
    ) -> None:
        self.params = sp = params or SimParams()
        self.grid = grid
        self.obstacles = list(obstacles)
        self.robots = list(robots)
        self.ids = [r.robot_id for r in self.robots]
        self.seed = seed
        self.max_time = float(max_time)
        self.realtime = realtime
        self.publish_odom = publish_odom
        self.publish_scan = publish_scan
        self.publish_summary = publish_summary
        self.on_result = on_result
        self.rec = recorder
        self.check_reachable = check_reachable
        self.log = log
        self.clock = clock
        poses = {r.robot_id: (r.x, r.y, r.theta or 0.0) for r in self.robots}
        self.sim = Simulator(World(grid, self.obstacles), sp, robots=poses, seed=seed)
        # the clearance to moving things is traced when something moves: walkers, discs, robots
        self._moving = self.sim.world.moves or len(poses) > 1
        self.dt_ns = int(round(sp.dt * 1e9))
        self.missions: dict[str, _Mission] = {}
        self.results: list[MissionResult] = []
        self.done = 0
        self.cond = threading.Condition()
        self._events: list[tuple[str, Any]] = []
        self._twists: dict[str, Twist] = {}
        self._twist_wall: dict[str, float] = {}
        self._fresh: set[str] = set()
        self._plan_seq: dict[str, int] = {r: 0 for r in self.ids}  # newest plan held, per robot
        self._published_seq: dict[str, int] = {r: 0 for r in self.ids}  # plan_seq of the last odometry
        self._sent_wall: dict[str, dict[int, float]] = {r: {} for r in self.ids}
        self._scans: dict[str, Any] = {}
        self._last_sub: dict[str, int] = {}
        self._last_state: dict[str, tuple[str, str]] = {}
        self._sensed: set[tuple[int, int]] = set()
        self._clear: dict[str, float] = {}
        self._reserved: dict[str, tuple] = {}  # each robot's recorded reservations
        # the task stream: ``duration`` [s, simulated] ends the run; the goals it issued
        self.tasks = tasks
        self.duration = None if duration is None else float(duration)
        self.publish_goal = publish_goal
        self.over = False  # a task stream's run has ended (duration reached, or nobody can work)
        self._issued: set[tuple[str, str]] = set()  # (robot, mission id) of the goals this core gave
        self._due: list[str] = list(self.ids) if tasks is not None else []
        self._task_goal: dict[str, TaskGoal] = {}  # robot -> the task goal its mission drives to
        self._task_k0: dict[str, int] = {}  # robot -> step its current task's pick began
        self._tally = {r: _Tally() for r in self.ids}
        self._instant: dict[str, int] = dict.fromkeys(self.ids, 0)  # failures in no time, in a row
        self._parked: set[str] = set()  # robots given no more goals (they failed at once, again)
        self._run0: tuple[int, float] | None = None  # (step, wall clock) the stream began
        self._run1: tuple[int, float] | None = None  # (step, wall clock) it ended
        # the traffic layer's states with a "move" directive not yet acted on, and the newest
        # step of a state held (-1: none yet); the directive last acted on, per robot
        self._traffic_in: list[Any] = []
        self.traffic_step = -1
        self._move_seen: dict[str, int] = {}

    # -- inputs (any thread) ------------------------------------------------------------------
    def on_twist(self, t: Twist) -> None:
        with self.cond:
            self._twists[t.robot_id] = t
            self._twist_wall[t.robot_id] = self.clock()
            self._fresh.add(t.robot_id)
            self.cond.notify_all()

    def on_goal(self, msg: Goal) -> None:
        self._put("goal", msg)

    def on_plan(self, msg: Path) -> None:
        self._put("plan", msg)

    def on_status(self, msg: NavStatus) -> None:
        self._put("status", msg)

    def on_debug(self, msg: Any) -> None:
        self._put("debug", msg)

    def on_update(self, msg: MapUpdate) -> None:
        self._put("update", msg)

    def on_tracks(self, msg: Any) -> None:
        self._put("tracks", msg)

    def on_traffic(self, msg: Any) -> None:
        """The traffic layer's state (``TrafficState``): each robot's reservations, recorded."""
        self._put("traffic", msg)

    def _put(self, kind: str, msg: Any) -> None:
        with self.cond:
            self._events.append((kind, msg))
            self.cond.notify_all()

    def wait(self, timeout: float) -> None:
        """Sleep until an input arrives or ``timeout`` [s] passes."""
        with self.cond:
            if not self._events:
                self.cond.wait(timeout)

    def map_message(self) -> Any:
        """The static map, as the simulator publishes it (latched) for the planner and the DWAs."""
        from messages.map import OccupancyGrid

        return OccupancyGrid.from_grid(self.grid, stamp_ns=time.time_ns())

    # -- the clock ----------------------------------------------------------------------------
    @property
    def k(self) -> int:
        return self.sim.k

    def start(self) -> None:
        """Publish step ``k`` (the initial state) for every robot, and record it."""
        self._publish()
        self._clear = {r: self.sim.clearance(r) for r in self.ids}
        self._record()

    @property
    def world_moves(self) -> bool:
        """Does the world change by itself (moving obstacles)?"""
        return any(isinstance(o, MOVING) for o in self.obstacles)

    def republish(self) -> None:
        """Publish the current step again (lockstep between missions: the clock stands still)."""
        self._publish()

    def active(self) -> list[str]:
        """Robots with a running mission."""
        return [r for r, m in self.missions.items() if m.end is None]

    def awaiting_plan(self, robot: str) -> bool:
        """A mission runs but its first plan has not come: its clock stands still."""
        m = self.missions.get(robot)
        return m is not None and m.end is None and not m.paths

    def last_command_wall(self, robots: Sequence[str]) -> float | None:
        """Wall time [clock] the latest of these robots' commands arrived."""
        with self.cond:
            t = [self._twist_wall[r] for r in robots if r in self._twist_wall]
        return max(t) if t else None

    def answered(self, robot: str) -> bool:
        """Lockstep: has step ``k``'s command of ``robot`` come, under the plan the step named,
        and does the simulator hold every plan that command names?"""
        with self.cond:
            t = self._twists.get(robot) if robot in self._fresh else None
        return t is not None and self.answered_locked(robot, t, self.sim.k)

    def take_commands(self, lockstep: bool) -> dict[str, tuple[float, float]]:
        """The commands to apply at this step (lockstep: only answers to this very step)."""
        cmds: dict[str, tuple[float, float]] = {}
        k = self.sim.k
        with self.cond:
            for r in list(self._fresh):
                t = self._twists[r]
                if lockstep and not self.answered_locked(r, t, k):
                    continue  # an answer to another step or under an older plan
                cmds[r] = (t.v, t.w)
                m = self.missions.get(r)
                sent = self._sent_wall.get(r, {}).get(t.stamp_ns)
                # while following a plan: an answer to odometry sent before the first plan
                # arrived was held back by the DWA on purpose (it waits for the plan)
                if m is not None and m.end is None and m.paths and sent is not None and sent >= m.wall0:
                    m.latency_ms.append((self._twist_wall[r] - sent) * 1e3)
            self._fresh.clear()
        for r in self.active():
            if r not in cmds:
                self.missions[r].missed += 1  # no command for this step: the watchdog counts
        return cmds

    def answered_locked(self, r: str, t: Twist, k: int) -> bool:
        """``t`` answers step ``k`` of robot ``r`` (see ``answered``)."""
        return t.step == k and self._published_seq[r] <= t.plan_seq <= self._plan_seq[r]

    def advance(self, cmds: dict[str, tuple[float, float]], wake: float = 0.0) -> None:
        """Step the world by ``dt`` with ``cmds``, publish the new step, keep the books.

        ``wake`` [s]: how long the transport took from the last command's arrival to this call."""
        act = self.active()
        t0 = self.clock()
        self.sim.step(cmds)
        self._trace(act)
        t1 = self.clock()
        self._publish()
        t2 = self.clock()
        self._record()
        t3 = self.clock()
        for r in act:  # where the simulator's own share of a step goes [s]
            w = self.missions[r].work
            w[0], w[1], w[2], w[3] = w[0] + t1 - t0, w[1] + t2 - t1, w[2] + t3 - t2, w[3] + max(wake, 0.0)

    # -- outputs ------------------------------------------------------------------------------
    def _publish(self, only: str | None = None) -> None:
        """Send scan + odometry of step ``k`` (``only``: of one robot)."""
        sim, sp = self.sim, self.params
        stamp = sim.k * self.dt_ns if not self.realtime else time.time_ns()
        step = sim.k if not self.realtime else -1
        last = sim.collisions[-1] if sim.collisions else None
        for r in self.ids if only is None else [only]:
            o = sim.odometry(r)
            sc = self._scans[r] = sim.scan(r)
            ang = np.asarray(sc.angles, dtype=float)
            inc = float(ang[1] - ang[0]) if len(ang) > 1 else 0.0
            rng = np.minimum(np.asarray(sc.ranges, dtype=float), sp.sensor.max_range)
            m = self.missions.get(r)
            # 0 between missions: a controller then idles (its clock stands still, as ours does)
            seq = self._plan_seq[r] if m is not None and m.end is None else 0
            self._published_seq[r] = seq
            self.publish_scan(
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
            sent = self._sent_wall[r]
            sent[stamp] = self.clock()
            if len(sent) > 64:
                del sent[next(iter(sent))]
            self.publish_odom(
                Odometry(
                    stamp_ns=stamp,
                    robot_id=r,
                    x=o.x,
                    y=o.y,
                    theta=o.theta,
                    v=o.v,
                    w=o.w,
                    step=step,
                    collided=bool(last is not None and last.robot == r and last.k == sim.k),
                    plan_seq=seq,
                    radius=float(sp.robot_radius),
                    fleet=len(self.ids),
                )
            )

    def _trace(self, stepped: list[str]) -> None:
        """The new state into each running mission's trace; the time limit."""
        sim = self.sim
        self._clear = {}
        for r in self.ids:
            clear = self._clear[r] = sim.clearance(r)
            m = self.missions.get(r)
            if r in stepped and m is not None:
                moving = sim.mover_clearance(r) if self._moving else math.inf
                m.trace.add((sim.k - m.k0) * self.params.dt, sim.state(r), clear, moving)  # mission time
                timed_out = (sim.k - m.k0) * self.params.dt >= self.max_time - 1e-9
                if timed_out and m.end is None and self.tasks is None:  # with tasks: close_step
                    self._finish(r, m, "timeout", f"no arrival within {self.max_time:g} s")

    def _record(self) -> None:
        """Collision events and the recording of the new state (after it went out)."""
        sim = self.sim
        if self.rec is not None:
            if sim.world.moves:
                self.rec.log_movers(sim.k, sim.t, sim.world.movers_state())
            for r in self.ids:
                st = sim.state(r)
                scan = self._scans.get(r)
                self.rec.log_state(
                    sim.k, sim.t, r, st.x, st.y, st.theta, st.v, st.w,
                    clearance=self._clear[r], scan_xy=scan.points_xy if scan is not None else None,
                )  # fmt: skip
        for c in sim.collisions:
            if c.k == sim.k:
                self._event(c.robot, f"collision with {c.other} at ({c.x:.2f}, {c.y:.2f})", "ERROR")

    def _event(self, r: str, text: str, level: str = "INFO") -> None:
        """A text event: into the recording and the mission's summary."""
        if self.rec is not None:
            self.rec.log_event(self.sim.k, self.sim.t, f"{r}: {text}" if r else text, level)
        m = self.missions.get(r)
        if m is not None and m.end is None:
            m.events.append(f"{self.sim.t:.1f} s: {text}"[:256])

    # -- events -------------------------------------------------------------------------------
    def handle_events(self) -> None:
        """Apply the inputs that came since the last call, in arrival order (and those that
        come while they are applied: a republished step's replan, in process)."""
        while True:
            with self.cond:
                events, self._events = self._events, []
            if not events:
                return
            for kind, msg in events:
                getattr(self, f"_handle_{kind}")(msg)

    def _handle_goal(self, msg: Goal) -> None:
        r = msg.robot_id
        if msg.mission_id and (r, msg.mission_id) in self._issued:
            return  # our own task goal coming back: its mission started when we gave it
        m = self.missions.get(r)
        if m is not None and m.end is None and msg.mission_id and m.goal.mission_id == msg.mission_id:
            # its plan came first (goal and plan travel on different keys and callback threads)
            # and started this very mission: keep it, with its plan
            self.missions[r].goal = msg
            return
        if self.tasks is not None and r in self._task_goal:  # a client's goal replaces the task
            self._task_goal.pop(r)
            self.tasks.end_goal(r, reached=False)
            self._tally[r].failed += 1
            self._due = [d for d in self._due if d != r]
        self._start_mission(r, msg)

    def _start_mission(self, r: str, goal: Goal, how: str = "goal") -> _Mission:
        tr = Trace()
        reach = None
        if self.check_reachable:
            st = self.sim.state(r)
            reach = goal_reachable(
                self.grid, self.obstacles, (st.x, st.y), (goal.x, goal.y), self.params.robot_radius
            )
        m = self.missions[r] = _Mission(
            goal=goal, k0=self.sim.k, wall0=self.clock(), trace=tr, reachable=reach
        )
        tr.add(0.0, self.sim.state(r), self.sim.clearance(r),
               self.sim.mover_clearance(r) if self._moving else math.inf)  # fmt: skip
        self._event(r, f"{how} ({goal.x:.2f}, {goal.y:.2f})")
        return m

    def _handle_plan(self, msg: Path) -> None:
        r = msg.robot_id
        m = self.missions.get(r)
        if (r, msg.mission_id) in self._issued and (m is None or msg.mission_id != m.goal.mission_id):
            return  # a late plan of a task goal that ended
        if m is None or (msg.mission_id and msg.mission_id != m.goal.mission_id):
            # a plan for a mission whose goal we missed (sent before we were up)
            x, y = msg.waypoints[-1] if msg.waypoints else (float("nan"), float("nan"))
            m = self._start_mission(
                r,
                Goal(stamp_ns=msg.stamp_ns, robot_id=r, x=x, y=y, mission_id=msg.mission_id),
                "goal taken from its plan",
            )
        if m.end is not None or any(p.seq == msg.seq and p.stamp_ns == msg.stamp_ns for p in m.paths):
            return
        first = not m.paths
        if first:
            m.wall0 = self.clock()  # the speed counts from the first plan
        m.paths.append(msg)
        m.trace.paths.append(msg.waypoints_array().copy())
        self._plan_seq[r] = max(self._plan_seq[r], msg.seq)
        if self.rec is not None:
            self.rec.log_plan(self.sim.k, self.sim.t, r, msg.waypoints_array())
        what = "plan received" if first else "replan received"
        self._event(
            r,
            f"{what} #{msg.seq}: {len(msg.waypoints)} waypoints, {msg.length:.2f} m, "
            f"{msg.turning_points} turning points",
        )
        if first and not self.realtime:
            self._publish(only=r)  # the mission's first step, again, now under its plan

    def _handle_status(self, msg: NavStatus) -> None:
        r = msg.robot_id
        m = self.missions.get(r)
        if msg.source == "dwa" and msg.subtarget_index != self._last_sub.get(r, -1):
            if self._last_sub.get(r, -1) >= 0 or msg.subtarget_index > 0:
                self._event(r, f"sub-target switched to {msg.subtarget_index}")
            self._last_sub[r] = msg.subtarget_index
        if (
            msg.state in ("recovering", "failed")
            and msg.reason
            and self._last_state.get(r)
            != (
                msg.state,
                msg.reason,
            )
        ):
            self._event(r, f"{msg.source}: {msg.state} ({msg.reason})", "WARN")
        if self.rec is not None and self._last_state.get(r) != (msg.state, msg.reason):
            self.rec.log_status(self.sim.k, self.sim.t, r, f"{msg.state} {msg.reason}".strip())
        self._last_state[r] = (msg.state, msg.reason)
        med = msg.cycle_ms_median
        if m is not None and m.end is None and msg.source == "dwa" and med > 0:
            m.cycle = (float(med), float(msg.cycle_ms_p95 or med))
        if m is not None and m.end is None and ends_mission(m, msg):
            self._finish(r, m, msg.state, msg.reason, msg.step if msg.step >= 0 else None)

    def _handle_debug(self, msg: Any) -> None:
        if self.rec is not None:
            self.rec.log_debug(self.sim.k, self.sim.t, msg.robot_id, list(msg.candidates_array()), msg.chosen)

    def _handle_tracks(self, msg: Any) -> None:
        if self.rec is not None:
            self.rec.log_tracks(self.sim.k, self.sim.t, msg.robot_id, msg.tracks)

    def _handle_traffic(self, msg: Any) -> None:
        """Keep the state for ``close_step`` (its "move" directives); each robot's reserved cells
        into the recording, when they changed."""
        if 0 <= self.sim.k < msg.step:
            return  # ahead of our clock: a state of another run
        self.traffic_step = max(self.traffic_step, msg.step)
        # a directive stays in every grant until the next one: only a state with a new one is kept
        seen = self._move_seen
        if any(g.yield_kind == "move" and g.yield_seq > seen.get(g.robot_id, 0) for g in msg.grants):
            self._traffic_in.append(msg)
        if self.rec is None:
            return
        for g in msg.grants:
            cells = tuple(sorted(tuple(c) for c in g.cells))
            if g.robot_id not in self.ids or self._reserved.get(g.robot_id, ()) == cells:
                continue
            self._reserved[g.robot_id] = cells
            ij = np.array(cells, dtype=float).reshape(-1, 2)
            self.rec.log_reservations(self.sim.k, self.sim.t, g.robot_id, self.grid.cells_to_world(ij),
                                      self.grid.resolution)  # fmt: skip

    def _handle_update(self, msg: MapUpdate) -> None:
        new = {tuple(c) for c in msg.blocked} - self._sensed
        self._sensed.difference_update({tuple(c) for c in msg.freed})
        if new or msg.freed:
            self._sensed.update(new)
            if self.rec is not None:
                cells = np.array(sorted(self._sensed), dtype=float).reshape(-1, 2)
                self.rec.log_sensed(
                    self.sim.k, self.sim.t, self.grid.cells_to_world(cells), self.grid.resolution
                )
            self._event(msg.robot_id, f"replan: {len(new)} obstacle cells sensed by {msg.source}")

    # -- the end of a mission -----------------------------------------------------------------
    def _finish(self, r: str, m: _Mission, status: str, reason: str, k_end: int | None = None) -> None:
        """End mission ``m``. ``k_end``: the step the deciding status answered (lockstep); the
        metrics cover the steps up to it, however far the clock has run since."""
        sim, dt = self.sim, self.params.dt
        self._event(r, f"mission {status} {reason}".strip(), "INFO" if status == "reached" else "WARN")
        m.end = (status, reason)
        first = m.paths[0] if m.paths else None
        if k_end is None or not (m.k0 <= k_end <= sim.k):
            k_end = sim.k
        n = k_end - m.k0 + 1
        for name in TRACE_FIELDS:
            del getattr(m.trace, name)[n:]
        wall = self.clock() - m.wall0
        metrics = compute_metrics(
            m.trace,
            reached=status == "reached",
            status=status,
            reason=reason,
            collisions=sum(1 for c in sim.collisions if c.robot == r and m.k0 < c.k <= k_end),
            time_to_goal=(k_end - m.k0) * dt if status == "reached" else None,
            sim_time=(k_end - m.k0) * dt,
            goal_error=math.hypot(m.trace.x[-1] - m.goal.x, m.trace.y[-1] - m.goal.y),
            path_length=float(first.length) if first else float("nan"),
            turning_points=int(first.turning_points) if first else 0,
            planning_time_ms=float(first.planning_time_ms) if first else 0.0,
            replan_time_ms=float(sum(p.planning_time_ms for p in m.paths[1:])),
            replans=max(len(m.paths) - 1, 0),
            wall_time_s=wall,
            planner=first.algorithm if first else "",
            seed=self.seed,
            obstacles=len(self.obstacles),
            goal_reachable=m.reachable,
        )
        if m.cycle is not None:  # the DWA's own cycle time, from its last status
            metrics = msgspec.structs.replace(
                metrics, dwa_cycle_median_ms=m.cycle[0], dwa_cycle_p95_ms=m.cycle[1]
            )
        lat = np.asarray(m.latency_ms, dtype=float)
        steps = max(sim.k - m.k0, 1)
        extra = {
            "cmd_latency_median_ms": float(np.median(lat)) if len(lat) else float("nan"),
            "cmd_latency_p99_ms": float(np.percentile(lat, 99)) if len(lat) else float("nan"),
            "sim_speed": (sim.k - m.k0) * dt / wall if wall > 0 else float("nan"),
            "realtime": float(bool(self.realtime)),
            "k_end": float(k_end),
            "k_start": float(m.k0),
            "missed_commands": float(m.missed),
            **{
                f"sim_{name}_ms": 1e3 * m.work[i] / steps
                for i, name in enumerate(("step", "publish", "record", "wake"))
            },
        }
        summary = MissionSummary(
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
        res = MissionResult(r, metrics, m.trace, summary)
        # a task stream's missions keep only their metrics: an hour of ten robots' traces is large
        self.results.append(res if self.tasks is None else MissionResult(r, metrics, Trace(), summary))
        self.on_result(res)
        self.publish_summary(summary)
        self.log(
            f"{r}: mission {status}{f' ({reason})' if reason else ''} after {(k_end - m.k0) * dt:.1f} s "
            f"simulated ({wall:.2f} s wall, {extra['sim_speed']:.0f}x real time), "
            f"{metrics.collisions} collisions"
        )
        self.done += 1
        if self.tasks is not None and not is_move_mission(m.goal.mission_id):
            self._task_ended(r, m, status, k_end, metrics)

    # -- the task stream ----------------------------------------------------------------------
    def close_step(self) -> bool:
        """Every answer to step ``k`` is in: start the missions the traffic layer's "move"
        directives of step ``k - 1`` ask of idle robots, end missions at their time limit (or all
        of them at the run's duration), give due robots their next goals. True when a mission
        ended or started (the transport then looks again: a new mission waits for its first plan).

        Lockstep: the transport holds the traffic layer's state of step ``k - 1`` by now (every
        controller drove step ``k`` under it), so a move starts at the same step in process and
        through Zenoh."""
        moved = self._traffic_moves()
        if self.tasks is None or self.over:
            return moved
        sim, dt = self.sim, self.params.dt
        if self._run0 is None:
            self._run0 = (sim.k, self.clock())
            if sim.k == 0:  # one step at rest first: every controller then knows where every robot
                self.advance({})  # stands (their states of an earlier step), and senses none as an obstacle
        if self.duration is not None and sim.k * dt >= self.duration - 1e-9:
            self.over = True
            for r in self.active():
                self._finish(r, self.missions[r], "ended", "duration")
            self._due.clear()
            self._run1 = (sim.k, self.clock())
            self.log(f"task stream: duration {self.duration:g} s reached")
            return True
        changed = False
        for r in self.active():
            m = self.missions[r]
            if (sim.k - m.k0) * dt >= self.max_time - 1e-9:
                self._finish(r, m, "timeout", f"no arrival within {self.max_time:g} s")
                changed = True
        due = sorted(set(self._due), key=self.ids.index)
        self._due = []
        for r in due:
            self._next_task(r)
            changed = True
        if not self.active():
            self.over = True  # nobody can work any more
            self._run1 = (sim.k, self.clock())
            self.log("task stream: no robot has a goal it can drive to; the run ends")
            return True
        return changed or moved

    def _traffic_moves(self) -> bool:
        """Start a mission for each new "move" directive of the states up to step ``k - 1``, to a
        robot with no mission (or on an earlier move): to ``yield_via[0]``. True when one started."""
        k = self.sim.k
        now = [m for m in self._traffic_in if m.step <= k - 1]  # real time (step -1): all of them
        if not now:
            return False
        self._traffic_in = [m for m in self._traffic_in if m.step > k - 1]
        started = False
        for msg in sorted(now, key=lambda m: m.step):
            for g in msg.grants:
                r = g.robot_id
                if g.yield_kind != "move" or not g.yield_via or r not in self.ids:
                    continue
                if g.yield_seq <= self._move_seen.get(r, 0):
                    continue
                self._move_seen[r] = g.yield_seq
                m = self.missions.get(r)
                if m is not None and m.end is None:
                    if not is_move_mission(m.goal.mission_id):
                        continue  # it has a mission of its own since: the directive is stale
                    self._finish(r, m, "ended", "moved on by the traffic layer")
                x, y = g.yield_via[0]
                mid = move_mission_id(g.yield_seq)
                stamp = k * self.dt_ns if not self.realtime else time.time_ns()
                goal = Goal(stamp_ns=stamp, robot_id=r, x=float(x), y=float(y), mission_id=mid)
                self._issued.add((r, mid))
                why = f"out of {g.yield_to}'s way" if g.yield_to else "back"
                self._start_mission(r, goal, f"moved {why} by the traffic layer")
                self.publish_goal(goal)
                started = True
        return started

    def _next_task(self, r: str) -> None:
        """Give ``r`` its next task goal: publish it (planner, DWA) and start its mission now."""
        assert self.tasks is not None
        g = self.tasks.next_goal(r)
        if g.kind == PICK:
            self._task_k0[r] = self.sim.k
        mid = f"{g.task_id}-{g.kind}"
        self._issued.add((r, mid))
        self._task_goal[r] = g
        stamp = self.sim.k * self.dt_ns if not self.realtime else time.time_ns()
        goal = Goal(stamp_ns=stamp, robot_id=r, x=g.x, y=g.y, mission_id=mid)
        self._start_mission(r, goal, f"{g.kind} of task {g.task_id}")
        if self.rec is not None:
            self.rec.log_task(self.sim.k, self.sim.t, r, (g.x, g.y), g.kind)
        self.publish_goal(goal)

    def _task_ended(self, r: str, m: _Mission, status: str, k_end: int, metrics: Metrics) -> None:
        """Count the task goal that ended and make the robot due for its next one."""
        assert self.tasks is not None
        tally = self._tally[r]
        if math.isfinite(metrics.driven_length):
            tally.driven += float(metrics.driven_length)
        g = self._task_goal.pop(r, None)
        reached = status == "reached"
        if g is not None:
            self.tasks.end_goal(r, reached)
            if reached:
                tally.goals += 1
                if g.kind == DROP:
                    tally.tasks += 1
                    tally.task_times.append((k_end - self._task_k0.get(r, m.k0)) * self.params.dt)
            elif status != "ended":
                tally.failed += 1
        self._instant[r] = self._instant[r] + 1 if not reached and k_end == m.k0 else 0
        if self._instant[r] >= _INSTANT_FAILURES:
            self._parked.add(r)
            self.log(f"{r}: {_INSTANT_FAILURES} goals failed at once in a row: no more goals for it")
        if not self.over and r not in self._parked:
            self._due.append(r)

    def fleet_report(self) -> dict[str, Any]:
        """The run's task counts: per robot and in total (throughput per simulated hour)."""
        dt = self.params.dt
        k0, w0 = self._run0 if self._run0 is not None else (self.sim.k, self.clock())
        k1, w1 = self._run1 if self._run1 is not None else (self.sim.k, self.clock())
        sim_s, wall = (k1 - k0) * dt, w1 - w0
        hours = sim_s / 3600.0
        per: dict[str, dict[str, Any]] = {}
        for r in self.ids:
            t = self._tally[r]
            per[r] = {
                "tasks": t.tasks,
                "failed": t.failed,
                "goals_reached": t.goals,
                "throughput_per_h": t.tasks / hours if hours > 0 else 0.0,
                "mean_task_s": float(np.mean(t.task_times)) if t.task_times else None,
                "collisions": sum(1 for c in self.sim.collisions if c.robot == r),
                "driven_m": round(t.driven, 3),
                "stopped": r in self._parked,
            }
        times = [x for r in self.ids for x in self._tally[r].task_times]
        tasks = sum(p["tasks"] for p in per.values())
        return {
            "robots": len(self.ids),
            "seed": self.tasks.seed if self.tasks is not None else self.seed,
            "duration_s": self.duration,
            "sim_time_s": sim_s,
            "wall_s": wall,
            "realtime_factor": sim_s / wall if wall > 0 else None,
            "tasks": tasks,
            "failed": sum(p["failed"] for p in per.values()),
            "throughput_per_h": tasks / hours if hours > 0 else 0.0,
            "mean_task_s": float(np.mean(times)) if times else None,
            "collisions": len(self.sim.collisions),
            "per_robot": per,
        }


def log_world(rec: Any, grid: Any, obstacles: Sequence[Obstacle]) -> None:
    """The static map and the true obstacles, into a recording."""
    rec.log_map(grid.blocked, grid.resolution, grid.origin_x, grid.origin_y)
    cells = [o for o in obstacles if isinstance(o, CellObstacle)]
    discs = [o for o in obstacles if not isinstance(o, (CellObstacle, *MOVING))]  # movers: per step
    res = grid.resolution
    if cells:
        rec.log_obstacles(
            np.array([[grid.origin_x + o.i * res, grid.origin_y + o.j * res] for o in cells]),
            np.array([[o.size * res, o.size * res] for o in cells]),
        )
    if discs:
        rec.log_obstacle_discs(np.array([[o.x, o.y] for o in discs]), np.array([o.r for o in discs]))
