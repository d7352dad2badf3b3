"""``agv-nav traffic``: the traffic layer's service (a thin Zenoh node over ``TrafficCore``).

Inputs: the map (latched), every robot's plan (``agv/*/plan``, latched) and odometry
(``agv/*/odom``). Output: one ``TrafficState`` on ``agv/traffic/state`` per step, computed once
the odometry of every robot of that step (``Odometry.fleet`` of them) has come, and the plan
each of them runs under. The first odometry of a robot and step counts: the simulator
publishes a mission's first step again with its plan, and the traffic layer must decide the
same whichever of the two it saw first (that one, in process and through Zenoh alike).

In lockstep each DWA drives step ``k`` under the state of step ``k - 1`` (docs/fleet.md), so the
traffic layer works beside the controllers, not in front of them.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from messages.map import OccupancyGrid
from messages.motion import Odometry
from messages.navigation import Path
from messages.traffic import TrafficState
from services.core.limits import ROBOT_RADIUS

log = logging.getLogger("agv_nav.traffic")

SERVICE = "traffic"
_DT = 0.1  # [s] the simulator's step, for the clock of a lockstep step
# [s] wall clock: a step whose odometry or plans stay incomplete this long is decided without them
_STEP_WAIT = 2.0
# [steps] odometry this far behind the newest step decided is a new run of the simulator
_NEW_RUN = 50

__all__ = ["TrafficService", "SERVICE", "add_arguments", "main"]


@dataclass
class TrafficService:
    """Collects one step's odometry and decides it (``TrafficCore``), free of transport."""

    publish: Callable[[TrafficState], None]
    robot_radius: float = ROBOT_RADIUS
    params: Any = None
    dt: float = _DT
    core: Any = None
    _steps: dict[int, dict[str, Odometry]] = field(default_factory=dict)
    _first_seen: dict[int, float] = field(default_factory=dict)
    _done: int = -2  # the newest step decided
    _lock: threading.RLock = field(default_factory=threading.RLock)
    clock: Callable[[], float] = time.monotonic
    last: TrafficState | None = None
    late: int = 0  # steps decided with odometry or plans missing (wall-clock fallback)
    map_msg: OccupancyGrid | None = None  # the static map the core was built on

    def on_map(self, msg: OccupancyGrid) -> None:
        from services.traffic.core import TrafficCore

        with self._lock:
            if msg.same_map(self.map_msg):  # (set only once a core is built on it)
                log.info("traffic: the same map again (latched history and live, or republished): kept")
                return  # set_map would drop every robot's reservations
            grid = msg.to_grid()
            self.map_msg = msg
            if self.core is None:
                self.core = TrafficCore(grid, self.robot_radius, self.params)
            else:
                self.core.set_map(grid)
            log.info("traffic: map %d x %d, %d lane cells", msg.width, msg.height, int(self.core.lane.sum()))

    def on_plan(self, path: Path) -> None:
        with self._lock:
            if self.core is not None:
                self.core.on_plan(path)
                self._try()

    def on_odom(self, odom: Odometry) -> None:
        with self._lock:
            if self.core is None:
                return
            if odom.step < 0:  # real time: decide on every complete round of odometry
                self._steps.setdefault(-1, {})[odom.robot_id] = odom
                self._try()
                return
            if 0 <= odom.step < self._done - _NEW_RUN:
                self._new_run(odom.step)
            if odom.step <= self._done:
                return  # a step decided already (a republished step, or late)
            step = self._steps.setdefault(odom.step, {})
            step.setdefault(odom.robot_id, odom)  # the first odometry of this robot and step counts
            self._first_seen.setdefault(odom.step, self.clock())
            self._try()

    def _new_run(self, step: int) -> None:
        """The simulator's clock went back: a new run. Reservations start afresh; the latched
        plans the core holds stay (a robot's plan is still its plan)."""
        from services.traffic.core import TrafficCore

        log.info("traffic: the clock went back from step %d to %d: a new run", self._done, step)
        old = self.core
        self.core = TrafficCore(old.grid, self.robot_radius, self.params)
        for r in old.robots.values():
            for p in r.plans:
                self.core.on_plan(p)
        self._steps.clear()
        self._first_seen.clear()
        self._done = -2

    def poll(self) -> None:
        """Decide a step that stayed incomplete for ``_STEP_WAIT`` (a robot or plan went missing)."""
        with self._lock:
            self._try(force=True)

    def _ready(self, odoms: dict[str, Odometry]) -> bool:
        if not odoms:
            return False
        fleet = max(o.fleet for o in odoms.values())
        return len(odoms) >= max(fleet, 1) and all(self.core.has_plan(o) for o in odoms.values())

    def _try(self, force: bool = False) -> None:
        if self.core is None:
            return
        if -1 in self._steps:
            odoms = self._steps[-1]
            if self._ready(odoms):
                del self._steps[-1]
                self._decide(-1, odoms, self.clock())
            return
        for k in sorted(self._steps):
            odoms = self._steps[k]
            late = force and self.clock() - self._first_seen.get(k, self.clock()) >= _STEP_WAIT
            if not (self._ready(odoms) or late):
                return  # steps are decided in order
            if late:
                self.late += 1
                log.warning("traffic: step %d decided without all its odometry or plans; this run is no "
                            "longer reproducible", k)  # fmt: skip
            del self._steps[k]
            self._first_seen.pop(k, None)
            self._decide(k, odoms, k * self.dt)

    def _decide(self, k: int, odoms: dict[str, Odometry], t: float) -> None:
        grants = self.core.update(list(odoms.values()), t)
        c = self.core.counters
        stamp = max(o.stamp_ns for o in odoms.values())
        msg = TrafficState(stamp_ns=stamp, step=k, grants=grants, deadlocks=c.deadlocks, resolved=c.resolved)
        self._done = max(self._done, k)
        self.last = msg
        self.publish(msg)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from services.common.config import add_zenoh_arguments

    parser.add_argument(
        "--radius", type=float, default=ROBOT_RADIUS,
        help=f"robot radius [m] for footprints and lanes (default: {ROBOT_RADIUS}, the simulator's AGV)",
    )  # fmt: skip
    parser.add_argument("--horizon", type=float, default=None, help="[m] of route reserved ahead (default 5)")
    add_zenoh_arguments(parser)


def _main(args: argparse.Namespace) -> int:
    import msgspec

    from services.common.pubsub import LOCKSTEP, declare_publisher, subscribe, subscribe_latched
    from services.common.session import Service
    from services.traffic.core import TrafficParams

    params = TrafficParams()
    if args.horizon is not None:
        if not args.horizon > 0:
            raise SystemExit("agv-nav traffic: --horizon must be > 0 m")
        params = msgspec.structs.replace(params, horizon=float(args.horizon))
    with Service(SERVICE, args) as svc:
        s, keys, rej = svc.session, svc.keys, svc.rejections
        pub = declare_publisher(s, keys.traffic(), TrafficState, LOCKSTEP)
        core = TrafficService(pub.put, robot_radius=args.radius, params=params)
        subscribe_latched(s, keys.map(), OccupancyGrid, core.on_map, rej)
        subscribe_latched(s, keys.plan("*"), Path, core.on_plan, rej, keys=keys)
        subscribe(s, keys.odom("*"), Odometry, core.on_odom, rej, keys=keys, direct=True)
        log.info("traffic layer ready")
        while not svc.wait(0.2):
            core.poll()
    return 0


def main(args: argparse.Namespace) -> int:
    from services.common.session import run_service

    return run_service(_main, args)
