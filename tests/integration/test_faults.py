"""Issue 5 faults: a controller, planner or router lost mid-run, blocked corridors, unreachable goals.

The AGV must stay safe (no collision, stopped when nobody drives it) and the mission must
complete once the lost service is back. Distances and times are reported, not asserted
against the wall clock.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

# Two 2-cell corridors joined at both ends around an island; a walled-off pocket in the island.
#   rows 1-2: lower corridor, rows 6-7: upper corridor, cell (14, 4): the pocket.
W, H = 30, 9
START, GOAL, POCKET = (1.5, 1.5), (28.5, 1.5), (14.5, 4.5)


def _write_map(path: Path) -> Path:
    rows = []
    for j in range(H):
        row = []
        for i in range(W):
            wall = i in (0, W - 1) or j in (0, H - 1)
            island = 3 <= j <= 5 and 3 <= i <= W - 4 and (i, j) != (14, 4)
            row.append("@" if wall or island else ".")
        rows.append("".join(row))
    path.write_text(f"type octile\nheight {H}\nwidth {W}\nmap\n" + "\n".join(rows) + "\n")
    return path


def _scenario(tmp: Path, blocks: list[tuple[int, int]]) -> Path:
    m = _write_map(tmp / "corridors.map")
    sc = {
        "map": str(m),
        "start": list(START),
        "goal": list(GOAL),
        "seed": 0,
        "obstacles": [{"kind": "cell", "i": i, "j": j, "size": 2} for i, j in blocks],
    }
    p = tmp / "scenario.json"
    p.write_text(json.dumps(sc))
    return p


def _wait(pred, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def _stopped(stack, robot: str = "agv1"):
    o = stack.odoms.get(robot)
    return o if o is not None and abs(o.v) < 1e-9 and abs(o.w) < 1e-9 else None


def _verify(path: Path) -> int:
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    return subprocess.run([exe, "rrd", "verify", str(path)], capture_output=True, timeout=120).returncode


def test_watchdog_stops_the_agv_when_the_dwa_dies_and_a_new_dwa_finishes(stack, tmp_path: Path) -> None:
    rrd = tmp_path / "watchdog.rrd"
    stack.start("planner", "planner")
    dwa = stack.start("dwa", "dwa")
    sim = stack.start("sim", "sim", "--record", str(rrd))
    stack.wait_ready("planner", "dwa.agv1", "simulator")
    mission = stack.goal(23.5, 23.5)
    moving = _wait(lambda: (o := stack.odoms.get("agv1")) is not None and o.v > 0.9 and o, 60, "v > 0.9 m/s")
    dwa.kill9()  # a crash: no goodbye
    at_kill = stack.odoms["agv1"]
    stopped = _wait(lambda: _stopped(stack), 30, "the AGV to stop")
    dist = math.hypot(stopped.x - at_kill.x, stopped.y - at_kill.y)
    # at speed for the watchdog's 0.5 s plus two steps of 0.1 s (the command the DWA sent before
    # it died is applied a step after the odometry it answered, and the latest odometry the test
    # holds can be a step old), then braking at most v^2 / 2a
    bound = at_kill.v * (0.5 + 2 * 0.1) + at_kill.v**2 / (2 * 0.2)
    print(
        f"\nstopping distance after the DWA was killed at v={at_kill.v:.2f} m/s: {dist:.2f} m "
        f"(braking bound v^2/2a = {at_kill.v**2 / 0.4:.2f} m, + 0.7 s at speed = {bound:.2f} m)"
    )
    assert dist <= bound + 0.05
    assert not stopped.collided
    assert moving.v > 0.9
    time.sleep(0.5)
    assert _stopped(stack) is not None  # still standing: nobody drives it
    stack.start("dwa2", "dwa")  # picks up the latched plan and the odometry
    s = stack.summary(mission)
    assert s.reached and s.collisions == 0
    assert sim.stop(grace=20.0) == 0  # SIGTERM: the recording is complete although a service crashed
    assert _verify(rrd) == 0


def test_planner_lost_mid_run_the_replan_waits_for_its_return(stack, tmp_path: Path) -> None:
    sc = _scenario(tmp_path, [(22, 1)])  # far down the lower corridor: met after the kill
    planner = stack.start("planner", "planner")
    stack.start("dwa", "dwa")
    # the DWA holds its commands for a replan only --plan-wait (0.5 s); with no planner there,
    # simulated time then runs on at about 50x the wall clock, and the default 300 s limit is
    # 6 s of wall time: less than a planner restart on a loaded machine
    stack.start("sim", "sim", "--scenario", str(sc), "--max-time", "3000")
    stack.wait_ready("planner", "dwa.agv1", "simulator")
    mission = stack.goal(*GOAL)
    stack.wait_status(lambda st: st.mission_id == mission and st.state == "following", 30)
    planner.kill9()
    _wait(lambda: not stack.health.is_alive("planner"), 10, "the planner's token to go")
    # the DWA keeps following the path it has, then meets the block and asks for a replan
    stack.wait_status(lambda st: st.source == "dwa" and st.state == "recovering", 60)
    assert not stack.summaries
    time.sleep(1.0)
    stack.start("planner2", "planner")  # the replan request goes out again when it is back
    s = stack.summary(mission)
    assert s.reached, (s.reason, s.events)
    assert s.collisions == 0 and s.metrics["replans"] >= 1
    o = stack.odoms["agv1"]
    assert math.hypot(o.x - GOAL[0], o.y - GOAL[1]) < 0.6


def test_router_restart_every_service_reconnects(stack, router_proc, launcher) -> None:
    proc, endpoint = router_proc
    stack.start("planner", "planner")
    stack.start("dwa", "dwa")
    stack.start("sim", "sim", "--random-obstacles", "3", "--seed", "2")
    stack.wait_ready("planner", "dwa.agv1", "simulator")
    mission = stack.goal(23.5, 23.5)
    stack.wait_status(lambda st: st.mission_id == mission and st.state == "following", 30)
    proc.kill9()
    time.sleep(1.0)
    launcher.start("router2", "router", "--listen", endpoint)  # same port: everyone reconnects by itself
    stack.wait_ready("planner", "dwa.agv1", "simulator", timeout=30)
    s = stack.summary(mission)
    assert s.reached, (s.reason, s.events)
    assert s.collisions == 0


def test_blocked_corridor_takes_the_other_way(stack, tmp_path: Path) -> None:
    sc = _scenario(tmp_path, [(14, 1)])
    stack.start("planner", "planner")
    stack.start("dwa", "dwa")
    stack.start("sim", "sim", "--scenario", str(sc))
    stack.wait_ready("planner", "dwa.agv1", "simulator")
    mission = stack.goal(*GOAL)
    s = stack.summary(mission)
    assert s.reached, (s.reason, s.events)
    assert s.collisions == 0 and s.metrics["replans"] >= 1
    assert s.metrics["driven_length"] > 35.0  # the upper corridor: longer than the 27 m straight


def test_no_way_left_fails_no_path_and_the_agv_stops(stack, tmp_path: Path) -> None:
    sc = _scenario(tmp_path, [(14, 1), (14, 6)])
    stack.start("planner", "planner")
    stack.start("dwa", "dwa")
    stack.start("sim", "sim", "--scenario", str(sc))
    stack.wait_ready("planner", "dwa.agv1", "simulator")
    mission = stack.goal(*GOAL)
    s = stack.summary(mission)
    assert not s.reached and s.collisions == 0
    assert s.reason.startswith("failed") and "no_path" in s.reason
    _wait(lambda: _stopped(stack), 30, "the AGV to stop")


def test_unreachable_goal_fails_no_path_at_once(stack, tmp_path: Path) -> None:
    sc = _scenario(tmp_path, [])
    stack.start("planner", "planner")
    stack.start("dwa", "dwa")
    stack.start("sim", "sim", "--scenario", str(sc))
    stack.wait_ready("planner", "dwa.agv1", "simulator")
    stack.watch()
    t0 = time.monotonic()
    mission = stack.goal(*POCKET)
    st = stack.wait_status(lambda st: st.mission_id == mission and st.state == "failed", 30)
    print(f"\nunreachable goal: status failed/{st.reason} {time.monotonic() - t0:.3f} s after the goal")
    assert st.reason == "no_path" and st.source == "planner"
    s = stack.summary(mission)
    assert not s.reached and "no_path" in s.reason
    assert s.metrics.get("driven_length", 0.0) < 0.01
