"""agv-nav messages <-> ROS 2 messages on the rmw_zenoh wire, free of any transport.

What a ROS 2 node over ``rmw_zenoh_cpp`` (0.2.4+ on Jazzy, the same layout on Kilted and
Rolling; see docs/ros2.md) puts on Zenoh, and what this module builds and checks:

* key expression ``<domain_id>/<topic without leading '/'>/<pkg>::msg::dds_::<Name>_/<hash>``,
  the hash being the type's RIHS01 hash (REP-2016), or ``TypeHashNotSupported`` on Humble;
* payload: the message in CDR, with its 4-byte encapsulation header (``00 01 00 00``:
  little-endian plain CDR);
* attachment of every sample: sequence number (int64 LE), source timestamp [ns since the UNIX
  epoch] (int64 LE), then the publisher GID as a length byte (16) and 16 bytes;
* liveliness tokens ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/<ns>/
  <node>[/<topic>/<type>/<hash>/<qos>]``, ``/`` in names written as ``%``, the QoS in
  rmw_zenoh's compact form where a default value is left empty.

ROS 2 message definitions, CDR and the type hashes all come from ``rosbags`` (its Jazzy
type store); nothing here serialises CDR by hand. Every decoding failure is one
``MessageError`` with a counter kind, as everywhere in agv-nav.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from messages import Goal, MessageError, NavStatus, OccupancyGrid, Odometry, Path, Scan, Twist
from messages.keys import valid_robot_id

__all__ = [
    "ROS_TYPES",
    "DISTROS",
    "HASH_NOT_SUPPORTED",
    "Attachment",
    "RosQoS",
    "Wire",
    "dds_type_name",
    "type_hash",
    "encode_attachment",
    "decode_attachment",
    "entity_gid",
    "mangle",
    "odom_to_ros",
    "tf_to_ros",
    "scan_to_ros",
    "path_to_ros",
    "map_to_ros",
    "status_to_ros",
    "goal_from_ros",
    "twist_from_ros",
    "serialize",
    "deserialize",
    "check_goal_on_map",
]

# the ROS 2 type of every topic the gateway speaks
ROS_TYPES: dict[str, str] = {
    "map": "nav_msgs/msg/OccupancyGrid",
    "odom": "nav_msgs/msg/Odometry",
    "scan": "sensor_msgs/msg/LaserScan",
    "plan": "nav_msgs/msg/Path",
    "tf": "tf2_msgs/msg/TFMessage",
    "status": "diagnostic_msgs/msg/DiagnosticStatus",
    "goal_pose": "geometry_msgs/msg/PoseStamped",
    "cmd_vel": "geometry_msgs/msg/Twist",
}
DISTROS = ("jazzy", "humble")
HASH_NOT_SUPPORTED = "TypeHashNotSupported"  # what rmw_zenoh on Humble puts in place of a hash
CDR_LE = b"\x00\x01\x00\x00"  # encapsulation header: plain CDR, little endian
CDR_BE = b"\x00\x00\x00\x00"
GID_SIZE = 16  # rmw_zenoh's GID (also on Humble, whose RMW_GID_STORAGE_SIZE of 24 it ignores)
ATTACHMENT_SIZE = 8 + 8 + 1 + GID_SIZE
_ATTACHMENT = struct.Struct(f"<qqB{GID_SIZE}s")

# rmw QoS enum values (rmw/types.h)
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2

# diagnostic_msgs/DiagnosticStatus levels of the navigation states
_LEVELS = {"idle": 0, "planning": 0, "following": 0, "reached": 0, "recovering": 1, "failed": 2}


@cache
def _store() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _t(name: str) -> Any:
    return _store().types[name]


def dds_type_name(ros_type: str) -> str:
    """``nav_msgs/msg/Odometry`` -> ``nav_msgs::msg::dds_::Odometry_`` (the DDS/CDR type name)."""
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


@cache
def type_hash(ros_type: str) -> str:
    """The RIHS01 type hash (REP-2016) of a ROS 2 type, computed by rosbags from its definition."""
    return str(_store().hash_rihs01(ros_type))


def mangle(name: str) -> str:
    """rmw_zenoh's name mangling for liveliness tokens: every ``/`` becomes ``%``."""
    return name.replace("/", "%")


# ------------------------------------------------------------------------------------------------
# QoS, keys, tokens
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RosQoS:
    """The QoS of one endpoint; the defaults are rmw_zenoh's (reliable, volatile, keep last 42)."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 42

    def to_keyexpr(self) -> str:
        """rmw_zenoh's compact QoS: ``rel:dur:hist,depth:deadline s,ns:lifespan s,ns:liveliness,s,ns``
        with every value equal to rmw_zenoh's default left empty (deadline, lifespan and
        liveliness are always the defaults here: infinite, automatic)."""
        d = RosQoS()

        def part(v: int, default: int) -> str:
            return "" if v == default else str(v)

        return (
            f"{part(self.reliability, d.reliability)}:{part(self.durability, d.durability)}:"
            f"{part(self.history, d.history)},{part(self.depth, d.depth)}:,:,:,,"
        )


@dataclass(frozen=True)
class Wire:
    """Key expressions and liveliness tokens of one ROS 2 domain, as rmw_zenoh writes them."""

    domain_id: int = 0
    distro: str = "jazzy"
    node_name: str = "agv_nav_gateway"
    namespace: str = "/"
    enclave: str = "/"

    def __post_init__(self) -> None:
        if not 0 <= self.domain_id <= 232:
            raise ValueError(f"ROS domain id {self.domain_id} outside 0..232")
        if self.distro not in DISTROS:
            raise ValueError(f"ROS 2 distribution {self.distro!r} not one of {DISTROS}")

    def hash_of(self, ros_type: str) -> str:
        return HASH_NOT_SUPPORTED if self.distro == "humble" else type_hash(ros_type)

    def topic_key(self, topic: str, ros_type: str) -> str:
        """``0/agv1/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_...`` for ``/agv1/odom``."""
        return f"{self.domain_id}/{topic.strip('/')}/{dds_type_name(ros_type)}/{self.hash_of(ros_type)}"

    def topic_pattern(self, topic: str) -> str:
        """The topic under any type and hash (to count samples of a wrong type or hash)."""
        return f"{self.domain_id}/{topic.strip('/')}/*/*"

    def node_token(self, zid: str, node_id: int = 0) -> str:
        return (
            f"@ros2_lv/{self.domain_id}/{zid}/{node_id}/{node_id}/NN/{mangle(self.enclave)}/"
            f"{mangle(self.namespace)}/{mangle(self.node_name)}"
        )

    def entity_token(
        self, zid: str, entity_id: int, kind: str, topic: str, ros_type: str, qos: RosQoS, node_id: int = 0
    ) -> str:
        """Token of a publisher (``MP``) or subscription (``MS``) of this node on ``topic``."""
        if kind not in ("MP", "MS"):
            raise ValueError(f"entity kind {kind!r} is not MP or MS")
        return (
            f"@ros2_lv/{self.domain_id}/{zid}/{node_id}/{entity_id}/{kind}/{mangle(self.enclave)}/"
            f"{mangle(self.namespace)}/{mangle(self.node_name)}/{mangle(topic)}/"
            f"{dds_type_name(ros_type)}/{self.hash_of(ros_type)}/{qos.to_keyexpr()}"
        )

    def split_key(self, key: str) -> tuple[str, str, str]:
        """``(topic, dds type, hash)`` of a data key of this domain; raises ``MessageError``."""
        parts = key.split("/")
        if len(parts) < 4 or parts[0] != str(self.domain_id):
            raise MessageError("invalid", f"{key!r} is not a ROS 2 key of domain {self.domain_id}")
        return "/" + "/".join(parts[1:-2]), parts[-2], parts[-1]

    def check_key(self, key: str, ros_type: str) -> str:
        """The topic of ``key`` if it carries ``ros_type`` with its hash, else ``MessageError``."""
        topic, dds, h = self.split_key(key)
        if dds != dds_type_name(ros_type):
            raise MessageError("wrong_type", f"{dds} is not {dds_type_name(ros_type)}", ros_type, key)
        if h != self.hash_of(ros_type):
            raise MessageError(
                "wrong_type_hash", f"type hash {h} is not {self.hash_of(ros_type)}", ros_type, key
            )
        return topic


def entity_gid(token: str) -> bytes:
    """The 16-byte GID of an entity, derived from its liveliness token as rmw_zenoh does
    (``liveliness_utils.cpp``): XXH3-128 of the token, the low 64 bits first, each little endian."""
    import xxhash

    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(GID_SIZE, "little")


# ------------------------------------------------------------------------------------------------
# attachment
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Attachment:
    sequence_number: int
    source_timestamp: int  # [ns] since the UNIX epoch
    gid: bytes


def encode_attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """33 bytes: int64 LE sequence number, int64 LE timestamp, length byte 16, the 16-byte GID."""
    if len(gid) != GID_SIZE:
        raise ValueError(f"a GID has {GID_SIZE} bytes, got {len(gid)}")
    return _ATTACHMENT.pack(sequence_number, source_timestamp_ns, GID_SIZE, gid)


def decode_attachment(data: bytes | None, key: str = "") -> Attachment:
    """Parse a sample's attachment; ``MessageError`` (``missing_attachment`` / ``bad_attachment``)."""
    if data is None or len(data) == 0:
        raise MessageError("missing_attachment", "sample has no rmw_zenoh attachment", "", key)
    if len(data) != ATTACHMENT_SIZE:
        raise MessageError(
            "bad_attachment", f"attachment of {len(data)} bytes, expected {ATTACHMENT_SIZE}", "", key
        )
    seq, ts, n, gid = _ATTACHMENT.unpack(data)
    if n != GID_SIZE:
        raise MessageError("bad_attachment", f"GID length byte {n}, expected {GID_SIZE}", "", key)
    return Attachment(seq, ts, gid)


# ------------------------------------------------------------------------------------------------
# CDR
# ------------------------------------------------------------------------------------------------
def serialize(msg: Any, ros_type: str) -> bytes:
    """CDR bytes (with the encapsulation header) of a rosbags message object."""
    return bytes(_store().serialize_cdr(msg, ros_type))


def deserialize(data: bytes, ros_type: str, key: str = "") -> Any:
    """A rosbags message object from CDR bytes; ``MessageError`` for anything else."""
    if len(data) < 4:
        raise MessageError("truncated", f"{len(data)} bytes: no CDR header", ros_type, key)
    if data[:4] not in (CDR_LE, CDR_BE):
        raise MessageError("malformed", f"CDR header {data[:4].hex()} is not plain CDR", ros_type, key)
    try:
        return _store().deserialize_cdr(data, ros_type)
    except Exception as exc:  # rosbags raises SerdeError, or struct/Unicode errors on garbage
        text = str(exc)
        kind = "truncated" if "buffer" in text or "unpack" in text or "size" in text else "malformed"
        raise MessageError(kind, f"{type(exc).__name__}: {text}"[:300], ros_type, key) from exc


# ------------------------------------------------------------------------------------------------
# agv-nav -> ROS 2
# ------------------------------------------------------------------------------------------------
def _stamp(stamp_ns: int) -> Any:
    return _t("builtin_interfaces/msg/Time")(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)


def _header(stamp_ns: int, frame_id: str) -> Any:
    return _t("std_msgs/msg/Header")(stamp=_stamp(stamp_ns), frame_id=frame_id)


def _quat(theta: float) -> Any:
    """A rotation of ``theta`` [rad] about +z."""
    return _t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))


def _vec(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return _t("geometry_msgs/msg/Vector3")(x=x, y=y, z=z)


def _pose(x: float, y: float, theta: float) -> Any:
    return _t("geometry_msgs/msg/Pose")(
        position=_t("geometry_msgs/msg/Point")(x=x, y=y, z=0.0), orientation=_quat(theta)
    )


def base_frame(robot: str) -> str:
    return f"{robot}/base_link"


def odom_to_ros(o: Odometry, frame_id: str = "map") -> Any:
    """nav_msgs/Odometry: pose in ``frame_id``, twist in ``<robot>/base_link`` (REP-105)."""
    cov = np.zeros(36, dtype=np.float64)
    return _t("nav_msgs/msg/Odometry")(
        header=_header(o.stamp_ns, frame_id),
        child_frame_id=base_frame(o.robot_id),
        pose=_t("geometry_msgs/msg/PoseWithCovariance")(pose=_pose(o.x, o.y, o.theta), covariance=cov),
        twist=_t("geometry_msgs/msg/TwistWithCovariance")(
            twist=_t("geometry_msgs/msg/Twist")(linear=_vec(o.v), angular=_vec(z=o.w)), covariance=cov
        ),
    )


def tf_to_ros(o: Odometry, frame_id: str = "map") -> Any:
    """tf2_msgs/TFMessage with one transform ``frame_id`` -> ``<robot>/base_link``."""
    tr = _t("geometry_msgs/msg/TransformStamped")(
        header=_header(o.stamp_ns, frame_id),
        child_frame_id=base_frame(o.robot_id),
        transform=_t("geometry_msgs/msg/Transform")(translation=_vec(o.x, o.y), rotation=_quat(o.theta)),
    )
    return _t("tf2_msgs/msg/TFMessage")(transforms=[tr])


def scan_to_ros(s: Scan) -> Any:
    """sensor_msgs/LaserScan in ``<robot>/base_link`` (the simulated sensor sits at the robot's centre)."""
    n = len(s.ranges)
    return _t("sensor_msgs/msg/LaserScan")(
        header=_header(s.stamp_ns, base_frame(s.robot_id)),
        angle_min=s.angle_min,
        angle_max=s.angle_min + max(n - 1, 0) * s.angle_increment,
        angle_increment=s.angle_increment,
        time_increment=0.0,
        scan_time=0.0,
        range_min=s.range_min,
        range_max=s.range_max,
        ranges=np.asarray(s.ranges, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


def path_to_ros(p: Path, frame_id: str = "map") -> Any:
    """nav_msgs/Path of the key points, each pose heading along its next segment."""
    wp = p.waypoints_array()
    poses = []
    for k, (x, y) in enumerate(wp):
        a, b = (wp[k], wp[k + 1]) if k + 1 < len(wp) else (wp[k - 1] if k else wp[k], wp[k])
        theta = math.atan2(float(b[1] - a[1]), float(b[0] - a[0])) if len(wp) > 1 else 0.0
        poses.append(
            _t("geometry_msgs/msg/PoseStamped")(
                header=_header(p.stamp_ns, frame_id), pose=_pose(float(x), float(y), theta)
            )
        )
    return _t("nav_msgs/msg/Path")(header=_header(p.stamp_ns, frame_id), poses=poses)


def map_to_ros(m: OccupancyGrid) -> Any:
    """nav_msgs/OccupancyGrid: same row-major layout (row j along +y), 255 (unknown) -> -1."""
    info = _t("nav_msgs/msg/MapMetaData")(
        map_load_time=_stamp(m.stamp_ns),
        resolution=m.resolution,
        width=m.width,
        height=m.height,
        origin=_pose(m.origin_x, m.origin_y, 0.0),
    )
    data = np.frombuffer(m.data, dtype=np.int8)  # 0..100 unchanged, 255 reads as -1
    return _t("nav_msgs/msg/OccupancyGrid")(
        header=_header(m.stamp_ns, m.frame_id or "map"), info=info, data=data
    )


def status_to_ros(s: NavStatus) -> Any:
    """diagnostic_msgs/DiagnosticStatus: level OK/WARN/ERROR, message = state, the rest as key-values."""
    kv = _t("diagnostic_msgs/msg/KeyValue")
    values = [
        kv(key="state", value=s.state),
        kv(key="reason", value=s.reason),
        kv(key="source", value=s.source),
        kv(key="mission_id", value=s.mission_id),
        kv(key="detail", value=s.detail),
        kv(key="replans", value=str(s.replans)),
        kv(key="stamp_ns", value=str(s.stamp_ns)),
    ]
    return _t("diagnostic_msgs/msg/DiagnosticStatus")(
        level=_LEVELS.get(s.state, 1),
        name=f"agv-nav/{s.robot_id}",
        message=s.state + (f": {s.reason}" if s.reason else ""),
        hardware_id=s.robot_id,
        values=values,
    )


# ------------------------------------------------------------------------------------------------
# ROS 2 -> agv-nav
# ------------------------------------------------------------------------------------------------
def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


def goal_from_ros(
    data: bytes, robot: str, *, key: str = "", frame_id: str = "map", mission_id: str = "", stamp_ns: int = 0
) -> Goal:
    """A geometry_msgs/PoseStamped (rviz2's '2D Goal Pose') as an agv-nav ``Goal`` for ``robot``."""
    name = ROS_TYPES["goal_pose"]
    if not valid_robot_id(robot):
        raise MessageError("unknown_robot", f"invalid robot id {robot!r}", name, key)
    msg = deserialize(data, name, key)
    frame = msg.header.frame_id.lstrip("/")
    if frame not in ("", frame_id):
        raise MessageError("wrong_frame", f"goal in frame {frame!r}, expected {frame_id!r}", name, key)
    x, y = float(msg.pose.position.x), float(msg.pose.position.y)
    if not _finite(x, y):
        raise MessageError("not_finite", f"goal position ({x}, {y}) is not finite", name, key)
    return Goal(stamp_ns=stamp_ns, robot_id=robot, x=x, y=y, mission_id=mission_id)


def twist_from_ros(data: bytes, robot: str, *, key: str = "", stamp_ns: int = 0, step: int = -1) -> Twist:
    """A geometry_msgs/Twist as an agv-nav ``Twist`` (linear.x, angular.z); ``step``: the odometry
    step it answers (lockstep: the robot's latest), -1 in real time."""
    name = ROS_TYPES["cmd_vel"]
    msg = deserialize(data, name, key)
    v, w = float(msg.linear.x), float(msg.angular.z)
    if not _finite(v, w):
        raise MessageError("not_finite", f"command ({v}, {w}) is not finite", name, key)
    return Twist(stamp_ns=stamp_ns, robot_id=robot, v=v, w=w, step=step)


def check_goal_on_map(goal: Goal, grid: OccupancyGrid | None, key: str = "") -> None:
    """Refuse a goal outside ``grid`` or on a blocked or unknown cell (``MessageError``)."""
    if grid is None:
        return
    i = math.floor((goal.x - grid.origin_x) / grid.resolution)
    j = math.floor((goal.y - grid.origin_y) / grid.resolution)
    if not (0 <= i < grid.width and 0 <= j < grid.height):
        x1 = grid.origin_x + grid.width * grid.resolution
        y1 = grid.origin_y + grid.height * grid.resolution
        raise MessageError(
            "goal_out_of_bounds",
            f"goal ({goal.x:g}, {goal.y:g}) m is outside the map [{grid.origin_x:g}, {x1:g}) x "
            f"[{grid.origin_y:g}, {y1:g}) m",
            "Goal",
            key,
        )
    if grid.data[j * grid.width + i] >= 50:
        raise MessageError(
            "goal_in_obstacle",
            f"goal ({goal.x:g}, {goal.y:g}) m is in a blocked cell ({i}, {j})",
            "Goal",
            key,
        )
