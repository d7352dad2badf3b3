"""Several AGVs over a real router: one DWA process serving two robots (issue #12)."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.integration


def test_one_dwa_process_drives_two_agvs_at_once(stack) -> None:
    # two missions along the map's bottom and top rows: the robots never meet
    stack.start("planner", "planner")
    stack.start("dwa", "dwa", "--robot", "agv1", "--robot", "agv2")
    stack.start("sim", "sim", "--robot", "agv1:1.5,0.5", "--robot", "agv2:1.5,24.5")
    # one process, but each robot announces itself: the simulator waits for both commands
    stack.wait_ready("planner", "dwa.agv1", "dwa.agv2", "simulator")
    m1 = stack.goal(23.5, 0.5, robot="agv1")
    m2 = stack.goal(23.5, 24.5, robot="agv2")
    s1, s2 = stack.summary(m1, timeout=180.0), stack.summary(m2, timeout=180.0)
    for s in (s1, s2):
        assert s.reached, (s.robot_id, s.reason, s.events[-5:])
        assert s.collisions == 0
        assert s.metrics["driven_length"] > 20.0  # each really crossed the map
    # each robot was driven by its own controller: their commands' robots are their own
    assert {st.robot_id for st in stack.statuses if st.source.startswith("dwa")} == {"agv1", "agv2"}


def test_two_agvs_swapping_corners_give_way_by_right_of_way(stack) -> None:
    # head-on across paper25, goals sent one after the other (so they meet wherever the wall
    # clock puts the second start): they used to block each other until the time limit
    stack.start("planner", "planner")
    stack.start("dwa", "dwa", "--robot", "agv1", "--robot", "agv2")
    stack.start("sim", "sim", "--robot", "agv1:1.5,1.5", "--robot", "agv2:23.5,23.5")
    stack.wait_ready("planner", "dwa.agv1", "dwa.agv2", "simulator")
    m1 = stack.goal(23.5, 23.5, robot="agv1")
    m2 = stack.goal(1.5, 1.5, robot="agv2")
    for m in (m1, m2):
        s = stack.summary(m, timeout=180.0)
        assert s.reached, (s.robot_id, s.reason, s.events[-5:])
        assert s.collisions == 0


def test_a_robot_without_a_live_controller_is_planned_around(stack) -> None:
    # agv9 has no DWA (as after its controller died): it stands on agv1's route; the simulator
    # waits only for live controllers, and agv1 plans around the robot standing in its way
    stack.start("planner", "planner")
    stack.start("dwa", "dwa", "--robot", "agv1")
    stack.start("sim", "sim", "--robot", "agv1:1.5,1.5", "--robot", "agv9:12.0,2.4,0.0")
    stack.wait_ready("planner", "dwa.agv1", "simulator")
    s = stack.summary(stack.goal(23.5, 23.5, robot="agv1"), timeout=180.0)
    assert s.reached, (s.reason, s.events[-5:])
    assert s.collisions == 0 and s.metrics["replans"] >= 1
