"""The Rerun recorder writes a complete, readable recording with the expected entities."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from sim.recorder import ENTITY_EVENTS, ENTITY_MAP, ENTITY_OBSTACLES, Recorder, entity


def _rows(path: Path, ent: str) -> int:
    return sum(c.num_rows for c in RrdReader(path).stream() if c.entity_path == ent and not c.is_static)


def _entities(path: Path) -> set[str]:
    return {c.entity_path for c in RrdReader(path).stream()}


def _record(path: Path, steps: int) -> None:
    blocked = np.zeros((5, 6), dtype=bool)
    blocked[2, 3] = True
    with Recorder(["agv1"], path=str(path), robot_radius=0.3, trajectory_every=3) as rec:
        rec.log_map(blocked, 0.5, 0.0, 0.0)
        rec.log_obstacles(np.array([[1.0, 1.0]]), np.array([[0.5, 0.5]]))
        rec.log_plan(0, 0.0, "agv1", np.array([[0.25, 0.25], [2.0, 0.25], [2.5, 2.0]]))
        for k in range(steps):
            t = k * 0.1
            rec.log_state(
                k,
                t,
                "agv1",
                0.25 + 0.01 * k,
                0.25,
                0.1 * k,
                0.1,
                0.0,
                clearance=0.4,
                scan_xy=np.array([[1.0, 1.0], [1.2, 1.0]]),
            )
            if k % 4 == 0:
                rec.log_debug(
                    k, t, "agv1", [[[0, 0], [0.1, 0.0]], [[0, 0], [0.1, 0.1]]], [[0, 0], [0.1, 0.0]]
                )
        rec.log_event(steps - 1, (steps - 1) * 0.1, "reached")
        rec.log_sensed(steps - 1, 0.0, np.array([[1.25, 1.25]]), 0.5)


def test_recording_has_one_pose_row_per_step_and_expected_entities(tmp_path: Path) -> None:
    path = tmp_path / "run.rrd"
    _record(path, 17)
    assert _rows(path, entity("agv1", "pose")) == 17
    assert _rows(path, entity("agv1", "v")) == 17
    ents = _entities(path)
    for e in (
        ENTITY_MAP,
        ENTITY_OBSTACLES,
        ENTITY_EVENTS,
        entity("agv1", "trajectory"),
        entity("agv1", "plan"),
        entity("agv1", "dwa/candidates"),
        entity("agv1", "dwa/chosen"),
        entity("agv1", "scan"),
        entity("agv1", "footprint"),
        entity("agv1", "clearance"),
    ):
        assert e in ents, e
    # the footer is there: the manifest can be read
    assert "/world/agv1/pose" in RrdReader(path).store().summary()


def test_recording_passes_rerun_verify(tmp_path: Path) -> None:
    path = tmp_path / "run.rrd"
    _record(path, 5)
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not Path(exe).exists():
        pytest.skip("rerun CLI not installed")
    res = subprocess.run([exe, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr


def test_close_is_idempotent_and_later_logs_are_dropped(tmp_path: Path) -> None:
    path = tmp_path / "run.rrd"
    rec = Recorder(["agv1"], path=str(path))
    rec.log_state(0, 0.0, "agv1", 1.0, 1.0, 0.0, 0.0, 0.0)
    rec.close()
    rec.log_state(1, 0.1, "agv1", 1.0, 1.0, 0.0, 0.0, 0.0)
    rec.close()
    assert _rows(path, entity("agv1", "pose")) == 1


def test_recorder_needs_a_sink() -> None:
    with pytest.raises(ValueError, match="file path, spawn"):
        Recorder(["agv1"])


def test_each_robot_of_a_fleet_has_its_own_colour(tmp_path: Path) -> None:
    robots = [f"agv{k}" for k in range(1, 6)]
    with Recorder(robots, path=str(tmp_path / "fleet.rrd")) as rec:
        bodies = [rec.colours(r)[0] for r in robots]
        plans = [rec.colours(r)[1] for r in robots]
        assert len(set(bodies)) == len(robots) and len(set(plans)) == len(robots)
        assert rec.colours("agv1") == ((230, 120, 20), (30, 110, 230))  # one robot looks as before
        assert rec.colours("stranger") == rec.colours("stranger")  # an unlisted robot: stable too
        for k, r in enumerate(robots):
            rec.log_state(0, 0.0, r, float(k), 1.0, 0.0, 0.0, 0.0)
