"""Rerun recording of a simulation run: the only module of agv-nav that imports rerun.

The recorder is a *consumer* of state: the simulator node hands it what it already has
(map, obstacles, poses, scans, plans, DWA debug) and it writes entities on a ``sim_time``
timeline (plus a ``sim_step`` sequence). Entity paths are constants (``ENTITY_*``); fixed
data is logged ``static=True``. Positions are true world metres; the 2D view shows them
with ``y`` up by a mirroring transform on ``/world`` (Rerun's 2D views point ``y`` down).

A recording written with ``path=`` is complete (it has its footer, ``rerun rrd verify``
passes) once :meth:`Recorder.close` ran: the simulator node calls it on normal exit,
SIGTERM and Ctrl-C. After a hard kill the file holds every flushed step but no footer.

Live viewing, and what bounds memory on a long run (Rerun drops the *oldest* data beyond a
limit; static data such as the map is never dropped):

* ``serve=True`` hosts a gRPC server in the simulator process; a viewer connects with
  ``rerun rerun+http://127.0.0.1:PORT/proxy`` (:attr:`Recorder.url`), late viewers get the
  buffered history. ``memory_limit`` bounds that buffer.
* ``spawn=True`` starts a viewer process: ``viewer_memory_limit`` bounds its store,
  ``memory_limit`` the gRPC buffer of its own server.
* ``connect=URL`` streams to a viewer already running: that viewer's own ``--memory-limit``
  bounds it, this process holds no buffer beyond the SDK's send queue.
* ``path=`` grows on disk with the run; no memory limit applies to it.
"""

from __future__ import annotations

import logging
import math
import re
import socket
from collections.abc import Sequence
from urllib.parse import urlsplit

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = [
    "DEFAULT_MEMORY_LIMIT",
    "DEFAULT_SERVE_PORT",
    "DEFAULT_VIEWER_MEMORY_LIMIT",
    "ENTITY_EVENTS",
    "ENTITY_MAP",
    "ENTITY_MOVERS",
    "ENTITY_OBSTACLES",
    "ENTITY_SENSED",
    "ENTITY_STATUS",
    "Recorder",
    "blueprint",
    "check_memory_limit",
    "check_viewer_url",
    "entity",
]

log = logging.getLogger("agv_nav.sim.recorder")

ENTITY_MAP = "/world/map"
ENTITY_OBSTACLES = "/world/obstacles"  # true random obstacles (unknown to the planner)
ENTITY_MOVERS = "/world/movers"  # moving discs and walkers, where they are at each step
ENTITY_SENSED = "/world/sensed"  # obstacle cells reported by the DWA on agv/map/updates
ENTITY_EVENTS = "/events"
ENTITY_STATUS = "/status"  # one text log per robot: /status/<robot>

# Rerun's own default for a gRPC server's buffer, absolute so that the simulator's footprint does
# not depend on the RAM of the machine it runs on.
DEFAULT_MEMORY_LIMIT = "1GiB"
# A viewer is a desktop process: a share of the RAM (Rerun's default is 75 %); a quarter leaves
# room for the simulator and the services running beside it.
DEFAULT_VIEWER_MEMORY_LIMIT = "25%"
# 9876 is where a viewer started with plain `rerun` (or --spawn) listens: serve next to it.
DEFAULT_SERVE_PORT = 9877
SPAWN_PORT = 9876  # Rerun's default viewer port, used by spawn
_STATUS_LABEL = 40  # [characters] of the status shown in the pose label on the map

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

    Plots live under ``/plots/<robot>/<leaf>`` (``v``, ``w``, ``heading``, ``clearance``), the
    status log under ``/status/<robot>`` (a text log: not drawn in the map, one view lists all).
    """
    if leaf in _PLOTS:
        return f"/plots/{robot}/{leaf}"
    if leaf == "status":
        return f"{ENTITY_STATUS}/{robot}"
    return f"/world/{robot}/{leaf}"


_PLOTS = {
    "v": "Linear velocity [m/s]",
    "w": "Angular velocity [rad/s]",
    "heading": "Heading [rad]",
    "clearance": "Clearance [m]",
}

# Rerun's size grammar (re_format::parse_bytes; case matters: `Mb` would be megabits) or a
# share of the total RAM. Rerun itself accepts a bad string for a spawned viewer and fails later.
_MEMORY_LIMIT = re.compile(r"(\d+(?:\.\d*)?|\.\d+)(%|B|kB|MB|GB|TB|KiB|MiB|GiB|TiB)")
_URL_SCHEMES = ("rerun", "rerun+http", "rerun+https")


def check_memory_limit(text: str) -> str:
    """``text`` if it is a memory limit Rerun understands (``"2GiB"``, ``"500MB"``, ``"25%"``).

    Raises ``ValueError`` naming the accepted forms otherwise; zero is refused as well (it would
    keep nothing but static data).
    """
    m = _MEMORY_LIMIT.fullmatch(text.strip())
    if m is None:
        raise ValueError(
            f"memory limit {text!r}: expected a size such as 2GiB or 500MB "
            "(units B, kB, MB, GB, TB, KiB, MiB, GiB, TiB; case matters) or a share of the RAM such as 25%"
        )
    value = float(m.group(1))
    if m.group(2) == "%" and not 0.0 < value <= 100.0:
        raise ValueError(f"memory limit {text!r}: a share of the RAM is in (0, 100] %")
    if value <= 0.0:
        raise ValueError(f"memory limit {text!r}: must be more than zero")
    return text.strip()


def check_viewer_url(url: str) -> str:
    """``url`` if it names a Rerun viewer's proxy (``rerun+http://HOST:PORT/proxy``), else ``ValueError``."""
    try:
        parts = urlsplit(url)
        port = parts.port  # raises ValueError on a bad port
    except ValueError as exc:
        raise ValueError(f"viewer URL {url!r}: {exc}") from exc
    if parts.scheme not in _URL_SCHEMES or not parts.hostname or parts.path != "/proxy":
        raise ValueError(
            f"viewer URL {url!r}: expected rerun+http://HOST:PORT/proxy "
            "(scheme rerun://, rerun+http:// or rerun+https://, path /proxy)"
        )
    if port == 0:
        raise ValueError(f"viewer URL {url!r}: port 0")
    return url


def _check_port_free(bind: str, port: int) -> None:
    """Rerun's server only logs a port in use (and drops the data): find it out first."""
    if not 0 < port < 65536:
        raise ValueError(f"serve port {port}: expected 1..65535 (Rerun does not report a port it picked)")
    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((bind, port))
        except OSError as exc:
            raise OSError(f"cannot serve the recording on {bind}:{port}: {exc.strerror or exc}") from exc


def _check_reachable(url: str, timeout: float = 2.0) -> None:
    """A viewer must be listening already: the SDK drops what it cannot send within about 10 s."""
    parts = urlsplit(url)
    port = parts.port or (80 if parts.scheme == "rerun+http" else 443)
    try:
        socket.create_connection((parts.hostname, port), timeout=timeout).close()
    except OSError as exc:
        raise ConnectionError(
            f"no Rerun viewer at {url} ({exc.strerror or exc}): start one first "
            f"(rerun --port {port}) or serve from the simulator instead"
        ) from exc


def _single_blueprint(robots: Sequence[str]) -> rrb.Blueprint:
    """One robot (or none): the map view beside v / w / heading / clearance plots and the event log."""
    plots = [
        rrb.TimeSeriesView(origin="/plots", contents=[entity(r, leaf) for r in robots], name=name)
        for leaf, name in _PLOTS.items()
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/", contents=["/world/**"], name="Map"),
            rrb.Vertical(*plots, rrb.TextLogView(origin=ENTITY_EVENTS, name="Events")),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=True,
    )


def _robot_tab(robot: str) -> rrb.Container:
    """One robot's tab: its four plots in a 2 x 2 grid over its status log."""
    plots = [
        rrb.TimeSeriesView(origin=f"/plots/{robot}", contents=[entity(robot, leaf)], name=name)
        for leaf, name in _PLOTS.items()
    ]
    return rrb.Vertical(
        rrb.Grid(*plots, grid_columns=2),
        rrb.TextLogView(origin=entity(robot, "status"), name=f"{robot} status"),
        row_shares=[3, 1],
        name=robot,
    )


def blueprint(robots: Sequence[str]) -> rrb.Blueprint:
    """Default layout of a recording.

    One robot: the map beside its plots and the event log. A fleet: the map with every robot
    over the fleet's status log and the event log, beside one tab per robot (its plots and its
    status), so 20 robots are 20 tabs rather than 20 series in each plot.
    """
    if len(robots) <= 1:
        return _single_blueprint(robots)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="/", contents=["/world/**"], name="Fleet"),
                rrb.Tabs(
                    rrb.TextLogView(origin=ENTITY_STATUS, name="Fleet status"),
                    rrb.TextLogView(origin=ENTITY_EVENTS, name="Events"),
                    name="Logs",
                ),
                row_shares=[3, 1],
            ),
            rrb.Tabs(*[_robot_tab(r) for r in robots], active_tab=0, name="Robots"),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=True,
    )


class Recorder:
    """Writes one simulation run to a ``.rrd`` file (``path``) and/or live to a Rerun viewer.

    Sinks, any combination of them: ``path`` a file; ``spawn`` a viewer this process starts;
    ``serve`` a gRPC server in this process on ``serve_bind:serve_port`` that viewers connect
    to (:attr:`url`); ``connect`` a viewer already listening at that URL. ``memory_limit``
    bounds the gRPC buffer of ``serve`` (and of a spawned viewer's server),
    ``viewer_memory_limit`` the store of a spawned viewer: beyond them Rerun drops the oldest
    data. Both take Rerun's forms, ``"2GiB"``, ``"500MB"`` or ``"25%"`` of the RAM.

    ``robot_radius`` [m] is the footprint disc drawn around each pose; ``trajectory_every``
    sets how often (in steps) the whole driven trajectory is re-logged as one line strip.
    """

    def __init__(
        self,
        robots: Sequence[str],
        *,
        path: str | None = None,
        spawn: bool = False,
        serve: bool = False,
        serve_port: int = DEFAULT_SERVE_PORT,
        serve_bind: str = "127.0.0.1",
        connect: str | None = None,
        memory_limit: str = DEFAULT_MEMORY_LIMIT,
        viewer_memory_limit: str = DEFAULT_VIEWER_MEMORY_LIMIT,
        robot_radius: float = 0.3,
        recording_id: str | None = None,
        trajectory_every: int = 10,
    ) -> None:
        if path is None and not spawn and not serve and connect is None:
            raise ValueError("Recorder needs a file path, spawn=True, serve=True or connect=URL")
        memory_limit = check_memory_limit(memory_limit)
        viewer_memory_limit = check_memory_limit(viewer_memory_limit)
        if connect is not None:
            check_viewer_url(connect)
        self.robots = list(robots)
        self.robot_radius = float(robot_radius)
        self.trajectory_every = max(1, int(trajectory_every))
        self.url: str | None = None  # where a viewer connects to the served recording
        self._rec = rr.RecordingStream("agv-nav-sim", recording_id=recording_id)
        if not self._rec.is_enabled():
            raise RuntimeError(
                "Rerun logging is disabled in this environment (RERUN=off?): "
                f"cannot record to {path or 'a viewer'}"
            )
        bp = blueprint(self.robots)
        sinks: list[rr.GrpcSink | rr.GrpcServerSink | rr.FileSink] = []
        if serve:
            _check_port_free(serve_bind, int(serve_port))
            server = rr.GrpcServerSink(serve_bind, int(serve_port), server_memory_limit=memory_limit)
            self.url = server.uri
            sinks.append(server)
        if connect is not None:
            _check_reachable(connect)
            try:
                sinks.append(rr.GrpcSink(connect))
            except RuntimeError as exc:  # Rerun's own URL check, stricter than ours
                raise ValueError(f"viewer URL {connect!r}: {exc}") from exc
        if spawn:
            rr.spawn(
                port=SPAWN_PORT,
                connect=False,
                memory_limit=viewer_memory_limit,
                server_memory_limit=memory_limit,
                recording=self._rec,
            )
            spawned = f"rerun+http://127.0.0.1:{SPAWN_PORT}/proxy"
            if spawned != connect:
                sinks.append(rr.GrpcSink(spawned))
        if path is not None:
            sinks.append(rr.FileSink(path))
        if path is not None and len(sinks) == 1:
            self._rec.save(path, default_blueprint=bp)  # a file alone, as it always was
        else:
            try:
                self._rec.set_sinks(*sinks, default_blueprint=bp)
            except RuntimeError as exc:  # e.g. a memory limit Rerun reads otherwise than we do
                raise ValueError(f"cannot open the recording's sinks: {exc}") from exc
        if self.url is not None:
            log.info("Rerun recording served at %s (view: rerun %s)", self.url, self.url)
        self._traj: dict[str, list[tuple[float, float]]] = {r: [] for r in self.robots}
        self._status: dict[str, str] = {}  # the latest status of each robot, shown in its pose label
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
        status = self._status.get(robot)
        label = f"{robot}: {status}" if status else robot
        self._log(entity(robot, "pose"), rr.Points2D([[x, y]], radii=0.08, colors=[body], labels=[label]))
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

    def log_reservations(self, k: int, t: float, robot: str, centers: np.ndarray, size: float) -> None:
        """The cells a traffic layer reserved for ``robot`` (``(N, 2)`` world cell centres [m],
        cell ``size`` [m]) as translucent boxes in its colour; an empty array clears them."""
        c = np.asarray(centers, dtype=float).reshape(-1, 2)
        self._time(k, t)
        body = self.colours(robot)[0]
        boxes = rr.Boxes2D(
            centers=c, half_sizes=np.full_like(c, float(size) / 2.0), colors=[(*body, 60)], draw_order=-3.0
        )
        self._log(entity(robot, "reservations"), boxes)

    def log_status(self, k: int, t: float, robot: str, text: str) -> None:
        """``robot``'s current status or task: a line of its status log (``/status/<robot>``),
        and from its next pose on, the label of its pose on the map (shortened)."""
        self._time(k, t)
        short = text if len(text) <= _STATUS_LABEL else text[: _STATUS_LABEL - 1] + "\u2026"
        self._status[robot] = short
        self._log(entity(robot, "status"), rr.TextLog(text, level=rr.TextLogLevel.INFO))

    def log_task(
        self, k: int, t: float, robot: str, goal_xy: tuple[float, float] | None, kind: str = ""
    ) -> None:
        """``robot``'s current task goal (``kind``: pick, drop, ...) as a marker in its colour at
        ``goal_xy`` [m]; ``None`` clears it (no task)."""
        self._time(k, t)
        if goal_xy is None:
            self._log(entity(robot, "task"), rr.Clear(recursive=False))
            return
        body = self.colours(robot)[0]
        label = f"{robot} {kind}".strip()
        marker = rr.Points2D([goal_xy], radii=0.25, colors=[body], labels=[label], draw_order=5.0)
        self._log(entity(robot, "task"), marker)

    def log_event(self, k: int, t: float, text: str, level: str = "INFO") -> None:
        """A text event (plan received, sub-target switched, replan, reached, ...)."""
        self._time(k, t)
        self._log(ENTITY_EVENTS, rr.TextLog(text, level=_LEVELS.get(level, rr.TextLogLevel.INFO)))

    # -- end ---------------------------------------------------------------------------------
    def flush(self) -> None:
        """Hand everything logged so far to the sinks (blocks; raises if a viewer is unreachable)."""
        if not self._closed:
            self._rec.flush()

    def close(self) -> None:
        """Write the last trajectory, flush and finalize the file (idempotent)."""
        if self._closed:
            return
        for r in self._traj:
            self._log_trajectory(r)
        self._closed = True
        try:
            self._rec.flush()
        except RuntimeError as exc:  # a viewer gone away: the file sink is finalized below all the same
            log.warning("recording: not everything reached the viewer: %s", exc)
        self._rec.disconnect()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
