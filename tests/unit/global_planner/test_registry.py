"""The planner registry: one entry per planner, and every command line and core reading it."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from messages.map import OccupancyGrid
from messages.motion import Odometry
from messages.navigation import Goal, NavStatus, Path, PlanRequest
from services.core.grid import Grid
from services.global_planner import BadRequest, GlobalPlanner, registry
from services.global_planner import cli as plan_cli
from services.global_planner import node as planner_node
from services.global_planner.node import PlannerCore


def _two_rooms() -> Grid:
    """12 x 8 cells, a wall at column 6 with one gap at row 6: every planner must turn."""
    b = np.zeros((8, 12), dtype=bool)
    b[:6, 6] = True
    return Grid(b)


def _choices(add_arguments, dest: str) -> argparse.Action:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return next(a for a in parser._actions if a.dest == dest)


def test_defaults_of_the_registry() -> None:
    assert registry.algorithms() == ("improved", "astar", "theta")
    assert registry.DEFAULT_KEYPOINTS == "corners"
    assert registry.HYBRID_HEURISTIC == "manhattan"  # the paper's eq. 3
    assert {n: s.heuristic for n, s in registry.PLANNERS.items()} == {
        "improved": "euclidean", "astar": "manhattan", "theta": "euclidean"
    }  # fmt: skip
    assert registry.default_tolerance("improved", "euclidean") == registry.DEFAULT_TOLERANCE
    assert registry.default_tolerance("improved", "manhattan") == 0.0
    assert registry.default_tolerance("astar", "euclidean") == 0.0
    with pytest.raises(KeyError, match="unknown algorithm 'dijkstra'; expected one of improved, astar"):
        registry.get("dijkstra")


@pytest.mark.parametrize("name", registry.algorithms())
def test_every_entry_plans(name: str) -> None:
    p = GlobalPlanner(_two_rooms(), algorithm=name)
    res = p.plan((1.5, 1.5), (10.5, 1.5))
    assert res.algorithm == name and p.heuristic == registry.default_heuristic(name)
    assert res.waypoints[0] == pytest.approx((1.5, 1.5)) and res.waypoints[-1] == pytest.approx((10.5, 1.5))
    assert res.turning_points >= 1 and res.length > 9.0  # around the wall, through the gap


def test_command_lines_read_their_choices_from_the_registry() -> None:
    from services import runner, sim_service

    for add, dest in ((plan_cli.add_arguments, "algorithm"), (planner_node.add_arguments, "algorithm"),
                      (runner.add_arguments, "planner")):  # fmt: skip
        act = _choices(add, dest)
        assert tuple(act.choices) == registry.algorithms() and act.default == registry.DEFAULT_ALGORITHM
    for add in (plan_cli.add_arguments, planner_node.add_arguments, runner.add_arguments):
        act = _choices(add, "keypoints")
        assert tuple(act.choices) == registry.KEYPOINT_MODES and act.default == registry.DEFAULT_KEYPOINTS
        assert tuple(_choices(add, "heuristic").choices) == registry.HEURISTICS
    assert _choices(planner_node.add_arguments, "heuristic").default == registry.HYBRID_HEURISTIC
    assert _choices(runner.add_arguments, "heuristic").default == registry.HYBRID_HEURISTIC
    sim_planner = _choices(sim_service.add_arguments, "planner")  # the sim's obstacle-placement route
    assert tuple(sim_planner.choices) == registry.algorithms()
    assert sim_planner.default == registry.DEFAULT_ALGORITHM
    assert GlobalPlanner(_two_rooms()).keypoints == registry.DEFAULT_KEYPOINTS
    assert PlannerCore(lambda p: None, lambda s: None).keypoints == registry.DEFAULT_KEYPOINTS


def test_a_request_may_name_another_planner() -> None:
    grid = _two_rooms()
    p = GlobalPlanner(grid, algorithm="improved")
    own = p.plan((1.5, 1.5), (10.5, 1.5))
    theta = p.plan((1.5, 1.5), (10.5, 1.5), algorithm="theta")
    ref = GlobalPlanner(grid, algorithm="theta").plan((1.5, 1.5), (10.5, 1.5))
    assert own.algorithm == "improved" and theta.algorithm == "theta"
    assert theta.length == pytest.approx(ref.length) and np.allclose(theta.waypoints, ref.waypoints)
    with pytest.raises(BadRequest, match="unknown algorithm 'dijkstra'"):
        p.plan((1.5, 1.5), (10.5, 1.5), algorithm="dijkstra")


def test_map_updates_reach_a_search_built_for_a_request() -> None:
    p = GlobalPlanner(_two_rooms(), algorithm="astar")
    before = p.plan((1.5, 1.5), (10.5, 1.5), algorithm="improved")
    p.update(blocked=[(6, 6), (6, 7)])  # close the gap: the rooms are no longer connected
    from services.global_planner import NoPath

    for name in ("improved", "astar", "theta"):
        with pytest.raises(NoPath):
            p.plan((1.5, 1.5), (10.5, 1.5), algorithm=name)
    p.update(freed=[(6, 6), (6, 7)])
    assert p.plan((1.5, 1.5), (10.5, 1.5), algorithm="improved").length == pytest.approx(before.length)


def test_the_planner_service_honours_goal_and_request_algorithms() -> None:
    plans: list[Path] = []
    statuses: list[NavStatus] = []
    core = PlannerCore(plans.append, statuses.append, algorithm="improved", robot_radius=0.0)
    core.on_map(OccupancyGrid.from_grid(_two_rooms(), stamp_ns=1))
    core.on_odom(Odometry(stamp_ns=1, robot_id="r1", x=1.5, y=1.5, theta=0.0, v=0.0, w=0.0))
    core.on_goal(Goal(stamp_ns=2, robot_id="r1", x=10.5, y=1.5, algorithm="theta"))
    assert plans[-1].algorithm == "theta"
    core.on_goal(Goal(stamp_ns=3, robot_id="r1", x=10.5, y=1.5))
    assert plans[-1].algorithm == "improved"  # "" = the service's own
    n = len(plans)
    core.on_goal(Goal(stamp_ns=4, robot_id="r1", x=10.5, y=1.5, algorithm="dijkstra"))
    assert len(plans) == n and (statuses[-1].state, statuses[-1].reason) == ("failed", "bad_request")
    ok = core.on_request(PlanRequest(robot_id="r1", start=(1.5, 1.5), goal=(10.5, 1.5), algorithm="astar"))
    assert ok.ok and ok.path is not None and ok.path.algorithm == "astar"
    bad = core.on_request(PlanRequest(robot_id="r1", start=(1.5, 1.5), goal=(10.5, 1.5), algorithm="x"))
    assert not bad.ok and bad.code == "bad_request" and "unknown algorithm 'x'" in bad.reason


def test_the_kernels_number_the_heuristics_in_the_registry_order() -> None:
    from services.global_planner import _kernels, astar

    assert tuple(_kernels.HEURISTICS) == tuple(astar.HEURISTICS) == registry.HEURISTICS
    assert list(_kernels.HEURISTICS.values()) == [0, 1, 2]  # 0: Manhattan (eq. 3) in the kernels
