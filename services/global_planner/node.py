"""``agv-nav planner``: the global-planner service (a thin Zenoh node over ``GlobalPlanner``).

Inputs: the map (``agv/map``, latched; or ``--map FILE``, which this node then publishes
itself), ``agv/map/updates``, every robot's ``goal`` and ``odom`` (the latest pose is the
start of a plan), and ``agv/planner/plan`` queries (``PlanRequest`` -> ``PlanReply``, error
replies carry a code and a reason, never a timeout). Outputs: each robot's key-point path
on ``agv/<robot>/plan`` (latched, so a restarted DWA gets it) and ``planning`` / ``failed``
statuses on ``agv/<robot>/status``.

Replanning: a DWA that finds its way blocked publishes the sensed cells on ``agv/map/updates``
and asks ``agv/planner/plan`` with ``replan=True`` (carrying the same cells); updates from any
other source (the simulator, another robot's DWA) replan every robot whose remaining path
they cut.

All planning runs on one worker thread, in arrival order; Zenoh callbacks only decode and
enqueue. The node holds no algorithm of its own: ``GlobalPlanner`` plans and updates.
"""

from __future__ import annotations

import argparse
import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from messages.map import MapUpdate, OccupancyGrid
from messages.motion import Odometry
from messages.navigation import Goal, NavStatus, Path, PlanReply, PlanRequest
from services.core.limits import ROBOT_RADIUS
from services.global_planner import registry
from services.global_planner.registry import add_tolerance_argument

log = logging.getLogger("agv_nav.planner")

SERVICE = "planner"
__all__ = ["PlannerCore", "add_arguments", "main"]


@dataclass
class _Mission:
    goal: Goal
    path: Path | None = None
    pending: bool = True  # waiting for a map or an odometry sample before planning


@dataclass
class PlannerCore:
    """The planner service's logic, free of transport: messages in, messages out.

    ``publish_plan(path)`` and ``publish_status(status)`` are the outputs; the node wires
    them to Zenoh and a unit test to lists. Not thread-safe except ``on_odom``: the node
    calls everything else from one worker thread.
    """

    publish_plan: Callable[[Path], None]
    publish_status: Callable[[NavStatus], None]
    algorithm: str = registry.DEFAULT_ALGORITHM
    heuristic: str | None = registry.HYBRID_HEURISTIC  # eq. 3, as agv-nav run; None: per algorithm
    keypoints: str = registry.DEFAULT_KEYPOINTS
    tolerance: float | None = None  # improved A*: weighted search bound; None: DEFAULT_TOLERANCE
    robot_radius: float = ROBOT_RADIUS  # [m] inflation radius: the AGV's circumscribed radius (paper 1.1)
    rejected: Callable[[], dict[str, int]] = dict
    reject_error: Callable[[Any], None] = lambda err: None  # Rejections.reject_error
    planner: Any = None  # GlobalPlanner once a map arrived
    map_stamp: int = -1
    odom: dict[str, Odometry] = field(default_factory=dict)
    missions: dict[str, _Mission] = field(default_factory=dict)
    seq: dict[str, int] = field(default_factory=dict)
    plans_made: int = 0
    # per robot: the last stamped request and its reply. A requester whose query timed out on a
    # loaded machine sends the same request again; it gets the same answer, and the map update,
    # the plan and its sequence number are not made twice (a lockstep run stays reproducible)
    answered: dict[str, tuple[bytes, PlanReply]] = field(default_factory=dict)

    # -- inputs -----------------------------------------------------------------------------
    def on_odom(self, msg: Odometry) -> None:
        """Latest pose per robot (called straight from the subscriber thread: one dict store)."""
        self.odom[msg.robot_id] = msg

    def on_map(self, msg: OccupancyGrid) -> None:
        """A (new) static map: rebuild the planner, replan every mission on it."""
        if msg.stamp_ns == self.map_stamp and self.planner is not None:
            return  # the same latched map delivered twice (history + live)
        from services.global_planner import GlobalPlanner

        grid = msg.to_grid()
        self.planner = GlobalPlanner(
            grid,
            algorithm=self.algorithm,
            heuristic=self.heuristic,
            keypoints=self.keypoints,
            robot_radius=self.robot_radius,
            tolerance=self.tolerance,
        )
        self.map_stamp = msg.stamp_ns
        log.info(
            "map %s: %d x %d cells at %g m", msg.name or "(unnamed)", msg.width, msg.height, msg.resolution
        )
        for robot, m in self.missions.items():
            if m.pending or m.path is not None:
                self._plan_mission(robot, m, why="new map")

    def on_update(self, msg: MapUpdate) -> None:
        """Sensed or changed cells: update the planner, replan missions whose path they cut."""
        if self.planner is None:
            return
        changed = self.planner.update(
            blocked=self.planner.grid.cells_inside(msg.blocked_array()),
            freed=self.planner.grid.cells_inside(msg.freed_array()),
        )
        if len(changed) == 0:
            return
        for robot, m in self.missions.items():
            if m.path is None or msg.source == f"dwa:{robot}":
                continue  # that robot's DWA asks for its replan itself (a PlanRequest)
            if self._path_cut(robot, m.path):
                self._plan_mission(robot, m, why=f"map update from {msg.source or 'unknown'}")

    def on_goal(self, msg: Goal) -> None:
        """A new mission: plan from the robot's latest odometry to the goal.

        A goal off the map, inside an obstacle of the map, or for a robot nobody simulates
        (once odometry of some robot is known) is rejected at the boundary: counted, dropped,
        and the running mission of that robot is left alone (issue 5).
        """
        if not self._goal_ok(msg):
            return
        m = _Mission(goal=msg)
        self.missions[msg.robot_id] = m
        self._plan_mission(msg.robot_id, m, why="goal")

    def pending(self) -> None:
        """Retry missions that waited for a map or an odometry sample (called periodically)."""
        for robot, m in list(self.missions.items()):
            if m.pending and self.planner is not None and robot in self.odom:
                if not self._goal_ok(m.goal):
                    del self.missions[robot]
                    continue
                self._plan_mission(robot, m, why="goal (deferred)")

    def _goal_ok(self, goal: Goal) -> bool:
        from messages.codec import MessageError
        from services.common.boundary import check_goal

        known = set(self.odom) if self.odom else None
        try:
            if self.planner is not None:
                check_goal(goal, self.planner.grid, known_robots=known)
            elif known is not None and goal.robot_id not in known:
                check_goal(goal, None, known_robots=known)
        except MessageError as err:
            self.reject_error(err)
            return False
        return True

    def on_request(self, req: PlanRequest) -> PlanReply:
        """Answer a ``PlanRequest``; with ``replan`` it also becomes the robot's current plan.
        The same stamped request again (a retry) gets the same reply and changes nothing."""
        import msgspec

        key = msgspec.msgpack.encode(req) if req.stamp_ns else b""
        last = self.answered.get(req.robot_id)
        if key and last is not None and last[0] == key:
            return last[1]
        reply = self._answer(req)
        if key:
            self.answered[req.robot_id] = (key, reply)
        return reply

    def _answer(self, req: PlanRequest) -> PlanReply:
        from services.global_planner import PlanningError

        if self.planner is None:
            return PlanReply(
                ok=False, code="no_map", reason="the planner has no map yet", stamp_ns=time.time_ns()
            )
        if req.blocked or req.freed:  # what the requester sensed, applied before planning (no race
            # with map/updates)
            self.planner.update(
                blocked=self.planner.grid.cells_inside(np.asarray(req.blocked, dtype=np.int64)),
                freed=self.planner.grid.cells_inside(np.asarray(req.freed, dtype=np.int64)),
            )
        # cells kept out of this plan only: blocked for it, then given back exactly as they were
        avoid = self.planner.grid.cells_inside(np.asarray(req.avoid, dtype=np.int64))
        if len(avoid):
            avoid = avoid[~self.planner.raw_blocked(avoid)]
            self.planner.update(blocked=avoid)
        try:
            start = (float(req.start[0]), float(req.start[1]))
            goal = (float(req.goal[0]), float(req.goal[1]))
            try:
                res = self._plan(start, goal, robot_at_start=req.replan, algorithm=req.algorithm)
            except PlanningError:
                if not len(avoid):
                    raise
                # no way keeps out of them: the avoided cells are robots, which move on; plan on
                # the map alone rather than fail the mission
                log.info("%s: no way around %d avoided cells: planned through them", req.robot_id,
                         len(avoid))  # fmt: skip
                self.planner.update(freed=avoid)
                avoid = avoid[:0]
                res = self._plan(start, goal, robot_at_start=req.replan, algorithm=req.algorithm)
        except PlanningError as exc:
            if req.replan and not req.retry:
                self._status(req.robot_id, "failed", exc.code, str(exc), req.mission_id)
            elif req.replan:  # the requester waits for the way to clear and asks again: its call
                log.info("%s: replan found no way (%s), the requester retries: %s", req.robot_id, exc.code,
                         exc)  # fmt: skip
            return PlanReply(ok=False, code=_code(exc.code), reason=str(exc)[:256], stamp_ns=time.time_ns())
        finally:
            if len(avoid):
                self.planner.update(freed=avoid)
        path = self._path(req.robot_id, res, req.mission_id)
        if req.replan:
            m = self.missions.get(req.robot_id)
            if m is None or (m.goal.x, m.goal.y) != tuple(req.goal):
                m = _Mission(
                    goal=Goal(
                        stamp_ns=time.time_ns(),
                        robot_id=req.robot_id,
                        x=req.goal[0],
                        y=req.goal[1],
                        algorithm=req.algorithm,
                        mission_id=req.mission_id,
                    )
                )
                self.missions[req.robot_id] = m
            m.path, m.pending = path, False
            self.publish_plan(path)
            log.info(
                "%s: replanned (%s): %d waypoints, %.2f m, %.1f ms",
                req.robot_id,
                req.reason or "request",
                len(path.waypoints),
                path.length,
                path.planning_time_ms,
            )
        return PlanReply(ok=True, path=path, stamp_ns=time.time_ns())

    # -- internals ----------------------------------------------------------------------------
    def _plan_mission(self, robot: str, m: _Mission, why: str) -> None:
        from services.global_planner import PlanningError

        g = m.goal
        if self.planner is None or robot not in self.odom:
            m.pending = True
            missing = "a map" if self.planner is None else f"odometry of {robot}"
            self._status(robot, "planning", "waiting", f"waiting for {missing}", g.mission_id)
            return
        m.pending = False
        o = self.odom[robot]
        self._status(robot, "planning", "", why, g.mission_id)
        try:
            res = self._plan((o.x, o.y), (g.x, g.y), algorithm=g.algorithm)
        except PlanningError as exc:
            m.path = None
            log.warning("%s: planning failed (%s): %s", robot, exc.code, exc)
            self._status(robot, "failed", exc.code, str(exc), g.mission_id)
            return
        m.path = self._path(robot, res, g.mission_id)
        self.publish_plan(m.path)
        log.info(
            "%s: plan (%s): %d waypoints, %.2f m, %d turning points, %.1f ms",
            robot,
            why,
            len(m.path.waypoints),
            m.path.length,
            m.path.turning_points,
            m.path.planning_time_ms,
        )

    def _plan(
        self,
        start: tuple[float, float],
        goal: tuple[float, float],
        robot_at_start: bool = True,
        algorithm: str = "",
    ) -> Any:
        """Plan. For a robot standing at ``start`` (goals, replans) a start inside the
        robot-radius margin of a sensed obstacle plans from the nearest free cell with the true
        start first (``GlobalPlanner.plan_from``); a client's plain query is planned strictly.
        ``algorithm``: the goal's or request's planner (a registry name; ``""``: ours; unknown:
        ``BadRequest``).
        """
        if robot_at_start:
            return self.planner.plan_from(start, goal, algorithm)
        return self.planner.plan(start, goal, algorithm)

    def _path(self, robot: str, res: Any, mission_id: str) -> Path:
        self.seq[robot] = self.seq.get(robot, 0) + 1
        self.plans_made += 1
        wp = [(float(x), float(y)) for x, y in np.asarray(res.waypoints, dtype=float)]
        return Path(
            stamp_ns=time.time_ns(),
            robot_id=robot,
            algorithm=str(res.algorithm),
            waypoints=wp,
            length=float(res.length),
            turning_points=int(res.turning_points),
            planning_time_ms=float(res.planning_time_ms),
            seq=self.seq[robot],
            expanded=int(res.expanded),
            mission_id=mission_id,
        )

    def _path_cut(self, robot: str, path: Path) -> bool:
        """True when the rest of ``path`` (from the robot's nearest waypoint on) crosses a blocked cell."""
        wp = path.waypoints_array()
        o = self.odom.get(robot)
        if o is not None and len(wp) > 1:
            k = int(np.argmin(np.hypot(wp[:, 0] - o.x, wp[:, 1] - o.y)))
            wp = np.vstack([[o.x, o.y], wp[max(k, 1) :]])
        inflated = self.planner.inflated
        step = 0.25 * inflated.resolution
        for a, b in zip(wp[:-1], wp[1:], strict=True):
            n = max(int(np.ceil(np.hypot(*(b - a)) / step)), 1)
            pts = a + (np.arange(n + 1)[:, None] / n) * (b - a)
            ij = inflated.cells_inside(inflated.world_to_cells(pts))
            if inflated.blocked[ij[:, 1], ij[:, 0]].any():
                return True
        return False

    def _status(self, robot: str, state: str, reason: str, detail: str, mission_id: str = "") -> None:
        self.publish_status(
            NavStatus(
                stamp_ns=time.time_ns(),
                robot_id=robot,
                state=state,
                reason=reason[:256],
                source=SERVICE,
                detail=detail[:256],
                plan_seq=self.seq.get(robot, 0),
                rejected=self.rejected(),
                mission_id=mission_id,
            )
        )




def _code(code: str) -> str:
    from messages.navigation import ERROR_CODES

    return code if code in ERROR_CODES else "internal"


# ---------------------------------------------------------------------------------------------
# Zenoh wiring
# ---------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    from services.common.config import add_zenoh_arguments

    parser.add_argument(
        "--map",
        default=None,
        help="map to plan on and publish on agv/map (bundled name or file); "
        "default: take the map from agv/map",
    )
    parser.add_argument(
        "--algorithm",
        default=registry.DEFAULT_ALGORITHM,
        choices=registry.algorithms(),
        help="global planner (default: %(default)s, the paper's key-point A*)",
    )
    parser.add_argument(
        "--heuristic",
        default=registry.HYBRID_HEURISTIC,
        choices=registry.HEURISTICS,
        help="search heuristic (default: %(default)s, the paper's eq. 3, as agv-nav run; euclidean keeps the "
        "improved A* and Theta* paths within the octile optimum, at the price of sharper turns)",
    )
    registry.add_keypoints_argument(parser)
    add_tolerance_argument(parser)
    parser.add_argument(
        "--radius",
        type=float,
        default=ROBOT_RADIUS,
        help=f"robot radius [m] to inflate obstacles by (default: {ROBOT_RADIUS}, the simulator's AGV)",
    )
    add_zenoh_arguments(parser)


def _warm_up(args: argparse.Namespace) -> None:
    """Plan once on a small grid with the service's settings, so that the compiled kernels
    load (about 0.5 s) at start-up, not when the first map arrives: that delayed a mission's
    first plan (measured: a goal sent right after the map waited 0.3 s)."""
    from services.core.grid import Grid
    from services.global_planner import GlobalPlanner

    blocked = np.zeros((10, 10), dtype=bool)
    blocked[3:6, 4] = True
    GlobalPlanner(
        Grid(blocked),
        algorithm=args.algorithm,
        heuristic=args.heuristic,
        keypoints=args.keypoints,
        robot_radius=min(args.radius, 0.5),
        tolerance=args.tolerance,
    ).plan_from((1.5, 1.5), (8.5, 8.5))


def _main(args: argparse.Namespace) -> int:
    from concurrent.futures import Future

    import services.global_planner.planner  # noqa: F401 - heavy imports before the health token says "ready"
    from services.common.pubsub import (
        declare_latched_publisher,
        declare_publisher,
        declare_service,
        subscribe,
        subscribe_latched,
    )
    from services.common.session import Service, warm_up_in_background

    # the kernels load (about 0.5 s) while the session opens; jobs wait for the warm-up
    warm = warm_up_in_background("planner-warm-up", _warm_up, args)
    with Service(SERVICE, args) as svc:
        s, keys, rej = svc.session, svc.keys, svc.rejections
        work: queue.Queue = queue.Queue()
        plan_pubs: dict[str, Any] = {}
        status_pubs: dict[str, Any] = {}

        def publish_plan(path: Path) -> None:
            pub = plan_pubs.get(path.robot_id)
            if pub is None:
                pub = plan_pubs[path.robot_id] = declare_latched_publisher(s, keys.plan(path.robot_id), Path)
            pub.put(path)

        def publish_status(st: NavStatus) -> None:
            pub = status_pubs.get(st.robot_id)
            if pub is None:
                pub = status_pubs[st.robot_id] = declare_publisher(s, keys.status(st.robot_id), NavStatus)
            pub.put(st)

        core = PlannerCore(
            publish_plan,
            publish_status,
            algorithm=args.algorithm,
            heuristic=args.heuristic,
            keypoints=args.keypoints,
            tolerance=args.tolerance,
            robot_radius=args.radius,
            rejected=rej.counts,
            reject_error=rej.reject_error,
        )

        def handle(req: PlanRequest) -> PlanReply:
            """Runs on the queryable's thread: hand the request to the worker, wait for its answer."""
            if not _robot_ok(req.robot_id):
                rej.reject("unknown_robot", f"plan request for invalid robot id {req.robot_id!r}")
                return PlanReply(
                    ok=False,
                    code="bad_request",
                    reason=f"invalid robot id {req.robot_id!r}",
                    stamp_ns=time.time_ns(),
                )
            fut: Future = Future()
            work.put(("query", (req, fut)))
            return fut.result(timeout=10.0)

        def on_error(code: str, reason: str) -> PlanReply:
            return PlanReply(
                ok=False,
                code=code if code in ("bad_request", "internal") else "internal",
                reason=reason[:256],
                stamp_ns=time.time_ns(),
            )

        if args.map:
            from services.global_planner import load_map

            grid = load_map(args.map)
            own_map = OccupancyGrid.from_grid(grid, stamp_ns=time.time_ns())
            declare_latched_publisher(s, keys.map(), OccupancyGrid).put(own_map)
            work.put(("map", own_map))
        else:
            subscribe_latched(s, keys.map(), OccupancyGrid, lambda m: work.put(("map", m)), rej)
        subscribe(s, keys.map_updates(), MapUpdate, lambda m: work.put(("update", m)), rej)
        subscribe(s, keys.odom("*"), Odometry, core.on_odom, rej, keys=keys)
        subscribe(s, keys.goal("*"), Goal, lambda m: work.put(("goal", m)), rej, keys=keys)
        declare_service(s, keys.planner_plan(), PlanRequest, handle, rej, on_error)
        log.info("planner ready (%s, radius %.2f m)", args.algorithm, args.radius)

        def worker() -> None:
            warm.join()
            while svc.running:
                try:
                    kind, item = work.get(timeout=0.05)
                except queue.Empty:
                    core.pending()
                    continue
                try:
                    if kind == "map":
                        core.on_map(item)
                    elif kind == "update":
                        core.on_update(item)
                    elif kind == "goal":
                        core.on_goal(item)
                    elif kind == "query":
                        req, fut = item
                        try:
                            fut.set_result(core.on_request(req))
                        except Exception as exc:
                            fut.set_exception(exc)
                            raise
                    core.pending()
                except Exception:  # keep serving: one failed job must not stop the planner
                    log.exception("planner job %s failed", kind)

        t = threading.Thread(target=worker, name="planner-worker", daemon=True)
        t.start()
        svc.wait()
        t.join(1.0)
    return 0


def _robot_ok(robot: str) -> bool:
    from messages.keys import valid_robot_id

    return valid_robot_id(robot)


def main(args: argparse.Namespace) -> int:
    """Run the service (``services.common.session.run_service``: a clean, prompt exit)."""
    from services.common.session import run_service

    return run_service(_main, args)
