"""Navigation messages: goals, key-point paths, status, and the planner's request/reply."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal, get_args

import msgspec
from msgspec import Meta

from .types import (
    MAX_COUNTERS,
    Cells,
    Count,
    Counters,
    Finite,
    NonNegative,
    Point2,
    RobotId,
    StampNs,
    Step,
    Text,
    Waypoints,
)

if TYPE_CHECKING:
    import numpy as np

# The one list of navigation states (NavStatus.state); the DWA's controller states and the DWA
# node's mapping derive from it.
NavState = Literal["idle", "planning", "following", "recovering", "reached", "failed"]
NAV_STATES: tuple[str, ...] = get_args(NavState)
# The one list of error codes (PlanReply.code, NavStatus.reason of a failed plan): the planner's
# (one per class of services/global_planner/errors.py, tied by a test) and the services' own.
ErrorCode = Literal[
    "start_occupied", "goal_occupied", "out_of_bounds", "no_path", "bad_request", "no_map", "internal"
]
ERROR_CODES: tuple[str, ...] = get_args(ErrorCode)
SERVICE_ERROR_CODES: tuple[str, ...] = ("no_map", "internal")  # no map yet; a handler's exception

__all__ = [
    "Goal",
    "Path",
    "NavStatus",
    "PlanRequest",
    "PlanReply",
    "MissionSummary",
    "NavState",
    "ErrorCode",
    "NAV_STATES",
    "ERROR_CODES",
    "SERVICE_ERROR_CODES",
]


class Goal(msgspec.Struct, frozen=True, kw_only=True):
    """Drive ``robot_id`` to ``(x, y)`` [m]; published on ``agv/<robot>/goal`` by any client."""

    stamp_ns: StampNs
    robot_id: RobotId
    x: Finite  # [m]
    y: Finite  # [m]
    algorithm: Text = ""  # a planner registry name, "" = the planner's own
    mission_id: Text = ""  # free tag echoed in the plan and status


class Path(msgspec.Struct, frozen=True, kw_only=True):
    """A key-point path (paper 1.2): start, turning points, goal, in metres."""

    stamp_ns: StampNs
    robot_id: RobotId
    algorithm: Text
    waypoints: Waypoints  # [[x, y], ...] [m]
    length: NonNegative  # [m] along the waypoints
    turning_points: Count  # waypoints minus start and goal
    planning_time_ms: NonNegative  # [ms]
    seq: Count = 0  # increases with every new plan for this robot
    expanded: Count = 0  # search nodes expanded
    mission_id: Text = ""

    def __post_init__(self) -> None:
        if self.waypoints and self.turning_points > max(len(self.waypoints) - 2, 0):
            raise ValueError(
                f"path has {self.turning_points} turning points but only {len(self.waypoints)} waypoints"
            )

    def waypoints_array(self) -> np.ndarray:
        """``(N, 2)`` float64 [m]."""
        import numpy as np

        return np.asarray(self.waypoints, dtype=float).reshape(-1, 2)


class NavStatus(msgspec.Struct, frozen=True, kw_only=True):
    """Navigation state of one robot on ``agv/<robot>/status`` (DWA and planner publish it).

    ``reason`` is a short code word (``no_path``, ``goal_occupied``, ``blocked``, ``timeout``,
    ...) or empty; ``detail`` is a readable sentence. ``rejected`` counts the malformed
    messages the publishing service dropped, by kind (see ``messages.codec.MessageError``).
    """

    stamp_ns: StampNs
    robot_id: RobotId
    state: NavState
    reason: Text = ""
    source: Text = ""  # the publishing service: "dwa", "planner", ...
    step: Step = -1
    rejected: Counters = {}  # kind -> count of malformed messages the source dropped
    subtarget_index: int = -1
    replans: Count = 0
    detail: Text = ""  # a readable sentence
    plan_seq: Count = 0
    mission_id: Text = ""
    cycle_ms_median: NonNegative = 0.0  # [ms] DWA control-cycle time so far (0 = not measured)
    cycle_ms_p95: NonNegative = 0.0  # [ms]


class PlanRequest(msgspec.Struct, frozen=True, kw_only=True):
    """Query payload of ``agv/planner/plan``: plan from ``start`` to ``goal`` [m]."""

    robot_id: RobotId
    start: Point2  # [m]
    goal: Point2  # [m]
    algorithm: Text = ""  # a planner registry name, "" = the planner's own
    blocked: Cells = []  # raw cells (i, j) the requester sensed blocked; applied before planning
    replan: bool = False  # a replan of the current mission: also publish on agv/<robot>/plan
    stamp_ns: StampNs = 0
    reason: Text = ""  # why: "blocked by an obstacle", ...
    mission_id: Text = ""
    freed: Cells = []  # raw cells (i, j) the requester saw free again; applied before planning
    # the requester judges a failure itself (it may wait and ask again): no "failed" status then
    retry: bool = False
    # raw cells (i, j) to keep out of this plan only, never written to the map: where another
    # robot with the right of way stands (issue #12)
    avoid: Cells = []


class PlanReply(msgspec.Struct, frozen=True, kw_only=True):
    """Reply to a ``PlanRequest``: ``ok`` with a ``path``, or a ``code`` and a readable ``reason``."""

    ok: bool
    path: Path | None = None
    code: Text = ""  # one of ERROR_CODES when not ok
    reason: Text = ""
    stamp_ns: StampNs = 0

    def __post_init__(self) -> None:
        if self.ok and self.path is None:
            raise ValueError("an ok PlanReply needs a path")
        if not self.ok and self.code not in ERROR_CODES:
            raise ValueError(f"a failed PlanReply needs an error code in {ERROR_CODES}, got {self.code!r}")


class MissionSummary(msgspec.Struct, frozen=True, kw_only=True):
    """End-of-mission metrics of one robot (``agv/<robot>/summary``, published by the simulator)."""

    stamp_ns: StampNs
    robot_id: RobotId
    reached: bool
    collisions: Count = 0
    steps: Count = 0
    metrics: Annotated[
        dict[Text, Finite], Meta(max_length=MAX_COUNTERS)
    ] = {}  # name -> value (units in name)
    events: Annotated[list[Text], Meta(max_length=4096)] = []
    reason: Text = ""
    mission_id: Text = ""
