"""``agv-nav ros2``: a gateway between agv-nav's keys and ROS 2 nodes over rmw_zenoh.

Out (agv-nav -> ROS 2), for every robot seen on ``agv/<robot>/...``: ``/map``
(nav_msgs/OccupancyGrid, transient local: an AdvancedPublisher with a one-sample cache, as
rmw_zenoh declares it), ``/<robot>/odom``, ``/<robot>/scan``, ``/<robot>/plan``,
``/<robot>/nav_status`` (diagnostic_msgs/DiagnosticStatus) and ``/tf`` (map ->
``<robot>/base_link``). In (ROS 2 -> agv-nav): ``/goal_pose`` for the default robot and
``/<robot>/goal_pose`` (geometry_msgs/PoseStamped) become ``Goal`` messages; with
``--manual`` also ``/<robot>/cmd_vel`` (geometry_msgs/Twist) becomes ``agv/<robot>/cmd_vel``.

The gateway's node and each of its publishers and subscriptions hold rmw_zenoh liveliness
tokens, so ``ros2 node list`` / ``ros2 topic list`` see them. All translation is in
``mapping`` (pure); this module only moves bytes. A sample that does not translate is
counted and logged by ``Rejections`` and dropped.
"""

from __future__ import annotations

import argparse
import logging
import os
import threading
import time
from typing import Any

from messages import Goal, MessageError, NavStatus, OccupancyGrid, Odometry, Path, Scan, Twist

from . import mapping as mp

log = logging.getLogger("agv_nav.ros2_gateway")

SERVICE = "ros2_gateway"
__all__ = ["add_arguments", "main", "Gateway"]

ODOM_QOS = mp.RosQoS(depth=10)
MAP_QOS = mp.RosQoS(durability=mp.TRANSIENT_LOCAL, depth=1)
GOAL_QOS = mp.RosQoS(depth=10)


class _RosPublisher:
    """One ROS 2 publisher: a Zenoh publisher on the exact rmw_zenoh key, a token, a GID, a counter."""

    def __init__(self, gw: Gateway, topic: str, ros_type: str, qos: mp.RosQoS) -> None:
        import zenoh
        import zenoh.ext as zx

        self.topic = topic
        self.ros_type = ros_type
        self.key = gw.wire.topic_key(topic, ros_type)
        token = gw.wire.entity_token(gw.zid, gw.next_id(), "MP", topic, ros_type, qos)
        self.gid = mp.entity_gid(token)
        self._seq = 0
        self._lock = threading.Lock()
        if qos.durability == mp.TRANSIENT_LOCAL:
            # what rmw_zenoh declares for a reliable transient-local publisher
            self._pub = zx.declare_advanced_publisher(
                gw.session,
                self.key,
                congestion_control=zenoh.CongestionControl.BLOCK,
                cache=zx.CacheConfig(max_samples=qos.depth),
                publisher_detection=True,
                sample_miss_detection=zx.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=0.5),
            )
        else:
            self._pub = gw.session.declare_publisher(
                self.key, congestion_control=zenoh.CongestionControl.DROP, express=True
            )
        self._token = gw.session.liveliness().declare_token(token)
        self.sent = 0

    def put(self, msg: Any) -> None:
        payload = mp.serialize(msg, self.ros_type)
        with self._lock:
            self._seq += 1
            att = mp.encode_attachment(self._seq, time.time_ns(), self.gid)
            self._pub.put(payload, attachment=att)
            self.sent += 1

    def undeclare(self) -> None:
        self._token.undeclare()
        self._pub.undeclare()


class Gateway:
    """The Zenoh side of the gateway; ``mapping`` does every translation."""

    def __init__(
        self,
        svc: Any,
        wire: mp.Wire,
        *,
        default_robot: str = "agv1",
        manual: bool = False,
        frame_id: str = "map",
    ) -> None:
        self.svc = svc
        self.session = svc.session
        self.keys = svc.keys
        self.rej = svc.rejections
        self.wire = wire
        self.default_robot = default_robot
        self.manual = manual
        self.frame_id = frame_id
        self.zid = str(self.session.zid())
        self._ids = 0
        self._lock = threading.RLock()
        self._robots: dict[str, dict[str, Any]] = {}
        self._goal_pubs: dict[str, Any] = {}
        self._cmd_pubs: dict[str, Any] = {}
        self._tokens: list[Any] = []
        self._subs: list[Any] = []
        self.map: OccupancyGrid | None = None
        self._steps: dict[str, int] = {}  # latest odometry step per robot (lockstep)
        self._health: Any = None
        self.goals_sent = 0

    def next_id(self) -> int:
        with self._lock:
            self._ids += 1
            return self._ids

    def _sub_token(self, topic: str, ros_type: str, qos: mp.RosQoS) -> None:
        tok = self.wire.entity_token(self.zid, self.next_id(), "MS", topic, ros_type, qos)
        self._tokens.append(self.session.liveliness().declare_token(tok))

    # -- start-up ---------------------------------------------------------------------------------
    def start(self) -> None:
        from services.common.pubsub import subscribe, subscribe_latched

        s, k, rej = self.session, self.keys, self.rej
        self._tokens.append(s.liveliness().declare_token(self.wire.node_token(self.zid)))
        self.map_pub = _RosPublisher(self, "/map", mp.ROS_TYPES["map"], MAP_QOS)
        self.tf_pub = _RosPublisher(self, "/tf", mp.ROS_TYPES["tf"], mp.RosQoS(depth=100))
        # ROS 2 side: wildcard type and hash, so that a wrong type or hash is seen and counted
        self._subs.append(s.declare_subscriber(self.wire.topic_pattern("/goal_pose"), self._on_goal))
        self._subs.append(s.declare_subscriber(self.wire.topic_pattern("/*/goal_pose"), self._on_goal))
        self._sub_token("/goal_pose", mp.ROS_TYPES["goal_pose"], GOAL_QOS)
        if self.manual:
            from services.common.health import HealthMonitor

            self._health = HealthMonitor(s, k)  # a running DWA would be a second source of commands
            self._subs.append(s.declare_subscriber(self.wire.topic_pattern("/*/cmd_vel"), self._on_cmd_vel))
        # agv-nav side
        self._subs.append(subscribe_latched(s, k.map(), OccupancyGrid, self._on_map, rej))
        self._subs.append(subscribe(s, k.odom("*"), Odometry, self._on_odom, rej, keys=k))
        self._subs.append(subscribe(s, k.scan("*"), Scan, self._on_scan, rej, keys=k))
        self._subs.append(subscribe(s, k.status("*"), NavStatus, self._on_status, rej, keys=k))
        self._subs.append(subscribe_latched(s, k.plan("*"), Path, self._on_plan, rej, keys=k))
        self.robot(self.default_robot)

    def robot(self, robot: str) -> dict[str, Any]:
        """The ROS 2 publishers of ``robot``, declared the first time it is seen."""
        pubs = self._robots.get(robot)
        if pubs is not None:
            return pubs
        with self._lock:
            pubs = self._robots.get(robot)
            if pubs is None:
                ns = f"/{robot}"
                pubs = {
                    "odom": _RosPublisher(self, f"{ns}/odom", mp.ROS_TYPES["odom"], ODOM_QOS),
                    "scan": _RosPublisher(self, f"{ns}/scan", mp.ROS_TYPES["scan"], ODOM_QOS),
                    "plan": _RosPublisher(self, f"{ns}/plan", mp.ROS_TYPES["plan"], ODOM_QOS),
                    "status": _RosPublisher(self, f"{ns}/nav_status", mp.ROS_TYPES["status"], ODOM_QOS),
                }
                self._sub_token(f"{ns}/goal_pose", mp.ROS_TYPES["goal_pose"], GOAL_QOS)
                if self.manual:
                    self._sub_token(f"{ns}/cmd_vel", mp.ROS_TYPES["cmd_vel"], ODOM_QOS)
                self._robots[robot] = pubs
                log.info("robot %s: ROS 2 topics under %s", robot, ns)
        return pubs

    # -- agv-nav -> ROS 2 -------------------------------------------------------------------------
    def _on_map(self, m: OccupancyGrid) -> None:
        self.map = m
        self.map_pub.put(mp.map_to_ros(m))
        log.info("map %s (%d x %d) on /map", m.name or "(unnamed)", m.width, m.height)

    def _on_odom(self, o: Odometry) -> None:
        self._steps[o.robot_id] = o.step
        pubs = self.robot(o.robot_id)
        pubs["odom"].put(mp.odom_to_ros(o, self.frame_id))
        self.tf_pub.put(mp.tf_to_ros(o, self.frame_id))

    def _on_scan(self, sc: Scan) -> None:
        self.robot(sc.robot_id)["scan"].put(mp.scan_to_ros(sc))

    def _on_plan(self, p: Path) -> None:
        self.robot(p.robot_id)["plan"].put(mp.path_to_ros(p, self.frame_id))

    def _on_status(self, st: NavStatus) -> None:
        self.robot(st.robot_id)["status"].put(mp.status_to_ros(st))

    # -- ROS 2 -> agv-nav -------------------------------------------------------------------------
    def _robot_of(self, topic: str, leaf: str) -> str:
        parts = topic.strip("/").split("/")
        return self.default_robot if parts == [leaf] else parts[0]

    def _ros_sample(self, sample: Any, leaf: str) -> tuple[str, str, mp.Attachment, bytes]:
        key = str(sample.key_expr)
        topic = self.wire.check_key(key, mp.ROS_TYPES[leaf])
        att = sample.attachment
        attachment = mp.decode_attachment(None if att is None else att.to_bytes(), key)
        return key, self._robot_of(topic, leaf), attachment, sample.payload.to_bytes()

    def _on_goal(self, sample: Any) -> None:
        try:
            key, robot, att, data = self._ros_sample(sample, "goal_pose")
            mission = f"ros2-{att.gid.hex()[:8]}-{att.sequence_number}"
            goal = mp.goal_from_ros(
                data, robot, key=key, frame_id=self.frame_id, mission_id=mission, stamp_ns=time.time_ns()
            )
            if robot not in self._robots:
                known = ", ".join(sorted(self._robots))
                raise MessageError("unknown_robot", f"no robot {robot!r} here (known: {known})", "Goal", key)
            mp.check_goal_on_map(goal, self.map, key)
        except MessageError as err:
            self.rej.reject_error(err)
            return
        self._publish_goal(goal)

    def _publish_goal(self, goal: Goal) -> None:
        from services.common.pubsub import RELIABLE, declare_publisher

        with self._lock:
            pub = self._goal_pubs.get(goal.robot_id)
            fresh = pub is None
            if pub is None:
                pub = self._goal_pubs[goal.robot_id] = declare_publisher(
                    self.session, self.keys.goal(goal.robot_id), Goal, RELIABLE
                )
        if fresh:  # a plain put reaches only current subscribers: let the planner's route settle
            pub.wait_for_subscribers(2.0, self.svc.stop)
        pub.put(goal)
        self.goals_sent += 1
        log.info(
            "goal from ROS 2 for %s: (%.2f, %.2f), mission %s", goal.robot_id, goal.x, goal.y, goal.mission_id
        )

    def _on_cmd_vel(self, sample: Any) -> None:
        from services.common.pubsub import LATEST, declare_publisher

        try:
            key, robot, _, data = self._ros_sample(sample, "cmd_vel")
            if robot not in self._robots:
                raise MessageError("unknown_robot", f"no robot {robot!r} here", "Twist", key)
            if self._health is not None and self._health.is_alive(f"dwa.{robot}"):
                raise MessageError(
                    "dwa_running",
                    f"a DWA drives {robot}: manual commands would be a second source",
                    "Twist",
                    key,
                )
            cmd = mp.twist_from_ros(
                data, robot, key=key, stamp_ns=time.time_ns(), step=self._steps.get(robot, -1)
            )
        except MessageError as err:
            self.rej.reject_error(err)
            return
        with self._lock:
            pub = self._cmd_pubs.get(robot)
            if pub is None:
                pub = self._cmd_pubs[robot] = declare_publisher(
                    self.session, self.keys.cmd_vel(robot), Twist, LATEST
                )
        pub.put(cmd)

    def close(self) -> None:
        if self._health is not None:
            self._health.undeclare()
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:  # already gone with the session
                log.debug("undeclare", exc_info=True)
        for tok in self._tokens:
            tok.undeclare()


# ---------------------------------------------------------------------------------------------
def _domain_default() -> int:
    try:
        return int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    except ValueError:
        return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from services.common.config import add_zenoh_arguments

    parser.add_argument(
        "--domain-id",
        type=int,
        default=_domain_default(),
        metavar="N",
        help="ROS 2 domain id (default $ROS_DOMAIN_ID, else 0)",
    )
    parser.add_argument(
        "--distro",
        choices=mp.DISTROS,
        default="jazzy",
        help="rmw_zenoh wire of this distribution (default jazzy; humble: no type hashes in the keys)",
    )
    parser.add_argument("--robot", default="agv1", metavar="ID", help="robot of /goal_pose (default agv1)")
    parser.add_argument("--frame", default="map", help="fixed frame of poses, paths and /tf (default map)")
    parser.add_argument(
        "--manual",
        action="store_true",
        help="also forward /<robot>/cmd_vel (geometry_msgs/Twist) to agv/<robot>/cmd_vel; run no DWA for "
        "such a robot, the ROS 2 side is then its only source of commands",
    )
    add_zenoh_arguments(parser)


def _main(args: argparse.Namespace) -> int:
    from messages.keys import valid_robot_id
    from services.common.session import Service

    if not valid_robot_id(args.robot):
        raise SystemExit(f"agv-nav ros2: invalid robot id {args.robot!r}")
    try:
        wire = mp.Wire(domain_id=args.domain_id, distro=args.distro)
    except ValueError as exc:
        raise SystemExit(f"agv-nav ros2: {exc}") from exc
    mp.type_hash(mp.ROS_TYPES["odom"])  # load the type store before the health token says "ready"
    with Service(SERVICE, args) as svc:
        gw = Gateway(svc, wire, default_robot=args.robot, manual=args.manual, frame_id=args.frame)
        gw.start()
        log.info(
            "ROS 2 gateway ready: domain %d, %s wire, node /%s", wire.domain_id, wire.distro, wire.node_name
        )
        try:
            svc.wait()
        finally:
            gw.close()
    return 0


def main(args: argparse.Namespace) -> int:
    from services.common.session import run_service

    return run_service(_main, args)
