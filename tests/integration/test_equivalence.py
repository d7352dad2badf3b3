"""One system: the lockstep Zenoh stack and the in-process runner give the same mission.

Each scenario runs once through ``agv-nav demo`` (router, planner, DWA and simulator as four
processes over Zenoh) and once through ``services.runner.run_mission`` (the same cores over
the in-memory bus); the pose traces must agree at every step within 1e-9 m and the metrics
that do not measure the wall clock must be equal. The replan-livelock scenario of issue #10
then runs ten times through the stack: ten identical traces.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from services.global_planner import load_map
from services.runner import run_mission
from sim.metrics import Trace, load_trace
from sim.obstacles import Scenario, load_scenario, save_scenario

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
LIVELOCK = DATA / "scenario_paper25_livelock.json"
POSE = ("x", "y", "theta", "v", "w")
# metrics that are a function of the trace and the plans (not of the wall clock)
SAME = ("reached", "status", "reason", "collisions", "time_to_goal", "sim_time", "steps", "replans",
        "turning_points", "path_length", "goal_reachable", "obstacles")  # fmt: skip
CLOSE = ("driven_length", "goal_error", "var_heading", "var_v", "var_w", "min_clearance")


def _stack(scenario: Path, out: Path) -> dict:
    res = subprocess.run(
        [sys.executable, "-m", "services.cli", "demo", "--scenario", str(scenario), "--trace", str(out),
         "--json", "--logs", str(out.with_suffix(".logs"))],
        cwd=ROOT, capture_output=True, text=True, timeout=600, start_new_session=True,
    )  # fmt: skip
    assert out.exists(), f"no trace (rc {res.returncode}):\n{res.stderr[-3000:]}"
    return load_trace(out)


def _in_process(scenario: Path) -> tuple[object, Trace]:
    sc = load_scenario(scenario)
    tr = Trace()
    m = run_mission(
        load_map(sc.map), tuple(sc.start), tuple(sc.goal), obstacles=sc.obstacles, seed=sc.seed or 0,
        theta0=sc.theta, max_time=300.0, trace=tr,
    )  # fmt: skip
    return m, tr


def _assert_same_trace(a: dict, b: dict) -> None:
    """Two trace dicts (``t``, ``x``, ... lists) agree at every step within 1e-9."""
    assert len(a["x"]) == len(b["x"]), (len(a["x"]), len(b["x"]))
    for name in POSE:
        worst = max((abs(p - q) for p, q in zip(a[name], b[name], strict=True)), default=0.0)
        assert worst <= 1e-9, f"{name} differs by {worst:g}"


def _scenarios(tmp_path: Path) -> list[Path]:
    free = tmp_path / "obstacle_free.json"
    save_scenario(free, Scenario(map="paper25", start=(1.5, 1.5), goal=(23.5, 23.5), seed=0))
    return [LIVELOCK, DATA / "scenario_paper25_seed3.json", free]


@pytest.mark.parametrize("which", [0, 1, 2], ids=["livelock", "seed3", "obstacle-free"])
def test_stack_and_in_process_give_the_same_trace_and_metrics(tmp_path: Path, which: int) -> None:
    scenario = _scenarios(tmp_path)[which]
    stack = _stack(scenario, tmp_path / "stack.json")
    m, tr = _in_process(scenario)
    assert m.reached and stack["metrics"]["reached"], (m.status, m.reason, stack["metrics"]["status"])
    _assert_same_trace(stack["trace"], {k: getattr(tr, k) for k in POSE})
    for name in SAME:
        assert stack["metrics"][name] == getattr(m, name), name
    for name in CLOSE:
        assert math.isclose(stack["metrics"][name], getattr(m, name), rel_tol=0, abs_tol=1e-9), name
    assert len(stack["paths"]) == len(tr.paths) == m.replans + 1


def _why_different(a: dict, b: dict, logs: list[Path]) -> str:
    """Where two stack runs part (a short message instead of two full traces), with what the
    nodes logged when a wall-clock limit decided (a run is only reproducible without one)."""
    from services.bench.stack import wall_clock_warnings

    ta, tb = a["trace"], b["trace"]
    n = min(len(ta["x"]), len(tb["x"]))
    k = next((i for i in range(n) if any(ta[f][i] != tb[f][i] for f in POSE)), n)
    keys = ("status", "reason", "steps", "replans", "time_to_goal")
    lines = [
        f"steps {len(ta['x'])} and {len(tb['x'])}; first different sample {k}"
        + (f" (t {ta['t'][k]:.1f} s)" if k < n else ""),
        f"run 0: {dict((m, a['metrics'].get(m)) for m in keys)}",
        f"run k: {dict((m, b['metrics'].get(m)) for m in keys)}",
    ]
    warned = [f"{d.name}: {w}" for d in logs for w in wall_clock_warnings(d)]
    lines += warned or ["no wall-clock limit logged"]
    return "\n".join(lines)


def test_ten_stack_runs_of_the_livelock_scenario_are_identical(tmp_path: Path) -> None:
    first = _stack(LIVELOCK, tmp_path / "run0.json")
    assert first["metrics"]["reached"], first["metrics"]["status"]
    for k in range(1, 10):
        again = _stack(LIVELOCK, tmp_path / f"run{k}.json")
        logs = [tmp_path / "run0.logs", tmp_path / f"run{k}.logs"]
        same = again["trace"] == first["trace"]  # a bool: two full traces would bury the message
        assert same, f"run {k} differs from run 0: " + _why_different(first, again, logs)
        assert again["paths"] == first["paths"], f"run {k} planned differently"
        assert json.dumps({n: again["metrics"][n] for n in SAME}) == json.dumps(
            {n: first["metrics"][n] for n in SAME}
        )
