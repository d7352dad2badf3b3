import json

import numpy as np
import pytest

from services import cli as top
from services.core.grid import Grid
from services.global_planner import cli, planner
from services.global_planner.astar import HEURISTICS
from services.global_planner.maps import save_ros_map


def run(capsys, *argv):
    code = top.main(["plan", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_choices_match_the_planner():
    assert cli.ALGORITHMS == planner.ALGORITHMS
    assert cli.KEYPOINTS == planner.KEYPOINT_MODES
    assert set(cli.HEURISTICS) == set(HEURISTICS)


def test_single_plan_json(capsys):
    code, out, _ = run(
        capsys,
        "--map",
        "paper25",
        "--start",
        "1.5,1.5",
        "--goal",
        "23.5,23.5",
        "--algorithm",
        "astar",
        "--heuristic",
        "octile",
        "--json",
    )
    assert code == 0
    d = json.loads(out)
    assert d["ok"] is True and d["algorithm"] == "astar"
    assert d["waypoints"][0] == [1.5, 1.5] and d["waypoints"][-1] == [23.5, 23.5]
    assert set(d) >= {"length", "turning_points", "expanded", "planning_time_ms"}
    assert d["turning_points"] == len(d["waypoints"]) - 2


def test_single_plan_human_readable(capsys):
    code, out, _ = run(
        capsys, "--map", "paper25", "--start", "1.5,1.5", "--goal", "3.5,1.5", "--algorithm", "astar"
    )
    assert code == 0
    assert "astar (heuristic manhattan): 2.000 m, 0 turning points" in out
    assert "1.500      1.500" in out


def test_scen_mode_prints_one_json_line_per_query(capsys):
    code, out, _ = run(
        capsys,
        "--map",
        "warehouse",
        "--scen",
        "warehouse",
        "--limit",
        "4",
        "--algorithm",
        "astar",
        "--heuristic",
        "octile",
        "--json",
    )
    assert code == 0
    rows = [json.loads(line) for line in out.splitlines()]
    assert [r["query"] for r in rows] == [0, 1, 2, 3]
    for r in rows:
        assert r["ok"] and r["length"] == pytest.approx(r["optimal"], rel=1e-6)


def test_planning_failure_exits_1(capsys):
    code, out, err = run(
        capsys, "--map", "paper25", "--start", "1.5,1.5", "--goal", "26,1", "--algorithm", "astar"
    )
    assert code == 1 and out == "" and "out_of_bounds" in err
    code, out, _ = run(
        capsys, "--map", "paper25", "--start", "1.5,1.5", "--goal", "26,1", "--algorithm", "astar", "--json"
    )
    d = json.loads(out)
    assert (
        code == 1 and d["ok"] is False and d["error"] == "out_of_bounds" and "outside the map" in d["message"]
    )


def test_bad_arguments_and_files_exit_2(capsys, tmp_path):
    code, _, err = run(capsys, "--map", "paper25", "--start", "1.5,1.5", "--algorithm", "astar")
    assert code == 2 and "give --start and --goal, or --scen" in err
    code, _, err = run(capsys, "--map", str(tmp_path / "none.map"), "--start", "1,1", "--goal", "2,2")
    assert code == 2 and "none.map" in err
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 2\nwidth 2\nmap\n..\n")
    code, out, _ = run(capsys, "--map", str(bad), "--start", "1,1", "--goal", "2,2", "--json")
    assert code == 2 and json.loads(out)["error"] == "bad_request" and "bad.map" in out
    code, _, err = run(
        capsys,
        "--map",
        "paper25",
        "--start",
        "1,1",
        "--goal",
        "2,2",
        "--algorithm",
        "astar",
        "--radius",
        "-1",
    )
    assert code == 2 and "robot_radius" in err
    with pytest.raises(SystemExit) as exc:
        top.main(["plan", "--map", "paper25", "--start", "1.5", "--goal", "2,2"])
    assert exc.value.code == 2
    assert "expected X,Y" in capsys.readouterr().err


def test_ros_map_with_radius(capsys, tmp_path):
    b = np.zeros((20, 30), bool)
    b[5:15, 14:16] = True
    yaml = save_ros_map(Grid(b, resolution=0.1, origin_x=-1.5, origin_y=0.5), tmp_path / "floor.yaml")
    code, out, _ = run(
        capsys,
        "--map",
        str(yaml),
        "--start=-1.2,1.5",
        "--goal",
        "1.2,1.5",
        "--algorithm",
        "astar",
        "--radius",
        "0.2",
        "--json",
    )
    d = json.loads(out)
    assert code == 0 and d["ok"] and d["length"] > 2.4 and d["turning_points"] >= 2
    code, out, _ = run(
        capsys,
        "--map",
        str(yaml),
        "--start=-1.2,1.5",
        "--goal",
        "0.0,1.0",
        "--algorithm",
        "astar",
        "--radius",
        "0.2",
        "--json",
    )
    assert code == 1 and json.loads(out)["error"] == "goal_occupied"


def test_default_algorithm_is_the_improved_planner(capsys):
    pytest.importorskip("services.global_planner.improved")
    code, out, _ = run(capsys, "--map", "paper25", "--start", "1.5,1.5", "--goal", "23.5,23.5", "--json")
    d = json.loads(out)
    assert code == 0 and d["algorithm"] == "improved"
    assert d["turning_points"] == len(d["waypoints"]) - 2 and d["length"] < 38.72  # below the octile optimum
    code, out, _ = run(
        capsys,
        "--map",
        "warehouse",
        "--scen",
        "warehouse",
        "--limit",
        "3",
        "--keypoints",
        "corners",
        "--json",
    )
    rows = [json.loads(line) for line in out.splitlines()]
    assert code == 0 and all(r["ok"] and r["length"] <= r["optimal"] + 1e-9 for r in rows)


def test_tolerance_option(capsys):
    common = ("--map", "paper25", "--start", "1.5,1.5", "--goal", "23.5,23.5", "--keypoints", "corners")
    code, out, _ = run(capsys, *common, "--tolerance", "0", "--json")
    exact = json.loads(out)
    assert code == 0 and exact["length"] == pytest.approx(33.663, abs=1e-3)
    code, out, _ = run(capsys, *common, "--tolerance", "0.05", "--json")
    loose = json.loads(out)
    assert code == 0 and exact["length"] - 1e-9 <= loose["length"] <= 1.05 * exact["length"]
    code, out, _ = run(capsys, *common, "--tolerance", "-0.5", "--json")
    assert code == 2 and json.loads(out)["error"] == "bad_request" and "tolerance" in out
    code, out, _ = run(capsys, *common, "--algorithm", "astar", "--tolerance", "0.1", "--json")
    assert code == 2 and "improved planner only" in out
