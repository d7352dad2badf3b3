"""Several AGVs over a real router: one DWA process serving two robots (issue #12)."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.integration


def _fleet(stack, dwa: tuple[str, ...], sim: tuple[str, ...]) -> None:
    """Planner, one DWA process for the robots ``dwa``, the simulator with the robots ``sim``
    (``ID:X,Y[,THETA]``); waits until every controller and the simulator are up."""
    stack.start("planner", "planner")
    stack.start("dwa", "dwa", *(a for r in dwa for a in ("--robot", r)))
    stack.start("sim", "sim", *(a for r in sim for a in ("--robot", r)))
    stack.wait_ready("planner", *(f"dwa.{r}" for r in dwa), "simulator")


def test_one_dwa_process_drives_two_agvs_at_once(stack) -> None:
    # two missions along the map's bottom and top rows: the robots never meet
    # one process, but each robot announces itself (dwa.agv1, dwa.agv2): the simulator waits
    # for both commands
    _fleet(stack, ("agv1", "agv2"), ("agv1:1.5,0.5", "agv2:1.5,24.5"))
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
    _fleet(stack, ("agv1", "agv2"), ("agv1:1.5,1.5", "agv2:23.5,23.5"))
    m1 = stack.goal(23.5, 23.5, robot="agv1")
    m2 = stack.goal(1.5, 1.5, robot="agv2")
    for m in (m1, m2):
        s = stack.summary(m, timeout=180.0)
        assert s.reached, (s.robot_id, s.reason, s.events[-5:])
        assert s.collisions == 0


def test_a_robot_without_a_live_controller_is_planned_around(stack) -> None:
    # agv9 has no DWA (as after its controller died): it stands on agv1's route; the simulator
    # waits only for live controllers, and agv1 plans around the robot standing in its way
    _fleet(stack, ("agv1",), ("agv1:1.5,1.5", "agv9:12.0,2.4,0.0"))
    s = stack.summary(stack.goal(23.5, 23.5, robot="agv1"), timeout=180.0)
    assert s.reached, (s.reason, s.events[-5:])
    assert s.collisions == 0 and s.metrics["replans"] >= 1
