from __future__ import annotations

import numpy as np
import pytest

from messages import Goal, MessageError
from services.common.boundary import check_goal, check_point
from services.core.grid import Grid

GRID = Grid(np.eye(4, dtype=bool), resolution=0.5, origin_x=1.0, origin_y=0.0)


def goal(x: float, y: float, robot: str = "agv1") -> Goal:
    return Goal(stamp_ns=0, robot_id=robot, x=x, y=y)


def test_a_free_goal_on_the_map_passes():
    check_goal(goal(1.25, 0.75), GRID, known_robots={"agv1"})


@pytest.mark.parametrize("x,y,kind", [(0.9, 0.5, "goal_out_of_bounds"), (3.0, 0.5, "goal_out_of_bounds"),
                                      (1.5, 2.1, "goal_out_of_bounds"), (1.25, 0.25, "goal_in_obstacle"),
                                      (2.75, 1.75, "goal_in_obstacle")])  # fmt: skip
def test_goals_off_the_map_or_in_obstacles(x, y, kind):
    with pytest.raises(MessageError) as e:
        check_goal(goal(x, y), GRID, key="agv/agv1/goal")
    assert e.value.kind == kind and e.value.key == "agv/agv1/goal" and f"({x:g}, {y:g})" in e.value.reason


def test_unknown_robot():
    with pytest.raises(MessageError, match="no robot 'ghost' here") as e:
        check_goal(goal(1.25, 0.75, "ghost"), GRID, known_robots={"agv1", "agv2"})
    assert e.value.kind == "unknown_robot"


def test_start_points_get_their_own_kinds():
    with pytest.raises(MessageError) as e:
        check_point(1.25, 0.25, GRID, what="start", type_name="PlanRequest")
    assert e.value.kind == "start_in_obstacle" and "PlanRequest" in str(e.value)


def test_without_a_map_only_the_robot_is_checked():
    check_goal(goal(1e6, 1e6), None, known_robots={"agv1"})
    with pytest.raises(MessageError, match="no robot"):
        check_goal(goal(0, 0, "ghost"), None, known_robots={"agv1"})
