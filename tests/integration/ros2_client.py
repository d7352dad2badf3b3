"""A stand-in for a ROS 2 node over rmw_zenoh: raw zenoh + rosbags, nothing from agv-nav.

Run as a script (``python ros2_client.py ENDPOINT``). It behaves as rmw_zenoh's endpoints do:
exact keys ``0/<topic>/<dds type>/<RIHS01 hash>`` (hashes computed by rosbags), an
AdvancedSubscriber with history for the transient-local ``/map``, the 33-byte attachment
parsed on every sample and written on every sample it publishes, CDR decoded by rosbags.

Protocol: JSON lines on stdout (``{"ready": true}``, ``{"map": ...}``, ``{"final": ...}``);
commands on stdin: ``bad`` (publish four goals that must be rejected), ``goal X Y`` (a valid
PoseStamped on ``/goal_pose``), ``cmd V W`` (a Twist on ``/agv1/cmd_vel``), ``report`` (print
what was seen and exit).
"""

import hashlib
import json
import struct
import sys
import threading
import time

import zenoh
import zenoh.ext as zx
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
ATT = struct.Struct("<qqB16s")


def key(topic, ros_type, hash_=None):
    pkg, kind, name = ros_type.split("/")
    return f"0/{topic.strip('/')}/{pkg}::{kind}::dds_::{name}_/{hash_ or TS.hash_rihs01(ros_type)}"


def pose_stamped(x, y):
    return T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="map"
        ),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )


def main() -> int:
    endpoint = sys.argv[1]
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    lock = threading.Lock()
    seen = {"odom": 0, "plan": 0, "map": 0, "tokens": [], "bad_attachments": 0, "seq_ok": True}
    last_seq = {}
    gid = hashlib.blake2b(b"ros2-test-client", digest_size=16).digest()

    def parse(sample, ros_type):
        att = sample.attachment
        raw = att.to_bytes() if att is not None else b""
        if len(raw) != ATT.size:
            with lock:
                seen["bad_attachments"] += 1
            return None
        seq, ts, n, pub_gid = ATT.unpack(raw)
        k = str(sample.key_expr)
        with lock:
            if n != 16 or ts <= 0 or seq <= last_seq.get((k, pub_gid), 0):
                seen["seq_ok"] = False
            last_seq[(k, pub_gid)] = seq
        return TS.deserialize_cdr(sample.payload.to_bytes(), ros_type)

    def on_odom(sample):
        m = parse(sample, "nav_msgs/msg/Odometry")
        if m is not None:
            with lock:
                seen["odom"] += 1
                seen["last_odom"] = {"x": m.pose.pose.position.x, "y": m.pose.pose.position.y,
                                     "frame": m.header.frame_id, "child": m.child_frame_id}  # fmt: skip

    def on_plan(sample):
        m = parse(sample, "nav_msgs/msg/Path")
        if m is not None:
            with lock:
                seen["plan"] += 1
                seen["last_plan"] = [[p.pose.position.x, p.pose.position.y] for p in m.poses]

    def on_map(sample):
        m = parse(sample, "nav_msgs/msg/OccupancyGrid")
        if m is not None:
            info = {"width": m.info.width, "height": m.info.height, "resolution": m.info.resolution,
                    "occupied": int((m.data == 100).sum()), "frame": m.header.frame_id}  # fmt: skip
            with lock:
                seen["map"] += 1
            print(json.dumps({"map": info}), flush=True)

    def on_token(sample):
        if sample.kind == zenoh.SampleKind.PUT:
            with lock:
                seen["tokens"].append(str(sample.key_expr))

    with zenoh.open(conf) as s:
        subs = [
            s.liveliness().declare_subscriber("@ros2_lv/0/**", on_token, history=True),
            s.declare_subscriber(key("/agv1/odom", "nav_msgs/msg/Odometry"), on_odom),
            s.declare_subscriber(key("/agv1/plan", "nav_msgs/msg/Path"), on_plan),
            # what rmw_zenoh declares for a reliable transient-local subscription of depth 1
            zx.declare_advanced_subscriber(
                s, key("/map", "nav_msgs/msg/OccupancyGrid"), on_map,
                history=zx.HistoryConfig(detect_late_publishers=True, max_samples=1),
                recovery=zx.RecoveryConfig(heartbeat=True), subscriber_detection=True,
            ),
        ]  # fmt: skip
        goal_type = "geometry_msgs/msg/PoseStamped"
        good_key = key("/goal_pose", goal_type)
        pub = s.declare_publisher(good_key)
        seq = [0]

        def attachment():
            seq[0] += 1
            return ATT.pack(seq[0], time.time_ns(), 16, gid)

        deadline = time.monotonic() + 10
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.02)
        print(json.dumps({"ready": True}), flush=True)
        for line in sys.stdin:
            cmd = line.split()
            if not cmd:
                continue
            if cmd[0] == "bad":
                good = bytes(TS.serialize_cdr(pose_stamped(3.5, 1.5), goal_type))
                pub.put(good)  # no attachment
                s.put(key("/goal_pose", goal_type, "RIHS01_" + "0" * 64), good, attachment=attachment())
                pub.put(good[:25], attachment=attachment())  # truncated CDR
                off_map = bytes(TS.serialize_cdr(pose_stamped(500.0, 1.5), goal_type))
                pub.put(off_map, attachment=attachment())
                print(json.dumps({"sent": "bad"}), flush=True)
            elif cmd[0] == "goal":
                data = bytes(TS.serialize_cdr(pose_stamped(float(cmd[1]), float(cmd[2])), goal_type))
                pub.put(data, attachment=attachment())
                print(json.dumps({"sent": "goal"}), flush=True)
            elif cmd[0] == "cmd":
                tw = T["geometry_msgs/msg/Twist"](
                    linear=T["geometry_msgs/msg/Vector3"](x=float(cmd[1]), y=0.0, z=0.0),
                    angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=float(cmd[2])),
                )
                cmd_pub = s.declare_publisher(key("/agv1/cmd_vel", "geometry_msgs/msg/Twist"))
                deadline = time.monotonic() + 10
                while not cmd_pub.matching_status.matching and time.monotonic() < deadline:
                    time.sleep(0.02)
                cmd_pub.put(bytes(TS.serialize_cdr(tw, "geometry_msgs/msg/Twist")), attachment=attachment())
                cmd_pub.undeclare()
                print(json.dumps({"sent": "cmd"}), flush=True)
            elif cmd[0] == "report":
                break
        time.sleep(0.1)
        with lock:
            out = dict(seen)
        for sub in subs:
            sub.undeclare()
    print(json.dumps({"final": out}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
