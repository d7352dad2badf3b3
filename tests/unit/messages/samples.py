"""One valid instance of every message type, and the contract fields of issue 4."""

from __future__ import annotations

import numpy as np

from messages import (
    DWADebug,
    Goal,
    MapUpdate,
    MissionSummary,
    NavStatus,
    OccupancyGrid,
    Odometry,
    Path,
    PlanReply,
    PlanRequest,
    Scan,
    ServiceStats,
    Track,
    Tracks,
    Twist,
)

PATH = Path(
    stamp_ns=7,
    robot_id="agv1",
    algorithm="improved",
    waypoints=[(1.5, 1.5), (5.5, 1.5), (5.5, 9.5)],
    length=12.0,
    turning_points=1,
    planning_time_ms=0.8,
    seq=3,
)

SAMPLES = {
    OccupancyGrid: OccupancyGrid(
        stamp_ns=1,
        resolution=0.5,
        origin_x=-1.0,
        origin_y=2.0,
        width=3,
        height=2,
        data=bytes([0, 100, 0, 255, 0, 50]),
        name="t",
    ),
    MapUpdate: MapUpdate(stamp_ns=2, blocked=[(1, 2), (3, 4)], freed=[(0, 0)], source="dwa:agv1"),
    Goal: Goal(stamp_ns=3, robot_id="agv1", x=23.5, y=23.5),
    Path: PATH,
    Odometry: Odometry(stamp_ns=4, robot_id="agv1", x=1.0, y=2.0, theta=0.5, v=0.3, w=-0.1, step=40),
    Twist: Twist(stamp_ns=5, robot_id="agv1", v=0.5, w=0.2, step=40),
    Scan: Scan(
        stamp_ns=6,
        robot_id="agv1",
        angle_min=-1.5,
        angle_increment=0.1,
        range_max=5.0,
        ranges=[5.0, 1.25, 0.5],
        x=1.0,
        y=2.0,
        theta=0.5,
        step=40,
    ),
    NavStatus: NavStatus(
        stamp_ns=8,
        robot_id="agv1",
        state="failed",
        reason="no_path",
        source="planner",
        rejected={"malformed": 2},
    ),
    PlanRequest: PlanRequest(robot_id="agv1", start=(1.5, 1.5), goal=(23.5, 23.5), blocked=[(4, 4)]),
    PlanReply: PlanReply(ok=True, path=PATH),
    DWADebug: DWADebug.from_arrays(
        stamp_ns=9,
        robot_id="agv1",
        candidates=np.arange(24.0).reshape(3, 4, 2),
        totals=[0.1, -np.inf, 0.3],
        candidate_scores={"heading": [1, 2, 3]},
        chosen=np.zeros((4, 2)),
        scores={"heading": 3.0},
        chosen_index=2,
        v=0.2,
    ),
    MissionSummary: MissionSummary(
        stamp_ns=10, robot_id="agv1", reached=True, steps=300, metrics={"time_s": 30.0}, events=["reached"]
    ),
    ServiceStats: ServiceStats(
        stamp_ns=11, service="dwa", pid=42, uptime_s=3.5, rejected={"malformed": 3}, rejected_total=3
    ),
    Tracks: Tracks(
        stamp_ns=12,
        robot_id="agv1",
        step=40,
        tracks=[
            Track(id=3, x=4.5, y=2.0, vx=0.6, vy=-0.1, radius=0.3, static=False, confidence=0.9),
            Track(id=7, x=1.0, y=8.0, radius=0.25, static=True, confidence=1.0),
        ],
    ),
}

# The field names issue 4 lists: a plain msgpack map with exactly these must decode.
CONTRACT = {
    OccupancyGrid: {
        "stamp_ns": 0,
        "resolution": 1.0,
        "origin_x": 0.0,
        "origin_y": 0.0,
        "width": 2,
        "height": 1,
        "data": b"\x00\x64",
    },
    MapUpdate: {"stamp_ns": 0, "blocked": [[1, 1]], "freed": []},
    Goal: {"stamp_ns": 0, "robot_id": "agv1", "x": 1.0, "y": 2.0},
    Path: {
        "stamp_ns": 0,
        "robot_id": "agv1",
        "algorithm": "improved",
        "waypoints": [[0.5, 0.5], [2.5, 0.5]],
        "length": 2.0,
        "turning_points": 0,
        "planning_time_ms": 0.1,
    },
    Odometry: {"stamp_ns": 0, "robot_id": "agv1", "x": 1.0, "y": 2.0, "theta": 0.0, "v": 0.0, "w": 0.0},
    Twist: {"stamp_ns": 0, "robot_id": "agv1", "v": 0.1, "w": 0.0},
    Scan: {
        "stamp_ns": 0,
        "robot_id": "agv1",
        "angle_min": -1.0,
        "angle_increment": 0.5,
        "range_max": 4.0,
        "ranges": [4.0, 1.0, 2.0, 3.0, 4.0],
    },
    NavStatus: {"stamp_ns": 0, "robot_id": "agv1", "state": "following", "reason": ""},
    PlanRequest: {"robot_id": "agv1", "start": [1.5, 1.5], "goal": [3.5, 1.5], "algorithm": "improved"},
    PlanReply: {"ok": False, "code": "no_path", "reason": "walled in"},
    DWADebug: {
        "stamp_ns": 0,
        "robot_id": "agv1",
        "n_candidates": 0,
        "n_points": 0,
        "candidates": b"",
        "totals": [],
    },
    MissionSummary: {"stamp_ns": 0, "robot_id": "agv1", "reached": False},
    ServiceStats: {"stamp_ns": 0, "service": "planner"},
    Tracks: {
        "stamp_ns": 0,
        "robot_id": "agv1",
        "step": 3,
        "tracks": [
            {"id": 1, "x": 1.0, "y": 2.0, "vx": 0.5, "vy": 0.0, "radius": 0.3, "static": False,
             "confidence": 0.8}
        ],
    },
}
