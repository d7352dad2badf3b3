"""The ROS 2 gateway in a real stack: a client that behaves as an rmw_zenoh node (its own process,
raw zenoh + rosbags, nothing of agv-nav) sees the map after joining late, the odometry and the
plan of a lockstep mission, the gateway's liveliness tokens, and starts that mission with a
PoseStamped on ``/goal_pose``; goals that do not translate are counted and start nothing."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

HERE = Path(__file__).resolve().parent


class _Client:
    """The ROS 2 stand-in as a subprocess, read line by line on a thread."""

    def __init__(self, endpoint: str) -> None:
        self.p = subprocess.Popen(
            [sys.executable, str(HERE / "ros2_client.py"), endpoint],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd="/", start_new_session=True,
        )  # fmt: skip
        self.lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            try:
                self.lines.put(json.loads(line))
            except ValueError:
                continue  # zenoh's own log lines share stdout

    def expect(self, field: str, timeout: float = 30.0) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                msg = self.lines.get(timeout=0.2)
            except queue.Empty:
                if self.p.poll() is not None:
                    raise AssertionError(f"ROS 2 client exited ({self.p.returncode})") from None
                continue
            if field in msg:
                return msg
        raise AssertionError(f"ROS 2 client printed no {field!r} within {timeout} s")

    def send(self, line: str) -> None:
        assert self.p.stdin is not None
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait(5)
        for f in (self.p.stdin, self.p.stdout):
            if f is not None:
                try:
                    f.close()
                except OSError:
                    pass


def _gateway_stats(stack) -> dict:
    from messages import ServiceStats
    from messages.codec import decode_sample

    for r in stack.session.get(stack.keys.stats("ros2_gateway"), timeout=2.0):
        if r.ok:
            return decode_sample(r.ok, ServiceStats).rejected
    return {}


def test_a_ros2_node_sees_the_stack_and_drives_a_mission(stack) -> None:
    stack.start("sim", "sim")
    stack.start("dwa", "dwa")
    stack.start("planner", "planner")
    stack.start("ros2", "ros2")
    stack.wait_ready("planner", "dwa.agv1", "simulator", "ros2_gateway")
    stack.watch()
    time.sleep(1.0)  # the map went out long before the ROS 2 node exists
    client = _Client(stack.endpoint)
    try:
        client.expect("ready")
        grid = client.expect("map")["map"]  # joined late, still got the transient-local map
        assert (grid["width"], grid["height"], grid["frame"]) == (25, 25, "map")
        assert grid["occupied"] > 0

        client.send("bad")  # no attachment, wrong hash, truncated CDR, a goal off the map
        client.expect("sent")
        deadline = time.monotonic() + 10
        rejected: dict = {}
        want = {"missing_attachment", "wrong_type_hash", "truncated", "goal_out_of_bounds"}
        while time.monotonic() < deadline and not want <= set(rejected):
            time.sleep(0.2)
            rejected = _gateway_stats(stack)
        assert want <= set(rejected), rejected
        time.sleep(0.5)
        assert not [s for s in stack.statuses if s.mission_id.startswith("ros2-")]  # nothing started

        client.send("goal 23.5 23.5")
        client.expect("sent")
        st = stack.wait_status(lambda s: s.mission_id.startswith("ros2-"), timeout=30)
        summary = stack.summary(st.mission_id)
        assert summary.reached, (summary.reason, summary.events)
        assert stack.lau.procs[3].alive()  # the gateway survived the bad input
        client.send("report")
        final = client.expect("final")["final"]
    finally:
        client.stop()
    assert final["odom"] > 50 and final["plan"] >= 1 and final["map"] >= 1
    assert final["bad_attachments"] == 0 and final["seq_ok"]
    assert final["last_odom"]["frame"] == "map" and final["last_odom"]["child"] == "agv1/base_link"
    assert abs(final["last_odom"]["x"] - 23.5) < 0.6 and abs(final["last_odom"]["y"] - 23.5) < 0.6
    assert final["last_plan"][-1] == pytest.approx([23.5, 23.5], abs=0.3)
    tokens = final["tokens"]
    assert any(t.endswith("/NN/%/%/agv_nav_gateway") for t in tokens), tokens
    published = (
        ("%agv1%odom", "nav_msgs::msg::dds_::Odometry_"),
        ("%map", "nav_msgs::msg::dds_::OccupancyGrid_"),
        ("%agv1%plan", "nav_msgs::msg::dds_::Path_"),
        ("%tf", "tf2_msgs::msg::dds_::TFMessage_"),
    )
    for topic, dds in published:
        assert any(f"/MP/%/%/agv_nav_gateway/{topic}/{dds}/RIHS01_" in t for t in tokens), (topic, tokens)
    assert any(
        "/MS/%/%/agv_nav_gateway/%goal_pose/geometry_msgs::msg::dds_::PoseStamped_/" in t for t in tokens
    )
    assert any(t.endswith("%map/nav_msgs::msg::dds_::OccupancyGrid_/" + t.split("/")[-2] + "/:1:,1:,:,:,,")
               for t in tokens)  # fmt: skip


def test_manual_mode_forwards_cmd_vel_unless_a_dwa_drives_the_robot(launcher, router, client) -> None:
    from messages import Odometry, Twist
    from messages.keys import Keys
    from services.common.health import declare_health_token
    from services.common.pubsub import LATEST, declare_publisher, subscribe
    from services.common.rejections import Rejections

    keys = Keys()
    gw = launcher.start("ros2", "ros2", "--manual", "--connect", router)
    got: list = []
    sub = subscribe(client, keys.cmd_vel("agv1"), Twist, got.append, Rejections("test"))
    odom = declare_publisher(client, keys.odom("agv1"), Odometry, LATEST)
    ros = _Client(router)
    try:
        ros.expect("ready", timeout=60)
        assert odom.wait_for_subscribers(30.0)  # the gateway's odometry subscription
        time.sleep(0.2)
        odom.put(Odometry(stamp_ns=1, robot_id="agv1", x=1.0, y=1.0, theta=0.0, v=0.0, w=0.0, step=41))
        time.sleep(0.3)
        ros.send("cmd 0.5 0.1")
        ros.expect("sent")
        deadline = time.monotonic() + 10
        while not got and time.monotonic() < deadline:
            time.sleep(0.05)
        assert got and (got[0].v, got[0].w, got[0].step, got[0].robot_id) == (0.5, 0.1, 41, "agv1")
        token = declare_health_token(client, keys, "dwa.agv1")  # now a DWA drives agv1
        time.sleep(0.5)
        ros.send("cmd 0.2 0.0")
        ros.expect("sent")
        time.sleep(1.0)
        assert len(got) == 1  # refused: the ROS 2 side must be the only source of commands
        token.undeclare()
        assert gw.alive()
        assert "dwa_running" in gw.output()
    finally:
        ros.stop()
        sub.undeclare()
