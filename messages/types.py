"""Constrained field types and size limits shared by every message.

Constraints are checked by msgspec while decoding, before a Struct is built, so an absurd
header (a 10^6 x 10^6 grid, a 10^6-point path) costs a few microseconds to reject. NaN and
infinities are rejected by the bounds of ``Finite``: msgspec has no ``allow_inf_nan`` switch,
but a NaN fails every comparison and an infinity exceeds any finite bound.
"""

from __future__ import annotations

from typing import Annotated

from msgspec import Meta

# -- limits (one place, documented in docs/messages.md) --------------------------------------
FINITE_MAX = 1e15  # [any unit] bound on every float: well past any real coordinate or speed
MAX_GRID_SIDE = 65_536  # [cells] per side of an OccupancyGrid
MAX_GRID_CELLS = 1 << 26  # [cells] 64 Mi cells = 64 MiB of data
MAX_PATH_POINTS = 100_000  # waypoints of a Path (a 10^6-point path is rejected)
MAX_UPDATE_CELLS = 1 << 20  # cells in one MapUpdate list
MAX_SCAN_RAYS = 8_192  # rays of one Scan
MAX_CANDIDATES = 4_096  # DWA candidate trajectories in one debug message
MAX_ROLLOUT_POINTS = 2_048  # points of one DWA rollout
MAX_TEXT = 256  # [characters] free text (reasons, sources, algorithm names)
MAX_COUNTERS = 256  # entries of a counters map

Finite = Annotated[float, Meta(ge=-FINITE_MAX, le=FINITE_MAX)]
NonNegative = Annotated[float, Meta(ge=0.0, le=FINITE_MAX)]
Positive = Annotated[float, Meta(gt=0.0, le=FINITE_MAX)]
StampNs = Annotated[int, Meta(ge=0)]  # [ns] since an epoch (wall clock, or k * dt in lockstep)
Step = Annotated[int, Meta(ge=-1)]  # lockstep step index; -1 = not in lockstep
Count = Annotated[int, Meta(ge=0)]
# A robot id is one key-expression chunk: no '/', no wildcards, no '$', '?', '#'.
RobotId = Annotated[str, Meta(pattern=r"^[A-Za-z0-9_.-]{1,64}$", min_length=1, max_length=64)]
Text = Annotated[str, Meta(max_length=MAX_TEXT)]
Point2 = tuple[Finite, Finite]  # [m] (x, y); on the wire a 2-element array
Cell = tuple[
    Annotated[int, Meta(ge=-MAX_GRID_SIDE, le=MAX_GRID_SIDE)],
    Annotated[int, Meta(ge=-MAX_GRID_SIDE, le=MAX_GRID_SIDE)],
]  # (i, j) = (col, row)
Side = Annotated[int, Meta(ge=1, le=MAX_GRID_SIDE)]
Cells = Annotated[list[Cell], Meta(max_length=MAX_UPDATE_CELLS)]
Waypoints = Annotated[list[Point2], Meta(max_length=MAX_PATH_POINTS)]
Counters = Annotated[dict[Text, Count], Meta(max_length=MAX_COUNTERS)]

__all__ = [
    "FINITE_MAX",
    "MAX_GRID_SIDE",
    "MAX_GRID_CELLS",
    "MAX_PATH_POINTS",
    "MAX_UPDATE_CELLS",
    "MAX_SCAN_RAYS",
    "MAX_CANDIDATES",
    "MAX_ROLLOUT_POINTS",
    "MAX_TEXT",
    "MAX_COUNTERS",
    "Finite",
    "NonNegative",
    "Positive",
    "StampNs",
    "Step",
    "Count",
    "RobotId",
    "Text",
    "Point2",
    "Cell",
    "Side",
    "Cells",
    "Waypoints",
    "Counters",
]
