"""The Rerun recorder writes a complete, readable recording with the expected entities."""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
import warnings
from pathlib import Path

import numpy as np
import pytest
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from sim.recorder import (
    ENTITY_EVENTS,
    ENTITY_MAP,
    ENTITY_OBSTACLES,
    Recorder,
    blueprint,
    check_memory_limit,
    check_viewer_url,
    entity,
)
from tests.unit.sim.ports import free_port, wait_port_free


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
    with pytest.raises(ValueError, match="file path, spawn=True, serve=True or connect=URL"):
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


# -- a fleet: reservations, status, tasks, blueprint -----------------------------------------


def _batches(path: Path, ent: str) -> list[dict]:
    """Each non-static row of ``ent`` as a dict of its columns, in ``sim_step`` order."""
    rows: list[dict] = []
    for c in RrdReader(path).stream():
        if c.entity_path == ent and not c.is_static:
            d = c.to_record_batch().to_pydict()
            rows += [{k: v[i] for k, v in d.items()} for i in range(c.num_rows)]
    return sorted(rows, key=lambda r: r["sim_step"])


def _rgba(packed: int) -> tuple[int, int, int, int]:
    return (packed >> 24, (packed >> 16) & 255, (packed >> 8) & 255, packed & 255)


def test_reservations_are_translucent_boxes_in_the_robots_colour_and_empty_clears(tmp_path: Path) -> None:
    path = tmp_path / "fleet.rrd"
    with Recorder(["agv1", "agv2"], path=str(path)) as rec:
        body2 = rec.colours("agv2")[0]
        rec.log_reservations(0, 0.0, "agv2", np.array([[1.25, 1.75], [1.75, 1.75]]), 0.5)
        rec.log_reservations(1, 0.1, "agv2", np.zeros((0, 2)), 0.5)
    rows = _batches(path, entity("agv2", "reservations"))
    assert entity("agv2", "reservations") == "/world/agv2/reservations"
    assert [r["sim_step"] for r in rows] == [0, 1]
    assert rows[0]["Boxes2D:centers"] == [[1.25, 1.75], [1.75, 1.75]]
    assert rows[0]["Boxes2D:half_sizes"] == [[0.25, 0.25], [0.25, 0.25]]
    r, g, b, a = _rgba(rows[0]["Boxes2D:colors"][0])
    assert (r, g, b) == body2 and 0 < a < 255  # its colour, translucent
    assert rows[1]["Boxes2D:centers"] == []  # cleared
    assert entity("agv1", "reservations") not in _entities(path)


def test_status_is_a_text_log_per_robot_and_labels_its_pose(tmp_path: Path) -> None:
    path = tmp_path / "fleet.rrd"
    long = "to drop at (12.0, 4.5) via aisle 3, waiting for agv7 to clear cell 14,9"
    with Recorder(["agv1", "agv2"], path=str(path)) as rec:
        rec.log_state(0, 0.0, "agv1", 1.0, 1.0, 0.0, 0.0, 0.0)
        rec.log_status(0, 0.0, "agv1", "idle")
        rec.log_status(1, 0.1, "agv1", long)
        rec.log_state(1, 0.1, "agv1", 1.0, 1.0, 0.0, 0.0, 0.0)
        rec.log_state(1, 0.1, "agv2", 2.0, 1.0, 0.0, 0.0, 0.0)
    status = _batches(path, entity("agv1", "status"))
    assert entity("agv1", "status") == "/status/agv1"
    assert [r["TextLog:text"] for r in status] == [["idle"], [long]]  # the whole text in the log
    labels = [r["Points2D:labels"] for r in _batches(path, entity("agv1", "pose"))]
    assert labels[0] == ["agv1"]  # no status yet
    assert labels[1][0].startswith("agv1: to drop at (12.0, 4.5)") and len(labels[1][0]) < len(long)
    assert _batches(path, entity("agv2", "pose"))[0]["Points2D:labels"] == ["agv2"]  # its own status


def test_task_is_a_marker_in_the_robots_colour_and_none_clears_it(tmp_path: Path) -> None:
    path = tmp_path / "fleet.rrd"
    with Recorder(["agv1", "agv2", "agv3"], path=str(path)) as rec:
        body3 = rec.colours("agv3")[0]
        rec.log_task(0, 0.0, "agv3", (12.0, 4.5), "pick")
        rec.log_task(5, 0.5, "agv3", (3.0, 20.0), "drop")
        rec.log_task(9, 0.9, "agv3", None)
    rows = _batches(path, entity("agv3", "task"))
    assert [r["sim_step"] for r in rows[:2]] == [0, 5]
    assert rows[0]["Points2D:positions"] == [[12.0, 4.5]] and rows[0]["Points2D:labels"] == ["agv3 pick"]
    assert rows[1]["Points2D:labels"] == ["agv3 drop"]
    assert _rgba(rows[0]["Points2D:colors"][0])[:3] == body3
    assert rows[-1]["sim_step"] == 9 and any(k.startswith("Clear:") for k in rows[-1])


def _views(node: rrb.Container | rrb.View) -> list[rrb.View]:
    if not isinstance(node, rrb.Container):
        return [node]
    return [v for k in node.contents for v in _views(k)]


def test_one_robot_keeps_the_single_layout() -> None:
    root = blueprint(["agv1"]).root_container
    assert isinstance(root, rrb.Horizontal)
    names = [str(v.name) for v in _views(root)]
    assert "Map" in names and "Events" in names
    assert not any(isinstance(k, rrb.Tabs) for k in root.contents)


def test_fleet_blueprint_has_the_map_and_one_tab_per_robot() -> None:
    robots = [f"agv{k}" for k in range(1, 21)]
    bp = blueprint(robots)
    fleet, tabs = bp.root_container.contents
    assert isinstance(tabs, rrb.Tabs) and [str(t.name) for t in tabs.contents] == robots
    maps = [v for v in _views(fleet) if isinstance(v, rrb.Spatial2DView)]
    assert len(maps) == 1  # one map shows every robot
    logs = {str(v.name): v for v in _views(fleet) if isinstance(v, rrb.TextLogView)}
    assert {"Fleet status", "Events"} <= set(logs)
    for robot, tab in zip(robots, tabs.contents, strict=True):
        series = [v for v in _views(tab) if isinstance(v, rrb.TimeSeriesView)]
        assert len(series) == 4
        for v in series:  # a robot's plots hold its series only, not 20 of them
            assert str(v.origin) == f"/plots/{robot}"


def test_fleet_recording_carries_its_blueprint(tmp_path: Path) -> None:
    path = tmp_path / "fleet.rrd"
    with Recorder([f"agv{k}" for k in range(12)], path=str(path)) as rec:
        rec.log_state(0, 0.0, "agv3", 1.0, 1.0, 0.0, 0.0, 0.0)
    assert RrdReader(path).blueprints()
    assert _rows(path, entity("agv3", "pose")) == 1


# -- live sinks: --serve, --connect-viewer, memory limits ------------------------------------


def _rerun_exe() -> str:
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not Path(exe).exists():
        pytest.skip("rerun CLI not installed")
    return exe


def _download(url: str, out: Path, until: str, deadline: float = 90.0, recording: str | None = None) -> Path:
    """What a viewer connecting now gets from ``url``: ``rerun download`` until ``until`` arrived
    (in the recording whose id is ``recording``; the first one in the file if None).

    The served stream never ends, so the downloader is stopped once the marker is in its file
    (a file without footer: ``stream()`` reads it, with a warning).
    """
    proc = subprocess.Popen(
        [_rerun_exe(), "download", url, "-o", str(out)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # the wrapper spawns the real binary: stop the whole group
    )
    f = out / "output.rrd"
    try:
        end = time.monotonic() + deadline  # a guard against a hang, not a timing assertion
        while time.monotonic() < end and proc.poll() is None:
            if f.exists() and until in _entities_lenient(f, recording):
                break
            time.sleep(0.2)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(30)
    return f


def _entities_lenient(path: Path, recording: str | None = None) -> set[str]:
    """The entities of the recording whose id is ``recording`` (None: the file's first recording,
    which is all that ``RrdReader.stream()`` reads); empty while the file cannot be read yet."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "RRD file has no footer"
        try:
            reader = RrdReader(path)
            stores = [s for s in reader.recordings() if recording is None or s.recording_id == recording]
            return {c.entity_path for c in reader.stream(store=stores[0])} if stores else set()
        except Exception:  # a file still being written may end in a partial message
            return set()


def _steps(path: Path, ent: str) -> list[int]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sorted(
            s
            for c in RrdReader(path).stream()
            if c.entity_path == ent and not c.is_static
            for s in c.to_record_batch().column("sim_step").to_pylist()
        )


def test_serve_starts_on_a_free_loopback_port_and_closes_it(tmp_path: Path) -> None:
    port = free_port()
    rec = Recorder(["agv1", "agv2"], serve=True, serve_port=port, path=str(tmp_path / "run.rrd"))
    assert rec.url == f"rerun+http://127.0.0.1:{port}/proxy"
    with socket.create_connection(("127.0.0.1", port), timeout=10):
        pass  # a server listens there
    rec.log_state(0, 0.0, "agv1", 1.0, 1.0, 0.0, 0.0, 0.0)
    rec.close()
    wait_port_free(port)  # released again
    assert _rows(tmp_path / "run.rrd", entity("agv1", "pose")) == 1  # the file sink beside it


def test_serve_refuses_a_port_in_use() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(OSError, match=f"cannot serve the recording on 127.0.0.1:{port}"):
            Recorder(["agv1"], serve=True, serve_port=port)


def test_a_late_viewer_gets_the_map_and_only_the_newest_steps_within_the_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The server's buffer is bounded: beyond memory_limit the oldest steps go, static data stays."""
    # the server drops whole chunks; by default the SDK cuts them by time (8 ms), so how many
    # steps a chunk holds, and how many a limit keeps, depended on the machine's load (700 to
    # 1050 of 1500 in runs here). Chunks cut by rows make the test independent of timing
    monkeypatch.setenv("RERUN_FLUSH_NUM_ROWS", "20")
    monkeypatch.setenv("RERUN_FLUSH_TICK_SECS", "60")
    steps = 1500
    with Recorder(["agv1"], serve=True, serve_port=free_port(), memory_limit="200kB") as rec:
        rec.log_map(np.zeros((40, 40), dtype=bool), 0.5, 0.0, 0.0)
        rng = np.random.default_rng(1)
        for k in range(steps):  # ~1.5 kB a step with its scan: far more than 200 kB in all
            rec.log_state(k, 0.1 * k, "agv1", 1.0, 1.0, 0.0, 0.1, 0.0, scan_xy=rng.random((100, 2)))
        rec.log_event(steps, 0.1 * steps, "end")
        rec.flush()  # all of it in the server's buffer before the viewer connects
        assert rec.url is not None
        got = _download(rec.url, tmp_path, until=ENTITY_EVENTS)
    kept = _steps(got, entity("agv1", "pose"))
    assert ENTITY_MAP in _entities_lenient(got)  # static: never dropped
    assert kept and kept[-1] == steps - 1  # the newest are there ...
    assert len(kept) < steps // 2 and kept[0] > 0  # ... the oldest were dropped


def test_connect_streams_to_a_running_viewer(tmp_path: Path) -> None:
    """A served recorder stands in for a viewer: what the connected one logs comes out of it.

    The server holds two recordings, the stand-in's own and the connected one's, in the order
    their first messages reached it (it varies): look for the connected one by its id.
    """
    rid = str(uuid.uuid4())
    with Recorder(["agv1"], serve=True, serve_port=free_port()) as viewer:
        assert viewer.url is not None
        with Recorder(["agv2"], connect=viewer.url, path=str(tmp_path / "own.rrd"), recording_id=rid) as rec:
            rec.log_status(0, 0.0, "agv2", "to pick")
            rec.log_state(0, 0.0, "agv2", 2.0, 1.0, 0.0, 0.0, 0.0)
        got = _download(viewer.url, tmp_path, until=entity("agv2", "pose"), recording=rid)
        assert {entity("agv2", "status"), entity("agv2", "pose")} <= _entities_lenient(got, rid)
    assert _rows(tmp_path / "own.rrd", entity("agv2", "pose")) == 1


def test_connect_to_no_viewer_is_a_clear_error() -> None:
    url = f"rerun+http://127.0.0.1:{free_port()}/proxy"
    with pytest.raises(ConnectionError, match=re.escape(f"no Rerun viewer at {url} ")):
        Recorder(["agv1"], connect=url)


@pytest.mark.parametrize(
    "url",
    [
        "http://127.0.0.1:9876/proxy",
        "rerun+http://127.0.0.1:9876/",
        "127.0.0.1:9876",
        "rerun+http://h:x/proxy",
    ],
)
def test_a_bad_viewer_url_is_refused(url: str) -> None:
    with pytest.raises(ValueError, match="viewer URL"):
        check_viewer_url(url)
    with pytest.raises(ValueError, match="viewer URL"):
        Recorder(["agv1"], connect=url)


@pytest.mark.parametrize("limit", ["2GiB", "500MB", "25%", "0.5%", "1.5GB", "10kB", " 1GiB "])
def test_memory_limits_rerun_reads_are_accepted(limit: str) -> None:
    assert check_memory_limit(limit) == limit.strip()


@pytest.mark.parametrize(
    ("limit", "why"),
    [
        ("abc", "expected a size"),
        ("2g", "expected a size"),
        ("2gb", "expected a size"),  # Rerun's units are case sensitive
        ("10KB", "expected a size"),
        ("1000", "expected a size"),
        ("", "expected a size"),
        ("-1GB", "expected a size"),
        ("150%", r"\(0, 100\]"),
        ("0%", r"\(0, 100\]"),
        ("0B", "more than zero"),
    ],
)
def test_a_bad_memory_limit_is_refused(limit: str, why: str) -> None:
    with pytest.raises(ValueError, match=why):
        check_memory_limit(limit)
    with pytest.raises(ValueError, match="memory limit"):
        Recorder(["agv1"], serve=True, serve_port=free_port(), memory_limit=limit)


def test_the_simulator_records_each_robots_reservations_when_they_change_and_its_status() -> None:
    from messages.navigation import NavStatus
    from messages.traffic import Grant, TrafficState
    from services.global_planner import load_map
    from sim.core import RobotSpec, SimCore

    calls: list[tuple] = []

    class Calls:  # the simulator's side of the recorder seam: what it asks to log
        def __getattr__(self, name):
            return lambda *a, **k: calls.append((name, a))

    grid = load_map("paper25")
    core = SimCore(grid, [], [RobotSpec("agv1", 1.5, 1.5, 0.0), RobotSpec("agv2", 5.5, 1.5, 0.0)],
                   recorder=Calls())  # fmt: skip
    state = TrafficState(stamp_ns=1, step=0, grants=[Grant(robot_id="agv1", cells=[(2, 1), (3, 1)]),
                                                      Grant(robot_id="agv2", cells=[])])  # fmt: skip
    core.on_traffic(state)
    core.on_traffic(state)  # the same reservations again: nothing new to draw
    core.on_status(NavStatus(stamp_ns=1, robot_id="agv1", state="following", reason="waiting for agv2",
                             source="dwa"))  # fmt: skip
    core.handle_events()
    res = [a for name, a in calls if name == "log_reservations"]
    assert [a[2] for a in res] == ["agv1"]  # agv2's empty set was never drawn: nothing to clear
    assert np.allclose(res[0][3], [[2.5, 1.5], [3.5, 1.5]]) and res[0][4] == grid.resolution
    assert ("log_status" in [n for n, _ in calls]) and any(
        a[2:] == ("agv1", "following waiting for agv2") for n, a in calls if n == "log_status"
    )
