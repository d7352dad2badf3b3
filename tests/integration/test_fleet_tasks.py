"""``agv-nav fleet``: a task stream through real processes on loopback, the same as in process."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
DURATION = 150.0  # [s] simulated: two AGVs on paper25 finish a few tasks in it


def _env() -> dict[str, str]:
    env = dict(os.environ, NO_COLOR="1", PYTHONUNBUFFERED="1")
    env.pop("ZENOH_CONFIG", None)
    return env


def _left_running(endpoint: str) -> list[str]:
    """Processes (``pid args``) whose command line names this run's router endpoint."""
    ps = subprocess.run(["ps", "-eww", "-o", "pid=,args="], capture_output=True, text=True).stdout
    return [line.strip() for line in ps.splitlines() if endpoint in line and "ps -eww" not in line]


def _kill_left(endpoint: str) -> None:
    """A failed test must not leave the fleet's services behind (they run in their own groups)."""
    for line in _left_running(endpoint):
        try:
            os.kill(int(line.split()[0]), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass


def _endpoint(stderr: str) -> str:
    m = re.search(r"router up on (\S+)", stderr)
    assert m, stderr[-3000:]
    return m.group(1)


def test_a_fleet_finishes_tasks_as_in_process_and_leaves_nothing_running(tmp_path: Path) -> None:
    res = subprocess.run(
        [sys.executable, "-m", "services.cli", "fleet", "--map", "paper25", "--robots", "2",
         "--duration", f"{DURATION:g}", "--seed", "0", "--no-traffic", "--dwa-processes", "2",
         "--json", "--logs", str(tmp_path / "logs")],
        cwd=ROOT, capture_output=True, text=True, timeout=600, env=_env(), start_new_session=True,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    rep = json.loads(res.stdout.strip().splitlines()[-1])
    assert rep["sim_time_s"] == pytest.approx(DURATION)
    assert rep["tasks"] >= 2, rep
    assert rep["collisions"] == 0
    assert sorted(rep["processes"]) == ["dwa-1", "dwa-2", "planner", "sim"]
    assert not _left_running(_endpoint(res.stderr))

    # the run is a function of (map, robots, seed): the in-process stack gives the same counts
    from services.global_planner import load_map
    from services.runner import InProcessStack
    from sim.core import RobotSpec
    from sim.tasks import TaskStream, stations_from_map

    grid = load_map("paper25")
    st = stations_from_map(grid, 0.3)
    ids = ["agv1", "agv2"]
    stack = InProcessStack(
        grid, [RobotSpec(r, *st.parking[k], 0.0) for k, r in enumerate(ids)],
        tasks=TaskStream(st, ids, seed=0), duration=DURATION, max_time=300.0,
    )  # fmt: skip
    stack.drive()
    mine = stack.sim.fleet_report()["per_robot"]
    keys = ("tasks", "failed", "goals_reached", "collisions", "driven_m")
    assert {r: {k: p[k] for k in keys} for r, p in rep["per_robot"].items()} == {
        r: {k: p[k] for k in keys} for r, p in mine.items()
    }


def _children(pid: int) -> dict[int, str]:
    """The processes ``pid`` started, ``pid -> args``: the router among them, whose command line
    (``--listen tcp/127.0.0.1:0``) does not name the endpoint it got."""
    cmd = ["ps", "-ww", "-o", "pid=,args=", "--ppid", str(pid)]  # -ww: COLUMNS would cut the args
    ps = subprocess.run(cmd, capture_output=True, text=True).stdout
    return {int(f[0]): f[1] for f in (line.split(None, 1) for line in ps.splitlines()) if len(f) == 2}


def _still_running(procs: dict[int, str]) -> list[str]:
    """Those of ``procs`` that still run: the same pid with the same command line (not a zombie)."""
    alive = []
    for pid, args in procs.items():
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if cmd.strip() == args.strip():
            alive.append(f"{pid} {args.strip()}")
    return alive


def _popen(args: list[str], sigint: signal.Handlers, **kw: Any) -> subprocess.Popen[str]:
    """``Popen`` with the child's SIGINT disposition ``sigint`` (inherited through exec: a
    background job of a non-interactive shell, such as a script or a CI run, starts with
    SIGINT ignored)."""
    previous = signal.signal(signal.SIGINT, sigint)
    try:
        return subprocess.Popen(args, **kw)
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("sigint", [signal.SIG_DFL, signal.SIG_IGN], ids=["sigint-default", "sigint-ignored"])
def test_ctrl_c_stops_the_fleet_and_every_process_it_started(tmp_path: Path, sigint: signal.Handlers) -> None:
    p = _popen(
        [sys.executable, "-m", "services.cli", "fleet", "--map", "paper25", "--robots", "2",
         "--duration", "3600", "--no-traffic", "--dwa-processes", "1", "--logs", str(tmp_path / "logs")],
        sigint, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=_env(),
        start_new_session=True,
    )  # fmt: skip
    endpoint = ""
    started: dict[int, str] = {}
    try:
        lines: list[str] = []
        assert p.stderr is not None
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            line = p.stderr.readline()
            if not line:
                break
            lines.append(line)
            if "robots ready" in line:
                break
        err = "".join(lines)
        assert "robots ready" in err, err[-3000:]
        endpoint = _endpoint(err)
        assert _left_running(endpoint)  # the services run
        started = _children(p.pid)
        assert len(started) == 4, started  # router, planner, DWA, simulator
        # keep reading its stderr: a full pipe must not hold up its shutdown
        threading.Thread(target=p.stderr.read, daemon=True).start()
        p.send_signal(signal.SIGINT)  # Ctrl-C, to the fleet process alone
        p.wait(180)  # each service is given a grace period: on a loaded machine that adds up
        assert p.returncode == 130
        assert not _left_running(endpoint)
        assert not _still_running(started)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(10)
        if endpoint:
            _kill_left(endpoint)
        for line in _still_running(started):  # the router too
            with contextlib.suppress(ProcessLookupError):
                os.kill(int(line.split()[0]), signal.SIGKILL)
        if p.stderr is not None:
            p.stderr.close()
