"""Perception messages: the obstacle tracks of one DWA cycle (``agv/<robot>/tracks``).

A track is a disc (centre, radius) with a velocity estimated over time and a static flag:
static tracks are what the planner's map may hold, moving ones never reach it (issue 11).
Tracks travel as a list of small maps (one per obstacle, at most a few hundred per cycle),
which a plain msgpack client reads field by field.
"""

from __future__ import annotations

from typing import Annotated

import msgspec
from msgspec import Meta

from .types import Count, Finite, NonNegative, RobotId, StampNs, Step

MAX_TRACKS = 1_024  # tracks in one message

__all__ = ["Track", "Tracks", "MAX_TRACKS"]


class Track(msgspec.Struct, frozen=True, kw_only=True):
    """One tracked obstacle: a disc of ``radius`` at ``(x, y)`` moving with ``(vx, vy)``."""

    id: Count  # track id, unique for the life of the publishing DWA
    x: Finite  # [m] centre, map frame
    y: Finite  # [m]
    vx: Finite = 0.0  # [m/s]
    vy: Finite = 0.0  # [m/s]
    radius: NonNegative = 0.0  # [m]
    static: bool = False  # the tracker judged it still (it may go to the planner's map)
    confidence: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.0  # [-] 0..1


class Tracks(msgspec.Struct, frozen=True, kw_only=True):
    """The tracks the DWA of ``robot_id`` holds after one cycle (confirmed ones only)."""

    stamp_ns: StampNs
    robot_id: RobotId
    step: Step = -1  # lockstep step index of the scan they come from, -1 in real-time mode
    tracks: Annotated[list[Track], Meta(max_length=MAX_TRACKS)] = []
