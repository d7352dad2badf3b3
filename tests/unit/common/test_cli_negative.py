"""Negative coordinates as users type them (``--start -1.2,-5.0``), for every command taking some.

argparse reads a token starting with ``-`` as an option unless it looks like a negative number;
``services.cli.ArgumentParser`` widens that to comma-separated numbers. Parse only, except one
``agv-nav plan`` end to end on a ROS map with a negative origin.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from services import cli
from services.core.grid import Grid
from services.demo import simulator_args
from services.global_planner.maps import save_ros_map

ROOT = Path(__file__).resolve().parents[3]


def parse(*argv: str) -> argparse.Namespace:
    return cli.build_parser(list(argv)).parse_args(list(argv))


def test_plan_takes_negative_start_and_goal():
    a = parse("plan", "--map", "warehouse.yaml", "--start", "-1.2,-5.0", "--goal", "-3,4.5")
    assert a.start == (-1.2, -5.0) and a.goal == (-3.0, 4.5)


def test_run_takes_negative_start_and_goal():
    a = parse("run", "--start", "-1.2,-5.0", "--goal", "-0.5,-2", "--seed", "3")
    assert a.start == (-1.2, -5.0) and a.goal == (-0.5, -2.0) and a.seed == 3


def test_demo_takes_negative_start_and_goal():
    a = parse("demo", "--start", "-1,-2", "--goal", "-3.5,-4.5e0", "--json")
    assert a.start == (-1.0, -2.0) and a.goal == (-3.5, -4.5) and a.json


def test_sim_takes_negative_robots_and_goal():
    a = parse("sim", "--robot", "agv1:-1,-2", "--robot", "agv2:-1.5,-2.5,-0.5", "--goal", "-3,-4")
    assert [(r.robot_id, r.x, r.y, r.theta) for r in a.robot] == [
        ("agv1", -1.0, -2.0, None),
        ("agv2", -1.5, -2.5, -0.5),
    ]
    assert a.goal == (-3.0, -4.0)


def test_goal_takes_negative_positionals_next_to_its_short_option():
    a = parse("goal", "-r", "agv2", "-1.2", "-5.0")
    assert (a.robot, a.x, a.y) == ("agv2", -1.2, -5.0)
    a = parse("goal", "-1.2", "-5", "--robot", "agv3")
    assert (a.robot, a.x, a.y) == ("agv3", -1.2, -5.0)


def test_the_demo_hands_negative_coordinates_on_to_the_simulator():
    demo = parse("demo", "--start", "-1,-2", "--goal", "-3.5,-4.5")
    a = parse(*simulator_args(demo, "agv1"))
    assert (a.robot[0].x, a.robot[0].y) == (-1.0, -2.0) and a.goal == (-3.5, -4.5)


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "--start", "-1.2,abc", "--goal", "1,1"],  # not numbers: still an option, an error
        ["plan", "--start", "-1.2,-5.0", "--gaol", "1,1"],  # a misspelt option is still caught
        ["run", "--start"],
    ],
)
def test_bad_input_is_still_a_usage_error(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        parse(*argv)
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_no_option_looks_like_a_negative_number():
    # argparse stops reading negative numbers as values in a parser with such an option
    parser = cli.build_parser()
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    todo = [parser, *(p for s in subs for p in s.choices.values())]
    seen = 0
    while todo:
        p = todo.pop()
        assert isinstance(p, cli.ArgumentParser)
        assert not p._has_negative_number_optionals, p.prog
        seen += 1
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                todo += a.choices.values()
    assert seen > len(cli.COMMANDS)  # every command and every bench


def test_the_matcher_takes_coordinates_and_nothing_else():
    for text in ("-1", "-1.5", "-.5", "-1.2,-5.0", "-1,2,0.5", "-2e-3,4", "-1.,+2"):
        assert cli.NEGATIVE_VALUE.match(text), text
    for text in ("-r", "--start", "-1.2,", "-1,,2", "-1.2,x", "-", "-e5", "-1 2"):
        assert not cli.NEGATIVE_VALUE.match(text), text


def test_plan_end_to_end_on_a_map_with_a_negative_origin(tmp_path):
    b = np.zeros((40, 60), bool)
    b[10:30, 28:32] = True  # a wall between start and goal
    yaml = save_ros_map(Grid(b, resolution=0.1, origin_x=-3.0, origin_y=-6.0), tmp_path / "warehouse.yaml")
    res = subprocess.run(
        [sys.executable, "-m", "services.cli", "plan", "--map", str(yaml),
         "--start", "-2.5,-4.0", "--goal", "2.5,-4.0", "--algorithm", "astar", "--json"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    d = json.loads(res.stdout)
    assert d["ok"] is True
    assert d["waypoints"][0] == [-2.5, -4.0] and d["waypoints"][-1] == [2.5, -4.0]
    assert d["length"] > 5.0 and d["turning_points"] >= 1  # around the wall, not through it
