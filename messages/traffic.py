"""Traffic messages: the traffic layer's reservations and directives (``agv/traffic/state``).

One ``TrafficState`` per lockstep step (the step whose odometry it was computed from) holds
a ``Grant`` per robot: the *controlled* cells (lanes, junctions, aisle mouths; see
``services.core.lanes``) that robot may enter, what it waits for, and a directive to give
way when it is part of a deadlock. Each DWA drives only into controlled cells it was granted
and stops before the first one it was not. docs/fleet.md describes the protocol.
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from .types import Cells, Count, Point2, RobotId, StampNs, Step, Text

MAX_GRANTS = 256  # robots in one TrafficState

YieldKind = Literal["", "detour", "bay", "move"]

# the mission id of a "move" directive's mission starts so: a mission the traffic layer asked of an
# idle robot (out of another's way, or back), not one a client or the task stream gave
MOVE_MISSION = "traffic-move-"

__all__ = [
    "Grant", "TrafficState", "MAX_GRANTS", "YieldKind", "MOVE_MISSION", "move_mission_id", "is_move_mission",
]  # fmt: skip


class Grant(msgspec.Struct, frozen=True, kw_only=True):
    """What the traffic layer allows one robot, and what it asks of it."""

    robot_id: RobotId
    cells: Cells = []  # controlled raw cells (i, j) this robot holds: it may drive into them
    waiting_for: Text = ""  # the robot holding the first cell it may not enter yet ("": none)
    # a directive to give way, new whenever yield_seq grows: replan keeping out of
    # yield_avoid (raw cells), by way of yield_via (a bay off the other robot's route) when given.
    # "move" is for a robot without a mission (parked, done, failed): whoever gives it missions
    # (the simulator here) starts one to yield_via[0], with mission id move_mission_id(yield_seq)
    yield_seq: Count = 0
    yield_kind: YieldKind = ""
    yield_avoid: Cells = []
    yield_via: Annotated[list[Point2], Meta(max_length=4)] = []
    yield_to: Text = ""  # the robot it gives way to


class TrafficState(msgspec.Struct, frozen=True, kw_only=True):
    """Every robot's grant after the odometry of ``step`` (lockstep; -1 in real time)."""

    stamp_ns: StampNs
    step: Step = -1
    grants: Annotated[list[Grant], Meta(max_length=MAX_GRANTS)] = []
    deadlocks: Count = 0  # cycles of waiting robots that lasted deadlock_time (1 s) so far
    resolved: Count = 0  # ... and broken by a directive to give way

    def grant(self, robot: str) -> Grant | None:
        """The grant of ``robot``, or None when the traffic layer does not manage it."""
        for g in self.grants:
            if g.robot_id == robot:
                return g
        return None


def move_mission_id(seq: int) -> str:
    """The mission id of the mission a "move" directive number ``seq`` starts."""
    return f"{MOVE_MISSION}{int(seq)}"


def is_move_mission(mission_id: str) -> bool:
    """Is ``mission_id`` a mission the traffic layer asked of an idle robot?"""
    return mission_id.startswith(MOVE_MISSION)
