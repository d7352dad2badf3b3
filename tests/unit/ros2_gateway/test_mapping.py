"""ROS 2 mapping: type hashes against the values the ROS 2 / rmw_zenoh projects publish, round
trips of every translated type through rosbags' own CDR, keys, tokens and attachments, and the
rejection of what does not translate."""

from __future__ import annotations

import math
import struct

import pytest
from rosbags.typesys import Stores, get_typestore

from messages import MessageError, NavStatus, OccupancyGrid, Odometry, Path, Scan
from services.ros2_gateway import mapping as mp

TS = get_typestore(Stores.ROS2_JAZZY)

# Published values. rmw_zenoh's docs/design.md: String (its `chatter` key and token examples); the
# Twist hash is the one the ROS 2 documentation's `ros2 topic info -v /turtle1/cmd_vel` prints
# (and the one issue 13 quotes).
PUBLISHED = {
    "std_msgs/msg/String": "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "geometry_msgs/msg/Twist": "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
}
# The other types the gateway speaks, as rosbags computes them for Jazzy. Each value was also
# found in public material written by others (docs/ros2.md says where): LaserScan, OccupancyGrid
# and TFMessage in `ros2 topic info -v` outputs of real installations, the others in independent
# ROS 2 client libraries.
COMPUTED = {
    "nav_msgs/msg/Odometry": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "nav_msgs/msg/OccupancyGrid": "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
    "sensor_msgs/msg/LaserScan": "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
    "nav_msgs/msg/Path": "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "geometry_msgs/msg/PoseStamped": "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",  # noqa: E501
    "diagnostic_msgs/msg/DiagnosticStatus": "RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4",  # noqa: E501
}


@pytest.mark.parametrize("ros_type", sorted(PUBLISHED))
def test_type_hash_matches_the_published_value(ros_type):
    assert mp.type_hash(ros_type) == PUBLISHED[ros_type]


@pytest.mark.parametrize("ros_type", sorted(COMPUTED))
def test_type_hash_of_every_translated_type(ros_type):
    assert mp.type_hash(ros_type) == COMPUTED[ros_type]
    assert set(mp.ROS_TYPES.values()) <= set(COMPUTED) | set(PUBLISHED)


def test_key_expressions_as_in_the_rmw_zenoh_design():
    w = mp.Wire()
    assert w.topic_key("/chatter", "std_msgs/msg/String") == (
        "0/chatter/std_msgs::msg::dds_::String_/" + PUBLISHED["std_msgs/msg/String"]
    )
    assert (
        mp.Wire(domain_id=2)
        .topic_key("/robot1/chatter", "std_msgs/msg/String")
        .startswith("2/robot1/chatter/std_msgs::msg::dds_::String_/RIHS01_")
    )
    assert mp.Wire(distro="humble").topic_key("/agv1/odom", "nav_msgs/msg/Odometry") == (
        "0/agv1/odom/nav_msgs::msg::dds_::Odometry_/TypeHashNotSupported"
    )
    with pytest.raises(ValueError, match="outside 0..232"):
        mp.Wire(domain_id=300)


def test_liveliness_tokens_as_in_the_rmw_zenoh_design():
    w = mp.Wire(domain_id=2, node_name="talker")
    zid = "8b20917502ee955ac4476e0266340d5c"
    assert w.node_token(zid) == f"@ros2_lv/2/{zid}/0/0/NN/%/%/talker"
    tok = w.entity_token(zid, 10, "MP", "/chatter", "std_msgs/msg/String", mp.RosQoS(depth=7))
    assert tok == (
        f"@ros2_lv/2/{zid}/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
        f"{PUBLISHED['std_msgs/msg/String']}/::,7:,:,:,,"
    )
    assert mp.RosQoS(durability=mp.TRANSIENT_LOCAL, depth=1).to_keyexpr() == ":1:,1:,:,:,,"
    assert mp.RosQoS(reliability=mp.BEST_EFFORT).to_keyexpr() == "2::,:,:,:,,"


def test_attachment_layout_and_round_trip():
    gid = bytes(range(16))
    raw = mp.encode_attachment(7, 1_700_000_000_123_456_789, gid)
    assert len(raw) == 33
    assert raw == struct.pack("<q", 7) + struct.pack("<q", 1_700_000_000_123_456_789) + b"\x10" + gid
    att = mp.decode_attachment(raw)
    assert (att.sequence_number, att.source_timestamp, att.gid) == (7, 1_700_000_000_123_456_789, gid)


@pytest.mark.parametrize(
    ("raw", "kind"),
    [(None, "missing_attachment"), (b"", "missing_attachment"), (b"\x00" * 20, "bad_attachment"),
     (b"\x00" * 16 + b"\x18" + b"\x00" * 16, "bad_attachment")],
)  # fmt: skip
def test_bad_attachments_are_rejected(raw, kind):
    with pytest.raises(MessageError) as e:
        mp.decode_attachment(raw)
    assert e.value.kind == kind


def _round_trip(msg, ros_type):
    data = mp.serialize(msg, ros_type)
    assert data[:4] == b"\x00\x01\x00\x00"  # CDR little endian encapsulation header
    assert data == bytes(TS.serialize_cdr(msg, ros_type))  # the library's own serializer
    back = TS.deserialize_cdr(data, ros_type)
    assert bytes(TS.serialize_cdr(back, ros_type)) == data
    return back


def test_odometry_and_tf_round_trip():
    o = Odometry(stamp_ns=3_250_000_000, robot_id="agv1", x=1.5, y=2.5, theta=math.pi / 2, v=0.4, w=-0.2)
    r = _round_trip(mp.odom_to_ros(o), "nav_msgs/msg/Odometry")
    assert (r.header.stamp.sec, r.header.stamp.nanosec, r.header.frame_id) == (3, 250_000_000, "map")
    assert r.child_frame_id == "agv1/base_link"
    assert (r.pose.pose.position.x, r.pose.pose.position.y) == (1.5, 2.5)
    q = r.pose.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(math.pi / 2)
    assert (r.twist.twist.linear.x, r.twist.twist.angular.z) == (0.4, -0.2)
    t = _round_trip(mp.tf_to_ros(o), "tf2_msgs/msg/TFMessage")
    (tr,) = t.transforms
    assert (tr.header.frame_id, tr.child_frame_id, tr.transform.translation.x) == (
        "map",
        "agv1/base_link",
        1.5,
    )


def test_scan_round_trip():
    s = Scan(stamp_ns=1, robot_id="agv2", angle_min=-1.0, angle_increment=0.5, range_max=4.0,
             ranges=[1.0, 2.0, 4.0, 0.5, 3.0])  # fmt: skip
    r = _round_trip(mp.scan_to_ros(s), "sensor_msgs/msg/LaserScan")
    assert r.header.frame_id == "agv2/base_link"
    assert r.angle_max == pytest.approx(1.0)
    assert r.ranges.tolist() == [1.0, 2.0, 4.0, 0.5, 3.0]
    assert r.range_max == 4.0


def test_path_round_trip():
    wp = [(0.5, 0.5), (3.5, 0.5), (3.5, 2.5)]
    p = Path(stamp_ns=5, robot_id="agv1", algorithm="improved", waypoints=wp,
             length=5.0, turning_points=1, planning_time_ms=1.0)  # fmt: skip
    r = _round_trip(mp.path_to_ros(p), "nav_msgs/msg/Path")
    assert [(ps.pose.position.x, ps.pose.position.y) for ps in r.poses] == [
        (0.5, 0.5),
        (3.5, 0.5),
        (3.5, 2.5),
    ]
    q = r.poses[1].pose.orientation  # heading up the second segment
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(math.pi / 2)


def test_map_round_trip_keeps_layout_and_unknown():
    data = bytes([0, 100, 255, 0, 50, 0])
    m = OccupancyGrid(stamp_ns=0, resolution=0.5, origin_x=-1.0, origin_y=2.0, width=3, height=2, data=data)
    r = _round_trip(mp.map_to_ros(m), "nav_msgs/msg/OccupancyGrid")
    assert (r.info.width, r.info.height, r.info.resolution) == (3, 2, 0.5)
    assert (r.info.origin.position.x, r.info.origin.position.y) == (-1.0, 2.0)
    assert r.data.tolist() == [0, 100, -1, 0, 50, 0]


def test_status_round_trip():
    st = NavStatus(stamp_ns=1, robot_id="agv1", state="failed", reason="no_path", source="planner")
    r = _round_trip(mp.status_to_ros(st), "diagnostic_msgs/msg/DiagnosticStatus")
    assert (r.level, r.name, r.message) == (2, "agv-nav/agv1", "failed: no_path")
    assert {kv.key: kv.value for kv in r.values}["source"] == "planner"


def _pose_stamped(x, y, frame="map"):
    T = TS.types
    msg = T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id=frame
        ),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )
    return bytes(TS.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))


def test_goal_from_pose_stamped():
    g = mp.goal_from_ros(_pose_stamped(23.5, 22.0), "agv1", mission_id="m", stamp_ns=9)
    assert (g.robot_id, g.x, g.y, g.mission_id, g.stamp_ns) == ("agv1", 23.5, 22.0, "m", 9)


def test_twist_from_ros():
    T = TS.types
    v3 = T["geometry_msgs/msg/Vector3"]
    raw = bytes(TS.serialize_cdr(T["geometry_msgs/msg/Twist"](linear=v3(x=0.3, y=0.0, z=0.0),
                                                              angular=v3(x=0.0, y=0.0, z=0.1)),
                                 "geometry_msgs/msg/Twist"))  # fmt: skip
    t = mp.twist_from_ros(raw, "agv1")
    assert (t.v, t.w) == (0.3, 0.1)


@pytest.mark.parametrize(
    ("data", "kind"),
    [
        (b"", "truncated"),
        (b"\x00\x01", "truncated"),
        (b"\x07\x07\x00\x00" + b"\x00" * 80, "malformed"),
        (_pose_stamped(1.0, 1.0)[:30], "truncated"),
        (_pose_stamped(float("nan"), 1.0), "not_finite"),
        (_pose_stamped(1.0, 1.0, frame="odom"), "wrong_frame"),
    ],
)
def test_bad_goals_are_rejected(data, kind):
    with pytest.raises(MessageError) as e:
        mp.goal_from_ros(data, "agv1")
    assert e.value.kind == kind


def test_goal_off_the_map_or_in_an_obstacle():
    m = OccupancyGrid(stamp_ns=0, resolution=1.0, origin_x=0.0, origin_y=0.0, width=2, height=2,
                      data=bytes([0, 100, 0, 0]))  # fmt: skip
    mp.check_goal_on_map(mp.goal_from_ros(_pose_stamped(0.5, 1.5), "agv1"), m)
    for (x, y), kind in (((2.5, 0.5), "goal_out_of_bounds"), ((-0.1, 0.5), "goal_out_of_bounds"),
                         ((1.5, 0.5), "goal_in_obstacle")):  # fmt: skip
        with pytest.raises(MessageError) as e:
            mp.check_goal_on_map(mp.goal_from_ros(_pose_stamped(x, y), "agv1"), m)
        assert e.value.kind == kind


def test_wrong_type_or_hash_in_the_key():
    w = mp.Wire()
    good = w.topic_key("/goal_pose", "geometry_msgs/msg/PoseStamped")
    assert w.check_key(good, "geometry_msgs/msg/PoseStamped") == "/goal_pose"
    assert w.check_key(w.topic_key("/agv2/goal_pose", "geometry_msgs/msg/PoseStamped"),
                       "geometry_msgs/msg/PoseStamped") == "/agv2/goal_pose"  # fmt: skip
    for key, kind in (
        (good.rsplit("/", 1)[0] + "/RIHS01_" + "0" * 64, "wrong_type_hash"),
        (w.topic_key("/goal_pose", "geometry_msgs/msg/Twist"), "wrong_type"),
        (good.rsplit("/", 1)[0] + "/TypeHashNotSupported", "wrong_type_hash"),
    ):
        with pytest.raises(MessageError) as e:
            w.check_key(key, "geometry_msgs/msg/PoseStamped")
        assert e.value.kind == kind


def test_gids_are_xxh3_128_of_the_token_low_half_first():
    a, b = mp.entity_gid("@ros2_lv/0/x/0/1/MP/a"), mp.entity_gid("@ros2_lv/0/x/0/2/MP/a")
    assert len(a) == len(b) == 16 and a != b
    # XXH3-128 of "" is 99aa06d3014798d8 (high) 6001c324468d497f (low); rmw_zenoh copies low then high
    assert (
        mp.entity_gid("") == bytes.fromhex("6001c324468d497f")[::-1] + bytes.fromhex("99aa06d3014798d8")[::-1]
    )


def test_humble_tokens_carry_no_type_hash():
    tok = mp.Wire(distro="humble").entity_token("z", 3, "MS", "/goal_pose", "geometry_msgs/msg/PoseStamped",
                                                mp.RosQoS(depth=10))  # fmt: skip
    assert tok == (
        "@ros2_lv/0/z/0/3/MS/%/%/agv_nav_gateway/%goal_pose/geometry_msgs::msg::dds_::PoseStamped_/"
        "TypeHashNotSupported/::,10:,:,:,,"
    )
    with pytest.raises(ValueError, match="not one of"):
        mp.Wire(distro="iron")


def test_attachment_equals_zenohs_own_serializer():
    """rmw_zenoh writes the attachment with zenoh's ext serializer (C++); zenoh-python's z_serialize
    is the same format: int64, int64, then the GID as a length-prefixed byte sequence."""
    import zenoh
    import zenoh.ext as zx

    gid = bytes(range(100, 116))
    ours = mp.encode_attachment(12, 1_765_000_000_000_000_001, gid)
    theirs = zx.z_serialize((zx.Int64(12), zx.Int64(1_765_000_000_000_000_001), gid)).to_bytes()
    assert ours == theirs
    back = zx.z_deserialize(tuple[zx.Int64, zx.Int64, bytes], zenoh.ZBytes(ours))
    assert (int(back[0]), int(back[1]), bytes(back[2])) == (12, 1_765_000_000_000_000_001, gid)
