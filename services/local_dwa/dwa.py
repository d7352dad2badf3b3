"""The local DWA controller of the hybrid (paper 3, Fig. 9), with no-stuck recovery.

``DWAController.step`` runs one control cycle: remember the sensed points, advance the
sub-target, cap the window by the corner/goal speed profile, evaluate the window (eqs. 4-8,
``evaluate.evaluate``), and choose: the best admissible command, or braking when none is
admissible, or the recovery manoeuvre; it raises ``replan`` when the path is blocked by
newly sensed obstacles, when the AGV is blocked, or when it makes no progress.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import msgspec
import numpy as np

from messages.navigation import NAV_STATES
from services.core.grid import Grid
from services.core.limits import ROBOT_RADIUS
from services.core.motion import wrap_angle

from .clearing import Beams, ClearingParams, SensedMemory
from .critics import weights as critic_weights
from .evaluate import Evaluation, collision_limit, evaluate
from .params import DWAParams
from .recovery import ProgressMonitor, brake_command, escape_bearing, rotate_command
from .repair import repair_path
from .rollout import ObstacleModel
from .sensing import classify_hits
from .subtargets import SubTargets
from .tracking import Tracker, TrackerParams
from .window import dynamic_window

__all__ = ["DWAController", "DWAOutput", "RobotState", "STATES"]

# the controller's states: the wire's (messages.navigation.NAV_STATES) but "planning", which only
# the node knows (a plan is awaited)
STATES: tuple[str, ...] = tuple(s for s in NAV_STATES if s != "planning")
_WALKER_TIME = 1.0  # [s] a track moving this long is a walker (its short stops included)
# [s] a walker that stood still this long is an obstacle again, for the memory and the planner:
# a person who waits a while blocks the way like a box does, and the planner may route around;
# and a box whose visible face slid as the AGV drove past (a velocity that was never there)
# must not stay a mover for good, unknown to the planner, in the AGV's way
_STILL_TIME = 3.0
_NO_CELLS = np.zeros((0, 2), dtype=np.int64)


class RobotState(NamedTuple):
    """Pose [m, m, rad] and velocities [m/s, rad/s] (``vy`` only for the holonomic option)."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    w: float = 0.0
    vy: float = 0.0


# [m] the traffic layer's stop line is met this far short of the first cell not granted
_TRAFFIC_MARGIN = 0.05
# [m] closer than this to the stop line, at rest: waiting for the traffic layer (no progress
# check, no blocked count)
_TRAFFIC_WAIT = 0.3


class DWAOutput(NamedTuple):
    v: float  # [m/s] command, within the limits and the dynamic window
    w: float  # [rad/s]
    state: str  # one of STATES
    reason: str = ""
    subtarget_index: int = 0
    scores: dict[str, float] = {}
    replan: bool = False
    obstacle_cells: np.ndarray = _NO_CELLS  # (K, 2) int raw cells (i, j) newly believed blocked
    candidates: np.ndarray | None = None  # (M, T, 2) rollouts, when debug
    candidate_scores: np.ndarray | None = None  # (M,) totals (-inf = not admissible), when debug
    chosen: np.ndarray | None = None  # (T, 2), when debug
    vy: float = 0.0  # [m/s] lateral command (holonomic option only)
    freed_cells: np.ndarray = _NO_CELLS  # (K, 2) int raw cells a beam proved free again
    tracks: tuple = ()  # the confirmed tracks of this cycle (tracking.Track), moving and static


class DWAController:
    """Follows a key-point path through its sub-targets with the DWA; see the module docstring."""

    def __init__(self, grid: Grid, params: DWAParams | None = None, robot_radius: float = ROBOT_RADIUS,
                 debug: bool = False) -> None:
        if not (math.isfinite(robot_radius) and robot_radius > 0):
            raise ValueError(f"robot_radius must be a positive number of metres, got {robot_radius}")
        self.p = params if params is not None else DWAParams()
        critic_weights(self.p)  # a weight for an unknown critic fails here, not in the first cycle
        self.radius = float(robot_radius)
        self.debug = debug
        self.obstacles = ObstacleModel(grid, self.p.sensed_spacing)
        self._reported: set[tuple[int, int]] = set()
        clearing = ClearingParams(spacing=self.p.sensed_spacing, decay=self.p.sensed_decay)
        self.memory = SensedMemory(grid, clearing)
        self.tracker = Tracker(TrackerParams()) if self.p.track_movers else None
        self._freed = _NO_CELLS
        self._tracks: tuple = ()
        self._moved: set[int] = set()  # ids of the tracks seen moving for _WALKER_TIME
        self._still_since: dict[int, float] = {}  # walker track id -> controller time it stopped
        self._moving_since: dict[int, float] = {}  # track id -> controller time it began to move
        self._candidates: dict[tuple[int, int], float] = {}  # sensed cell -> time it became blocked
        self._hold: tuple[float, str] | None = None  # (until [s], why): standing, then replanning
        self.sub: SubTargets | None = None
        self.monitor = ProgressMonitor(self.p)
        self.t = 0.0  # [s] controller clock: cycles * dt
        self.state = "idle"
        self.reason = ""
        self._recover_until = -1.0
        self._escape: list | None = None  # [bearing, x0, y0, creeping] of the recovery manoeuvre
        self._movers: np.ndarray | None = None  # this cycle's moving discs
        self._blocked = 0
        self._last_replan = -math.inf
        self._pending = False  # a path-blocking sensed cell waits for the replan period
        self.last_eval: Evaluation | None = None
        # the traffic layer's stop line: path length [m] ahead to the first cell not granted
        # (None: no traffic layer, or nothing withheld within reach), and why
        self.traffic_stop: float | None = None
        self.traffic_reason = ""

    # -- inputs --------------------------------------------------------------------------------
    @property
    def grid(self) -> Grid:
        return self.obstacles.grid

    def update_map(self, grid: Grid) -> None:
        """A new static map; the sensed-point memory is kept."""
        pts = self.obstacles.points
        self.obstacles = ObstacleModel(grid, self.p.sensed_spacing)
        self.obstacles.add_points(pts)
        frame = (grid.resolution, grid.origin_x, grid.origin_y)
        if frame != (self.memory._res, *map(float, self.memory._origin)):
            self.memory = SensedMemory(grid, self.memory.p)  # other cells: start the memory anew
            self._candidates.clear()

    def set_path(self, waypoints: np.ndarray) -> None:
        """A new key-point path ``(N, 2)`` [m]: start, turning points, goal. Resets progress."""
        wp = np.asarray(waypoints, dtype=float)
        if self.p.path_clearance > 0.0 and wp.ndim == 2 and wp.shape[1:] == (2,) and np.isfinite(wp).all():
            need = self.radius + self.p.safety_margin + self.p.path_clearance
            wp = repair_path(wp, self.obstacles, need)
        self.sub = SubTargets(wp, self.p)
        self._hold = None
        self._pending = False
        self._escape = None  # a new path: choose the escape bearing again
        self.state = "following"
        self.reason = ""
        self._blocked = 0
        self.monitor.reset(self.t)

    def hold(self, seconds: float, reason: str) -> None:
        """Stand still for ``seconds`` (sensing on), then ask for a plan again: the answer to a
        replan that found no way while sensed obstacles may still clear (walkers move on)."""
        if self.sub is not None and self.state not in ("failed", "reached"):
            self._hold = (self.t + float(seconds), reason)

    def fail(self, reason: str) -> None:
        """The planner says there is no path: stop and report ``failed`` with ``reason``."""
        self.state = "failed"
        self.reason = reason or "failed"

    def start_recovery(self) -> None:
        """Begin the recovery manoeuvre now (the node's replan-loop escalation)."""
        if self.state in ("following", "recovering"):
            self._start_recovery()

    def clear_path(self) -> None:
        """Forget the path: stop and go idle."""
        self.sub = None
        self.state = "idle"
        self.reason = ""

    # -- the control cycle ---------------------------------------------------------------------
    def step(self, s: RobotState, obstacles_xy: np.ndarray | None = None,
             movers: np.ndarray | None = None, beams: Beams | None = None) -> DWAOutput:
        """One control cycle of ``dt``: the command for state ``s`` given this cycle's sensed points
        and the moving discs ``movers`` ``(N, 5)`` (x, y, vx, vy, r) predicted in the rollouts.

        ``beams``: the scan the points came from. With it, what is sensed is also forgotten (a
        beam passing through a remembered point clears it, an unseen one expires after
        ``sensed_decay``) and the new points are tracked: moving tracks join ``movers``, their
        points never become map obstacles. Without it every sensed point is kept for good.
        """
        self.t += self.p.dt
        if beams is not None and self.p.moving_world:
            cells, tracked = self._perceive(s, obstacles_xy, beams)
            if len(tracked):
                movers = tracked if movers is None or len(movers) == 0 else np.vstack([movers, tracked])
        else:
            cells = self._sense(s, obstacles_xy)
            self._freed, self._tracks = _NO_CELLS, ()
        self._movers = movers  # for the recovery's escape bearing
        win = dynamic_window(s.v, s.w, self.p)
        if self.sub is None or self.state in ("idle", "failed", "reached"):
            v, w = _stop(s, win)
            reason = self.reason if self.state == "failed" else ""
            return DWAOutput(v, w, self.state, reason, self.sub.index if self.sub else 0,
                             obstacle_cells=cells, freed_cells=self._freed, tracks=self._tracks)
        sub = self.sub
        if self._hold is not None:  # waiting for the way to clear: stand, keep sensing, then ask again
            until, why = self._hold
            v, w = _stop(s, win)
            if self.t + 1e-9 < until:
                self.state = "recovering"
                return DWAOutput(v, w, "recovering", why, sub.index, obstacle_cells=cells,
                                 freed_cells=self._freed, tracks=self._tracks)
            self._hold = None
            self._last_replan = self.t
            self.state = "recovering"
            return DWAOutput(v, w, "recovering", why, sub.index, replan=True, obstacle_cells=cells,
                             freed_cells=self._freed, tracks=self._tracks)
        sub.update(s.x, s.y)
        gx, gy = sub.goal
        if sub.is_last and math.hypot(gx - s.x, gy - s.y) <= self.p.goal_tolerance:
            # inside the goal circle: stop there (the speed profile has slowed the approach)
            v, w = _stop(s, win)
            if abs(s.v) <= self.p.stop_speed:
                self.state = "reached"
                return DWAOutput(v, w, "reached", "", sub.index, obstacle_cells=cells,
                                 freed_cells=self._freed, tracks=self._tracks)
            return DWAOutput(v, w, "following", "stopping at the goal", sub.index, obstacle_cells=cells,
                             freed_cells=self._freed, tracks=self._tracks)

        replan, reason = False, ""
        cap = sub.speed_cap(s.x, s.y)
        held = False  # standing at the traffic layer's stop line: waiting, not stuck
        if self.traffic_stop is not None:
            room = max(self.traffic_stop - _TRAFFIC_MARGIN, 0.0)
            cap = min(cap, math.sqrt(2.0 * self.p.profile_decel * room))
            held = room < _TRAFFIC_WAIT and abs(s.v) <= self.p.dec_v * self.p.dt
        if held:
            self.monitor.reset(self.t)
        if len(cells) and self._path_blocked(s, cells):
            self._pending = True  # deferred, not dropped, while the replan period runs
        if self._pending and self.t - self._last_replan >= self.p.replan_period - 1e-9:
            replan, reason = True, "sensed obstacle on the path"
        if self.t < self._recover_until:
            self.monitor.reset(self.t)  # the manoeuvre is judged by its own end, not by progress
        elif not held and self.monitor.update(self.t, sub.remaining(s.x, s.y)):
            replan, reason = True, "no progress"
            self._start_recovery()

        ev = evaluate(s.x, s.y, s.theta, s.v, s.w, dynamic_window(s.v, s.w, self.p, cap), sub.leg(),
                      self.obstacles, self.radius, self.p, s.vy, movers)
        self.last_eval = ev
        vy = 0.0
        if held:
            self._blocked = 0
        elif ev.best >= 0 and abs(s.v) <= self.p.dec_v * self.p.dt and ev.v[ev.best] <= 0.0 \
                and self.t >= self._recover_until:
            self._blocked += 1  # standing (or turning on the spot) by choice counts as blocked too
        elif ev.best < 0 and abs(s.v) <= self.p.dec_v * self.p.dt:
            self._blocked += 1
        else:
            self._blocked = 0
        if self._blocked >= self.p.blocked_cycles:
            self._blocked = 0
            replan, reason = True, "blocked: no admissible command"
            self._start_recovery()

        if self.t < self._recover_until:
            out = self._recover(s, win, ev, reason, replan, cells)
            if out is not None:
                return out
        if ev.best < 0:
            v, w = brake_command(s.v, s.w, win)
            self.state = "recovering"
            return self._out(v, w, 0.0, "recovering", reason or "no admissible command: braking",
                             replan, cells, ev, -1)
        self.state = "following"
        b = ev.best
        v, w = float(ev.v[b]), float(ev.w[b])
        vy = float(ev.vy[b])
        if held and not reason:
            reason = self.traffic_reason or "waiting for traffic"
        return self._out(v, w, vy, "following", reason, replan, cells, ev, b)

    # -- helpers -------------------------------------------------------------------------------
    def _start_recovery(self) -> None:
        self._recover_until = self.t + self.p.recovery_time
        self._escape = None
        self.monitor.reset(self.t)

    def _recover(self, s: RobotState, win, ev: Evaluation, reason: str, replan: bool,
                 cells: np.ndarray) -> DWAOutput | None:
        """The recovery manoeuvre: turn in place toward the escape bearing, then creep along it.

        Returns None once the escape is driven (back to following), else the command.
        """
        assert self.sub is not None
        if self._escape is None:
            c0 = float(self.obstacles.clearance(np.array([s.x]), np.array([s.y]), 2.0)[0])
            limit = collision_limit(c0, self.radius, self.p)
            bearing = escape_bearing(self.obstacles, s.x, s.y, limit, self.sub.leg(), self.p,
                                     self.p.escape_distance, movers=self._movers)
            self._escape = [bearing, s.x, s.y, False]  # bearing, start of the creep, creeping
        bearing, x0, y0, creeping = self._escape
        err = float(wrap_angle(bearing - s.theta))
        if not creeping and abs(err) < self.p.recovery_heading and abs(s.w) <= self.p.acc_w * self.p.dt:
            self._escape = [bearing, s.x, s.y, True]
            creeping, x0, y0 = True, s.x, s.y
        if creeping:
            if math.hypot(s.x - x0, s.y - y0) >= self.p.escape_distance:
                self._recover_until = -1.0  # escaped: back to following
                self._escape = None
                return None
            fwd = np.flatnonzero(ev.admissible & (ev.v > 0))
            if len(fwd) == 0:  # the way is shut after all: choose again
                self._escape = None
                v, w = brake_command(s.v, s.w, win)
                return self._out(v, w, 0.0, "recovering", reason or "recovery: escape blocked",
                                 replan, cells, ev, -1)
            # slow, straight: the admissible forward command nearest to (creep speed, no turn)
            # steer back onto the bearing at 1 rad/s per rad of error
            cost = np.abs(ev.v[fwd] - self.p.escape_speed) + 0.5 * np.abs(ev.w[fwd] - err)
            b = int(fwd[int(np.argmin(cost))])
            self.state = "recovering"
            return self._out(float(ev.v[b]), float(ev.w[b]), 0.0, "recovering",
                             reason or "recovery: creeping out", replan, cells, ev, b)
        self.state = "recovering"
        if abs(s.v) > 1e-6:
            # stop first, on the arc the last (admissible) command was checked on: turning while
            # still rolling would sweep an unchecked curve
            v, w = brake_command(s.v, s.w, win)
            return self._out(v, w, 0.0, "recovering", reason or "recovery: stopping", replan, cells, ev, -1)
        v, w, _ = rotate_command(s.theta, s.w, bearing, win, self.p)
        return self._out(v, w, 0.0, "recovering", reason or "recovery: turning to the escape bearing",
                         replan, cells, ev, -1)

    def _out(self, v: float, w: float, vy: float, state: str, reason: str, replan: bool,
             cells: np.ndarray, ev: Evaluation, b: int) -> DWAOutput:
        if replan:
            self._last_replan = self.t
            self._pending = False
        scores: dict[str, float] = {}
        if b >= 0:
            scores = {k: float(a[b]) for k, a in ev.terms.items()}
            scores["total"] = float(ev.total[b])
        out = DWAOutput(v, w, state, reason, self.sub.index if self.sub else 0, scores, replan, cells, vy=vy,
                        freed_cells=self._freed, tracks=self._tracks)
        if self.debug:
            cand = np.stack([ev.xs, ev.ys], axis=-1)
            chosen = cand[b] if b >= 0 else None
            out = out._replace(candidates=cand, candidate_scores=ev.total.copy(), chosen=chosen)
        return out

    def _perceive(self, s: RobotState, obstacles_xy: np.ndarray | None,
                  beams: Beams) -> tuple[np.ndarray, np.ndarray]:
        """Clearing and tracking (issue 11): ``(new blocked cells, moving discs (N, 5))``.

        Only the hits off the static map are tracked and remembered: the map's walls are known.
        A hit on a moving track is the track's, never a map obstacle; the memory the rollouts
        see is its static points; cells a beam proved empty are handed on as freed.
        """
        xy = np.zeros((0, 2)) if obstacles_xy is None else np.asarray(obstacles_xy, dtype=float)
        xy = xy.reshape(-1, 2)
        g = self.grid
        if len(xy):
            keep, ij = classify_hits(xy, s.x, s.y, self.p.sensed_range, g.blocked, g.origin_x, g.origin_y,
                                     g.resolution)
            new_xy = xy[keep]
        else:
            new_xy, ij = xy, _NO_CELLS
        moving = np.zeros((0, 5))
        discs = None
        if self.tracker is not None:
            tracks = self.tracker.update(new_xy, self.t, (s.x, s.y))
            self._tracks = tuple(tracks)
            # a walker that stops is still a walker: once a track moved, its points never become
            # map obstacles (a person waiting in an aisle would otherwise close it for the planner)
            tp = self.tracker.p
            for k in tracks:  # moving for a while (a new track's velocity is a guess at first)
                if k.static or k.speed <= tp.moving_speed:
                    self._moving_since.pop(k.id, None)
                elif self.t - self._moving_since.setdefault(k.id, self.t) >= _WALKER_TIME - 1e-9:
                    self._moved.add(k.id)
                if k.id in self._moved:
                    if not k.static:
                        self._still_since.pop(k.id, None)
                    elif self.t - self._still_since.setdefault(k.id, self.t) >= _STILL_TIME - 1e-9:
                        self._moved.discard(k.id)
                        self._still_since.pop(k.id, None)
            mv = [k for k in tracks if (not k.static and k.speed > tp.moving_speed) or k.id in self._moved]
            if mv:
                fitted = np.array([[k.x, k.y, k.vx, k.vy, k.radius] for k in mv])
                moving = cover_hits(fitted, new_xy, (s.x, s.y))
                discs = moving[:, [0, 1, 4]]
        else:
            self._tracks = ()
        added, _ = self.memory.observe(beams, self.t, points=new_xy, cells=ij, moving_discs=discs)
        self._freed = self.memory.freed_by_beams
        self._reported.difference_update(map(tuple, self._freed.tolist()))
        self.obstacles.set_points(self.memory.static_points)
        own = g.world_to_cell(s.x, s.y)
        # news only: a cell the memory forgot for a while and sees again is no news to the planner;
        # and a cell is news once it stayed blocked for report_delay (a walker just seen is not yet
        # told from a wall)
        cand = self._candidates
        for c in map(tuple, added.tolist()):
            cand.setdefault(c, self.t)
        if cand:
            blocked = set(map(tuple, self.memory.cells.tolist()))
            for c in [c for c in cand if c not in blocked]:
                del cand[c]
        ready = [c for c, t0 in cand.items() if self.t - t0 >= self.p.report_delay - 1e-9]
        for c in ready:
            del cand[c]
        new = sorted(c for c in ready if c not in self._reported and c != own)
        self._reported.update(new)
        return np.array(new, dtype=np.int64).reshape(-1, 2), moving

    def _sense(self, s: RobotState, obstacles_xy: np.ndarray | None) -> np.ndarray:
        """Remember this cycle's sensed points; return the raw cells newly believed blocked.

        Points within ``sensed_range`` that are not on the static map are new obstacles
        (``sensing.classify_hits``: the tolerance and the nudge along the beam are there).
        """
        if obstacles_xy is None:
            return _NO_CELLS
        xy = np.asarray(obstacles_xy, dtype=float).reshape(-1, 2)
        if xy.size == 0:
            return _NO_CELLS
        g = self.grid
        keep, ij = classify_hits(xy, s.x, s.y, self.p.sensed_range, g.blocked, g.origin_x, g.origin_y,
                                 g.resolution)
        if len(ij) == 0:
            return _NO_CELLS
        self.obstacles.add_points(xy[keep])  # hits on the known map add nothing
        ij = np.unique(ij, axis=0)
        own = g.world_to_cell(s.x, s.y)
        new = [tuple(c) for c in ij.tolist() if tuple(c) not in self._reported and tuple(c) != own]
        if not new:
            return _NO_CELLS
        self._reported.update(new)
        return np.array(new, dtype=np.int64).reshape(-1, 2)

    def _path_blocked(self, s: RobotState, cells: np.ndarray) -> bool:
        """True when a new cell lies within the footprint (+ margin + half a cell) of the path ahead."""
        assert self.sub is not None
        g = self.grid
        reach = self.radius + self.p.safety_margin + 0.75 * g.resolution
        return bool((self.sub.distance_ahead(s.x, s.y, g.cells_to_world(cells)) < reach).any())


def _stop(s: RobotState, win) -> tuple[float, float]:
    """Brake to a stop within the window: on the current arc while rolling, then the turn."""
    if abs(s.v) > 1e-6:
        return brake_command(s.v, s.w, win)
    return min(max(0.0, win.v_lo), win.v_hi), min(max(0.0, win.w_lo), win.w_hi)


def warm_up(params: DWAParams | None = None, robot_radius: float = ROBOT_RADIUS) -> None:
    """Run the whole controller once on a small map, so that every compiled kernel (numba's
    cache is loaded lazily, on a kernel's first call) and numpy path is loaded before the
    first real cycle: a service calls this before it announces itself ready.

    Measured in a lockstep run: without it the first plan's ``set_path`` and the first cycle
    took about 0.2 s of kernel loading inside the mission, where the AGV waits.
    """
    blocked = np.zeros((12, 12), dtype=bool)
    blocked[4:8, 6] = True
    grid = Grid(blocked, resolution=1.0)
    ctrl = DWAController(grid, params or DWAParams(), robot_radius=robot_radius)
    ctrl.set_path(np.array([[1.5, 5.5], [5.5, 9.5], [10.5, 5.5]]))
    pts = np.array([[3.0, 6.0], [3.2, 6.2], [2.5, 7.5]])
    state = RobotState(1.5, 5.5, 0.8, 0.0, 0.0)
    for debug in (False, True):
        ctrl.debug = debug
        ctrl.step(state, pts)
    ctrl.step(state, None)
    # the traffic stop's progress along the route (the traffic layer's kernel too)
    from services.core.lanes import RouteTrack

    RouteTrack(grid, np.array([[1.5, 5.5], [5.5, 9.5], [10.5, 5.5]]), robot_radius).progress(1.5, 5.5)
    # the moving-world path (issue 11): tracking, clearing and prediction kernels, with a disc
    # walking past a scanning sensor and another robot announced as a mover
    mw = DWAController(grid, msgspec.structs.replace(params or DWAParams(), moving_world=True),
                       robot_radius=robot_radius)  # fmt: skip
    mw.set_path(np.array([[1.5, 5.5], [5.5, 9.5], [10.5, 5.5]]))
    angles = np.linspace(-math.pi, math.pi, 180, endpoint=False)
    peer = np.array([[9.0, 2.0, 0.0, 0.5, robot_radius]])
    for k in range(8):
        cx, cy, r = 4.0, 3.0 + 0.08 * k, 0.3
        dx, dy = np.cos(angles), np.sin(angles)
        fx, fy = state.x - cx, state.y - cy
        b = fx * dx + fy * dy
        disc = b * b - (fx * fx + fy * fy - r * r)
        rng = np.where(disc >= 0, -b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
        hit = np.isfinite(rng) & (rng > 0) & (rng < 8.0)
        ranges = np.where(hit, rng, 8.0)
        beams = Beams(state.x, state.y, angles, ranges, hit, 8.0)
        xy = np.column_stack([state.x + ranges * dx, state.y + ranges * dy])[hit]
        mw.step(state, xy, peer, beams)


_COVER_REACH = 0.3  # [m] hits this far outside a mover's disc are still taken as its own
_COVER_PAD = 0.02  # [m] a covered hit lies this far inside the grown disc


def cover_hits(movers: np.ndarray, hits: np.ndarray, sensor: tuple[float, float]) -> np.ndarray:
    """Movers ``(M, 5)`` with each radius grown to cover this cycle's hits on its near side.

    A disc fitted to a short near-side arc can sit a few centimetres to decimetres too far
    from the sensor (a walker seen from 0.7 m, another one beside it), and the AGV would then
    drive into the part it sees. A hit goes to its nearest mover when it lies within
    ``_COVER_REACH`` of that disc's surface and no farther from the sensor than the disc's
    centre (the side it is seen from: a neighbour's hits behind or beside it are not its
    own); a mover's radius becomes at least the distance to its farthest such hit (plus
    ``_COVER_PAD``), never more than ``_COVER_REACH`` above the fitted one: whatever was seen of
    it is inside its disc.
    """
    if len(movers) == 0 or len(hits) == 0:
        return movers
    out = movers.copy()
    d = np.hypot(hits[:, None, 0] - out[None, :, 0], hits[:, None, 1] - out[None, :, 1])  # (N, M)
    own = d.argmin(axis=1)
    dn = d[np.arange(len(hits)), own]
    sx, sy = sensor
    near_side = np.hypot(hits[:, 0] - sx, hits[:, 1] - sy) <= np.hypot(out[own, 0] - sx, out[own, 1] - sy)
    near = (dn <= out[own, 4] + _COVER_REACH) & near_side
    need = np.zeros(len(out))
    np.maximum.at(need, own[near], dn[near] + _COVER_PAD)
    out[:, 4] = np.maximum(out[:, 4], np.minimum(need, out[:, 4] + _COVER_REACH))
    return out
