import math

import pytest

from services.bench.paper import PAPER_TABLE4, _range, report, summarise


def rec(env, planner, seed, reached=True, reachable=True, t=40.0, length=34.0, **kw):
    r = {
        "env": env,
        "planner": planner,
        "seed": seed,
        "reached": reached,
        "status": "reached" if reached else "failed",
        "reason": "" if reached else "no_path",
        "collisions": 0,
        "goal_reachable": reachable,
        "time_to_goal": t if reached else None,
        "driven_length": length,
        "min_clearance": 0.2,
        "turning_points": 4,
        "var_v": 0.01,
        "planning_time_ms": 1.0,
    }
    r.update(kw)
    return r


def test_summary_separates_unreachable_seeds_and_averages_reached_runs():
    records = [rec("obstacle-free", p, None) for p in ("astar", "theta", "improved")]
    records += [
        rec("random obstacles", "improved", 0, t=40.0),
        rec("random obstacles", "improved", 1, t=44.0, min_clearance=0.05),
        rec("random obstacles", "improved", 2, reached=False, reachable=False),
        rec("random obstacles", "improved", 3, reached=False, status="timeout"),
        rec("random obstacles", "astar", 0, turning_points=10, var_v=0.02, length=35.0),
    ]
    s = summarise(records)
    imp = s[("random obstacles", "improved")]
    assert (imp["runs"], imp["solvable"], imp["unreachable"], imp["reached"]) == (4, 3, 1, 2)
    assert imp["time_to_goal"] == (42.0, 2.0, 2)
    assert imp["min_clearance_min"] == pytest.approx(0.05)
    assert imp["unreachable_outcomes"] == [(2, "failed", "no_path")]
    assert [f[0] for f in imp["failures"]] == [3]
    assert imp["turning_points"][2] == 3  # global-plan figures count every solvable run
    text = report(s, [], "agv-nav bench paper --seeds 4", 4, 5, 20, 38.7, [], 1.0)
    assert f"{PAPER_TABLE4['random obstacles']['improved'][0]:.2f}" in text
    assert "Unreachable seeds" in text and ": [2]." in text
    assert "-60.0%" in text  # improved 4 vs traditional 10 turning points
    assert math.isnan(s[("random obstacles", "theta")]["time_to_goal"][0])


def test_obstacle_range_argument():
    assert _range("5-20") == (5, 20) and _range("7") == (7, 7)
    with pytest.raises(ValueError, match="LO-HI"):
        _range("a-b")
    with pytest.raises(ValueError, match="LO <= HI"):
        _range("9-3")


def test_figures_are_written(tmp_path):
    import numpy as np

    from services.bench.figures import plot_fig11, plot_fig12
    from services.core.grid import Grid
    from sim import CellObstacle, DiscObstacle, State, Trace

    tr = Trace()
    for k in range(20):
        tr.add(0.1 * k, State(1.5 + 0.1 * k, 1.5, 0.05 * k, 0.5, 0.1), 1.0)
    tr.paths += [np.array([[1.5, 1.5], [3.5, 1.5]]), np.array([[2.0, 1.5], [3.5, 2.5]])]
    labels = {"astar": "A*", "improved": "improved"}
    grid = Grid(np.eye(5, dtype=bool))
    obs = [CellObstacle(i=3, j=0), DiscObstacle(x=1.0, y=4.0, r=0.3)]
    f11 = plot_fig11(
        tmp_path / "f11.png",
        grid,
        {"free": ([], {"astar": tr}), "rand": (obs, {"improved": tr})},
        labels,
        (1.5, 1.5),
        (3.5, 3.5),
    )
    f12 = plot_fig12(tmp_path / "f12.png", {"free": {"astar": tr}, "rand": {"improved": tr}}, labels)
    for f in (f11, f12):
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 10_000


def test_failed_seeds_are_saved_as_replayable_scenarios(tmp_path):
    from services.bench.paper import _save_failed_scenarios
    from sim import CellObstacle, load_scenario

    records = [rec("random obstacles", "astar", 3, reached=False), rec("random obstacles", "astar", 4)]
    scen = {3: [CellObstacle(i=5, j=5)], 4: [CellObstacle(i=6, j=6)]}
    _save_failed_scenarios(tmp_path / "sc", "paper25", records, scen)
    assert sorted(p.name for p in (tmp_path / "sc").iterdir()) == ["seed3.json"]
    sc = load_scenario(tmp_path / "sc" / "seed3.json")
    assert sc.obstacles == scen[3] and sc.seed == 3 and sc.map == "paper25" and sc.reachable
