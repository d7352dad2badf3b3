"""``agv-nav demo``, the README's main command: one mission end to end, exit 0, a summary."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]


def test_demo_reaches_the_goal_and_leaves_nothing_running(tmp_path: Path) -> None:
    rrd = tmp_path / "demo.rrd"
    res = subprocess.run(
        [sys.executable, "-m", "services.cli", "demo", "--random-obstacles", "4", "--seed", "1",
         "--record", str(rrd), "--json", "--logs", str(tmp_path / "logs")],
        cwd=ROOT, capture_output=True, text=True, timeout=300, start_new_session=True,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    s = out["summary"]
    assert s["reached"] and s["collisions"] == 0
    assert set(out["ready_s"]) == {"planner", "dwa.agv1", "simulator"}
    assert "goal sent" in res.stderr and "reached" in res.stderr
    assert rrd.stat().st_size > 10_000
    # every service stopped: their logs end, and no process of the demo is left
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(tmp_path / "demo.rrd") not in ps
