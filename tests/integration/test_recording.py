"""The simulator's Rerun recording: complete after a mission, SIGTERM and Ctrl-C; readable back."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rerun.chunk import RrdReader
from rerun.error_utils import RerunWarning

pytestmark = pytest.mark.integration


def _verify(path: Path) -> subprocess.CompletedProcess:
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    return subprocess.run([exe, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)


def _rows(path: Path, entity: str) -> int:
    return sum(c.num_rows for c in RrdReader(path).stream() if c.entity_path == entity and not c.is_static)


def test_recording_of_a_mission_has_one_pose_row_per_step(stack, tmp_path: Path) -> None:
    rrd = tmp_path / "mission.rrd"
    stack.start("planner", "planner")
    stack.start("dwa", "dwa")
    sim = stack.start("sim", "sim", "--random-obstacles", "3", "--seed", "2", "--record", str(rrd), "--once")
    stack.wait_ready("planner", "dwa.agv1", "simulator")
    mission = stack.goal(23.5, 23.5)
    s = stack.summary(mission)
    assert s.reached
    assert sim.wait(30) == 0  # --once: exits after the mission, finalizing the file
    assert _verify(rrd).returncode == 0
    steps = int(s.metrics["k_end"])
    assert _rows(rrd, "/world/agv1/pose") == steps + 1  # states 0..k_end, one per step
    entities = {c.entity_path for c in RrdReader(rrd).stream()}
    for e in (
        "/world/map",
        "/world/obstacles",
        "/world/agv1/footprint",
        "/world/agv1/direction",
        "/world/agv1/trajectory",
        "/world/agv1/plan",
        "/world/agv1/plan/keypoints",
        "/world/agv1/dwa/candidates",
        "/world/agv1/dwa/chosen",
        "/world/agv1/scan",
        "/plots/agv1/v",
        "/plots/agv1/w",
        "/plots/agv1/heading",
        "/plots/agv1/clearance",
        "/events",
    ):
        assert e in entities, e
    texts = [t for c in RrdReader(rrd).stream() if c.entity_path == "/events" for t in _texts(c)]
    joined = "\n".join(texts)
    for needle in ("plan received", "sub-target switched", "mission reached"):
        assert needle in joined, needle


def _texts(chunk) -> list[str]:
    try:
        tbl = chunk.to_arrow_table() if hasattr(chunk, "to_arrow_table") else None
    except Exception:  # noqa: BLE001 - older chunk APIs: fall back to the summary text
        tbl = None
    if tbl is None:
        return [str(chunk)]
    out = []
    for name in tbl.column_names:
        if "TextLog:text" in name:
            for v in tbl.column(name).to_pylist():
                out.extend(v if isinstance(v, list) else [v])
    return [str(x) for x in out]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_recording_is_complete_after_a_signal(stack, tmp_path: Path, sig: int) -> None:
    rrd = tmp_path / "signal.rrd"
    sim = stack.start("sim", "sim", "--record", str(rrd))
    stack.wait_ready("simulator")
    time.sleep(1.5)  # a few real-time steps (no mission, no controller)
    sim.popen.send_signal(sig)
    assert sim.wait(30) == 0
    res = _verify(rrd)
    assert res.returncode == 0, res.stderr
    assert _rows(rrd, "/world/agv1/pose") >= 5


def test_recording_after_a_crash_is_readable_up_to_the_last_step(stack, tmp_path: Path) -> None:
    rrd = tmp_path / "crash.rrd"
    sim = stack.start("sim", "sim", "--record", str(rrd))
    stack.wait_ready("simulator")
    time.sleep(1.5)
    sim.kill9()  # no footer, but every flushed step is there
    with pytest.warns(RerunWarning, match="no footer"):
        rows = _rows(rrd, "/world/agv1/pose")
    assert rows >= 3
