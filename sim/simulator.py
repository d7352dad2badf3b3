"""The AGV simulator: fixed-step kinematics, limits, collisions, watchdog, sensing.

One ``step`` first moves the world's moving discs (they bounce off everything, robots
included) and walkers (they wait rather than touch anything), then advances every robot by
``dt``: the command (or the watchdog's braking) is clamped to the Table 2 limits (eqs. 5 and
6), the pose advances by eq. 4, and the disc
footprint is checked along the straight displacement every ``collision_step`` metres against
the static map, the random obstacles and the other robots. On contact the robot stays at the
last free sub-step, its velocities drop to zero, and one collision is counted per contact
(a robot pushing on or sliding along what it touches is not counted
again until it has moved ``collision_step`` away). Deterministic for a seed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from sim.kinematics import State, brake_command, clamp_command, integrate
from sim.params import SimParams
from sim.sensors import RangeSensor, Scan
from sim.world import World

__all__ = ["Collision", "Simulator"]


@dataclass(frozen=True)
class Collision:
    """One contact: which robot, when, where it stopped, and what it touched."""

    robot: str
    t: float  # [s] simulated time at the end of the step
    k: int  # step index at the end of the step
    x: float  # [m] pose where the robot stopped
    y: float
    other: str  # "world" (map or random obstacle) or the other robot's id


def _command(robot_id: str, cmd) -> tuple[float, float]:
    try:
        v, w = (float(c) for c in cmd)
    except (TypeError, ValueError):
        raise ValueError(f"command for robot {robot_id!r} must be (v, w) numbers, got {cmd!r}") from None
    return v, w


@dataclass
class _Robot:
    state: State
    cmd: tuple[float, float] = (0.0, 0.0)
    last_cmd_t: float = 0.0  # [s] when the last command arrived
    braking: bool = False  # the watchdog is in charge
    in_contact: bool = False
    odom: State | None = None


class Simulator:
    """Several AGVs in one ``World``; each is an obstacle to the others."""

    def __init__(
        self,
        world: World,
        params: SimParams | None = None,
        robots: Mapping[str, tuple] | None = None,
        seed: int = 0,
        sensor: RangeSensor | None = None,
    ) -> None:
        self.world = world
        self.params = params or SimParams()
        self.sensor = sensor or RangeSensor(self.params.sensor)
        self.rng = np.random.default_rng(seed)
        self.t = 0.0  # [s]
        self.k = 0  # step index; t = k * dt
        self.collisions: list[Collision] = []
        self._robots: dict[str, _Robot] = {}
        for rid, pose in (robots or {}).items():
            self.add_robot(rid, *pose)

    # -- robots --------------------------------------------------------------------------------
    @property
    def robot_ids(self) -> list[str]:
        return list(self._robots)

    def add_robot(self, robot_id: str, x: float, y: float, theta: float = 0.0) -> None:
        """Place a robot at rest; its footprint must be on the map and touch nothing."""
        if robot_id in self._robots:
            raise ValueError(f"robot {robot_id!r} already exists")
        if not all(math.isfinite(v) for v in (x, y, theta)):
            raise ValueError(f"robot {robot_id!r}: pose must be finite, got ({x}, {y}, {theta})")
        r = self.params.robot_radius
        d = self.world.distance([[x, y]], self._discs(exclude=None), reach=r)[0]
        if d < r:
            raise ValueError(
                f"robot {robot_id!r} at ({x:.3f}, {y:.3f}) overlaps an obstacle or the map edge "
                f"(clearance {d - r:.3f} m for radius {r} m)"
            )
        self._robots[robot_id] = _Robot(State(float(x), float(y), float(theta), 0.0, 0.0), last_cmd_t=self.t)
        self._robots[robot_id].odom = self._noisy(self._robots[robot_id].state)

    def state(self, robot_id: str) -> State:
        """True state of a robot."""
        return self._robot(robot_id).state

    def odometry(self, robot_id: str) -> State:
        """What the robot believes: the true state, plus Gaussian noise if configured."""
        return self._robot(robot_id).odom or self._robot(robot_id).state

    def scan(self, robot_id: str) -> Scan:
        """A range-sensor sweep from the robot's true pose; other robots are obstacles."""
        s = self._robot(robot_id).state
        return self.sensor.scan(self.world, s.x, s.y, s.theta, self._discs(exclude=robot_id), rng=self.rng)

    def clearance(self, robot_id: str) -> float:
        """Distance [m] from the footprint's edge to the nearest true obstacle (capped)."""
        s = self._robot(robot_id).state
        r = self.params.robot_radius
        d = self.world.distance(
            [[s.x, s.y]], self._discs(exclude=robot_id), reach=self.params.clearance_cap + r
        )
        return float(d[0]) - r

    def mover_clearance(self, robot_id: str) -> float:
        """Distance [m] from the footprint's edge to the nearest moving obstacle (moving discs,
        walkers, other robots) where they are now; ``inf`` when nothing else moves."""
        s = self._robot(robot_id).state
        m = np.vstack([self.world.movers_state()[:, :3], self._discs(exclude=robot_id)])
        if not len(m):
            return math.inf
        return float(np.min(np.hypot(m[:, 0] - s.x, m[:, 1] - s.y) - m[:, 2])) - self.params.robot_radius

    def braking(self, robot_id: str) -> bool:
        """True while the watchdog brakes the robot (no command for longer than cmd_timeout)."""
        return self._robot(robot_id).braking

    # -- stepping ------------------------------------------------------------------------------
    def step(self, commands: Mapping[str, tuple[float, float]] | None = None) -> None:
        """Advance all robots by ``dt``; robots missing from ``commands`` got no command this step."""
        p = self.params
        commands = commands or {}
        unknown = set(commands) - set(self._robots)
        if unknown:
            raise KeyError(f"commands for unknown robot(s): {sorted(unknown)}")
        parsed = {rid: _command(rid, c) for rid, c in commands.items()}  # all checked before any move
        t_end = (self.k + 1) * p.dt
        if self.world.moves:
            self.world.move_obstacles(p.dt, self._discs(exclude=None), self._stopping_discs())
        for rid, rob in self._robots.items():
            if rid in parsed:
                rob.cmd, rob.last_cmd_t, rob.braking = parsed[rid], self.t, False
            elif self.t - rob.last_cmd_t >= p.cmd_timeout - 1e-9:
                rob.braking = True
            s = rob.state
            v, w = brake_command(s.v, s.w, p) if rob.braking else clamp_command(*rob.cmd, s.v, s.w, p)
            self._move(rid, rob, v, w, t_end)
        self.k += 1
        self.t = self.k * p.dt
        for rob in self._robots.values():
            rob.odom = self._noisy(rob.state)

    def _stopping_discs(self) -> np.ndarray:
        """``(K, 3)`` discs covering each moving robot's stopping path: its footprint along its
        heading over the braking distance ``v^2 / (2 a)`` (walkers do not step into it)."""
        p, out = self.params, []
        for rob in self._robots.values():
            s = rob.state
            d = s.v * s.v / (2.0 * p.a_v) if s.v > 0 else 0.0
            n = int(math.ceil(d / p.robot_radius)) if d > 0 else 0
            for i in range(1, n + 1):
                a = min(i * p.robot_radius, d)
                out.append((s.x + a * math.cos(s.theta), s.y + a * math.sin(s.theta), p.robot_radius))
        return np.array(out, dtype=float).reshape(-1, 3)

    def _move(self, rid: str, rob: _Robot, v: float, w: float, t_end: float) -> None:
        """Eq. 4 over dt, the footprint swept along the displacement in short sub-steps."""
        p = self.params
        s = rob.state
        if v == 0.0 and w == 0.0 and s.v == 0.0 and s.w == 0.0:
            return  # at rest and told to stay: nothing moves (wrapping the heading would change its last bit)
        x1, y1, th1 = integrate(s.x, s.y, s.theta, v, w, p.dt)
        n = max(int(math.ceil(abs(v) * p.dt / p.collision_step)), 1)
        f = np.arange(1, n + 1) / n
        pts = np.stack([s.x + f * (x1 - s.x), s.y + f * (y1 - s.y)], axis=1)
        # other robots are where they are now (already moved this step if earlier in order)
        d = self.world.distance(pts, self._discs(exclude=rid), reach=p.robot_radius + p.collision_step)
        bad = np.nonzero(d < p.robot_radius)[0]
        if len(bad) == 0:
            rob.state = State(x1, y1, th1, v, w)
            # a contact ends once the robot is clearly off the obstacle again (hysteresis)
            rob.in_contact = rob.in_contact and d[-1] < p.robot_radius + p.collision_step
            return
        k = int(bad[0])
        x, y = (s.x, s.y) if k == 0 else (float(pts[k - 1, 0]), float(pts[k - 1, 1]))
        # the heading turns in proportion to the free fraction of the step
        th = s.theta if k == 0 else integrate(0.0, 0.0, s.theta, 0.0, w, p.dt * k / n)[2]
        rob.state = State(x, y, th, 0.0, 0.0)
        if not rob.in_contact:
            self.collisions.append(Collision(rid, t_end, self.k + 1, x, y, self._what(rid, pts[k])))
        rob.in_contact = True

    # -- helpers -------------------------------------------------------------------------------
    def _robot(self, robot_id: str) -> _Robot:
        try:
            return self._robots[robot_id]
        except KeyError:
            raise KeyError(f"unknown robot {robot_id!r}; robots: {sorted(self._robots)}") from None

    def _discs(self, exclude: str | None) -> np.ndarray:
        r = self.params.robot_radius
        return np.array(
            [(b.state.x, b.state.y, r) for k, b in self._robots.items() if k != exclude], dtype=float
        ).reshape(-1, 3)

    def _what(self, rid: str, pt: np.ndarray) -> str:
        r = self.params.robot_radius
        for k, b in self._robots.items():
            if k != rid and math.hypot(b.state.x - pt[0], b.state.y - pt[1]) < 2 * r:
                return k
        m = self.world.movers_state()
        if len(m):
            d = np.hypot(m[:, 0] - pt[0], m[:, 1] - pt[1]) - m[:, 2]
            if float(d.min()) < r + self.params.collision_step:
                return "mover"
        return "world"

    def _noisy(self, s: State) -> State:
        p = self.params
        if p.odom_noise_xy <= 0 and p.odom_noise_theta <= 0:
            return s
        nx, ny = self.rng.normal(0.0, p.odom_noise_xy, 2) if p.odom_noise_xy > 0 else (0.0, 0.0)
        nt = self.rng.normal(0.0, p.odom_noise_theta) if p.odom_noise_theta > 0 else 0.0
        return State(s.x + float(nx), s.y + float(ny), s.theta + float(nt), s.v, s.w)
