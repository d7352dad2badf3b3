"""The planner service's logic (PlannerCore) on an in-memory bus: messages in, messages out."""

from __future__ import annotations

import numpy as np
import pytest

from messages.map import MapUpdate, OccupancyGrid
from messages.motion import Odometry
from messages.navigation import Goal, NavStatus, Path, PlanReply, PlanRequest
from services.core.grid import Grid
from services.global_planner.node import PlannerCore


def _corridor() -> Grid:
    """10 x 7 cells at 0.5 m: two corridors (rows 1 and 5) joined at both ends."""
    b = np.zeros((7, 10), dtype=bool)
    b[0, :] = b[6, :] = True
    b[:, 0] = b[:, 9] = True
    b[2:5, 2:8] = True  # the island between the corridors
    return Grid(b, 0.5)


@pytest.fixture
def bus():
    plans: list[Path] = []
    statuses: list[NavStatus] = []
    core = PlannerCore(plans.append, statuses.append, algorithm="astar", robot_radius=0.1)
    grid = _corridor()
    core.on_map(OccupancyGrid.from_grid(grid, stamp_ns=1))
    return core, plans, statuses, grid


def _odom(x: float, y: float) -> Odometry:
    return Odometry(stamp_ns=1, robot_id="r1", x=x, y=y, theta=0.0, v=0.0, w=0.0)


def test_goal_waits_for_odometry_then_plans_from_it(bus) -> None:
    core, plans, statuses, _ = bus
    core.on_goal(Goal(stamp_ns=2, robot_id="r1", x=4.25, y=0.75, mission_id="m1"))
    assert not plans
    assert statuses[-1].state == "planning" and statuses[-1].reason == "waiting"
    core.on_odom(_odom(0.75, 0.75))
    core.pending()
    assert len(plans) == 1
    p = plans[0]
    assert p.robot_id == "r1" and p.mission_id == "m1" and p.seq == 1
    assert p.waypoints[0] == pytest.approx((0.75, 0.75)) and p.waypoints[-1] == pytest.approx((4.25, 0.75))
    assert statuses[-1].source == "planner"


def test_goals_that_make_no_sense_are_rejected_and_leave_the_mission_alone(bus) -> None:
    core, plans, statuses, _ = bus
    kinds: list[str] = []
    core.reject_error = lambda err: kinds.append(err.kind)
    core.on_odom(_odom(0.75, 0.75))
    core.on_goal(Goal(stamp_ns=2, robot_id="r1", x=4.25, y=0.75, mission_id="good"))
    n_plans, n_status = len(plans), len(statuses)
    core.on_goal(Goal(stamp_ns=3, robot_id="r1", x=2.25, y=1.75))  # inside the island
    core.on_goal(Goal(stamp_ns=4, robot_id="r1", x=-3.0, y=0.75))  # off the map
    core.on_goal(Goal(stamp_ns=5, robot_id="ghost", x=4.25, y=0.75))  # nobody simulates it
    assert kinds == ["goal_in_obstacle", "goal_out_of_bounds", "unknown_robot"]
    assert (len(plans), len(statuses)) == (n_plans, n_status)
    assert core.missions["r1"].goal.mission_id == "good"


def test_query_errors_are_replies_with_codes(bus) -> None:
    core, plans, _, _ = bus
    out = core.on_request(PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(99.0, 0.75)))
    assert (
        isinstance(out, PlanReply) and not out.ok and out.code == "out_of_bounds" and "outside" in out.reason
    )
    ok = core.on_request(PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(4.25, 2.75)))
    assert ok.ok and ok.path is not None and not plans  # a plain query publishes nothing


def test_replan_request_applies_sensed_cells_and_publishes_the_other_way(bus) -> None:
    core, plans, _, grid = bus
    core.on_odom(_odom(0.75, 0.75))
    core.on_goal(Goal(stamp_ns=2, robot_id="r1", x=4.25, y=0.75))
    lower = plans[-1]
    assert max(y for _, y in lower.waypoints) < 1.0  # straight along the lower corridor
    reply = core.on_request(
        PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(4.25, 0.75), blocked=[(5, 1)], replan=True)
    )
    assert reply.ok
    assert plans[-1] is not lower and plans[-1].seq == lower.seq + 1
    assert max(y for _, y in plans[-1].waypoints) > 2.5  # around the island, by the upper corridor


def test_a_retried_request_gets_the_same_reply_and_changes_nothing(bus) -> None:
    core, plans, _, _ = bus
    core.on_odom(_odom(0.75, 0.75))
    core.on_goal(Goal(stamp_ns=2, robot_id="r1", x=4.25, y=0.75))
    req = PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(4.25, 0.75), blocked=[(5, 1)], replan=True,
                      stamp_ns=17)  # fmt: skip
    first = core.on_request(req)
    n_plans, made = len(plans), core.plans_made
    again = core.on_request(req)  # the requester's query timed out and it asked again
    assert again == first and len(plans) == n_plans and core.plans_made == made
    # the same content at another step is a new request: planned (and published) again
    later = core.on_request(PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(4.25, 0.75), replan=True,
                                        stamp_ns=18))  # fmt: skip
    assert later.ok and len(plans) == n_plans + 1 and plans[-1].seq == first.path.seq + 1


def test_avoided_cells_shape_one_plan_and_never_reach_the_map(bus) -> None:
    core, plans, _, grid = bus
    before = core.planner.grid.blocked.copy()
    # the lower corridor's cell (5, 1) kept out of this plan only: it goes by the upper one
    reply = core.on_request(
        PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(4.25, 0.75), avoid=[(5, 1)], stamp_ns=5)
    )
    assert reply.ok and max(y for _, y in reply.path.waypoints) > 2.5
    assert np.array_equal(core.planner.grid.blocked, before)  # given back exactly
    again = core.on_request(PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(4.25, 0.75), stamp_ns=6))
    assert max(y for _, y in again.path.waypoints) < 1.0  # the next plan takes the short way again
    # a cell that was blocked anyway stays blocked after an avoid that names it
    core.on_request(PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(4.25, 0.75), blocked=[(5, 1)]))
    core.on_request(PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(4.25, 0.75), avoid=[(5, 1)],
                                stamp_ns=7))  # fmt: skip
    assert core.planner.grid.blocked[1, 5]


def test_avoided_cells_that_close_every_way_are_planned_through(bus) -> None:
    core, _, _, _ = bus
    before = core.planner.grid.blocked.copy()
    # both corridors kept out of: robots stand in them, they will move on; a plan, not a failure
    reply = core.on_request(PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(4.25, 0.75),
                                        avoid=[(5, 1), (5, 5)], stamp_ns=8, replan=True))  # fmt: skip
    assert reply.ok and max(y for _, y in reply.path.waypoints) < 1.0  # the short way, through them
    assert np.array_equal(core.planner.grid.blocked, before)
    # what was sensed still closes the way: that is a real failure
    shut = core.on_request(PlanRequest(robot_id="r1", start=(0.75, 0.75), goal=(4.25, 0.75),
                                       blocked=[(5, 1), (5, 5)], avoid=[(4, 1)], stamp_ns=9))  # fmt: skip
    assert not shut.ok and shut.code == "no_path"


def test_map_update_from_elsewhere_replans_a_cut_path_only(bus) -> None:
    core, plans, _, _ = bus
    core.on_odom(_odom(0.75, 0.75))
    core.on_goal(Goal(stamp_ns=2, robot_id="r1", x=4.25, y=0.75))
    n = len(plans)
    core.on_update(MapUpdate(stamp_ns=3, blocked=[(5, 5)], source="sim"))  # upper corridor: not on the path
    assert len(plans) == n
    core.on_update(MapUpdate(stamp_ns=3, freed=[(5, 5)], source="sim"))
    assert len(plans) == n
    core.on_update(MapUpdate(stamp_ns=4, blocked=[(5, 1)], source="dwa:r1"))  # its DWA asks itself
    assert len(plans) == n
    core.on_update(MapUpdate(stamp_ns=5, blocked=[(6, 1)], source="dwa:r2"))  # another robot saw it
    assert len(plans) == n + 1
    assert max(y for _, y in plans[-1].waypoints) > 2.5


def test_no_way_left_fails_no_path(bus) -> None:
    core, plans, statuses, _ = bus
    core.on_odom(_odom(0.75, 0.75))
    core.on_goal(Goal(stamp_ns=2, robot_id="r1", x=4.25, y=0.75))
    reply = core.on_request(
        PlanRequest(
            robot_id="r1", start=(0.75, 0.75), goal=(4.25, 0.75), blocked=[(5, 1), (5, 5)], replan=True
        )
    )
    assert not reply.ok and reply.code == "no_path"
    assert (statuses[-1].state, statuses[-1].reason) == ("failed", "no_path")


def test_no_map_yet_is_an_error_reply() -> None:
    core = PlannerCore(lambda p: None, lambda s: None)
    r = core.on_request(PlanRequest(robot_id="r1", start=(1.0, 1.0), goal=(2.0, 2.0)))
    assert not r.ok and r.code == "no_map"


def test_tolerance_reaches_the_planner_and_bad_values_are_usage_errors() -> None:
    import argparse

    from services.global_planner import node

    core = PlannerCore(lambda p: None, lambda s: None, keypoints="corners", tolerance=0.0, robot_radius=0.1)
    core.on_map(OccupancyGrid.from_grid(_corridor(), stamp_ns=1))
    assert core.planner.tolerance == 0.0
    parser = argparse.ArgumentParser()
    node.add_arguments(parser)
    assert parser.parse_args([]).tolerance is None
    assert parser.parse_args(["--tolerance", "0.01"]).tolerance == pytest.approx(0.01)
    for bad in ("-1", "nan", "inf", "wide"):
        with pytest.raises(SystemExit):
            parser.parse_args(["--tolerance", bad])
