"""The traffic layer (issue #12): cell reservations in lanes, waiting, deadlock detection and
resolution for a fleet on one map. ``core`` is pure; ``node`` is the ``agv-nav traffic`` service."""

from services.traffic.core import TrafficCore, TrafficCounters, TrafficParams

__all__ = ["TrafficCore", "TrafficCounters", "TrafficParams"]
