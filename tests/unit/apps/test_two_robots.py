"""Two AGVs on one map, in process (the cores of the stack): they see each other as movers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.global_planner import load_map
from services.runner import InProcessStack
from sim.core import RobotSpec


def test_two_agvs_swap_corners_of_paper25_without_touching_or_blocking_the_map() -> None:
    grid = load_map("paper25")
    stack = InProcessStack(
        grid,
        [RobotSpec("agv1", 1.5, 1.5, math.pi / 4), RobotSpec("agv2", 23.5, 23.5, -3 * math.pi / 4)],
        max_time=200.0,
    )
    stack.goal("agv1", (23.5, 23.5), "m1")
    stack.goal("agv2", (1.5, 1.5), "m2")
    stack.drive()
    res = {r.robot_id: r for r in stack.sim.results}
    assert set(res) == {"agv1", "agv2"}
    for r in res.values():
        assert r.metrics.reached, (r.robot_id, r.metrics.status, r.metrics.reason)
        assert r.metrics.collisions == 0
    # the two never came closer than their footprints
    a, b = res["agv1"].trace, res["agv2"].trace
    n = min(len(a.x), len(b.x))
    gap = np.hypot(np.subtract(a.x[:n], b.x[:n]), np.subtract(a.y[:n], b.y[:n])) - 0.6
    assert gap.min() > 0.0
    # and neither reported the other as an obstacle: the planner's map is the static map
    assert np.array_equal(stack.planner.planner.grid.blocked, grid.blocked)


@pytest.mark.parametrize("offset", [30, 80])
def test_two_agvs_meeting_head_on_resolve_it_by_right_of_way(offset: int) -> None:
    # the second goal comes `offset` steps after the first: the two meet head-on near (21, 9)
    # and, both replanning the same way, blocked each other until the time limit (both timed
    # out for these offsets); now the one without the right of way (agv2) plans around agv1
    from services.scenario import heading_along, route

    grid = load_map("paper25")
    h1 = heading_along(route(grid, (1.5, 1.5), (23.5, 23.5), 0.3))
    h2 = heading_along(route(grid, (23.5, 23.5), (1.5, 1.5), 0.3))
    stack = InProcessStack(
        grid, [RobotSpec("agv1", 1.5, 1.5, h1), RobotSpec("agv2", 23.5, 23.5, h2)], max_time=150.0
    )
    stack.goal("agv1", (23.5, 23.5), "m1")
    sent = []

    def second_goal(core) -> None:
        if not sent and core.k >= offset:
            sent.append(core.k)
            stack.goal("agv2", (1.5, 1.5), "m2")

    stack.drive(second_goal)
    res = {r.robot_id: r for r in stack.sim.results}
    for r in res.values():
        assert r.metrics.reached, (r.robot_id, r.metrics.status, r.metrics.reason)
        assert r.metrics.collisions == 0
    assert res["agv2"].metrics.replans >= 1  # it gave way
    # the cells kept out of agv2's plans were for those plans only: the map is the static map
    assert np.array_equal(stack.planner.planner.grid.blocked, grid.blocked)


@pytest.mark.parametrize("other", ["agv0", "agv9"])
def test_a_robot_standing_on_the_route_is_planned_around_whatever_its_priority(other: str) -> None:
    # a robot with no mission (parked, failed or with a dead controller) stands on agv1's
    # route; agv1 drove up to it and stood there until the time limit, whichever had the right
    # of way; now a robot that stood still for 2 s is in everyone's way and planned around
    from services.scenario import heading_along, route

    grid = load_map("paper25")
    h1 = heading_along(route(grid, (1.5, 1.5), (23.5, 23.5), 0.3))
    stack = InProcessStack(
        grid, [RobotSpec("agv1", 1.5, 1.5, h1), RobotSpec(other, 12.0, 2.4, 0.0)], max_time=150.0
    )
    stack.goal("agv1", (23.5, 23.5), "m1")
    stack.drive()
    (res,) = stack.sim.results
    assert res.metrics.reached, (res.metrics.status, res.metrics.reason)
    assert res.metrics.collisions == 0 and res.metrics.replans >= 1
    assert np.array_equal(stack.planner.planner.grid.blocked, grid.blocked)  # never on the map
