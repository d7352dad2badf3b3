"""``agv-nav fleet`` and ``agv-nav sim --tasks/--robots``: the command lines they build, checks, report."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from services import cli, fleet
from services.scenario import WorldError
from services.sim_service import parked_robots


def parse(*argv: str) -> argparse.Namespace:
    return cli.build_parser(list(argv)).parse_args(list(argv))


def test_fleet_defaults_are_the_issues_warehouse_hour_of_ten_robots() -> None:
    a = parse("fleet")
    assert (a.map, a.robots, a.duration, a.tasks, a.dwa_processes) == (
        "warehouse-10-20-10-2-1",
        10,
        3600.0,
        "auto",
        None,
    )
    assert a.listen == "tcp/127.0.0.1:0" and a.connect is None and not a.no_traffic


def test_one_dwa_process_per_core_serves_the_robots_by_default(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(fleet.os, "cpu_count", lambda: 1)
    cmds = fleet.fleet_commands(parse("fleet", "--robots", "3", "--seed", "4"), tmp_path / "r.json", False)
    assert cmds["dwa"] == ["dwa", "--robot", "agv1", "--robot", "agv2", "--robot", "agv3"]
    assert "traffic" not in cmds
    sim = cmds["sim"]
    want = [("--robots", "3"), ("--tasks", "auto"), ("--duration", "3600.0"), ("--seed", "4"),
            ("--report", str(tmp_path / "r.json")), ("--map", "warehouse-10-20-10-2-1")]  # fmt: skip
    for opt, val in want:
        assert sim[sim.index(opt) + 1] == val
    assert "--moving-world" not in cmds["dwa"]


def test_dwa_processes_split_the_robots_and_traffic_is_started_when_there(tmp_path: Path) -> None:
    cmds = fleet.fleet_commands(parse("fleet", "--robots", "5", "--dwa-processes", "2"), tmp_path / "r", True)
    assert cmds["dwa-1"] == ["dwa", "--robot", "agv1", "--robot", "agv3", "--robot", "agv5"]
    assert cmds["dwa-2"] == ["dwa", "--robot", "agv2", "--robot", "agv4"]
    assert cmds["traffic"] == ["traffic"]
    assert fleet.split_robots(["a", "b", "c"], 3) == [["a"], ["b"], ["c"]]


def test_the_default_dwa_processes_are_one_per_core_and_at_most_one_per_robot(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(fleet.os, "cpu_count", lambda: 2)
    cmds = fleet.fleet_commands(parse("fleet", "--robots", "5"), tmp_path / "r", True)
    assert cmds["dwa-1"] == ["dwa", "--robot", "agv1", "--robot", "agv3", "--robot", "agv5"]
    assert cmds["dwa-2"] == ["dwa", "--robot", "agv2", "--robot", "agv4"]
    monkeypatch.setattr(fleet.os, "cpu_count", lambda: 8)
    assert fleet.default_dwa_processes(3) == 3
    monkeypatch.setattr(fleet.os, "cpu_count", lambda: None)
    assert fleet.default_dwa_processes(10) == 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (("--robots", "0"), "--robots must be at least 1, got 0"),
        (
            ("--robots", "2", "--dwa-processes", "3"),
            r"--dwa-processes must be between 1 and the number of robots \(2\)",
        ),
        (("--duration", "0"), "--duration must be positive, got 0"),
        (("--tasks", "no-such-stations.json"), "--tasks no-such-stations.json: no such file"),
    ],
)
def test_bad_fleet_options_exit_2_before_starting_anything(argv, message, capsys) -> None:
    assert fleet.main(parse("fleet", *argv)) == 2
    assert re.search(message, capsys.readouterr().err)


def test_the_fleet_starts_the_traffic_layer_unless_told_not_to(tmp_path) -> None:
    with_traffic = fleet.fleet_commands(parse("fleet", "--robots", "3"), tmp_path / "r.json", True)
    assert with_traffic["traffic"] == ["traffic"]
    assert "traffic" in cli.COMMANDS  # a real sub-command
    without = fleet.fleet_commands(parse("fleet", "--robots", "3"), tmp_path / "r.json", False)
    assert "traffic" not in without


def test_the_report_table_has_a_row_per_robot_and_the_totals() -> None:
    per = {
        "agv1": {"tasks": 3, "failed": 1, "throughput_per_h": 90.0, "mean_task_s": 40.0, "collisions": 0,
                 "driven_m": 120.4},
        "agv2": {"tasks": 1, "failed": 0, "throughput_per_h": 30.0, "mean_task_s": None, "collisions": 2,
                 "driven_m": 60.0},
    }  # fmt: skip
    rep = {"map": "paper25", "robots": 2, "sim_time_s": 120.0, "seed": 5, "tasks": 4, "failed": 1,
           "throughput_per_h": 120.0, "mean_task_s": 35.0, "collisions": 2, "per_robot": per,
           "realtime_factor": 8.25, "wall_s": 14.5}  # fmt: skip
    text = fleet.format_report(rep)
    lines = text.splitlines()
    assert lines[0] == "fleet: paper25, 2 robots, 120 s simulated, seed 5"
    assert lines[2].split() == ["agv1", "3", "1", "90.0", "40.0", "0", "120"]
    assert lines[3].split() == ["agv2", "1", "0", "30.0", "-", "2", "60"]
    assert lines[4].split() == ["total", "4", "1", "120.0", "35.0", "2", "180"]
    assert lines[5] == "real-time factor: 8.2x (14 s wall)"


# -- agv-nav sim --robots / --tasks ----------------------------------------------------------------
def test_sim_robots_are_placed_on_distinct_parking_cells() -> None:
    a = parse("sim", "--map", "warehouse", "--robots", "10", "--tasks", "auto")
    robots = parked_robots(a, 10)
    assert [r[0] for r in robots] == [f"agv{k}" for k in range(1, 11)]
    assert len({(x, y) for _, x, y, _ in robots}) == 10
    from services.global_planner import load_map
    from sim.tasks import stations_from_map

    assert [(x, y) for _, x, y, _ in robots] == stations_from_map(load_map("warehouse"), 0.3).parking[:10]


def test_sim_robots_want_enough_parking_and_not_both_forms() -> None:
    with pytest.raises(WorldError, match="50 robots, but the stations have only 10 parking cells"):
        parked_robots(parse("sim", "--robots", "50"), 50)
    from services.sim_service import main

    with pytest.raises(SystemExit, match="give either --robot or --robots, not both"):
        main(parse("sim", "--robots", "2", "--robot", "agv1:1.5,1.5"))


def test_sim_duration_needs_tasks() -> None:
    from sim.node import _task_stream

    a = parse("sim", "--duration", "60")
    with pytest.raises(SystemExit, match="--duration needs --tasks"):
        _task_stream(a, None, ["agv1"], 0.3)
    assert _task_stream(parse("sim"), None, ["agv1"], 0.3) is None


def test_bench_fleet_runs_the_swap_sets_from_the_seed_it_is_given(tmp_path: Path) -> None:
    import json

    from services.bench import fleet as bench

    args = parse("bench", "fleet", "--swap-robots", "2", "--swap-seeds", "1", "--swap-seed-start", "3",
                 "--warehouse-robots", "", "--out", str(tmp_path))  # fmt: skip
    assert bench.main(args) == 0
    recs = [json.loads(line) for line in (tmp_path / "bench-fleet.jsonl").read_text().splitlines()]
    assert [(r["suite"], r["robots"], r["seed"]) for r in recs] == [("swap", 2, 3)]
    assert recs[0]["reached"] == recs[0]["missions"] == 2 and recs[0]["robot_collisions"] == 0
    assert "| 2 | 1 | 2/2 |" in (tmp_path / "bench-fleet.md").read_text()


def test_bench_fleet_refuses_a_negative_first_seed(capsys) -> None:
    from services.bench import fleet as bench

    assert bench.main(parse("bench", "fleet", "--swap-seed-start", "-1", "--warehouse-robots", "")) == 2
    assert "--swap-seed-start >= 0" in capsys.readouterr().err
