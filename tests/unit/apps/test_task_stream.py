"""A task stream in process: the simulator feeds two AGVs pick and drop goals until the duration."""

from __future__ import annotations

import pytest

from services.global_planner import load_map
from services.runner import InProcessStack
from sim.core import RobotSpec
from sim.tasks import TaskStream, stations_from_map

IDS = ["agv1", "agv2"]


def _stack(duration: float, seed: int = 1) -> InProcessStack:
    grid = load_map("paper25")
    st = stations_from_map(grid, 0.3)
    robots = [RobotSpec(r, *st.parking[k], 0.0) for k, r in enumerate(IDS)]
    return InProcessStack(
        grid, robots, tasks=TaskStream(st, IDS, seed=seed), duration=duration, max_time=100.0
    )


@pytest.fixture(scope="module")
def run() -> InProcessStack:
    stack = _stack(120.0)
    stack.drive()
    return stack


def test_tasks_get_finished_and_the_run_ends_at_the_duration(run) -> None:
    core = run.sim
    assert core.over and not core.active()
    assert core.k * core.params.dt == pytest.approx(120.0)
    rep = core.fleet_report()
    assert rep["sim_time_s"] == pytest.approx(120.0)
    assert rep["tasks"] >= 2, rep
    assert rep["tasks"] == sum(p["tasks"] for p in rep["per_robot"].values())
    assert rep["throughput_per_h"] == pytest.approx(rep["tasks"] * 30.0)
    assert rep["collisions"] == 0
    assert 0 < rep["mean_task_s"] < 120.0
    # every robot's last mission was ended by the duration, none before it
    last = {r.robot_id: r for r in core.results}
    assert {r: m.metrics.status for r, m in last.items()} == {"agv1": "ended", "agv2": "ended"}
    assert [r.metrics.status for r in core.results].count("ended") == 2


def test_each_robot_drives_pick_drop_pick_with_unique_missions(run) -> None:
    core = run.sim
    ids = [r.summary.mission_id for r in core.results]
    assert len(ids) == len(set(ids))
    for robot in IDS:
        mine = [r for r in core.results if r.robot_id == robot]
        kinds = [r.summary.mission_id.rsplit("-", 1)[1] for r in mine]
        assert kinds[:4] == ["pick", "drop", "pick", "drop"][: len(kinds[:4])]
        assert all(r.metrics.status == "reached" for r in mine[:-1]), [r.metrics.status for r in mine]
        # the first goal at step 1, each next one at the step its predecessor ended
        starts = [int(r.summary.metrics["k_start"]) for r in mine]
        ends = [int(r.summary.metrics["k_end"]) for r in mine]
        assert starts[0] == 1 and starts[1:] == ends[:-1]  # step 0: all at rest, seen by all
        # the planner got each goal: every mission had a plan of its own
        assert all(r.metrics.path_length > 0 for r in mine[:-1])


def test_a_task_run_is_a_function_of_its_seed() -> None:
    def outline(stack: InProcessStack) -> list[tuple]:
        stack.drive()
        return [
            (
                r.robot_id,
                r.summary.mission_id,
                r.metrics.status,
                r.metrics.steps,
                round(r.metrics.driven_length, 9),
            )
            for r in stack.sim.results
        ]

    a, b = outline(_stack(40.0)), outline(_stack(40.0))
    assert a == b and len(a) >= 2
    assert outline(_stack(40.0, seed=2)) != a


def test_without_tasks_close_step_does_nothing() -> None:
    grid = load_map("paper25")
    stack = InProcessStack(grid, [RobotSpec("agv1", 1.5, 1.5, 0.0)])
    assert stack.sim.close_step() is False and not stack.sim.over
    assert stack.sim.fleet_report()["tasks"] == 0


def test_robots_parked_side_by_side_are_not_each_others_obstacles_at_the_start() -> None:
    # warehouse parking cells are 2 m apart: at step 0 no controller knew the others yet, sensed
    # its neighbour as an obstacle, and the neighbour's first plan failed (start_occupied)
    import numpy as np

    grid = load_map("warehouse")
    st = stations_from_map(grid, 0.3)
    ids = ["agv1", "agv2", "agv3", "agv4"]
    robots = [RobotSpec(r, *st.parking[k], 0.0) for k, r in enumerate(ids)]
    stack = InProcessStack(grid, robots, tasks=TaskStream(st, ids, seed=1), duration=2.0)
    stack.drive()
    assert [r.metrics.status for r in stack.sim.results] == ["ended"] * 4
    assert all(r.metrics.path_length > 0 for r in stack.sim.results)  # each got its plan
    assert np.array_equal(stack.planner.planner.grid.blocked, grid.blocked)


def test_a_clients_goal_replaces_the_current_task_and_the_stream_goes_on() -> None:
    stack = _stack(60.0)
    sent = []

    def client(core) -> None:
        if not sent and core.k >= 30:
            sent.append(core.k)
            stack.goal("agv1", (12.5, 9.5), "client")

    stack.drive(client)
    mine = [r.summary.mission_id for r in stack.sim.results if r.robot_id == "agv1"]
    assert mine[:2] == ["client", "agv1-t2-pick"], mine  # t1's pick was replaced: a new task
    assert stack.sim.fleet_report()["per_robot"]["agv1"]["failed"] == 1
