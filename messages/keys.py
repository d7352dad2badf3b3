"""Key expressions of agv-nav, all under one configurable prefix (default ``agv``).

| key                       | message            | publisher                |
|---------------------------|--------------------|--------------------------|
| ``agv/map``               | OccupancyGrid      | simulator (latched)      |
| ``agv/map/latest``        | queryable: map     | map owner                |
| ``agv/map/updates``       | MapUpdate          | simulator, DWA           |
| ``agv/<robot>/goal``      | Goal               | any client               |
| ``agv/<robot>/plan``      | Path (latched)     | planner                  |
| ``agv/<robot>/odom``      | Odometry           | simulator                |
| ``agv/<robot>/scan``      | Scan               | simulator                |
| ``agv/<robot>/cmd_vel``   | Twist              | DWA                      |
| ``agv/<robot>/status``    | NavStatus          | DWA, planner             |
| ``agv/<robot>/dwa/debug`` | DWADebug           | DWA                      |
| ``agv/<robot>/summary``   | MissionSummary     | simulator                |
| ``agv/<robot>/tracks``    | Tracks             | DWA                      |
| ``agv/planner/plan``      | queryable          | planner                  |
| ``agv/health/<service>``  | liveliness token   | every service            |
| ``agv/stats/<service>``   | queryable: stats   | every service            |
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

DEFAULT_PREFIX = "agv"
PREFIX_ENV = "AGV_NAV_PREFIX"
LATEST = "latest"  # suffix of the queryable that answers a latched key with its newest sample
RESERVED_ROBOT_IDS = ("map", "planner", "health", "stats", "traffic")  # would collide with the fixed keys
_CHUNK = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_PREFIX = re.compile(r"^[A-Za-z0-9_.-]{1,64}(/[A-Za-z0-9_.-]{1,64})*$")

__all__ = ["Keys", "KEYS", "DEFAULT_PREFIX", "PREFIX_ENV", "LATEST", "valid_robot_id"]


def valid_robot_id(robot_id: str) -> bool:
    """A robot id is one plain key chunk (letters, digits, ``_ . -``) and not a reserved word."""
    return bool(_CHUNK.match(robot_id)) and robot_id not in RESERVED_ROBOT_IDS


@dataclass(frozen=True)
class Keys:
    """Builds every key expression under ``prefix``. ``robot="*"`` gives the wildcard form."""

    prefix: str = DEFAULT_PREFIX

    def __post_init__(self) -> None:
        if not _PREFIX.match(self.prefix):
            raise ValueError(f"key prefix {self.prefix!r} must be plain chunks separated by '/'")

    @classmethod
    def from_env(cls, prefix: str | None = None) -> Keys:
        """``prefix`` if given, else ``$AGV_NAV_PREFIX``, else ``agv``."""
        return cls(prefix or os.environ.get(PREFIX_ENV) or DEFAULT_PREFIX)

    def _robot(self, robot: str, leaf: str) -> str:
        if robot != "*" and not valid_robot_id(robot):
            raise ValueError(
                f"invalid robot id {robot!r}: one key chunk of [A-Za-z0-9_.-], not {RESERVED_ROBOT_IDS}"
            )
        return f"{self.prefix}/{robot}/{leaf}"

    # -- map -----------------------------------------------------------------------------------
    def map(self) -> str:
        return f"{self.prefix}/map"

    def map_updates(self) -> str:
        return f"{self.prefix}/map/updates"

    # -- per robot -----------------------------------------------------------------------------
    def goal(self, robot: str) -> str:
        return self._robot(robot, "goal")

    def plan(self, robot: str) -> str:
        return self._robot(robot, "plan")

    def odom(self, robot: str) -> str:
        return self._robot(robot, "odom")

    def scan(self, robot: str) -> str:
        return self._robot(robot, "scan")

    def cmd_vel(self, robot: str) -> str:
        return self._robot(robot, "cmd_vel")

    def status(self, robot: str) -> str:
        return self._robot(robot, "status")

    def dwa_debug(self, robot: str) -> str:
        return self._robot(robot, "dwa/debug")

    def summary(self, robot: str) -> str:
        return self._robot(robot, "summary")

    def tracks(self, robot: str) -> str:
        return self._robot(robot, "tracks")

    # -- services ------------------------------------------------------------------------------
    def planner_plan(self) -> str:
        return f"{self.prefix}/planner/plan"

    def traffic(self) -> str:
        """The traffic layer's reservations and directives (``TrafficState``, one per step)."""
        return f"{self.prefix}/traffic/state"

    def health(self, service: str = "*") -> str:
        if service not in ("*", "**") and not _CHUNK.match(service):
            raise ValueError(f"invalid service name {service!r}")
        return f"{self.prefix}/health/{service}"

    def stats(self, service: str = "*") -> str:
        """Queryable answering a ``ServiceStats`` (rejection counters) for each service."""
        if service not in ("*", "**") and not _CHUNK.match(service):
            raise ValueError(f"invalid service name {service!r}")
        return f"{self.prefix}/stats/{service}"

    @staticmethod
    def latest(key: str) -> str:
        """The queryable that answers a latched key with its newest sample (``agv/map/latest``)."""
        return f"{key}/{LATEST}"

    def robot_of(self, key: str) -> str | None:
        """Robot id of a per-robot key (``agv/agv1/odom`` -> ``agv1``), else None."""
        head = self.prefix + "/"
        if not key.startswith(head):
            return None
        rest = key[len(head) :].split("/")
        if len(rest) < 2 or rest[0] in RESERVED_ROBOT_IDS:
            return None
        return rest[0]


KEYS = Keys()
