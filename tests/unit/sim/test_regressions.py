"""Recorded scenarios where the hybrid once failed: each must now reach its goal safely."""

from pathlib import Path

import pytest

from services.global_planner import load_map
from services.runner import run_mission
from sim.obstacles import load_scenario

DATA = Path(__file__).resolve().parents[2] / "data"


@pytest.mark.parametrize(
    "name, planner",
    [
        # improved A* + DWA timed out here, stuck in a recovery loop beside a one-cell passage
        ("scenario_paper25_seed3.json", "improved"),
    ],
)
def test_recorded_scenario_reaches_the_goal(name, planner):
    sc = load_scenario(DATA / name)
    grid = load_map(sc.map)
    m = run_mission(grid, sc.start, sc.goal, obstacles=sc.obstacles, planner=planner, seed=sc.seed)
    assert m.reached, (m.status, m.reason)
    assert m.collisions == 0 and m.min_clearance >= 0.0
