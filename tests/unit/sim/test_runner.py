import json

import numpy as np
import pytest

from services.cli import build_parser
from services.global_planner import load_map
from services.runner import main, run_mission
from sim import CellObstacle, Trace


@pytest.fixture(scope="module")
def paper25():
    return load_map("paper25")


def test_short_run_is_deterministic_and_fills_the_trace(paper25):
    obs = [CellObstacle(i=6, j=3)]
    runs = []
    for _ in range(2):
        tr = Trace()
        m = run_mission(paper25, obstacles=obs, planner="astar", max_time=3.0, seed=4, trace=tr)
        runs.append((m, tr))
    (m1, t1), (m2, t2) = runs
    assert m1.status == "timeout" and not m1.reached and m1.time_to_goal is None
    assert m1.steps == 30 and len(t1.t) == 31 and len(t1.cycle_ms) == 30
    assert t1.x == t2.x and t1.theta == t2.theta and m1.driven_length == m2.driven_length
    assert 0.0 < m1.driven_length < 3.0  # from rest at 0.2 m/s^2: at most 0.9 m in 3 s
    assert m1.min_clearance >= 0.0 and m1.collisions == 0
    assert m1.obstacles == 1 and m1.goal_reachable and m1.planner == "astar"
    assert len(t1.paths) >= 1 and np.allclose(t1.paths[0][0], (1.5, 1.5))


def test_unplannable_goal_fails_with_the_planners_code(paper25):
    m = run_mission(paper25, goal=(3.5, 3.5), planner="astar")  # a blocked cell of paper25
    assert not m.reached and m.status == "failed" and m.reason == "goal_occupied"


def test_cli_json_and_scenario_round_trip(tmp_path, capsys):
    f = tmp_path / "sc.json"
    args = build_parser().parse_args(
        [
            "run",
            "--planner",
            "astar",
            "--random-obstacles",
            "4",
            "--seed",
            "2",
            "--max-time",
            "1",
            "--save-scenario",
            str(f),
            "--json",
        ]
    )
    assert main(args) == 1  # not reached within 1 s
    first = json.loads(capsys.readouterr().out)
    assert first["obstacles"] == 4 and first["status"] == "timeout"
    assert len(json.loads(f.read_text())["obstacles"]) == 4
    args = build_parser().parse_args(
        ["run", "--planner", "astar", "--scenario", str(f), "--max-time", "1", "--json"]
    )
    main(args)
    again = json.loads(capsys.readouterr().out)
    assert again["driven_length"] == first["driven_length"] and again["obstacles"] == 4


def test_cli_reports_a_bad_scenario_file(tmp_path, capsys):
    f = tmp_path / "bad.json"
    f.write_text('{"obstacles": [{"kind": "cell", "i": 1}]}')
    assert main(build_parser().parse_args(["run", "--scenario", str(f)])) == 2
    assert "bad.json" in capsys.readouterr().err


def test_seeded_hybrid_run_on_paper25_reaches_the_goal_without_collision(paper25):
    from services.global_planner import GlobalPlanner
    from sim import goal_reachable, random_obstacles

    start, goal = (1.5, 1.5), (23.5, 23.5)
    route = GlobalPlanner(paper25, algorithm="improved", robot_radius=0.3).plan(start, goal).waypoints
    obs = random_obstacles(paper25, route, 8, seed=3, start_xy=start, goal_xy=goal)
    assert len(obs) == 8 and goal_reachable(paper25, obs, start, goal, 0.3)
    tr = Trace()
    m = run_mission(paper25, start, goal, obstacles=obs, planner="improved", seed=3, trace=tr)
    assert m.reached, (m.status, m.reason)
    assert m.collisions == 0 and m.min_clearance >= 0.0
    assert m.goal_error <= 0.5 and m.time_to_goal == pytest.approx(tr.t[-1])
    assert m.driven_length >= np.hypot(22.0, 22.0)


def test_cli_rejects_a_start_whose_footprint_touches_a_wall(capsys):
    # (2.75, 3.5) is in a free cell next to the block at x >= 3: the 0.3 m disc overlaps it
    assert main(build_parser().parse_args(["run", "--planner", "astar", "--start", "2.75,3.5"])) == 2
    assert "overlaps an obstacle" in capsys.readouterr().err


def test_walled_off_goal_ends_failed_with_no_path(paper25):
    # an L of unknown cells closes the 4 x 4 corner around the goal (23.5, 23.5)
    wall = [(21, 21), (21, 22), (21, 23), (21, 24), (22, 21), (23, 21), (24, 21)]
    m = run_mission(paper25, obstacles=[CellObstacle(i=i, j=j) for i, j in wall], planner="improved")
    assert m.goal_reachable is False
    assert (m.status, m.reason, m.reached) == ("failed", "no_path", False)
    assert m.collisions == 0 and m.replans >= 1


def test_cli_tolerance_is_validated_and_reaches_the_planner(monkeypatch):
    import services.global_planner as gp_pkg

    seen = []
    real = gp_pkg.GlobalPlanner

    class Spy(real):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            seen.append(self.tolerance)

    monkeypatch.setattr(gp_pkg, "GlobalPlanner", Spy)
    args = build_parser().parse_args(
        ["run", "--heuristic", "euclidean", "--tolerance", "0.05", "--max-time", "0.5", "--json"]
    )
    assert args.tolerance == 0.05
    main(args)
    assert seen and seen[-1] == 0.05  # the mission's planner got it
    for bad in ("-1", "nan", "x"):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["run", "--tolerance", bad])
