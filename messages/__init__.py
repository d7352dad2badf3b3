"""Wire messages of agv-nav: frozen msgspec Structs, key expressions, codec.

Every message is a msgpack map with field names; the Zenoh encoding
``application/msgpack;<MessageName>`` names its type. See docs/messages.md.
"""

from .codec import MessageError, decode, decode_sample, encode, encoding_for, schema_name
from .debug import DWADebug
from .keys import KEYS, Keys, valid_robot_id
from .map import MapUpdate, OccupancyGrid
from .motion import Odometry, Scan, Twist
from .navigation import (
    ERROR_CODES,
    NAV_STATES,
    ErrorCode,
    Goal,
    MissionSummary,
    NavState,
    NavStatus,
    Path,
    PlanReply,
    PlanRequest,
)
from .perception import Track, Tracks
from .service import ServiceStats
from .traffic import Grant, TrafficState

# Every message type, in the order of docs/messages.md.
MESSAGE_TYPES: tuple[type, ...] = (
    OccupancyGrid,
    MapUpdate,
    Goal,
    Path,
    Odometry,
    Twist,
    Scan,
    NavStatus,
    PlanRequest,
    PlanReply,
    DWADebug,
    MissionSummary,
    ServiceStats,
    Tracks,
)
MESSAGE_BY_NAME: dict[str, type] = {t.__name__: t for t in MESSAGE_TYPES}

__all__ = [
    "Grant",
    "TrafficState",
    "OccupancyGrid",
    "MapUpdate",
    "Goal",
    "Path",
    "Odometry",
    "Twist",
    "Scan",
    "NavStatus",
    "PlanRequest",
    "PlanReply",
    "DWADebug",
    "MissionSummary",
    "ServiceStats",
    "Tracks",
    "Track",
    "NavState",
    "ErrorCode",
    "NAV_STATES",
    "ERROR_CODES",
    "MessageError",
    "encode",
    "decode",
    "decode_sample",
    "encoding_for",
    "schema_name",
    "Keys",
    "KEYS",
    "valid_robot_id",
    "MESSAGE_TYPES",
    "MESSAGE_BY_NAME",
]
