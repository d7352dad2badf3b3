"""Missions over a real router, the services as separate processes started in various orders."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

HERE = Path(__file__).resolve().parent
SIM = ("sim", "--random-obstacles", "5", "--seed", "5")


@pytest.mark.parametrize("order", [("sim", "dwa", "planner"), ("planner", "dwa", "sim")])
def test_services_in_any_order_reach_the_goal_without_collision(stack, order) -> None:
    args = {"sim": SIM, "dwa": ("dwa", "--robot", "agv1"), "planner": ("planner",)}
    for name in order:
        stack.start(name, *args[name])
        time.sleep(0.3)  # really one after the other
    stack.wait_ready("planner", "dwa.agv1", "simulator")
    mission = stack.goal(23.5, 23.5)
    s = stack.summary(mission)
    assert s.reached, (s.reason, s.events)
    assert s.collisions == 0
    assert s.metrics["min_clearance"] >= 0.0
    assert s.metrics["replans"] >= 1  # the random obstacles were met and planned around
    assert s.metrics["driven_length"] > 30.0  # it really drove across the map
    states = [st.state for st in stack.statuses if st.mission_id == mission]
    assert states[0] == "planning" and "following" in states and states[-1] == "reached"


def test_independent_msgpack_client_sees_the_agv_reach_the_goal(stack) -> None:
    """A client importing nothing from agv-nav (raw zenoh + msgpack, its own process)."""
    client = subprocess.Popen(
        [sys.executable, str(HERE / "plain_client.py"), stack.endpoint, "90"],
        stdout=subprocess.PIPE,
        text=True,
        cwd="/",
        start_new_session=True,
    )
    try:
        assert json.loads(client.stdout.readline()) == {"ready": True}
        for name, args in (("planner", ("planner",)), ("dwa", ("dwa",)), ("sim", ("sim",))):
            stack.start(name, *args)
        stack.wait_ready("planner", "dwa.agv1", "simulator")
        mission = stack.goal(23.5, 23.5)
        assert stack.summary(mission).reached
        out, _ = client.communicate(timeout=30)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait(5)
    lines = [json.loads(x) for x in out.splitlines() if x.strip()]
    final = lines[-1]["final"]
    states = [x["state"] for x in lines if "state" in x]
    assert "following" in states and states[-1] == "reached"
    assert final["odom"] > 100
    last = final["last_odom"]
    assert last["robot_id"] == "agv1"
    assert abs(last["x"] - 23.5) < 0.6 and abs(last["y"] - 23.5) < 0.6
    assert final["encodings"] == ["application/msgpack;Odometry"]


def test_late_planner_still_receives_the_map(stack) -> None:
    stack.start("sim", "sim")
    stack.start("dwa", "dwa")
    stack.wait_ready("dwa.agv1", "simulator")
    time.sleep(1.0)  # the map was published long before the planner exists
    stack.start("planner", "planner")
    stack.wait_ready("planner")
    mission = stack.goal(23.5, 23.5)
    s = stack.summary(mission)
    assert s.reached
    assert s.metrics["path_length"] > 30.0  # planned on the map it received late


def test_a_plan_that_arrives_before_its_goal_still_ends_the_mission(stack) -> None:
    """Goal and plan travel on different keys and callback threads, so the simulator and the
    DWA may see a mission's plan before its goal. Here a stand-in planner (the test) sends the
    plan first, then the goal of the same mission: the mission must still run and end reached
    (before the fix the goal restarted the mission without its plan and it never ended)."""
    from messages.navigation import Goal, Path
    from services.common.pubsub import declare_publisher

    stack.start("sim", "sim", "--max-time", "120")
    stack.start("dwa", "dwa")
    stack.wait_ready("dwa.agv1", "simulator")
    stack.watch()
    mission = "plan-first"
    wp = [(1.5, 1.5), (5.5, 1.5)]  # along the open bottom row of paper25
    plan = Path(
        stamp_ns=time.time_ns(), robot_id="agv1", algorithm="improved", waypoints=wp, length=4.0,
        turning_points=0, planning_time_ms=0.1, seq=1, mission_id=mission,
    )
    plan_pub = declare_publisher(stack.session, stack.keys.plan("agv1"), Path)
    goal_pub = declare_publisher(stack.session, stack.keys.goal("agv1"), Goal)
    time.sleep(0.5)  # the publishers' routes are set up
    plan_pub.put(plan)
    time.sleep(0.2)
    goal_pub.put(Goal(stamp_ns=time.time_ns(), robot_id="agv1", x=5.5, y=1.5, mission_id=mission))
    s = stack.summary(mission, timeout=60)
    assert s.reached, (s.reason, s.events)
    assert s.metrics["path_length"] == pytest.approx(4.0)  # the mission kept the plan it started with
