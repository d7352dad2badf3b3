"""``agv-nav dwa``: the local DWA service of one robot (a thin Zenoh node over ``DWAController``).

Inputs: ``agv/<robot>/odom`` and ``scan`` (latest only), ``plan`` (latched: a restarted DWA
picks up the current path), the map (latched; the controller's static distance field),
``goal`` (a new mission is starting) and the planner's ``status`` (``failed`` stops us).
Outputs: ``cmd_vel`` (one ``Twist`` per odometry sample, echoing its ``step`` and
``stamp_ns``: the lockstep clock), ``status``, throttled ``dwa/debug``, and, when the
controller asks for a replan, the sensed obstacle cells on ``agv/map/updates`` followed by a
``PlanRequest`` (``replan=True``, with the same cells) to ``agv/planner/plan``. A request that
finds no planner waits for the planner's liveliness token and is sent again.

Zero velocity whenever there is no valid command (no map, no path, blocked, failed). While
a plan is awaited (a goal or replan is pending) the answer to the odometry is held back for
at most ``--plan-wait`` seconds, so that in lockstep the AGV does not run on without it.
The node holds no algorithm: ``DWAController.step`` decides every command.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from messages.debug import DWADebug
from messages.map import MapUpdate, OccupancyGrid
from messages.motion import Odometry, Scan, Twist
from messages.navigation import NAV_STATES, Goal, NavStatus, Path, PlanReply, PlanRequest
from messages.perception import MAX_TRACKS, Tracks
from messages.perception import Track as WireTrack
from messages.traffic import Grant, TrafficState
from services.core.junctions import traffic_cells
from services.core.lanes import ROUTE_MARGIN, RouteTrack, cell_ids, footprint_cells
from services.core.limits import ROBOT_RADIUS
from services.local_dwa.replan_guard import LOOP_REASON, ReplanGuard

log = logging.getLogger("agv_nav.dwa")

# [s] Python's GIL switch interval (default 5 ms). A Zenoh callback thread waiting for the GIL
# while the main or control thread computes waits up to this long (STACK_NOTES 1.4): in the
# lockstep loop that is latency on every step.
_SWITCH_INTERVAL = 0.0005
# [s] wall clock: how long a replan is asked again while the planner answers that it has no map
# (a planner restarted mid-run gets the simulator's latched map a moment after its token)
_PLANNER_MAP_WAIT = 30.0
# [s] wall clock: lockstep waits this long for a step's scan before it drives on the last one
# (a dead or wedged simulator; a loaded machine delays a sample by milliseconds, not seconds)
_LOCKSTEP_SCAN_WAIT = 10.0
# [s] wall clock: lockstep waits this long for the traffic layer's state of the step before
_LOCKSTEP_TRAFFIC_WAIT = 5.0
# [m] a sensed point this close to an announced robot's footprint is that robot: one step of
# its motion (1 m/s x 0.1 s) plus the sensor's half-cell tolerance
_PEER_MATCH = 0.15
# [m] a replan keeps out of the cells of robots with the right of way within this distance
_YIELD_RANGE = 3.0
# a robot whose odometry stood still (|v|, |w| below _STILL_SPEED) for _STANDING [s] is in
# everyone's way, right of way or not: a parked, failed or dead robot is planned around
_STILL_SPEED = 0.01
_STANDING = 2.0
# [m] a stop line further ahead than this does not limit the speed yet (braking from v_max
# takes 2.5 m at the profile's deceleration of 0.15 m/s^2: 3.3 m)
_TRAFFIC_REACH = 6.0

__all__ = ["DWACore", "scan_points", "drop_near", "nav_state", "add_arguments", "main"]

# DWAOutput.state -> NavStatus.state (the wire has no "blocked": it is recovering, reason blocked)
_STATES = {s: s for s in NAV_STATES} | {"blocked": "recovering"}


# NavStatus carries the DWA's own cycle time where the message has the fields
_CYCLE_FIELDS = {"cycle_ms_median", "cycle_ms_p95"} <= set(NavStatus.__struct_fields__)


def nav_state(state: str) -> str:
    """The NavStatus state of a controller state."""
    return _STATES.get(state, "recovering")


# planner codes a moving world can undo: what closed the way, or stood where the AGV must be, may go
_TRANSIENT = ("no_path", "start_occupied", "goal_occupied")


def drop_near(points: np.ndarray, movers: np.ndarray, margin: float) -> np.ndarray:
    """``points`` (K, 2) without those within ``r + margin`` of a mover's centre (rows x, y, vx, vy, r)."""
    if len(points) == 0 or len(movers) == 0:
        return points
    d = np.hypot(points[:, None, 0] - movers[None, :, 0], points[:, None, 1] - movers[None, :, 1])
    return points[~(d <= movers[None, :, 4] + margin).any(axis=1)]


def scan_beams(scan: Scan) -> Any:
    """The beams of ``scan`` (world angles, ranges, hit flags) for clearing (``clearing.Beams``)."""
    from services.local_dwa.clearing import Beams

    r = np.minimum(np.asarray(scan.ranges, dtype=float), scan.range_max)
    a = scan.theta + scan.angle_min + scan.angle_increment * np.arange(len(r))
    hit = (r < scan.range_max) & (r >= scan.range_min) & np.isfinite(r)
    return Beams(scan.x, scan.y, a, r, hit, float(scan.range_max))


def scan_points(scan: Scan) -> np.ndarray:
    """``(K, 2)`` world points [m] of the rays of ``scan`` that hit something (range < range_max)."""
    r = np.asarray(scan.ranges, dtype=float)
    if len(r) == 0:
        return np.zeros((0, 2))
    a = scan.theta + scan.angle_min + scan.angle_increment * np.arange(len(r))
    hit = (r < scan.range_max) & (r >= scan.range_min) & np.isfinite(r)
    return np.column_stack([scan.x + r[hit] * np.cos(a[hit]), scan.y + r[hit] * np.sin(a[hit])])


@dataclass
class DWACore:
    """The DWA service's logic, free of transport (unit-testable with plain callables).

    Every public method takes the core's lock: Zenoh callbacks and the control loop call
    them from different threads.
    """

    robot: str
    publish_cmd: Callable[[Twist], None]
    publish_status: Callable[[NavStatus], None]
    publish_debug: Callable[[DWADebug], None]
    publish_update: Callable[[MapUpdate], None]
    request_plan: Callable[[PlanRequest], None]  # asynchronous; the answer comes to on_reply
    # lockstep: ask and wait for the answer, so that a replan made during step k is part of step
    # k (docs/services.md); it returns None when there is no planner to wait for: the request then
    # stays in flight and its answer comes to on_reply. None: lockstep replans use request_plan
    ask_plan: Callable[[PlanRequest], PlanReply | None] | None = None
    robot_radius: float = ROBOT_RADIUS  # [m] the AGV footprint (simulator default)
    params: Any = None  # DWAParams (None: the paper's defaults)
    debug_every: int = 5  # publish dwa/debug every N control cycles (0 = never)
    # is anyone listening to dwa/debug? (Zenoh's matching status; None: always build it). The
    # message only reports the cycle, so leaving it out changes no command
    debug_wanted: Callable[[], bool] | None = None
    status_every: int = 10  # re-publish an unchanged status every N cycles
    plan_wait: float = 0.5  # [s] wall clock: longest hold of a command while a plan is awaited
    rejected: Callable[[], dict[str, int]] = dict
    reject_error: Callable[[Any], None] = lambda err: None  # Rejections.reject_error
    clock: Callable[[], float] = time.monotonic
    ctrl: Any = None
    map_msg: OccupancyGrid | None = None  # the static map the controller was built on
    path: Path | None = None
    goal: Goal | None = None
    awaiting_since: float | None = None  # a plan is awaited since (clock)
    replan_inflight: bool = False
    cycles: int = 0
    cycle_ms: list[float] = field(default_factory=list)
    _last: tuple = ("", "", -2)
    _lock: threading.RLock = field(default_factory=threading.RLock)
    plan_arrived: threading.Event = field(default_factory=threading.Event)
    # sensed cells (i, j) not yet handed to the planner: the controller reports each cell once,
    # in the cycle it first sees it; all of them go with the next replan
    pending_cells: list[np.ndarray] = field(default_factory=list)
    pending_freed: list[np.ndarray] = field(default_factory=list)  # cells seen free again, likewise
    publish_tracks: Callable[[Tracks], None] = lambda msg: None
    _tracks_sent: bool = False
    guard: ReplanGuard = field(default_factory=ReplanGuard)
    _answered: tuple | None = None  # lockstep: (step, plan_seq, Twist) of the last cycle run
    no_path_tries: int = 0  # replans in a row that found no way (see on_reply)
    reported: set = field(default_factory=set)  # cells (i, j) handed on as blocked and not freed since
    _told: bool = False  # the replan in flight carries sensed cells (see ReplanGuard.observe)
    peers: dict[str, list[Odometry]] = field(default_factory=dict)  # other robots' recent odometry
    # other robots standing still: id -> stamp_ns [ns] since when (their odometry's own clock)
    standing: dict[str, int] = field(default_factory=dict)
    # the standing robots (id, cell) the current plan already goes around
    _avoided: set = field(default_factory=set)
    # the traffic layer's states by step (lockstep: step k drives under the state of step k - 1)
    traffic: dict[int, TrafficState] = field(default_factory=dict)
    _controlled: Any = None  # (grid, mask of the controlled cells) of the static map
    _yield_seen: int = 0  # the newest directive to give way acted on
    traffic_arrived: threading.Event = field(default_factory=threading.Event)
    _bay: tuple | None = None  # ((x, y), robot): the bay we were sent to, and for whom
    _track: tuple | None = None  # (plan key, RouteTrack): the plan's cells and our progress
    _mark: Any = None  # scratch mask of the map's cells for the traffic stop, all False between uses
    # the cells the traffic layer's detours of this mission keep us out of: every later replan
    # of the mission keeps out of them too (else a replan for another reason drives back there)
    _detour_avoid: set = field(default_factory=set)

    # -- inputs -------------------------------------------------------------------------------
    def on_map(self, msg: OccupancyGrid) -> None:
        from services.local_dwa import DWAController, DWAParams

        with self._lock:
            if msg.same_map(self.map_msg):  # (set only once the controller is built on it)
                log.info("%s: the same map again (latched history and live, or republished)", self.robot)
                return  # nothing new: rebuilding would reset the path's progress mid-mission
            grid = msg.to_grid()
            self.map_msg = msg
            if self.ctrl is not None:
                self.ctrl.update_map(grid)
            else:
                self.ctrl = DWAController(grid, self.params or DWAParams(), robot_radius=self.robot_radius)
            log.info("%s: map %d x %d, controller ready", self.robot, msg.width, msg.height)
            if self.path is not None:
                self.ctrl.set_path(self.path.waypoints_array())

    def on_plan(self, path: Path) -> None:
        with self._lock:
            if self.path is not None and (path.stamp_ns, path.seq) == (self.path.stamp_ns, self.path.seq):
                return  # the same plan twice (latched history, or reply + publication)
            replaced, self.path = self.path, path
            self.awaiting_since = None
            self.replan_inflight = False
            wp = path.waypoints_array()
            if replaced is None or replaced.mission_id != path.mission_id:
                self.guard.reset(wp, path.length)
                self._start_mission()  # the first plan of a mission (its goal may still be on its way)
                verdict = "ok"
            else:
                verdict = self.guard.observe(wp, path.length, self._told)
            self._told = False
            if self.ctrl is not None:
                self.ctrl.set_path(wp)
                if verdict == "recover":
                    log.warning("%s: replan loop (%d repeats): recovery", self.robot, self.guard.repeats)
                    self.ctrl.start_recovery()
                elif verdict == "fail":
                    log.warning("%s: replan loop (%d repeats): giving up", self.robot, self.guard.repeats)
                    self.ctrl.fail(LOOP_REASON)
            log.info(
                "%s: plan #%d, %d waypoints, %.2f m", self.robot, path.seq, len(path.waypoints), path.length
            )
            self.plan_arrived.set()

    def _start_mission(self) -> None:
        """What a new mission starts without (the lock is held). Its goal and its first plan
        both call it, in either order; the second call clears what cycles ran between the two
        (in real time, on the last path)."""
        self.cycle_ms.clear()  # cycle times are reported per mission
        self._avoided.clear()  # a new mission plans around whoever stands in its way anew
        self._bay = None
        self._detour_avoid.clear()

    def on_goal(self, goal: Goal) -> None:
        """A new mission starts: await its plan. Goals off the map or inside an obstacle are
        rejected (counted, dropped): the planner refuses them too, the mission goes on."""
        from messages.codec import MessageError
        from services.common.boundary import check_point

        with self._lock:
            if self.ctrl is not None:
                try:
                    check_point(goal.x, goal.y, self.ctrl.grid)
                except MessageError as err:
                    self.reject_error(err)
                    return
            self.goal = goal
            if goal.mission_id and self.path is not None and self.path.mission_id == goal.mission_id:
                # its plan came first (another key, another callback thread) and started the
                # mission already: resetting now would forget what its first cycles did, at a
                # moment that depends on the machine's load
                return
            self.guard.reset()
            self._start_mission()
            self.awaiting_since = self.clock()
            self.plan_arrived.clear()

    def on_peer_odom(self, odom: Odometry) -> None:
        """Another robot's announced state: a predicted moving disc, never a map obstacle."""
        if odom.robot_id != self.robot:
            with self._lock:
                hist = self.peers.setdefault(odom.robot_id, [])
                hist.append(odom)
                if len(hist) > 4:
                    del hist[0]

    def on_traffic(self, msg: TrafficState) -> None:
        """The traffic layer's reservations and directives of one step."""
        with self._lock:
            if self.traffic and 0 <= msg.step < min(self.traffic) - 50:
                self.traffic.clear()  # the simulator's clock went back: a new run
            self.traffic[msg.step] = msg
            if len(self.traffic) > 8:
                del self.traffic[min(self.traffic)]
        self.traffic_arrived.set()

    def traffic_behind(self, odom: Odometry) -> bool:
        """Lockstep: must the cycle of ``odom`` wait for the traffic layer's state of the step before?
        (Only once the layer has been heard from: without one, robots drive on their own.)"""
        with self._lock:
            if odom.step < 1 or not self.traffic:
                return False
            return max(self.traffic) < odom.step - 1

    def _grant(self, odom: Odometry) -> Grant | None:
        """This robot's grant for the cycle of ``odom`` (lockstep: of the latest earlier step)."""
        if not self.traffic:
            return None
        steps = [k for k in self.traffic if k < odom.step] if odom.step >= 0 else list(self.traffic)
        return self.traffic[max(steps)].grant(self.robot) if steps else None

    def _traffic_stop(self, odom: Odometry, grant: Grant | None) -> float | None:
        """Path length [m] ahead to the first controlled cell this robot was not granted, along
        the plan as the traffic layer tracks it (``services.core.lanes.RouteTrack``)."""
        if grant is None or self.path is None or self.ctrl is None or len(self.path.waypoints) < 2:
            return None
        g = self.ctrl.grid
        if self._controlled is None or self._controlled[0] is not g:
            self._controlled = (g, traffic_cells(g, self.robot_radius)[1])
        controlled = self._controlled[1]
        key = (id(g), self.path.stamp_ns, self.path.seq)
        if self._track is None or self._track[0] != key:
            route = RouteTrack(g, self.path.waypoints_array(), self.robot_radius + ROUTE_MARGIN, controlled)
            self._track = (key, route)
        tr = self._track[1]
        s = tr.progress(odom.x, odom.y)
        idx = tr.ahead()
        idx = idx[tr.cells.s_in[idx] <= s + _TRAFFIC_REACH]  # a stop beyond is no stop yet
        ids = tr.ids[idx]
        here = cell_ids(footprint_cells(g, odom.x, odom.y, self.robot_radius), g.width)
        granted = cell_ids(g.cells_inside(np.asarray(grant.cells, dtype=np.int64)), g.width)
        # the cells this robot may enter, marked on a grid-sized scratch mask (cleared again)
        mark = self._mark
        if mark is None or len(mark) != g.width * g.height:
            mark = self._mark = np.zeros(g.width * g.height, dtype=bool)
        mark[granted] = True
        mark[here] = True
        ok = ~controlled.ravel()[ids] | mark[ids] | tr.behind()[idx]
        mark[granted] = False
        mark[here] = False
        bad = np.flatnonzero(~ok)
        return max(float(tr.cells.s_in[idx[bad[0]]]) - s, 0.0) if len(bad) else None

    def _peer_movers(self, odom: Odometry) -> np.ndarray:
        """``(N, 5)`` x, y, vx, vy, r of the other robots (their announced radius, else ours).

        Lockstep: each robot's state of the step before ``odom.step``, moved on by one step at
        its velocity. The simulator publishes the robots of a step one after the other, so
        which of them are here when a cycle starts depends on timing; the previous step's are
        always here (in process too), which keeps a fleet run a pure function of its scenario.
        """
        rows = []
        dt = self.ctrl.p.dt  # called within a control cycle: the controller exists
        for hist in self.peers.values():
            p = self._peer_state(hist, odom)
            if p is None:
                continue
            lead = (odom.step - p.step) * dt if odom.step >= 0 else 0.0
            vx, vy = p.v * math.cos(p.theta), p.v * math.sin(p.theta)
            rows.append([p.x + vx * lead, p.y + vy * lead, vx, vy, p.radius or self.robot_radius])
        return np.array(rows, dtype=float).reshape(-1, 5)

    def on_planner_status(self, st: NavStatus) -> None:
        """The planner's ``failed`` (no path, goal occupied, ...) ends the mission: stop."""
        if st.source != "planner" or st.state != "failed":
            return
        with self._lock:
            self._fail(st.reason or "no_path")

    def on_reply(self, reply: PlanReply | None) -> None:
        """Answer of a replan request (None: given up).

        No way while sensed obstacles block it (a walker in an aisle moves on): the controller
        stands and asks again (``no_path_wait``, up to ``no_path_retries`` times) before the
        mission fails with the planner's code.
        """
        with self._lock:
            self.replan_inflight = False
            if reply is None:
                return
            if reply.ok and reply.path is not None:
                self.no_path_tries = 0
                self.on_plan(reply.path)
            elif not reply.ok:
                code = reply.code or "no_path"
                p = self.ctrl.p
                if code in _TRANSIENT and self._may_retry():
                    self.no_path_tries += 1
                    self.awaiting_since = None
                    self.ctrl.hold(p.no_path_wait, f"{code}: waiting for the way to clear "
                                   f"({self.no_path_tries}/{p.no_path_retries})")
                    return
                self._fail(code)

    def _may_retry(self) -> bool:
        """Would a failed answer to the next replan be waited out (``on_reply``)?"""
        p = self.ctrl.p if self.ctrl is not None else None
        return p is not None and self.no_path_tries < p.no_path_retries and self.sensed_anything()

    def sensed_anything(self) -> bool:
        """Does the controller hold sensed obstacles (what may clear)?"""
        return self.ctrl is not None and (len(self.ctrl.memory) > 0 or len(self.ctrl.obstacles.points) > 0)

    def _fail(self, reason: str) -> None:
        self.awaiting_since = None
        self.replan_inflight = False
        if self.ctrl is not None:
            self.ctrl.fail(reason)
        self.plan_arrived.set()

    # -- the control cycle ----------------------------------------------------------------------
    def holding(self, odom: Odometry | None = None) -> bool:
        """Must the answer to ``odom`` wait for a plan?

        Lockstep (``odom.step >= 0``): while the step runs under a plan (``odom.plan_seq``)
        this core does not hold yet; it is on its way (the simulator saw it). Real time: while
        a plan is awaited and the hold of ``plan_wait`` has not run out.
        """
        with self._lock:
            if odom is not None and odom.step >= 0:
                behind = odom.plan_seq > (self.path.seq if self.path is not None else 0)
                return behind or (odom.plan_seq > 0 and self.ctrl is None)  # the map is on its way too
            return self.awaiting_since is not None and self.clock() - self.awaiting_since < self.plan_wait

    def step(self, odom: Odometry, scan: Scan | None) -> Twist:
        """One control cycle on one odometry sample: publish status (and debug), any replan,
        then the command.

        In lockstep a replan is asked and awaited (``ask_plan``) before the command goes out,
        so the new plan is in force from step ``k + 1`` on whatever the machine's load; the
        command itself is the one this cycle chose (the planner answers for the next cycle).
        """
        from services.local_dwa import RobotState

        with self._lock:
            lockstep = odom.step >= 0
            if lockstep and self._answered is not None and self._answered[:2] == (odom.step, odom.plan_seq):
                twist = self._answered[2]  # the same step again: the same answer, no second cycle
                self.publish_cmd(twist)
                return twist
            self.cycles += 1
            out = None
            # no plan yet, or (lockstep) no mission at the simulator: idle, and the controller's
            # own clock does not run, so that a mission replays exactly in lockstep
            between = lockstep and odom.plan_seq == 0 and self.path is not None
            grant = self._grant(odom)  # the traffic layer's word for this cycle (None: no layer)
            if self.ctrl is not None and self.path is not None and not between:
                obstacles = scan_points(scan) if scan is not None else np.zeros((0, 2))
                beams = scan_beams(scan) if scan is not None else None
                movers = self._peer_movers(odom)
                if odom.step >= 0 and odom.fleet > 1 and len(movers) < odom.fleet - 1:
                    # lockstep, and the other robots not yet announced (their first step is this
                    # one): what the scan sees could be them; sense from the next step on
                    obstacles, beams = np.zeros((0, 2)), None
                if len(movers):  # a robot seen by the sensor is the announced robot, not a wall
                    obstacles = drop_near(obstacles, movers, _PEER_MATCH)
                self.ctrl.traffic_stop = self._traffic_stop(odom, grant)
                waits = grant.waiting_for if grant is not None else ""
                self.ctrl.traffic_reason = f"waiting for {waits}" if waits else ""
                debug_cycle = self._debug_cycle()
                self.ctrl.debug = debug_cycle  # rollouts are only kept on the cycles we publish
                t0 = time.perf_counter()
                out = self.ctrl.step(
                    RobotState(odom.x, odom.y, odom.theta, odom.v, odom.w), obstacles,
                    movers if len(movers) else None, beams,
                )  # fmt: skip
                self.cycle_ms.append((time.perf_counter() - t0) * 1e3)
                if len(self.cycle_ms) > 10_000:
                    del self.cycle_ms[:5_000]
                self._keep_cells(out.obstacle_cells)
                self._keep_cells(out.freed_cells, self.pending_freed)
                if beams is not None and self.reported:
                    self._seen_free(beams)
                self._send_tracks(odom, out.tracks)
            if out is not None and self._bay is not None and out.state == "reached":
                # in the bay the traffic layer sent us to: standing by, the mission goes on
                why = f"waiting in a bay for {self._bay[1] or 'traffic'}"
                out = out._replace(state="following", reason=why)
            v, w = (float(out.v), float(out.w)) if out is not None else (0.0, 0.0)
            if not (math.isfinite(v) and math.isfinite(w)):
                v, w = 0.0, 0.0
            if not between:  # between missions the last status (reached, failed) stands
                self._publish_status(odom, out)
            if out is not None and self.ctrl.debug:
                self._debug(odom, out, v, w, nav_state(out.state))
            req = None
            if out is not None and getattr(out, "replan", False) and not self.replan_inflight:
                req = self._replan(odom)
            # (updates who stands) the traffic layer, where it runs, judges standing robots itself
            in_the_way = out is not None and grant is None and self._standing_in_the_way(odom)
            if req is None and in_the_way and not self.replan_inflight:
                req = self._replan(odom)  # plan around a robot that stands (or died) on the path
            if out is not None and grant is not None and req is None and not self.replan_inflight:
                req = self._give_way(odom, grant, out)
        if req is not None:
            if odom.step >= 0 and self.ask_plan is not None:
                reply = self.ask_plan(req)  # outside the lock: the answer takes it
                if reply is not None:  # None: no planner to wait for; the answer comes later
                    self.on_reply(reply)
            else:
                self.request_plan(req)
        with self._lock:
            twist = Twist(
                stamp_ns=odom.stamp_ns,
                robot_id=self.robot,
                v=v,
                w=w,
                step=odom.step,
                # the plan this answer leaves in force; none for an idle answer between missions
                plan_seq=self.path.seq if self.path is not None and not between else 0,
            )
            if lockstep:
                self._answered = (odom.step, odom.plan_seq, twist)
        self.publish_cmd(twist)
        return twist

    def _keep_cells(self, cells: Any, into: list | None = None) -> None:
        """Keep this cycle's newly sensed (or freed) cells on the map for the next replan."""
        c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        if len(c) and self.ctrl is not None:
            g = self.ctrl.grid
            c = g.cells_inside(c)
            if len(c):  # the map edge is a wall the planner knows already
                (self.pending_cells if into is None else into).append(c)

    def _seen_free(self, beams: Any) -> None:
        """Cells the planner holds as blocked (from us) that the beams now see through: freed.

        The controller's memory forgets what it has not seen for a while, so only this set of
        what was handed on tells what the planner still believes; a beam passing through a
        cell's centre by more than half a cell proves it empty (free-space ray tracing)."""
        from services.local_dwa.clearing import cleared_by_scan

        g = self.ctrl.grid
        cells = np.array(sorted(self.reported), dtype=np.int64).reshape(-1, 2)
        held = {tuple(c) for c in self.ctrl.memory.cells.tolist()}
        free = cells[cleared_by_scan(g.cells_to_world(cells.astype(float)), beams, 0.75 * g.resolution)]
        pend = {tuple(c) for a in self.pending_freed for c in a.tolist()}
        free = [c for c in map(tuple, free.tolist()) if c not in held and c not in pend]
        if free:
            self.pending_freed.append(np.array(free, dtype=np.int64))

    def _send_tracks(self, odom: Odometry, tracks: tuple) -> None:
        """The cycle's confirmed tracks on ``agv/<robot>/tracks`` (an empty list once, when they go)."""
        if not tracks and not self._tracks_sent:
            return
        self._tracks_sent = bool(tracks)
        self.publish_tracks(
            Tracks(
                stamp_ns=odom.stamp_ns,
                robot_id=self.robot,
                step=odom.step,
                tracks=[
                    WireTrack(id=int(k.id), x=float(k.x), y=float(k.y), vx=float(k.vx), vy=float(k.vy),
                              radius=float(k.radius), static=bool(k.static), confidence=float(k.confidence))
                    for k in tracks[:MAX_TRACKS]
                ],
            )
        )  # fmt: skip

    def _publish_status(self, odom: Odometry, out: Any) -> None:
        if out is None:
            state, reason, sub = ("idle", "no_map" if self.ctrl is None else "", -1)
        else:
            state, reason, sub = nav_state(out.state), str(out.reason or ""), int(out.subtarget_index)
            if out.state == "blocked" and not reason:
                reason = "blocked"
        if self.awaiting_since is not None and state in ("idle", "reached", "failed"):
            state = "planning"
        key = (state, reason, sub)
        if key != self._last or self.cycles % self.status_every == 0:
            self._last = key
            extra = {}
            if _CYCLE_FIELDS and self.cycle_ms:  # our own cycle time over this mission [ms]
                c = np.asarray(self.cycle_ms[-2000:])
                extra = {
                    "cycle_ms_median": float(np.median(c)),
                    "cycle_ms_p95": float(np.percentile(c, 95)),
                }
            self.publish_status(
                NavStatus(
                    stamp_ns=odom.stamp_ns,
                    robot_id=self.robot,
                    state=state,
                    reason=reason[:256],
                    source="dwa",
                    step=odom.step,
                    plan_seq=self.path.seq if self.path else 0,
                    subtarget_index=sub,
                    rejected=self.rejected(),
                    mission_id=self._mission(),
                    **extra,
                )
            )

    def _mission(self) -> str:
        """The mission being driven: the goal's, or (after a restart) the latched plan's."""
        if self.goal is not None:
            return self.goal.mission_id
        return self.path.mission_id if self.path is not None else ""

    def _debug_cycle(self) -> bool:
        """Is this a cycle whose rollouts go out on dwa/debug?"""
        if not self.debug_every or self.cycles % self.debug_every:
            return False
        return self.debug_wanted is None or bool(self.debug_wanted())

    def _debug(self, odom: Odometry, out: Any, v: float, w: float, state: str) -> None:
        cand = getattr(out, "candidates", None)
        if cand is None:
            return
        try:
            msg = DWADebug.from_arrays(
                stamp_ns=odom.stamp_ns,
                robot_id=self.robot,
                candidates=cand,
                totals=out.candidate_scores if out.candidate_scores is not None else np.zeros(len(cand)),
                chosen=getattr(out, "chosen", None),
                v=v,
                w=w,
                step=odom.step,
                state=state,
                subtarget_index=int(getattr(out, "subtarget_index", -1)),
                scores={
                    k: float(x) for k, x in (getattr(out, "scores", None) or {}).items() if np.isfinite(x)
                },
            )
        except (ValueError, TypeError) as exc:  # a debug message must never stop control
            log.debug("dwa debug not sent: %s", exc)
            return
        self.publish_debug(msg)

    def _give_way(self, odom: Odometry, grant: Grant, out: Any) -> PlanRequest | None:
        """Act on the traffic layer's directive: a detour (replan keeping out of the cells it
        names), a bay (a plan to it; standing there until the layer lets us go, then a plan on to
        the goal). Lockstep: the request is answered before the step's command goes out."""
        if self._bay is not None and (not grant.yield_via or grant.yield_seq > self._yield_seen):
            self._bay = None  # the other robot has passed (or a new directive came): on to the goal
            if grant.yield_seq <= self._yield_seen:
                log.info("%s: leaving the bay", self.robot)
                return self._replan(odom)
        if grant.yield_seq <= self._yield_seen or out.state in ("reached", "failed"):
            return None
        if grant.yield_kind == "move":  # a mission of its own, given by whoever gives us missions
            self._yield_seen = grant.yield_seq
            return None
        if grant.yield_kind == "bay" and not grant.yield_via:
            self._yield_seen = grant.yield_seq  # a bay directive already over: nothing to do
            return None
        req = self._replan(odom, grant)
        if req is not None:
            self._yield_seen = grant.yield_seq
            self.guard.reset()  # a plan the traffic layer asked for is no replan loop
            if grant.yield_kind == "bay":
                self._bay = (tuple(grant.yield_via[0]), grant.yield_to)
        return req

    def _replan(self, odom: Odometry, directive: Grant | None = None) -> PlanRequest | None:
        """The replan request of this cycle, with every cell sensed since the last one (also
        published on ``agv/map/updates`` for the other robots' planners and the recording)."""
        cells = (
            np.unique(np.concatenate(self.pending_cells), axis=0)
            if self.pending_cells
            else np.zeros((0, 2), dtype=np.int64)
        )
        if self.goal is not None:
            goal = (self.goal.x, self.goal.y)
        elif self.path is not None and self.path.waypoints:
            goal = tuple(self.path.waypoints[-1])
        else:
            return None
        self.pending_cells.clear()
        freed_c = np.unique(np.concatenate(self.pending_freed), axis=0) if self.pending_freed else cells[:0]
        self.pending_freed.clear()
        if len(freed_c) and len(cells):  # blocked again since: the newer word counts
            again = (freed_c[:, None, :] == cells[None, :, :]).all(axis=2).any(axis=1)
            freed_c = freed_c[~again]
        blocked = [(int(i), int(j)) for i, j in cells]
        freed = [(int(i), int(j)) for i, j in freed_c if (int(i), int(j)) in self.reported]
        own = self.ctrl.grid.world_to_cell(odom.x, odom.y) if self.ctrl is not None else None
        if own is not None and self.ctrl.grid.in_bounds(*own) and not self.ctrl.grid.blocked[own[1], own[0]]:
            # the AGV stands there: whatever a passing walker left in that cell is gone
            blocked = [c for c in blocked if c != own]
            if own not in freed:
                freed.append(own)
        self.reported.update(blocked)
        self.reported.difference_update(freed)
        self._told = bool(blocked or freed)
        if blocked or freed:
            self.publish_update(
                MapUpdate(stamp_ns=odom.stamp_ns, blocked=blocked, freed=freed, source=f"dwa:{self.robot}",
                          robot_id=self.robot)
            )  # fmt: skip
        self.replan_inflight = True
        self.awaiting_since = self.clock()
        self.plan_arrived.clear()
        log.info(
            "%s: replan requested at (%.2f, %.2f), %d sensed cells", self.robot, odom.x, odom.y, len(blocked)
        )
        avoid = self._right_of_way(odom)
        if avoid:
            log.info("%s: replan around %d cells of robots with the right of way", self.robot, len(avoid))
        reason = "replan: blocked"
        told = {tuple(c) for c in directive.yield_avoid} if directive is not None else set()
        if directive is not None and directive.yield_kind == "detour":
            self._detour_avoid = told  # kept for the mission's later replans too
        if told or self._detour_avoid:
            avoid = sorted(set(avoid) | told | self._detour_avoid)
        if directive is not None:
            if directive.yield_kind == "bay" and directive.yield_via:
                goal = tuple(directive.yield_via[0])  # to the bay; the mission's goal comes after
            reason = f"traffic: {directive.yield_kind} for {directive.yield_to or 'a standing robot'}"
            log.info("%s: giving way (%s) to %s: %d cells avoided, to (%.2f, %.2f)", self.robot,
                     directive.yield_kind, directive.yield_to or "a standing robot", len(avoid),
                     *goal)  # fmt: skip
        return PlanRequest(
            robot_id=self.robot,
            start=(odom.x, odom.y),
            goal=goal,
            algorithm=self.path.algorithm if self.path else "",
            blocked=blocked,
            freed=freed,
            replan=True,
            retry=self._may_retry(),
            stamp_ns=odom.stamp_ns,
            reason=reason,
            mission_id=self._mission(),
            avoid=avoid,
        )

    @staticmethod
    def _peer_state(hist: list[Odometry], odom: Odometry) -> Odometry | None:
        """A peer's state for the cycle of ``odom``: lockstep, its latest of an earlier step."""
        past = [o for o in hist if 0 <= o.step < odom.step] if odom.step >= 0 else hist[-1:]
        return max(past, key=lambda o: o.step) if past else None

    def _stood(self, rid: str, p: Odometry) -> bool:
        """Has robot ``rid`` stood still for ``_STANDING`` s up to its state ``p``?"""
        since = self.standing.get(rid)
        return since is not None and p.stamp_ns - since >= _STANDING * 1e9 - 1

    def _standing_in_the_way(self, odom: Odometry) -> bool:
        """Update which robots stand still (for ``_STANDING`` s by their own odometry); True
        when one of them, not yet planned around, stands within reach of the path ahead."""
        if self.ctrl is None or self.ctrl.sub is None:
            return False
        g = self.ctrl.grid
        hit = False
        for rid, hist in self.peers.items():
            p = self._peer_state(hist, odom)
            if p is None:
                continue
            if abs(p.v) > _STILL_SPEED or abs(p.w) > _STILL_SPEED:
                self.standing.pop(rid, None)
                continue
            self.standing.setdefault(rid, p.stamp_ns)
            if not self._stood(rid, p) or (rid, g.world_to_cell(p.x, p.y)) in self._avoided:
                continue
            reach = (p.radius or self.robot_radius) + self.robot_radius + 0.2
            if self.ctrl.sub.distance_ahead(odom.x, odom.y, [[p.x, p.y]])[0] < reach:
                hit = True
                self._avoided.add((rid, g.world_to_cell(p.x, p.y)))  # one replan per place it stands
        return hit

    def _right_of_way(self, odom: Odometry) -> list[tuple[int, int]]:
        """The raw cells under the robots near this one that have the right of way: those whose
        id sorts before ours. A replan keeps out of them for that plan only (never on the map):
        of two robots that block each other, the one that gives way takes another route, the
        other keeps its own. Lockstep: their states of the step before, as ``_peer_movers``."""
        if self.ctrl is None:
            return []
        g = self.ctrl.grid
        res = g.resolution
        own = g.world_to_cell(odom.x, odom.y)
        out: set[tuple[int, int]] = set()
        goal = (self.goal.x, self.goal.y) if self.goal is not None else None
        for rid, hist in self.peers.items():
            p = self._peer_state(hist, odom)
            if p is None:
                continue
            if self._stood(rid, p):  # standing (or dead): in the way of anyone, wherever it is
                if goal is not None and math.hypot(p.x - goal[0], p.y - goal[1]) < 2 * self.robot_radius:
                    continue  # it stands at our goal: the planner's goal check says so, not an avoid
                self._avoided.add((rid, g.world_to_cell(p.x, p.y)))
            elif rid >= self.robot or math.hypot(p.x - odom.x, p.y - odom.y) > _YIELD_RANGE:
                continue
            r = p.radius or self.robot_radius
            # the cells whose square lies within the robot's radius of its centre (inside its box)
            i0, j0 = g.world_to_cell(p.x - r, p.y - r)
            i1, j1 = g.world_to_cell(p.x + r, p.y + r)
            ii, jj = np.meshgrid(np.arange(max(i0, 0), min(i1, g.width - 1) + 1),
                                 np.arange(max(j0, 0), min(j1, g.height - 1) + 1))  # fmt: skip
            dx = np.maximum(np.abs(g.origin_x + (ii + 0.5) * res - p.x) - 0.5 * res, 0.0)
            dy = np.maximum(np.abs(g.origin_y + (jj + 0.5) * res - p.y) - 0.5 * res, 0.0)
            under = np.hypot(dx, dy) < r + 1e-9
            out.update(c for c in zip(ii[under].tolist(), jj[under].tolist(), strict=True) if c != own)
        return sorted(out)


# ---------------------------------------------------------------------------------------------
# Zenoh wiring
# ---------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from services.common.config import add_zenoh_arguments

    parser.add_argument(
        "--robot",
        action="append",
        default=None,
        help="robot id to control (default: agv1); repeat it to serve several robots in this process",
    )
    parser.add_argument(
        "--radius", type=float, default=ROBOT_RADIUS,
        help=f"robot radius [m] (default: {ROBOT_RADIUS}, the simulator's AGV)"
    )
    parser.add_argument("--params", metavar="FILE", help="DWA parameters (TOML/JSON, see docs/dwa.md)")
    parser.add_argument(
        "--moving-world",
        action="store_true",
        help="clear and expire sensed points, track and predict movers (issue 11; DWAParams.moving_world)",
    )
    parser.add_argument(
        "--debug-every",
        type=int,
        default=5,
        help="publish dwa/debug every N control cycles, 0 = never (default: 5)",
    )
    parser.add_argument(
        "--plan-wait",
        type=float,
        default=0.5,
        help="hold commands at most this long [s] while a plan is awaited (default: 0.5)",
    )
    add_zenoh_arguments(parser)


@dataclass
class _Ask:
    """A lockstep replan request and its answer, handed from the control cycle to the requester."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    done: threading.Event = field(default_factory=threading.Event)
    reply: PlanReply | None = None
    abandoned: bool = False  # the cycle stopped waiting: the requester applies the answer itself


def _load_params(path: str | None) -> Any:
    if not path:
        return None
    import services.local_dwa.params as P

    loader = getattr(P, "load_params", None)
    if loader is None:
        raise SystemExit("agv-nav dwa: --params needs services.local_dwa.params.load_params")
    return loader(path)


def _main(args: argparse.Namespace) -> int:
    import services.local_dwa  # heavy imports before the health token says "ready"
    from messages.keys import valid_robot_id
    from services.common.health import HealthMonitor, declare_health_token
    from services.common.pubsub import (
        BEST_EFFORT,
        LATEST,
        LOCKSTEP,
        declare_publisher,
        query,
        subscribe,
        subscribe_latched,
        subscribe_latest,
    )
    from services.common.session import Service, warm_up_in_background

    sys.setswitchinterval(_SWITCH_INTERVAL)  # hand the GIL to a waiting Zenoh callback sooner
    robots = list(dict.fromkeys(args.robot or ["agv1"]))  # one process may serve several robots
    for robot in robots:
        if not valid_robot_id(robot):
            raise SystemExit(f"agv-nav dwa: invalid robot id {robot!r}")
    params = _load_params(args.params)
    if getattr(args, "moving_world", False):
        import msgspec

        from services.local_dwa import DWAParams

        params = msgspec.structs.replace(params or DWAParams(), moving_world=True)
    # the compiled kernels load (about 0.3 s) while the session opens; the controller is only
    # built on the first map, after the warm-up: no kernel loading inside the first mission
    warm = warm_up_in_background("dwa-warm-up", services.local_dwa.warm_up, params, args.radius)
    with Service(f"dwa.{robots[0]}", args) as svc:
        s, keys, rej = svc.session, svc.keys, svc.rejections
        health = HealthMonitor(s, keys)
        # the fleet's odometry and the traffic layer's states are decoded once for all the
        # robots of this process (a subscription per robot decoded every sample once per robot)
        cores: list[DWACore] = []

        def on_peer_odom(odom: Odometry) -> None:
            for c in cores:
                c.on_peer_odom(odom)

        def on_traffic(msg: TrafficState) -> None:
            for c in cores:
                c.on_traffic(msg)

        subscribe(s, keys.odom("*"), Odometry, on_peer_odom, rej, keys=keys, direct=True)
        subscribe(s, keys.traffic(), TrafficState, on_traffic, rej, direct=True)

        def serve(robot: str) -> None:
            """One robot's controller: its core, publishers, replan requester and subscriptions."""
            cmd_pub = declare_publisher(s, keys.cmd_vel(robot), Twist, LATEST)
            cmd_lock = declare_publisher(s, keys.cmd_vel(robot), Twist, LOCKSTEP)  # never dropped: awaited

            def publish_cmd(t: Twist) -> None:
                (cmd_lock if t.step >= 0 else cmd_pub).put(t)

            # the priority of the commands: a status goes out before its step's command and so arrives
            # first (one priority queue keeps order), and the step that ends a mission is its last
            status_pub = declare_publisher(s, keys.status(robot), NavStatus, LOCKSTEP)
            debug_pub = declare_publisher(s, keys.dwa_debug(robot), DWADebug, BEST_EFFORT)
            update_pub = declare_publisher(s, keys.map_updates(), MapUpdate)
            tracks_pub = declare_publisher(s, keys.tracks(robot), Tracks, BEST_EFFORT)
            requests: list[tuple[PlanRequest, _Ask | None]] = []
            req_cond = threading.Condition()

            def request_plan(req: PlanRequest, ask: _Ask | None = None) -> None:
                with req_cond:
                    requests.append((req, ask))
                    req_cond.notify()

            def ask_plan(req: PlanRequest) -> PlanReply | None:
                """Lockstep: the request's answer, however long a live planner takes. Without a live
                planner the step does not wait (a dead node must not freeze the clock): the request
                stays queued and its answer comes to the core whenever a planner answers."""
                ask = _Ask()
                request_plan(req, ask)
                while svc.running:
                    if ask.done.wait(0.05):
                        return ask.reply
                    if not health.is_alive("planner"):
                        with ask.lock:
                            if ask.done.is_set():
                                return ask.reply
                            ask.abandoned = True
                        log.warning(
                            "%s: no planner for the replan of step %d: driving on without it; this run is no "
                            "longer reproducible",
                            robot,
                            req.stamp_ns,
                        )
                        return None
                return None

            core = DWACore(
                robot,
                publish_cmd,
                status_pub.put,
                debug_pub.put,
                update_pub.put,
                request_plan,
                robot_radius=args.radius,
                params=params,
                debug_every=max(0, args.debug_every),
                debug_wanted=debug_pub.has_subscribers,
                plan_wait=args.plan_wait,
                rejected=rej.counts,
                reject_error=rej.reject_error,
                ask_plan=ask_plan,
                publish_tracks=tracks_pub.put,
            )

            def requester() -> None:
                """Send replan requests; while no planner answers, wait for its token and retry."""
                while svc.running:
                    with req_cond:
                        if not requests:
                            req_cond.wait(0.1)
                            continue
                        req, ask = requests.pop(0)
                    reply = None
                    map_by = time.monotonic() + _PLANNER_MAP_WAIT
                    while svc.running:
                        if not health.is_alive("planner"):
                            health.wait_for(["planner"], timeout=0.5, stop=svc.stop)
                            continue
                        try:
                            reply = query(s, keys.planner_plan(), req, PlanReply, timeout=5.0)
                        except Exception as exc:  # timeout or an undecodable reply: try again
                            log.warning("%s: replan request failed: %s", robot, exc)
                            time.sleep(0.2)
                            continue
                        if reply is None:  # the planner vanished between the check and the query
                            time.sleep(0.05)
                            continue
                        if not reply.ok and reply.code == "no_map" and time.monotonic() < map_by:
                            # a planner (re)started just now: the latched map is on its way to it
                            log.info("%s: the planner has no map yet: asking again", robot)
                            reply = None
                            time.sleep(0.2)
                            continue
                        break
                    late = ask is None
                    if ask is not None:
                        with ask.lock:
                            late = ask.abandoned
                            ask.reply = reply
                            ask.done.set()  # the control cycle that asked applies it, unless it gave up
                    if late:
                        core.on_reply(reply)

            threading.Thread(target=requester, name="dwa-replan", daemon=True).start()
            _, scan_slot = subscribe_latest(s, keys.scan(robot), Scan, rej, keys=keys, direct=True)

            def on_odom(odom: Odometry) -> None:
                """One control cycle, run on the odometry subscriber's own thread.

                Running here instead of handing the sample to the main thread saves one thread
                wake-up per cycle on the lockstep's critical path. Samples of one subscriber are
                delivered one after the other, so cycles never overlap.
                """
                while core.holding(odom) and svc.running:
                    if core.plan_arrived.wait(0.005):
                        time.sleep(0.001)  # a plan came but not the one this step names (or no map yet)
                scan = None
                if odom.step >= 0:  # lockstep: the scan of this very step (published just before)
                    deadline = time.monotonic() + _LOCKSTEP_SCAN_WAIT
                    while scan is None and svc.running and time.monotonic() < deadline:
                        scan = scan_slot.wait_for(
                            lambda m, k=odom.step: m.step >= k, timeout=0.1, stop=svc.stop
                        )
                    if scan is None and svc.running:
                        log.warning(
                            "%s: no scan of step %d within %g s", robot, odom.step, _LOCKSTEP_SCAN_WAIT
                        )
                    # and the traffic layer's state of the step before (it decides beside us)
                    deadline = time.monotonic() + _LOCKSTEP_TRAFFIC_WAIT
                    while core.traffic_behind(odom) and svc.running and health.is_alive("traffic"):
                        if time.monotonic() > deadline:
                            log.warning("%s: no traffic state of step %d within %g s: driving on the last "
                                        "one; "
                                        "this run is no longer reproducible", robot, odom.step - 1,
                                        _LOCKSTEP_TRAFFIC_WAIT)  # fmt: skip
                            break
                        core.traffic_arrived.wait(0.005)
                        core.traffic_arrived.clear()
                core.step(odom, scan or scan_slot.get())

            def on_map(msg: OccupancyGrid) -> None:
                warm.join()
                core.on_map(msg)

            subscribe_latched(s, keys.map(), OccupancyGrid, on_map, rej)
            subscribe_latched(s, keys.plan(robot), Path, core.on_plan, rej, keys=keys)
            subscribe(s, keys.goal(robot), Goal, core.on_goal, rej, keys=keys)
            subscribe(s, keys.status(robot), NavStatus, core.on_planner_status, rej, keys=keys)
            cores.append(core)  # the others' odometry and the traffic states reach it from now on
            subscribe(s, keys.odom(robot), Odometry, on_odom, rej, keys=keys)
            log.info("dwa for %s ready", robot)

        # every robot after the first announces itself with its own health token, as a DWA
        # process of its own would: the simulator waits for the commands of the live ones
        tokens = [declare_health_token(s, keys, f"dwa.{r}") for r in robots[1:]]
        for robot in robots:
            serve(robot)
        svc.wait()
        for tok in tokens:
            tok.undeclare()
        health.undeclare()
    return 0


def main(args: argparse.Namespace) -> int:
    """Run the service (``services.common.session.run_service``: a clean, prompt exit)."""
    from services.common.session import run_service

    return run_service(_main, args)
