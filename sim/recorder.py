"""Rerun recording of a simulation run: the only module of agv-nav that imports rerun.

The recorder is a *consumer* of state: the simulator node hands it what it already has
(map, obstacles, poses, scans, plans, DWA debug) and it writes entities on a ``sim_time``
timeline (plus a ``sim_step`` sequence). Entity paths are constants (``ENTITY_*``); fixed
data is logged ``static=True``. Positions are true world metres; the 2D view shows them
with ``y`` up by a mirroring transform on ``/world`` (Rerun's 2D views point ``y`` down).

A recording written with ``path=`` is complete (it has its footer, ``rerun rrd verify``
passes) once :meth:`Recorder.close` ran: the simulator node calls it on normal exit,
SIGTERM and Ctrl-C. After a hard kill the file holds every flushed step but no footer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = [
    "ENTITY_EVENTS",
    "ENTITY_MAP",
    "ENTITY_MOVERS",
    "ENTITY_OBSTACLES",
    "ENTITY_SENSED",
    "Recorder",
    "blueprint",
    "entity",
]

ENTITY_MAP = "/world/map"
ENTITY_OBSTACLES = "/world/obstacles"  # true random obstacles (unknown to the planner)
ENTITY_MOVERS = "/world/movers"  # moving discs and walkers, where they are at each step
ENTITY_SENSED = "/world/sensed"  # obstacle cells reported by the DWA on agv/map/updates
ENTITY_EVENTS = "/events"

_FREE = (235, 235, 235)
_WALL = (40, 40, 40)
_PATH = (30, 110, 230)
_AGV = (230, 120, 20)
# a fleet: each further robot its own body and plan colour (the first keeps _AGV and _PATH)
_FLEET = (
    ((230, 120, 20), (30, 110, 230)),
    ((200, 40, 160), (120, 60, 200)),
    ((20, 160, 120), (20, 120, 90)),
    ((200, 170, 0), (150, 120, 0)),
    ((220, 50, 50), (160, 30, 30)),
    ((90, 90, 90), (40, 40, 40)),
)
_CAND = (160, 160, 160, 90)
_CHOSEN = (0, 170, 0)
_OBST = (150, 150, 150)
_MOVER = (90, 90, 90)
_SENSED = (220, 40, 40)
_SCAN = (250, 60, 160)
_TRACK_MOVING = (255, 140, 0)  # tracked movers (orange), their velocity and predicted path
_TRACK_STATIC = (120, 120, 120)  # tracks judged still

_LEVELS = {"INFO": rr.TextLogLevel.INFO, "WARN": rr.TextLogLevel.WARN, "ERROR": rr.TextLogLevel.ERROR}


def entity(robot: str, leaf: str) -> str:
    """Entity path of one robot's item, e.g. ``entity("agv1", "pose")`` -> ``/world/agv1/pose``.

    Plots live under ``/plots/<robot>/<leaf>`` (``v``, ``w``, ``heading``, ``clearance``).
    """
    if leaf in ("v", "w", "heading", "clearance"):
        return f"/plots/{robot}/{leaf}"
    return f"/world/{robot}/{leaf}"


def blueprint(robots: Sequence[str]) -> rrb.Blueprint:
    """Default layout: the map view beside v / w / heading / clearance plots and the event log."""
    plots = []
    for leaf, name in (
        ("v", "Linear velocity [m/s]"),
        ("w", "Angular velocity [rad/s]"),
        ("heading", "Heading [rad]"),
        ("clearance", "Clearance [m]"),
    ):
        plots.append(
            rrb.TimeSeriesView(origin="/plots", contents=[entity(r, leaf) for r in robots], name=name)
        )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/", contents=["/world/**"], name="Map"),
            rrb.Vertical(*plots, rrb.TextLogView(origin=ENTITY_EVENTS, name="Events")),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=True,
    )


class Recorder:
    """Writes one simulation run to a ``.rrd`` file (``path``) and/or a spawned viewer.

    ``robot_radius`` [m] is the footprint disc drawn around each pose; ``trajectory_every``
    sets how often (in steps) the whole driven trajectory is re-logged as one line strip.
    """

    def __init__(
        self,
        robots: Sequence[str],
        *,
        path: str | None = None,
        spawn: bool = False,
        robot_radius: float = 0.3,
        recording_id: str | None = None,
        trajectory_every: int = 10,
    ) -> None:
        if path is None and not spawn:
            raise ValueError("Recorder needs a file path, spawn=True, or both")
        self.robots = list(robots)
        self.robot_radius = float(robot_radius)
        self.trajectory_every = max(1, int(trajectory_every))
        self._rec = rr.RecordingStream("agv-nav-sim", recording_id=recording_id)
        if not self._rec.is_enabled():
            raise RuntimeError(
                "Rerun logging is disabled in this environment (RERUN=off?): "
                f"cannot record to {path or 'a viewer'}"
            )
        bp = blueprint(self.robots)
        if spawn:
            self._rec.spawn(default_blueprint=bp)
        if path is not None:
            if spawn:
                # Both sinks: the viewer and the file. set_sinks replaces the spawn sink.
                self._rec.set_sinks(rr.GrpcSink(), rr.FileSink(path))
                self._rec.send_blueprint(bp)
            else:
                self._rec.save(path, default_blueprint=bp)
        self._traj: dict[str, list[tuple[float, float]]] = {r: [] for r in self.robots}
        self._closed = False
        self._log("/world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)  # y up on screen
        self._log(
            "/world",
            rr.AnnotationContext([(0, "free", _FREE), (1, "occupied", _WALL)]),
            static=True,
        )
        for r in self.robots:
            self._log(entity(r, "v"), rr.SeriesLines(names=f"{r} v [m/s]", colors=[(0, 160, 0)]), static=True)
            self._log(
                entity(r, "w"), rr.SeriesLines(names=f"{r} w [rad/s]", colors=[(200, 60, 0)]), static=True
            )
            self._log(entity(r, "heading"), rr.SeriesLines(names=f"{r} heading [rad]"), static=True)
            self._log(entity(r, "clearance"), rr.SeriesLines(names=f"{r} clearance [m]"), static=True)

    # -- plumbing --------------------------------------------------------------------------
    def _log(self, path: str, *items: object, static: bool = False) -> None:
        if not self._closed:
            self._rec.log(path, *items, static=static)

    def _time(self, k: int, t: float) -> None:
        self._rec.set_time("sim_step", sequence=int(k))
        self._rec.set_time("sim_time", duration=float(t))

    # -- static data -----------------------------------------------------------------------
    def log_map(self, blocked: np.ndarray, resolution: float, origin_x: float, origin_y: float) -> None:
        """The static occupancy grid (``blocked[j, i]``, row j grows with y) as a segmentation image."""
        img = np.ascontiguousarray(np.asarray(blocked, dtype=bool).astype(np.uint8))
        self._log(
            ENTITY_MAP,
            rr.Transform3D(translation=[origin_x, origin_y, 0.0], scale=float(resolution)),
            static=True,
        )
        self._log(ENTITY_MAP, rr.SegmentationImage(img, draw_order=-10.0), static=True)

    def log_obstacles(self, boxes_min: np.ndarray, boxes_size: np.ndarray) -> None:
        """True random obstacles as axis-aligned boxes (``(K, 2)`` lower-left corners and sizes [m])."""
        mins = np.asarray(boxes_min, dtype=float).reshape(-1, 2)
        sizes = np.asarray(boxes_size, dtype=float).reshape(-1, 2)
        self._log(
            ENTITY_OBSTACLES,
            rr.Boxes2D(mins=mins, sizes=sizes, colors=[_OBST], labels=None, draw_order=-5.0),
            static=True,
        )

    def log_obstacle_discs(self, centers: np.ndarray, radii: np.ndarray) -> None:
        """True random obstacles given as discs (``(K, 2)`` centres and ``(K,)`` radii [m])."""
        c = np.asarray(centers, dtype=float).reshape(-1, 2)
        self._log(
            ENTITY_OBSTACLES,
            rr.Points2D(c, radii=np.asarray(radii, dtype=float).reshape(-1), colors=[_OBST], draw_order=-5.0),
            static=True,
        )

    # -- time-varying data -----------------------------------------------------------------
    def log_movers(self, k: int, t: float, state: np.ndarray) -> None:
        """Moving obstacles at one step: ``(M, 5)`` x, y, r [m], vx, vy [m/s]
        (``World.movers_state``); discs where they are, arrows of one second's travel."""
        st = np.asarray(state, dtype=float).reshape(-1, 5)
        self._time(k, t)
        self._log(ENTITY_MOVERS, rr.Points2D(st[:, :2], radii=st[:, 2], colors=[_OBST], draw_order=-4.0))
        arrows = rr.Arrows2D(origins=st[:, :2], vectors=st[:, 3:5], colors=[_MOVER])
        self._log(f"{ENTITY_MOVERS}/velocity", arrows)

    def log_sensed(self, k: int, t: float, centers: np.ndarray, size: float) -> None:
        """All obstacle cells sensed so far (cell centres [m], cell size [m])."""
        c = np.asarray(centers, dtype=float).reshape(-1, 2)
        self._time(k, t)
        self._log(
            ENTITY_SENSED,
            rr.Boxes2D(centers=c, half_sizes=np.full_like(c, size / 2.0), colors=[_SENSED], draw_order=-4.0),
        )

    def colours(self, robot: str) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
        """``(body, plan)`` colours of ``robot``: by its place among the recorded robots."""
        robots = list(self.robots)
        k = robots.index(robot) if robot in robots else len(robots) + sum(map(ord, robot))
        return _FLEET[k % len(_FLEET)]

    def log_plan(self, k: int, t: float, robot: str, waypoints: np.ndarray) -> None:
        """The global key-point path (start, turning points, goal) and its key points."""
        wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        self._time(k, t)
        path = self.colours(robot)[1]
        self._log(entity(robot, "plan"), rr.LineStrips2D([wp], colors=[path], radii=0.05))
        self._log(entity(robot, "plan/keypoints"), rr.Points2D(wp, colors=[path], radii=0.15))

    def log_state(
        self,
        k: int,
        t: float,
        robot: str,
        x: float,
        y: float,
        theta: float,
        v: float,
        w: float,
        clearance: float | None = None,
        scan_xy: np.ndarray | None = None,
    ) -> None:
        """One simulation step of one robot: pose, footprint, heading, trajectory, scan, plots."""
        self._time(k, t)
        body = self.colours(robot)[0]
        self._log(entity(robot, "pose"), rr.Points2D([[x, y]], radii=0.08, colors=[body], labels=[robot]))
        self._log(
            entity(robot, "footprint"), rr.Points2D([[x, y]], radii=self.robot_radius, colors=[(*body, 70)])
        )
        arrow = max(self.robot_radius, 0.3) * 1.6
        self._log(
            entity(robot, "direction"),
            rr.Arrows2D(
                origins=[[x, y]], vectors=[[arrow * math.cos(theta), arrow * math.sin(theta)]], colors=[body]
            ),
        )
        traj = self._traj.setdefault(robot, [])
        traj.append((float(x), float(y)))
        if len(traj) % self.trajectory_every == 1 or self.trajectory_every == 1:
            self._log_trajectory(robot)
        if scan_xy is not None:
            self._log(
                entity(robot, "scan"),
                rr.Points2D(np.asarray(scan_xy, float).reshape(-1, 2), radii=0.04, colors=[_SCAN]),
            )
        self._log(entity(robot, "v"), rr.Scalars(float(v)))
        self._log(entity(robot, "w"), rr.Scalars(float(w)))
        self._log(entity(robot, "heading"), rr.Scalars(float(theta)))
        if clearance is not None and math.isfinite(clearance):
            self._log(entity(robot, "clearance"), rr.Scalars(float(clearance)))

    def _log_trajectory(self, robot: str) -> None:
        traj = self._traj.get(robot) or []
        if len(traj) >= 2:
            self._log(
                entity(robot, "trajectory"),
                rr.LineStrips2D([np.asarray(traj)], colors=[self.colours(robot)[0]], radii=0.03),
            )

    def log_debug(
        self,
        k: int,
        t: float,
        robot: str,
        candidates: Sequence[Sequence[Sequence[float]]],
        chosen: Sequence[Sequence[float]],
    ) -> None:
        """DWA candidate rollouts (grey) and the chosen one (green), from ``dwa/debug``."""
        self._time(k, t)
        strips = [np.asarray(c, dtype=float).reshape(-1, 2) for c in candidates if len(c) >= 2]
        if strips:
            self._log(entity(robot, "dwa/candidates"), rr.LineStrips2D(strips, colors=[_CAND], radii=0.01))
        ch = np.asarray(chosen, dtype=float).reshape(-1, 2)
        if len(ch) >= 2:
            self._log(entity(robot, "dwa/chosen"), rr.LineStrips2D([ch], colors=[_CHOSEN], radii=0.04))

    def log_tracks(self, k: int, t: float, robot: str, tracks: Sequence, horizon: float = 3.0) -> None:
        """The DWA's obstacle tracks (``agv/<robot>/tracks``): discs, velocity arrows, and the
        predicted paths over ``horizon`` [s] of the moving ones (what its rollouts avoid)."""
        self._time(k, t)
        xy = np.array([[tr.x, tr.y] for tr in tracks], dtype=float).reshape(-1, 2)
        vel = np.array([[tr.vx, tr.vy] for tr in tracks], dtype=float).reshape(-1, 2)
        rad = np.array([tr.radius for tr in tracks], dtype=float)
        colors = [_TRACK_STATIC if tr.static else _TRACK_MOVING for tr in tracks]
        labels = [f"#{tr.id} {math.hypot(tr.vx, tr.vy):.2f} m/s" for tr in tracks]
        self._log(entity(robot, "tracks"), rr.Points2D(xy, radii=rad, colors=colors, labels=labels))
        self._log(entity(robot, "tracks/velocity"), rr.Arrows2D(origins=xy, vectors=vel, colors=colors))
        moving = [i for i, tr in enumerate(tracks) if not tr.static]
        strips = [np.array([xy[i], xy[i] + vel[i] * horizon]) for i in moving]
        self._log(entity(robot, "tracks/predicted"),
                  rr.LineStrips2D(strips, colors=[_TRACK_MOVING], radii=0.02))  # fmt: skip

    def log_event(self, k: int, t: float, text: str, level: str = "INFO") -> None:
        """A text event (plan received, sub-target switched, replan, reached, ...)."""
        self._time(k, t)
        self._log(ENTITY_EVENTS, rr.TextLog(text, level=_LEVELS.get(level, rr.TextLogLevel.INFO)))

    # -- end ---------------------------------------------------------------------------------
    def close(self) -> None:
        """Write the last trajectory, flush and finalize the file (idempotent)."""
        if self._closed:
            return
        for r in self._traj:
            self._log_trajectory(r)
        self._closed = True
        self._rec.flush()
        self._rec.disconnect()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
