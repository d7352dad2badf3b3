"""Mission metrics: what ``agv-nav run`` prints and ``agv-nav bench paper`` aggregates.

The motion-stability figures are the paper's Table 5: the variances of heading angle
[rad^2], linear velocity [(m/s)^2] and angular velocity [(rad/s)^2] over the run, sampled
once per step. The heading is unwrapped first, so crossing +-pi does not read as a jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import msgspec
import numpy as np

__all__ = [
    "Metrics",
    "Trace",
    "compute_metrics",
    "path_length",
    "count_turning_points",
    "save_trace",
    "load_trace",
]

TRACE_FIELDS = ("t", "x", "y", "theta", "v", "w", "clearance", "moving_clearance")


class Metrics(msgspec.Struct, kw_only=True):
    """One mission's outcome. Times in simulated seconds unless the name says wall or ms."""

    reached: bool
    status: str  # final controller state: "reached", "failed", "timeout", ...
    reason: str = ""
    collisions: int = 0
    time_to_goal: float | None = None  # [s] simulated, None when not reached
    sim_time: float = 0.0  # [s] simulated time at the end
    steps: int = 0
    driven_length: float = 0.0  # [m] length of the trajectory actually driven
    goal_error: float = float("nan")  # [m] final distance to the goal
    path_length: float = float("nan")  # [m] first global path
    turning_points: int = 0  # of the first global path
    planning_time_ms: float = 0.0  # [ms] first global plan
    replan_time_ms: float = 0.0  # [ms] all replans together
    replans: int = 0
    dwa_cycle_median_ms: float = float("nan")
    dwa_cycle_p95_ms: float = float("nan")
    var_heading: float = float("nan")  # [rad^2] Table 5
    var_v: float = float("nan")  # [(m/s)^2] Table 5
    var_w: float = float("nan")  # [(rad/s)^2] Table 5
    min_clearance: float = float("nan")  # [m] footprint edge to the nearest true obstacle
    # [m] footprint edge to the nearest moving obstacle or other robot (nan: nothing moved)
    min_clearance_moving: float = float("nan")
    wall_time_s: float = 0.0  # [s] the whole run on the wall clock (the paper's "planning time")
    planner: str = ""  # global planner algorithm
    seed: int | None = None
    obstacles: int = 0  # random obstacles in the world
    goal_reachable: bool | None = None  # in the true world (None = not checked)


@dataclass
class Trace:
    """Per-step samples of one robot, appended by the runner (also used for Fig. 12)."""

    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    theta: list[float] = field(default_factory=list)
    v: list[float] = field(default_factory=list)
    w: list[float] = field(default_factory=list)
    clearance: list[float] = field(default_factory=list)
    # [m] to the nearest moving obstacle or other robot (inf: none in the world)
    moving_clearance: list[float] = field(default_factory=list)
    cycle_ms: list[float] = field(default_factory=list)
    paths: list[np.ndarray] = field(default_factory=list)  # global path, then each replan

    def add(self, t: float, state, clearance: float, moving_clearance: float = math.inf) -> None:
        self.t.append(t)
        self.x.append(state.x)
        self.y.append(state.y)
        self.theta.append(state.theta)
        self.v.append(state.v)
        self.w.append(state.w)
        self.clearance.append(clearance)
        self.moving_clearance.append(moving_clearance)


def path_length(xy: np.ndarray) -> float:
    """Length [m] of a polyline (N, 2)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0


def count_turning_points(xy: np.ndarray, tol: float = 1e-6) -> int:
    """Interior vertices of a polyline where the direction changes (repeated points ignored)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    d = np.diff(xy, axis=0)
    d = d[np.hypot(d[:, 0], d[:, 1]) > tol]
    if len(d) < 2:
        return 0
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = (d[:-1] * d[1:]).sum(axis=1)
    return int(np.count_nonzero(np.abs(np.arctan2(cross, dot)) > tol))


def _finite_min(values) -> float:
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    return float(a.min()) if len(a) else float("nan")


def compute_metrics(trace: Trace, **outcome) -> Metrics:
    """Fill the trajectory-derived fields of ``Metrics`` from a trace; ``outcome`` gives the rest."""
    xy = np.column_stack([trace.x, trace.y]) if trace.x else np.zeros((0, 2))
    th = np.unwrap(np.asarray(trace.theta, dtype=float))
    v = np.asarray(trace.v, dtype=float)
    w = np.asarray(trace.w, dtype=float)
    cyc = np.asarray(trace.cycle_ms, dtype=float)
    nan = float("nan")
    return Metrics(
        driven_length=path_length(xy),
        var_heading=float(np.var(th)) if len(th) else nan,
        var_v=float(np.var(v)) if len(v) else nan,
        var_w=float(np.var(w)) if len(w) else nan,
        min_clearance=float(np.min(trace.clearance)) if trace.clearance else nan,
        min_clearance_moving=_finite_min(trace.moving_clearance),
        dwa_cycle_median_ms=float(np.median(cyc)) if len(cyc) else nan,
        dwa_cycle_p95_ms=float(np.percentile(cyc, 95)) if len(cyc) else nan,
        steps=max(len(trace.t) - 1, 0),
        **outcome,
    )


def save_trace(path, trace: Trace, metrics: Metrics, robot_id: str = "", mission_id: str = "") -> None:
    """One mission's per-step trace and metrics as JSON (``agv-nav run/sim/demo --trace``), so
    that two runs can be compared step by step (floats are written exactly: shortest repr)."""
    import json
    from pathlib import Path

    doc = {
        "robot_id": robot_id,
        "mission_id": mission_id,
        "metrics": msgspec.to_builtins(metrics),
        "trace": {k: list(getattr(trace, k)) for k in TRACE_FIELDS},
        "paths": [np.asarray(p, dtype=float).tolist() for p in trace.paths],
    }
    Path(path).write_text(json.dumps(doc, allow_nan=True))


def load_trace(path) -> dict:
    """A file written by ``save_trace``, as a dict."""
    import json
    from pathlib import Path

    return json.loads(Path(path).read_text())
